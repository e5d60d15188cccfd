"""The ROS 2 node ``promp_predictor``: goal and path of a reaching movement from wrist poses.

Subscribes ``~/pose`` (``geometry_msgs/msg/PoseStamped``, best effort so that reliable publishers
and bag players connect too, with a 1 s queue; remap it to the OptiTrack topic, e.g.
``-r ~/pose:=/vrpn_mocap/wrist/pose``). The subscription callback only
validates and appends the pose (``segmenter.Segmenter``) and, while a movement is under way, hands
the buffer to a worker thread through a latest-wins slot that keeps the newest two (and a burst
after a stall, for up to 0.5 s, unless the worker is saturated): it never waits for a
classification, and nothing queues without bound. The worker runs
``handoff.Predictor`` and publishes, from the same snapshot and in this order:

- ``~/goal`` (``geometry_msgs/msg/PointStamped``): the predicted end position;
- ``~/predicted_path`` (``nav_msgs/msg/Path``): the predicted rest of the movement;
- ``~/probabilities`` (``std_msgs/msg/Float64MultiArray``): per class, in class order;
  ``layout.dim[0].label`` is the comma-joined class list;
- ``~/label`` (``std_msgs/msg/String``): the class, or ``"None"`` below ``threshold``.

Stamped outputs carry the header stamp of the newest pose used, so a label can be matched to the
goal published just before it. ``~/classes`` (``std_msgs/msg/String``, a JSON list) is latched
(transient local) and republished when the model changes. ``/diagnostics`` reports rates,
latency and every counter once a second, as the status ``<namespace/>promp_predictor:
prediction``; trouble (the input gone, snapshots left unclassified, movements cut at
``max_points``) is also logged, one throttled line per kind (``fault_log``).

Parameters (see ``config/params.yaml``) are validated when set; ``threshold`` takes effect at the
next prediction; a new ``model_path`` or ``method`` is read and checked in the parameter call,
built off the executor thread while the old model keeps predicting (``model_swap``), and swapped
in whole, for the next pose (setting ``model_path`` to its current value reloads the file; a
model that fails to load is refused with the reason and the old one keeps running); a change of
a segmentation parameter rebuilds the segmenter at once: the movement under way is dropped and
the next onset starts a movement under the new settings (the counters carry on).

Run it with ``ros2 run promp_predictor node --ros-args --params-file config/params.yaml`` (colcon
install) or ``python -m promp_predictor.node --ros-args ...``; SIGINT or SIGTERM stop it cleanly
(exit code 0); a missing or bad model at start-up is one error line and exit code 1.
"""

from __future__ import annotations

import array
import gc
import json
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_msgs.msg import Header as HeaderMsg

from .constants import NODE_NAME, NONE_LABEL, NS
from .fault_log import FaultLog
from .handoff import LatestSlot, Predictor, Snapshot
from .methods import METHODS, Method, Prediction, make_method
from .model import ModelError, MovementModel
from .model_loading import load_model
from .model_swap import BackgroundBuilder, pin_mmap_threshold
from .params import PARAMS, ParamSpec, check_values
from .segmenter import REJECTIONS, SEGMENTER_PARAMS, Segmenter, segmenter_config

LOG_THROTTLE_S = 2.0
# Sensor-data QoS (best effort, volatile: reliable publishers and bag players connect too) but
# with a queue of 1 s at 100 Hz instead of 5 samples: the segmenter wants every pose, and a short
# stall of the executor thread (the GIL held by the worker) must not drop them.
POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability)
# Snapshots the worker may be behind: two, so that a burst of two poses (one delayed on the way,
# then the next) still gets a prediction each, while the worker is never more than one
# prediction late when the input outruns it.
PENDING_SNAPSHOTS = 2
# Beyond those, unless the worker is saturated (1000 Hz, a slow method), a burst of up to
# SNAPSHOT_CAPACITY snapshots younger than SNAPSHOT_MAX_WAIT_S waits for the worker: poses queued
# in DDS while the process was stalled on a busy machine still get a prediction each.
SNAPSHOT_MAX_WAIT_S = 0.5
SNAPSHOT_CAPACITY = 256


class StartupError(Exception):
    """A problem at start-up, reported as one line and a non-zero exit."""


@dataclass(frozen=True)
class Active:
    """The model in use: swapped as a whole, so a snapshot sees one consistent set."""

    path: str
    method_name: str
    model: MovementModel
    method: Method

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.model.classes)


