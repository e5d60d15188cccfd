"""ProMP learning (promp_predictor.core.promp): a known ProMP is recovered from its own samples."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from promp_predictor.core.promp import N_DOF, ProMP, basis, fit_weights

B = 8  # basis functions per DOF
D = N_DOF * B
N_DEMOS = 500
NOISE_SD = np.array([1e-3, 2e-3, 5e-4])  # m, per DOF


@dataclass(frozen=True)
class Truth:
    mu_w: np.ndarray
    cov_w: np.ndarray
    noise_var: np.ndarray
    demos: list[np.ndarray]


def sample_demo(rng: np.random.Generator, mu: np.ndarray, cov: np.ndarray, n: int) -> np.ndarray:
    """One demonstration of n samples uniformly in phase, from w ~ N(mu, cov) plus noise."""
    w = rng.multivariate_normal(mu, cov)
    phi = basis(np.linspace(0.0, 1.0, n), B)
    return phi @ w.reshape(N_DOF, B).T + rng.normal(size=(n, N_DOF)) * NOISE_SD


@pytest.fixture(scope="module")
def truth() -> Truth:
    rng = np.random.default_rng(20240613)
    mu = rng.normal(scale=0.2, size=D)
    # Full covariance across all DOFs: a rank-4 coupling plus a small diagonal (m²).
    a = rng.normal(size=(D, 4)) * 0.03
    cov = a @ a.T + np.diag(rng.uniform(0.005, 0.01, D) ** 2)
    assert np.abs(cov[:B, B:]).max() > 1e-4  # really coupled across DOFs
    lengths = rng.integers(60, 151, size=N_DEMOS)
    demos = [sample_demo(rng, mu, cov, int(n)) for n in lengths]
    return Truth(mu, cov, NOISE_SD**2, demos)


def test_basis_is_normalised() -> None:
    z = np.linspace(0.0, 1.0, 37)
    phi = basis(z, B)
    assert phi.shape == (37, B)
    assert np.all(phi > 0)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert basis(0.5, B).shape == (1, B)  # a scalar phase is one row
    # The k-th function peaks at its centre k / (B - 1).
    centres = np.linspace(0.0, 1.0, B)
    assert np.array_equal(np.argmax(basis(centres, B), axis=1), np.arange(B))


def test_fit_weights_of_an_exact_trajectory() -> None:
    w = np.arange(D, dtype=float) / D
    y = basis(np.linspace(0.0, 1.0, 90), B) @ w.reshape(N_DOF, B).T
    w_hat, residual = fit_weights(y, B, ridge=1e-12)
    np.testing.assert_allclose(w_hat, w, atol=1e-5)  # DOF-major stacking
    assert residual.shape == (N_DOF,) and np.all(residual < 1e-12)


def test_fit_recovers_mean_weights(truth: Truth) -> None:
    p = ProMP.fit(truth.demos, B)
    assert p.mu_w.shape == (D,) and p.n_basis == B
    # Standard error of the mean of N_DEMOS samples; 24 components, so allow 4.5 standard errors.
    se = np.sqrt(np.diag(truth.cov_w) / N_DEMOS)
    z = np.abs(p.mu_w - truth.mu_w) / se
    assert z.max() < 4.5, z.max()


def test_fit_recovers_full_weight_covariance(truth: Truth) -> None:
    p = ProMP.fit(truth.demos, B, shrinkage=0.0)
    assert p.cov_w.shape == (D, D)
    np.testing.assert_array_equal(p.cov_w, p.cov_w.T)
    assert np.all(np.linalg.eigvalsh(p.cov_w) > 0)
    # For a sample covariance of N Gaussian draws, E||S - Σ||²_F = (tr(Σ)² + tr(Σ²)) / N, so the
    # expected relative Frobenius error is sqrt((tr(Σ)²/tr(Σ²) + 1) / N): 0.098 here, measured
    # 0.111 (cross-DOF blocks 0.122). Allow twice the expectation (four times for a block).
    sigma = truth.cov_w
    expected = np.sqrt((np.trace(sigma) ** 2 / np.trace(sigma @ sigma) + 1.0) / N_DEMOS)
    error = np.linalg.norm(p.cov_w - sigma) / np.linalg.norm(sigma)
    assert error < 2.0 * expected, (error, expected)
    # The cross-DOF blocks are learned too, not just the per-DOF ones.
    cross = np.linalg.norm(p.cov_w[:B, B:] - sigma[:B, B:]) / np.linalg.norm(sigma[:B, B:])
    assert cross < 4.0 * expected, cross


def test_shrinkage_is_towards_the_diagonal(truth: Truth) -> None:
    demos, min_var, s = truth.demos[:60], 1e-8, 0.05
    raw = ProMP.fit(demos, B, shrinkage=0.0, min_var=min_var).cov_w - min_var * np.eye(D)
    shrunk = ProMP.fit(demos, B, shrinkage=s, min_var=min_var).cov_w - min_var * np.eye(D)
    expected = (1.0 - s) * raw + s * np.diag(np.diag(raw))
    np.testing.assert_allclose(shrunk, expected, rtol=1e-10, atol=1e-16)
    # The default fit shrinks by 0.05 and stays close to the truth (measured 0.111).
    p = ProMP.fit(truth.demos, B)
    assert np.linalg.norm(p.cov_w - truth.cov_w) / np.linalg.norm(truth.cov_w) < 0.2


def test_fit_recovers_noise_variance(truth: Truth) -> None:
    p = ProMP.fit(truth.demos, B)
    assert p.noise_var.shape == (N_DOF,)
    # The mean squared residual of a least-squares fit is σ² (n - B) / n on average.
    dof = np.mean([(len(d) - B) / len(d) for d in truth.demos])
    ratio = p.noise_var / (truth.noise_var * dof)
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio  # measured 0.999, 1.003, 1.003
    # Its order of magnitude, whatever the correction.
    assert np.all(np.abs(np.log10(p.noise_var / truth.noise_var)) < 0.5)


def test_mean_and_std(truth: Truth) -> None:
    p = ProMP.fit(truth.demos, B)
    z = np.linspace(0.0, 1.0, 41)
    mean, std = p.mean(z), p.std(z)
    assert mean.shape == (41, N_DOF) and std.shape == (41, N_DOF)
    assert p.mean(0.3).shape == (1, N_DOF) and p.std(0.3).shape == (1, N_DOF)
    phi = basis(z, B)
    # Against the model written out in full: y(z) = (I_D ⊗ φ(z)ᵀ) w + ε.
    for t in range(len(z)):
        h = np.kron(np.eye(N_DOF), phi[t][None, :])  # (D, D*B)
        np.testing.assert_allclose(mean[t], h @ p.mu_w, rtol=1e-12, atol=1e-15)
        var = np.diag(h @ p.cov_w @ h.T) + p.noise_var
        np.testing.assert_allclose(std[t], np.sqrt(var), rtol=1e-12)
    # And against the true ProMP.
    true_mean = phi @ truth.mu_w.reshape(N_DOF, B).T
    assert np.abs(mean - true_mean).max() < 0.005  # m; the weights' standard error is ~1.5 mm
    true_var = np.stack([np.einsum("tb,bc,tc->t", phi, truth.cov_w[k * B:(k + 1) * B,
                                                                 k * B:(k + 1) * B], phi)
                         for k in range(N_DOF)], axis=1) + truth.noise_var
    np.testing.assert_allclose(std, np.sqrt(true_var), rtol=0.1)
    # The sample spread of the demonstrations at their start and end (phases 0 and 1).
    for idx, zi in ((0, 0), (-1, -1)):
        spread = np.std([d[idx] for d in truth.demos], axis=0, ddof=1)
        np.testing.assert_allclose(std[zi], spread, rtol=0.1)


def test_block_is_one_dof(truth: Truth) -> None:
    p = ProMP.fit(truth.demos[:20], B)
    mu1, cov1 = p.block(1)
    np.testing.assert_array_equal(mu1, p.mu_w[B:2 * B])
    np.testing.assert_array_equal(cov1, p.cov_w[B:2 * B, B:2 * B])


def test_identical_demos_give_their_weights() -> None:
    w = np.linspace(-0.3, 0.3, D)
    y = basis(np.linspace(0.0, 1.0, 80), B) @ w.reshape(N_DOF, B).T
    p = ProMP.fit([y, y.copy(), y.copy()], B, ridge=1e-12)
    np.testing.assert_allclose(p.mu_w, w, atol=1e-5)
    # No spread at all: only the floor, so the covariance is still positive definite.
    np.testing.assert_allclose(p.cov_w, 1e-8 * np.eye(D), atol=1e-12)
    np.testing.assert_allclose(p.noise_var, 1e-8)


def test_fit_needs_two_demos() -> None:
    y = np.zeros((10, N_DOF))
    with pytest.raises(ValueError, match="at least 2"):
        ProMP.fit([y], B)
