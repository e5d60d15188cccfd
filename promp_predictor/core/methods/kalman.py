"""A bank of Kalman filters in ProMP weight space, one per (class, candidate duration).

All filters see the same 3-D observation ``y`` through ``H = I_3 ⊗ φ_kᵀ``, where the basis row
``φ_k`` depends on the duration ``k`` only. Each update also accumulates the log predictive density,
so that ``loglik`` is the exact log marginal likelihood of everything observed so far.

``update_many`` is a compiled loop (numba) that exploits the Kronecker structure of ``H``, does the
covariance update as the rank-3 downdate ``P -= U Uᵀ`` through the Cholesky factor of the 3x3
innovation covariance (symmetric by construction, over whole rows so that it vectorises; the
form ``P -= K H P`` loses symmetry and then definiteness after many updates), and allocates
nothing per filter. One update is three compiled pieces: ``gain`` (depends on ``P`` and ``φ``
only), ``observe`` (folds ``y`` into the mean) and ``downdate``; ``gain_table.py`` runs the first
and last once per model. The same update in plain batched numpy, the reference the tests compare
against, lives in ``test/test_kalman.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from promp_predictor.core.promp import N_DOF

LOG_2PI = float(np.log(2.0 * np.pi))
MIN_VARIANCE = 1e-14  # floor on the weight variances, against round-off after many updates
# From this many filters on, the update runs on all cores (numba prange). Call such a bank from
# one thread at a time: numba's default threading layer is not re-entrant.
PARALLEL_FILTERS = 256


@njit(cache=True, nogil=True, inline="always", fastmath=True)
def gain(p, ph, noise, pht, u, lv):  # pragma: no cover - compiled
    """The data-independent half of one update: ``U = P Hᵀ L⁻ᵀ`` into ``u`` (3 x d) and, into
    ``lv`` (7,), the Cholesky factor ``L`` of ``S = H P Hᵀ + R`` (l00 l10 l20 l11 l21 l22) and
    the log density's constant ``-(log det S + 3 log 2π) / 2``. ``pht`` is scratch (3 x d)."""
    d = p.shape[0]
    b = d // 3
    for i in range(d):  # (P Hᵀ)ᵀ (3 x d), H = I_3 ⊗ φᵀ
        for a in range(3):
            acc = 0.0
            for j in range(b):
                acc += p[i, a * b + j] * ph[j]
            pht[a, i] = acc
    s00 = s01 = s02 = s11 = s12 = s22 = 0.0
    for j in range(b):
        s00 += ph[j] * pht[0, j]
        s01 += ph[j] * pht[1, j]
        s02 += ph[j] * pht[2, j]
        s11 += ph[j] * pht[1, b + j]
        s12 += ph[j] * pht[2, b + j]
        s22 += ph[j] * pht[2, 2 * b + j]
    s00 += noise[0]
    s11 += noise[1]
    s22 += noise[2]
    l00 = math.sqrt(s00)  # Cholesky of the 3x3 S
    l10 = s01 / l00
    l20 = s02 / l00
    l11 = math.sqrt(s11 - l10 * l10)
    l21 = (s12 - l20 * l10) / l11
    l22 = math.sqrt(s22 - l20 * l20 - l21 * l21)
    for i in range(d):  # Uᵀ = (P Hᵀ L⁻ᵀ)ᵀ (3 x d)
        u0 = pht[0, i] / l00
        u1 = (pht[1, i] - l10 * u0) / l11
        u2 = (pht[2, i] - l20 * u0 - l21 * u1) / l22
        u[0, i] = u0
        u[1, i] = u1
        u[2, i] = u2
    lv[0] = l00
    lv[1] = l10
    lv[2] = l20
    lv[3] = l11
    lv[4] = l21
    lv[5] = l22
    lv[6] = -0.5 * (2.0 * (math.log(l00) + math.log(l11) + math.log(l22)) + 3.0 * LOG_2PI)


