"""Dynamic Time Warping (promp_predictor.core.dtw) against a brute-force enumeration of warp paths,
and the paper's rescaling of a movement played at half speed."""

from __future__ import annotations

import math
from collections.abc import Iterator
from itertools import pairwise

import numpy as np
import pytest
from dtw_reference import dtw_distance
from fastdtw_backends import BACKENDS, COMPILED, use_fastdtw
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from promp_predictor.core import MovementModel, interpolate
from promp_predictor.core.dtw import fastdtw_align, fastdtw_backend, jump_rescale

STEPS = ((1, 0), (0, 1), (1, 1))
FINITE = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)


def paths_to(i: int, j: int) -> Iterator[list[tuple[int, int]]]:
    """Every monotone warp path from (0, 0) to (i, j) with steps (1, 0), (0, 1), (1, 1)."""
    if i == 0 and j == 0:
        yield [(0, 0)]
        return
    for di, dj in STEPS:
        pi, pj = i - di, j - dj
        if pi >= 0 and pj >= 0:
            for path in paths_to(pi, pj):
                yield [*path, (i, j)]


def path_cost(a: np.ndarray, b: np.ndarray, path: list[tuple[int, int]], p: float = 2) -> float:
    if p == 2:
        return sum(math.dist(a[i], b[j]) for i, j in path)
    return sum(float(np.abs(a[i] - b[j]).sum()) for i, j in path)


def brute_force(a: np.ndarray, b: np.ndarray, open_end: bool = False, p: float = 2) -> float:
    """The least path cost over all warp paths; open end: any end on b's axis."""
    ends = range(len(b)) if open_end else [len(b) - 1]
    return min(path_cost(a, b, path, p) for j in ends for path in paths_to(len(a) - 1, j))


