"""What ``default`` learns at training time (promp_predictor.core.calibration), and that the person
tested never reaches it."""

from __future__ import annotations

import dataclasses
import sys
from typing import ClassVar

import numpy as np
import pytest
from test_model import at_rate

from promp_predictor.core import (
    DefaultMethod,
    Movement,
    MovementModel,
    calibration,
    evaluate,
    reference,
    resample,
    synth,
    training,
)
from promp_predictor.core.methods.posterior import GoalTerm, NearTerm, PathTerm, Readout, combine
from promp_predictor.core.plots import plot_reliability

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
    # 4 folds, each: the model and its 3 inner folds' (the calibration's and the silence's,
    # calibration.held_out_models).
    assert fits["count"] == 4 * (1 + 3)
    assert results["default"]["1.0"]["accuracy"] > 0.9


def test_adapting_to_the_held_out_person_sees_only_its_adaptation_movements(
        movements: list[Movement], monkeypatch: pytest.MonkeyPatch) -> None:
    """``--adapt-per-class``: the person's scored movements reach no fit and no adaptation,
    every fit still sees the training persons only, and the adapted model keeps the
    calibration its training persons chose (nothing is re-chosen on the tested person)."""
    from promp_predictor.core import adaptation
    from promp_predictor.core.adapted_evaluation import AdaptSpec

    seen: list[bytes] = []
    adapted_on: list[bytes] = []
    original_fit = MovementModel.fit.__func__
    original_add = adaptation.Adapter.add
    original_evaluate = evaluate.evaluate
    persons: list[str] = []

    def spy_fit(cls, trajectories, labels, *args, **kwargs):
        seen.extend(fingerprint(x) for x in trajectories)
        return original_fit(cls, trajectories, labels, *args, **kwargs)

    def spy_add(self, x, label):
        adapted_on.append(fingerprint(x))
        return original_add(self, x, label)

    def spy_evaluate(model, test, *args, **kwargs):
        tested = {fingerprint(resample(m.t, m.xyz, model.rate_hz)) for m in test}
        person = {m.person for m in test}
        assert len(person) == 1 and tested
        assert not tested & set(seen), "a scored movement reached a fit"
        assert not tested & set(adapted_on), "a scored movement adapted the model"
        assert model.calibration["folds"] == 3
        if "adapted" in model.metadata:  # first the adapted model, then the base one
            assert model.metadata["adapted"]["person"] in person
            persons.append(model.metadata["adapted"]["person"])
        else:  # the fold is done: the next one fits and adapts afresh
            seen.clear()
            adapted_on.clear()
        return original_evaluate(model, test, *args, **kwargs)

    monkeypatch.setattr(MovementModel, "fit", classmethod(spy_fit))
    monkeypatch.setattr(adaptation.Adapter, "add", spy_add)
    monkeypatch.setattr(evaluate, "evaluate", spy_evaluate)
    results, unadapted, info = evaluate.leave_one_person_out(
        movements, ["default"], fractions=(1.0, 0.5), adapt=AdaptSpec(1, "true"))
    assert sorted(persons) == sorted({m.person for m in movements})
    assert all(record["used"] == len(synth.TABLE_LABELS) for record in info.values())
    assert (sum(v["total"] for v in results["default"]["1.0"]["per_class"].values())
            == sum(v["total"] for v in unadapted["default"]["1.0"]["per_class"].values())
            == len(movements) - 4 * len(synth.TABLE_LABELS))


def test_one_person_counts_a_slow_sensors_frames_once_in_the_folds_as_in_the_model(
        movements: list[Movement], monkeypatch: pytest.MonkeyPatch) -> None:
    """Recorded at 20 Hz: with one training person every fold model and the model weigh a
    100 Hz sample as a fifth of a frame (the goal and path terms are fixed in code there, for
    the evidence of independent samples); with several persons every sample counts (the folds
    weigh the evidence; counting frames cost 15-17 points at 50% on the 20 Hz synthetic set)."""
    slow = at_rate(movements, 20.0)
    seen: list[float] = []
    original_use = DefaultMethod.use_model

    def spy_use(self, model):
        seen.append(float(model.calibration.get("samples_per_frame", 1.0)))
        return original_use(self, model)

    monkeypatch.setattr(DefaultMethod, "use_model", spy_use)
    one = training.train_model([m for m in slow if m.person == "anna"])
    assert one.calibration["scheme"] == "3-fold"
    assert one.calibration["samples_per_frame"] == pytest.approx(5.0)
    # the 3 folds, for the calibration and for the forecast's (core/forecast/scales.py)
    assert len(seen) == 6 and seen == pytest.approx([5.0] * 6)
    seen.clear()
    several = training.train_model(slow)
    assert several.samples_per_frame == pytest.approx(5.0)  # the recordings' rate is kept
    assert several.calibration["samples_per_frame"] == 1.0 and seen == [1.0] * 8


