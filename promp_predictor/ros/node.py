"""The ROS 2 node ``promp_predictor``: goal and path of a reaching movement from wrist poses.

Subscribes ``~/pose`` (``geometry_msgs/msg/PoseStamped``, best effort so that reliable publishers
and bag players connect too, with a 1 s queue; remap it to the OptiTrack topic, e.g.
``-r ~/pose:=/vrpn_mocap/wrist/pose``; its reliability, durability, history and depth are
overridable with the standard ``qos_overrides./promp_predictor/pose.subscription.<policy>``
parameters, and a publisher whose QoS it cannot take is logged once with the fix and counted as
``incompatible_qos``: ``pose_input``). ``/diagnostics`` carries the self-check (``self_check``:
``check_publishers``, ``check_type``, ``check_qos``, ``check_frame``, ``check_rate``), each
problem also logged when it appears. The subscription callback only validates and appends
the pose (``segmenter.Segmenter``), and the poses queued behind it (``queued``: one executor
round per pose cannot keep up with 1000 Hz), and, while a movement is under way, hands the
buffer to a worker thread through a latest-wins slot (waiting up to ``HANDOFF_S`` for an idle
worker to take it, so that the worker starts at once): a burst of snapshots younger than 0.5 s
is answered whole, and a worker behind for good answers the newest and skips the others
(counted as ``slot_overwrites``): it never waits for a classification, and nothing queues. The
worker runs ``handoff.Predictor`` and publishes, from the same snapshot and in this order:

- ``~/goal`` (``geometry_msgs/msg/PointStamped``): the predicted end position;
- ``~/probabilities`` (``std_msgs/msg/Float64MultiArray``): per class, in class order;
  ``layout.dim[0].label`` is the comma-joined class list;
- ``~/label`` (``std_msgs/msg/String``): the class, or ``"None"`` below ``threshold`` and
  whenever no known reach is under way (a return, a target the model does not know:
  ``core.silence``);
- ``~/reason`` (``std_msgs/msg/String``): why that label is None (``return``, ``unknown target``,
  ``undecided``), or ``reach``; alone, ``rest`` when a predicted movement has ended (the label
  topic then keeps its last value). Each reason is counted in ``/diagnostics``
  (``none_<reason>``);
- ``~/predicted_path`` (``nav_msgs/msg/Path``): the predicted rest of the movement, only while
  the topic has a subscriber (the largest message to fill and send);
- ``~/markers`` (``visualization_msgs/msg/MarkerArray``, unless ``markers`` is false): per class
  a sphere at its mean end point (alpha: its probability) and its text, the predicted path, and
  the 95% ellipsoids (goal, along the path) of the newest forecast made since, for RViz
  (``markers.py``).

Then, at most once per ``forecast_period`` s and only while one of these topics or
``~/markers`` has a subscriber, it hands the snapshot to the forecast thread
(``forecaster.Forecaster``: a ``handoff.Predictor`` of its own, a few ms per forecast, off the
worker), which publishes the prediction's forecast on each topic that has a subscriber
(docs/ros.md has the layouts):

- ``~/forecast/goal`` (``geometry_msgs/msg/PoseWithCovarianceStamped``): where the hand stops,
  its 3x3 covariance in the position block (the rotation unknown: ``UNKNOWN_ROTATION_VARIANCE``);
- ``~/forecast/path`` (``nav_msgs/msg/Path``): the predicted positions, each pose stamped at its
  predicted time, the last the goal at the arrival;
- ``~/forecast/uncertainty`` (``std_msgs/msg/Float64MultiArray``): per path pose its time ahead
  and the upper triangle of its covariance (points x ``t,xx,xy,xz,yy,yz,zz``);
- ``~/forecast/arrival`` (``std_msgs/msg/Float64MultiArray``): the time until the hand stops,
  ``median,lo95,hi95`` s after the stamp.

Forecasts are counted in ``/diagnostics`` (``forecasts``, ``forecast_skipped``: offered while
the thread was busy, ``forecast_errors``); a failing one is logged (throttled) and the node
goes on.

The forecast thread also decides what a robot may act on (``online.commitment``, the rule of
``commitment_rule``): ``~/commitment`` (``std_msgs/msg/String``, latched: transient local,
depth 1) carries each ``commit``, ``retract`` and ``release`` as JSON; a movement's end (the
``rest`` reason, a new movement) and a model swap release the commitment standing. While a
rule is on, the forecasts are made every ``forecast_period`` even with nobody listening to
``~/forecast/*``. Counted as ``commitments``, ``retractions`` and ``releases``.

Stamped outputs carry the header stamp of the newest pose used, so a label can be matched to the
goal published just before it. ``~/classes`` (``std_msgs/msg/String``, a JSON list) is latched
(transient local) and republished when the model changes. ``/diagnostics`` reports rates,
latency and every counter once a second, as the status ``<namespace/>promp_predictor:
prediction``; trouble (the input gone, snapshots left unclassified, movements cut at
``max_points``) is also logged, one throttled line per kind (``fault_log``).

Parameters (see ``config/params.yaml``) are validated when set; ``threshold`` takes effect at the
next prediction, the ``commitment_*`` parameters at the next movement; a new ``model_path`` or
``method`` is read and checked in the parameter call, built off the executor thread while the
old model keeps predicting (``model_swap``), and swapped in whole, for the next pose (setting
``model_path`` to its current value reloads the file; a model that fails to load is refused with
the reason and the old one keeps running); a change of a segmentation parameter reconfigures the
segmenter in place at once: the movement under way is dropped and the next onset starts a
movement under the new settings, with a new movement id (the counters carry on). The parameters,
their types, defaults and ranges are those of ``params.PARAMS``.

Run it with ``ros2 run promp_predictor node --ros-args --params-file config/params.yaml`` (colcon
install; ``lifecycle_node`` is the managed variant: ``managed_node``) or ``python -m
promp_predictor.ros.node --ros-args ...``; SIGINT or SIGTERM stop it cleanly (exit code 0); a
missing or bad model at start-up is one error line and exit code 1.
"""

