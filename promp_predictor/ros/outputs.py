"""The node's output topics and their messages: goal, predicted path, probabilities, label and
reason and markers of each prediction (reliable), the forecast of a prediction (``~/forecast/*``,
rate-limited: ``ForecastClock``), the latched class list and commitment, and /diagnostics."""

from __future__ import annotations

import array
import json
import math
import threading
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from std_msgs.msg import Header as HeaderMsg
from visualization_msgs.msg import MarkerArray

from promp_predictor.constants import (
    CLASSES_TOPIC,
    COMMITMENT_TOPIC,
    DIAGNOSTICS_TOPIC,
    FORECAST_ARRIVAL_TOPIC,
    FORECAST_GOAL_TOPIC,
    FORECAST_PATH_TOPIC,
    FORECAST_UNCERTAINTY_TOPIC,
    GOAL_TOPIC,
    KNOWN_REACH,
    LABEL_TOPIC,
    MARKERS_TOPIC,
    NONE_LABEL,
    NS,
    PATH_TOPIC,
    PROBABILITIES_TOPIC,
    REASON_TOPIC,
)
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.methods import Prediction
from promp_predictor.core.silence import REASONS, REST
from promp_predictor.online.handoff import RestWatch, Snapshot
from promp_predictor.online.self_check import rate_finding
from promp_predictor.ros.markers import ForecastMarkers, Markers, delete_all
from promp_predictor.ros.stats import NodeStats, StatsWindow

if TYPE_CHECKING:
    from promp_predictor.core.model import MovementModel

ERRORS = ("callback_errors", "prediction_errors", "publish_errors", "model_errors",
          "adaptation_errors", "forecast_errors")
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reason_counter(reason: str) -> str:
    """The diagnostics counter of the None labels given for ``reason`` (``silence.REASONS``)."""
    return "none_" + reason.replace(" ", "_")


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
             prediction: Prediction, path: bool = True) -> None:
        """Set every message from one prediction, stamped with ``stamp_ns`` (the path only if
        ``path``: it is the costliest to fill)."""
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
        if path:
            self.fill_path(prediction)

    def fill_path(self, prediction: Prediction) -> None:
        """Set the path message (its poses share the header ``fill`` set)."""
        path = np.asarray(prediction.path, dtype=float).tolist()
        while len(self._poses) < len(path):
            pose = PoseStamped(header=self.header)
            pose.pose.orientation.w = 1.0
            self._poses.append(pose)
        for pose, (x, y, z) in zip(self._poses, path):
            position = pose.pose.position
            position.x, position.y, position.z = x, y, z
        self.path.poses = self._poses[: len(path)]


# ~/forecast/goal's covariance: the position block is the goal's, the rotation (whose mean, the
# identity, says nothing) has this variance on its diagonal (rad²): a valid covariance that a
# filter fuses as no information. Without a goal covariance (a method without uncertainty) the
# position block is zero but for covariance[0] = -1 (unknown, as REP 145 marks it).
UNKNOWN_ROTATION_VARIANCE = 1e6
UNCERTAINTY_COLUMNS = "t,xx,xy,xz,yy,yz,zz"  # ~/forecast/uncertainty: dim[1]'s label
ARRIVAL_FIELDS = "median,lo95,hi95"  # ~/forecast/arrival: dim[0]'s label
_UPPER = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))  # xx xy xz yy yz zz