def test_a_class_too_thin_in_a_fold_is_left_out_of_that_fold(
        movements: list[Movement]) -> None:
    """LB kept for two persons only, one movement each: the folds of those two persons train
    on one LB movement, too few to learn, so their models leave LB out and say so; every LB
    test movement is still scored (as wrong there), and the run goes on."""
    lb = [m for m in movements if m.label == "LB"]
    kept = [next(m for m in lb if m.person == p) for p in ("anna", "ben")]
    data = [m for m in movements if m.label != "LB"] + kept
    said: list[str] = []
    results = evaluate.leave_one_person_out(data, ["euclidean"], fractions=(1.0,),
                                            progress=said.append)
    thin = [s for s in said if "LB left out" in s]
    assert [s.split(":")[0] for s in thin] == ["fold anna", "fold ben"], said
    per_class = results["euclidean"]["1.0"]["per_class"]
    assert per_class["LB"] == {"correct": 0, "total": 2}
    assert per_class["BC"]["total"] == COUNTS["BC"]


def test_calibration_is_learned_at_train_time_and_stored(movements: list[Movement],
                                                         tmp_path) -> None:
    model = training.train_model(movements)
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
    one = training.train_model(anna).calibration
    assert one["scheme"] == f"{calibration.ONE_PERSON_FOLDS}-fold"
    assert one["folds"] == calibration.ONE_PERSON_FOLDS
    assert one["temperature"] >= 1.0 and one["temperature_end"] >= 1.0  # never sharper
    assert "fitted_temperature" in one and cal["temperature_end"] == cal["temperature"]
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
    from promp_predictor.core.methods.posterior import (
        calibrated_proba,
        class_log_posterior,
        temperature_at,
    )

    anna = [m for m in movements if m.person == "anna"]
    model = training.train_model(anna)
    assert model.calibration["goal_gate"] == "rest" and model.calibration["goal_weight"] > 0
    off = dataclasses.replace(model, calibration=model.calibration | {"goal_weight": 0.0})
    near = dataclasses.replace(model, calibration=model.calibration
                               | NearTerm(10.0, 2.0, 0.05).to_dict())
    x = resample(movements[0].t, movements[0].xyz, 100.0)[:40]
    assert not np.allclose(DefaultMethod().use_model(near).predict_one(x).proba,
                           DefaultMethod().use_model(model).predict_one(x).proba)
    for m in (model, off, near):
        method = DefaultMethod().use_model(m)
        for mov in movements[::9]:
            x = resample(mov.t, mov.xyz, 100.0)
            lengths = [int(f * len(x)) for f in (0.3, 0.6, 0.9)]
            for pred, ro in zip(method.predict_prefixes(x, lengths),
                                method.prefix_readouts(x, lengths)):
                log_post = class_log_posterior(ro, GoalTerm.from_dict(m.calibration),
                                               PathTerm.from_dict(m.calibration),
                                               NearTerm.from_dict(m.calibration))
                temperature = temperature_at(m.calibration["temperature"],
                                             m.calibration["temperature_end"], ro.travelled,
                                             ro.distances)
                expected = calibrated_proba(log_post, temperature)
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


def fabricated_readouts(nearest: float, n: int = 300) -> tuple[list[Readout], np.ndarray]:
    """Half-way readouts of 3 classes whose shape evidence is a noisy vote for the true class,
    at a progress of 0.5 to 0.75; the nearest end point is the true one with probability
    ``nearest`` (objects in different directions from the start), else a wrong one (an object on
    the way to the true one), the distances overlapping."""
    rng = np.random.default_rng(1)
    truth = rng.integers(0, 3, n)
    out = []
    for c in truth:
        shape = rng.normal(scale=1.0, size=3)
        shape[c] += 1.0
        d = rng.uniform(0.12, 0.3, 3)
        near = c if rng.random() < nearest else (c + 1) % 3
        d[near] = rng.uniform(0.02, 0.14)
        joint = np.log(np.full((1, 3, 2), 0.5)) + shape[None, :, None]
        out.append(Readout(joint, np.zeros(2), d, 0.15, np.zeros(3), 0.0, d))
    return out, truth


