"""A forecast from a mixture of ProMP trajectory distributions.

Each component is one candidate for the rest of the movement: a class's ProMP conditioned on the
samples so far (its weight mean and covariance), the phase the newest sample is at and the
movement's duration, with the probability of that candidate. At ``τ`` seconds ahead a component
puts the hand at phase ``z = min(z_now + τ / T, 1)``: position mean ``x_0 + Φ(z) μ`` and
covariance ``s² (Φ(z) P Φ(z)ᵀ + R)`` (``s``: the calibration's position scale); its arrival is
``(1 - z_now) T``, log-normal around it with the calibration's spread. The forecast is the
mixture's moments at each time (the class, the duration and the person's spread all count), the
arrival's mean and its 95% interval the mixture's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr

from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.promp import N_DOF, basis

DEFAULT_STEP_S = 0.05  # the forecast's time step
MAX_HORIZON_S = 5.0  # nothing is forecast further ahead
MIN_ARRIVAL_S = 0.01  # a component at phase 1 arrives within a sample
ARRIVAL_QUANTILES = (0.025, 0.975)
SCALE_HORIZONS_S = (0.25, 0.5, 1.0)
VELOCITY_PHASE_STEP = 0.01  # the position scales' horizons (``scales.HORIZONS_S``)


@dataclass(frozen=True)
class ProMPMixture:
    """``weights`` (M,) summing to 1; ``mu`` (M, 3B) and ``cov`` (M, 3B, 3B) in weight space
    (positions relative to ``origin``); ``noise`` (M, 3) the positions' noise variances;
    ``phase`` (M,) of the newest sample; ``duration`` (M,) s; ``classes`` (M,) the class index
    of each and ``class_proba`` (M,) that class's probability."""

    weights: np.ndarray
    mu: np.ndarray
    cov: np.ndarray
    noise: np.ndarray
    phase: np.ndarray
    duration: np.ndarray
    classes: np.ndarray
    origin: np.ndarray
    class_proba: np.ndarray | None = None

    def sharpened(self, power: float) -> ProMPMixture:
        """The mixture with each class's weight raised to ``power`` (1: as it is; larger: the
        likelier classes count more), renormalised."""
        if power == 1.0 or self.class_proba is None:
            return self
        log_w = np.log(self.weights) + (power - 1.0) * np.log(np.maximum(self.class_proba,
                                                                         1e-300))
        w = np.exp(log_w - log_w.max())
        return dataclasses.replace(self, weights=w / w.sum())

    @property
    def n_basis(self) -> int:
        return self.mu.shape[1] // N_DOF

    def positions(self, phases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each component's position mean (M, h, 3) and covariance (M, h, 3, 3) at its own
        phases (M, h)."""
        m, h = phases.shape
        b = self.n_basis
        phi = basis(phases.reshape(-1), b).reshape(m, h, b)
        mu = self.mu.reshape(m, N_DOF, b)
        means = self.origin + phi @ np.swapaxes(mu, 1, 2)  # (M, h, 3)
        rows = phi[:, None] @ self.cov.reshape(m, N_DOF, b, N_DOF * b)  # (M, 3, h, 3B)
        covs = np.einsum("mahbj,mhj->mhab", rows.reshape(m, N_DOF, h, N_DOF, b), phi)
        covs += self.noise[:, None, :, None] * np.eye(N_DOF)
        return means, covs

    @property
    def remaining(self) -> np.ndarray:
        """Each component's time to go (s), at least ``MIN_ARRIVAL_S``."""
        return np.maximum((1.0 - self.phase) * self.duration, MIN_ARRIVAL_S)

    def retimed(self, median_s: float) -> ProMPMixture:
        """The mixture with every duration scaled so that the components' weighted geometric
        mean time to go is ``median_s``."""
        factor = median_s / float(np.exp(self.weights @ np.log(self.remaining)))
        return dataclasses.replace(self, duration=self.duration * factor)

    def velocities(self) -> np.ndarray:
        """Each component's mean velocity now (M, 3, m/s), by a difference over 1% of phase."""
        step = np.where(self.phase < 1.0, np.minimum(VELOCITY_PHASE_STEP, 1.0 - self.phase),
                        VELOCITY_PHASE_STEP)
        lo = np.where(self.phase < 1.0, self.phase, 1.0 - step)
        means, _ = self.positions(np.stack([lo, lo + step], axis=1))
        return (means[:, 1] - means[:, 0]) / (step * self.duration)[:, None]

    def residuals(self, newest: np.ndarray) -> np.ndarray:
        """How far the hand at ``newest`` is from each component's mean at its phase now
        (M, 3)."""
        means, _ = self.positions(self.phase[:, None])
        return np.asarray(newest, float) - means[:, 0]

    def goal(self, newest: np.ndarray | None = None, anchor: float = 0.0) -> np.ndarray:
        """The mixture's mean end position (3,), each component's moved by ``anchor`` times
        its residual at ``newest``."""
        means, _ = self.positions(np.ones((len(self.phase), 1)))
        goals = means[:, 0] + (anchor * self.residuals(newest) if anchor else 0.0)
        return self.weights @ goals

    def forecast(self, position_scale: float | tuple[float, ...] = 1.0,
                 arrival: tuple[float, float] | None = None, newest: np.ndarray | None = None,
                 anchor: float = 0.0, velocity: tuple[np.ndarray, float] | None = None,
                 step: float = DEFAULT_STEP_S, max_horizon: float = MAX_HORIZON_S,
                 times: np.ndarray | None = None) -> Forecast:
        """The mixture's moments every ``step`` s from now up to the arrival's upper bound (at
        most ``max_horizon``), its goal and its arrival; every covariance times
        ``position_scale²``: one number, or four (the goal's and those ``SCALE_HORIZONS_S``
        ahead, linear in the time between, the nearest's outside). ``arrival``: the median
        time to go and its log-normal spread (``arrival.ArrivalModel``), to which every
        component's duration is rescaled (their geometric mean time to go becomes it);
        without one, the components' own times, with no interval (the point arrival: the
        components' weighted geometric mean). With
        ``newest``, each component is moved by its residual there (``residuals``): all of it
        now, ``anchor`` of it at its end, linearly in its phase between. ``velocity``: the
        hand's velocity now and a time constant: each component's path is moved by its
        velocity's mismatch times ``velocity_offset`` (the hand goes on as fast for a moment,
        the component's own course takes over; the goal is not moved). ``times``: read there
        (increasing from 0) instead of every ``step`` (the folds read 4 times only)."""
        mixture = self
        if arrival is None:
            mean = float(np.exp(self.weights @ np.log(self.remaining)))
            interval, upper = None, float(self.remaining.max())
        else:
            median, spread = arrival
            mixture = self.retimed(median)
            mean, interval = arrival_moments(np.ones(1), np.array([median]), max(spread, 1e-3))
            upper = interval[1]
        duration = mixture.duration
        if times is None:
            n = int(np.ceil(min(max(upper, step), max_horizon) / step))
            times = step * np.arange(n + 1)
        phases = np.minimum(self.phase[:, None] + times[None, :] / duration[:, None], 1.0)
        phases = np.concatenate([phases, np.ones((len(self.phase), 1))], axis=1)
        means, covs = self.positions(phases)
        if newest is not None:
            rest = np.maximum(1.0 - self.phase, 1e-9)[:, None]
            share = np.clip((phases - self.phase[:, None]) / rest, 0.0, 1.0)
            weight = 1.0 - (1.0 - anchor) * share  # 1 now, ``anchor`` at the end
            means = means + weight[..., None] * self.residuals(newest)[:, None, :]
        if velocity is not None:  # the velocity now, its mismatch fading (``velocity_offset``)
            now, time_constant = velocity
            mismatch = np.asarray(now, float) - mixture.velocities()  # (M, 3)
            offset = velocity_offset(np.append(times, np.inf), time_constant)
            means = means + offset[None, :, None] * mismatch[:, None, :]
        mean_path, cov = mixture_moments(self.weights, means, covs)
        scale = np.broadcast_to(np.asarray(position_scale, float), (len(SCALE_HORIZONS_S) + 1,))
        cov[:-1] *= np.interp(times, SCALE_HORIZONS_S, scale[1:])[:, None, None] ** 2
        cov[-1] *= scale[0] ** 2
        return Forecast(times, mean_path[:-1], cov[:-1], mean_path[-1], cov[-1], mean, interval)


def velocity_offset(times: np.ndarray, time_constant: float) -> np.ndarray:
    """``τ exp(-τ / τ_c)``: how far a velocity mismatch moves the path ``τ`` s ahead (slope 1
    now, largest at ``τ_c``, 0 at the goal); 0 everywhere for ``τ_c = 0``."""
    times = np.asarray(times, dtype=float)
    if time_constant <= 0:
        return np.zeros_like(times)
    with np.errstate(invalid="ignore"):
        out = times * np.exp(-times / time_constant)
    return np.where(np.isfinite(times), out, 0.0)


def mixture_moments(weights: np.ndarray, means: np.ndarray, covs: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Mean (h, 3) and covariance (h, 3, 3) of the mixture of the components' Gaussians
    ``means`` (M, h, 3), ``covs`` (M, h, 3, 3) with ``weights`` (M,)."""
    mean = np.einsum("m,mha->ha", weights, means)
    diff = means - mean
    cov = (np.einsum("m,mhab->hab", weights, covs)
           + np.einsum("m,mha,mhb->hab", weights, diff, diff))
    return mean, 0.5 * (cov + np.swapaxes(cov, -1, -2))


def arrival_moments(weights: np.ndarray, remaining: np.ndarray, spread: float
                    ) -> tuple[float, tuple[float, float]]:
    """Median and 95% interval of a mixture of log-normal arrivals, each around ``remaining``
    (M,) with log standard deviation ``spread`` > 0. The median, not the mean, is the point
    forecast: the mean of a log-normal of spread 0.8 is 1.4 times its median, and its absolute
    error larger."""
    log_r = np.log(remaining)
    grid = np.linspace(log_r.min() - 5 * spread, log_r.max() + 5 * spread, 512)
    cdf = ndtr((grid[:, None] - log_r[None, :]) / spread) @ weights
    lo, median, hi = np.exp(np.interp((ARRIVAL_QUANTILES[0], 0.5, ARRIVAL_QUANTILES[1]),
                                      cdf, grid))
    return float(median), (float(lo), float(hi))


def posterior_cov(cov0: np.ndarray, noise: np.ndarray, gram: np.ndarray) -> np.ndarray:
    """The weight covariance after observations whose basis rows' Gram matrix is ``gram``
    (B, B), with per-DOF noise variances ``noise`` (3,): ``(I + P_0 Λ)⁻¹ P_0``,
    ``Λ = blockdiag(gram / noise_a)``. It is the Kalman filters' covariance in closed form
    (the information form by Woodbury, with no inverse of ``P_0``). Batched: ``cov0``
    (..., 3B, 3B), ``noise`` (..., 3), ``gram`` (..., B, B)."""
    cov0, noise, gram = (np.asarray(a, dtype=float) for a in (cov0, noise, gram))
    b = gram.shape[-1]
    d = N_DOF * b
    lam = np.zeros((*cov0.shape[:-2], d, d))
    for a in range(N_DOF):
        lam[..., a * b:(a + 1) * b, a * b:(a + 1) * b] = gram / noise[..., a, None, None]
    out = np.linalg.solve(np.eye(d) + cov0 @ lam, cov0)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def condition(mu0: np.ndarray, cov0: np.ndarray, noise: np.ndarray, phi: np.ndarray,
              ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A ProMP's weights ``N(mu0, cov0)`` conditioned on positions ``ys`` (n, 3) observed at
    basis rows ``phi`` (n, B) with noise variances ``noise`` (3,): mean and covariance."""
    cov = posterior_cov(cov0, noise, phi.T @ phi)
    b = phi.shape[1]
    info = (phi.T @ (ys - phi @ mu0.reshape(N_DOF, b).T) / noise).T.reshape(-1)
    return mu0 + cov @ info, cov
