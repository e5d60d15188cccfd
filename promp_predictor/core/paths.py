"""Time-free evidence for ``default``: the partial path against the demonstrations' paths, compared
at equal distances from the start.

A new person moves at a speed of their own, and their time course differs from the
demonstrators' (a slow onset, a long approach, a dwell), so that the phase counted in time is
wrong early on; where the hand goes as a function of how far it has come differs less. For every
demonstration ``PathIndex`` keeps the start-relative position and the speed at which the hand
was first ``g * RADIUS_STEP_M`` from its start (g = 0, 1, 2, ...): its *path record*. A movement
that has come ``r`` from its start (its record reaches ``g``) is compared with each demonstration at
``N_RADII`` radii up to ``r`` (or up to the demonstration's own reach, if shorter):

    D = var_k(log speed ratio) + DIRECTION_WEIGHT * sum_k |y_k - y'_k|^2 / (r^2 + R0^2)

the shape of the speed profile over the distance travelled (whatever the overall speed) and the
direction error at equal radii. A class's distance is its nearest demonstration's. How much it
counts is learned at training time (``calibration.py``) and applied in ``methods/posterior.py``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from promp_predictor.constants import MAX_REACH_M

RADIUS_STEP_M = 0.002  # the records' radial grid
MAX_ROWS = round(MAX_REACH_M / RADIUS_STEP_M)  # a record stops growing there (no hand reaches on)
N_RADII = 10  # radii compared, evenly spaced up to the distance travelled
SPEED_LAG_S = 0.06  # speed = distance over this lag (causal: the same online and in training)
SPEED_FLOOR_M_S = 1e-3  # added to speeds before their log
DIRECTION_FLOOR_M = 0.01  # R0: direction errors count less while the hand is this close to start
DIRECTION_WEIGHT = 0.3


def _record_top(reach: float | np.ndarray) -> int | np.ndarray:
    """The last row of a record that has come ``reach`` from its start: at most ``MAX_ROWS``
    (of each, for an array)."""
    if isinstance(reach, np.ndarray):
        return (np.minimum(reach, MAX_REACH_M) / RADIUS_STEP_M + 1e-9).astype(np.int64)
    return int(min(reach, MAX_REACH_M) / RADIUS_STEP_M + 1e-9)


class PathRecorder:
    """The path record of one movement, built sample by sample (same result in any chunking)."""

    def __init__(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        self.lag = max(1, round(SPEED_LAG_S * rate_hz))
        self.count = 0
        self.speed = 0.0  # the newest sample's speed (m/s) and the highest so far
        self.peak_speed = 0.0
        self.origin = np.zeros(3)
        self.reach = 0.0
        self._recent = np.empty((0, 3))  # the last ``lag`` samples, for the speed
        # The newest sample's displacement over the lag (from the first while fewer are held).
        self._heading = (0.0, 0.0, 0.0)
        self._positions = np.zeros((64, 3))  # grown by doubling; the first ``size`` rows hold
        self._log_speeds = np.zeros(64)  # the record (log speeds, see ``log_speed``)
        self.size = 0
        # (index, size, its distances) of the last PathIndex.distances of this record
        self.distances_cache: tuple[PathIndex, int, np.ndarray] | None = None

    def extend(self, points: np.ndarray) -> None:
        """Fold in absolute samples (k, 3)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(points) == 0:
            return
        if self.count == 0:
            self.origin = points[0].copy()
            self._append(np.zeros((1, 3)), log_speed(np.zeros(1)))
        if len(points) == 1 and len(self._recent) == self.lag:
            self._extend_one(points[0])
            return
        window = np.concatenate([self._recent, points])
        k = len(self._recent)
        back = np.maximum(np.arange(k, len(window)) - self.lag, 0)
        speeds = np.sqrt(((window[k:] - window[back]) ** 2).sum(axis=1)) * self.rate_hz / self.lag
        rel = points - self.origin
        running = np.maximum.accumulate(
            np.maximum(np.sqrt((rel**2).sum(axis=1)), self.reach))
        top = _record_top(running[-1])
        if top >= self.size:
            radii = np.arange(self.size, top + 1) * RADIUS_STEP_M
            idx = np.minimum(np.searchsorted(running, radii - 1e-12), len(running) - 1)
            self._append(rel[idx], log_speed(speeds[idx]))
        self.reach = float(running[-1])
        self.speed = float(speeds[-1])
        self._heading = tuple((window[-1] - window[back[-1]]).tolist())
        self.peak_speed = max(self.peak_speed, float(speeds.max()))
        self.count += len(points)
        self._recent = window[-self.lag:].copy()

    def _extend_one(self, point: np.ndarray) -> None:
        """``extend`` of one sample once ``lag`` samples are held: the same numbers, in floats
        (the online case, one call per pose)."""
        x, y, z = point.tolist()
        bx, by, bz = self._recent[0].tolist()
        ox, oy, oz = self.origin.tolist()
        speed = math.sqrt((x - bx) ** 2 + (y - by) ** 2 + (z - bz) ** 2) * self.rate_hz / self.lag
        self.speed = speed
        self._heading = (x - bx, y - by, z - bz)
        self.peak_speed = max(self.peak_speed, speed)
        rel = (x - ox, y - oy, z - oz)
        self.reach = max(self.reach, math.sqrt(rel[0] ** 2 + rel[1] ** 2 + rel[2] ** 2))
        top = _record_top(self.reach)
        if top >= self.size:
            n = top + 1 - self.size
            self._append(np.tile(rel, (n, 1)), np.full(n, math.log(speed + SPEED_FLOOR_M_S)))
        self.count += 1
        self._recent[:-1] = self._recent[1:]
        self._recent[-1] = point

    def _append(self, positions: np.ndarray, log_speeds: np.ndarray) -> None:
        end = self.size + len(positions)
        if end > len(self._positions):  # the rows past ``size`` are never read
            capacity = max(end, 2 * len(self._positions))
            grown, grown_speeds = np.empty((capacity, 3)), np.empty(capacity)
            grown[:self.size], grown_speeds[:self.size] = self.positions, self.log_speeds
            self._positions, self._log_speeds = grown, grown_speeds
        self._positions[self.size:end] = positions
        self._log_speeds[self.size:end] = log_speeds
        self.size = end

    @property
    def velocity(self) -> np.ndarray:
        """The newest sample's velocity (m/s, 3,): its displacement over the speed's lag."""
        span = min(self.lag, max(self.count - 1, 1))
        return np.array(self._heading) * (self.rate_hz / span)

    @property
    def arrival(self) -> float:
        """``1 - speed / peak speed``: 0 at full speed, towards 1 as the hand comes to rest after
        having moved (0 before it has)."""
        return 1.0 - self.speed / self.peak_speed if self.peak_speed > 0.0 else 0.0

    @property
    def newest(self) -> np.ndarray:
        """The newest sample (absolute)."""
        if self.count == 0:
            raise ValueError("no samples recorded")
        return self._recent[-1]

    @property
    def rest_point(self) -> np.ndarray:
        """Where the hand will come to rest if it goes on as it heads now and its speed falls as
        a minimum-jerk reach's does: past the peak speed the arrival ``a`` gives the reach's
        phase ``τ`` (``v / v_peak = 16 τ² (1 - τ)²``) and so the share ``s(τ)`` of the distance
        covered; the hand is ``r`` from its start, so it has ``r (1 / s - 1)`` to go. The newest
        sample itself once at rest (``a = 1``); ``r`` ahead at and before the peak (``a = 0``:
        at least as far again)."""
        x, y, z = self.newest.tolist()
        hx, hy, hz = self._heading
        norm = math.sqrt(hx * hx + hy * hy + hz * hz)
        if norm == 0.0:
            return np.array([x, y, z])
        tau = 0.5 * (1.0 + math.sqrt(1.0 - math.sqrt(min(max(1.0 - self.arrival, 0.0), 1.0))))
        share = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        ox, oy, oz = self.origin.tolist()
        ahead = math.sqrt((x - ox) ** 2 + (y - oy) ** 2 + (z - oz) ** 2) * (1.0 / share - 1.0)
        k = ahead / norm
        return np.array([x + k * hx, y + k * hy, z + k * hz])

    @property
    def positions(self) -> np.ndarray:
        """(g + 1, 3): where the hand first was g' * RADIUS_STEP_M from the start, g' = 0..g."""
        return self._positions[: self.size]

    @property
    def log_speeds(self) -> np.ndarray:
        """(g + 1,): ``log_speed`` of its speed there."""
        return self._log_speeds[: self.size]


