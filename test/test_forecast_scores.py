"""The forecast's scores (promp_predictor.core.forecast.scores), on synthetic forecasts of known
error and coverage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import chi2

from promp_predictor.core.forecast.baselines import constant_velocity
from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast
from promp_predictor.core.forecast.scores import (
    score_one,
    summarise,
    summarise_by_fraction,
    true_positions,
)

RATE = 100.0
V = np.array([0.3, -0.4, 0.0])  # 0.5 m/s: one sample is 5 mm


def line(k: int) -> np.ndarray:
    """The true future: k samples at V after the newest observed one (at the origin)."""
    return np.arange(1, k + 1)[:, None] / RATE * V


def follow(future: np.ndarray, offset: np.ndarray, arrival_shift: float = 0.0,
           **uncertainty) -> Forecast:
    """A forecast of ``future`` (after the origin) at its own times, moved by ``offset``."""
    means = np.concatenate([np.zeros((1, 3)), future]) + offset
    times = np.arange(len(means)) / RATE
    return Forecast(times, means, uncertainty.get("covs"), means[-1].copy(),
                    uncertainty.get("goal_cov"), len(future) / RATE + arrival_shift,
                    uncertainty.get("interval"))


def test_an_offset_of_two_centimetres_is_a_path_and_goal_error_of_two() -> None:
    future = line(150)
    offset = np.array([0.0, 0.0, 0.02])
    row = score_one(follow(future, offset, arrival_shift=0.1), future, RATE, 2.0)
    assert row["path_error_m"] == pytest.approx({"0.25": 0.02, "0.5": 0.02, "1": 0.02})
    assert row["goal_error_m"] == pytest.approx(0.02)
    assert row["arrival_error_s"] == pytest.approx(0.1) and row["true_arrival_s"] == 1.5
    assert row["goal_inside"] is None and row["path_inside"] is None
    assert row["arrival_inside"] is None and row["arrival_width_s"] is None
    early = score_one(follow(future, offset, arrival_shift=-0.3), future, RATE, 2.0)
    assert early["arrival_error_s"] == pytest.approx(-0.3)  # signed: forecast minus truth


def test_the_truth_h_ahead_is_the_future_sample_at_h() -> None:
    """A forecast that is the future itself has no error; one a sample late (or early) has one
    sample's distance (5 mm) at every horizon: future[round(h rate) - 1] is the truth at h."""
    future = line(150)
    assert score_one(follow(future, np.zeros(3)), future, RATE, 2.0)["path_error_m"] == \
        pytest.approx({"0.25": 0.0, "0.5": 0.0, "1": 0.0}, abs=1e-12)
    late = Forecast(np.arange(151) / RATE, np.concatenate([np.zeros((2, 3)), future[:-1]]),
                    None, future[-1], None, 1.5)
    assert score_one(late, future, RATE, 2.0)["path_error_m"] == \
        pytest.approx({"0.25": 0.005, "0.5": 0.005, "1": 0.005})
    np.testing.assert_array_equal(true_positions(future, RATE, [0.01, 0.25, 1.0]),
                                  future[[0, 24, 99]])
    with pytest.raises(ValueError):
        true_positions(future, RATE, [0.001])


def test_a_horizon_past_the_end_compares_with_the_end_point() -> None:
    """The movement ends 0.4 s ahead; a forecast that goes on at V: 0.1 s past the end at
    0.5 s (5 cm from the end point), 0.6 s past it at 1 s (30 cm)."""
    future = line(40)
    going_on = line(300)
    row = score_one(follow(going_on, np.zeros(3)), future, RATE, 1.0)
    assert row["path_error_m"] == pytest.approx({"0.25": 0.0, "0.5": 0.05, "1": 0.30},
                                                abs=1e-12)
    assert row["goal_error_m"] == pytest.approx(2.6 * 0.5)
    assert row["true_arrival_s"] == pytest.approx(0.4)
    np.testing.assert_array_equal(true_positions(future, RATE, [0.5, 1.0]), future[[-1, -1]])


COV = np.array([[4.0, 1.0, 0.5], [1.0, 2.0, -0.3], [0.5, -0.3, 1.0]]) * 1e-4  # (m²) correlated


def coverage_rows(shrink: float, n: int = 20000) -> list[dict]:
    """``n`` predictions whose truths (the whole future at one point) are drawn from N(mu, COV)
    (seed 7), each forecast at mu with COV times ``shrink``."""
    rng = np.random.default_rng(7)
    mu = np.array([0.2, 0.1, 0.3])
    covs = np.repeat((COV * shrink)[None], 3, axis=0)
    forecast = Forecast(np.array([0.0, 1.0, 2.0]), np.tile(mu, (3, 1)), covs, mu, COV * shrink,
                        1.0, (0.9, 1.1))
    truths = rng.multivariate_normal(mu, COV, size=n)
    return [score_one(forecast, np.repeat(t[None], 120, axis=0), RATE, 2.0) for t in truths]


@pytest.mark.parametrize("shrink", [1.0, 0.25])
def test_coverage_of_the_95_percent_regions(shrink: float) -> None:
    """With the true covariance the goal and every horizon hold 95% (within 0.01) of 20000
    truths; with a quarter of it (half the spread) P(chi2_3 <= 7.81 / 4) = 41.7%. The regions'
    size is sqrt(7.81) det(cov)^(1/6)."""
    summary = summarise(coverage_rows(shrink))
    expected = chi2.cdf(CHI2_95_3D * shrink, 3)
    assert summary["count"] == 20000
    assert summary["goal_coverage"] == pytest.approx(expected, abs=0.01)
    for h in ("0.25", "0.5", "1"):
        assert summary["path_coverage"][h] == pytest.approx(expected, abs=0.01)
    radius = 100 * math.sqrt(CHI2_95_3D) * np.linalg.det(COV * shrink) ** (1 / 6)
    assert summary["goal_radius_cm"] == pytest.approx(radius)
    assert summary["path_radius_cm"] == pytest.approx(dict.fromkeys(("0.25", "0.5", "1"), radius))
    assert summary["arrival_coverage"] == 0.0  # the truth is 1.2 s, the interval 0.9 to 1.1
    assert summary["arrival_width_s"] == pytest.approx(0.2)


