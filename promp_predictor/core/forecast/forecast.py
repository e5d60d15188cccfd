"""The forecast a robot plans with: where the hand will be, when, and how sure that is.

A ``Forecast`` is read at times from the newest sample (seconds ahead): the mean position and
its 3x3 covariance along the rest of the path, the goal (where the hand stops) with its
covariance, and the arrival (the time until it stops: its median) with a 95% interval. Past
its last time the hand is at the goal. Every 95% region is the Gaussian one of the moments:
the ellipsoid ``(x - m)ᵀ Σ⁻¹ (x - m) <= CHI2_95_3D`` for a position, the interval for the arrival. A
forecast without uncertainty (a baseline's) has ``covs``, ``goal_cov`` and
``arrival_interval`` None.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CHI2_95_3D = 7.814727903251178  # scipy.stats.chi2.ppf(0.95, 3)


@dataclass(frozen=True)
class Forecast:
    """The rest of one movement as predicted from its samples so far.

    ``times`` (m,) seconds ahead of the newest sample, increasing from 0; ``means`` (m, 3) the
    predicted positions there (m); ``covs`` (m, 3, 3) their covariances (m²); ``goal`` (3,) and
    ``goal_cov`` (3, 3) the end position; ``arrival`` the time until the hand stops (s, the
    median: half of the arrivals come sooner) and ``arrival_interval`` its 95% interval (s).
    """

    times: np.ndarray
    means: np.ndarray
    covs: np.ndarray | None
    goal: np.ndarray
    goal_cov: np.ndarray | None
    arrival: float
    arrival_interval: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        m = len(self.times)
        if m < 1 or self.means.shape != (m, 3) or self.goal.shape != (3,):
            raise ValueError(f"a forecast needs times (m,), means (m, 3) and a goal (3,), got "
                             f"{np.shape(self.times)}, {np.shape(self.means)}, "
                             f"{np.shape(self.goal)}")
        if self.covs is not None and self.covs.shape != (m, 3, 3):
            raise ValueError(f"covs must be ({m}, 3, 3), got {self.covs.shape}")
        if np.any(np.diff(self.times) <= 0) or self.times[0] < 0:
            raise ValueError("forecast times must increase from 0 or later")

    @property
    def has_uncertainty(self) -> bool:
        return self.covs is not None and self.goal_cov is not None

    def at(self, horizons: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean positions (h, 3) and covariances (h, 3, 3) (None without uncertainty) at
        ``horizons`` seconds ahead: linear between the forecast's times, the first before its
        first, the goal after its last (the hand has stopped there)."""
        h = np.atleast_1d(np.asarray(horizons, dtype=float))
        idx = np.clip(np.searchsorted(self.times, h, side="right") - 1, 0, len(self.times) - 1)
        nxt = np.minimum(idx + 1, len(self.times) - 1)
        span = self.times[nxt] - self.times[idx]
        a = np.where(span > 0, np.clip((h - self.times[idx]) / np.where(span > 0, span, 1.0),
                                       0.0, 1.0), 0.0)
        means = (1 - a)[:, None] * self.means[idx] + a[:, None] * self.means[nxt]
        covs = None
        if self.covs is not None:
            covs = ((1 - a)[:, None, None] * self.covs[idx]
                    + a[:, None, None] * self.covs[nxt])
        past = h > self.times[-1]
        means[past] = self.goal
        if covs is not None and self.goal_cov is not None:
            covs[past] = self.goal_cov
        return means, covs


def inside_ellipsoid(points: np.ndarray, means: np.ndarray, covs: np.ndarray,
                     level: float = CHI2_95_3D) -> np.ndarray:
    """Whether each point (n, 3) lies in its mean's and covariance's region of ``level``
    (squared Mahalanobis distance at most ``level``): (n,) bool."""
    diff = np.asarray(points, float) - np.asarray(means, float)
    sol = np.linalg.solve(covs, diff[..., None])[..., 0]
    return np.einsum("...i,...i->...", diff, sol) <= level


def ellipsoid_radius(covs: np.ndarray, level: float = CHI2_95_3D) -> np.ndarray:
    """The size of each region of ``level``: the radius of the sphere of the same volume,
    ``sqrt(level) det(Σ)^(1/6)`` (m), (n,)."""
    det = np.maximum(np.linalg.det(np.asarray(covs, float)), 0.0)
    return np.sqrt(level) * det ** (1.0 / 6.0)
