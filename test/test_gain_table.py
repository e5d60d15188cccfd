"""The precomputed-gain filters (mean only) against the full Kalman filter bank."""

from __future__ import annotations

import numpy as np
import pytest

from promp_predictor.core import DefaultMethod, paper_sets
from promp_predictor.core.methods.gain_table import GainTable, TabledBank
from promp_predictor.core.methods.kalman import FilterBank
from promp_predictor.core.promp import N_DOF, basis

N_BASIS = 6
SPANS = np.array([5.0, 11.5, 23.0, 40.0])  # samples until the phase reaches 1, per duration


def phases(n: int) -> np.ndarray:
    return np.minimum(np.arange(n)[:, None] / SPANS, 1.0)


def random_prior(n_classes: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    d = N_DOF * N_BASIS
    mu = rng.normal(scale=0.1, size=(n_classes, d))
    a = rng.normal(scale=0.03, size=(n_classes, d, d))
    cov = a @ np.swapaxes(a, 1, 2) + 1e-6 * np.eye(d)
    noise = rng.uniform(1e-6, 9e-6, size=(n_classes, N_DOF))
    return mu, cov, noise


@pytest.mark.parametrize("chunks", [[120], [1] * 120, [3, 1, 17, 40, 59]])
def test_tabled_bank_equals_the_full_filter_bank(chunks: list[int]) -> None:
    """Same log likelihoods and means, through the rising phase and long after it reached 1,
    however the samples are split into calls."""
    mu, cov, noise = random_prior(3)
    n = sum(chunks)
    z = phases(n)
    table = GainTable(cov, noise, phases(60), lambda p: basis(p, N_BASIS))
    tabled = TabledBank(table, mu)
    full = FilterBank(mu, cov, noise, len(SPANS))
    ys = np.random.default_rng(1).normal(scale=0.05, size=(n, N_DOF))
    start = 0
    for size in chunks:
        part = slice(start, start + size)
        tabled.update_many(ys[part])
        phis = basis(z[part].reshape(-1), N_BASIS).reshape(size, len(SPANS), N_BASIS)
        full.update_many(phis, ys[part])
        start += size
    assert tabled.n == n
    np.testing.assert_allclose(tabled.loglik, full.loglik, rtol=1e-9)
    np.testing.assert_allclose(tabled.mean, full.mean, rtol=1e-7, atol=1e-10)


def test_table_sizes_and_bad_phases() -> None:
    _, cov, noise = random_prior(2)
    table = GainTable(cov, noise, phases(50), lambda p: basis(p, N_BASIS))
    np.testing.assert_array_equal(table.n_rising, np.ceil(SPANS).astype(int))
    assert table.nbytes == GainTable.nbytes_for(2, N_DOF * N_BASIS, phases(50))
    with pytest.raises(ValueError, match="reach 1"):
        GainTable(cov, noise, phases(30), lambda p: basis(p, N_BASIS))


def test_default_method_gives_the_same_answers_with_and_without_the_table() -> None:
    sets = paper_sets(0)
    tabled = DefaultMethod().fit([m.xyz for m in sets["train200"]],
                                 [m.label for m in sets["train200"]], n_basis=12)
    full = DefaultMethod(max_table_mb=0.0).use_model(tabled.model_)
    assert tabled.gain_table_ is not None and full.gain_table_ is None
    for m in sets["test116"][:12]:
        for n in (3, len(m.xyz) // 3, len(m.xyz)):
            a, b = tabled.predict_one(m.xyz[:n]), full.predict_one(m.xyz[:n])
            np.testing.assert_allclose(a.proba, b.proba, rtol=1e-6, atol=1e-9)
            np.testing.assert_allclose(a.path, b.path, atol=1e-9)
            assert a.label == b.label
