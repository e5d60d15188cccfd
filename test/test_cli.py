"""The ``promp-predictor`` command, called in-process (promp_predictor.cli.main)."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest
from test_model import assert_same_model, at_rate

from promp_predictor.cli import build_parser, main
from promp_predictor.core import MovementModel, demo_model_path, load_dataset, synth, write_dataset

SET_SIZES = {"train800": 800, "train200": 200, "test116": 116, "five_train": 1000,
             "five_test": 200}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
SUBCOMMANDS = ("synth", "train", "evaluate", "plot", "extract", "label", "stream", "replay",
               "bench", "soak", "build-demo-model", "demo", "doctor")


@pytest.fixture(scope="module")
def synth_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    """``synth OUT --seed 0``, once for the module: 2316 files."""
    out = tmp_path_factory.mktemp("cli") / "data"
    stdout, stderr = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "fsync", lambda fd: None)  # durability is not what is tested here
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            rc = main(["synth", str(out), "--seed", "0"])
    return out, rc, stdout.getvalue()


@pytest.fixture(scope="module")
def data(synth_run: tuple[Path, int, str]) -> Path:
    assert synth_run[1] == 0
    return synth_run[0]


@pytest.fixture(scope="module")
def model_path(data: Path) -> Path:
    path = data.parent / "models" / "train200.npz"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["train", str(data / "train200"), "--output", str(path)]) == 0
    return path


def test_synth_writes_the_sets(synth_run: tuple[Path, int, str]) -> None:
    out, rc, stdout = synth_run
    assert rc == 0
    counts = {name: sum(1 for _ in (out / name).rglob("*.csv")) for name in SET_SIZES}
    assert counts == SET_SIZES and sum(counts.values()) == 2316
    for name, count in SET_SIZES.items():
        assert f"{name}: {count} movements in {out / name}" in stdout
    assert sorted(p.name for p in (out / "test116").iterdir()) == ["BC", "Box", "LB", "LT"]
    # Same seed, same data: the files hold synth.paper_sets(0).
    loaded = load_dataset(out / "test116")
    first = next(m for m in synth.paper_sets(0)["test116"] if m.label == "BC")
    assert loaded[0].label == "BC" and loaded[0].person == first.person
    np.testing.assert_allclose(loaded[0].xyz, first.xyz, atol=1e-6)


def test_synth_needs_an_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["synth"]) == 1
    assert "give OUT" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--n-basis", "0"], "--n-basis: must be a whole number from 2 to 64, got '0'"),
    (["--n-basis", "1"], "--n-basis: must be a whole number from 2 to 64"),  # was 1/0
    (["--n-basis", "100000"], "--n-basis: must be a whole number from 2 to 64"),
    (["--rate", "-5"], "--rate: must be a number in (0, 10000], got '-5'"),
    (["--rate", "nan"], "--rate: must be a number in (0, 10000]"),
])
def test_train_rejects_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     args: list[str], message: str) -> None:
    assert_usage_error(capsys, ["train", str(tmp_path), "-o", str(tmp_path / "m.npz"), *args],
                       message)
    assert not (tmp_path / "m.npz").exists()


def assert_usage_error(capsys: pytest.CaptureFixture[str], argv: list[str],
                       message: str) -> None:
    """``argv`` is refused by argparse (exit 2) with the command's usage and ``message``."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"usage: promp-predictor {argv[0]}" in err and message in err


