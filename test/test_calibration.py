"""What ``default`` learns at training time (promp_predictor.calibration), and that the person
tested never reaches it."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from promp_predictor import calibration, evaluate, reference, synth
from promp_predictor.dataset import Movement, resample
from promp_predictor.methods import DefaultMethod
from promp_predictor.methods.posterior import GoalTerm, NearTerm, PathTerm, Readout, combine
from promp_predictor.model import MovementModel
from promp_predictor.plots import plot_reliability

COUNTS = dict.fromkeys(synth.TABLE_LABELS, 12)  # 3 movements per person and class


@pytest.fixture(scope="module")
def movements() -> list[Movement]:
    return synth.table_set(5, COUNTS, noise_m=0.002)


def fingerprint(x: np.ndarray) -> bytes:
    return np.ascontiguousarray(x, dtype=float).tobytes()


def test_the_held_out_person_never_reaches_what_train_chooses(
        movements: list[Movement], monkeypatch: pytest.MonkeyPatch) -> None:
    """Spy on every model fit (the outer model, the calibration's inner folds) and on every
    evaluation: within a leave-one-person-out fold, no movement of the tested person may be
    among the movements any fit of that fold saw."""
    seen: list[bytes] = []
    fits = {"count": 0}
    original_fit = MovementModel.fit.__func__
    original_evaluate = evaluate.evaluate

    def spy_fit(cls, trajectories, labels, *args, **kwargs):
        fits["count"] += 1
        seen.extend(fingerprint(x) for x in trajectories)
        return original_fit(cls, trajectories, labels, *args, **kwargs)

    def spy_evaluate(model, test, *args, **kwargs):
        tested = {fingerprint(resample(m.t, m.xyz, model.rate_hz)) for m in test}
        assert tested, "a fold with no test movements"
        assert not tested & set(seen), "the held-out person's data reached train's choices"
        assert model.calibration["scheme"] == "leave-one-person-out"
        assert model.calibration["folds"] == 3  # the three training persons, not four
        seen.clear()
        return original_evaluate(model, test, *args, **kwargs)

    monkeypatch.setattr(MovementModel, "fit", classmethod(spy_fit))
    monkeypatch.setattr(evaluate, "evaluate", spy_evaluate)
    results = evaluate.leave_one_person_out(movements, ["default"], fractions=(1.0, 0.5))
    # 4 folds, each: the model and 3 inner calibration folds.
    assert fits["count"] == 4 * (1 + 3)
    assert results["default"]["1.0"]["accuracy"] > 0.9


def test_calibration_is_learned_at_train_time_and_stored(movements: list[Movement],
                                                         tmp_path) -> None:
    model = calibration.train_model(movements)
    cal = model.calibration
    assert cal["scheme"] == "leave-one-person-out" and cal["folds"] == 4
    assert cal["predictions"] == len(movements) * len(calibration.FRACTIONS)
    lo, hi = calibration.TEMPERATURE_BOUNDS
    assert lo < cal["temperature"] < hi
    spread = calibration.end_spread([resample(m.t, m.xyz, 100.0) for m in movements],
                                    np.array([m.label for m in movements]))
    chosen = (cal["goal_weight"], cal["goal_power"], cal["goal_scale_m"] / spread)
    assert any(np.allclose(chosen, c) for c in calibration.GOAL_CHOICES)
    path = tmp_path / "m.npz"
    model.save(path)
    assert MovementModel.load(path).calibration == cal
    # One person only: k-fold over that person's movements.
    anna = [m for m in movements if m.person == "anna"]
    one = calibration.train_model(anna).calibration
    assert one["scheme"] == f"{calibration.ONE_PERSON_FOLDS}-fold"
    assert one["folds"] == calibration.ONE_PERSON_FOLDS
    assert one["temperature"] == max(1.0, one["fitted_temperature"])  # never sharper
    # ... and its goal term is the fixed one, gated by the spatial progress.
    weight, power, scale = calibration.ONE_PERSON_GOAL
    assert (one["goal_weight"], one["goal_power"], one["goal_gate"]) == (weight, power, "rest")
    anna_spread = calibration.end_spread([resample(m.t, m.xyz, 100.0) for m in anna],
                                         np.array([m.label for m in anna]))
    assert one["goal_scale_m"] == pytest.approx(scale * anna_spread)


def test_predictions_read_what_the_calibration_read(movements: list[Movement]) -> None:
    """``predict`` skips what a model's terms do not read (path distances, the rest point), so
    its probabilities must equal those the calibration computes from full readouts: for a
    one-person model (progress-gated goal term), for a goal term forced off and for a near term
    forced on."""
    from promp_predictor.methods.posterior import calibrated_proba, class_log_posterior

    anna = [m for m in movements if m.person == "anna"]
    model = calibration.train_model(anna)
    assert model.calibration["goal_gate"] == "rest" and model.calibration["goal_weight"] > 0
    off = dataclasses.replace(model, calibration=model.calibration | {"goal_weight": 0.0})
    near = dataclasses.replace(model, calibration=model.calibration
                               | NearTerm(10.0, 2.0, 0.05).to_dict())
    for m in (model, off, near):
        method = DefaultMethod().use_model(m)
        for mov in movements[::9]:
            x = resample(mov.t, mov.xyz, 100.0)
            lengths = [int(f * len(x)) for f in (0.3, 0.6, 0.9)]
            for pred, ro in zip(method.predict_prefixes(x, lengths),
                                method.prefix_readouts(x, lengths)):
                log_post = class_log_posterior(ro, method.goal_, method.path_, method.near_)
                expected = calibrated_proba(log_post, method.calibration_temperature_)
                np.testing.assert_allclose(pred.proba, expected, rtol=1e-9, atol=1e-12)


def test_the_rest_gate_does_not_depend_on_speed(movements: list[Movement]) -> None:
    """The same path at two speeds: the phase-gated goal term differs at the same place, the
    rest-gated one does not (only the shape evidence differs): the same progress, arrival and
    rest point (up to the speed's 60 ms lag, which spans less of a slower path)."""
    trajs = [resample(m.t, m.xyz, 100.0) for m in movements]
    model = MovementModel.fit(trajs, [m.label for m in movements])
    x = trajs[0]
    slow = resample(np.arange(len(x)) * 0.015, x, 100.0)  # 1.5 times slower
    m = int(0.4 * len(x))  # the same place: sample 2m of x is sample 3m of slow
    n, n_slow = 2 * m + 1, 3 * m + 1
    method = DefaultMethod(calibrated=False).use_model(model)
    fast, = method.prefix_readouts(x, [n])
    slowed, = method.prefix_readouts(slow, [n_slow])
    np.testing.assert_allclose(slowed.distances, fast.distances, atol=1e-9)
    assert slowed.travelled == pytest.approx(fast.travelled)
    assert abs(slowed.arrival - fast.arrival) < 0.02
    np.testing.assert_allclose(slowed.rest_distances, fast.rest_distances, atol=0.005)
    for gate, same in (("rest", True), ("phase", False)):
        goal = GoalTerm(10.0, 4.0, 0.03, gate)
        terms = []
        for r in (fast, slowed):
            r = r._replace(rest_distances=r.distances)  # the rest point's lag checked above
            terms.append(calibration.log_posteriors([r], goal)[0]
                         - calibration.log_posteriors([r], GoalTerm())[0])
        assert np.allclose(*terms, rtol=0.05) == same, gate


def test_the_rest_gate_opens_where_the_hand_comes_to_rest_near_an_end_point() -> None:
    """With one training person the goal term counts where the hand is near an end point (even
    4 cm short of it, as the next person may stop) and at rest there; not where it passes near
    one at speed, nor where it slows down far from all of them."""
    weight, power, scale = calibration.ONE_PERSON_GOAL
    goal = GoalTerm(weight, power, scale * 0.01, "rest")
    shape = np.zeros(2)

    def term(distances, travelled, arrival):
        d = np.array(distances)
        post = combine(shape, 0.5, d, travelled, np.zeros(2), arrival, d, goal, PathTerm())
        return post[0] - post[1]

    assert term([0.04, 0.12], 0.1, 1.0) > 10.0  # 4 cm short of class 0's end point, at rest
    assert term([0.04, 0.12], 0.1, 0.0) < 1e-9  # the same place at full speed
    assert term([0.04, 0.12], 0.1, 0.3) < 0.2 * term([0.04, 0.12], 0.1, 1.0)
    assert term([0.20, 0.28], 0.05, 1.0) < 0.1 * term([0.04, 0.12], 0.1, 1.0)  # far, slow


def test_the_rest_gate_reads_where_the_hand_will_rest() -> None:
    """A slowing hand 4 cm from class 0's end point whose rest point lies at class 1's: the goal
    term no longer names class 0 (either class fits); resting where it is, it names class 0."""
    weight, power, scale = calibration.ONE_PERSON_GOAL
    goal = GoalTerm(weight, power, scale * 0.01, "rest")
    near0 = np.array([0.04, 0.12])  # 4 cm from class 0's end point, 12 cm from class 1's

    def term(rest_distances):
        post = combine(np.zeros(2), 0.5, near0, 0.3, np.zeros(2), 0.6, rest_distances, goal,
                       PathTerm())
        return post[0] - post[1]

    assert term(near0) > 5.0  # resting where it is: class 0
    assert abs(term(np.array([0.12, 0.01]))) < 0.2 * term(near0)  # will rest at class 1


def test_the_near_term_is_the_nearest_end_point_gated_by_the_progress_alone() -> None:
    """``-u g^κ d_c² / (2 σ²)``, ``g = r / (r + min d)``: at full speed as at rest, off when its
    weight is 0 (a model calibrated before it: no near keys)."""
    near = NearTerm(10.0, 2.0, 0.05)
    d, travelled = np.array([0.04, 0.12, 0.2]), 0.12
    g = travelled / (travelled + 0.04)
    expected = -10.0 * g**2 * 0.5 * (d / 0.05) ** 2
    for arrival in (0.0, 1.0):
        post = combine(np.zeros(3), 0.5, d, travelled, np.zeros(3), arrival, d, GoalTerm(),
                       PathTerm(), near)
        np.testing.assert_allclose(post, expected, rtol=1e-9)
    assert NearTerm.from_dict({"temperature": 1.0}) == NearTerm() and NearTerm().weight == 0.0
    assert NearTerm.from_dict(near.to_dict()) == near
    plain = combine(np.zeros(3), 0.5, d, travelled, np.zeros(3), 0.0, d, GoalTerm(), PathTerm())
    np.testing.assert_array_equal(plain, np.zeros(3))


def fabricated_readouts(nearest_is_true: bool, n: int = 300) -> tuple[list[Readout], np.ndarray]:
    """Half-way readouts of 3 classes whose shape evidence is a noisy vote for the true class;
    the nearest end point is the true one (objects in different directions from the start), or
    a wrong one (an object on the way to the true one)."""
    rng = np.random.default_rng(1)
    truth = rng.integers(0, 3, n)
    out = []
    for c in truth:
        shape = rng.normal(scale=1.0, size=3)
        shape[c] += 1.0
        d = rng.uniform(0.15, 0.3, 3)
        near = c if nearest_is_true else (c + 1) % 3
        d[near] = rng.uniform(0.02, 0.08)
        joint = np.log(np.full((1, 3, 2), 0.5)) + shape[None, :, None]
        out.append(Readout(joint, np.zeros(2), d, 0.15, np.zeros(3), 0.0, d))
    return out, truth


def test_one_person_folds_choose_the_near_term_where_the_nearest_object_tells() -> None:
    """The near term is chosen on the folds where the nearest end point half-way is the true
    one, left off where it is one on the way; never offered to the folds of several persons."""
    tells, truth = fabricated_readouts(True)
    chosen = calibration.choose(tells, truth, 0.01, one_person=True)
    assert chosen["near_weight"] > 0.0
    assert chosen["near_scale_m"] == pytest.approx(calibration.NEAR_SCALE * 0.01)
    assert (chosen["near_weight"], chosen["near_power"]) in calibration.NEAR_CHOICES
    misleads, truth = fabricated_readouts(False)
    assert calibration.choose(misleads, truth, 0.01, one_person=True)["near_weight"] == 0.0
    assert calibration.choose(tells, truth, 0.01, one_person=False)["near_weight"] == 0.0


def test_the_path_term_does_not_depend_on_speed(movements: list[Movement]) -> None:
    """The same path at two speeds gives the same path distances (the speed profile is compared
    over distance and up to a factor), and they name the movement's own class."""
    trajs = [resample(m.t, m.xyz, 100.0) for m in movements]
    labels = [m.label for m in movements]
    model = MovementModel.fit(trajs, labels)
    method = DefaultMethod(calibrated=False).use_model(model)
    for i in (0, len(trajs) // 2):
        x = trajs[i]
        slow = resample(np.arange(len(x)) * 0.015, x, 100.0)
        m = int(0.2 * len(x))
        fast, = method.prefix_readouts(x, [2 * m + 1])
        slowed, = method.prefix_readouts(slow, [3 * m + 1])
        np.testing.assert_allclose(slowed[4], fast[4], rtol=0.2, atol=0.02)
        assert int(np.argmin(fast[4])) == model.classes.index(labels[i])
        path = PathTerm(10.0, 1.0)
        term = calibration.log_posteriors([fast], GoalTerm(), path)[0] - \
            calibration.log_posteriors([fast], GoalTerm())[0]
        assert int(np.argmax(term)) == model.classes.index(labels[i])


def test_default_uses_the_stored_calibration(movements: list[Movement]) -> None:
    trajs = [resample(m.t, m.xyz, 100.0) for m in movements]
    model = MovementModel.fit(trajs, [m.label for m in movements])
    calibrated = dataclasses.replace(model, calibration={"temperature": 0.5})
    x = trajs[0][: len(trajs[0]) // 3]
    raw = DefaultMethod().use_model(model).predict_one(x).proba
    sharp = DefaultMethod().use_model(calibrated).predict_one(x).proba
    off = DefaultMethod(calibrated=False).use_model(calibrated).predict_one(x).proba
    expected = raw**2 / (raw**2).sum()
    np.testing.assert_allclose(sharp, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(off, raw)
    assert np.argmax(sharp) == np.argmax(raw)  # temperature never changes the choice
    # The goal term pulls towards the class whose end point is nearest the newest sample.
    goal = dataclasses.replace(model, calibration={"temperature": 1.0,
                                                   **GoalTerm(3.0, 1.0, 0.01).to_dict()})
    end = trajs[0][-5:]
    near = int(np.argmin(np.linalg.norm(model.end_points - end[-1], axis=1)))
    assert np.argmax(DefaultMethod().use_model(goal).predict_one(trajs[0][:-4]).proba) == near


def test_fit_temperature_recovers_an_overconfidence() -> None:
    """Labels drawn from softmax(z); the model reports 3 z: the fitted temperature is ~3."""
    rng = np.random.default_rng(0)
    z = rng.normal(scale=2.0, size=(4000, 4))
    p = np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)
    truth = np.array([rng.choice(4, p=row) for row in p])
    temperature, nll = calibration.fit_temperature(3.0 * z, truth)
    assert 2.7 < temperature < 3.3
    assert nll < calibration.fit_temperature(3.0 * z, truth)[1] + 1e-12


def test_ece_brier_and_the_reliability_diagram(movements: list[Movement], tmp_path) -> None:
    train = [m for m in movements if m.person != "dmitri"]
    test = [m for m in movements if m.person == "dmitri"]
    results = evaluate.evaluate(calibration.train_model(train), test, ["default", "euclidean"],
                                fractions=(0.9, 0.5, 0.3))
    for per_fraction in results.values():
        for res in per_fraction.values():
            top, correct = np.array(res["top_proba"]), np.array(res["top_correct"])
            assert res["ece"] == pytest.approx(evaluate.expected_calibration_error(top, correct))
            assert 0.0 <= res["brier"] <= 2.0
    pooled = evaluate.pooled_calibration(results["default"])
    assert pooled["fractions"] == [0.3, 0.5, 0.9] and pooled["predictions"] == 3 * len(test)
    # ECE is |confidence - accuracy| per bin: all-right at confidence 1 is perfect.
    assert evaluate.expected_calibration_error(np.ones(5), np.ones(5)) == 0.0
    assert evaluate.expected_calibration_error(np.full(4, 0.9), np.array([1, 0, 0, 1])) == (
        pytest.approx(0.4))
    png = plot_reliability(results, tmp_path / "rel.png", "test")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_peer_without_aeon_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "aeon", None)
    monkeypatch.setitem(sys.modules, "aeon.classification.distance_based", None)
    x = np.cumsum(np.ones((20, 3)), axis=0)
    with pytest.raises(reference.ReferenceUnavailable, match=r"requirements-bench\.txt"):
        reference.knn_dtw_answers([x, x], ["a", "b"], [x], [0.5], ["a", "b"])


def test_the_peer_aeon_knn_dtw(movements: list[Movement]) -> None:
    pytest.importorskip("aeon", reason="aeon (requirements-bench.txt) is not installed")
    train = [m for m in movements if m.person != "dmitri"]
    test = [m for m in movements if m.person == "dmitri"]
    model = MovementModel.from_movements(train)
    results = evaluate.evaluate(model, test, ["aeon_knn_dtw"], fractions=(1.0, 0.3), train=train)
    assert results["aeon_knn_dtw"]["1.0"]["accuracy"] >= 0.9
    with pytest.raises(ValueError, match="learns from the training movements"):
        evaluate.evaluate(model, test, ["aeon_knn_dtw"], fractions=(1.0,))
