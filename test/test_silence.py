"""Silence when no known reach is under way (promp_predictor.core.silence): learned from reaches
only, applied by every method offline and on the online path."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core import MovementModel, make_method, resample, synth, train_model
from promp_predictor.core.methods import Prediction
from promp_predictor.core.silence import (
    REACH_BIN,
    REACH_BINS,
    RETURN,
    UNDECIDED,
    UNKNOWN,
    Silence,
    reach_bin,
    silence_outcome,
    silenced,
)
from promp_predictor.recordings import stream_bag

DEMO_BAG = Path(__file__).resolve().parents[1] / "bags" / "demo"
KNOWN = ("traj1", "traj2", "traj5")  # traj3 and traj4 go where none of these does


def trajs(movements) -> list[np.ndarray]:
    return [resample(m.t, m.xyz, 100.0) for m in movements]


@pytest.fixture(scope="module")
def five() -> tuple[MovementModel, list, list]:
    """A model trained from a dataset (reaches only) on 3 of the 5 trajectories, and held-out
    movements of the known and of the unknown classes."""
    train = [m for m in synth.five_set(3, 20) if m.label in KNOWN]
    test = synth.five_set(4, 4)
    model = train_model(train)
    return (model, [m for m in test if m.label in KNOWN],
            [m for m in test if m.label not in KNOWN])


def test_learned_from_reaches_only_and_stored(five, tmp_path: Path) -> None:
    model = five[0]
    silence = Silence.from_calibration(model.calibration)
    assert silence is not None and silence.start_bound is not None
    assert silence.novelty_bounds is not None and len(silence.novelty_bounds) > 1
    model.save(tmp_path / "m.npz")
    assert Silence.from_calibration(MovementModel.load(tmp_path / "m.npz").calibration) == silence


@pytest.mark.parametrize("name", ["default", "euclidean", "paper"])
def test_unknown_targets_and_returns_are_none_known_reaches_are_not(five, name: str) -> None:
    model, known, unknown = five
    method = make_method(name, model)
    for x in trajs(unknown):  # past the shared start, into the unknown
        for n in (int(0.7 * len(x)), len(x)):
            p = method.predict_one(x[:n])
            assert p.label is None and p.reason == UNKNOWN
    for x in trajs(known)[::2]:
        back = method.predict_one(x[::-1])  # the return: from the target back to the start
        assert back.label is None and back.reason == RETURN
        whole = method.predict_one(x)
        assert whole.reason in (None, UNDECIDED)  # never silenced
        assert (whole.reason is None) == (whole.label is not None)


def test_default_keeps_its_probabilities_and_labels_on_known_reaches(five) -> None:
    model, known, _ = five
    bare = dataclasses.replace(model, calibration={k: v for k, v in model.calibration.items()
                                                   if k != "silence"})
    silent, loud = make_method("default", model), make_method("default", bare)
    for x in trajs(known):
        lengths = [int(f * len(x)) for f in (0.3, 0.5, 0.7, 1.0)]
        for a, b in zip(silent.predict_prefixes(x, lengths), loud.predict_prefixes(x, lengths)):
            np.testing.assert_array_equal(a.proba, b.proba)
            assert a.label == b.label


def test_a_model_without_silence_is_never_silenced(five) -> None:
    model, known, _ = five
    bare = dataclasses.replace(model, calibration={})
    method = make_method("euclidean", bare)
    x = trajs(known)[0]
    assert method.predict_one(x[::-1]).reason in (None, UNDECIDED)


def test_demo_bag_online_is_silent_between_movements() -> None:
    """The shipped bag through the online path with the shipped demo model, threshold 0.8."""
    report = stream_bag(DEMO_BAG, None, {"threshold": 0.8})
    alarms = report["false_alarms"]
    assert alarms["gaps"] == report["movements"] + 1
    assert alarms["gaps_with_label"] <= 0.05 * alarms["gaps"]
    assert alarms["labelled_share"] <= 0.02
    assert report["last_correct"]["all"] >= 0.98
    assert all(v is not None and v >= 0.8 for v in report["precision_published"].values())


def test_evaluate_unknown_answers_the_left_out_classes_none() -> None:
    from promp_predictor.core.unknown import evaluate_unknown, format_unknown

    train, test = synth.five_set(5, 12), synth.five_set(6, 3)
    results = evaluate_unknown(train, test, ["traj3", "traj4"], ["default", "euclidean"],
                               fractions=(1.0, 0.7))
    for name in ("default", "euclidean"):
        for f in ("1.0", "0.7"):
            r = results[name][f]
            assert r["unknown_movements"] == 6 and r["known_movements"] == 9
            assert r["unknown_none"] >= 0.9
            assert r["known_accuracy"] >= r["known_accuracy_all"] - 0.12
    assert "traj3+traj4: None" in format_unknown(results, ["traj3", "traj4"])


def test_evaluate_unknown_needs_training_data(tmp_path: Path) -> None:
    from promp_predictor.cli import main

    assert main(["evaluate", str(tmp_path), "--unknown", "traj3", "--model", "m.npz"]) != 0


def test_unknown_targets_online_are_silent(five, tmp_path: Path) -> None:
    """A recording that reaches for all five through the online path, with the model of three."""
    from promp_predictor.recordings import bagfile

    model, _, _ = five
    model.save(tmp_path / "m.npz")
    bagfile.synth_bag(tmp_path / "bag", seed=7, movements_per_class=3, layout="five")
    report = stream_bag(tmp_path / "bag", tmp_path / "m.npz", {"threshold": 0.8})
    assert sorted(report["unknown_classes"]) == ["traj3", "traj4"]
    rows = [report["confusion"][c] for c in ("traj3", "traj4")]
    labelled = sum(n for row in rows for c, n in row.items() if c != "None")
    total = sum(sum(row.values()) for row in rows)
    assert total > 0 and labelled <= 0.1 * total  # the figure (0.7% here)
    assert all(report["last_correct"][c] == 1.0 for c in KNOWN)
    assert report["false_alarms"]["gaps_with_label"] <= 1


def test_the_reach_bin_of_a_number_is_that_of_an_array() -> None:
    """The online path bins one hand's reach in floats, training many at once in numpy: the
    same bins, on the bins' edges too."""
    reach_m = 0.37
    edges = np.arange(REACH_BINS + 2) * (REACH_BIN * reach_m)
    values = np.concatenate([np.random.default_rng(0).uniform(0.0, 2.0, 500), edges,
                             np.nextafter(edges, 0.0), [0.0, 5.0]])
    assert [reach_bin(float(v), reach_m) for v in values] == list(reach_bin(values, reach_m))


@pytest.mark.parametrize(("label", "reason", "outcome"), [
    ("Box", None, ("Box", None)),
    (None, None, (None, UNDECIDED)),
    ("Box", RETURN, (None, RETURN)),
    (None, UNKNOWN, (None, UNKNOWN)),
])
def test_the_silence_outcome_is_what_silenced_gives(label, reason, outcome) -> None:
    prediction = Prediction(np.ones(1), label, np.zeros(3), np.zeros((2, 3)))
    assert silence_outcome(label, reason) == outcome
    silent = silenced(prediction, reason)
    assert (silent.label, silent.reason) == outcome
