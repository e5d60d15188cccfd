"""``evaluate --forecast``: the forecasts of every forecaster scored per observed fraction, on
small synthetic sets (two classes, persons anna, ben and carla; dmitri's movements to test a
model on), called in-process."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import pytest
from test_cli import PNG_MAGIC, assert_usage_error

from promp_predictor.cli import main
from promp_predictor.core import synth, write_dataset
from promp_predictor.core.forecast.evaluation import BASELINES, FORECASTERS
from promp_predictor.core.fractions import CALIBRATION_FRACTIONS

FRACTIONS = [str(float(f)) for f in CALIBRATION_FRACTIONS]  # "0.3" .. "0.9"
HORIZONS = ["0.25", "0.5", "1"]
UNCERTAIN = ("default", "paper", "euclidean", "oracle")  # the forecasters with 95% regions
SUMMARY_KEYS = {"count", "goal_error_median_cm", "goal_error_p90_cm", "path_error_median_cm",
                "path_error_p90_cm", "arrival_error_median_s", "arrival_error_median_share",
                "goal_coverage", "path_coverage", "arrival_coverage", "goal_radius_cm",
                "path_radius_cm", "arrival_width_s"}


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``persons``: 18 movements (3 per class of anna, ben and carla); ``test``: dmitri's 6;
    ``model``: trained on ``persons``."""
    return make_sets(tmp_path_factory.mktemp("forecast_cli"))


def make_sets(root: Path) -> dict[str, Path]:
    """``sets`` in ``root`` (test_assist_cli's too)."""
    movements = synth.table_set(3, {"Box": 12, "LT": 12})
    write_dataset(root / "persons", [m for m in movements if m.person != "dmitri"])
    write_dataset(root / "test", [m for m in movements if m.person == "dmitri"])
    rc, _, err = run(["train", str(root / "persons"), "-o", str(root / "model.npz")])
    assert rc == 0, err
    return {"persons": root / "persons", "test": root / "test", "model": root / "model.npz",
            "root": root}


@pytest.fixture(scope="module")
def lopo(sets: dict[str, Path]) -> tuple[dict, str, str, Path]:
    """``evaluate persons --lopo --forecast --json --plot``, once: its JSON, stdout, stderr and
    the --plot path."""
    out, plot = sets["root"] / "lopo.json", sets["root"] / "lopo.png"
    rc, stdout, stderr = run(["evaluate", str(sets["persons"]), "--lopo", "--forecast",
                              "--methods", "euclidean", "--fractions", "0.5", "--jobs", "1",
                              "--json", str(out), "--plot", str(plot), "--quiet"])
    assert rc == 0, stderr
    return json.loads(out.read_text()), stdout, stderr, plot


def check_numbers(summary: dict, uncertain: bool) -> None:
    """Every figure of a default-like forecaster's summary is a finite number (coverage in
    [0, 1]), its region figures too where it has 95% regions (else None)."""
    assert set(summary) == SUMMARY_KEYS and summary["count"] > 0
    for key in ("goal_error_median_cm", "goal_error_p90_cm", "arrival_error_median_s",
                "arrival_error_median_share"):
        assert isinstance(summary[key], float) and math.isfinite(summary[key]), key
    assert summary["goal_error_median_cm"] <= summary["goal_error_p90_cm"]
    for key in ("path_error_median_cm", "path_error_p90_cm"):
        assert list(summary[key]) == HORIZONS
        assert all(isinstance(v, float) and v >= 0 for v in summary[key].values())
    for key in ("goal_coverage", "arrival_coverage", "goal_radius_cm", "arrival_width_s"):
        assert (summary[key] is not None) == uncertain, key
    if uncertain:
        assert 0.0 <= summary["goal_coverage"] <= 1.0
        assert all(0.0 <= v <= 1.0 for v in summary["path_coverage"].values())
        assert all(v > 0 for v in summary["path_radius_cm"].values())


