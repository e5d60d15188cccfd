"""When the hand arrives: the time until it stops, learned from the training movements.

The filters' duration posterior counts time linearly in the phase, and a new person's time
course differs (a slow onset, a long approach), so it alone times the rest of a reach poorly
(icub leave one person out, median error 0.37 s at 50% observed, for 0.69 s still to go). What
the hand does tells more: how far it still has to go to the forecast's goal, how fast it moves
now and how that compares with its peak speed so far (it slows down as it arrives), and how
long it has been moving. Persons differ, and which reads the time better depends on how far
the hand is: so in each bin of the spatial progress ``ArrivalModel`` uses either a ridge
regression of the log time still to go on the logs of those (``arrival_features``), or the
filters' own time, whichever has the lower median absolute error across the folds (each fold's
movements timed by a regression fitted on the others), with the log-normal spread of the chosen
one's held-out residuals in that bin. All of it is learned on held-out folds of the training
data (``scales.learn_forecast``). Measured: docs/forecast.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FLOOR = {"time": 0.01, "speed": 0.001, "distance": 0.001}
# The times to go the model is fitted to are at least this (s): a reach's last samples would
# otherwise widen the log-normal spread of the last bin without bound (0.01 s against 0.02 s
# is a factor of 2 in log space, a hundredth of a second in time).
MIN_REMAINING_FIT_S = 0.1
PROGRESS_BINS = (0.25, 0.5, 0.75)  # the edges of the spread's bins of the spatial progress
RIDGE = 1e-3
N_FEATURES = 8


def arrival_features(elapsed_s: float, speed: float, peak_speed: float, travelled: float,
                     to_goal: float, filter_remaining_s: float) -> np.ndarray:
    """The regression's inputs (N_FEATURES,): a constant and the logs of the time moving, the
    speed, the speed over the peak speed, the distance from the start and to the goal, the
    time to go at the current speed and the filters' own time to go."""
    t = math.log(max(elapsed_s, FLOOR["time"]))
    v = math.log(max(speed, FLOOR["speed"]))
    peak = math.log(max(peak_speed, speed, FLOOR["speed"]))
    r = math.log(max(travelled, FLOOR["distance"]))
    d = math.log(max(to_goal, FLOOR["distance"]))
    f = math.log(max(filter_remaining_s, FLOOR["time"]))
    return np.array([1.0, t, v, v - peak, r, d, d - v, f])


def progress(travelled: float, to_goal: float) -> float:
    """How far the hand is on its way, ``r / (r + d)`` (0 at the start, 1 at the goal)."""
    total = travelled + to_goal
    return travelled / total if total > 0 else 0.0


@dataclass(frozen=True)
class ArrivalModel:
    """``coef`` (bins, N_FEATURES) of the log time to go in each bin of the progress
    (``PROGRESS_BINS``), ``spread`` (bins,) its log-normal standard deviation there."""

    coef: np.ndarray
    spread: np.ndarray

    def predict(self, features: np.ndarray, at_progress: float) -> tuple[float, float]:
        """The median time to go (s) and its log-normal spread."""
        b = int(np.searchsorted(PROGRESS_BINS, at_progress))
        return float(np.exp(features @ self.coef[b])), float(self.spread[b])

    def to_dict(self) -> dict:
        return {"forecast_arrival_coef": [[float(v) for v in row] for row in self.coef],
                "forecast_arrival_spread": [float(v) for v in self.spread]}

    @classmethod
    def from_dict(cls, calibration: dict) -> ArrivalModel | None:
        """The model stored in a calibration, None when it has none (an older file: the
        filters' own timing)."""
        coef = calibration.get("forecast_arrival_coef")
        spread = calibration.get("forecast_arrival_spread")
        if not isinstance(coef, list) or not isinstance(spread, list):
            return None
        return cls(np.array(coef, dtype=float), np.array(spread, dtype=float))


FILTERS = np.eye(N_FEATURES)[-1]  # the coefficients that read the filters' own time


def ridge(features: np.ndarray, log_remaining: np.ndarray) -> np.ndarray:
    """Ridge coefficients (N_FEATURES,) on standardised features, the constant not penalised."""
    scale = features.std(axis=0)
    scale[0] = 1.0
    scale[scale == 0] = 1.0
    z = features / scale
    penalty = RIDGE * len(z) * np.eye(features.shape[1])
    penalty[0, 0] = 0.0
    return np.linalg.solve(z.T @ z + penalty, z.T @ log_remaining) / scale


def held_out_log(features: np.ndarray, log_remaining: np.ndarray, groups: np.ndarray
                 ) -> np.ndarray:
    """Each row's log time to go by a ridge fitted on the other groups (on all rows where
    there is one group)."""
    out = np.empty(len(log_remaining))
    names = np.unique(groups)
    if len(names) < 2:
        return features @ ridge(features, log_remaining)
    for g in names:
        inside = groups == g
        out[inside] = features[inside] @ ridge(features[~inside], log_remaining[~inside])
    return out


def fit_arrival(features: np.ndarray, remaining_s: np.ndarray, at_progress: np.ndarray,
                groups: np.ndarray) -> ArrivalModel:
    """The arrival model of the rows (``features`` (N, N_FEATURES), true ``remaining_s``, the
    progress, the fold ``groups`` they were held out in): per bin of the progress the ridge or
    the filters' time, and the 95th percentile of the chosen one's absolute held-out log
    residuals over 1.96 (all rows' for a bin of fewer than 10)."""
    y = np.log(np.maximum(remaining_s, MIN_REMAINING_FIT_S))
    coef_all = ridge(features, y)
    held = {"ridge": held_out_log(features, y, np.asarray(groups)), "filters": features[:, -1]}
    bins = np.searchsorted(PROGRESS_BINS, at_progress)
    coef, spread = [], []
    for b in range(len(PROGRESS_BINS) + 1):
        rows = bins == b if (bins == b).sum() >= 10 else np.ones(len(y), bool)
        error = {k: np.median(np.abs(np.exp(v[rows]) - remaining_s[rows]))
                 for k, v in held.items()}
        best = min(error, key=error.get)
        coef.append(coef_all if best == "ridge" else FILTERS)
        spread.append(float(np.percentile(np.abs(y[rows] - held[best][rows]), 95) / 1.96))
    return ArrivalModel(np.array(coef), np.array(spread))