def no_distances(n_classes: int) -> np.ndarray:
    """Zeros (C,), read-only as ``PathIndex.distances`` gives them (one type for numba)."""
    out = np.zeros(n_classes)
    out.flags.writeable = False
    return out


def prefix_reach(x: np.ndarray, first: int = 1) -> np.ndarray:
    """The reach (largest distance from the first sample, m) of every prefix of ``x`` (n, 3) of
    at least ``first`` samples, as ``PathRecorder.reach`` gives it sample by sample."""
    rel = np.asarray(x, dtype=float).reshape(-1, 3) - x[0]
    return np.maximum.accumulate(np.sqrt((rel**2).sum(axis=1)))[first - 1:]


def log_speed(speed: np.ndarray) -> np.ndarray:
    """``log(speed + SPEED_FLOOR_M_S)``, speed in m/s: what the records keep."""
    return np.log(np.asarray(speed) + SPEED_FLOOR_M_S)


def record(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The path record (positions, log speeds) of a whole movement (n, 3)."""
    recorder = PathRecorder(rate_hz)
    recorder.extend(x)
    return recorder.positions, recorder.log_speeds


@dataclass(frozen=True)
class PathIndex:
    """The demonstrations' path records, padded to one length: positions (J, G, 3), log speeds
    (J, G), the last grid index each reaches (J,) and each one's class index (J,)."""

    positions: np.ndarray
    log_speeds: np.ndarray
    reach: np.ndarray
    labels: np.ndarray
    n_classes: int

    @classmethod
    def fit(cls, trajectories: Sequence[np.ndarray], labels: Sequence[int], n_classes: int,
            rate_hz: float) -> PathIndex:
        records = [record(x, rate_hz) for x in trajectories]
        size = max(len(s) for _, s in records)
        positions = np.zeros((len(records), size, 3), dtype=np.float32)
        log_speeds = np.zeros((len(records), size), dtype=np.float32)
        for j, (p, s) in enumerate(records):
            positions[j, : len(s)], positions[j, len(s):] = p, p[-1]
            log_speeds[j, : len(s)], log_speeds[j, len(s):] = s, s[-1]
        reach = np.array([len(s) - 1 for _, s in records])
        return cls(positions, log_speeds, reach, np.asarray(labels, dtype=int), int(n_classes))

    def distances(self, recorder: PathRecorder) -> np.ndarray:
        """``D`` (module docstring) of each class to the movement recorded so far: (C,),
        read-only; zeros before the hand has come one grid step from its start. Incremental:
        ``D`` depends on the record alone, whose rows are only ever appended, so while it has
        not grown (the hand has not come another grid step further) the last result is it."""
        g_now = recorder.size - 1
        if g_now < 1:
            return no_distances(self.n_classes)
        cached = recorder.distances_cache
        if cached is not None and cached[0] is self and cached[1] == recorder.size:
            return cached[2]
        out = self._distances_of(recorder, np.array([recorder.size]))[0]
        out.flags.writeable = False
        recorder.distances_cache = (self, recorder.size, out)
        return out

    def prefix_distances(self, x: np.ndarray, rate_hz: float, first: int
                         ) -> tuple[np.ndarray, np.ndarray]:
        """The reach and ``distances`` of every prefix of the movement ``x`` (n, 3) of at
        least ``first`` samples: (n - first + 1,) and (n - first + 1, C), as a recorder fed
        sample by sample gives them. The record of a prefix is the first rows of the whole
        movement's (it only grows, and is the same in any chunking): one pass and one
        compiled loop instead of a recorder and a call per sample."""
        x = np.asarray(x, dtype=float).reshape(-1, 3)
        recorder = PathRecorder(rate_hz)
        recorder.extend(x)
        reach = prefix_reach(x, first)
        sizes = _record_top(reach) + 1
        return reach, self._distances_of(recorder, sizes)

    def _distances_of(self, recorder: PathRecorder, sizes: np.ndarray) -> np.ndarray:
        """``distances`` of the first ``sizes[i]`` rows of ``recorder``'s record, for each i
        (non-decreasing): (len(sizes), C)."""
        reach, labels, log_speeds, positions = self._by_reach
        return _prefix_class_distances(recorder.positions, recorder.log_speeds, sizes,
                                       positions, log_speeds, reach, labels, self.n_classes)

    @cached_property
    def _by_reach(self) -> tuple[np.ndarray, ...]:
        """The records as the compiled loop reads them: the demonstrations by their reach,
        furthest first, their reach (J,), labels (J,), log speeds (G, J) and positions
        (G, 3, J) (the demonstrations last: one row holds all of them)."""
        order = np.argsort(-self.reach, kind="stable")
        return (np.ascontiguousarray(self.reach[order], dtype=np.int64),
                np.ascontiguousarray(self.labels[order], dtype=np.int64),
                np.ascontiguousarray(self.log_speeds[order].T),
                np.ascontiguousarray(self.positions[order].transpose(1, 2, 0)))

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"path_positions": self.positions, "path_log_speeds": self.log_speeds,
                "path_reach": self.reach, "path_labels": self.labels,
                "path_step_m": np.array(RADIUS_STEP_M)}

    @classmethod
    def from_arrays(cls, data: dict, n_classes: int) -> PathIndex:
        """From a model file's fields; ValueError names the field that does not fit."""
        positions, speeds = data["path_positions"], data["path_log_speeds"]
        reach, labels = data["path_reach"].astype(int), data["path_labels"].astype(int)
        j = len(labels)
        if positions.ndim != 3 or positions.shape[0] != j or positions.shape[2] != 3:
            raise ValueError(f"field 'path_positions' has shape {positions.shape}")
        if speeds.shape != positions.shape[:2] or reach.shape != (j,):
            raise ValueError("field 'path_log_speeds' or 'path_reach' does not match "
                             "'path_positions'")
        if j and (labels.min() < 0 or labels.max() >= n_classes or reach.min() < 0
                  or reach.max() >= positions.shape[1]):
            raise ValueError("field 'path_labels' or 'path_reach' is out of range")
        if float(data["path_step_m"]) != RADIUS_STEP_M:
            raise ValueError(f"field 'path_step_m' is {float(data['path_step_m'])}, this code "
                             f"uses {RADIUS_STEP_M}")
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(speeds))):
            raise ValueError("field 'path_positions' or 'path_log_speeds' holds non-finite "
                             "values")
        return cls(positions, speeds, reach, labels, n_classes)