def forecast_points(forecast: Forecast) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The points of ``~/forecast/path``: times ahead (n,), positions (n, 3) and covariances
    (n, 3, 3) (None without uncertainty): the forecast's before its arrival, then the goal at
    the arrival."""
    arrival = float(forecast.arrival)
    if not math.isfinite(arrival) or arrival < 0.0:
        raise ValueError(f"a forecast's arrival must be finite and >= 0, got {arrival!r}")
    before = forecast.times < arrival
    times = np.append(forecast.times[before], arrival)
    means = np.vstack([forecast.means[before], forecast.goal[None]])
    covs = None
    if forecast.has_uncertainty:
        covs = np.concatenate([forecast.covs[before], forecast.goal_cov[None]])
    return times, means, covs


class ForecastOutputs:
    """The forecast's messages (``~/forecast/goal``, ``path``, ``uncertainty``, ``arrival``),
    built once and refilled as ``Outputs``'s; ``header`` is theirs (and the forecast
    markers')."""

    def __init__(self) -> None:
        self.header = HeaderMsg()
        self.goal = PoseWithCovarianceStamped(header=self.header)
        self.goal.pose.pose.orientation.w = 1.0
        self.path = PathMsg(header=self.header)
        self.uncertainty = Float64MultiArray()
        self.uncertainty.layout.dim = [
            MultiArrayDimension(label="points"),
            MultiArrayDimension(label=UNCERTAINTY_COLUMNS, size=7, stride=7)]
        self.arrival = Float64MultiArray()
        self.arrival.layout.dim = [MultiArrayDimension(label=ARRIVAL_FIELDS, size=3, stride=3)]
        self._poses: list[PoseStamped] = []
        self._cov6 = np.zeros((6, 6))
        self._cov6[3:, 3:] = np.diag([UNKNOWN_ROTATION_VARIANCE] * 3)

    def fill(self, stamp_ns: int, frame_id: str, forecast: Forecast) -> None:
        """Set every message from ``forecast``, stamped ``stamp_ns`` (the newest pose used);
        the path's poses at ``stamp_ns`` + their time ahead."""
        self.header.stamp.sec, self.header.stamp.nanosec = divmod(int(stamp_ns), NS)
        self.header.frame_id = frame_id
        times, means, covs = forecast_points(forecast)
        position = self.goal.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in forecast.goal)
        cov6 = self._cov6.copy()
        if forecast.goal_cov is not None:
            cov6[:3, :3] = forecast.goal_cov
        else:
            cov6[0, 0] = -1.0
        self.goal.pose.covariance = cov6.ravel()
        while len(self._poses) < len(times):
            pose = PoseStamped()
            pose.pose.orientation.w = 1.0
            self._poses.append(pose)
        for pose, t, (x, y, z) in zip(self._poses, times.tolist(), means.tolist()):
            pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(
                int(stamp_ns) + round(t * NS), NS)
            pose.header.frame_id = frame_id
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        self.path.poses = self._poses[: len(times)]
        rows = np.full((len(times), 7), np.nan)
        rows[:, 0] = times
        if covs is not None:
            rows[:, 1:] = covs[:, _UPPER[0], _UPPER[1]]
        dim = self.uncertainty.layout.dim[0]
        dim.size, dim.stride = len(times), 7 * len(times)
        self.uncertainty.data = array.array("d", rows.tobytes())
        lo, hi = forecast.arrival_interval or (math.nan, math.nan)
        self.arrival.data = array.array("d", [float(forecast.arrival), float(lo), float(hi)])