@njit(cache=True, nogil=True, inline="always", fastmath=True)
def observe(mu, ph, y, u, lv):  # pragma: no cover - compiled
    """The data half: fold ``y`` into the mean ``mu`` with ``U`` and ``L`` from ``gain``; returns
    the log predictive density of ``y``. The gain times the innovation is ``U L⁻¹ e``."""
    b = mu.shape[0] // 3
    e0 = e1 = e2 = 0.0
    for j in range(b):
        e0 += ph[j] * mu[j]
        e1 += ph[j] * mu[b + j]
        e2 += ph[j] * mu[2 * b + j]
    v0 = (y[0] - e0) / lv[0]  # whitened innovation L⁻¹ e
    v1 = (y[1] - e1 - lv[1] * v0) / lv[3]
    v2 = (y[2] - e2 - lv[2] * v0 - lv[4] * v1) / lv[5]
    ua, ub, uc = u[0], u[1], u[2]
    for i in range(mu.shape[0]):
        mu[i] += ua[i] * v0 + ub[i] * v1 + uc[i] * v2
    return lv[6] - 0.5 * (v0 * v0 + v1 * v1 + v2 * v2)


@njit(cache=True, nogil=True, inline="always", fastmath=True)
def downdate(p, u):  # pragma: no cover - compiled
    """``P -= U Uᵀ``, a symmetric rank-3 update over whole contiguous rows (the products are
    symmetric), with the variances floored at ``MIN_VARIANCE``."""
    ua, ub, uc = u[0], u[1], u[2]
    for i in range(p.shape[0]):
        u0, u1, u2 = ua[i], ub[i], uc[i]
        row = p[i]
        for j in range(p.shape[0]):
            row[j] -= u0 * ua[j] + u1 * ub[j] + u2 * uc[j]
        if row[i] < MIN_VARIANCE:
            row[i] = MIN_VARIANCE


@njit(cache=True, nogil=True, inline="always", fastmath=True)
def _step(p, mu, ph, y, noise, pht, u, lv):  # pragma: no cover - compiled
    """One filter: returns the log predictive density of ``y``; updates ``mu`` and ``p``."""
    gain(p, ph, noise, pht, u, lv)
    out = observe(mu, ph, y, u, lv)
    downdate(p, u)
    return out


@njit(cache=True, nogil=True, fastmath=True)
def _update_serial(mean, cov, loglik, noise, phis, ys):  # pragma: no cover - compiled
    n_classes, n_durations, d = mean.shape
    pht = np.empty((3, d))
    u = np.empty((3, d))
    lv = np.empty(7)
    for c in range(n_classes):
        for k in range(n_durations):  # filter by filter: its covariance stays in cache
            for s in range(ys.shape[0]):
                loglik[c, k] += _step(cov[c, k], mean[c, k], phis[s, k], ys[s], noise[c],
                                      pht, u, lv)


@njit(cache=True, nogil=True, parallel=True, fastmath=True)
def _update_parallel(mean, cov, loglik, noise, phis, ys):  # pragma: no cover - compiled
    n_classes, n_durations, d = mean.shape
    for f in prange(n_classes * n_durations):
        c, k = f // n_durations, f % n_durations
        pht = np.empty((3, d))
        u = np.empty((3, d))
        lv = np.empty(7)
        for s in range(ys.shape[0]):
            loglik[c, k] += _step(cov[c, k], mean[c, k], phis[s, k], ys[s], noise[c], pht, u,
                                  lv)


class FilterBank:
    """Filters for C classes x K durations; state dimension D = 3 B."""

    def __init__(self, mu0: np.ndarray, cov0: np.ndarray, noise: np.ndarray, n_durations: int):
        c, d = mu0.shape
        self.n_basis = d // N_DOF
        self.mean = np.ascontiguousarray(np.repeat(mu0[:, None, :], n_durations, axis=1))
        self.cov = np.ascontiguousarray(np.repeat(cov0[:, None, :, :], n_durations, axis=1))
        self.noise = np.ascontiguousarray(noise, dtype=float)  # (C, 3)
        self.loglik = np.zeros((c, n_durations))
        self._parallel = c * n_durations >= PARALLEL_FILTERS

    def update_many(self, phis: np.ndarray, ys: np.ndarray) -> None:
        """Fold in observations ``ys`` (S, 3) in order, with basis rows ``phis`` (S, K, B): the
        same result as S sequential Kalman updates, in one compiled call."""
        kernel = _update_parallel if self._parallel else _update_serial
        kernel(self.mean, self.cov, self.loglik, self.noise,
               np.ascontiguousarray(phis, dtype=float), np.ascontiguousarray(ys, dtype=float))
