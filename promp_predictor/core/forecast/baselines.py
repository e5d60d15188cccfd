"""The baselines a forecast is measured against, each from the observed prefix ``x`` (n, 3) at
``rate_hz``, each a ``Forecast`` without uncertainty (``covs``, ``goal_cov`` and
``arrival_interval`` None).

* ``constant_velocity``: the mean velocity of the last ``window`` samples, extrapolated. It
  never stops: its goal is NaN and its arrival NaN (the scores skip them).
* ``minimum_jerk``: a quintic from the current position and velocity (zero acceleration) to a
  given goal, at rest there after ``remaining_s``; ``minimum_jerk_to_class`` goes to a class's
  mean end point in the class's mean duration less the time elapsed.
* ``nearest_demonstration``: the rest of the demonstration whose start best matches the prefix
  (open-end DTW on start-relative positions, Euclidean cost), moved to the current position.
* ``class_mean``: a class's unconditioned mean (its relative ProMP's from the first sample), from
  the phase the elapsed time is at in the class's mean duration.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from promp_predictor.core.forecast.forecast import Forecast

if TYPE_CHECKING:
    from promp_predictor.core.model import MovementModel

DEFAULT_STEP_S = 0.05  # the baselines' time step
DEFAULT_HORIZON_S = 5.0  # how far constant velocity is extrapolated
VELOCITY_WINDOW = 5  # samples the current velocity is the mean over
MIN_REMAINING_S = 0.1  # the shortest time a minimum-jerk forecast takes to its goal
DTW_STRIDE = 2  # nearest_demonstration's DTW runs on every this many samples


def _prefix(x: np.ndarray) -> np.ndarray:
    """``x`` as a float (n, 3) array of at least one sample; ValueError otherwise."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) < 1:
        raise ValueError(f"a prefix is (n >= 1, 3) positions, got shape {x.shape}")
    return x


def _grid(duration_s: float, step_s: float) -> np.ndarray:
    """Times every ``step_s`` from 0, ending exactly at ``duration_s`` (>= 0)."""
    times = np.arange(0.0, duration_s - 1e-9, step_s)
    return np.append(times, duration_s) if len(times) else np.array([max(duration_s, 0.0)])


def velocity(x: np.ndarray, rate_hz: float, window: int = VELOCITY_WINDOW) -> np.ndarray:
    """The mean velocity (3,) (m/s) over the last ``window`` samples of ``x`` (fewer if it is
    shorter): their end-to-end displacement over their span; zero for a single sample."""
    x = _prefix(x)
    w = max(1, min(int(window), len(x)))
    if w == 1:
        return np.zeros(3)
    return (x[-1] - x[-w]) * rate_hz / (w - 1)


def constant_velocity(x: np.ndarray, rate_hz: float, horizon_s: float = DEFAULT_HORIZON_S,
                      window: int = VELOCITY_WINDOW, step_s: float = DEFAULT_STEP_S
                      ) -> Forecast:
    """The newest position moving on at the mean velocity of the last ``window`` samples, every
    ``step_s`` up to ``horizon_s``; no stop (goal and arrival NaN)."""
    x = _prefix(x)
    times = _grid(horizon_s, step_s)
    means = x[-1] + times[:, None] * velocity(x, rate_hz, window)[None, :]
    return Forecast(times, means, None, np.full(3, np.nan), None, float("nan"))


def quintic(p0: np.ndarray, v0: np.ndarray, goal: np.ndarray, duration_s: float,
            times: np.ndarray) -> np.ndarray:
    """Positions (len(times), 3) of the quintic from ``p0`` at velocity ``v0`` and zero
    acceleration to ``goal`` at rest (zero velocity and acceleration) at ``duration_s``; the goal
    from then on."""
    d, v, t = np.asarray(goal, float) - p0, np.asarray(v0, float), float(duration_s)
    c3 = (10.0 * d - 6.0 * v * t) / t**3
    c4 = (-15.0 * d + 8.0 * v * t) / t**4
    c5 = (6.0 * d - 3.0 * v * t) / t**5
    s = np.minimum(np.asarray(times, float), t)[:, None]
    return p0 + v * s + c3 * s**3 + c4 * s**4 + c5 * s**5


def minimum_jerk(x: np.ndarray, rate_hz: float, goal: np.ndarray, remaining_s: float,
                 step_s: float = DEFAULT_STEP_S) -> Forecast:
    """The minimum-jerk rest of the movement: from the newest position at the current velocity
    (``velocity``) to ``goal`` at rest in ``remaining_s`` (at least ``MIN_REMAINING_S``), every
    ``step_s``; arrival ``remaining_s``."""
    x = _prefix(x)
    goal = np.asarray(goal, dtype=float).reshape(3)
    remaining = max(float(remaining_s), MIN_REMAINING_S)
    times = _grid(remaining, step_s)
    means = quintic(x[-1], velocity(x, rate_hz), goal, remaining, times)
    return Forecast(times, means, None, goal.copy(), None, remaining)


def minimum_jerk_to_class(x: np.ndarray, rate_hz: float, model: MovementModel,
                          class_index: int, step_s: float = DEFAULT_STEP_S) -> Forecast:
    """``minimum_jerk`` to class ``class_index``'s mean end point, in its mean demonstration
    duration less the time elapsed since the first sample (at least ``MIN_REMAINING_S``)."""
    x = _prefix(x)
    elapsed = (len(x) - 1) / rate_hz
    remaining = float(np.mean(model.durations[class_index])) - elapsed
    return minimum_jerk(x, rate_hz, model.end_points[class_index], remaining, step_s)


