"""Segmentation of a stream of wrist poses into movements on the model's time grid.

Everything runs on header stamps, never on wall time, so a live stream and a bag replayed at any
rate give the same movements. Pure core: no rclpy. The rules of ``Segmenter``:

- Validation first: a pose with non-finite xyz, a zero stamp, the stamp of the last
  accepted pose (duplicate) or one up to ``max_gap`` earlier (backwards), another frame
  than the expected one, or a jump faster than ``max_speed`` from the last accepted pose
  (within ``max_gap`` of it) is rejected: ``push`` returns the reason, it is counted and the
  state is left untouched. A pose more than ``max_gap`` after the last accepted one is not
  checked for a jump: it starts a new movement (below), so that one wild pose accepted first
  (after a start or a reset) holds up the stream for ``max_gap`` at most.
- Grid: accepted poses are linearly interpolated onto the ``rate_hz`` grid that starts at
  the movement's first pose, so dropped frames are filled in (``gaps_filled`` counts the
  samples) and are not a reset. A gap longer than ``max_gap`` starts a new movement
  (``gap_resets``).
- Time reset: a stamp more than ``max_gap`` *earlier* than the last accepted one (a bag
  played again or looped, a clock set back, a simulation reset) is not rejected: a new
  movement starts from that pose, as after a long gap, counted in ``time_resets``. A
  smaller step back (jitter, a late packet) is rejected as ``stamp_backwards``.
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
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.model import DEFAULT_RATE_HZ, median_rate
from promp_predictor.core.params import PARAMS, check_values
from promp_predictor.online.passes import is_time_reset, unusable

REJECTIONS = ("nonfinite", "stamp_zero", "stamp_duplicate", "stamp_backwards", "frame_id", "jump")
COUNTERS = (*REJECTIONS, "accepted", "resets", "gaps_filled", "gap_resets", "time_resets",
            "overlong_resets")
_INITIAL_CAPACITY = 256
RATE_STEPS = 64  # intervals between accepted poses that the stamp rate is the median of
# Once the hand has left the onset_distance ball, the onset is refined to the last pose within
# this fraction of it: a minimum-jerk start covers the first few millimetres slowly.
ONSET_REFINE = 0.4
_TOLERANCE_NS = 1000  # a grid time this close after a stamp still counts as reached


def _default(name: str):
    return PARAMS[name].default


@dataclass(frozen=True)
class SegmenterConfig:
    """Segmentation parameters; times in s, distances in m. Defaults, ranges and meanings are
    those of ``params.PARAMS``; ``rate_hz`` is the model's sample rate (points are put on this
    grid)."""

    rate_hz: float = DEFAULT_RATE_HZ
    reset_time: float = _default("reset_time")
    reset_distance: float = _default("reset_distance")
    onset_distance: float = _default("onset_distance")  # see the reset rule in Segmenter
    min_points: int = _default("min_points")
    max_gap: float = _default("max_gap")  # a longer gap (either way in time) starts anew
    max_speed: float = _default("max_speed")  # m/s between accepted poses; faster: a "jump"
    frame_id: str = _default("frame_id")  # "" accepts the first one seen, then requires it
    max_points: int = _default("max_points")  # a movement longer than this is reset

    def __post_init__(self) -> None:
        rate = self.rate_hz
        if isinstance(rate, bool) or not (isinstance(rate, int | float) and math.isfinite(rate)
                                          and rate > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate!r}")
        reason = check_values({name: getattr(self, name) for name in SEGMENTER_PARAMS})
        if reason:
            raise ValueError(reason)


SEGMENTER_PARAMS = tuple(f.name for f in fields(SegmenterConfig) if f.name != "rate_hz")
"""The parameters that make a SegmenterConfig (its ``rate_hz`` comes from the model)."""


def segmenter_config(params: dict, rate_hz: float) -> SegmenterConfig:
    """The SegmenterConfig of checked parameters, on the model's ``rate_hz`` grid."""
    return SegmenterConfig(rate_hz=rate_hz, **{k: params[k] for k in SEGMENTER_PARAMS})


class _Rows:
    """The positions of the reset window's poses, oldest first, in one array that only grows:
    the window is a view of it (the very numbers an array made of them would hold, without
    making one at every pose: 150 poses at 500 Hz)."""

    def __init__(self) -> None:
        self._buf = np.empty((64, 3))
        self._start = self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    def __getitem__(self, i: int) -> np.ndarray:
        if not 0 <= i < len(self):
            raise IndexError(i)
        return self._buf[self._start + i]

    def clear(self) -> None:
        self._start = self._end = 0

    def popleft(self) -> None:
        self._start += 1

    def append(self, p: np.ndarray) -> None:
        if self._end == len(self._buf):  # move the window to the front, in a larger one if full
            n = len(self)
            buf = np.empty((2 * len(self._buf), 3)) if 2 * n > len(self._buf) else self._buf
            buf[:n] = self._buf[self._start:self._end]
            self._buf, self._start, self._end = buf, 0, n
        self._buf[self._end] = p
        self._end += 1

    def view(self) -> np.ndarray:
        return self._buf[self._start:self._end]


