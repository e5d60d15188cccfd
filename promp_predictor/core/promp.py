"""Probabilistic Movement Primitives over a normalised phase (paper §3.1; Paraschos et al. 2013).

A trajectory of D degrees of freedom is ``y(z) = (I_D ⊗ φ(z)ᵀ) w + ε`` with ``B`` normalised
Gaussian basis functions ``φ`` over the phase ``z ∈ [0, 1]``, weights ``w ~ N(μ_w, Σ_w)`` with a
full covariance across all DOFs, and i.i.d. noise ``ε ~ N(0, diag(σ²))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

N_DOF = 3


MIN_BASIS, MAX_BASIS = 2, 64  # the basis counts a model may have (two Gaussians at least)


def basis(z: np.ndarray, n_basis: int) -> np.ndarray:
    """Normalised Gaussian basis at phases ``z``: shape (len(z), n_basis), rows sum to 1."""
    z = np.atleast_1d(np.asarray(z, dtype=float))
    centers = np.linspace(0.0, 1.0, n_basis)
    width = 1.0 / (n_basis - 1)
    g = np.exp(-0.5 * ((z[:, None] - centers[None, :]) / width) ** 2)
    return g / g.sum(axis=1, keepdims=True)


@lru_cache(maxsize=256)
def _design(n: int, n_basis: int, ridge: float) -> tuple[np.ndarray, np.ndarray]:
    """The basis at ``n`` phases spread evenly over 0..1 (n, B) and its ridge Gram matrix (B, B),
    read-only: the same for every demonstration of ``n`` samples."""
    phi = basis(np.linspace(0.0, 1.0, n), n_basis)
    gram = phi.T @ phi + ridge * np.eye(n_basis)
    phi.flags.writeable = gram.flags.writeable = False
    return phi, gram


def fit_weights(
    y: np.ndarray, n_basis: int, ridge: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """Ridge-regression weights of one demonstration sampled uniformly in phase.

    Returns the stacked weight vector (D*B,), ordered DOF-major, and the mean squared residual
    of each DOF (D,).
    """
    phi, gram = _design(len(y), n_basis, ridge)
    w = np.linalg.solve(gram, phi.T @ y)  # (B, D)
    residual = y - phi @ w
    return w.T.reshape(-1), np.mean(residual**2, axis=0)


@dataclass(frozen=True)
class ProMP:
    """A learned ProMP: weight mean and full covariance, noise variance per DOF."""

    mu_w: np.ndarray  # (D*B,)
    cov_w: np.ndarray  # (D*B, D*B)
    noise_var: np.ndarray  # (D,)

    @property
    def n_basis(self) -> int:
        return len(self.mu_w) // N_DOF

    @classmethod
    def fit(
        cls,
        demos: list[np.ndarray],
        n_basis: int,
        ridge: float = 1e-6,
        shrinkage: float = 0.05,
        min_var: float = 1e-8,
    ) -> ProMP:
        """Learn from demonstrations of any lengths, each (n_i, D), each spanning phase 0..1.

        The weight covariance is shrunk towards its diagonal by ``shrinkage`` and floored by
        ``min_var`` so that it stays well conditioned with few demonstrations.
        """
        if len(demos) < 2:
            raise ValueError(f"a ProMP needs at least 2 demonstrations, got {len(demos)}")
        fits = [fit_weights(np.asarray(d, dtype=float), n_basis, ridge) for d in demos]
        weights = np.array([w for w, _ in fits])
        mu = weights.mean(axis=0)
        cov = np.cov(weights, rowvar=False)
        cov = (1.0 - shrinkage) * cov + shrinkage * np.diag(np.diag(cov))
        cov = 0.5 * (cov + cov.T) + min_var * np.eye(len(mu))
        noise = np.maximum(np.mean([r for _, r in fits], axis=0), min_var)
        return cls(mu_w=mu, cov_w=cov, noise_var=noise)

    def block(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Weight mean (B,) and covariance (B, B) of DOF ``k`` alone."""
        b = self.n_basis
        s = slice(k * b, (k + 1) * b)
        return self.mu_w[s], self.cov_w[s, s]

    def mean(self, z: np.ndarray) -> np.ndarray:
        """Mean trajectory at phases ``z``: (len(z), D)."""
        phi = basis(z, self.n_basis)
        return phi @ self.mu_w.reshape(N_DOF, self.n_basis).T

    def std(self, z: np.ndarray) -> np.ndarray:
        """Standard deviation of the trajectory at phases ``z``: (len(z), D)."""
        phi = basis(z, self.n_basis)
        out = np.empty((len(phi), N_DOF))
        for k in range(N_DOF):
            _, cov = self.block(k)
            out[:, k] = np.sqrt(np.einsum("tb,bc,tc->t", phi, cov, phi) + self.noise_var[k])
        return out
