"""A model adapted to one person (promp_predictor.core.adaptation) and the offline protocol
(promp_predictor.core.adapted_evaluation, ``evaluate --adapt-per-class``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.cli import main
from promp_predictor.core import (
    ModelError,
    Movement,
    MovementModel,
    adaptation,
    cut_length,
    make_method,
    resample,
    synth,
    write_dataset,
)
from promp_predictor.core.adaptation import Adapter, labelled
from promp_predictor.core.adapted_evaluation import AdaptSpec, split_person
from promp_predictor.core.evaluate import evaluate_adapted
from promp_predictor.core.promp import fit_weights

PERSON = "dmitri"  # the slowest synthetic person, with the highest arc: far from the others


@pytest.fixture(scope="module")
def base(table_train: list[Movement]) -> MovementModel:
    """A model of the other three persons."""
    return MovementModel.from_movements([m for m in table_train if m.person != PERSON])


@pytest.fixture(scope="module")
def person() -> list[Movement]:
    """8 movements per class of the held-out person."""
    rng = np.random.default_rng(11)
    return [synth.table_movement(rng, label, PERSON) for label in synth.TABLE_LABELS
            for _ in range(8)]


def trajs(movements: list[Movement], model: MovementModel) -> list[np.ndarray]:
    return [resample(m.t, m.xyz, model.rate_hz) for m in movements]


def adapted(base: MovementModel, movements: list[Movement], per_class: int) -> MovementModel:
    adapter = Adapter(base, PERSON)
    adapt, _ = split_person(movements, per_class, seed=0)
    for m, x in zip(adapt, trajs(adapt, base)):
        adapter.add(x, m.label)
    return adapter.model()


def test_each_class_moves_to_the_person_and_the_base_model_is_not_changed(
        base: MovementModel, person: list[Movement]) -> None:
    before = base.to_bytes()
    model = adapted(base, person, 3)
    assert base.to_bytes() == before  # the base model is never changed
    assert model.metadata["adapted"] == {"person": PERSON, "movements": 12, "refused": 0,
                                         "per_class": dict.fromkeys(base.classes, 3)}
    assert model.calibration == base.calibration
    for c, label in enumerate(base.classes):
        own = [x for m, x in zip(person, trajs(person, base)) if m.label == label]
        mean_w = np.mean([fit_weights(x - x[0], base.n_basis)[0] for x in own], axis=0)
        assert (np.linalg.norm(model.relative[c].mu_w - mean_w)
                < 0.6 * np.linalg.norm(base.relative[c].mu_w - mean_w))
        ends = np.mean([x[-1] for x in own], axis=0)
        assert (np.linalg.norm(model.end_points[c] - ends)
                < 0.6 * np.linalg.norm(base.end_points[c] - ends))
        log_t = np.mean([np.log((len(x) - 1) / base.rate_hz) for x in own])
        assert abs(model.duration_prior[c, 0] - log_t) < abs(np.log(base.durations[c]).mean()
                                                             - log_t)
    assert len(model.paths.labels) == len(base.paths.labels) + 12


def test_the_prior_weighs_the_base_model_against_the_person(base: MovementModel,
                                                            person: list[Movement]) -> None:
    """A heavier base (``k``) keeps each class mean nearer the base's; ``v`` the covariance;
    ``max_paths=0`` adds no path records; the defaults are ``DEFAULT_PRIOR``."""
    adapt, _ = split_person(person, 2, seed=0)

    def with_prior(prior: adaptation.AdaptationPrior) -> MovementModel:
        adapter = Adapter(base, PERSON, prior)
        for m, x in zip(adapt, trajs(adapt, base)):
            adapter.add(x, m.label)
        return adapter.model()

    light, heavy = (with_prior(adaptation.AdaptationPrior(k=k)) for k in (0.3, 30.0))
    loose, firm = (with_prior(adaptation.AdaptationPrior(v=v)) for v in (3.0, 300.0))
    for c in range(len(base.classes)):
        shift = [np.linalg.norm(m.relative[c].mu_w - base.relative[c].mu_w) for m in (light, heavy)]
        assert shift[1] < 0.2 * shift[0]
        assert np.array_equal(loose.relative[c].mu_w, firm.relative[c].mu_w)  # v: not the mean
        spread = [np.linalg.norm(m.relative[c].cov_w - base.relative[c].cov_w)
                  for m in (loose, firm)]
        assert spread[1] < 0.2 * spread[0]
    assert firm.metadata["adapted"]["prior"]["v"] == 300.0
    assert len(with_prior(adaptation.AdaptationPrior(max_paths=0)).paths.labels) == len(
        base.paths.labels)
    assert with_prior(adaptation.DEFAULT_PRIOR).to_bytes() == adapted(base, person, 2).to_bytes()
    assert "prior" not in adapted(base, person, 2).metadata["adapted"]
    for bad in ({"k": 0.0}, {"v": -1.0}, {"duration_spread": 0.0}, {"max_paths": -1},
                {"k": float("nan")}, {"v": float("inf")}, {"max_paths": 2.5}):
        with pytest.raises(ValueError, match="must be"):
            adaptation.AdaptationPrior(**bad)


def test_memory_is_bounded_however_many_movements(base: MovementModel,
                                                  person: list[Movement]) -> None:
    adapter = Adapter(base, PERSON)
    x = trajs(person[:1], base)[0]
    for _ in range(3 * adaptation.DEFAULT_PRIOR.max_paths):
        adapter.add(x, person[0].label)
    model = adapter.model()
    assert model.metadata["adapted"]["movements"] == 3 * adaptation.DEFAULT_PRIOR.max_paths
    assert len(model.paths.labels) == len(base.paths.labels) + adaptation.DEFAULT_PRIOR.max_paths
    assert model.paths.positions.shape[1] <= max(base.paths.positions.shape[1], len(x))
    for frame in ("relative", "absolute"):
        for a, b in zip(getattr(model, frame), getattr(base, frame)):
            assert a.cov_w.shape == b.cov_w.shape
            assert np.all(np.linalg.eigvalsh(a.cov_w) > 0)


def test_an_adapted_model_is_a_model_file_that_says_so(base: MovementModel,
                                                      person: list[Movement],
                                                      tmp_path: Path) -> None:
    model = adapted(base, person, 2)
    path = tmp_path / "adapted.npz"
    model.save(path)
    loaded = MovementModel.load(path)
    assert loaded.metadata["adapted"]["person"] == PERSON
    assert loaded.metadata["adapted"]["movements"] == 8
    np.testing.assert_array_equal(loaded.duration_prior, model.duration_prior)
    np.testing.assert_array_equal(loaded.relative[0].mu_w, model.relative[0].mu_w)
    np.testing.assert_array_equal(loaded.paths.positions, model.paths.positions)
    assert loaded.to_bytes() == model.to_bytes()
    x = trajs(person[-1:], base)[0]
    assert make_method("default", loaded).predict_one(x).label == person[-1].label


def test_a_bad_duration_prior_field_is_refused_by_name(base: MovementModel,
                                                      person: list[Movement],
                                                      tmp_path: Path) -> None:
    model = adapted(base, person, 1)
    arrays = dict(np.load(__import__("io").BytesIO(model.to_bytes())))
    arrays["duration_prior"] = arrays["duration_prior"][:, :1]
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    with pytest.raises(ModelError, match="duration_prior"):
        MovementModel.load(path)


def test_adapting_to_a_new_person_helps_early(base: MovementModel,
                                               person: list[Movement]) -> None:
    """Adapted on 3 of the person's movements per class, their 5 others are classified at 30
    and 40% observed at least as well as by the base model, and better over both."""
    model = adapted(base, person, 3)
    _, scored = split_person(person, 3, seed=0)
    correct = {}
    for name, m in (("base", base), ("adapted", model)):
        method = make_method("default", m, calibrated=False)
        for f in (0.3, 0.4):
            correct[name, f] = sum(
                method.predict_one(x[:cut_length(len(x), f)]).label == s.label
                for s, x in zip(scored, trajs(scored, base)))
    for f in (0.3, 0.4):
        assert correct["adapted", f] >= correct["base", f]
    assert correct["adapted", 0.3] + correct["adapted", 0.4] > (
        correct["base", 0.3] + correct["base", 0.4])


def test_the_label_of_a_finished_movement() -> None:
    classes = ("a", "b", "c")
    sure, unsure = np.array([0.97, 0.02, 0.01]), np.array([0.6, 0.3, 0.1])
    assert labelled(sure, classes, None) == ("a", "self")
    assert labelled(unsure, classes, None) == (None, "unsure")
    assert labelled(unsure, classes, None, min_probability=0.5) == ("a", "self")
    assert labelled(unsure, classes, "b") == ("b", "given")
    assert labelled(sure, classes, "c") == (None, "implausible label")
    assert labelled(sure, classes, "z") == (None, "unknown class")


def test_the_protocol_scores_the_same_movements_adapted_and_not(
        base: MovementModel, person: list[Movement]) -> None:
    spec = AdaptSpec(2, "true")
    results, unadapted, info = evaluate_adapted(base, person, ["default", "euclidean"], spec,
                                                (1.0, 0.4))
    assert info[PERSON]["used"] == 8 and info[PERSON]["correct_labels"] == 8
    for name in ("default", "euclidean"):
        for f in ("1.0", "0.4"):
            assert ({c: v["total"] for c, v in results[name][f]["per_class"].items()}
                    == {c: v["total"] for c, v in unadapted[name][f]["per_class"].items()}
                    == dict.fromkeys(base.classes, 6))
    # N = 0: nothing adapts, the two are the same
    same, base_only, info = evaluate_adapted(base, person, ["default"], AdaptSpec(0), (0.4,))
    assert same == base_only and info[PERSON]["offered"] == 0


def test_wrong_labels_are_refused_where_the_movement_says_otherwise(
        base: MovementModel, person: list[Movement]) -> None:
    """Every adaptation label replaced by a wrong class: the model, sure at the end of each
    movement, refuses them all, and the adapted results are the base model's."""
    spec = AdaptSpec(2, "true", wrong=1.0)
    results, unadapted, info = evaluate_adapted(base, person, ["default"], spec, (1.0, 0.4))
    assert info[PERSON]["wrong_labels_offered"] == 8
    assert info[PERSON]["used"] == 0
    assert info[PERSON]["reasons"] == {"implausible label": 8}
    assert results == unadapted