@njit(cache=True, nogil=True)
def _radii(g, idx):  # pragma: no cover - compiled
    """The ``N_RADII`` grid indices compared up to ``g`` grid steps, into ``idx``."""
    for k in range(N_RADII):
        idx[k] = max(1, int(np.rint(g * (k + 1) / N_RADII)))


@njit(cache=True, nogil=True)
def _distances_at(q_pos, q_log_speed, g, idx, positions, log_speeds, lo, hi, out
                  ):  # pragma: no cover - compiled
    """``D`` (module docstring) at ``g`` grid steps (radii ``idx``) of the record to each
    demonstration j in lo..hi-1 (positions (G, 3, J), log speeds (G, J)), into ``out[j]``: the
    variance of the log speed ratios plus the weighted direction error. All of them at once,
    each in the same operations as alone."""
    mean = np.zeros(hi)
    shape = np.zeros(hi)
    direction = np.zeros(hi)
    for k in range(N_RADII):
        q, row = q_log_speed[idx[k]], log_speeds[idx[k]]
        for j in range(lo, hi):
            mean[j] += q - row[j]
    for j in range(lo, hi):
        mean[j] /= N_RADII
    for k in range(N_RADII):
        q, row = q_log_speed[idx[k]], log_speeds[idx[k]]
        for j in range(lo, hi):
            e = q - row[j] - mean[j]
            shape[j] += e * e
        for a in range(3):
            q, row = q_pos[idx[k], a], positions[idx[k], a]
            for j in range(lo, hi):
                d = q - row[j]
                direction[j] += d * d
    r = g * RADIUS_STEP_M
    for j in range(lo, hi):
        out[j] = shape[j] / N_RADII + DIRECTION_WEIGHT * direction[j] / (
            r * r + DIRECTION_FLOOR_M**2)