from __future__ import annotations

import gc
import sys
import threading
import time
import warnings
from itertools import chain

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter

from promp_predictor.constants import NODE_NAME, NS
from promp_predictor.core.library_warnings import library_warnings_to
from promp_predictor.core.model import ModelError
from promp_predictor.core.model_loading import ModelChange
from promp_predictor.core.params import PARAMS
from promp_predictor.online.handoff import Snapshot
from promp_predictor.online.segmenter import (
    REJECTIONS,
    SEGMENTER_PARAMS,
    Segmenter,
    SegmenterConfig,
    segmenter_config,
)
from promp_predictor.online.self_check import problems
from promp_predictor.ros.bring_up import BringUp, StartupError
from promp_predictor.ros.model_swap import pin_mmap_threshold
from promp_predictor.ros.node_adaptation import NodeAdaptation
from promp_predictor.ros.outputs import (
    diagnostic_array,
    diagnostic_values,
    health,
    model_rates,
)
from promp_predictor.ros.parameters import prepare_change, proposed
from promp_predictor.ros.queued import queued
from promp_predictor.ros.self_check import check_values

# The pose callback waits up to this long for an idle worker to take the snapshot it put: the
# worker then starts at once instead of after the executor's bookkeeping (docs/performance.md).
HANDOFF_S = 0.001


