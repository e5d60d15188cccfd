"""The forecast baselines (promp_predictor.core.forecast.baselines), on known answers."""

from __future__ import annotations

import time

import numpy as np
import pytest

from promp_predictor.core.forecast.baselines import (
    MIN_REMAINING_S,
    NearestDemonstration,
    class_mean,
    constant_velocity,
    minimum_jerk,
    minimum_jerk_to_class,
    nearest_demonstration,
    velocity,
)
from promp_predictor.core.model import MovementModel

RATE = 100.0
A, B = np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.3, 0.1])


def reach(start: tuple | np.ndarray, delta: np.ndarray, duration_s: float) -> np.ndarray:
    """A straight minimum-jerk reach from ``start`` by ``delta`` in ``duration_s``, at RATE."""
    tau = np.linspace(0.0, 1.0, round(duration_s * RATE) + 1)[:, None]
    return np.asarray(start, float) + delta * tau**3 * (10 - 15 * tau + 6 * tau**2)


def no_uncertainty(f) -> bool:
    return f.covs is None and f.goal_cov is None and f.arrival_interval is None


@pytest.fixture(scope="module")
def model() -> MovementModel:
    """Class a: three reaches by A (1.0, 1.1, 1.2 s), class b: two by B (0.8, 0.9 s), from
    different starts."""
    demos = [reach((0, 0, 0), A, 1.0), reach((0.1, 0, 0), A, 1.1), reach((0, 0.1, 0), A, 1.2),
             reach((0, 0, 0), B, 0.8), reach((0, 0, 0.05), B, 0.9)]
    return MovementModel.fit(demos, ["a", "a", "a", "b", "b"], rate_hz=RATE)


def test_constant_velocity_extrapolates_a_straight_line_exactly() -> None:
    p0, v = np.array([0.1, -0.2, 0.3]), np.array([0.4, 0.1, -0.2])
    x = p0 + np.arange(50)[:, None] / RATE * v
    f = constant_velocity(x, RATE)
    np.testing.assert_allclose(f.times, 0.05 * np.arange(101), atol=1e-12)
    assert f.times[-1] == 5.0
    np.testing.assert_allclose(f.means, x[-1] + f.times[:, None] * v, atol=1e-12)
    np.testing.assert_allclose(f.at(np.array([0.25, 1.0]))[0],
                               p0 + (49 / RATE + np.array([[0.25], [1.0]])) * v, atol=1e-12)
    assert np.all(np.isnan(f.goal)) and np.isnan(f.arrival) and no_uncertainty(f)


def test_constant_velocity_is_the_last_five_samples_velocity() -> None:
    """At rest, then 5 samples at v: the velocity is v (the rest before does not count) with
    the default window, a fifth of it over 21 samples; one sample has none."""
    v = np.array([0.5, 0.0, 0.0])
    x = np.concatenate([np.zeros((40, 3)), np.arange(1, 5)[:, None] / RATE * v])
    np.testing.assert_allclose(velocity(x, RATE), v, atol=1e-12)
    np.testing.assert_allclose(velocity(x, RATE, window=21), v / 5, atol=1e-12)
    np.testing.assert_allclose(constant_velocity(x, RATE).means[20], x[-1] + v, atol=1e-12)
    np.testing.assert_array_equal(velocity(x[:1], RATE), np.zeros(3))
    assert constant_velocity(x, RATE, horizon_s=1.0).times[-1] == 1.0


def test_minimum_jerk_from_rest_is_halfway_at_half_time_and_stops_at_the_goal() -> None:
    x, goal = np.tile([0.1, 0.2, 0.0], (30, 1)), np.array([0.4, 0.0, 0.2])
    f = minimum_jerk(x, RATE, goal, 1.0)
    assert f.arrival == 1.0 and f.times[-1] == 1.0 and len(f.times) == 21 and no_uncertainty(f)
    np.testing.assert_array_equal(f.goal, goal)
    np.testing.assert_allclose(f.at(np.array([0.5]))[0][0], (x[-1] + goal) / 2, atol=1e-12)
    np.testing.assert_allclose(f.means[0], x[-1], atol=1e-12)
    np.testing.assert_allclose(f.means[-1], goal, atol=1e-12)
    # a quarter of the time in: s(1/4) = 0.103515625 of the way (10 s^3 - 15 s^4 + 6 s^5)
    np.testing.assert_allclose(f.means[5], x[-1] + 0.103515625 * (goal - x[-1]), atol=1e-12)


