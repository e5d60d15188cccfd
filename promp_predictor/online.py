"""The online path, without ROS: validate and segment wrist poses, hand the newest movement to a
prediction worker, and replay a bag through the same code.

Everything runs on header stamps, never on wall time, so a live stream and a bag replayed at any
rate give the same movements and the same predictions. The ROS node (``node.py``) wraps these
classes; this module must not import rclpy.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

import numpy as np

from .methods import Method, Prediction, Stream, make_method
from .model import DEFAULT_RATE_HZ, MovementModel

NS = 10**9
REJECTIONS = ("nonfinite", "stamp_zero", "stamp_duplicate", "stamp_backwards", "frame_id", "jump")
COUNTERS = (*REJECTIONS, "accepted", "resets", "gaps_filled", "gap_resets", "overlong_resets")
_INITIAL_CAPACITY = 256
# Once the hand has left the onset_distance ball, the onset is refined to the last pose within
# this fraction of it: a minimum-jerk start covers the first few millimetres slowly.
ONSET_REFINE = 0.4
_TOLERANCE_NS = 1000  # a grid time this close after a stamp still counts as reached


@dataclass(frozen=True)
class SegmenterConfig:
    """Segmentation parameters; times in s, distances in m."""

    rate_hz: float = DEFAULT_RATE_HZ  # the model's sample rate; points are put on this grid
    reset_time: float = 0.3
    reset_distance: float = 0.05
    onset_distance: float = 0.005  # see the reset rule in Segmenter
    min_points: int = 3
    max_gap: float = 0.5  # a longer gap in the stream starts a new movement
    max_speed: float = 10.0  # m/s between accepted poses; faster is a marker swap ("jump")
    frame_id: str = ""  # expected frame; "" accepts the first one seen, then requires it
    max_points: int = 3000  # a movement longer than this is reset

    def __post_init__(self) -> None:
        positive = ("rate_hz", "reset_time", "reset_distance", "max_gap", "max_speed")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.onset_distance) and self.onset_distance >= 0):
            raise ValueError(f"onset_distance must be >= 0, got {self.onset_distance!r}")
        if not 1 <= self.min_points <= self.max_points:
            raise ValueError(f"need 1 <= min_points <= max_points, got {self.min_points} and "
                             f"{self.max_points}")


class Segmenter:
    """Cuts a stream of wrist poses into movements on the model's uniform time grid.

    - Validation first: a pose with non-finite xyz, a zero stamp, the stamp of the last accepted
      pose (duplicate) or an earlier one (backwards), another frame than the expected one, or a
      jump faster than ``max_speed`` from the last accepted pose is rejected: ``push`` returns
      the reason, it is counted and the state is left untouched.
    - Grid: accepted poses are linearly interpolated onto the ``rate_hz`` grid that starts at
      the movement's first pose, so dropped frames are filled in (``gaps_filled`` counts the
      samples) and are not a reset. A gap longer than ``max_gap`` starts a new movement.
    - Reset rule (paper §4.1): the movement restarts when the hand has moved less than
      ``reset_distance`` during the last ``reset_time``: every accepted pose of the window lies
      within ``reset_distance`` of the newest, and the window really spans ``reset_time`` (its
      oldest pose is at least that old).
    - Where it restarts: the rule also fires during the first ~0.2 s of a real movement, before
      the hand has covered ``reset_distance``. So when the hand is leaving a rest position (it
      moved more in the second half of the window than in the first), the movement restarts at
      the onset: the last pose of the window within ``onset_distance`` of the rest position
      (the mean of the window's oldest third, which averages out tremor) or, once later poses
      lie outside that ball, the last pose before them within ``ONSET_REFINE`` of it, followed
      by all later poses. At rest that leaves one or two
      points (too few to predict); once the hand leaves the rest position the movement starts
      where it left, not ``reset_time`` late. When the hand is coming to rest (the end of a
      movement) it restarts at the newest pose, so a hold gives no predictions either.
    - ``movement_id`` increments when a movement that was ``ready`` after some push is
      replaced, so one id always names one append-only sequence of points; restarts of a
      movement that never became ready (at rest, every sample) keep the id.
      ``counts["resets"]`` counts the increments due to the reset rule.
    - ``ready`` also waits until ``reset_time`` of stream has been seen (since the start or the
      last long gap): before that the rule cannot tell a still hand from a movement.

    ``points()`` is a read-only view of a buffer that is only appended to; a restart moves to a
    new buffer once a view has been handed out, so earlier views never change.
    """

    def __init__(self, config: SegmenterConfig = SegmenterConfig()) -> None:
        self.config = config
        self.counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.movement_id = 0
        self.last_stamp_ns = 0
        self._frame = config.frame_id
        self._period_ns = NS / config.rate_hz
        self._reset_ns = round(config.reset_time * NS)
        self._gap_ns = round(config.max_gap * NS)
        self._hist_t: deque[int] = deque()  # accepted poses covering the reset window
        self._hist_x: deque[np.ndarray] = deque()
        self._last_x: np.ndarray | None = None
        self._armed = False
        self._buf = np.empty((_INITIAL_CAPACITY, 3))
        self._n = 0
        self._exposed = False  # a view of the buffer was handed out
        self._shown = False  # the movement was ready after a push
        self._origin_ns = 0  # stamp of the movement's first grid sample
        self._next_k = 0  # index of the next grid sample to emit

    # ----- public -----
    def push(self, stamp_ns: int, frame_id: str, xyz: Sequence[float]) -> str | None:
        """Take one pose; None if accepted, else the rejection reason (counted)."""
        stamp_ns = int(stamp_ns)
        p = np.asarray(xyz, dtype=float).reshape(3)
        reason = self._check(stamp_ns, frame_id, p)
        if reason is not None:
            self.counts[reason] += 1
            return reason
        self.counts["accepted"] += 1
        if not self._frame:
            self._frame = frame_id
        p = p.copy()
        if self._last_x is None or stamp_ns - self.last_stamp_ns > self._gap_ns:
            if self._last_x is not None:
                self.counts["gap_resets"] += 1
            self._hist_t.clear()
            self._hist_x.clear()
            self._armed = False
            self._restart(stamp_ns, p, None)
        else:
            self._extend(self.last_stamp_ns, self._last_x, stamp_ns, p, count=True)
        self._hist_t.append(stamp_ns)
        self._hist_x.append(p)
        self.last_stamp_ns, self._last_x = stamp_ns, p
        self._rest_rule(stamp_ns, p)
        if self._n > self.config.max_points:
            self._restart(stamp_ns, p, "overlong_resets")
        self._shown = self._shown or self.ready
        return None

    def points(self) -> np.ndarray:
        """The current movement's grid samples (n, 3), read-only; later pushes never change it."""
        view = self._buf[: self._n]
        view.flags.writeable = False
        self._exposed = True
        return view

    def __len__(self) -> int:
        return self._n

    @property
    def ready(self) -> bool:
        """Enough points to predict (and the reset rule has seen ``reset_time`` of stream)."""
        return self._armed and self._n >= self.config.min_points

    # ----- internals -----
    def _check(self, stamp_ns: int, frame_id: str, p: np.ndarray) -> str | None:
        if not np.all(np.isfinite(p)):
            return "nonfinite"
        if stamp_ns <= 0:
            return "stamp_zero"
        if self._last_x is not None:
            if stamp_ns == self.last_stamp_ns:
                return "stamp_duplicate"
            if stamp_ns < self.last_stamp_ns:
                return "stamp_backwards"
        if self._frame and frame_id != self._frame:
            return "frame_id"
        if self._last_x is not None:
            dt = (stamp_ns - self.last_stamp_ns) / NS
            if float(np.linalg.norm(p - self._last_x)) > self.config.max_speed * dt:
                return "jump"
        return None

    def _append(self, p: np.ndarray) -> None:
        if self._n == len(self._buf):
            grown = np.empty((2 * len(self._buf), 3))
            grown[: self._n] = self._buf[: self._n]
            self._buf = grown  # views of the old buffer keep it, unchanged
        self._buf[self._n] = p
        self._n += 1

    def _extend(self, t0_ns: int, p0: np.ndarray, t1_ns: int, p1: np.ndarray,
                count: bool) -> None:
        """Emit the grid samples in (t0, t1], interpolated between poses p0 and p1."""
        a, b = t0_ns - self._origin_ns, t1_ns - self._origin_ns
        emitted = 0
        while self._next_k * self._period_ns <= b + _TOLERANCE_NS:
            w = (self._next_k * self._period_ns - a) / (b - a)
            self._append(p1 if w >= 1.0 else p0 + w * (p1 - p0))
            self._next_k += 1
            emitted += 1
        if count and b - a > 1.5 * self._period_ns and emitted > 1:
            self.counts["gaps_filled"] += emitted - 1

    def _restart(self, stamp_ns: int, p: np.ndarray, counter: str | None) -> None:
        """Start a new movement at the pose (stamp_ns, p)."""
        if counter is not None:
            self.counts[counter] += 1
        if self._shown:
            self.movement_id += 1
            self._shown = False
        if self._exposed:
            self._buf = np.empty((_INITIAL_CAPACITY, 3))
            self._exposed = False
        self._n = 0
        self._origin_ns = stamp_ns
        self._append(p)
        self._next_k = 1

    def _rest_rule(self, stamp_ns: int, p: np.ndarray) -> None:
        boundary = stamp_ns - self._reset_ns
        while len(self._hist_t) > 1 and self._hist_t[1] <= boundary:
            self._hist_t.popleft()
            self._hist_x.popleft()
        if self._hist_t[0] > boundary:
            return  # the window does not span reset_time yet
        self._armed = True
        window = np.array(self._hist_x)
        if np.max(np.sum((window - p) ** 2, axis=1)) > self.config.reset_distance**2:
            return
        j = len(window) - 1
        left = False
        if self._leaving(window):
            rest = window[: max(1, len(window) // 3)].mean(axis=0)  # tremor averaged out
            dist2 = np.sum((window - rest) ** 2, axis=1)
            near_rest = np.flatnonzero(dist2 <= self.config.onset_distance**2)
            if len(near_rest):
                j = int(near_rest[-1])
            left = j < len(window) - 1
            if left:  # the hand has left: look back to where it really started
                inner = ONSET_REFINE * self.config.onset_distance
                closer = np.flatnonzero(dist2[: j + 1] <= inner**2)
                if len(closer):
                    j = int(closer[-1])
        if self._hist_t[j] == self._origin_ns or (left and self._hist_t[j] > self._origin_ns):
            # The movement already starts there, or earlier: an onset estimate that jitters
            # later by a sample or two must not restart (and re-feed) a movement under way.
            return
        self._restart(self._hist_t[j], self._hist_x[j], "resets" if self._shown else None)
        for i in range(j + 1, len(self._hist_t)):
            self._extend(self._hist_t[i - 1], self._hist_x[i - 1], self._hist_t[i],
                         self._hist_x[i], count=False)

    def _leaving(self, window: np.ndarray) -> bool:
        """Whether the hand moved more in the window's second half than in its first: it is
        leaving a rest position, not coming to rest at the end of a movement."""
        t = self._hist_t
        mid = min(len(t) - 1, max(1, int(np.searchsorted(np.array(t), (t[0] + t[-1]) / 2))))
        return bool(np.linalg.norm(window[-1] - window[mid])
                    > np.linalg.norm(window[mid] - window[0]))


@dataclass(frozen=True)
class Snapshot:
    """What the prediction worker needs: the movement so far and how to classify it."""

    movement_id: int
    points: np.ndarray
    stamp_ns: int  # header stamp of the newest pose in points
    method: Method
    threshold: float


@dataclass
class _Entry:
    movement_id: int
    stream: Stream
    first: np.ndarray


class Predictor:
    """Worker side: one method stream per (movement, method), fed only the samples it has not
    seen, so the default method costs O(new samples) per prediction. Streams of older movements
    are dropped; at most ``max_methods`` methods are kept. Not thread-safe: one worker."""

    def __init__(self, max_methods: int = 4) -> None:
        self._entries: OrderedDict[Method, _Entry] = OrderedDict()
        self._max_methods = max_methods

    def retain(self, method: Method) -> None:
        """Drop the streams of every method but ``method`` (e.g. after a model swap), so that
        nothing keeps a swapped-out model alive."""
        for other in [m for m in self._entries if m is not method]:
            del self._entries[other]

    def predict(self, snap: Snapshot) -> Prediction:
        """The prediction for ``snap.points`` with ``snap.method``; sets the method's threshold
        to ``snap.threshold``. A snapshot whose points do not extend what its movement's stream
        has seen (shorter, or another first point) gets a fresh stream."""
        points = snap.points
        if len(points) == 0:
            raise ValueError("a snapshot needs at least one point")
        method = snap.method
        entry = self._entries.get(method)
        if (entry is None or entry.movement_id != snap.movement_id
                or len(points) < len(entry.stream) or not np.array_equal(points[0], entry.first)):
            entry = _Entry(snap.movement_id, method.new_stream(), np.array(points[0]))
            self._entries[method] = entry
        self._entries.move_to_end(method)
        while len(self._entries) > self._max_methods:
            self._entries.popitem(last=False)
        if len(points) > len(entry.stream):
            entry.stream.extend(points[len(entry.stream):])
        if not 0.0 <= snap.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {snap.threshold}")
        method.threshold = snap.threshold
        return entry.stream.predict()


class LatestSlot:
    """Latest-wins, thread-safe hand-off of snapshots from the pose callback to the worker.

    It holds the newest ``depth`` untaken snapshots and drops the oldest beyond them, so the
    worker is never more than ``depth`` snapshots behind and nothing queues without bound. With
    ``depth`` 2 a burst of two poses (a late packet, then its successor) still gets a prediction
    each; with 1 the worker always takes the very newest.

    With ``max_wait_s``, snapshots beyond ``depth`` are kept too, as long as they have waited
    less than that (up to ``capacity``): a burst after a stall of the process (poses queued in
    DDS while the machine was busy, arriving at once) is classified in full when the worker
    drains it within ``max_wait_s``, while a worker that cannot keep up at all (too high an input
    rate, too slow a method) still sees snapshots at most ``max_wait_s`` old beyond the newest
    ``depth``.
    """

    def __init__(self, depth: int = 1, max_wait_s: float | None = None,
                 capacity: int = 256) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        if max_wait_s is not None and not max_wait_s > 0:
            raise ValueError(f"max_wait_s must be > 0, got {max_wait_s}")
        self._cond = threading.Condition()
        self._pending: deque[tuple[float, Snapshot]] = deque()
        self._depth = depth
        self._max_wait = max_wait_s
        self._capacity = depth if max_wait_s is None else max(depth, capacity)
        self._closed = False
        self.overwritten = 0

    def put(self, snap: Snapshot) -> None:
        """Offer ``snap``; beyond ``depth`` untaken ones (``capacity`` with ``max_wait_s``) the
        oldest is dropped (counted in ``overwritten``)."""
        with self._cond:
            self._pending.append((time.monotonic(), snap))
            if len(self._pending) > self._capacity:
                self._pending.popleft()
                self.overwritten += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> Snapshot | None:
        """The oldest untaken snapshot still worth taking, waiting up to ``timeout`` s; None on
        timeout or once closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._pending or self._closed, timeout)
            if self._closed or not self._pending:
                return None
            if self._max_wait is not None:
                stale = time.monotonic() - self._max_wait
                while len(self._pending) > self._depth and self._pending[0][0] < stale:
                    self._pending.popleft()
                    self.overwritten += 1
            return self._pending.popleft()[1]

    def close(self) -> None:
        """Wake every waiting ``take``; from now on it returns None."""
        with self._cond:
            self._closed = True
            self._pending.clear()
            self._cond.notify_all()


@dataclass(frozen=True)
class OnlinePrediction:
    """One prediction of the online path and the movement state it was made from."""

    stamp_ns: int
    movement_id: int
    n_points: int
    prediction: Prediction


def run_stream(
    poses: Iterable[tuple[int, str, Sequence[float]]],
    method: Method,
    config: SegmenterConfig,
    threshold: float,
    latencies_ms: list[float] | None = None,
) -> tuple[list[OnlinePrediction], Segmenter]:
    """Segment (stamp ns, frame, xyz) poses and predict after every accepted pose once ready.

    Deterministic. If ``latencies_ms`` is given, the compute time of each prediction (wall
    clock, ms) is appended to it; it does not affect the results.
    """
    segmenter, predictor = Segmenter(config), Predictor()
    out: list[OnlinePrediction] = []
    for stamp, frame, xyz in poses:
        if segmenter.push(stamp, frame, xyz) is not None or not segmenter.ready:
            continue
        start = time.perf_counter()
        snap = Snapshot(segmenter.movement_id, segmenter.points(), segmenter.last_stamp_ns,
                        method, threshold)
        prediction = predictor.predict(snap)
        if latencies_ms is not None:
            latencies_ms.append(1e3 * (time.perf_counter() - start))
        out.append(OnlinePrediction(snap.stamp_ns, snap.movement_id, len(snap.points),
                                    prediction))
    return out, segmenter


# ----- parameters -----
SEGMENTER_PARAMS = tuple(f.name for f in fields(SegmenterConfig) if f.name != "rate_hz")
"""The parameters that make a SegmenterConfig (its ``rate_hz`` comes from the model)."""
DEFAULT_PARAMS: dict = {"model_path": "", "method": "default", "threshold": 0.8,
                        **{name: getattr(SegmenterConfig(), name) for name in SEGMENTER_PARAMS}}


def _check_params(params: dict, where: str, extra_keys: Iterable[str] = ()) -> dict:
    """``params`` over the defaults, with unknown keys and wrong types reported."""
    extra = set(extra_keys)
    unknown = sorted(set(params) - set(DEFAULT_PARAMS) - extra)
    if unknown:
        raise ValueError(f"{where}: unknown parameter(s) {', '.join(unknown)}; known: "
                         f"{', '.join([*DEFAULT_PARAMS, *sorted(extra)])}")
    out = dict(DEFAULT_PARAMS)
    for key, value in params.items():
        default = DEFAULT_PARAMS.get(key)
        if key in DEFAULT_PARAMS:
            if isinstance(default, str):
                ok = isinstance(value, str)
            elif isinstance(default, int):
                ok = isinstance(value, int) and not isinstance(value, bool)
            else:
                ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not ok:
                raise ValueError(f"{where}: parameter {key} must be a "
                                 f"{type(default).__name__}, got {value!r}")
            if isinstance(default, float):
                value = float(value)
        out[key] = value
    if not 0.0 <= out["threshold"] <= 1.0:
        raise ValueError(f"{where}: threshold must be in [0, 1], got {out['threshold']}")
    return out


def load_model(model_path: str | Path | None) -> tuple[str, MovementModel]:
    """The model file ``model_path`` (None or "": the demo model shipped in the package) and
    the path it was read from. Raises ModelError."""
    if model_path:
        path = str(Path(model_path).expanduser())
        return path, MovementModel.load(path)
    with resources.as_file(resources.files(__package__) / "data" / "demo_model.npz") as real:
        return str(real), MovementModel.load(real)


def segmenter_config(params: dict, rate_hz: float) -> SegmenterConfig:
    """The SegmenterConfig of checked parameters, on the model's ``rate_hz`` grid."""
    return SegmenterConfig(rate_hz=rate_hz, **{k: params[k] for k in SEGMENTER_PARAMS})


def load_params(path: str | Path | None, node_name: str = "promp_predictor",
                extra_keys: Iterable[str] = ()) -> dict:
    """Parameters from a ROS parameter file (``node_name: ros__parameters: {...}``; the ``/**``
    wildcard and ``/node_name`` keys count too, the node's own entry winning), over
    ``DEFAULT_PARAMS``. None gives the defaults. ``extra_keys`` are accepted as they are (the
    node's own parameters); any other unknown key is an error naming the file.
    """
    if path is None:
        return dict(DEFAULT_PARAMS)
    import yaml  # only needed here

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read parameter file: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of node names, got {type(data).__name__}")
    params: dict = {}
    for key in ("/**", f"/{node_name}", node_name):
        if key not in data:
            continue
        entry = data[key]
        inner = entry.get("ros__parameters") if isinstance(entry, dict) else None
        if not isinstance(inner, dict) or set(entry) != {"ros__parameters"}:
            raise ValueError(f"{path}: {key!r} must hold exactly a 'ros__parameters' mapping")
        params.update(inner)
    return _check_params(params, str(path), extra_keys)


def stream_bag(bag_path: str | Path, model_path: str | Path | None,
               params: dict | None = None) -> dict:
    """Replay a bag through the online path and score it: ``report.online_report`` plus
    ``bag``, ``model``, ``method``, ``threshold`` and the segmenter ``counts``.

    ``model_path`` None or "" falls back to ``params["model_path"]``, then to the demo model
    shipped in the package. Latencies are the compute time per prediction on this machine.
    """
    from .bagfile import labelled_segments, read_bag
    from .report import online_report

    checked = _check_params(dict(params or {}), "stream_bag parameters")
    path, model = load_model(model_path or checked["model_path"])
    bag = read_bag(bag_path)
    segments = labelled_segments(bag)
    method = make_method(checked["method"], model)
    latencies: list[float] = []
    predictions, segmenter = run_stream(
        ((p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses), method,
        segmenter_config(checked, model.rate_hz), checked["threshold"], latencies)
    report = online_report(model.classes, segments,
                           [(o.stamp_ns, o.prediction.label) for o in predictions], latencies)
    return {**report, "bag": str(bag_path), "model": path, "method": checked["method"],
            "threshold": checked["threshold"], "counts": dict(segmenter.counts)}
