"""The time-free path records (paths.py): built the same sample by sample as at once, what they
hold, and the class distances."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from promp_predictor.core.paths import RADIUS_STEP_M, PathIndex, PathRecorder, log_speed, record


def reach_along(direction, length_m: float = 0.1, n: int = 101) -> np.ndarray:
    """A straight reach with a smooth (minimum-jerk) speed profile."""
    s = np.linspace(0.0, 1.0, n)
    progress = 10 * s**3 - 15 * s**4 + 6 * s**5
    return np.outer(progress * length_m, np.asarray(direction, dtype=float)
                    / np.linalg.norm(direction)) + np.array([0.3, -0.1, 0.05])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 17), min_size=1, max_size=30), st.integers(0, 2**31 - 1))
def test_any_chunking_gives_the_same_record(chunks: list[int], seed: int) -> None:
    x = np.cumsum(np.random.default_rng(seed).normal(scale=0.004, size=(sum(chunks), 3)), axis=0)
    whole = PathRecorder(100.0)
    whole.extend(x)
    parts, at = PathRecorder(100.0), 0
    for k in chunks:
        parts.extend(x[at:at + k])
        at += k
    np.testing.assert_array_equal(parts.positions, whole.positions)
    # (the one-sample path takes math.log, the batch numpy's vectorised log: 1 ulp apart)
    np.testing.assert_allclose(parts.log_speeds, whole.log_speeds, rtol=0, atol=1e-12)
    assert parts.reach == whole.reach
    np.testing.assert_allclose(parts.rest_point, whole.rest_point, atol=1e-12)


def test_a_record_holds_the_first_sample_at_each_radius() -> None:
    x = reach_along((1.0, 0.0, 1.0), 0.1)
    positions, log_speeds = record(x, 100.0)
    assert len(positions) == int(0.1 / RADIUS_STEP_M + 1e-9) + 1  # radii 0, 2 mm, ... 10 cm
    radii = np.linalg.norm(positions, axis=1)
    grid = np.arange(len(positions)) * RADIUS_STEP_M
    assert np.all(radii >= grid - 1e-9)  # the first sample at or past each radius
    assert np.all(radii[1:] < grid[1:] + 0.004)  # ... and not much past it (at 100 Hz)
    np.testing.assert_allclose(positions[1:] / radii[1:, None],
                               np.tile([2**-0.5, 0.0, 2**-0.5], (len(positions) - 1, 1)),
                               atol=1e-9)
    assert log_speeds[0] == log_speed(0.0) and np.all(np.isfinite(log_speeds))


def test_distances_are_time_free_and_name_the_class() -> None:
    """Demonstrations of two directions; a test movement along the first, slower and longer,
    is nearest the first class at every stage, and at twice the speed its distances are alike."""
    demos = [reach_along(d, 0.1 * s, n) for d in ((1, 0, 1), (1, 0, 0.2))
             for s, n in ((0.9, 80), (1.0, 100), (1.1, 120))]
    index = PathIndex.fit(demos, [0, 0, 0, 1, 1, 1], 2, 100.0)
    slow, fast = reach_along((1, 0, 0.9), 0.12, 150), reach_along((1, 0, 0.9), 0.12, 75)
    for fraction in (0.3, 0.5, 0.8, 1.0):
        rec_slow, rec_fast = PathRecorder(100.0), PathRecorder(100.0)
        rec_slow.extend(slow[: int(fraction * 150)])
        rec_fast.extend(fast[: int(fraction * 75)])
        d_slow, d_fast = index.distances(rec_slow), index.distances(rec_fast)
        assert d_slow[0] < d_slow[1] and d_fast[0] < d_fast[1], fraction
        np.testing.assert_allclose(d_fast, d_slow, rtol=0.5, atol=0.05)


def test_prefix_distances_are_each_prefix_s_distances() -> None:
    """The one pass over every prefix gives exactly what ``distances`` gives each prefix recorded
    at once, for demonstrations shorter and longer than the movement (a distance that no
    longer changes past a demonstration's reach, several of one reach)."""
    demos = [reach_along(d, length, n) for d in ((1, 0, 1), (1, 0, 0.2), (0, 1, 0))
             for length, n in ((0.03, 40), (0.06, 60), (0.06, 70), (0.12, 100))]
    index = PathIndex.fit(demos, np.repeat([0, 1, 2], 4), 3, 100.0)
    x = reach_along((1, 0.2, 0.8), 0.09, 90)
    reach, got = index.prefix_distances(x, 100.0, 3)
    assert got.shape == (88, 3) and np.all(got[-1] > 0.0)
    for n in range(3, len(x) + 1):
        rec = PathRecorder(100.0)
        rec.extend(x[:n])
        assert reach[n - 3] == rec.reach
        np.testing.assert_array_equal(got[n - 3], index.distances(rec))


def test_no_distance_before_the_hand_moves() -> None:
    index = PathIndex.fit([reach_along((1, 0, 0)), reach_along((0, 1, 0))], [0, 1], 2, 100.0)
    rec = PathRecorder(100.0)
    rec.extend(np.full((20, 3), 0.2) + np.random.default_rng(0).normal(scale=1e-4, size=(20, 3)))
    np.testing.assert_array_equal(index.distances(rec), [0.0, 0.0])


def test_arrival_is_how_far_the_hand_has_slowed_from_its_peak() -> None:
    x = reach_along((1.0, 0.0, 0.0), 0.1, 101)
    rec = PathRecorder(100.0)
    assert rec.arrival == 0.0
    rec.extend(x[:10])
    assert rec.arrival < 0.05  # still speeding up
    rec.extend(x[10:51])
    assert rec.arrival < 0.05  # at its peak speed
    rec.extend(x[51:])
    assert rec.arrival > 0.95  # come to rest
    rec.extend(np.repeat(x[-1:], 10, axis=0))
    assert rec.arrival == 1.0


def test_the_rest_point_is_where_a_slowing_hand_will_stop() -> None:
    """Past its peak speed a minimum-jerk reach's rest point is nearer its end point than the hand
    is (up to the speed lag); before, it lies as far ahead as the hand has come; at rest it is
    the hand."""
    x = reach_along((1.0, 2.0, 0.5), 0.3, 101)
    rec = PathRecorder(100.0)
    with pytest.raises(ValueError, match="no samples"):
        _ = rec.rest_point
    rec.extend(x[:30])  # speeding up
    ahead = rec.rest_point - x[29]
    assert np.linalg.norm(ahead) == pytest.approx(np.linalg.norm(x[29] - x[0]))
    heading = x[29] - x[23]
    assert ahead @ heading / np.linalg.norm(ahead) / np.linalg.norm(heading) > 0.999
    for n in (60, 70, 80):  # slowing down, 10 to 2 cm short of the end point
        rec.extend(x[rec.count:n])
        assert np.linalg.norm(rec.rest_point - x[-1]) < 0.5 * np.linalg.norm(x[n - 1] - x[-1])
    rec.extend(x[90:])
    rec.extend(np.repeat(x[-1:], 10, axis=0))
    np.testing.assert_allclose(rec.rest_point, x[-1], atol=1e-12)


def test_the_rest_point_lies_along_the_heading_not_the_way_from_the_start() -> None:
    """A reach that turns a corner: past the corner the rest point lies ahead along the second
    leg, not along the line from the start."""
    first = reach_along((1.0, 0.0, 0.0), 0.15, 51)
    second = reach_along((0.0, 1.0, 0.0), 0.15, 61)[1:] - reach_along((0.0, 1.0, 0.0), 0.15, 61)[0]
    x = np.concatenate([first, first[-1] + second])
    rec = PathRecorder(100.0)
    rec.extend(x[:51 + 40])  # on the second leg, slowing down
    ahead = rec.rest_point - x[51 + 39]
    assert np.linalg.norm(ahead) > 0.005
    assert abs(ahead[0]) < 0.05 * np.linalg.norm(ahead)  # along +y, the second leg
    assert ahead[1] > 0
    np.testing.assert_allclose(rec.rest_point[1], x[-1][1], atol=0.03)