def test_minimum_jerk_starts_at_the_current_velocity_and_ends_at_rest() -> None:
    """Finely sampled: the start velocity is the prefix's, the end velocity and acceleration
    zero, the goal reached at the remaining time."""
    v = np.array([0.3, -0.1, 0.05])
    x = np.arange(20)[:, None] / RATE * v
    goal, step = np.array([0.5, 0.1, -0.1]), 1e-4
    f = minimum_jerk(x, RATE, goal, 0.8, step_s=step)
    speed = np.diff(f.means, axis=0) / step
    np.testing.assert_allclose(speed[0], v, atol=1e-3)
    np.testing.assert_allclose(speed[-1], 0.0, atol=1e-3)
    np.testing.assert_allclose((speed[1] - speed[0]) / step, 0.0, atol=0.05)  # no start accel
    np.testing.assert_allclose((speed[-1] - speed[-2]) / step, 0.0, atol=0.05)
    np.testing.assert_allclose(f.means[-1], goal, atol=1e-12)
    assert f.arrival == 0.8


def test_minimum_jerk_takes_at_least_the_floor() -> None:
    f = minimum_jerk(np.zeros((5, 3)), RATE, np.ones(3), 0.01)
    assert f.arrival == MIN_REMAINING_S and f.times[-1] == MIN_REMAINING_S


def test_minimum_jerk_to_class_goes_to_the_class_end_in_its_remaining_time(
        model: MovementModel) -> None:
    x = reach((1.0, 1.0, 0.0), A, 1.1)[:45]  # 0.44 s elapsed
    f = minimum_jerk_to_class(x, RATE, model, 0)
    np.testing.assert_allclose(f.goal, model.end_points[0])
    np.testing.assert_allclose(model.end_points[0], [0.4 / 3 + 0.2, 0.1 / 3, 0.0])
    assert f.arrival == pytest.approx(1.1 - 0.44, abs=1e-12)
    g = minimum_jerk_to_class(x, RATE, model, 1)
    np.testing.assert_allclose(g.goal, [0.0, 0.3, 0.125])
    assert g.arrival == pytest.approx(0.85 - 0.44, abs=1e-12)
    late = minimum_jerk_to_class(reach((0, 0, 0), A, 2.0), RATE, model, 0)
    assert late.arrival == MIN_REMAINING_S


def test_class_mean_is_the_relative_mean_from_the_first_sample(model: MovementModel) -> None:
    """A class-a reach of the class's mean duration (1.1 s) from elsewhere, 0.44 s in: the
    phase is 0.4, the rest follows that reach (as the class mean, translated to x[0]), its goal
    is x[0] + A, its arrival 0.66 s."""
    start = np.array([1.0, 1.0, 0.0])
    full = reach(start, A, 1.1)
    x = full[:45]
    f = class_mean(x, RATE, model, 0)
    assert no_uncertainty(f)
    assert f.arrival == pytest.approx(0.66, abs=1e-12) and f.times[-1] == f.arrival
    np.testing.assert_allclose(f.goal, start + A, atol=2e-4)
    tau = np.minimum(0.4 + f.times / 1.1, 1.0)[:, None]
    np.testing.assert_allclose(f.means, start + A * tau**3 * (10 - 15 * tau + 6 * tau**2),
                               atol=2e-4)
    np.testing.assert_allclose(f.means[0], x[-1], atol=2e-4)
    other = class_mean(x, RATE, model, 1)
    np.testing.assert_allclose(other.goal, start + B, atol=2e-4)
    assert other.arrival == pytest.approx(0.85 - 0.44, abs=1e-12)


def test_class_mean_past_the_mean_duration_is_at_its_goal(model: MovementModel) -> None:
    x = reach((0.5, 0.0, 0.0), A, 1.5)
    f = class_mean(x, RATE, model, 0)
    assert f.arrival == 0.0 and len(f.times) == 1
    np.testing.assert_allclose(f.means[0], f.goal)
    np.testing.assert_allclose(f.goal, x[0] + A, atol=2e-4)