def test_arrival_inside_its_interval_and_its_width() -> None:
    future = line(150)  # arrives in 1.5 s
    def row(interval):
        f = follow(future, np.zeros(3), interval=interval)
        return score_one(f, future, RATE, 2.0)
    assert row((1.0, 1.6))["arrival_inside"] is True
    assert row((1.0, 1.6))["arrival_width_s"] == pytest.approx(0.6)
    assert row((1.5, 1.6))["arrival_inside"] is True  # its ends count
    assert row((1.55, 1.9))["arrival_inside"] is False
    assert row((1.0, 1.45))["arrival_inside"] is False
    assert row((1.0, 1.6))["goal_inside"] is None  # no position covariance


def rows_with_goal_errors(errors_cm: list[float], durations: list[float] | None = None,
                          arrival_shifts: list[float] | None = None) -> list[dict]:
    future = line(150)
    n = len(errors_cm)
    durations = durations or [2.0] * n
    shifts = arrival_shifts or [0.0] * n
    return [score_one(follow(future, np.array([e / 100, 0, 0]), s), future, RATE, d)
            for e, d, s in zip(errors_cm, durations, shifts)]


def test_median_and_p90_of_the_errors() -> None:
    """Errors 1..10 cm: median 5.5, p90 9.1 (linear between order statistics: neither the 9th
    nor the 10th value); the same at every horizon (the offset is constant)."""
    summary = summarise(rows_with_goal_errors([float(e) for e in range(10, 0, -1)]))
    assert summary["goal_error_median_cm"] == pytest.approx(5.5)
    assert summary["goal_error_p90_cm"] == pytest.approx(9.1)
    for h in ("0.25", "0.5", "1"):
        assert summary["path_error_median_cm"][h] == pytest.approx(5.5)
        assert summary["path_error_p90_cm"][h] == pytest.approx(9.1)
    assert summary["goal_coverage"] is None and summary["path_coverage"]["1"] is None
    assert summary["goal_radius_cm"] is None and summary["arrival_width_s"] is None


def test_arrival_errors_absolute_and_as_a_share_of_the_duration() -> None:
    """Arrival errors -0.4, 0.1, 0.2 s: median |error| 0.2 s; over durations 1, 2 and 0.5 s
    the shares 0.4, 0.05, 0.4: median 0.4 (not 0.2 / the median duration 1 = 0.2)."""
    rows = rows_with_goal_errors([1.0, 1.0, 1.0], durations=[1.0, 2.0, 0.5],
                                 arrival_shifts=[-0.4, 0.1, 0.2])
    summary = summarise(rows)
    assert summary["arrival_error_median_s"] == pytest.approx(0.2)
    assert summary["arrival_error_median_share"] == pytest.approx(0.4)


def test_nan_goals_and_arrivals_are_skipped() -> None:
    """Constant velocity has no goal nor arrival: its rows count, their path errors count, their
    NaN goal and arrival errors do not (None when no row has one)."""
    future = line(150)
    cv = score_one(constant_velocity(np.zeros((10, 3)), RATE), future, RATE, 2.0)
    assert math.isnan(cv["goal_error_m"]) and math.isnan(cv["arrival_error_s"])
    assert cv["path_error_m"]["1"] == pytest.approx(0.5)  # at rest: 1 s at V behind
    alone = summarise([cv, cv])
    assert alone["count"] == 2 and alone["goal_error_median_cm"] is None
    assert alone["arrival_error_median_s"] is None and alone["arrival_error_median_share"] is None
    assert alone["path_error_median_cm"]["1"] == pytest.approx(50.0)
    mixed = summarise([cv, *rows_with_goal_errors([2.0, 4.0], arrival_shifts=[0.1, 0.3])])
    assert mixed["count"] == 3
    assert mixed["goal_error_median_cm"] == pytest.approx(3.0)
    assert mixed["arrival_error_median_s"] == pytest.approx(0.2)
    assert mixed["path_error_median_cm"]["1"] == pytest.approx(4.0)  # 2, 4 and 50 cm


def test_summaries_are_plain_json_and_grouped_by_fraction() -> None:
    rows = rows_with_goal_errors([1.0, 2.0, 3.0, 6.0])
    grouped = summarise_by_fraction([(0.5, rows[0]), (0.25, rows[1]), (np.float64(0.5), rows[2]),
                                     (0.25, rows[3])])
    assert list(grouped) == ["0.25", "0.5"]
    assert grouped["0.25"]["count"] == 2 and grouped["0.5"]["count"] == 2
    assert grouped["0.25"]["goal_error_median_cm"] == pytest.approx(4.0)
    assert grouped["0.5"]["goal_error_median_cm"] == pytest.approx(2.0)
    text = json.dumps(grouped, allow_nan=False)
    assert json.loads(text) == grouped
    empty = summarise([])
    assert empty["count"] == 0 and empty["goal_error_median_cm"] is None
    json.dumps(empty, allow_nan=False)
    for value in summarise(coverage_rows(1.0, 50)).values():
        for v in value.values() if isinstance(value, dict) else [value]:
            assert type(v) in (float, int)


def test_an_empty_future_is_an_error() -> None:
    with pytest.raises(ValueError):
        score_one(follow(line(5), np.zeros(3)), np.zeros((0, 3)), RATE, 1.0)