def test_lopo_forecast_json_has_every_forecaster_per_fraction(lopo) -> None:
    doc = lopo[0]
    assert {"dataset", "fractions", "calibration", "results"} < set(doc)  # as before, and:
    forecast = doc["forecast"]
    assert set(forecast) == {"fractions", "horizons_s", "forecasters", "left_out",
                             "per_fraction", "pooled"}
    assert forecast["fractions"] == [float(f) for f in FRACTIONS]
    assert forecast["horizons_s"] == [0.25, 0.5, 1.0]
    assert forecast["forecasters"] == list(FORECASTERS) and forecast["left_out"] == {}
    assert list(forecast["per_fraction"]) == list(FORECASTERS) == list(forecast["pooled"])
    for name in FORECASTERS:
        assert list(forecast["per_fraction"][name]) == FRACTIONS, name
        # every movement once per fraction, over the three folds
        assert all(s["count"] == 18 for s in forecast["per_fraction"][name].values())
        assert forecast["pooled"][name]["count"] == 18 * len(FRACTIONS)
    for name in ("default", "oracle", "minimum_jerk", "nearest_demonstration", "class_mean"):
        check_numbers(forecast["pooled"][name], name in ("default", "oracle"))
        for summary in forecast["per_fraction"][name].values():
            check_numbers(summary, name in ("default", "oracle"))
    # label_goal: its goal figures only; constant velocity never stops (no goal, no arrival)
    assert set(forecast["pooled"]["label_goal"]) == {"count", "goal_error_median_cm",
                                                     "goal_error_p90_cm"}
    still = forecast["pooled"]["constant_velocity"]
    assert still["goal_error_median_cm"] is None and still["arrival_error_median_s"] is None
    assert all(v > 0 for v in still["path_error_median_cm"].values())
    for name in ("paper", "euclidean"):  # regions of positions, no arrival interval
        pooled = forecast["pooled"][name]
        assert 0.0 <= pooled["goal_coverage"] <= 1.0 and pooled["arrival_coverage"] is None
    json.dumps(doc, allow_nan=False)  # no NaN anywhere: None where there is no figure
    # the oracle knows the class: at 90% observed its goal is no worse than default's
    at_90 = {n: forecast["per_fraction"][n]["0.9"]["goal_error_median_cm"]
             for n in ("default", "oracle")}
    assert at_90["oracle"] <= at_90["default"] + 1e-9


def test_lopo_forecast_prints_the_tables(lopo) -> None:
    _, stdout, _, _ = lopo
    assert "forecasts: " in stdout and "leave-one-person-out (126 predictions" in stdout
    for title in ("goal error (cm, median / p90)", "path error 0.25 s ahead",
                  "path error 0.5 s ahead", "path error 1 s ahead", "arrival error"):
        assert title in stdout
    for name in UNCERTAIN:
        assert f"coverage of {name}'s 95% regions" in stdout
    goal_table = stdout.split("goal error (cm, median / p90)\n")[1].split("\n\n")[0]
    header = goal_table.splitlines()[0].split()
    assert header == ["observed", *(n for n in FORECASTERS if n != "constant_velocity")]
    assert [line.split()[0] for line in goal_table.splitlines()[2:]] == \
        ["30%", "40%", "50%", "60%", "70%", "80%", "90%", "all"]
    path_table = stdout.split("path error 1 s ahead (cm, median / p90)\n")[1].split("\n\n")[0]
    assert "constant_velocity" in path_table and "label_goal" not in path_table


def test_lopo_forecast_writes_the_pictures(lopo) -> None:
    plot = lopo[3]
    for name in ("lopo.png", "lopo_reliability.png", "lopo_forecast.png",
                 "lopo_forecast_coverage.png"):
        path = plot.with_name(name)
        assert path.read_bytes()[:8] == PNG_MAGIC, name
        assert path.stat().st_size > 20_000