def load_active(model_path: str, method_name: str) -> Active:
    """Load a model file ("" = the demo model) and build the method. Raises ModelError."""
    if method_name not in METHODS:
        raise ModelError(f"unknown method {method_name!r}; choose from {', '.join(METHODS)}")
    path, model = load_model(model_path)
    return Active(path, method_name, model, warm_up(make_method(method_name, model)))


def warm_up(method: Method) -> Method:
    """One throw-away prediction, so that lazy work (the compiled filter loop's cache, imports)
    is done before the first pose rather than stalling the first prediction. Raises ModelError."""
    try:
        stream = method.new_stream()
        stream.extend(np.zeros((5, 3)))
        stream.predict()
    except Exception as exc:
        raise ModelError(f"the {method.name} method cannot predict with this model: "
                         f"{type(exc).__name__}: {exc}") from None
    return method


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter of the schema: description, range, choices."""
    d = ParameterDescriptor(name=spec.name, description=spec.description)
    if spec.low is not None and isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    elif spec.low is not None and isinstance(spec.default, int):
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    if spec.choices is not None:
        d.additional_constraints = "one of: " + ", ".join(spec.choices())
    return d


class Outputs:
    """The worker's output messages, built once and refilled for every prediction: no message
    objects are made in the hot path (rclpy copies a message when it is published)."""

    def __init__(self) -> None:
        self.header = HeaderMsg()  # shared by every output of one prediction
        self.goal = PointStamped(header=self.header)
        self.proba = Float64MultiArray()
        self.label = String()
        self.path = PathMsg(header=self.header)
        self._poses: list[PoseStamped] = []
        self._classes: tuple[str, ...] = ()

    def fill(self, stamp_ns: int, frame_id: str, classes: Sequence[str],
             prediction: Prediction) -> None:
        """Set every message from one prediction, stamped with ``stamp_ns``."""
        self.header.stamp.sec, self.header.stamp.nanosec = divmod(int(stamp_ns), NS)
        self.header.frame_id = frame_id
        self.goal.point.x, self.goal.point.y, self.goal.point.z = (
            float(v) for v in prediction.goal)
        if tuple(classes) != self._classes:
            self._classes = tuple(classes)
            self.proba.layout.dim = [MultiArrayDimension(label=",".join(classes),
                                                         size=len(classes),
                                                         stride=len(classes))]
        self.proba.data = array.array("d", np.asarray(prediction.proba, dtype=float).tobytes())
        label = prediction.label
        self.label.data = NONE_LABEL if label is None else str(label)
        path = np.asarray(prediction.path, dtype=float).tolist()
        while len(self._poses) < len(path):
            pose = PoseStamped(header=self.header)
            pose.pose.orientation.w = 1.0
            self._poses.append(pose)
        for pose, (x, y, z) in zip(self._poses, path):
            position = pose.pose.position
            position.x, position.y, position.z = x, y, z
        self.path.poses = self._poses[: len(path)]


class PredictorNode(Node):
    """Subscription, worker thread, publishers, parameters and diagnostics."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._lock = threading.Lock()  # worker-side statistics and the receipt table
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._slot: LatestSlot | None = None

    # ----- start-up -----
    def start(self) -> None:
        """Declare parameters, load the model, create the interfaces, start the worker.

        Raises StartupError with one clear line.
        """
        values = {}
        for name, spec in PARAMS.items():
            try:
                values[name] = self.declare_parameter(name, spec.default,
                                                      _descriptor(spec)).value
            except ParameterException as exc:  # out of range or wrong type in an override
                raise StartupError(f"parameter {name}: {exc}") from None
        reason = check_values(values)
        if reason:
            raise StartupError(f"invalid parameters: {reason}")
        unknown = sorted(set(getattr(self, "_parameter_overrides", {})) - set(PARAMS)
                         - {"use_sim_time", "start_type_description_service"})
        if unknown:  # a typo in a parameter file would otherwise go unnoticed
            self.get_logger().warning(f"ignoring unknown parameter(s): {', '.join(unknown)}; "
                                      f"known: {', '.join(PARAMS)}")
        try:
            active = load_active(values["model_path"], values["method"])
            config = segmenter_config(values, active.model.rate_hz)
        except (ModelError, ValueError, OSError) as exc:
            raise StartupError(f"cannot load the model: {exc}") from None
        self._values = values
        self._active = active
        self._threshold = float(values["threshold"])
        self._segmenter = Segmenter(config)
        self._id_base = 0  # movement ids stay unique across segmenter rebuilds
        self._counts_base: dict[str, int] = {}
        self._predictor = Predictor(max_methods=1)  # only the active model's stream
        self._outputs = Outputs()
        self._slot = LatestSlot(depth=PENDING_SNAPSHOTS, max_wait_s=SNAPSHOT_MAX_WAIT_S,
                                capacity=SNAPSHOT_CAPACITY)
        self._receipts: dict[int, tuple[float, str]] = {}  # stamp -> (monotonic s, frame_id)
        self._received = 0
        self._callback_errors = 0
        self._predictions = 0
        self._prediction_errors = 0
        self._publish_errors = 0
        self._window_received = 0
        self._window_predictions = 0
        self._window_latency: deque[float] = deque(maxlen=10_000)
        self._last_frame = ""
        self._diag_time = time.monotonic()
        self._diag_errors = 0
        self._diag_rejected = 0

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._pub_goal = self.create_publisher(PointStamped, "~/goal", reliable)
        self._pub_path = self.create_publisher(PathMsg, "~/predicted_path", reliable)
        self._pub_proba = self.create_publisher(Float64MultiArray, "~/probabilities", reliable)
        self._pub_label = self.create_publisher(String, "~/label", reliable)
        self._pub_classes = self.create_publisher(String, "~/classes", latched)
        self._pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        self._log_model("using")
        self._publish_classes()

        self._prepared: tuple[str, str, MovementModel] | None = None
        self._ready: tuple[str, Active | None, Exception | None] | None = None
        self._model_swaps = 0
        self._model_errors = 0
        self._swap_guard = self.create_guard_condition(self._swap_in)
        self._builder = BackgroundBuilder(
            lambda job: Active(job[0], job[1], job[2], warm_up(make_method(job[1], job[2]))),
            self._built)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)
        self._sub = self.create_subscription(PoseStamped, "~/pose", self._on_pose, POSE_QOS)
        self._fault_log = FaultLog(self._sub.topic_name)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self._worker = threading.Thread(target=self._work, name="promp_predictor_worker",
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"listening on {self._sub.topic_name}; threshold {self._threshold}")

    def _log_model(self, verb: str) -> None:
        a = self._active
        demo = " (the demo model shipped with the package)" if not self._values[
            "model_path"] else ""
        self.get_logger().info(
            f"{verb} model {a.path}{demo}: method {a.method_name}, classes "
            f"{', '.join(a.classes)}")

    def _publish_classes(self) -> None:
        self._pub_classes.publish(String(data=json.dumps(list(self._active.classes))))

    # ----- input (executor thread) -----
    def _on_pose(self, msg: PoseStamped) -> None:
        now = time.monotonic()
        self._received += 1
        self._window_received += 1
        try:
            stamp_ns = int(msg.header.stamp.sec) * NS + int(msg.header.stamp.nanosec)
            frame_id = msg.header.frame_id
            p = msg.pose.position
            seg = self._segmenter
            time_resets = seg.counts["time_resets"]
            reason = seg.push(stamp_ns, frame_id, (p.x, p.y, p.z))
            if seg.counts["time_resets"] != time_resets:
                self._log_time_reset(stamp_ns)
            if reason is not None:
                self.get_logger().warning(
                    f"rejected pose ({reason}): stamp {stamp_ns} ns, frame {frame_id!r}, "
                    f"position ({p.x}, {p.y}, {p.z}); rejections so far: "
                    f"{self._rejection_summary()}", throttle_duration_sec=LOG_THROTTLE_S)
                return
            self._last_frame = frame_id
            if not seg.ready:
                return
            active = self._active
            snap = Snapshot(movement_id=self._id_base + seg.movement_id,
                                   points=seg.points(), stamp_ns=seg.last_stamp_ns,
                                   method=active.method, threshold=self._threshold)
            with self._lock:
                self._receipts[seg.last_stamp_ns] = (now, frame_id)
                while len(self._receipts) > 1024:
                    del self._receipts[next(iter(self._receipts))]
            self._slot.put(snap)
        except Exception as exc:  # bad input must never stop the node
            self._callback_errors += 1
            self.get_logger().error(f"pose callback failed ({self._callback_errors} so far): "
                                    f"{type(exc).__name__}: {exc}",
                                    throttle_duration_sec=LOG_THROTTLE_S)

    def _log_time_reset(self, stamp_ns: int) -> None:
        self.get_logger().warning(
            f"time reset: stamp {stamp_ns} ns is more than max_gap before the previous pose (a "
            f"bag played again or looped, a clock set back); a new movement starts there; time "
            f"resets so far: {self.counts()['time_resets']}", throttle_duration_sec=LOG_THROTTLE_S)

    def counts(self) -> dict[str, int]:
        """Segmenter counters since start, across segmenter rebuilds."""
        now = dict(self._segmenter.counts)
        return {k: self._counts_base.get(k, 0) + now.get(k, 0)
                for k in dict.fromkeys([*self._counts_base, *now])}

    def _rejection_summary(self) -> str:
        counts = self.counts()
        return ", ".join(f"{k}={counts.get(k, 0)}" for k in REJECTIONS
                         if counts.get(k, 0)) or "none"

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
                with self._lock:
                    self._prediction_errors += 1
                self.get_logger().error(f"prediction failed: {type(exc).__name__}: {exc}",
                                        throttle_duration_sec=LOG_THROTTLE_S)
                continue
            with self._lock:
                received, frame_id = self._receipts.pop(snap.stamp_ns, (None, self._last_frame))
            try:
                self._publish_prediction(snap, prediction, frame_id)
            except Exception as exc:  # e.g. the context shut down under us
                if self._stop.is_set() or not self.context.ok():
                    return
                with self._lock:
                    self._publish_errors += 1
                self.get_logger().error(f"publishing failed: {type(exc).__name__}: {exc}",
                                        throttle_duration_sec=LOG_THROTTLE_S)
                continue
            done = time.monotonic()
            with self._lock:
                self._predictions += 1
                self._window_predictions += 1
                if received is not None:
                    self._window_latency.append((done - received) * 1e3)

    def _publish_prediction(self, snap: Snapshot, prediction, frame_id: str) -> None:
        out = self._outputs
        out.fill(snap.stamp_ns, frame_id, snap.method.model_.classes, prediction)
        self._pub_goal.publish(out.goal)
        self._pub_proba.publish(out.proba)
        self._pub_label.publish(out.label)
        # The path last: it is the largest message, and the label should not wait for it.
        self._pub_path.publish(out.path)

    # ----- parameters (executor thread) -----
    def _proposed(self, params: list[Parameter]) -> dict:
        values = dict(self._values)
        for p in params:
            values[p.name] = p.value
        return values

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate; load a new model here so that a bad one is refused. Nothing is applied."""
        self._prepared = None
        params = [p for p in params if p.name in PARAMS]  # e.g. use_sim_time: not ours
        if not params:
            return SetParametersResult(successful=True)
        values = self._proposed(params)
        reason = check_values(values)
        if reason:
            self.get_logger().warning(f"parameter change refused: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        names = {p.name for p in params}
        # setting model_path, even to the same value, (re)loads the file (e.g. after retraining);
        # the file is read and checked here, the method is built off this thread (_swap_in)
        if "model_path" in names or values["method"] != self._values["method"]:
            try:
                if "model_path" not in names:  # only the method changes
                    path, model = self._active.path, self._active.model
                else:
                    path, model = load_model(values["model_path"])
            except (ModelError, ValueError, OSError) as exc:
                reason = f"model not changed: {exc}"
                self.get_logger().error(f"parameter change refused: {reason}")
                return SetParametersResult(successful=False, reason=reason)
            self._prepared = (path, values["method"], model)
        else:
            model = self._active.model
        try:
            segmenter_config(values, model.rate_hz)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f"segmenter: {exc}")
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        """Apply accepted values: threshold, model swap, segmenter rebuild."""
        params = [p for p in params if p.name in PARAMS]
        if not params:
            return
        old = self._values
        self._values = values = self._proposed(params)
        self._threshold = float(values["threshold"])
        if self._prepared is not None:
            self._builder.request(self._prepared)  # swapped in by _swap_in once built
            self._prepared = None
        if any(values[n] != old[n] for n in SEGMENTER_PARAMS):
            self._rebuild_segmenter()
        if values["threshold"] != old["threshold"]:
            self.get_logger().info(f"threshold {self._threshold}")

    def _built(self, job: tuple, active: Active | None, error: Exception | None) -> None:
        """Builder thread: hand the built model to the executor thread (``_swap_in``)."""
        with self._lock:
            self._ready = (job[0], active, error)
        self._swap_guard.trigger()

    def _swap_in(self) -> None:
        """Executor thread: the newly built model replaces the active one for the next pose."""
        with self._lock:
            ready, self._ready = self._ready, None
        if ready is None:
            return
        path, active, error = ready
        if active is None:
            self._model_errors += 1
            self.get_logger().error(f"model {path} not swapped in, still using "
                                    f"{self._active.path}: {error}")
            return
        rate_changed = active.model.rate_hz != self._active.model.rate_hz
        self._active = active  # the next snapshot uses it; the old one is freed
        self._model_swaps += 1
        self._log_model("switched to")
        self._publish_classes()
        if rate_changed:
            self._rebuild_segmenter()

    def _rebuild_segmenter(self) -> None:
        old = self._segmenter
        self._counts_base = self.counts()
        self._id_base += old.movement_id + 1
        self._segmenter = Segmenter(segmenter_config(self._values,
                                                            self._active.model.rate_hz))
        settings = ", ".join(f"{n}={self._values[n]!r}" for n in SEGMENTER_PARAMS)
        self.get_logger().info(f"segmentation parameters changed, segmenter restarted: {settings}")

    # ----- diagnostics (executor thread) -----
    def _publish_diagnostics(self) -> None:
        with self._lock:
            n_pred, self._window_predictions = self._window_predictions, 0
            lat = list(self._window_latency)
            self._window_latency.clear()
            totals = {"predictions": self._predictions,
                      "prediction_errors": self._prediction_errors,
                      "publish_errors": self._publish_errors}
        totals["model_errors"] = self._model_errors
        n_in, self._window_received = self._window_received, 0
        now = time.monotonic()
        elapsed, self._diag_time = max(now - self._diag_time, 1e-3), now
        counts = self.counts()
        me = self.get_fully_qualified_name().lstrip("/")  # one status per node: /left, /right
        status = DiagnosticStatus(name=f"{me}: prediction", hardware_id=me)
        errors = sum(totals[k] for k in ("prediction_errors", "publish_errors", "model_errors"))
        errors += self._callback_errors
        new_errors, self._diag_errors = errors - self._diag_errors, errors
        rejected = sum(counts.get(k, 0) for k in REJECTIONS)
        new_rejected, self._diag_rejected = rejected - self._diag_rejected, rejected
        if new_errors:
            status.level = DiagnosticStatus.WARN
            status.message = f"{new_errors} error(s) in the last {elapsed:.1f} s (see counts)"
        elif new_rejected:
            status.level = DiagnosticStatus.WARN
            status.message = f"{new_rejected} pose(s) rejected in the last {elapsed:.1f} s"
        elif n_in == 0:
            status.level, status.message = DiagnosticStatus.OK, "waiting for poses"
        else:
            status.level, status.message = DiagnosticStatus.OK, "receiving poses"
        a = self._active
        values = {
            "input_rate_hz": n_in / elapsed,
            "prediction_rate_hz": n_pred / elapsed,
            "latency_mean_ms": sum(lat) / len(lat) if lat else 0.0,
            "latency_max_ms": max(lat) if lat else 0.0,
            "received": self._received,
            **{k: counts.get(k, 0) for k in REJECTIONS},
            **{k: v for k, v in counts.items() if k not in REJECTIONS},
            "slot_overwrites": self._slot.overwritten,
            "model_swaps": self._model_swaps,
            "callback_errors": self._callback_errors,
            **totals,
            "movement_id": self._id_base + self._segmenter.movement_id,
            "model_path": a.path,
            "method": a.method_name,
            "classes": ",".join(a.classes),
            "threshold": self._threshold,
        }
        for line in self._fault_log.update(now, values):
            self.get_logger().warning(line)
        status.values = [KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(array)

    # ----- shutdown -----
    def stop(self) -> None:
        """Close the slot and join the worker (idempotent)."""
        self._stop.set()
        if getattr(self, "_builder", None) is not None:
            self._builder.close()
        if self._slot is not None:
            self._slot.close()
        if self._worker is not None:
            try:
                self._worker.join(timeout=10.0)
            except RuntimeError:
                # SIGINT hit Thread.start(): if the thread runs at all, it finds the slot closed
                # and returns at once (and it is a daemon)
                pass
            self._worker = None


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; 0 on a clean stop, 1 on a start-up error."""
    code = 0
    node: PredictorNode | None = None
    pin_mmap_threshold()  # a swapped-out model goes back to the system (model_swap)
    try:
        rclpy.init(args=args)
        try:
            node = PredictorNode()
            node.start()
            # Everything allocated so far (modules, model, compiled code) lives as long as the
            # node: keep it out of the garbage collector's full passes, which otherwise stall
            # both threads for tens of milliseconds now and then.
            gc.freeze()
            rclpy.spin(node)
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