def test_one_person_folds_choose_the_near_term_where_the_nearest_object_tells() -> None:
    """The near term is chosen on the folds where the nearest end point half-way is mostly the
    true one, at the temperatures it is then given; left off where it is mostly one on the way;
    never offered to the folds of several persons."""
    from promp_predictor.core.methods.posterior import spatial_progress

    tells, truth = fabricated_readouts(0.8)
    chosen = calibration.choose(tells, truth, 0.01, one_person=True)
    assert chosen["near_weight"] > 0.0
    assert chosen["near_scale_m"] == pytest.approx(calibration.NEAR_SCALE * 0.01)
    assert (chosen["near_weight"], chosen["near_power"]) in calibration.NEAR_CHOICES
    ev = calibration.evidence(tells)
    log_post = combine(*ev, GoalTerm.from_dict(chosen), PathTerm.from_dict(chosen),
                       NearTerm.from_dict(chosen))
    start, end, nll = calibration.fit_progress_temperature(
        log_post, spatial_progress(ev[3], ev[2]), truth, floor=1.0)
    assert (chosen["temperature"], chosen["temperature_end"]) == pytest.approx((start, end))
    assert chosen["nll"] == pytest.approx(nll)
    misleads, wrong = fabricated_readouts(0.2)
    assert calibration.choose(misleads, wrong, 0.01, one_person=True)["near_weight"] == 0.0
    several = calibration.choose(tells, truth, 0.01, one_person=False)
    assert several["near_weight"] == 0.0
    assert several["temperature_end"] == several["temperature"]


def test_the_near_terms_gain_is_against_off_at_offs_own_temperatures(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The gain ``choose`` tests is the held-out NLL without the term (at the temperatures it
    would then get) minus that with it."""
    from promp_predictor.core.methods.posterior import spatial_progress

    tells, truth = fabricated_readouts(0.8)
    seen = []
    real = calibration.standard_errors
    monkeypatch.setattr(calibration, "standard_errors",
                        lambda gain, groups: seen.append((gain, groups)) or real(gain, groups))
    movement = np.arange(len(truth)) // 2
    chosen = calibration.choose(tells, truth, 0.01, one_person=True, movement=movement)
    assert chosen["near_weight"] > 0.0 and len(seen) == 1 and seen[0][1] is movement
    seen = [gain for gain, _ in seen]
    ev = calibration.evidence(tells)
    off = calibration.fit_progress_temperature(
        combine(*ev, GoalTerm.from_dict(chosen), PathTerm.from_dict(chosen)),
        spatial_progress(ev[3], ev[2]), truth, floor=1.0)[2]
    assert seen[0].mean() == pytest.approx(off - chosen["nll"], rel=1e-6)


def test_calibrate_hands_choose_each_movements_readouts_together(
        movements: list[Movement], monkeypatch: pytest.MonkeyPatch) -> None:
    """Each held-out movement gives ``len(FRACTIONS)`` consecutive readouts, one class: the
    near term's gain is counted per movement."""
    calls = []
    real = calibration.choose
    monkeypatch.setattr(calibration, "choose",
                        lambda *a, **k: calls.append((a, k)) or real(*a, **k))
    training.train_model([m for m in movements if m.person == "anna"])
    (_, truth, _), kwargs = calls[0]
    movement = kwargs["movement"]
    k = len(calibration.FRACTIONS)
    assert len(truth) == len(movement) and np.all(np.bincount(movement) == k)
    np.testing.assert_array_equal(movement, np.arange(len(truth)) // k)
    assert all(len(set(truth[movement == i])) == 1 for i in range(movement.max() + 1))


def test_the_near_term_needs_a_gain_the_folds_show(monkeypatch: pytest.MonkeyPatch) -> None:
    """The gain per held-out movement must stand ``NEAR_MIN_Z`` standard errors above 0: noise
    around 0 does not, a steady gain does; a movement's readouts count once; ``choose`` keeps
    the term off when its gain does not stand out enough."""
    tells, truth = fabricated_readouts(0.8)
    movement = np.arange(len(truth)) // 3
    assert calibration.choose(tells, truth, 0.01, True, movement)["near_weight"] > 0.0
    monkeypatch.setattr(calibration, "NEAR_MIN_Z", 1e9)
    assert calibration.choose(tells, truth, 0.01, True, movement)["near_weight"] == 0.0
    monkeypatch.undo()
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 0.1, 700)
    assert calibration.standard_errors(noise, None) < calibration.NEAR_MIN_Z
    steady = 0.05 + rng.normal(0.0, 0.1, 700)
    assert calibration.standard_errors(steady, None) > calibration.NEAR_MIN_Z
    movement = np.arange(700) // 7  # 100 movements of 7 readouts
    grouped = np.repeat(rng.normal(0.02, 0.1, 100), 7)
    per_movement = rng.normal(0.02, 0.1, 100)
    assert calibration.standard_errors(grouped, movement) == pytest.approx(
        calibration.standard_errors(grouped[::7], None))
    assert calibration.standard_errors(grouped, movement) < calibration.standard_errors(
        grouped, None)
    assert np.isfinite(calibration.standard_errors(per_movement, None))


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


def test_fit_progress_temperature_recovers_a_confidence_that_changes_on_the_way() -> None:
    """Labels drawn from softmax(z); the model reports z T(g) with T 0.5 at the start and 3 at an
    end point (log-linear in the progress g): the fit finds both, and the floor holds."""
    rng = np.random.default_rng(0)
    z = rng.normal(scale=2.0, size=(6000, 4))
    g = rng.uniform(0.0, 1.0, size=(6000, 1))
    p = np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)
    truth = np.array([rng.choice(4, p=row) for row in p])
    reported = z * 0.5 ** (1 - g) * 3.0**g
    start, end, nll = calibration.fit_progress_temperature(reported, g, truth)
    assert 0.45 < start < 0.55 and 2.7 < end < 3.3
    assert nll < calibration.fit_temperature(reported, truth)[1]  # better than one T
    start, end, _ = calibration.fit_progress_temperature(reported, g, truth, floor=1.0)
    assert start == pytest.approx(1.0) and end > 1.5


