"""``stream --forecast``: each online prediction's forecast scored against the recording's own
future (promp_predictor.online.forecast_scoring), on a scripted recording whose future is
known, and through the command on a small synthetic bag."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.cli import main
from promp_predictor.constants import NS
from promp_predictor.core import MovementModel, demo_model_path, make_method, synth
from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast
from promp_predictor.online import run_stream
from promp_predictor.online.forecast_scoring import (
    TruthTrack,
    forecast_rows,
    forecast_scores,
    format_forecast_scores,
    in_movements,
    observed_bin,
    true_future,
)
from promp_predictor.online.segmenter import SegmenterConfig
from promp_predictor.recordings import bagfile

RATE = 100.0
T0 = bagfile.STAMP0_NS
SPEED = np.array([0.5, 0.0, 0.0])  # m/s along x, from the origin at T0
ONSET, END = T0, T0 + NS  # the labelled movement: 1 s
SIGMA = 0.01  # the forecasts' standard deviation (m): a region of radius sqrt(7.81) cm
RADIUS_CM = 100 * math.sqrt(CHI2_95_3D) * SIGMA


def track() -> TruthTrack:
    """A 30 Hz sensor (stamps every 1/30 s) seeing the hand move at ``SPEED`` from 0.5 s
    before the onset to 0.5 s after the end (at rest there from the end on)."""
    stamps = T0 + np.round(np.arange(-15, 46) * NS / 30).astype(np.int64)
    t = np.clip((stamps - T0) / NS, 0.0, 1.0)
    return TruthTrack.of(stamps, t[:, None] * SPEED)


def linear(start_x: float, goal_x: float, arrival: float, interval: tuple[float, float]
           ) -> Forecast:
    """A forecast from ``start_x`` straight to ``goal_x`` (on x) at rest after ``arrival`` s,
    every position and the goal with covariance ``SIGMA``² I."""
    times = np.linspace(0.0, arrival, 61)
    means = np.zeros((61, 3))
    means[:, 0] = start_x + (goal_x - start_x) * times / arrival
    covs = np.repeat((SIGMA**2 * np.eye(3))[None], 61, axis=0)
    return Forecast(times, means, covs, np.array([goal_x, 0.0, 0.0]), SIGMA**2 * np.eye(3),
                    arrival, interval)


# At 0.5 s (x = 0.25) a forecast to x = 0.55 arriving in 0.6 s: on the true path at 0.25 s
# (x = 0.375) and 0.5 s ahead (x = 0.5, the end), 5 cm past the end point after it, 0.1 s
# late; at 0.8 s (x = 0.4) the exact rest: to 0.5 in 0.2 s.
HALF = (T0 + NS // 2, linear(0.25, 0.55, 0.6, (0.4, 0.55)))
LATE = (T0 + 8 * NS // 10, linear(0.4, 0.5, 0.2, (0.1, 0.3)))


def test_the_true_future_is_the_recording_resampled_to_the_model_rate() -> None:
    future = true_future(track(), (ONSET, END, "Box"), HALF[0], RATE)
    assert future.shape == (50, 3)  # 0.5 s to go at 100 Hz
    # interpolated between the 30 Hz poses by stamp: 10 ms after 0.5 s is x = 0.255
    np.testing.assert_allclose(future[:, 0], 0.25 + 0.5 * np.arange(1, 51) / RATE, atol=1e-12)
    np.testing.assert_allclose(future[-1], [0.5, 0.0, 0.0])  # the end point, not beyond
    assert true_future(track(), (ONSET, END, "Box"), END, RATE) is None  # nothing to go
    assert true_future(track(), (ONSET, END, "Box"), END - NS // 1000, RATE) is None


def test_the_scores_of_a_scripted_recording_are_the_hand_computed_ones() -> None:
    before = (T0 - NS // 4, HALF[1])  # at rest before the onset: not in a movement
    at_end = (END, LATE[1])  # at the end: no future to score
    rows = forecast_rows([before, HALF, LATE, at_end], [(ONSET, END, "Box")], track(), RATE)
    assert [f for f, _ in rows] == pytest.approx([0.5, 0.8])
    half, late = rows[0][1], rows[1][1]
    assert half["goal_error_m"] == pytest.approx(0.05)
    assert half["path_error_m"] == pytest.approx({"0.25": 0.0, "0.5": 0.0, "1": 0.05}, abs=1e-9)
    assert half["arrival_error_s"] == pytest.approx(0.1) and half["true_arrival_s"] == 0.5
    assert half["duration_s"] == 1.0
    assert half["goal_inside"] is False  # 5 cm from the mean, the region is 2.8 cm
    assert half["path_inside"] == {"0.25": True, "0.5": True, "1": False}
    assert half["arrival_inside"] is True and half["arrival_width_s"] == pytest.approx(0.15)
    assert half["goal_radius_m"] == pytest.approx(RADIUS_CM / 100)
    assert late["goal_error_m"] == pytest.approx(0.0, abs=1e-12)
    assert late["path_error_m"] == pytest.approx({"0.25": 0.0, "0.5": 0.0, "1": 0.0}, abs=1e-9)
    assert late["arrival_error_s"] == pytest.approx(0.0, abs=1e-12)
    assert late["goal_inside"] and all(late["path_inside"].values()) and late["arrival_inside"]

    section = forecast_scores([before, HALF, LATE, at_end], [(ONSET, END, "Box")], track(),
                              RATE, "default")
    assert section["forecasts"] == 4 and section["scored"] == 2
    pooled = section["all"]
    assert pooled["count"] == 2
    assert pooled["goal_error_median_cm"] == pytest.approx(2.5)  # of 5 and 0 cm
    assert pooled["goal_error_p90_cm"] == pytest.approx(4.5)  # numpy's linear percentile
    assert pooled["path_error_median_cm"] == pytest.approx({"0.25": 0, "0.5": 0, "1": 2.5},
                                                           abs=1e-7)
    assert pooled["arrival_error_median_s"] == pytest.approx(0.05)  # of 0.1 and 0 s
    assert pooled["arrival_error_median_share"] == pytest.approx(0.05)  # of 1 s
    assert pooled["goal_coverage"] == 0.5 and pooled["arrival_coverage"] == 1.0
    assert pooled["path_coverage"] == {"0.25": 1.0, "0.5": 1.0, "1": 0.5}
    assert pooled["goal_radius_cm"] == pytest.approx(RADIUS_CM)
    assert pooled["arrival_width_s"] == pytest.approx((0.15 + 0.2) / 2)
    assert list(section["by_fraction"]) == ["0.5", "0.8"]
    assert section["by_fraction"]["0.5"]["goal_error_median_cm"] == pytest.approx(5.0)
    assert section["by_fraction"]["0.8"]["goal_coverage"] == 1.0
    json.dumps(section, allow_nan=False)
    text = format_forecast_scores(section)
    assert "forecasts of default: 2 of 4 scored" in text and "coverage of the 95%" in text


def test_which_stamps_are_in_movements() -> None:
    segments = [(300, 400, "b"), (100, 200, "a"), (200, 250, "c")]  # in any order, touching
    stamps = [50, 100, 150, 200, 225, 250, 260, 300, 400, 401]
    assert in_movements(stamps, segments).tolist() == [False, True, True, True, True, True,
                                                       False, True, True, False]
    assert not in_movements(stamps, []).any()


def test_observed_fraction_bins_are_centred_on_the_tenths() -> None:
    assert [observed_bin(f) for f in (0.0, 0.049, 0.05, 0.25, 0.3, 0.349, 0.35, 0.96, 1.0)] \
        == [0.0, 0.0, 0.1, 0.3, 0.3, 0.3, 0.4, 1.0, 1.0]


def test_run_stream_attaches_the_forecast_only_when_asked() -> None:
    model = MovementModel.load(demo_model_path())
    stream = synth.continuous_stream(0, 1)
    poses = [(T0 + round(t * 1e9), "world", x) for t, x in zip(stream.t[:250],
                                                               stream.xyz[:250])]
    plain, _ = run_stream(poses, make_method("default", model), SegmenterConfig(), 0.8)
    with_forecast, _ = run_stream(poses, make_method("default", model), SegmenterConfig(),
                                  0.8, forecast=True)
    assert plain and all(p.forecast is None for p in plain)
    assert all(isinstance(p.forecast, Forecast) for p in with_forecast)
    assert [(p.stamp_ns, p.prediction.label) for p in plain] == \
        [(p.stamp_ns, p.prediction.label) for p in with_forecast]  # nothing else changes
    last = with_forecast[-1]
    assert np.linalg.norm(last.forecast.means[0] - poses[-1][2]) < 0.02  # from the newest


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def test_stream_json_has_the_forecast_section(tmp_path: Path) -> None:
    bag = tmp_path / "session"
    bagfile.synth_bag(bag, 2, 1)  # one reach per class, with ground truth
    out = tmp_path / "stream.json"
    rc, stdout, stderr = run(["stream", str(bag), "--forecast", "--json", str(out), "--quiet"])
    assert rc == 0, stderr
    doc = json.loads(out.read_text())
    section = doc["forecast"]
    assert set(section) == {"method", "horizons_s", "forecasts", "scored", "all",
                            "by_fraction"}
    assert section["method"] == "default" and section["horizons_s"] == [0.25, 0.5, 1.0]
    # forecast: the predictions during labelled movements; scored: those before the end
    assert 0 < section["scored"] <= section["forecasts"] == doc["predictions"]
    pooled = section["all"]
    assert pooled["count"] == section["scored"]
    assert sum(s["count"] for s in section["by_fraction"].values()) == section["scored"]
    assert all(0.0 <= float(f) <= 1.0 for f in section["by_fraction"])
    for key in ("goal_error_median_cm", "goal_error_p90_cm", "arrival_error_median_s",
                "goal_coverage", "goal_radius_cm"):
        assert isinstance(pooled[key], float) and math.isfinite(pooled[key]), key
    assert all(isinstance(v, float) for v in pooled["path_error_median_cm"].values())
    assert "forecasts of default:" in stdout and "coverage of the 95% regions" in stdout
    # without --forecast the report is as it was
    rc, stdout, _ = run(["stream", str(bag), "--json", str(out), "--quiet"])
    assert rc == 0 and "forecast" not in json.loads(out.read_text())
    assert "forecasts of" not in stdout
    rc, _, stderr = run(["stream", str(bag), "--forecast", "--sweep", "0.5:0.9:0.1",
                         "--quiet"])
    assert rc == 1 and "--forecast does not go with --sweep" in stderr