def test_model_forecast_adapted_and_without_training(sets: dict[str, Path]) -> None:
    """--model with --train --adapt-per-class 1: dmitri's other movements scored, adapted and
    not; without --train the nearest demonstration is left out, and said so."""
    out = sets["root"] / "adapted.json"
    rc, stdout, stderr = run(["evaluate", str(sets["test"]), "--model", str(sets["model"]),
                              "--train", str(sets["persons"]), "--methods", "euclidean",
                              "--fractions", "0.5", "--forecast", "--adapt-per-class", "1",
                              "--jobs", "1", "--json", str(out), "--quiet"])
    assert rc == 0, stderr
    doc = json.loads(out.read_text())
    forecast = doc["forecast"]
    assert doc["adaptation"]["per_class"] == 1 and set(forecast["unadapted"]) == \
        {"per_fraction", "pooled"}
    for part in (forecast, forecast["unadapted"]):
        assert list(part["pooled"]) == list(FORECASTERS)
        # 6 movements, 1 per class adapted on: 4 scored at each of 7 fractions
        assert all(s["count"] == 4 * len(FRACTIONS) for s in part["pooled"].values())
        check_numbers(part["pooled"]["default"], True)
    assert "unadapted (the same scored movements)" in stdout
    out = sets["root"] / "plain.json"
    rc, stdout, stderr = run(["evaluate", str(sets["test"]), "--model", str(sets["model"]),
                              "--methods", "euclidean", "--fractions", "0.5", "--forecast",
                              "--jobs", "1", "--json", str(out), "--quiet"])
    assert rc == 0, stderr
    forecast = json.loads(out.read_text())["forecast"]
    assert "nearest_demonstration" not in forecast["forecasters"]
    assert list(forecast["left_out"]) == ["nearest_demonstration"]
    assert "forecaster nearest_demonstration left out: it needs the training movements" in stderr
    assert "nearest_demonstration left out" in stdout
    assert set(BASELINES) - set(forecast["pooled"]) == {"nearest_demonstration"}


def test_forecasters_picks_a_subset(sets: dict[str, Path], capsys) -> None:
    out = sets["root"] / "subset.json"
    assert main(["evaluate", str(sets["test"]), "--model", str(sets["model"]), "--methods",
                 "euclidean", "--fractions", "0.5", "--forecast", "--forecasters",
                 "oracle,constant_velocity", "--jobs", "1", "--json", str(out), "--quiet"]) == 0
    forecast = json.loads(out.read_text())["forecast"]
    assert forecast["forecasters"] == ["oracle", "constant_velocity"]
    assert list(forecast["pooled"]) == ["oracle", "constant_velocity"]
    capsys.readouterr()
    # asked for by name, the nearest demonstration without training movements is an error
    assert main(["evaluate", str(sets["test"]), "--model", str(sets["model"]), "--forecast",
                 "--forecasters", "nearest_demonstration", "--quiet"]) == 1
    assert "nearest_demonstration needs the training movements" in capsys.readouterr().err
    # and --forecasters means nothing without --forecast, --forecast nothing with --unknown
    assert main(["evaluate", str(sets["test"]), "--model", str(sets["model"]),
                 "--forecasters", "default", "--quiet"]) == 1
    assert "--forecasters only go with --forecast" in capsys.readouterr().err
    assert main(["evaluate", str(sets["test"]), "--lopo", "--forecast", "--unknown", "LT",
                 "--quiet"]) == 1
    assert "--forecast does not go with --unknown" in capsys.readouterr().err


@pytest.mark.parametrize(("value", "message"), [
    ("default,kalman", "--forecasters: unknown kalman; choose from default, label_goal"),
    (",", "--forecasters: unknown (none)"),
])
def test_a_bad_forecaster_is_a_usage_error(tmp_path: Path, capsys, value: str,
                                           message: str) -> None:
    assert_usage_error(capsys, ["evaluate", str(tmp_path), "--lopo", "--forecast",
                                "--forecasters", value], message)
