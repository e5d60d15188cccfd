"""How the node comes up and goes down, in the steps the managed node (``managed_node``) takes
as its lifecycle transitions and the plain node takes at once (``PredictorNode.start``):
``configure`` (parameters, model, publishers, threads), ``activate`` (the pose subscription and
the diagnostics, the self-check among them), ``deactivate`` and ``cleanup`` (which undo them)."""

from __future__ import annotations

import threading
import time

from promp_predictor.constants import NODE_NAME, POSE_TOPIC
from promp_predictor.core.model import ModelError
from promp_predictor.core.model_loading import ActiveModel, ModelChange, load_active
from promp_predictor.online.handoff import LatestSlot, Predictor
from promp_predictor.online.segmenter import Segmenter
from promp_predictor.online.self_check import POSE_TYPE
from promp_predictor.ros.entities import destroy, entities, made_since
from promp_predictor.ros.fault_log import FaultLog, Throttle
from promp_predictor.ros.forecaster import WorkerOutputs
from promp_predictor.ros.model_swap import ModelSwap, waker
from promp_predictor.ros.node_adaptation import NodeAdaptation
from promp_predictor.ros.outputs import LatchedClasses, Publishers
from promp_predictor.ros.parameters import declare_parameters
from promp_predictor.ros.pose_input import stray_overrides, subscribe_poses
from promp_predictor.ros.self_check import SelfCheck
from promp_predictor.ros.stats import NodeStats

LOG_THROTTLE_S = 2.0
# When the worker is behind: a burst of poses queued in DDS while the process was stalled on a
# busy machine (up to SNAPSHOT_CAPACITY snapshots younger than SNAPSHOT_MAX_WAIT_S) still gets a
# prediction each; a worker behind for good (1000 Hz, a slow method) is latest-wins, the newest
# PENDING_SNAPSHOTS kept (the others skipped, counted in /diagnostics as slot_overwrites).
# (10 ms instead of 0.5 s answered fresher at 1000 Hz but lost predictions in the soak on a
# machine with one core busy: docs/performance.md.)
PENDING_SNAPSHOTS = 2
SNAPSHOT_MAX_WAIT_S = 0.5
SNAPSHOT_CAPACITY = 256


class StartupError(Exception):
    """A problem at start-up, reported as one line and a non-zero exit."""


class BringUp:
    """The bring-up steps of ``PredictorNode`` (a mixin: its methods use the node's)."""

    def configure(self) -> None:
        """Read the parameters, load the model, create the publishers and start the worker (or
        raise StartupError with one clear line: nothing is made then)."""
        try:
            self._values = declare_parameters(self, extra=self._extra_parameters())
            self._active = load_active(self._values["model_path"], self._values["method"])
            self._segmenter = Segmenter(self._segmenter_config())
        except (ModelError, OSError) as exc:
            raise StartupError(f"cannot load the model: {exc}") from None
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        before = entities(self)
        try:
            self._make_parts()
        except BaseException:  # all or nothing: what was made is undone
            self._made = made_since(self, before)
            self.cleanup()
            raise
        self._made = made_since(self, before)
        self._log_model("using")
        if not self._callbacks_added:
            self.add_on_set_parameters_callback(self._on_set_parameters)
            self.add_post_set_parameters_callback(self._post_set_parameters)
            self._callbacks_added = True
        self._worker = threading.Thread(target=self._work, name=f"{NODE_NAME}_worker",
                                        daemon=True)
        self._worker.start()

    def _make_parts(self) -> None:
        """The slot, the model swap, the publishers, the forecast thread and the adaptation."""
        self._stop = threading.Event()
        self._latched = LatchedClasses()  # ~/classes, and no prediction of others after it
        self._slot = LatestSlot(PENDING_SNAPSHOTS, SNAPSHOT_MAX_WAIT_S, SNAPSHOT_CAPACITY)
        self._stats = NodeStats()
        self._predictor = Predictor(max_methods=1)  # only the active model's stream
        # built off this thread; a guard condition brings it to the executor as soon as built
        self._swap = ModelSwap(waker(self.create_guard_condition(self._swap_in)))
        self._diag_time = time.monotonic()
        self._throttle = Throttle(LOG_THROTTLE_S)  # the pose path's and the worker's lines
        self._target: ActiveModel | ModelChange = self._active  # the newest model asked for
        self._publish = Publishers(self, self._stats)
        self._outputs = WorkerOutputs(self._publish, self._latched, self._stats, self._error,
                                      lambda: self._active.method, self.context, self._values)
        self._adaptation = NodeAdaptation(self, self._values, self._active)

    def activate(self) -> None:
        """Subscribe to the poses (QoS overridable: ``qos_overrides.<topic>.subscription.*``)
        and publish diagnostics once a second, the self-check among them."""
        try:
            self._sub = subscribe_poses(self, POSE_TOPIC, self._on_pose,
                                        self._on_incompatible_qos)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        stray = stray_overrides(getattr(self, "_parameter_overrides", {}), self._sub.topic_name)
        if stray:
            self.get_logger().warning(
                f"ignoring {', '.join(stray)}: the pose subscription is on "
                f"{self._sub.topic_name} (the topic after remapping), so its overrides are "
                f"qos_overrides.{self._sub.topic_name}.subscription.<policy>")
        self._fault_log = FaultLog(self._sub.topic_name)
        self._check = SelfCheck(self, self._sub, POSE_TYPE)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        qos = self._sub.qos_profile
        self.get_logger().info(
            f"listening on {self._sub.topic_name} ({qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()}, depth {qos.depth}); threshold "
            f"{self._values['threshold']}")

    def deactivate(self) -> None:
        """Stop listening and reporting; the movement under way is dropped and its commitment
        released."""
        movement = self._segmenter.movement_id
        if self._sub is not None:
            self.destroy_subscription(self._sub)
        if self._diag_timer is not None:
            self.destroy_timer(self._diag_timer)
        self._sub = self._diag_timer = None
        self._segmenter.reconfigure(self._segmenter_config())  # a new movement id
        self._slot.clear()  # snapshots not taken yet: nothing more of that movement
        if not self._outputs.forecaster.release(movement):  # its late forecasts left out
            self.get_logger().warning("deactivate: the commitment's release took over 1 s")

    def cleanup(self) -> None:
        """Undo ``configure``: the threads joined, the publishers and services destroyed, the
        model let go."""
        self.stop()
        destroy(self, self._made)
        if self._publish is not None:
            self.remove_post_set_parameters_callback(self._publish.on_parameters)  # its own
        self._made, self._slot, self._swap, self._publish = {}, None, None, None
        self._outputs = self._adaptation = None
        self._active = self._target = self._prepared = None

    def _extra_parameters(self) -> set[str]:
        """Parameters this node declares beyond the schema's (the managed node's autostart)."""
        return set()

    def _on_incompatible_qos(self, info) -> None:
        """A publisher on the pose topic offers a QoS the subscription cannot take: counted
        (``incompatible_qos``), and logged with the fix the first time."""
        self._stats.add("incompatible_qos", max(int(info.total_count_change), 1))
        line = self._check.incompatible(info.last_policy_kind)
        if line:
            self.get_logger().error(line)