def test_evaluate_adapt_per_class_writes_both_results(base: MovementModel,
                                                      person: list[Movement],
                                                      tmp_path: Path, capsys) -> None:
    model_path, data, out = tmp_path / "m.npz", tmp_path / "person", tmp_path / "r.json"
    base.save(model_path)
    write_dataset(data, person)
    assert main(["evaluate", "--model", str(model_path), str(data), "--methods", "default",
                 "--fractions", "1.0,0.4", "--adapt-per-class", "1", "--json", str(out),
                 "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "unadapted (the same scored movements)" in text
    assert f"adapted to {PERSON}: " in text
    doc = json.loads(out.read_text())
    assert set(doc) >= {"results", "results_unadapted", "calibration",
                        "calibration_unadapted", "adaptation"}
    assert doc["adaptation"]["per_class"] == 1 and doc["adaptation"]["labels"] == "self"
    assert doc["results"]["default"].keys() == doc["results_unadapted"]["default"].keys()
    assert main(["evaluate", "--model", str(model_path), str(data),
                 "--adapt-labels", "true"]) == 1  # needs --adapt-per-class


@pytest.fixture(scope="module")
def person_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A recording of the held-out person (6 reaches per class and their returns) and its
    targets file."""
    out = tmp_path_factory.mktemp("bag")
    bag, targets = out / "bag", out / "targets.yaml"
    assert main(["synth", "--bag", str(bag), "--person", PERSON, "--movements-per-class", "6",
                 "--seed", "3", "--targets-out", str(targets)]) == 0
    return bag, targets


def test_stream_adapts_on_each_reach_and_refuses_the_returns(
        base: MovementModel, person_bag: tuple[Path, Path], tmp_path: Path) -> None:
    from promp_predictor.recordings import stream_bag

    bag, targets = person_bag
    model_path = tmp_path / "base.npz"
    base.save(model_path)
    off = stream_bag(bag, model_path, {})
    on = stream_bag(bag, model_path, {"adapt": True})
    given = stream_bag(bag, model_path, {"adapt": True, "targets_path": str(targets)})
    assert "adaptation" not in off
    for report, source in ((on, "self"), (given, "given")):
        counts = report["adaptation"]
        assert counts["adapted"] == counts[source] == 24  # every reach, labelled
        assert counts["return"] == 24 and counts["refused"] == 24  # every return refused
    # the later half of the reaches, after the first half adapted the model
    assert on["second_half"]["first_correct"] >= off["second_half"]["first_correct"]
    assert on["second_half"]["decision_fraction"] <= off["second_half"]["decision_fraction"]
    assert on["predictions"] == off["predictions"]  # no prediction missed


def test_a_finished_movement_loses_its_hold_before_it_adapts() -> None:
    from promp_predictor.online.adapting import trimmed

    reach = np.linspace([0.0, 0.0, 0.0], [0.3, 0.0, 0.0], 50)
    hold = np.repeat(reach[-1:], 30, axis=0) + 1e-4
    assert len(trimmed(np.concatenate([reach, hold]), 0.005)) == 50
