"""A bank of Kalman filters in ProMP weight space, one per (class, candidate duration).

All filters see the same 3-D observation ``y`` through ``H = I_3 ⊗ φ_kᵀ``, where the basis row
``φ_k`` depends on the duration ``k`` only. Each update also accumulates the log predictive density,
so that ``loglik`` is the exact log marginal likelihood of everything observed so far.
"""

from __future__ import annotations

import numpy as np

from ..promp import N_DOF

LOG_2PI = float(np.log(2.0 * np.pi))


class FilterBank:
    """Filters for C classes x K durations; state dimension D = 3 B."""

    def __init__(self, mu0: np.ndarray, cov0: np.ndarray, noise: np.ndarray, n_durations: int):
        c, d = mu0.shape
        self.n_basis = d // N_DOF
        self.mean = np.repeat(mu0[:, None, :], n_durations, axis=1).copy()  # (C, K, D)
        self.cov = np.repeat(cov0[:, None, :, :], n_durations, axis=1).copy()  # (C, K, D, D)
        self.noise = noise  # (C, 3)
        self.loglik = np.zeros((c, n_durations))

    def update(self, phi: np.ndarray, y: np.ndarray) -> None:
        """Fold in one observation ``y`` (3,) with basis rows ``phi`` (K, B)."""
        c, k, d = self.mean.shape
        b = self.n_basis
        # P Hᵀ: (C, K, D, 3); H P Hᵀ: (C, K, 3, 3); H μ: (C, K, 3).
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
        self.cov -= gain @ np.swapaxes(pht, -1, -2)
