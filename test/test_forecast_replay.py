"""``replay --forecast``: the forecasts the node publishes on ``~/forecast/*`` (over DDS) are
captured, decoded back into the library's ``Forecast`` and scored against the recording's own
future, as ``stream --forecast`` scores them without DDS."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.online.forecast_scoring import captured_forecasts, published_forecast
from promp_predictor.recordings import bagfile

TOPIC = "/optitrack/wrist/pose"


def a_forecast() -> Forecast:
    times = np.array([0.0, 0.05, 0.1, 0.15])
    means = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.02, 0, 0], [0.03, 0, 0]])
    covs = np.array([np.diag([1e-4, 2e-4, 3e-4]) * (1 + i) for i in range(4)])
    covs[:, 0, 1] = covs[:, 1, 0] = 1e-5
    return Forecast(times, means, covs, np.array([0.035, 0.0, 0.0]), covs[-1] * 2, 0.12,
                    (0.05, 0.4))


def test_the_published_messages_decode_to_the_forecast_they_were_filled_from() -> None:
    """``ForecastOutputs.fill`` then ``published_forecast``: the points before the arrival
    and the goal at the arrival, their covariances and the arrival's interval."""
    from promp_predictor.ros.outputs import ForecastOutputs, forecast_points

    forecast, out = a_forecast(), ForecastOutputs()
    out.fill(10**9, "world", forecast)
    positions = np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                          for p in out.path.poses])
    decoded = published_forecast(positions, np.array(out.uncertainty.data).reshape(-1, 7),
                                 tuple(out.arrival.data))
    times, means, covs = forecast_points(forecast)
    np.testing.assert_allclose(decoded.times, times)
    np.testing.assert_allclose(decoded.means, means)
    np.testing.assert_allclose(decoded.covs, covs)
    np.testing.assert_allclose(decoded.goal, forecast.goal)
    np.testing.assert_allclose(decoded.goal_cov, forecast.goal_cov)
    assert decoded.arrival == pytest.approx(0.12) and decoded.arrival_interval == (0.05, 0.4)
    with pytest.raises(ValueError, match="do not pair"):
        captured_forecasts([(0, positions)], [], [])


def test_replay_scores_the_forecasts_the_node_published(tmp_path: Path, domain_id: int) -> None:
    """A 4-movement synthetic recording through the node over DDS with ``forecast``: the
    forecasts during the reaches are captured and scored; their figures are numbers; more
    passes than one are refused before anything runs."""
    from promp_predictor.ros.replay import replay_bag

    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=5, movements_per_class=1, pose_topic=TOPIC)
    report = replay_bag(bag, rate=2.0, domain_id=domain_id, forecast=True)
    section = report["forecast"]
    assert section["forecasts"] > 0 and 0 < section["scored"] <= section["forecasts"]
    pooled = section["all"]
    assert pooled["count"] == section["scored"]
    assert 0.0 < pooled["goal_error_median_cm"] < 50.0
    assert 0.0 <= pooled["goal_coverage"] <= 1.0 and pooled["arrival_coverage"] is not None
    assert set(pooled["path_error_median_cm"]) == {"0.25", "0.5", "1"}
    with pytest.raises(ValueError, match="one pass"):
        replay_bag(bag, rate=2.0, domain_id=domain_id, forecast=True, passes=2)