class PredictorNode(BringUp, Node):
    """pose -> segmenter -> snapshot -> slot -> predictor (worker thread) -> outputs.

    Brought up in two steps, which the managed node (``managed_node``) takes as its lifecycle
    transitions: ``configure`` (parameters, model, publishers, threads) and ``activate`` (the
    pose subscription and the diagnostics); ``deactivate`` and ``cleanup`` undo them."""

    def __init__(self, node_name: str = NODE_NAME, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._adaptation: NodeAdaptation | None = None
        self._sub = self._diag_timer = None
        self._slot = self._swap = self._publish = self._outputs = None  # made by configure
        self._made: dict[str, list] = {}  # the entities configure made, for cleanup
        self._callbacks_added = False
        self._reverting = False  # True while the node sets its parameters back itself
        self._prepared: ModelChange | None = None

    # ----- start-up -----
    def start(self) -> None:
        """Configure and activate (or raise StartupError with one clear line)."""
        self.configure()
        self.activate()

    def bring_up(self) -> None:
        """What ``main`` does once the node is made: here, ``start``."""
        self.start()

    def _segmenter_config(self) -> SegmenterConfig:
        return segmenter_config(self._values, self._active.model.rate_hz)

    def _log_model(self, verb: str) -> None:
        a = self._active
        demo = "" if self._values["model_path"] else " (the demo model shipped with the package)"
        self.get_logger().info(f"{verb} model {a.path}{demo}: method {a.method_name}, classes "
                               f"{', '.join(a.classes)}")
        self._latched.latch(a.classes, lambda: self._publish.classes(a.classes))

    # ----- input (executor thread) -----
    def _on_pose(self, msg: PoseStamped) -> None:
        """A pose from the executor, then the ones queued behind it (``queued``), in order."""
        for pose in chain((msg,), queued(self._sub, self._stats.add)):
            self._stats.add("received")
            try:
                self._take_pose(pose, time.monotonic())
            except Exception as exc:  # bad input must never stop the node
                self._error("pose callback", "callback_errors", exc)

    def _take_pose(self, msg: PoseStamped, received: float) -> None:
        stamp_ns = int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)
        frame_id, p, seg = msg.header.frame_id, msg.pose.position, self._segmenter
        time_resets = seg.counts["time_resets"]
        reason = seg.push(stamp_ns, frame_id, (p.x, p.y, p.z))
        if reason is not None:
            self._stats.add("rejected")
            if reason == "frame_id":
                self._check.refused_frame = frame_id
            if self._throttle.due("rejected", received):
                self.get_logger().warning(rejected_line(reason, stamp_ns, frame_id, p, seg))
            return
        if seg.counts["time_resets"] != time_resets:
            self._stats.add("time_resets")
            if self._throttle.due("time_reset", received):
                self.get_logger().warning(TIME_RESET.format(stamp_ns, seg.counts["time_resets"]))
        self._adaptation.pose(seg)
        if self._publish.at_pose(seg.movement_id, seg.ready):  # at rest: ~/reason says so
            self._slot.put(Snapshot(seg.movement_id, seg.points(), stamp_ns,
                                    self._active.method, self._values["threshold"], frame_id,
                                    received), HANDOFF_S)

    # ----- worker thread -----
    def _work(self) -> None:
        while not self._stop.is_set():
            snap = self._slot.take(timeout=0.5)
            if snap is None:  # idle: let a swapped-out model go
                self._predictor.retain(self._active.method)
                continue
            try:
                prediction = self._predictor.predict(snap)
            except Exception as exc:
                self._error("prediction", "prediction_errors", exc)
                continue
            try:  # the prediction's outputs, then its forecast (off this thread)
                self._outputs.publish(snap, prediction, self._values["forecast_period"])
            except Exception as exc:  # e.g. the context shut down under us
                if self._stop.is_set() or not self.context.ok():
                    return
                self._error("publish", "publish_errors", exc)

    def _error(self, what: str, counter: str, exc: Exception) -> None:
        """Count ``counter`` (a ``/diagnostics`` key) and log ``what`` failed, throttled, with
        the count so far."""
        self._stats.add(counter)
        if self._throttle.due(what, time.monotonic()):
            self.get_logger().error(f"{what} failed ({self._stats.total(counter)} so far): "
                                    f"{type(exc).__name__}: {exc}")

    # ----- parameters (executor thread) -----
    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate; load a new model here so that a bad one is refused. Nothing is applied."""
        self._prepared = None
        names = {p.name for p in params if p.name in PARAMS}  # e.g. use_sim_time: not ours
        if not names or self._reverting or self._adaptation is None:  # (not configured: read
            # and checked by the next configure)
            return SetParametersResult(successful=True)
        try:  # a method change applies to the newest model asked for, swapped in yet or not
            self._prepared = prepare_change(self._values, proposed(self._values, params),
                                            names, self._target)
        except (ModelError, OSError) as exc:
            reason = f"model not changed: {exc}"
        except (ValueError, TypeError) as exc:
            reason = str(exc)
        else:
            return SetParametersResult(successful=True)
        self.get_logger().warning(f"parameter change refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted values: threshold (next snapshot), model swap, segmenter settings."""
        if self._adaptation is None:  # not configured: configure reads them
            return
        old, self._values = self._values, proposed(self._values, params)
        if self._prepared is not None:
            self._target = self._prepared
        self._swap.request(self._prepared)  # None: no change; else swapped in by _swap_in
        if any(self._values[n] != old[n] for n in SEGMENTER_PARAMS):
            self._reconfigure()
        self._adaptation.configure(self._values, old)
        self._outputs.configure(self._values)  # the commitment rule of the next movement
        if self._values["threshold"] != old["threshold"]:
            self.get_logger().info(f"threshold {self._values['threshold']}")

    def _reconfigure(self) -> None:
        self._segmenter.reconfigure(self._segmenter_config())
        settings = ", ".join(f"{n}={self._values[n]!r}" for n in SEGMENTER_PARAMS)
        self.get_logger().info(f"segmentation changed, movement restarted: {settings}")

    def _swap_in(self) -> None:  # executor thread, once a model change is built
        change, built = self._swap.take() or (None, None)
        if isinstance(built, Exception):  # counted as model_errors; the old model stays
            self._error("model", "model_errors", built)
            if change is self._target:  # not when a newer change is on its way
                revert_model_parameters(self)
        elif built is not None:  # the next snapshot uses it; the old model is let go
            rate_changed = built.model.rate_hz != self._active.model.rate_hz
            self._adaptation.rebase(built)  # the active model is the new one
            self._stats.add("model_swaps")
            self._log_model("switched to")
            if rate_changed:
                self._reconfigure()

    # ----- diagnostics (executor thread) -----
    def _publish_diagnostics(self) -> None:
        stats, now = self._stats.take_window(), time.monotonic()
        elapsed, self._diag_time = max(now - self._diag_time, 1e-3), now
        values = diagnostic_values(stats, elapsed, self._segmenter, self._slot.overwritten,
                                   self._active, self._values["threshold"])
        values |= self._adaptation.values() | self._outputs.values()
        values |= {"incompatible_qos": stats.totals.get("incompatible_qos", 0),
                   "expected_frame": self._values["frame_id"]}
        rates = model_rates(self._active.model)
        findings = self._check.findings(values, rates)
        values |= check_values(findings)
        for line in self._fault_log.update(now, values):
            self.get_logger().warning(line)
        for problem, line in self._check.changes(findings, now):
            if problem:
                self.get_logger().warning(line)
            else:
                self.get_logger().info(line)
        level = health(stats, elapsed, self._segmenter.frame_rate_hz, rates)
        found = problems(findings)
        if level[0] == DiagnosticStatus.OK and found:
            level = DiagnosticStatus.WARN, found[0].message
        self._publish.diagnostics(diagnostic_array(
            self.get_fully_qualified_name().lstrip("/"), level, values,
            self.get_clock().now().to_msg()))

    # ----- shutdown -----
    def stop(self) -> None:
        """Close the slot and join the worker, then the forecast thread (idempotent; what was
        never made is skipped)."""
        self._stop.set()
        for part in (self._swap, self._adaptation, self._slot):
            if part is not None:
                part.close()
        if self._worker is not None:
            try:
                self._worker.join(timeout=10.0)
            except RuntimeError:  # SIGINT hit Thread.start(): a thread that runs at all finds
                pass  # the slot closed and returns at once (and it is a daemon)
            self._worker = None
        if self._outputs is not None:
            self._outputs.close()  # the forecast thread, once the worker offers no more


