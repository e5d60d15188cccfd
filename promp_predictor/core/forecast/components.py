"""The mixture components of a forecast (``mixture.ProMPMixture``) from what each method knows.

- ``default``: every (frame, class, duration) filter of its stream is a component: the filter's
  weight mean, its covariance in closed form (``mixture.posterior_cov``: the filters' stream
  carries only their means), the phase of the newest sample under that duration. Its weight is
  the published class probability times the duration's (and frame's) posterior within the class.
  The most probable components that hold ``MIXTURE_MASS`` of the weight are kept, at most
  ``MAX_COMPONENTS``.
- ``paper`` and ``euclidean``, the paper's way: the recognised class's absolute ProMP
  conditioned on the samples so far at the phase the method estimates, one component.
"""

from __future__ import annotations

import numpy as np

from promp_predictor.core.forecast.mixture import ProMPMixture, condition, posterior_cov
from promp_predictor.core.promp import ProMP, basis

MIXTURE_MASS = 0.995
MAX_COMPONENTS = 32
CONDITION_POINTS = 40  # samples of the prefix the paper's conditioning uses, evenly spread


def top_components(weights: np.ndarray, mass: float = MIXTURE_MASS,
                   most: int = MAX_COMPONENTS) -> np.ndarray:
    """Indices of the largest ``weights`` (flat) that hold ``mass`` of their sum, at most
    ``most``, largest first."""
    order = np.argsort(-weights, kind="stable")
    cumulative = np.cumsum(weights[order]) / weights.sum()
    n = min(int(np.searchsorted(cumulative, mass) + 1), most, len(order))
    return order[:n]


def filter_weights(joint: np.ndarray, proba: np.ndarray) -> np.ndarray:
    """The weight of each (frame, class, duration) filter (F, C, K): the class's probability
    ``proba`` (C,) times the posterior of the frame and duration within the class from the
    filters' log joint ``joint`` (F, C, K)."""
    within = joint - joint.max(axis=(0, 2), keepdims=True)
    within = np.exp(within)
    within /= within.sum(axis=(0, 2), keepdims=True)
    proba = np.asarray(proba, dtype=float)
    if not proba.sum() > 0:
        raise ValueError("forecast: the class probabilities sum to 0")
    return within * (proba / proba.sum())[None, :, None]


def filter_mixture(mean: np.ndarray, cov0: np.ndarray, filter_noise: np.ndarray,
                   position_noise: np.ndarray, weights: np.ndarray, n_samples: int,
                   rate_durations: np.ndarray, rate_hz: float, origin: np.ndarray
                   ) -> ProMPMixture:
    """The mixture of a stream's filters: ``mean`` (F·C, K, D) their weight means, ``cov0``
    (F·C, D, D) the priors, ``filter_noise`` (F·C, 3) the noise they observed with,
    ``position_noise`` (F·C, 3) the positions' own, ``weights`` (F, C, K) from
    ``filter_weights``; ``n_samples`` observed, sample ``i`` at phase ``i / rate_durations``."""
    _, n_classes, n_durations = weights.shape
    keep = top_components(weights.reshape(-1))
    fc, k = np.divmod(keep, n_durations)
    n_basis = mean.shape[-1] // 3
    durations, which = np.unique(k, return_inverse=True)
    z = np.minimum(np.arange(n_samples)[None, :] / rate_durations[durations, None], 1.0)
    phi = basis(z.reshape(-1), n_basis).reshape(len(durations), n_samples, n_basis)
    grams = np.swapaxes(phi, 1, 2) @ phi  # (distinct durations, B, B)
    covs = posterior_cov(cov0[fc], filter_noise[fc], grams[which])
    w = weights.reshape(-1)[keep]
    phase = np.minimum((n_samples - 1) / rate_durations[k], 1.0)
    classes = fc % n_classes
    class_proba = weights.sum(axis=(0, 2))[classes]
    return ProMPMixture(w / w.sum(), mean[fc, k], covs, position_noise[fc], phase,
                        rate_durations[k] / rate_hz, classes, np.asarray(origin, float),
                        class_proba)


def conditioned_mixture(promp: ProMP, x: np.ndarray, phase: float, duration_s: float,
                        noise_floor: float, class_index: int) -> ProMPMixture:
    """One component: ``promp`` (absolute positions) conditioned on the prefix ``x`` (n, 3),
    its samples spread evenly in phase from 0 to ``phase`` (the newest), the movement
    ``duration_s`` long."""
    n = len(x)
    idx = np.unique(np.linspace(0, n - 1, min(n, CONDITION_POINTS)).round().astype(int))
    z = phase * idx / max(n - 1, 1)
    noise = promp.noise_var + noise_floor**2
    mu, cov = condition(promp.mu_w, promp.cov_w, noise, basis(z, promp.n_basis), x[idx])
    return ProMPMixture(np.ones(1), mu[None], cov[None], noise[None], np.array([phase]),
                        np.array([duration_s]), np.array([class_index]), np.zeros(3))