def class_mean(x: np.ndarray, rate_hz: float, model: MovementModel, class_index: int,
               step_s: float = DEFAULT_STEP_S) -> Forecast:
    """Class ``class_index``'s unconditioned mean: its relative ProMP's mean plus ``x[0]``, from
    the phase ``min(elapsed / T, 1)`` (``T`` the class's mean duration) on, timed with ``T``,
    every ``step_s``; the goal is the mean at phase 1."""
    x = _prefix(x)
    promp = model.relative[class_index]
    duration = float(np.mean(model.durations[class_index]))
    phase = min((len(x) - 1) / rate_hz / duration, 1.0)
    remaining = (1.0 - phase) * duration
    times = _grid(remaining, step_s)
    phases = np.minimum(phase + times / duration, 1.0)
    means = promp.mean(phases) + x[0]
    goal = promp.mean(np.ones(1))[0] + x[0]
    return Forecast(times, means, None, goal, None, remaining)


def strided(n: int, stride: int) -> np.ndarray:
    """Every ``stride``-th of ``n`` indices from the first, and the last."""
    return np.unique(np.append(np.arange(0, n, stride), n - 1)).astype(np.int64)


@njit(cache=True)
def _open_end_dtw(query, points, offsets, costs, ends):  # pragma: no cover - compiled
    """Open-end DTW of ``query`` (n, 3) against each demonstration j, ``points[offsets[j]:
    offsets[j + 1]]``: both start at their first sample, the query is matched whole and the
    demonstration up to any sample. Its cost (Euclidean, summed along the warp path) into
    ``costs[j]``, the demonstration's sample the query's last is matched to into ``ends[j]``."""
    n = query.shape[0]
    longest = 0
    for j in range(len(offsets) - 1):
        longest = max(longest, offsets[j + 1] - offsets[j])
    prev = np.empty(longest)
    cur = np.empty(longest)
    for j in range(len(offsets) - 1):
        lo, length = offsets[j], offsets[j + 1] - offsets[j]
        acc = 0.0
        for b in range(length):
            dx = query[0, 0] - points[lo + b, 0]
            dy = query[0, 1] - points[lo + b, 1]
            dz = query[0, 2] - points[lo + b, 2]
            acc += np.sqrt(dx * dx + dy * dy + dz * dz)
            prev[b] = acc
        for i in range(1, n):
            for b in range(length):
                dx = query[i, 0] - points[lo + b, 0]
                dy = query[i, 1] - points[lo + b, 1]
                dz = query[i, 2] - points[lo + b, 2]
                best = prev[b]
                if b > 0:
                    best = min(best, prev[b - 1], cur[b - 1])
                cur[b] = best + np.sqrt(dx * dx + dy * dy + dz * dz)
            prev, cur = cur, prev
        best_b = 0
        for b in range(1, length):
            if prev[b] < prev[best_b]:
                best_b = b
        costs[j] = prev[best_b]
        ends[j] = best_b


class NearestDemonstration:
    """1-NN open-end DTW over ``demos`` (each (L_i, 3) at ``rate_hz``), start-relative, on every
    ``stride``-th sample of both (and their last, ``strided``); the matched sample is then the
    demonstration's nearest the newest one within a stride of the grid's match."""

    def __init__(self, demos: Sequence[np.ndarray], rate_hz: float,
                 stride: int = DTW_STRIDE) -> None:
        if len(demos) < 1:
            raise ValueError("nearest_demonstration needs at least one demonstration")
        self.rate_hz, self.stride = float(rate_hz), max(1, int(stride))
        self.relative = [d - d[0] for d in (_prefix(d) for d in demos)]
        self.grids = [strided(len(d), self.stride) for d in self.relative]
        self.points = np.ascontiguousarray(
            np.concatenate([d[g] for d, g in zip(self.relative, self.grids)]))
        self.offsets = np.concatenate([[0], np.cumsum([len(g) for g in self.grids])])

    def match(self, x: np.ndarray) -> tuple[int, int, float]:
        """The demonstration ``j`` nearest the prefix ``x``, the sample ``m`` of it matched to
        the newest one and the DTW cost (m, summed over the path's grid cells)."""
        x = _prefix(x)
        q = x - x[0]
        query = np.ascontiguousarray(q[strided(len(q), self.stride)])
        costs = np.empty(len(self.relative))
        ends = np.empty(len(self.relative), dtype=np.int64)
        _open_end_dtw(query, self.points, self.offsets, costs, ends)
        j = int(np.argmin(costs))
        demo, m0 = self.relative[j], int(self.grids[j][ends[j]])
        lo, hi = max(0, m0 - self.stride + 1), min(len(demo), m0 + self.stride)
        m = lo + int(np.argmin(np.linalg.norm(demo[lo:hi] - q[-1], axis=1)))
        return j, m, float(costs[j])

    def forecast(self, x: np.ndarray) -> Forecast:
        """The nearest demonstration's rest from its matched sample, moved to start at the
        newest position, timed at ``rate_hz``; its last point the goal."""
        x = _prefix(x)
        j, m, _ = self.match(x)
        demo = self.relative[j]
        means = x[-1] + demo[m:] - demo[m]
        times = np.arange(len(means)) / self.rate_hz
        return Forecast(times, means, None, means[-1].copy(), None,
                        (len(demo) - 1 - m) / self.rate_hz)


def nearest_demonstration(x: np.ndarray, demos: Sequence[np.ndarray], rate_hz: float,
                          stride: int = DTW_STRIDE) -> Forecast:
    """``NearestDemonstration(demos, rate_hz, stride).forecast(x)`` (build it once to forecast
    many prefixes against the same demonstrations)."""
    return NearestDemonstration(demos, rate_hz, stride).forecast(x)