@st.composite
def series_pair(draw, max_len: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Two series of the same dimension (1..3), lengths 1..max_len."""
    d = draw(st.integers(1, 3))
    n, m = draw(st.integers(1, max_len)), draw(st.integers(1, max_len))
    a = draw(arrays(float, (n, d), elements=FINITE))
    return a, draw(arrays(float, (m, d), elements=FINITE))


def test_brute_force_reference_itself() -> None:
    # Delannoy numbers count the paths: D(2, 2) = 13, D(3, 5) = 231.
    assert len(list(paths_to(2, 2))) == 13 and len(list(paths_to(3, 5))) == 231
    a = np.array([[0.0], [1.0], [2.0]])
    assert brute_force(a, a) == 0.0
    assert brute_force(a, np.array([[1.0]])) == 2.0  # |0-1| + |1-1| + |2-1|


@settings(max_examples=200, deadline=None)
@given(series_pair())
def test_the_exact_reference_equals_brute_force(pair: tuple[np.ndarray, np.ndarray]) -> None:
    observed, template = pair
    expected = brute_force(observed, template)
    assert dtw_distance(observed, template) == pytest.approx(expected, rel=1e-9, abs=1e-9)


def check_warp_path(path: list[tuple[int, int]], n_template: int, n_observed: int) -> None:
    assert path[0] == (0, 0) and path[-1] == (n_template - 1, n_observed - 1)
    for (j0, i0), (j1, i1) in pairwise(path):
        assert (j1 - j0, i1 - i0) in STEPS


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=150, deadline=None)
@given(series_pair(max_len=7))
def test_fastdtw_is_exact_with_a_covering_radius(backend: str,
                                                 pair: tuple[np.ndarray, np.ndarray]) -> None:
    template, observed = pair
    radius = max(len(template), len(observed))
    with use_fastdtw(backend):
        distance, path = fastdtw_align(template, observed, radius=radius)
    assert isinstance(distance, float)
    assert distance == pytest.approx(dtw_distance(observed, template), rel=1e-9, abs=1e-9)
    # Pairs are (template index, observed index), and the path costs the distance.
    check_warp_path(path, len(template), len(observed))
    assert path_cost(template, observed, path) == pytest.approx(distance, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
@settings(max_examples=40, deadline=None)
@given(series_pair(max_len=40))
def test_fastdtw_is_an_upper_bound_at_any_radius(backend: str,
                                                 pair: tuple[np.ndarray, np.ndarray]) -> None:
    template, observed = pair
    exact = dtw_distance(observed, template)
    for radius in (1, 2, 3):
        with use_fastdtw(backend):
            distance, path = fastdtw_align(template, observed, radius=radius)
        check_warp_path(path, len(template), len(observed))
        assert distance >= exact - 1e-9 * max(1.0, exact)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fastdtw_uses_euclidean_local_cost(backend: str) -> None:
    with use_fastdtw(backend):
        distance, path = fastdtw_align(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]]))
    assert distance == pytest.approx(5.0)  # L1 would be 7
    assert path == [(0, 0)]
    rng = np.random.default_rng(3)
    template, observed = rng.normal(size=(5, 3)), rng.normal(size=(4, 3))
    with use_fastdtw(backend):
        distance, _ = fastdtw_align(template, observed, radius=5)
    assert distance == pytest.approx(brute_force(template, observed), rel=1e-9)
    assert abs(distance - brute_force(template, observed, p=1)) > 0.1


def test_jump_rescale_walks_the_jumps() -> None:
    observed = np.arange(8.0).reshape(4, 2)
    # Only pairs where both indices moved since the last appended pair are kept.
    path = [(0, 0), (1, 0), (2, 1), (2, 2), (3, 3)]
    np.testing.assert_array_equal(jump_rescale(observed, path), observed[[0, 1, 3]])
    diagonal = [(k, k) for k in range(4)]
    np.testing.assert_array_equal(jump_rescale(observed, diagonal), observed)
    # A stretch where only the observed index moves (slow movement) gives one sample.
    slow = [(0, 0), (0, 1), (1, 2), (1, 3)]
    np.testing.assert_array_equal(jump_rescale(observed, slow), observed[[0, 2]])


def half_speed(part: np.ndarray) -> np.ndarray:
    """``part`` played at half speed: linearly interpolated to twice the samples."""
    slow_t = np.linspace(0.0, len(part) - 1, 2 * len(part))
    return interpolate(slow_t, np.arange(len(part)), part)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("fraction", [0.6, 1.0])
def test_half_speed_movement_is_rescaled_to_the_template(table_model: MovementModel,
                                                          fraction: float, backend: str) -> None:
    n = table_model.template_len
    for c, label in enumerate(table_model.classes):
        template = table_model.absolute[c].mean(np.linspace(0.0, 1.0, n))
        part = template[: int(fraction * n)]
        slow = half_speed(part)
        assert len(slow) == 2 * len(part)
        with use_fastdtw(backend):
            _, path = fastdtw_align(template, slow)
        rescaled = jump_rescale(slow, path)
        # Measured: 77 samples for a 76-sample 60 % and 128 for the whole 128, max error 5.1 mm
        # (60 %) and 3.3 mm (whole); one sample of the template moves up to ~8 mm.
        assert abs(len(rescaled) - len(part)) <= 3, (label, len(rescaled), len(part))
        m = min(len(rescaled), len(part))
        error = np.linalg.norm(rescaled[:m] - part[:m], axis=1)
        assert error.max() < 0.008, (label, error.max())
        np.testing.assert_allclose(rescaled[0], part[0], atol=1e-12)
        # Without rescaling the slow copy would be far off the template's time scale.
        assert np.linalg.norm(slow[:m] - part[:m], axis=1).max() > 0.05


@COMPILED
def test_compiled_and_pure_fastdtw_agree_within_a_tolerance(table_model: MovementModel) -> None:
    # The two backends differ slightly (measured: 263.56 vs 263.49 on a 100x150x3 call), never
    # by more than a fraction of a percent here; each is exact at a covering radius (above).
    n = table_model.template_len
    rng = np.random.default_rng(4)
    for c in range(len(table_model.classes)):
        template = table_model.absolute[c].mean(np.linspace(0.0, 1.0, n))
        observed = half_speed(template[: n // 2]) + rng.normal(scale=0.004, size=(n, 3))
        distances = {}
        for backend in ("compiled", "pure"):
            with use_fastdtw(backend):
                distances[backend], path = fastdtw_align(template, observed)
            check_warp_path(path, len(template), len(observed))
        assert distances["compiled"] == pytest.approx(distances["pure"], rel=5e-3)


def test_fastdtw_backend_names_the_one_in_use() -> None:
    for backend in BACKENDS:
        with use_fastdtw(backend):
            assert fastdtw_backend() == backend