def synthetic_demos() -> list[np.ndarray]:
    """Four reaches in different directions, of different durations, from different starts."""
    return [reach((0, 0, 0), np.array([0.3, 0, 0]), 1.0),
            reach((0.2, 0, 0), np.array([0, 0.3, 0]), 1.2),
            reach((0, 0.5, 0), np.array([0.2, 0.2, 0.1]), 0.9),
            reach((0, 0, 0.3), np.array([-0.3, 0, 0]), 1.4)]


@pytest.mark.parametrize("stride", [1, 2, 3])
@pytest.mark.parametrize("j", [0, 1, 2, 3])
def test_nearest_demonstration_picks_the_demo_and_its_rest(j: int, stride: int) -> None:
    """A demonstration's own first 40 samples, elsewhere: that demonstration, matched at its
    sample 39 (at no cost on the full grid); the forecast is its rest from there moved to the
    newest position, at its own timing."""
    demos = synthetic_demos()
    offset = np.array([0.7, -0.4, 0.2])
    x = demos[j][:40] + offset
    nd = NearestDemonstration(demos, RATE, stride)
    chosen, m, cost = nd.match(x)
    assert (chosen, m) == (j, 39)
    assert cost == pytest.approx(0.0, abs=1e-12) if stride == 1 else cost < 0.01
    f = nd.forecast(x)
    rest = len(demos[j]) - 40
    assert f.arrival == pytest.approx(rest / RATE) and no_uncertainty(f)
    np.testing.assert_allclose(f.times, np.arange(rest + 1) / RATE)
    np.testing.assert_allclose(f.means, demos[j][39:] + offset, atol=1e-12)
    np.testing.assert_allclose(f.goal, demos[j][-1] + offset, atol=1e-12)
    g = nearest_demonstration(x, demos, RATE, stride)
    np.testing.assert_array_equal(g.means, f.means)


def test_nearest_demonstration_follows_a_slower_person() -> None:
    """Demonstration 1 at 0.8 times its speed (1.5 s), 0.6 s in (where the demonstration is at
    0.48 s): demonstration 1, matched within two samples of 48, its goal within 5 mm."""
    demos = synthetic_demos()
    slow = reach((0.5, 0.5, 0.5), np.array([0, 0.3, 0]), 1.5)
    nd = NearestDemonstration(demos, RATE)
    j, m, _ = nd.match(slow[:61])
    assert j == 1 and abs(m - 48) <= 2
    f = nd.forecast(slow[:61])
    assert f.arrival == pytest.approx((len(demos[1]) - 1 - m) / RATE)
    np.testing.assert_allclose(f.goal, slow[-1], atol=5e-3)


def test_nearest_demonstration_at_a_demo_end_and_from_one_sample() -> None:
    demos = synthetic_demos()
    f = nearest_demonstration(demos[0] + 1.0, demos, RATE)
    assert f.arrival == 0.0 and len(f.times) == 1
    np.testing.assert_allclose(f.goal, demos[0][-1] + 1.0)
    one = nearest_demonstration(np.ones((1, 3)), demos, RATE)
    assert np.all(np.isfinite(one.means)) and one.arrival > 0.8
    with pytest.raises(ValueError):
        NearestDemonstration([], RATE)


def test_nearest_demonstration_is_fast() -> None:
    """120 demonstrations of 400 samples against a 400-sample prefix: well under 50 ms a call
    (about 11 ms measured on one core)."""
    rng = np.random.default_rng(3)
    demos = [np.cumsum(rng.normal(0.0, 1e-3, (400, 3)), axis=0) for _ in range(120)]
    x = np.cumsum(rng.normal(0.0, 1e-3, (400, 3)), axis=0)
    nd = NearestDemonstration(demos, RATE)
    nd.forecast(x)  # compiled (or loaded from numba's cache) first
    times = []
    for _ in range(5):
        start = time.perf_counter()
        nd.forecast(x)
        times.append(time.perf_counter() - start)
    assert min(times) < 0.05, times
