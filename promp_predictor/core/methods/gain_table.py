"""Kalman filters that carry only their mean: the covariance half of every update, precomputed.

In the filter bank of ``kalman.py`` the covariance, the gain and the innovation covariance of a
filter depend on the sample index alone (its basis row ``φ`` and the noise ``R``), never on the
observations. Every movement runs through the same sequence, so ``GainTable`` computes it once
per model: for each filter and each sample before its phase reaches 1, the factor ``U`` and the
Cholesky factor of ``S`` (``kalman.gain``). A stream (``TabledBank``) then keeps only the weight
means and log likelihoods, and a sample costs ``O(basis)`` per filter instead of ``O(basis²)``,
with no covariance to allocate for a new movement.

Once the phase has reached 1 the basis row stays ``φ(1)``, and after ``m`` more observations
from the covariance ``P`` there, with ``A = H P Hᵀ``:

- gain of the next one: ``P Hᵀ (R + (m+1) A)⁻¹``;
- its innovation covariance: ``H P_m Hᵀ + R = R + (A⁻¹ + m R⁻¹)⁻¹``.

With the eigendecomposition ``R^-½ A R^-½ = Q diag(λ) Qᵀ`` both are diagonal in the basis
``W = Qᵀ R^-½``, so the table ends there and a stream of any length needs nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from promp_predictor.core.methods.kalman import LOG_2PI, downdate, gain, observe
from promp_predictor.core.promp import N_DOF


@njit(cache=True, nogil=True, fastmath=True)
def _build(cov, noise, phis, offsets, n_rising, u_tab, lv_tab):  # pragma: no cover - compiled
    """Run every filter's covariance through its rising-phase samples; leaves ``P`` there."""
    n_classes, n_durations, d, _ = cov.shape
    pht = np.empty((3, d))
    for c in range(n_classes):
        for k in range(n_durations):
            p = cov[c, k]
            for s in range(n_rising[k]):
                row = offsets[k] + s
                gain(p, phis[row], noise[c], pht, u_tab[c, row], lv_tab[c, row])
                downdate(p, u_tab[c, row])


# The compiled calls of a pose (this one, ``paths._prefix_class_distances`` and those of
# ``decision.py``) hold the GIL: they take microseconds, and in the node one that releases it
# hands the GIL to the executor thread, whose bookkeeping the worker then waits out (``bench
# --e2e`` at 100 Hz, four runs each side by side: p50 1.12 to 1.58 ms holding it, 1.47 to
# 2.26 ms releasing it, docs/performance.md). ``_build`` releases it: the node's builder
# thread runs it for up to half a second while the worker predicts.
@njit(cache=True, fastmath=True)
def _advance(mean, loglik, ys, n0, offsets, n_rising, phis, u_tab, lv_tab, phi_end, w, v,
             lam, end_const):  # pragma: no cover - compiled
    """Fold samples ``ys`` (S, 3), the first being sample ``n0`` of the movement, into every
    filter's mean and log likelihood."""
    n_classes, n_durations, d = mean.shape
    b = d // 3
    g = np.empty(3)  # the gain's factor in the W basis
    for c in range(n_classes):
        for k in range(n_durations):
            mu = mean[c, k]
            for s in range(ys.shape[0]):
                step = n0 + s
                y = ys[s]
                if step < n_rising[k]:
                    row = offsets[k] + step
                    loglik[c, k] += observe(mu, phis[row], y, u_tab[c, row], lv_tab[c, row])
                    continue
                m = step - n_rising[k]  # observations already folded in at phase 1
                e0 = y[0]
                e1 = y[1]
                e2 = y[2]
                for j in range(b):
                    e0 -= phi_end[j] * mu[j]
                    e1 -= phi_end[j] * mu[b + j]
                    e2 -= phi_end[j] * mu[2 * b + j]
                wk = w[c, k]
                quad = 0.0
                for j in range(3):
                    et = wk[j, 0] * e0 + wk[j, 1] * e1 + wk[j, 2] * e2
                    lj = lam[c, k, j]
                    dj = 1.0 + lj / (1.0 + m * lj)  # S in the W basis
                    quad += et * et / dj + math.log(dj)
                    g[j] = et / (1.0 + (m + 1) * lj)
                vk = v[c, k]
                for i in range(d):
                    mu[i] += vk[0, i] * g[0] + vk[1, i] * g[1] + vk[2, i] * g[2]
                loglik[c, k] += end_const[c] - 0.5 * quad