def test_a_model_without_an_end_temperature_has_one_temperature(movements) -> None:
    """A model file calibrated before the temperature could change with the progress has one
    ``temperature``: it applies everywhere."""
    trajs = [resample(m.t, m.xyz, 100.0) for m in movements]
    model = MovementModel.fit(trajs, [m.label for m in movements])
    old = DefaultMethod().use_model(dataclasses.replace(model, calibration={"temperature": 0.7}))
    for x in (trajs[0][:20], trajs[0]):
        ro, = old.prefix_readouts(x, [len(x)])
        assert float(np.squeeze(old.temperature_at(ro))) == pytest.approx(0.7)
    new = DefaultMethod().use_model(dataclasses.replace(
        model, calibration={"temperature": 0.7, "temperature_end": 2.8}))
    start, = new.prefix_readouts(trajs[0][:2], [2])
    end, = new.prefix_readouts(trajs[0], [len(trajs[0])])
    assert new.temperature_at(start).item() < 0.8 and new.temperature_at(end).item() > 2.0


def test_ece_brier_and_the_reliability_diagram(movements: list[Movement], tmp_path) -> None:
    train = [m for m in movements if m.person != "dmitri"]
    test = [m for m in movements if m.person == "dmitri"]
    results = evaluate.evaluate(training.train_model(train), test, ["default", "euclidean"],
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
    peers = ["aeon_knn_dtw", "aeon_knn_dtw_cuts"]
    results = evaluate.evaluate(model, test, peers, fractions=(1.0, 0.3), train=train)
    for peer in peers:
        assert results[peer]["1.0"]["accuracy"] >= 0.9
    with pytest.raises(ValueError, match="learns from the training movements"):
        evaluate.evaluate(model, test, ["aeon_knn_dtw"], fractions=(1.0,))


class _NearestSeries:
    """A stand-in for aeon's 1-NN DTW: 1-NN by the Euclidean distance of the whole series; the
    sizes of the training sets it was fitted on go to ``fitted``."""

    fitted: ClassVar[list[int]] = []

    def fit(self, X: np.ndarray, y: np.ndarray) -> _NearestSeries:
        self.X, self.classes_ = X, np.unique(y)
        self.y = np.searchsorted(self.classes_, y)
        _NearestSeries.fitted.append(len(X))
        return self

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        d = ((X[:, None] - self.X[None]) ** 2).sum(axis=(2, 3))
        return np.eye(len(self.classes_))[self.y[d.argmin(axis=1)]]


def test_evaluate_runs_each_peer_as_named(movements: list[Movement],
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reference, "_classifier", _NearestSeries)
    monkeypatch.setattr(_NearestSeries, "fitted", [])
    train = [m for m in movements if m.person != "dmitri"]
    test = [m for m in movements if m.person == "dmitri"]
    model = MovementModel.from_movements(train)
    results = evaluate.evaluate(model, test, ["aeon_knn_dtw", "aeon_knn_dtw_cuts"],
                                fractions=(1.0, 0.5), train=train)
    n = len(train)
    assert _NearestSeries.fitted == [n, n, n * len(reference.CUTS)]  # per fraction; once
    assert results["aeon_knn_dtw"]["1.0"]["accuracy"] >= 0.9


def test_the_peer_told_nothing_matches_every_cut(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(reference, "_classifier", _NearestSeries)
    monkeypatch.setattr(_NearestSeries, "fitted", [])
    s = np.linspace(0.0, 1.0, 101)[:, None]
    far = s * [0.4, 0.0, 0.0]  # a long reach along x
    near = s * [0.2, 0.05, 0.0]  # a short one, a little to the side
    train, labels = [far, near], ["far", "near"]
    # A person who starts slowly (position ~ time squared) has covered a quarter of the long
    # reach at half its time: told 50%, the peer compares with the 50% cuts, and the short
    # reach's (0.1 m along x) is the nearer; told nothing, it finds the long reach's 25% cut.
    test = [s**2 * [0.4, 0.0, 0.0]]
    told = reference.knn_dtw_answers(train, labels, test, [0.5], ["far", "near"])
    cuts = reference.knn_dtw_answers(train, labels, test, [0.5, 0.3], ["far", "near"],
                                     told_fraction=False)
    assert _NearestSeries.fitted == [2, 2 * len(reference.CUTS)]  # once, every cut of each
    assert told[0][0][0] == "near" and cuts[0][0][0] == "far"
    assert len(cuts[0]) == 2 and cuts[0][1][1].sum() == pytest.approx(1.0)


def test_pooling_takes_whichever_fractions_lie_from_30_to_90_percent() -> None:
    """--fractions 0.25,0.5,0.75 pools 50% and 75%; 0.95,0.99 pools nothing, and says so
    (it printed a perfect ECE and Brier of 0 over no prediction)."""
    from promp_predictor.core.evaluate import pooled_calibration
    from promp_predictor.core.tables import calibration_table

    def at(n: int) -> dict:
        return {"top_proba": np.full(n, 0.8), "top_correct": np.ones(n, bool),
                "brier_each": np.full(n, 0.04), "ece": 0.2, "brier": 0.04}

    some = {"0.25": at(2), "0.5": at(3), "0.75": at(4)}
    pooled = pooled_calibration(some)
    assert pooled["fractions"] == [0.5, 0.75] and pooled["predictions"] == 7
    assert "pooled over 50.0% to 75.0%" in calibration_table({"m": some}, {"m": pooled})
    none = {"0.95": at(2), "0.99": at(2)}
    pooled = pooled_calibration(none)
    assert pooled["ece"] is None and pooled["brier"] is None and pooled["predictions"] == 0
    table = calibration_table({"m": none}, {"m": pooled})
    assert "nothing pooled: no fraction from 30% to 90% observed" in table
    assert "pooled " not in table.splitlines()[-1]


def test_the_held_out_person_never_reaches_what_the_forecast_learns(
        movements: list[Movement], monkeypatch: pytest.MonkeyPatch) -> None:
    """``evaluate --forecast --lopo``: every movement the forecast's calibration forecasts on
    its folds (``forecast.scales._fold_forecasts``: the sharpening, anchors, arrival model,
    velocity offset and scales are chosen on them) belongs to the training persons of that
    fold; the tested person's movements are only ever scored."""
    from promp_predictor.core.forecast import protocols, scales

    learnt: list[bytes] = []
    original_learn = scales._fold_forecasts
    original_rows = protocols.forecast_rows

    def spy_learn(method, trajs, calibration, out, **kwargs):
        learnt.extend(fingerprint(x) for x in trajs)
        return original_learn(method, trajs, calibration, out, **kwargs)

    def spy_rows(model, test, *args, **kwargs):
        tested = {fingerprint(resample(m.t, m.xyz, model.rate_hz)) for m in test}
        assert tested and learnt, "a fold with no test movements or no forecast calibration"
        assert not tested & set(learnt), "the held-out person reached the forecast's choices"
        assert "forecast_sharpen" in model.calibration
        learnt.clear()
        return original_rows(model, test, *args, **kwargs)

    monkeypatch.setattr(scales, "_fold_forecasts", spy_learn)
    monkeypatch.setattr(protocols, "forecast_rows", spy_rows)
    persons = sorted({m.person for m in movements})[:3]  # 3 folds of 2 training persons
    rows, _ = protocols.lopo_rows([m for m in movements if m.person in persons], ["default"],
                                  fractions=(0.5,))
    assert len(rows["default"]) > 0
