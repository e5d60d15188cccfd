"""The compiled Kalman filter bank against its numpy reference and against batch Gaussian
conditioning."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from promp_predictor.core.methods.kalman import LOG_2PI, MIN_VARIANCE, PARALLEL_FILTERS, FilterBank
from promp_predictor.core.promp import N_DOF, basis


def update(bank: FilterBank, phi: np.ndarray, y: np.ndarray) -> None:
    """Fold in one observation ``y`` (3,) with basis rows ``phi`` (K, B)."""
    bank.update_many(phi[None], np.asarray(y, dtype=float)[None])


def reference_update(bank: FilterBank, phi: np.ndarray, y: np.ndarray) -> None:
    """The same update as ``update``, in batched numpy."""
    c, k, d = bank.mean.shape
    b = bank.n_basis
    pht = np.einsum("ckdab,kb->ckda", bank.cov.reshape(c, k, d, N_DOF, b), phi)
    s = np.einsum("ckabe,kb->ckae", pht.reshape(c, k, N_DOF, b, N_DOF), phi)
    s += bank.noise[:, None, :, None] * np.eye(N_DOF)
    pred = np.einsum("ckab,kb->cka", bank.mean.reshape(c, k, N_DOF, b), phi)
    innov = y - pred
    s_inv = np.linalg.inv(s)
    _, logdet = np.linalg.slogdet(s)
    maha = np.einsum("cka,ckae,cke->ck", innov, s_inv, innov)
    bank.loglik -= 0.5 * (maha + logdet + N_DOF * LOG_2PI)
    gain = pht @ s_inv  # (C, K, D, 3)
    bank.mean += np.einsum("ckda,cka->ckd", gain, innov)
    delta = gain @ np.swapaxes(pht, -1, -2)
    bank.cov -= 0.5 * (delta + np.swapaxes(delta, -1, -2))
    diag = np.einsum("ckdd->ckd", bank.cov)
    np.maximum(diag, MIN_VARIANCE, out=diag)


def random_bank(n_classes: int, n_durations: int, n_basis: int, seed: int = 0) -> FilterBank:
    rng = np.random.default_rng(seed)
    d = N_DOF * n_basis
    mu = rng.normal(scale=0.1, size=(n_classes, d))
    a = rng.normal(scale=0.03, size=(n_classes, d, d))
    cov = a @ np.swapaxes(a, 1, 2) + 1e-6 * np.eye(d)
    noise = np.full((n_classes, N_DOF), 2e-6)
    return FilterBank(mu, cov, noise, n_durations)


@pytest.mark.parametrize("n_classes", [3, PARALLEL_FILTERS // 8 + 1])
def test_compiled_update_equals_reference(n_classes: int) -> None:
    bank = random_bank(n_classes, 8, 6)
    reference = copy.deepcopy(bank)
    rng = np.random.default_rng(1)
    for i in range(60):
        phi = basis(np.minimum(i / np.linspace(20, 80, 8), 1.0), 6)
        y = rng.normal(scale=0.05, size=3)
        update(bank, phi, y)
        reference_update(reference, phi, y)
    np.testing.assert_allclose(bank.loglik, reference.loglik, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(bank.mean, reference.mean, atol=1e-10)
    np.testing.assert_allclose(bank.cov, reference.cov, atol=1e-12)
    asymmetry = np.abs(bank.cov - np.swapaxes(bank.cov, -1, -2)).max()
    assert asymmetry <= 1e-13 * np.abs(bank.cov).max()  # symmetric to rounding


def test_loglik_is_the_batch_marginal_likelihood() -> None:
    """Sequential updates give log N(Y; H μ, H Σ Hᵀ + R) of all observations at once."""
    from scipy.stats import multivariate_normal

    bank = random_bank(1, 1, 5, seed=3)
    mu0, cov0, r = bank.mean[0, 0].copy(), bank.cov[0, 0].copy(), bank.noise[0]
    rng = np.random.default_rng(4)
    zs = np.linspace(0.0, 1.0, 12)
    ys = rng.normal(scale=0.05, size=(len(zs), 3))
    rows = []
    for z, y in zip(zs, ys):
        phi = basis(np.array([z]), 5)
        update(bank, phi, y)
        rows.append(np.kron(np.eye(N_DOF), phi))  # (3, 15)
    h = np.vstack(rows)
    cov = h @ cov0 @ h.T + np.diag(np.tile(r, len(zs)))
    expected = multivariate_normal(h @ mu0, cov).logpdf(ys.reshape(-1))
    assert bank.loglik[0, 0] == pytest.approx(expected, rel=1e-9)
