"""The threshold sweep: one pass, thresholds applied afterwards, the same as separate runs."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from promp_predictor.cli import main
from promp_predictor.cli.demo import REPO, demo_bag_path, demo_model_path
from promp_predictor.online import sweep
from promp_predictor.online.param_file import load_params
from promp_predictor.online.trace import OnlineTrace
from promp_predictor.recordings.bag_stream import stream_bag

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
THRESHOLDS = (0.5, 0.7, 0.85, 0.95)


@pytest.mark.parametrize("method", ["default", "euclidean"])
def test_sweep_equals_separate_runs(method: str) -> None:
    recorded = OnlineTrace()
    stream_bag(demo_bag_path(), demo_model_path(), {"threshold": 0.0, "method": method},
               trace=recorded)
    rows = sweep.sweep(recorded, THRESHOLDS)
    for row in rows:
        separate = OnlineTrace()
        report = stream_bag(demo_bag_path(), demo_model_path(),
                            {"threshold": row["threshold"], "method": method}, trace=separate)
        assert separate.labels == sweep.labels_at(recorded, row["threshold"])
        assert row == {"threshold": row["threshold"], **sweep.scores(report)}
    precisions = [r["precision"] for r in rows]
    assert precisions == sorted(precisions) or method == "euclidean"


def test_parse_sweep() -> None:
    assert sweep.parse_sweep("0.5:0.95:0.05") == [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85,
                                                  0.9, 0.95]
    assert sweep.parse_sweep("0.8:0.8:0.1") == [0.8]
    for bad in ("0.5:0.9", "a:b:c", "0.9:0.5:0.1", "0:1:0", "0:1.5:0.1"):
        with pytest.raises(argparse.ArgumentTypeError, match="--sweep"):
            sweep.parse_sweep(bad)


def test_choose_the_lowest_threshold_with_the_precision() -> None:
    rows = [{"threshold": t, "precision": p} for t, p in ((0.5, 0.8), (0.6, 0.92), (0.7, 0.89),
                                                          (0.8, 0.95))]
    assert sweep.choose(rows, 0.9)["threshold"] == 0.6
    assert sweep.choose(rows, 0.99) is None


def test_write_threshold_keeps_everything_else(tmp_path: Path) -> None:
    original = (REPO / "config" / "params.yaml").read_text()
    path = tmp_path / "params.yaml"
    path.write_text(original)
    sweep.write_threshold(path, 0.65)
    changed = [(a, b) for a, b in zip(original.splitlines(), path.read_text().splitlines())
               if a != b]
    assert changed == [("    threshold: 0.8", "    threshold: 0.65")]
    assert len(original.splitlines()) == len(path.read_text().splitlines())
    assert load_params(path)["threshold"] == 0.65
    wildcard = tmp_path / "wild.yaml"
    wildcard.write_text("# mine\n/**:\n  ros__parameters:\n    reset_time: 0.4  # slower\n")
    sweep.write_threshold(wildcard, 0.9)
    assert wildcard.read_text() == ("# mine\n/**:\n  ros__parameters:\n    reset_time: 0.4  # "
                                    "slower\n    threshold: 0.9\n")
    fresh = tmp_path / "new.yaml"
    sweep.write_threshold(fresh, 1.0)
    assert load_params(fresh)["threshold"] == 1.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.yaml", "params.yaml", "wild.yaml"]


def test_stream_sweep_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / "params.yaml"
    params.write_text((REPO / "config" / "params.yaml").read_text())
    rc = main(["stream", str(demo_bag_path()), "--sweep", "0.5:0.95:0.05", "--plot",
               str(tmp_path / "plots"), "--write-params", str(params), "--min-precision",
               "0.775", "--json", str(tmp_path / "sweep.json"), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    result = json.loads((tmp_path / "sweep.json").read_text())
    assert [r["threshold"] for r in result["rows"]] == sweep.parse_sweep("0.5:0.95:0.05")
    proposed = result["proposed"]
    assert f"proposed threshold: {proposed:g}" in out and "None share" in out
    assert load_params(params)["threshold"] == proposed
    chosen = next(r for r in result["rows"] if r["threshold"] == proposed)
    assert chosen["precision"] >= 0.775
    assert all(r["precision"] < 0.775 for r in result["rows"] if r["threshold"] < proposed)
    assert [p.name for p in (tmp_path / "plots").iterdir()] == ["threshold.png"]
    assert (tmp_path / "plots" / "threshold.png").read_bytes().startswith(PNG_MAGIC)
    before = params.read_text()
    rc = main(["stream", str(demo_bag_path()), "--sweep", "0.5:0.6:0.05", "--write-params",
               str(params), "--min-precision", "1.0", "--quiet"])
    _, err = capsys.readouterr()
    assert rc == 1 and "left unchanged" in err and params.read_text() == before
    rc = main(["stream", str(demo_bag_path()), "--sweep", "0.5:0.6:0.05", "--method", "paper"])
    assert rc == 1 and "--sweep needs" in capsys.readouterr().err


def test_sweep_needs_ground_truth(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from promp_predictor.recordings import bagfile

    bagfile.synth_bag(tmp_path / "plain", 3, 1, truth=False)
    rc = main(["stream", str(tmp_path / "plain"), "--sweep", "0.5:0.9:0.1", "--plot",
               str(tmp_path / "p"), "-q"])
    err = capsys.readouterr().err
    assert rc == 1 and "promp-predictor label" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p").exists()


def test_a_sweep_of_too_many_thresholds_is_refused() -> None:
    """0.5:0.95:1e-9 would be 450 million thresholds (it hung); 1001 is the most."""
    assert len(sweep.parse_sweep("0:1:0.001")) == 1001
    with pytest.raises(argparse.ArgumentTypeError, match="at most 1001"):
        sweep.parse_sweep("0.5:0.95:1e-9")
