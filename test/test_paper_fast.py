"""The paper method's compiled window scan (methods/paper_window.py) gives the answers of the
implementation it replaced (test/paper_reference.py) on the offline tables' predictions."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from fastdtw_backends import BACKENDS, COMPILED, use_fastdtw
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_reference import factors, predict_one, window_score

from promp_predictor.core import MovementModel, PaperMethod, cut_length
from promp_predictor.core.dtw import fastdtw_align, fastdtw_path, jump_rescale
from promp_predictor.core.methods import paper as paper_module
from promp_predictor.core.methods.paper_window import jump_indices, window_distances

FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)


@pytest.fixture(scope="module")
def paper(table_model: MovementModel) -> PaperMethod:
    return PaperMethod().use_model(table_model)


def test_same_answers_as_the_reference_on_the_table_test(paper: PaperMethod,
                                                         holdout_trajs: list[np.ndarray]) -> None:
    # 24 test movements x 8 observed fractions, as `evaluate` cuts them.
    per_class = factors(paper)
    labels, compared = 0, 0
    for x in holdout_trajs:
        for fraction in FRACTIONS:
            part = x[: cut_length(len(x), fraction)]
            fast, ref = paper.predict_one(part), predict_one(paper, part, per_class)
            assert fast.label == ref.label, (fraction, fast.proba, ref.proba)
            np.testing.assert_allclose(fast.proba, ref.proba, rtol=1e-9, atol=1e-12)
            np.testing.assert_array_equal(fast.goal, ref.goal)
            assert len(fast.path) == len(ref.path)
            labels += fast.label is not None
            compared += 1
    assert compared == 24 * len(FRACTIONS) and labels > compared // 2  # not all None


def test_window_scores_equal_the_reference_at_every_length(paper: PaperMethod,
                                                           holdout_trajs: list[np.ndarray]) -> None:
    per_class = factors(paper)
    rng = np.random.default_rng(5)
    for c, template in enumerate(paper._templates):
        for length in (1, 2, 7, 40, len(template) - 1, len(template), len(template) + 9):
            x = holdout_trajs[int(rng.integers(len(holdout_trajs)))]
            rescaled = x[:length] + rng.normal(scale=0.003, size=(min(length, len(x)), 3))
            fast = paper.window_score(c, rescaled)
            ref = window_score(template, per_class[c], rescaled)
            assert fast[0] == pytest.approx(ref[0], rel=1e-9, abs=1e-12) and fast[1] == ref[1]


def test_window_distances_are_the_mahalanobis_distances(paper: PaperMethod) -> None:
    # d² of one window against the dense covariance σ²I + U Uᵀ, solved directly.
    tables = paper._tables[0]
    r = tables.template[10:50] + 0.004
    d2 = window_distances(tables, r)
    assert d2.shape == (3, len(tables) - 40 + 1)
    for k in range(3):
        u = tables.factors[k, 17:57]
        cov = tables.noise[k] * np.eye(40) + u @ u.T
        e = r[:, k] - tables.template[17:57, k]
        assert d2[k, 17] == pytest.approx(e @ np.linalg.solve(cov, e), rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.sampled_from([(1, 0), (0, 1), (1, 1)]), max_size=40))
def test_jump_indices_are_jump_rescale(steps: list[tuple[int, int]]) -> None:
    path = [(0, 0)]
    for dj, di in steps:
        path.append((path[-1][0] + dj, path[-1][1] + di))
    observed = np.arange(3.0 * (path[-1][1] + 1)).reshape(-1, 3)
    got = observed[jump_indices(np.array(path, dtype=np.int64))]
    np.testing.assert_array_equal(got, jump_rescale(observed, path))


def test_fastdtw_path_is_fastdtw_align(paper: PaperMethod, holdout_trajs: list[np.ndarray]) -> None:
    x = holdout_trajs[3][:60]
    d1, p1 = fastdtw_path(paper._templates[1], x)
    d2, p2 = fastdtw_align(paper._templates[1], x)
    assert d1 == d2 and p1.tolist() == [list(p) for p in p2] and p1.dtype == np.int64


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_answers_on_either_fastdtw(paper: PaperMethod, holdout_trajs: list[np.ndarray],
                                        backend: str) -> None:
    # The fast path and the reference on the same backend (pure Python is slow: a subset).
    per_class = factors(paper)
    with use_fastdtw(backend):
        for x in holdout_trajs[::4]:
            for fraction in (1.0, 0.6, 0.3):
                part = x[: cut_length(len(x), fraction)]
                fast, ref = paper.predict_one(part), predict_one(paper, part, per_class)
                assert fast.label == ref.label
                np.testing.assert_allclose(fast.proba, ref.proba, rtol=1e-9, atol=1e-12)


def test_paper_warns_once_on_pure_fastdtw(table_model: MovementModel,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(paper_module, "_warned_pure_fastdtw", False)
    with use_fastdtw("pure"), pytest.warns(RuntimeWarning) as record:
        PaperMethod().use_model(table_model)
        PaperMethod(threshold=0.5).use_model(table_model)  # a second model: no second warning
    messages = [str(w.message) for w in record if issubclass(w.category, RuntimeWarning)]
    assert len(messages) == 1 and "fastdtw runs in pure Python" in messages[0]


@COMPILED
def test_paper_does_not_warn_on_compiled_fastdtw(table_model: MovementModel,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(paper_module, "_warned_pure_fastdtw", False)
    with use_fastdtw("compiled"), warnings.catch_warnings():
        warnings.simplefilter("error")
        PaperMethod().use_model(table_model)