class Segmenter:
    """Cuts a stream of wrist poses into movements on the model's uniform time grid (the rules:
    the module docstring). ``points()`` is a read-only view of a buffer that is only appended
    to; a restart moves to a new buffer once a view has been handed out (they never change)."""

    def __init__(self, config: SegmenterConfig = SegmenterConfig()) -> None:
        self.counts: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self.movement_id = 0
        self._configure(config)

    def reconfigure(self, config: SegmenterConfig) -> None:
        """Use ``config`` from the next pose on. The movement under way is dropped and the
        stream starts afresh (as at start-up: any stamp and, with ``frame_id`` "", any frame);
        the counters carry on and the next movement gets a new ``movement_id``."""
        self.movement_id += 1
        self._configure(config)

    def _configure(self, config: SegmenterConfig) -> None:
        self.config = config
        self.last_stamp_ns = 0
        self._frame = config.frame_id
        self._period_ns = NS / config.rate_hz
        self._reset_ns = round(config.reset_time * NS)
        self._gap_ns = round(config.max_gap * NS)
        self._steps: deque[int] = deque(maxlen=RATE_STEPS)  # for frame_rate_hz
        self._hist_t: deque[int] = deque()  # accepted poses covering the reset window
        self._hist_x = _Rows()
        self._last_x: np.ndarray | None = None
        self._armed = False
        self._buf = np.empty((_INITIAL_CAPACITY, 3))
        self._n = 0
        self._exposed = False  # a view of the buffer was handed out
        self._shown = False  # the movement was ready after a push
        self.start_ns = 0  # stamp of the movement's first grid sample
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
        # Accepted stamps of a movement only go forward, so the last is the latest of the pass.
        back = self._last_x is not None and is_time_reset(stamp_ns, self.last_stamp_ns,
                                                          self._gap_ns)
        if self._last_x is None or back or self._after_gap(stamp_ns):
            if self._last_x is not None:
                self.counts["time_resets" if back else "gap_resets"] += 1
            self._hist_t.clear()
            self._hist_x.clear()
            self._armed = False
            self._restart(stamp_ns, p, None)
        else:
            self._steps.append(stamp_ns - self.last_stamp_ns)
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

    @property
    def frame_id(self) -> str:
        """The frame it takes poses in (configured, else the first accepted pose's, or "")."""
        return self._frame

    @property
    def frame_rate_hz(self) -> float | None:
        """The poses' rate by their header stamps (Hz), whatever the replay speed: one over the
        median of the last ``RATE_STEPS`` intervals between accepted poses (gaps and time
        resets left out, so a sensor slower than ``1 / max_gap`` has none); None before a
        quarter of them, and again after ``reconfigure``."""
        if len(self._steps) < RATE_STEPS // 4:
            return None
        return median_rate(np.asarray(self._steps) / NS)

    @property
    def ready(self) -> bool:
        """Enough points to predict (and the reset rule has seen ``reset_time`` of stream)."""
        return self._armed and self._n >= self.config.min_points

    # ----- internals -----
    def _check(self, stamp_ns: int, frame_id: str, p: np.ndarray) -> str | None:
        reason = unusable(stamp_ns, p)
        if reason is not None:
            return reason
        if self._last_x is not None:
            if stamp_ns == self.last_stamp_ns:
                return "stamp_duplicate"
            if stamp_ns < self.last_stamp_ns and not is_time_reset(
                    stamp_ns, self.last_stamp_ns, self._gap_ns):
                return "stamp_backwards"  # further back is a time reset
        if self._frame and frame_id != self._frame:
            return "frame_id"
        if self._last_x is not None and stamp_ns > self.last_stamp_ns and not self._after_gap(
                stamp_ns):  # after a longer gap: a new movement, nothing to jump from
            dt = (stamp_ns - self.last_stamp_ns) / NS
            if float(np.linalg.norm(p - self._last_x)) > self.config.max_speed * dt:
                return "jump"
        return None

    def _after_gap(self, stamp_ns: int) -> bool:
        """Whether ``stamp_ns`` comes more than ``max_gap`` after the last accepted pose."""
        return stamp_ns - self.last_stamp_ns > self._gap_ns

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
        a, b = t0_ns - self.start_ns, t1_ns - self.start_ns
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
        self.start_ns = stamp_ns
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
        window = self._hist_x.view()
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
        if self._hist_t[j] == self.start_ns or (left and self._hist_t[j] > self.start_ns):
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