class Publishers:
    """The node's publishers. ``prediction`` is called by the worker only, ``forecast`` by the
    forecast thread only (``forecaster.Forecaster``; ``commitment`` too), the others by the
    executor thread (``on_rest``, set by the forecaster, is called there too). The
    reasons published are counted in ``stats`` (``reason_counter``). Predictions go to
    ``~/markers`` too while the node's (declared) parameter ``markers`` is true and the topic
    has a subscriber; set false, the markers are cleared (none goes out after that). A
    forecast goes to each ``~/forecast/*`` topic that has a subscriber, and its markers to
    ``~/markers`` with the next prediction's."""

    def __init__(self, node: Node, stats: NodeStats | None = None) -> None:
        self._stats = stats
        self._rest = RestWatch()
        self._ready_id: int | None = None  # the movement predicted last
        self.on_rest: Callable[[int], None] | None = None  # (the movement that ended)
        # a managed node's publishers publish only while it is active
        create = getattr(node, "create_lifecycle_publisher", node.create_publisher)
        self._goal = create(PointStamped, GOAL_TOPIC, RELIABLE)
        self._path = create(PathMsg, PATH_TOPIC, RELIABLE)
        self._proba = create(Float64MultiArray, PROBABILITIES_TOPIC, RELIABLE)
        self._label = create(String, LABEL_TOPIC, RELIABLE)
        self._reason = create(String, REASON_TOPIC, RELIABLE)
        self._classes = create(String, CLASSES_TOPIC, LATCHED)
        self._commitment = create(String, COMMITMENT_TOPIC, LATCHED)
        self._diagnostics = create(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        self._markers = create(MarkerArray, MARKERS_TOPIC, RELIABLE)
        self._forecasts = [  # in the order they are published
            create(PoseWithCovarianceStamped, FORECAST_GOAL_TOPIC, RELIABLE),
            create(PathMsg, FORECAST_PATH_TOPIC, RELIABLE),
            create(Float64MultiArray, FORECAST_UNCERTAINTY_TOPIC, RELIABLE),
            create(Float64MultiArray, FORECAST_ARRIVAL_TOPIC, RELIABLE)]
        self._messages = Outputs()
        self._marker_messages = Markers(self._messages.header)
        self._forecast_messages = ForecastOutputs()
        # made on the forecast thread, published with the worker's next prediction (its header)
        self._forecast_markers = ForecastMarkers(self._messages.header)
        self._pending: list | None = None  # forecast markers not yet published
        self._marker_classes: tuple[str, ...] | None = None  # of the markers last published
        self._pending_lock = threading.Lock()  # both (after _markers_lock, when both)
        self._clock = node.get_clock()
        self._markers_lock = threading.Lock()  # orders a DELETEALL with the worker's markers
        self._markers_on = bool(node.get_parameter("markers").value)
        node.add_post_set_parameters_callback(self.on_parameters)

    def prediction(self, snap: Snapshot, prediction: Prediction) -> None:
        """Goal, probabilities, label, then the path, all stamped with the snapshot's pose. The
        path only while ``~/predicted_path`` has a subscriber: it is the largest message to fill
        and to send, and nobody may read it (the goal is its last point). Then the markers,
        with those of a forecast made since the last."""
        out = self._messages
        path = self._path.get_subscription_count() > 0
        out.fill(snap.stamp_ns, snap.frame_id, snap.method.model_.classes, prediction,
                 path=False)
        self._goal.publish(out.goal)
        self._proba.publish(out.proba)
        self._label.publish(out.label)
        if prediction.reason:
            self.reason(prediction.reason)
        else:
            self._reason.publish(String(data=KNOWN_REACH))
        # The path last: it is the largest message, and the label should not wait for it.
        if path:
            out.fill_path(prediction)
            self._path.publish(out.path)
        with self._markers_lock:  # as the path: filled only while someone listens (RViz)
            if self._markers_wanted():
                model = snap.method.model_
                array = self._marker_messages.fill(model.classes, model.end_points, prediction)
                with self._pending_lock:
                    pending, self._pending = self._pending, None
                    self._marker_classes = tuple(model.classes)
                if pending:
                    array = MarkerArray(markers=[*array.markers, *pending])
                self._markers.publish(array)

    def _markers_wanted(self) -> bool:
        return self._markers_on and self._markers.get_subscription_count() > 0

    def wants_forecast(self) -> bool:
        """Whether a ``~/forecast/*`` topic, or ``~/markers`` while on, has a subscriber."""
        return any(p.get_subscription_count() > 0 for p in self._forecasts) \
            or self._markers_wanted()

    def forecast(self, snap: Snapshot, forecast: Forecast, prediction: Prediction) -> None:
        """``forecast`` of ``snap``'s ``prediction`` on each ``~/forecast/*`` topic that has a
        subscriber, in the order goal, path, uncertainty, arrival; its markers (in the colour
        of the class the method recognised) for the worker's next prediction's array, unless
        the classes changed since. Raises for a forecast the messages cannot carry."""
        out = self._forecast_messages
        out.fill(snap.stamp_ns, snap.frame_id, forecast)
        for publisher, msg in zip(self._forecasts, (out.goal, out.path, out.uncertainty,
                                                    out.arrival)):
            if publisher.get_subscription_count() > 0:
                publisher.publish(msg)
        if self._markers_wanted():
            k = prediction.choice
            markers = self._forecast_markers.fill(
                forecast, int(np.argmax(prediction.proba)) if k is None else int(k))
            with self._pending_lock:  # not after a DELETEALL of its classes' markers
                if self._marker_classes == tuple(snap.method.model_.classes):
                    self._pending = markers

    def commitment(self, text: str) -> None:
        """One ``~/commitment`` message (``online.commitment.encode``'s JSON), latched."""
        self._commitment.publish(String(data=text))

    def reason(self, reason: str) -> None:
        """Why the label is None (``silence.REASONS``), or ``KNOWN_REACH`` with a class label;
        alone (``silence.REST``) when a movement has ended and the hand is at rest."""
        self._reason.publish(String(data=reason))
        if self._stats is not None:
            self._stats.add(reason_counter(reason))

    def at_pose(self, movement_id: int, ready: bool) -> bool:
        """After each accepted pose: ``ready`` (whether to predict), and ``silence.REST`` on
        ``~/reason`` once a movement that was predicted has ended (``handoff.RestWatch``), and
        ``on_rest`` of that movement's id."""
        if ready:
            self._ready_id = movement_id
        if self._rest.update(movement_id, ready):
            self.reason(REST)
            if self.on_rest is not None and self._ready_id is not None:
                self.on_rest(self._ready_id)
        return ready

    def classes(self, classes: Sequence[str]) -> None:
        """Latch a new class list; the markers of the old ones go."""
        self._classes.publish(String(data=json.dumps(list(classes))))
        self.clear_markers()

    def clear_markers(self) -> None:
        """One DELETEALL on ``~/markers`` (a forecast's markers not yet out are dropped)."""
        with self._pending_lock:
            self._pending, self._marker_classes = None, None
        self._markers.publish(delete_all(HeaderMsg(stamp=self._clock.now().to_msg())))

    def on_parameters(self, params: list) -> None:  # accepted changes, executor thread
        for param in params:
            if param.name == "markers" and param.value != self._markers_on:
                with self._markers_lock:
                    self._markers_on = bool(param.value)
                    if not self._markers_on:
                        self.clear_markers()

    def diagnostics(self, array: DiagnosticArray) -> None:
        self._diagnostics.publish(array)


class LatchedClasses:
    """``~/classes`` as last latched, and the lock that orders it with the predictions: one of
    other classes (a model swapped out while it was computed) is never published against it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._classes: tuple[str, ...] = ()
        self.on_latch: Callable[[], None] | None = None  # after each latch (a model swap)

    def latch(self, classes: Sequence[str], publish: Callable[[], None]) -> None:
        """``publish`` the new classes; from then on only predictions of them go out. Then
        ``on_latch``."""
        with self._lock:
            publish()
            self._classes = tuple(classes)
        if self.on_latch is not None:
            self.on_latch()

    def current(self, classes: Sequence[str]) -> bool:
        """Whether ``classes`` are the latched ones (no lock: the forecast thread's check)."""
        return tuple(classes) == self._classes

    def publish_if_current(self, classes: Sequence[str], publish: Callable[..., None],
                           *args) -> bool:
        """``publish(*args)`` a prediction of ``classes`` if they are the latched ones; whether
        it did. (No reference to ``args`` outlives the call: a snapshot holds its model.)"""
        with self._lock:
            if tuple(classes) != self._classes:
                return False
            publish(*args)
            return True


# More time resets than this in one diagnostics window (about a second) is no bag played again
# (one reset per pass) but stamps going back and forth.
MAX_TIME_RESETS = 2


def health(stats: StatsWindow, elapsed: float, pose_rate_hz: float | None = None,
           rates: tuple[float, float] | None = None) -> tuple[bytes, str]:
    """The diagnostics level and message of a window of ``elapsed`` s: a warning for errors or
    rejected poses in it, for more than ``MAX_TIME_RESETS`` time resets, or for poses (at
    ``pose_rate_hz`` by their stamps) at another rate than the model's recordings (``rates``:
    ``model_rates``), else OK."""
    errors = sum(stats.window.get(k, 0) for k in ERRORS)
    rejected = stats.window.get("rejected", 0)
    if errors:
        return DiagnosticStatus.WARN, f"{errors} error(s) in the last {elapsed:.1f} s"
    if rejected:
        return DiagnosticStatus.WARN, f"{rejected} pose(s) rejected in the last {elapsed:.1f} s"
    if not stats.window.get("received", 0):
        return DiagnosticStatus.OK, "waiting for poses"
    resets = stats.window.get("time_resets", 0)
    if resets > MAX_TIME_RESETS:
        return DiagnosticStatus.WARN, (
            f"{resets} time resets in the last {elapsed:.1f} s: the stamps go back and forth "
            "(two bag players or two clocks on one topic?); no movement lasts to be predicted")
    if pose_rate_hz is not None and rates is not None:
        rate = rate_finding(pose_rate_hz, rates)
        if not rate.ok:
            return DiagnosticStatus.WARN, rate.message
    return DiagnosticStatus.OK, "receiving poses"


def model_rates(model: MovementModel) -> tuple[float, float] | None:
    """(the rate of a model's recordings where slower than its own, else its own; its own
    rate), Hz: the rate its probabilities are calibrated for. None for a model file that
    does not say (written before the sensor rate was kept)."""
    if model.sensor_rate_hz is None:
        return None
    return model.rate_hz / model.samples_per_frame, model.rate_hz


def diagnostic_values(stats: StatsWindow, elapsed: float, segmenter, slot_overwrites: int,
                      active, threshold: float) -> dict:
    """The values of one diagnostics status: rates and latencies of the window of ``elapsed``
    s, the totals and the segmenter's counts, the active model (``model_loading.ActiveModel``)
    and the threshold."""
    lat = stats.latencies_ms
    return {
        "input_rate_hz": stats.window.get("received", 0) / elapsed,
        "pose_rate_hz": segmenter.frame_rate_hz or 0.0,  # by the stamps; 0: not yet known
        "model_frame_rate_hz": (model_rates(active.model) or (0.0,))[0],  # 0: not known
        "model_rate_hz": active.model.rate_hz,  # its own grid's
        "prediction_rate_hz": stats.window.get("predictions", 0) / elapsed,
        "latency_mean_ms": sum(lat) / len(lat) if lat else 0.0,
        "latency_max_ms": max(lat) if lat else 0.0,
        "received": stats.totals.get("received", 0),
        "queued_taken": stats.totals.get("queued_taken", 0),
        **segmenter.counts,
        "slot_overwrites": slot_overwrites,
        **{k: stats.totals.get(k, 0)
           for k in ("predictions", "stale_predictions", "model_swaps", "forecasts",
                     "commitments", "retractions", "releases", *ERRORS)},
        **{reason_counter(r): stats.totals.get(reason_counter(r), 0) for r in REASONS},
        "movement_id": segmenter.movement_id,
        "followed_frame": segmenter.frame_id,  # the frame poses are taken in ("": none yet)
        "model_path": active.path, "method": active.method_name,
        "classes": ",".join(active.classes), "threshold": threshold,
    }


def diagnostic_array(name: str, level_message: tuple[bytes, str], values: dict,
                     stamp, what: str = "prediction") -> DiagnosticArray:
    """One status ``<name>: <what>`` (``name``: the node's namespace and name, so that two
    nodes in a domain report apart), its level and message, and ``values`` as text."""
    status = DiagnosticStatus(name=f"{name}: {what}", hardware_id=name)
    status.level, status.message = level_message
    status.values = [KeyValue(key=k, value=f"{v:.3f}" if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