def revert_model_parameters(node: PredictorNode) -> None:
    """After a model change that failed to build: the parameters name the running model."""
    a, node._target, node._reverting = node._active, node._active, True
    try:  # model_path as it was set for that model ("" for the demo model)
        node.set_parameters([Parameter("model_path", value=a.model_path),
                             Parameter("method", value=a.method_name)])
    finally:
        node._reverting = False
    node.get_logger().warning(f"parameters set back to model_path {a.model_path!r}, "
                              f"method {a.method_name}")


TIME_RESET = ("time reset: stamp {} ns is more than max_gap before the previous pose (a bag "
              "played again or looped, a clock set back); a new movement starts there; time "
              "resets so far: {}")


def rejected_line(reason: str, stamp_ns: int, frame_id: str, p, seg: Segmenter) -> str:
    """The log line of a rejected pose (position ``p``; ``seg``: the segmenter)."""
    followed = f" (following frame {seg.frame_id!r})" if reason == "frame_id" else ""
    return (f"rejected pose ({reason}): stamp {stamp_ns} ns, frame {frame_id!r}{followed}, "
            f"position ({p.x}, {p.y}, {p.z}); rejections so far: {rejections(seg.counts)}")


def rejections(counts: dict[str, int]) -> str:
    """The segmenter's rejections so far, e.g. ``jump=3, nonfinite=1`` (or ``none``)."""
    return ", ".join(f"{k}={counts[k]}" for k in REJECTIONS if counts[k]) or "none"