def test_train_writes_a_model_and_refuses_to_overwrite(
        data: Path, model_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    model = MovementModel.load(model_path)
    assert model.classes == ("BC", "Box", "LB", "LT")
    assert model.metadata == {"dataset": str(data / "train200"), "movements": 200}
    before = model_path.read_bytes()
    assert main(["train", str(data / "train200"), "--output", str(model_path)]) == 1
    err = capsys.readouterr().err
    assert f"promp-predictor train: error: {model_path}: exists" in err and "--force" in err
    assert "learning from" not in err  # refused before any training
    assert model_path.read_bytes() == before
    # --force replaces it (here with other options, to see that it did).
    assert main(["train", str(data / "test116"), "-o", str(model_path), "--force",
                 "--n-basis", "8"]) == 0
    out = capsys.readouterr().out
    assert f"wrote {model_path}: classes BC, Box, LB, LT, 8 basis functions" in out
    assert MovementModel.load(model_path).n_basis == 8
    model_path.write_bytes(before)  # the module's model again


def test_train_says_how_a_slow_sensors_frames_count(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    movements = at_rate(synth.table_set(5, {"Box": 24, "LT": 24}), 20.0)  # 6 per person
    write_dataset(tmp_path / "one", [m for m in movements if m.person == "anna"])
    write_dataset(tmp_path / "all", movements)
    for name, words in (("one", "each frame counts once (5 samples)"),
                        ("all", "every sample counts, weighed by the folds of several persons")):
        assert main(["train", str(tmp_path / name), "-o", str(tmp_path / f"{name}.npz")]) == 0
        assert f"recorded at 20 Hz, learned at 100 Hz: {words}" in capsys.readouterr().out
        model = MovementModel.load(tmp_path / f"{name}.npz")
        assert model.samples_per_frame == pytest.approx(5.0)


def test_train_warns_of_recordings_from_two_sensors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    movements = synth.table_set(5, {"Box": 8, "LT": 8})
    anna = [m for m in movements if m.person == "anna"]
    write_dataset(tmp_path / "two", at_rate(anna, 20.0) + [m for m in movements
                                                           if m.person != "anna"])
    assert main(["train", str(tmp_path / "two"), "-o", str(tmp_path / "two.npz")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"warning: recordings at 20 Hz \(\S+anna_\d+\.csv\) and 100 Hz "
                     r"\(\S+\.csv\); the model takes them as recorded at 100 Hz", out), out
    write_dataset(tmp_path / "one", movements)
    assert main(["train", str(tmp_path / "one"), "-o", str(tmp_path / "one.npz")]) == 0
    assert "warning" not in capsys.readouterr().out


def check_schema(doc: dict, dataset: str, fractions: list[float], methods: list[str],
                 classes: list[str]) -> None:
    """Exactly {"dataset": str, "fractions": [float], "calibration": {METHOD: {...}},
    "results": {METHOD: {FRACTION: {...}}}}."""
    assert set(doc) == {"dataset", "fractions", "calibration", "results"}
    assert list(doc["calibration"]) == methods
    for pooled in doc["calibration"].values():
        assert 0.0 <= pooled["ece"] <= 1.0 and 0.0 <= pooled["brier"] <= 2.0
        assert pooled["fractions"] == [f for f in fractions if 0.3 <= f <= 0.9]
    assert doc["dataset"] == dataset
    assert doc["fractions"] == fractions and all(type(f) is float for f in doc["fractions"])
    assert list(doc["results"]) == methods
    for per_fraction in doc["results"].values():
        assert list(per_fraction) == [str(f) for f in fractions]
        for res in per_fraction.values():
            assert set(res) == {"accuracy", "none", "per_class", "ece", "brier", "top_proba",
                                "top_correct", "brier_each"}
            assert type(res["accuracy"]) is float and 0.0 <= res["accuracy"] <= 1.0
            assert 0.0 <= res["ece"] <= 1.0 and 0.0 <= res["brier"] <= 2.0
            n = sum(c["total"] for c in res["per_class"].values())
            assert len(res["top_proba"]) == len(res["top_correct"]) == n
            # the top class's accuracy is the accuracy when no answer is None
            if res["none"] == 0:
                assert abs(np.mean(res["top_correct"]) - res["accuracy"]) < 1e-9
            assert type(res["none"]) is int
            assert sorted(res["per_class"]) == classes
            for counts in res["per_class"].values():
                assert set(counts) == {"correct", "total"}
                assert type(counts["correct"]) is int and type(counts["total"]) is int
                assert 0 <= counts["correct"] <= counts["total"]


def test_evaluate_writes_json(data: Path, model_path: Path, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results.json"
    rc = main(["evaluate", "--model", str(model_path), str(data / "test116"),
               "--methods", "default,euclidean", "--fractions", "1.0,0.5", "--json", str(out)])
    assert rc == 0
    captured = capsys.readouterr()
    assert "method default" in captured.out and "method euclidean" in captured.out
    assert "methods side by side" in captured.out
    doc = json.loads(out.read_text())
    check_schema(doc, str(data / "test116"), [1.0, 0.5], ["default", "euclidean"],
                 ["BC", "Box", "LB", "LT"])
    results = doc["results"]
    totals = {c: v["total"] for c, v in results["default"]["1.0"]["per_class"].items()}
    assert totals == {"BC": 30, "Box": 27, "LB": 30, "LT": 29}
    # Measured: default 1.0 at both fractions, euclidean 1.0 and 0.207.
    assert results["default"]["1.0"]["accuracy"] >= 0.95
    assert results["default"]["0.5"]["accuracy"] >= 0.9
    assert results["euclidean"]["1.0"]["accuracy"] >= 0.9


def test_evaluate_lopo(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dataset = tmp_path / "persons"
    write_dataset(dataset, synth.table_set(3, dict.fromkeys(synth.TABLE_LABELS, 8)))
    assert {m.person for m in load_dataset(dataset)} == set(synth.PERSON_NAMES)
    out = tmp_path / "lopo.json"
    rc = main(["evaluate", str(dataset), "--lopo", "--methods", "default,euclidean",
               "--fractions", "1.0,0.6", "--jobs", "1", "--json", str(out)])
    assert rc == 0
    assert "leave-one-person-out" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    check_schema(doc, str(dataset), [1.0, 0.6], ["default", "euclidean"],
                 ["BC", "Box", "LB", "LT"])
    for per_fraction in doc["results"].values():
        for res in per_fraction.values():  # every movement tested once, over the 4 folds
            assert all(v["total"] == 8 for v in res["per_class"].values())
    # Measured: default 1.0 and 0.94; euclidean 1.0 and 0.47.
    assert doc["results"]["default"]["1.0"]["accuracy"] >= 0.9
    assert doc["results"]["default"]["0.6"]["accuracy"] >= 0.85


def test_evaluate_lopo_needs_two_persons(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    dataset = tmp_path / "one"
    write_dataset(dataset, [m for m in synth.table_set(4, {"Box": 4, "BC": 4})
                            if m.person == "anna"])
    assert main(["evaluate", str(dataset), "--lopo", "--methods", "euclidean"]) == 1
    assert "needs >= 2 persons" in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--methods", "default,svm"], "--methods: unknown svm; choose from default, paper, "
                                   "euclidean"),
    (["--methods", ","], "--methods: unknown (none)"),
    (["--fractions", "1.0,1.5"], "--fractions: values must be in (0, 1]"),
    (["--fractions", "0"], "--fractions: values must be in (0, 1]"),
    (["--fractions", "half"], "--fractions: 'half' is not a comma list"),
    (["--params", '{"default": {"foo": 1}}'], "default: unknown parameter(s) foo; it takes"),
    (["--params", "[1]"], "must be a JSON object of method -> parameters"),
    (["--params", '{"svm": {}}'], "unknown method 'svm'"),
    (["--params", '{"default": 3}'], "default: parameters must be a JSON object"),
    (["--params", "{"], "--params: not JSON"),
    (["--params", '{"default": {"n_durations": 2.5}}'],
     "--params: default: n_durations must be a whole number, got 2.5"),
    (["--params", '{"euclidean": {"scale": -1}}'], "--params: euclidean: scale must be > 0"),
    (["--params", '{"default": {"threshold": "high"}}'],
     "--params: default: threshold must be a number"),
])
def test_evaluate_rejects_bad_arguments(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        args: list[str], message: str) -> None:
    assert_usage_error(capsys, ["evaluate", str(tmp_path), "--model", "m.npz", *args], message)


def test_evaluate_reports_missing_inputs(model_path: Path, data: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no_dataset"
    assert main(["evaluate", str(missing), "--model", str(model_path)]) == 1
    assert re.search(rf"evaluate: error: {re.escape(str(missing))}: not a dataset folder",
                     capsys.readouterr().err)
    no_model = tmp_path / "none.npz"
    assert main(["evaluate", str(data / "test116"), "--model", str(no_model)]) == 1
    assert f"{no_model}: no such model file" in capsys.readouterr().err
    assert main(["evaluate", str(data / "test116")]) == 1
    assert "--model MODEL is required" in capsys.readouterr().err


def test_plot_writes_two_pngs(model_path: Path, tmp_path: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plots"
    assert main(["plot", str(model_path), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["dtw_rescaling.png", "promps.png"]
    for png in out.iterdir():
        data = png.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000
    assert f"wrote {out / 'promps.png'}" in capsys.readouterr().out


def test_plot_of_a_bad_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a model")
    assert main(["plot", str(bad), "--out", str(tmp_path)]) == 1
    assert f"plot: error: {bad}: not a readable model file" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_help_of_every_subcommand(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: promp-predictor {command}")


def test_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert all(command in out for command in SUBCOMMANDS)
    parser_commands = build_parser()._subparsers._group_actions[0].choices
    assert set(parser_commands) == set(SUBCOMMANDS)
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2


def test_shipped_demo_model_is_reproducible(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "demo_model.npz"
    assert main(["build-demo-model", "--output", str(path)]) == 0
    assert f"wrote {path}" in capsys.readouterr().out
    shipped = MovementModel.load(demo_model_path())
    # The whole model, its calibration and the sensor rate included, to 1e-9 (another machine's
    # BLAS kernels differ in the last digits: the calibration's NLL by 4e-15 relative).
    assert_same_model(MovementModel.load(path), shipped, rtol=1e-9)
    assert shipped.metadata == {"dataset": "synth.paper_sets(0)['train200']", "movements": 200}
    # A second build without --force is refused.
    assert main(["build-demo-model", "--output", str(path)]) == 1
    assert f"{path}: exists" in capsys.readouterr().err


def test_stream_of_the_shipped_bag_writes_the_online_report(tmp_path: Path, capsys) -> None:
    bag = Path(__file__).resolve().parents[1] / "bags" / "demo"
    out = tmp_path / "online.json"
    assert main(["stream", str(bag), "--json", str(out)]) == 0
    assert "Table 5" in capsys.readouterr().out
    report = json.loads(out.read_text())
    assert list(report) == ["classes", "movements", "predictions", "confusion", "first_correct",
                            "last_correct", "accuracy", "precision", "decision_fraction",
                            "latency_ms", "method", "threshold", "counts", "unknown_classes",
                            "false_alarms", "precision_published", "second_half"]
    assert report["unknown_classes"] == []  # every labelled class is one of the model's
    assert report["movements"] == 12 and report["last_correct"]["all"] >= 0.9
    assert report["method"] == "default" and report["counts"]["accepted"] > 0


@pytest.mark.parametrize(("argv", "message"), [
    (["synth", "out", "--seed", "-1"], "--seed: must be a whole number from 0 to 4294967295"),
    (["synth", "--bag", "b", "--movements-per-class", "0"],
     "--movements-per-class: must be a whole number from 1 to 10000, got '0'"),
    (["evaluate", "d", "--lopo", "--jobs", "0"], "--jobs: must be a whole number from 1 to 64"),
    (["evaluate", "d", "--model", "m", "--threshold", "2"],
     "--threshold: must be a number in [0, 1], got '2'"),
    (["stream", "b", "--sweep", "0.5:0.9:0.1", "--min-precision", "5"],
     "--min-precision: must be a number in [0, 1]"),
    (["stream", "b", "--plot-movements", "0"], "--plot-movements: must be a whole number"),
    (["replay", "b", "--rate", "0"], "--rate: must be a number in (0, 100], got '0'"),
    (["replay", "b", "--passes", "0"], "--passes: must be a whole number from 1 to 1000"),
    (["bench", "--e2e", "--duration", "-5"], "--duration: must be a number in (0, 86400]"),
    (["bench", "--e2e", "--duration", "0"], "--duration: must be a number in (0, 86400]"),
    (["bench", "--e2e", "--duration", "nan"], "--duration: must be a number in (0, 86400]"),
    (["soak", "--minutes", "0"], "--minutes: must be a number in (0, 100000]"),
    (["extract", "b", "-o", "d", "--label", "BC", "--rate", "1e9"],
     "--rate: must be a number in (0, 10000], got '1e9'"),
    (["extract", "b", "-o", "d", "--label", "BC", "--radius", "0"],
     "--radius: must be a number in (0, 10]"),
    (["evaluate", "d", "--lopo", "--plot", "acc"], "--plot: must be a .png file name"),
])
def test_numbers_out_of_range_are_usage_errors(capsys: pytest.CaptureFixture[str],
                                               argv: list[str], message: str) -> None:
    """Each refused by argparse before anything is read (they were tracebacks, hangs, or
    silently another value: bench --e2e --duration 0 ran 60 s, extract --rate 1e9 ran on)."""
    assert_usage_error(capsys, argv, message)


def test_evaluate_says_which_classes_the_model_does_not_know(
        data: Path, model_path: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A dataset of other class names is no silent 0%: a class the model lacks is a warning
    (its movements count as wrong), none it knows is an error; and --lopo, which trains its own
    models, refuses --model."""
    import shutil

    mixed = tmp_path / "mixed"
    for src, dst in (("BC", "BC"), ("Box", "Foo")):
        (mixed / dst).mkdir(parents=True)
        for f in sorted((data / "test116" / src).glob("*.csv"))[:3]:
            shutil.copy(f, mixed / dst / f.name)
    assert main(["evaluate", str(mixed), "--model", str(model_path), "--methods", "euclidean",
                 "--quiet"]) == 0
    assert (f"warning: {mixed}: class(es) Foo not in the model (BC, Box, LB, LT): their "
            "movements count as wrong") in capsys.readouterr().err
    shutil.rmtree(mixed / "BC")
    (mixed / "Bar").mkdir()
    shutil.copy(next((data / "test116" / "LT").glob("*.csv")), mixed / "Bar" / "anna_000.csv")
    assert main(["evaluate", str(mixed), "--model", str(model_path), "--quiet"]) == 1
    assert f"{mixed}: none of its classes (Bar, Foo) is in the model" in capsys.readouterr().err
    assert main(["evaluate", str(mixed), "--lopo", "--model", str(model_path)]) == 1
    assert "--model and --train are for an evaluation without it" in capsys.readouterr().err


def test_stream_warns_of_labels_the_model_does_not_know(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from promp_predictor.recordings import bagfile

    bag = bagfile.read_bag(Path(__file__).resolve().parents[1] / "bags" / "demo")
    segments = bagfile.labelled_segments(bag)
    renamed = [(a, b, "Cup" if k == 0 else lab) for k, (a, b, lab) in enumerate(segments)]
    path = tmp_path / "renamed"
    bagfile.write_labelled_bag(path, bag, renamed)
    assert main(["stream", str(path), "--quiet"]) == 0
    assert (f"warning: {path}: class(es) Cup not in the model (BC, Box, LB, LT): their "
            "movements count as wrong") in capsys.readouterr().err


@pytest.mark.parametrize(("argv", "message"), [
    (["synth", "out", "--movements-per-class", "3"], "--movements-per-class only go with --bag"),
    (["synth", "out", "--person", "ben"], "--person only go with --bag"),
    (["synth", "--bag", "b", "--topic", "/wrist/ground_truth"], "the ground-truth topic"),
    (["synth", "--bag", "b", "--topic", "notaslash"], "'notaslash' is not a ROS topic name"),
    (["synth", "--bag", "b", "--topic", "/a b"], "'/a b' is not a ROS topic name"),
    (["stream", "b", "--min-precision", "0.9"], "--min-precision only go with --sweep"),
    (["stream", "b", "--write-params", "p.yaml"], "--write-params only go with --sweep"),
    (["bench", "--quick", "--bag", "b", "--method", "paper"],
     "bench: --method, --bag only go with --e2e"),
    (["bench", "--e2e", "--bag", "b", "--duration", "5"],
     "bench: --duration only go with --e2e without --bag"),
    (["bench", "--e2e", "--topic", "/t"], "bench: --topic only go with --e2e --bag"),
    (["bench", "--quick", "--params", "p.yaml"], "bench: --params only go with --e2e"),
    (["bench", "--e2e", "--bag", "b", "--quick"],
     "bench: --quick only go with --e2e without --bag"),
    (["label", str(Path(__file__).resolve().parents[1] / "bags" / "demo"), "-o", "out",
      "--model", str(Path(__file__).resolve().parents[1] / "promp_predictor" / "data"
                     / "demo_model.npz"), "--rate", "20"],
     "--rate: label --model cuts at the model's rate (100 Hz)"),
])
def test_options_that_would_be_ignored_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str],
        message: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each was accepted and then did nothing (or wrote a bag stream could not read)."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_extract_of_nothing_and_stream_of_no_poses_are_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from promp_predictor.recordings import bagfile

    bag = bagfile.read_bag(Path(__file__).resolve().parents[1] / "bags" / "demo")
    empty = tmp_path / "empty"
    bagfile.write_labelled_bag(empty, dataclasses.replace(bag, poses=[]), [])
    assert main(["stream", str(empty), "--quiet"]) == 1
    assert f"{empty}: no poses to stream" in capsys.readouterr().err
    still = tmp_path / "still"  # poses, but no movement in them
    at = bag.poses[0].xyz
    rest = [dataclasses.replace(p, xyz=at, raw=bagfile.pose_bytes(p.stamp_ns, at))
            for p in bag.poses[:300]]
    bagfile.write_labelled_bag(still, dataclasses.replace(bag, poses=rest), [])
    assert main(["extract", str(still), "-o", str(tmp_path / "ds"), "--label", "BC",
                 "--quiet"]) == 1
    assert f"{still}: no movement to write" in capsys.readouterr().err
    assert not (tmp_path / "ds").exists()


def test_a_calibration_used_with_other_parameters_is_said_once(
        tmp_path: Path, table_test, capsys: pytest.CaptureFixture[str]) -> None:
    """One line, as the command's own warnings, not one per worker process."""
    write_dataset(tmp_path / "test", table_test)
    argv = ["evaluate", str(tmp_path / "test"), "--model", str(demo_model_path()),
            "--methods", "default", "--fractions", "0.5", "--jobs", "2", "--quiet"]
    assert main([*argv, "--params", '{"default": {"temperature": 3}}']) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(
        "warning: the model's calibration was learned for temperature 10.0 (now 3.0)"), err
    assert main(argv) == 0
    assert "calibration" not in capsys.readouterr().err