class GainTable:
    """The observation-independent half of a bank of C x K filters (see the module docstring).

    ``phases`` (n, K) are the phases of samples 0..n-1 under each of the K durations, reaching 1
    within those n samples; ``basis_fn(z)`` gives the basis rows (len(z), B).
    """

    def __init__(self, cov0: np.ndarray, noise: np.ndarray, phases: np.ndarray,
                 basis_fn: Callable[[np.ndarray], np.ndarray]) -> None:
        n_classes, d, _ = cov0.shape
        self.n_classes, self.d = n_classes, d
        self.n_durations = phases.shape[1]
        n_rising = (phases < 1.0).sum(axis=0)
        if np.any(n_rising >= len(phases)):
            raise ValueError("the phases must reach 1 within the samples given")
        self.n_rising = n_rising.astype(np.int64)  # (K,) samples before the phase reaches 1
        self.offsets = np.concatenate([[0], np.cumsum(self.n_rising)[:-1]]).astype(np.int64)
        rows = np.concatenate([phases[: n, k] for k, n in enumerate(self.n_rising)])
        self.phis = np.ascontiguousarray(basis_fn(rows))  # (sum n_rising, B)
        self.phi_end = np.ascontiguousarray(basis_fn(np.ones(1))[0])
        self.noise = np.ascontiguousarray(noise, dtype=float)
        total = len(rows)
        self.u = np.empty((n_classes, total, N_DOF, d))
        self.lv = np.empty((n_classes, total, 7))
        cov = np.ascontiguousarray(np.repeat(cov0[:, None], self.n_durations, axis=1))
        _build(cov, self.noise, self.phis, self.offsets, self.n_rising, self.u, self.lv)
        self._end(cov)

    @staticmethod
    def nbytes_for(n_classes: int, d: int, phases: np.ndarray) -> int:
        """Size of the table for these filters, before building it."""
        total = int((phases < 1.0).sum())
        return 8 * total * (n_classes * (N_DOF * d + 7) + d // N_DOF)

    @property
    def nbytes(self) -> int:
        return self.u.nbytes + self.lv.nbytes + self.phis.nbytes

    def _end(self, cov: np.ndarray) -> None:
        """The closed form at phase 1 from each filter's covariance there (``cov``)."""
        c, k, d = self.n_classes, self.n_durations, self.d
        b = d // N_DOF
        pht = cov.reshape(c, k, d, N_DOF, b) @ self.phi_end  # P Hᵀ: (C, K, d, 3)
        a = np.einsum("ckaje,j->ckae", pht.reshape(c, k, N_DOF, b, N_DOF), self.phi_end)
        a = 0.5 * (a + np.swapaxes(a, -1, -2))  # H P Hᵀ (C, K, 3, 3)
        r_half = np.sqrt(self.noise)[:, None, :]  # (C, 1, 3)
        lam, q = np.linalg.eigh(a / (r_half[..., :, None] * r_half[..., None, :]))
        self.lam = np.ascontiguousarray(np.maximum(lam, 0.0))  # (C, K, 3)
        self.w = np.ascontiguousarray(np.swapaxes(q, -1, -2) / r_half[..., None, :])  # Qᵀ R^-½
        v = (pht / r_half[..., None, :]) @ q  # P Hᵀ R^-½ Q: (C, K, d, 3)
        self.v = np.ascontiguousarray(np.swapaxes(v, -1, -2))  # (C, K, 3, d)
        self.end_const = -0.5 * (np.log(self.noise).sum(axis=1) + N_DOF * LOG_2PI)  # (C,)


class TabledBank:
    """The filters of one movement on a ``GainTable``: means and log likelihoods only."""

    def __init__(self, table: GainTable, mu0: np.ndarray) -> None:
        self.table = table
        self.mean = np.ascontiguousarray(np.repeat(mu0[:, None, :], table.n_durations, axis=1))
        self.loglik = np.zeros((table.n_classes, table.n_durations))
        self.n = 0

    def update_many(self, ys: np.ndarray) -> None:
        """Fold in the next samples ``ys`` (S, 3) of the movement, in order."""
        t = self.table
        ys = np.ascontiguousarray(ys, dtype=float)
        _advance(self.mean, self.loglik, ys, self.n, t.offsets, t.n_rising, t.phis, t.u, t.lv,
                 t.phi_end, t.w, t.v, t.lam, t.end_const)
        self.n += len(ys)