class QuietExecutor(SingleThreadedExecutor):
    """rclpy's executor, safe to cut short: SIGINT inside ``Executor.__init__`` (Ctrl-C as the
    node starts) left an object without ``_sigint_gc`` whose ``__del__`` printed a traceback
    ("Exception ignored ... AttributeError: ... '_sigint_gc'"); here it finds None. (rclpy's
    ``EventsExecutor`` is faster, but the node crashed with it on 1 SIGINT in about 12, SIGSEGV
    or SIGABRT: docs/performance.md.)"""

    _sigint_gc = None


def main(args: list[str] | None = None, interrupted: list | None = None,
         make_node: type[PredictorNode] = PredictorNode) -> int:
    """Run the node (``make_node``: the plain one or the managed one) until SIGINT/SIGTERM; 0
    on a clean stop, 1 on a start-up error, 130 if ``interrupted`` (``node_entry``'s note of a
    SIGINT before rclpy took it over) is not empty once rclpy's handler is in place."""
    code = 0
    node: PredictorNode | None = None
    try:
        pin_mmap_threshold()  # a swapped-out model goes back to the system (model_swap)
        rclpy.init(args=args)
        if interrupted:  # Ctrl-C before rclpy's handler took over: stop as if it came now
            rclpy.try_shutdown()
            return 130
        executor = QuietExecutor()  # not rclpy.spin's global one, made as SIGINT may come
        try:
            node = make_node()
            # The package's warnings (a model calibrated for other parameters) go to the log.
            warnings.showwarning = library_warnings_to(node.get_logger().warning,
                                                       warnings.showwarning)
            node.bring_up()
            # Everything allocated so far (modules, model, compiled code) lives as long as the
            # node: keep it out of the garbage collector's full passes, which otherwise stall
            # both threads for tens of milliseconds now and then.
            gc.freeze()
            rclpy.spin(node, executor)
        except StartupError as exc:
            (node.get_logger() if node else get_logger(NODE_NAME)).fatal(str(exc))
            code = 1
        except Exception:
            if rclpy.ok():
                raise
            # SIGINT/SIGTERM during start-up: rclpy shut the context down under us
        finally:
            _finish(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        _finish(node)
    return code


def _finish(node: PredictorNode | None) -> None:
    """Close the slot, join the worker, destroy the node, shut down. rclpy turns SIGINT into a
    context shutdown and Python into a KeyboardInterrupt, in either order: one that arrives late
    must not cut this short (each step is idempotent, so it is simply repeated)."""
    steps = [node.stop, node.destroy_node] if node is not None else []
    for step in [*steps, rclpy.try_shutdown]:
        for _ in range(3):
            try:
                step()
                break
            except KeyboardInterrupt:
                continue


if __name__ == "__main__":
    sys.exit(main())