@njit(cache=True, nogil=True)
def _class_minimum(values, labels, lo, hi, out):  # pragma: no cover - compiled
    """``out[c]`` lowered to the smallest of ``values[j]`` of class c, j in lo..hi-1."""
    for j in range(lo, hi):
        if values[j] < out[labels[j]]:
            out[labels[j]] = values[j]


@njit(cache=True)  # holds the GIL, as a pose's compiled calls do (gain_table._advance)
def _prefix_class_distances(q_pos, q_log_speed, sizes, positions, log_speeds, reach, labels,
                            n_classes):  # pragma: no cover - compiled
    """The class distances of the record's first ``sizes[i]`` rows, for each i (``sizes``
    non-decreasing; zeros below two rows, as ``PathIndex.distances``): for each demonstration
    j, ``D`` at min(g, reach_j) grid steps (g = sizes[i] - 1), the minimum per class. The
    demonstrations come furthest first (``PathIndex._by_reach``): those reaching g at least
    share the radii of g; past the others' reach their ``D`` no longer changes, and each is
    computed once. A size repeated from the one before is not recomputed."""
    out = np.zeros((len(sizes), n_classes))
    each = np.empty(len(reach))
    idx = np.empty(N_RADII, dtype=np.int64)
    passed = np.full(n_classes, np.inf)  # the class minimum over the demonstrations passed
    hi = len(reach)  # demonstrations 0..hi-1 reach g at least
    first = np.int64(0)  # not a literal 0: one compiled signature of the callees, not two
    for i in range(len(sizes)):
        if sizes[i] < 2:
            continue
        if i > 0 and sizes[i - 1] == sizes[i]:
            for c in range(n_classes):  # element by element: a row assignment compiles numba's
                out[i, c] = out[i - 1, c]  # shape-mismatch error path (2 s of every cold start)
            continue
        g = sizes[i] - 1
        while hi > 0 and reach[hi - 1] < g:  # the next reach passed: all that end there
            lo = hi - 1
            while lo > 0 and reach[lo - 1] == reach[hi - 1]:
                lo -= 1
            _radii(reach[lo], idx)
            _distances_at(q_pos, q_log_speed, reach[lo], idx, positions, log_speeds, lo, hi,
                          each)
            _class_minimum(each, labels, lo, hi, passed)
            hi = lo
        _radii(g, idx)
        _distances_at(q_pos, q_log_speed, g, idx, positions, log_speeds, first, hi, each)
        for c in range(n_classes):
            out[i, c] = passed[c]
        _class_minimum(each, labels, first, hi, out[i])
    return out
