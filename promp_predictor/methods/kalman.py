"""A bank of Kalman filters in ProMP weight space, one per (class, candidate duration).

All filters see the same 3-D observation ``y`` through ``H = I_3 ⊗ φ_kᵀ``, where the basis row
``φ_k`` depends on the duration ``k`` only. Each update also accumulates the log predictive density,
so that ``loglik`` is the exact log marginal likelihood of everything observed so far.

``update`` is a compiled loop (numba) that exploits the Kronecker structure of ``H`` and allocates
nothing; ``update_reference`` is the same update in plain batched numpy, kept as the reference the
tests compare against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..promp import N_DOF

LOG_2PI = float(np.log(2.0 * np.pi))
MIN_VARIANCE = 1e-14  # floor on the weight variances, against round-off after many updates


@njit(cache=True, nogil=True)
def _update(mean, cov, loglik, noise, phi, y, pht):  # pragma: no cover - compiled
    n_classes, n_durations, d = mean.shape
    b = d // 3
    s = np.empty((3, 3))
    inv = np.empty((3, 3))
    innov = np.empty(3)
    gain_all = np.empty((d, 3))
    for c in range(n_classes):
        for k in range(n_durations):
            p = cov[c, k]
            mu = mean[c, k]
            ph = phi[k]
            for i in range(d):  # P Hᵀ (d x 3)
                for a in range(3):
                    acc = 0.0
                    for j in range(b):
                        acc += p[i, a * b + j] * ph[j]
                    pht[i, a] = acc
            for a in range(3):  # S = H P Hᵀ + R, innovation
                pred = 0.0
                for j in range(b):
                    pred += ph[j] * mu[a * b + j]
                innov[a] = y[a] - pred
                for e in range(3):
                    acc = 0.0
                    for j in range(b):
                        acc += ph[j] * pht[a * b + j, e]
                    s[a, e] = acc
                s[a, a] += noise[c, a]
            det = (s[0, 0] * (s[1, 1] * s[2, 2] - s[1, 2] * s[2, 1])
                   - s[0, 1] * (s[1, 0] * s[2, 2] - s[1, 2] * s[2, 0])
                   + s[0, 2] * (s[1, 0] * s[2, 1] - s[1, 1] * s[2, 0]))
            inv[0, 0] = (s[1, 1] * s[2, 2] - s[1, 2] * s[2, 1]) / det
            inv[0, 1] = (s[0, 2] * s[2, 1] - s[0, 1] * s[2, 2]) / det
            inv[0, 2] = (s[0, 1] * s[1, 2] - s[0, 2] * s[1, 1]) / det
            inv[1, 0] = (s[1, 2] * s[2, 0] - s[1, 0] * s[2, 2]) / det
            inv[1, 1] = (s[0, 0] * s[2, 2] - s[0, 2] * s[2, 0]) / det
            inv[1, 2] = (s[0, 2] * s[1, 0] - s[0, 0] * s[1, 2]) / det
            inv[2, 0] = (s[1, 0] * s[2, 1] - s[1, 1] * s[2, 0]) / det
            inv[2, 1] = (s[0, 1] * s[2, 0] - s[0, 0] * s[2, 1]) / det
            inv[2, 2] = (s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]) / det
            maha = 0.0
            for a in range(3):
                for e in range(3):
                    maha += innov[a] * inv[a, e] * innov[e]
            loglik[c, k] -= 0.5 * (maha + math.log(det) + 3.0 * 1.8378770664093453)
            for i in range(d):  # gain K = P Hᵀ S⁻¹ (d x 3) and the mean update
                for e in range(3):
                    gain_all[i, e] = (pht[i, 0] * inv[0, e] + pht[i, 1] * inv[1, e]
                                      + pht[i, 2] * inv[2, e])
                mu[i] += (gain_all[i, 0] * innov[0] + gain_all[i, 1] * innov[1]
                          + gain_all[i, 2] * innov[2])
            for i in range(d):  # P -= K (P Hᵀ)ᵀ on the upper half, row by row
                g0, g1, g2 = gain_all[i, 0], gain_all[i, 1], gain_all[i, 2]
                h0, h1, h2 = pht[i, 0], pht[i, 1], pht[i, 2]
                for j in range(i, d):
                    p[i, j] -= 0.5 * (g0 * pht[j, 0] + g1 * pht[j, 1] + g2 * pht[j, 2]
                                      + gain_all[j, 0] * h0 + gain_all[j, 1] * h1
                                      + gain_all[j, 2] * h2)
                if p[i, i] < MIN_VARIANCE:
                    p[i, i] = MIN_VARIANCE
            for i in range(1, d):  # mirror: P stays exactly symmetric
                for j in range(i):
                    p[i, j] = p[j, i]


class FilterBank:
    """Filters for C classes x K durations; state dimension D = 3 B."""

    def __init__(self, mu0: np.ndarray, cov0: np.ndarray, noise: np.ndarray, n_durations: int):
        c, d = mu0.shape
        self.n_basis = d // N_DOF
        self.mean = np.ascontiguousarray(np.repeat(mu0[:, None, :], n_durations, axis=1))
        self.cov = np.ascontiguousarray(np.repeat(cov0[:, None, :, :], n_durations, axis=1))
        self.noise = np.ascontiguousarray(noise, dtype=float)  # (C, 3)
        self.loglik = np.zeros((c, n_durations))
        self._pht = np.empty((d, N_DOF))

    def update(self, phi: np.ndarray, y: np.ndarray) -> None:
        """Fold in one observation ``y`` (3,) with basis rows ``phi`` (K, B)."""
        _update(self.mean, self.cov, self.loglik, self.noise, np.ascontiguousarray(phi),
                np.ascontiguousarray(y, dtype=float), self._pht)

    def update_reference(self, phi: np.ndarray, y: np.ndarray) -> None:
        """The same update as ``update``, in batched numpy."""
        c, k, d = self.mean.shape
        b = self.n_basis
        pht = np.einsum("ckdab,kb->ckda", self.cov.reshape(c, k, d, N_DOF, b), phi)
        s = np.einsum("ckabe,kb->ckae", pht.reshape(c, k, N_DOF, b, N_DOF), phi)
        s += self.noise[:, None, :, None] * np.eye(N_DOF)
        pred = np.einsum("ckab,kb->cka", self.mean.reshape(c, k, N_DOF, b), phi)
        innov = y - pred
        s_inv = np.linalg.inv(s)
        _, logdet = np.linalg.slogdet(s)
        maha = np.einsum("cka,ckae,cke->ck", innov, s_inv, innov)
        self.loglik -= 0.5 * (maha + logdet + N_DOF * LOG_2PI)
        gain = pht @ s_inv  # (C, K, D, 3)
        self.mean += np.einsum("ckda,cka->ckd", gain, innov)
        delta = gain @ np.swapaxes(pht, -1, -2)
        self.cov -= 0.5 * (delta + np.swapaxes(delta, -1, -2))
        diag = np.einsum("ckdd->ckd", self.cov)
        np.maximum(diag, MIN_VARIANCE, out=diag)
