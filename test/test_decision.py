"""``default``'s compiled decision (promp_predictor.core.methods.decision) against the numpy
functions of ``posterior.py`` it stands for: on random readouts of many shapes, on the streams of
real movements (every goal gate, path and near term on and off, a temperature that changes on
the way, one and two frames, with and without the gain table), its pieces (numpy's sum, power,
linspace and basis). The tolerances are those of another machine (numpy's SIMD ``exp`` and
``log``, another BLAS); here the numbers agree to the bit."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from promp_predictor.core import MovementModel, resample, synth
from promp_predictor.core.methods import DefaultMethod
from promp_predictor.core.methods import decision as dec
from promp_predictor.core.methods.default import DefaultStream
from promp_predictor.core.methods.posterior import (
    GoalTerm,
    NearTerm,
    PathTerm,
    Readout,
    calibrated_proba,
    class_log_posterior,
    temperature_at,
)
from promp_predictor.core.model_loading import demo_model_path
from promp_predictor.core.promp import basis
from promp_predictor.core.silence import UNDECIDED

RTOL, ATOL = 1e-12, 1e-12

# The demo model's calibration changed: each goal gate, the path and near terms on and off, a
# temperature that changes with the progress.
VARIANTS = {
    "demo": {},  # path term on, goal and near terms off, one temperature
    "phase": {"goal_weight": 3.0, "goal_power": 4.0, "goal_scale_m": 0.03,
              "goal_gate": "phase", "path_weight": 0.0},
    "phase, path, end temperature": {"goal_weight": 10.0, "goal_power": 2.0,
                                     "goal_scale_m": 0.02, "goal_gate": "phase",
                                     "path_weight": 10.0, "temperature_end": 1.5},
    "rest, near, end temperature": {"goal_weight": 30.0, "goal_power": 4.0,
                                    "goal_scale_m": 0.05, "goal_gate": "rest",
                                    "near_weight": 10.0, "near_power": 2.0,
                                    "near_scale_m": 0.05, "temperature_end": 2.0},
    "near, no path, end temperature": {"path_weight": 0.0, "near_weight": 3.0,
                                       "near_power": 16.0, "near_scale_m": 0.04,
                                       "temperature": 0.8, "temperature_end": 3.0},
}


def numpy_readout(stream: DefaultStream, paths: bool, rest: bool) -> Readout:
    """``DefaultStream.readout`` in numpy, as ``posterior.py``'s callers read it."""
    m = stream.method
    n_frames, n_classes = len(m.frames), len(m.model_.classes)
    loglik = (stream.bank.loglik - stream._start_loglik).reshape(n_frames, n_classes, -1)
    joint = m.log_prior_[None] + loglik / m.temperature - np.log(n_frames)
    newest, ends = stream.path.newest, m.model_.end_points
    distances = np.sqrt(((ends - newest) ** 2).sum(axis=1))
    travelled = float(np.sqrt(((newest - stream.origin) ** 2).sum()))
    path_d = (m.model_.paths.distances(stream.path) if paths and m.model_.paths is not None
              else np.zeros(n_classes))
    rest_d = np.sqrt(((ends - stream.path.rest_point) ** 2).sum(axis=1)) if rest else distances
    phases = np.minimum((len(stream) - 1) / (m.model_.rate_hz * m.durations_), 1.0)
    return Readout(joint, phases, distances, travelled, path_d, stream.path.arrival, rest_d)


def numpy_prediction(stream: DefaultStream) -> tuple[np.ndarray, int, np.ndarray]:
    """The probabilities, the most probable class and the predicted path of ``stream`` from
    ``posterior.py``'s functions, ``np.linspace`` and ``promp.basis``."""
    m = stream.method
    readout = numpy_readout(stream, m.path_.weight > 0.0, m.goal_.reads("rest"))
    log_post = class_log_posterior(readout, m.goal_, m.path_, m.near_)
    proba = calibrated_proba(log_post, m.temperature_at(readout))
    c = int(np.argmax(proba))
    f, k = divmod(int(np.argmax(readout.joint[:, c])), readout.joint.shape[2])
    b, n_classes = m.model_.n_basis, len(m.model_.classes)
    weights = stream.bank.mean[f * n_classes + c, k].reshape(3, b)
    z = np.linspace(readout.phases[k], 1.0, m.path_points)
    return proba, c, stream.origin + basis(z, b) @ weights.T


@pytest.fixture(scope="module")
def demo() -> MovementModel:
    return MovementModel.load(demo_model_path())


@pytest.fixture(scope="module")
def movements(demo: MovementModel) -> list[np.ndarray]:
    """Four table movements (one per class) at the demo model's rate."""
    return [resample(m.t, m.xyz, demo.rate_hz)
            for m in synth.table_set(11, dict.fromkeys(synth.TABLE_LABELS, 1))]


@pytest.mark.parametrize("frames", [("relative",), ("relative", "absolute")])
@pytest.mark.parametrize("variant", VARIANTS)
def test_stream_predictions_are_the_numpy_posteriors(demo: MovementModel, movements, variant: str,
                                                     frames: tuple[str, ...]) -> None:
    """Sample by sample: the compiled readout, probabilities, label and predicted path are
    those of the numpy functions."""
    model = dataclasses.replace(demo, calibration=demo.calibration | VARIANTS[variant])
    with warnings.catch_warnings():  # two frames: the calibration was learned with one
        warnings.simplefilter("ignore")
        method = DefaultMethod(threshold=0.6, frames=frames).use_model(model)
    for x in movements:
        stream = method.new_stream()
        for i in range(len(x)):
            stream.extend(x[i])
            check_prediction(stream)


def check_prediction(stream: DefaultStream) -> None:
    """``stream.readout`` and ``stream.predict`` against ``numpy_readout`` and
    ``numpy_prediction``."""
    for got, want in zip(stream.readout(), numpy_readout(stream, True, True)):
        np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)
    prediction = stream.predict()
    proba, c, path = numpy_prediction(stream)
    np.testing.assert_allclose(prediction.proba, proba, rtol=0.0, atol=ATOL)
    assert int(np.argmax(prediction.proba)) == c
    label = stream.method._decide(proba, c)
    assert prediction.label == (None if prediction.reason else label)
    assert prediction.reason != UNDECIDED or label is None
    np.testing.assert_allclose(prediction.path, path, rtol=0.0, atol=ATOL)
    np.testing.assert_array_equal(prediction.goal, prediction.path[-1])


def test_stream_predictions_without_the_gain_table(demo: MovementModel, movements) -> None:
    """The full filters (``max_table_mb=0``): the same numbers as the numpy functions."""
    method = DefaultMethod(threshold=0.6, max_table_mb=0.0).use_model(demo)
    assert method.gain_table_ is None
    stream = method.new_stream()
    for i in range(0, len(movements[0]), 7):
        stream.extend(movements[0][i:i + 7])
        check_prediction(stream)


def random_readout(rng: np.random.Generator, n_frames: int, n_classes: int,
                   n_durations: int) -> Readout:
    """A readout of these sizes: log joints far below 0 and spread, phases rising to 1 or not,
    the hand at the start, near it or on its way, path distances or zeros."""
    joint = (rng.normal(scale=rng.choice([1.0, 30.0, 300.0]),
                        size=(n_frames, n_classes, n_durations)) - rng.uniform(0.0, 500.0))
    phases = (np.minimum(np.arange(n_durations)[::-1] / rng.uniform(1.0, 40.0), 1.0)
              if rng.random() < 0.5 else rng.random(n_durations))
    travelled = float(rng.choice([0.0, rng.uniform(0.0, 0.01), rng.uniform(0.0, 0.6)]))
    path_d = rng.uniform(0.0, 3.0, n_classes) if rng.random() < 0.7 else np.zeros(n_classes)
    return Readout(joint, np.ascontiguousarray(phases), rng.uniform(0.0, 0.5, n_classes),
                   travelled, path_d, float(rng.uniform()), rng.uniform(0.0, 0.5, n_classes))


def random_terms(rng: np.random.Generator, gate: str) -> tuple:
    """Goal (on or off), path and near terms and start and end temperatures, ``gate``-gated;
    powers with numpy's fast paths (1, 2, 0.5) and without."""
    goal = GoalTerm(float(rng.choice([0.0, 0.3, 30.0])),
                    float(rng.choice([0.5, 1.0, 2.0, 3.3, 4.0, 8.0])),
                    float(rng.uniform(0.005, 0.1)), gate)
    path = PathTerm(float(rng.choice([0.0, 3.0, 30.0])), float(rng.choice([0.7, 1.0, 2.0])))
    near = NearTerm(float(rng.choice([0.0, 1.0, 100.0])),
                    float(rng.choice([1.0, 2.0, 4.0, 16.0])), float(rng.uniform(0.01, 0.1)))
    start = float(rng.uniform(0.5, 20.0))
    end = start if rng.random() < 0.5 else float(rng.uniform(0.5, 20.0))
    return goal, path, near, start, end


@pytest.mark.parametrize("gate", ["phase", "rest"])
def test_decide_is_the_numpy_posterior_on_random_readouts(gate: str) -> None:
    """One class or many (past numpy's 8 accumulators and its 128-block), one duration or many,
    one frame or two: ``decide`` gives ``class_log_posterior``, ``calibrated_proba`` at
    ``temperature_at`` and the argmaxes of ``DefaultStream.predict``."""
    rng = np.random.default_rng(3)
    for _ in range(400):
        shape = (int(rng.choice([1, 2])), int(rng.choice([1, 2, 4, 9, 17, 130])),
                 int(rng.choice([1, 5, 8, 24, 129])))
        readout = random_readout(rng, *shape)
        goal, path, near, start, end = random_terms(rng, gate)
        log_post = class_log_posterior(readout, goal, path, near)
        temperature = start if end == start else temperature_at(start, end, readout.travelled,
                                                                readout.distances)
        proba = calibrated_proba(log_post, temperature)
        got = dec.decide(readout, dec.posterior_terms(goal, path, near, start, end))
        np.testing.assert_allclose(got[0], log_post, rtol=RTOL, atol=0.0)
        np.testing.assert_allclose(got[1], proba, rtol=0.0, atol=ATOL)
        c = int(np.argmax(proba))
        assert got[2:] == (c, *divmod(int(np.argmax(readout.joint[:, c])), shape[2]))


def test_decide_takes_the_first_of_equal_classes_frames_and_durations() -> None:
    """Ties go to the first class, then the first frame and duration, as ``np.argmax``."""
    joint = np.zeros((2, 3, 4))
    readout = Readout(joint, np.zeros(4), np.ones(3), 0.0, np.zeros(3), 0.0, np.ones(3))
    terms = dec.posterior_terms(GoalTerm(), PathTerm(), NearTerm(), 1.0, 1.0)
    _, proba, c, f, k = dec.decide(readout, terms)
    np.testing.assert_array_equal(proba, np.full(3, 1.0 / 3.0))
    assert (c, f, k) == (0, 0, 0)


@pytest.mark.parametrize("n_basis", [2, 3, 16, 64])
@pytest.mark.parametrize("n_points", [2, 3, 20])
def test_predicted_path_is_basis_of_linspace(n_basis: int, n_points: int) -> None:
    """At the start, at the end (every row the same), just below it and in between."""
    rng = np.random.default_rng(n_basis * 100 + n_points)
    for phase in (0.0, 1.0, 1.0 - 1e-15, *rng.random(5)):
        weights, origin = rng.normal(size=3 * n_basis), rng.normal(size=3)
        want = origin + basis(np.linspace(phase, 1.0, n_points), n_basis) @ \
            weights.reshape(3, n_basis).T
        got = dec.predicted_path(weights, float(phase), origin, n_points)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=ATOL)


def test_pairwise_sum_is_numpys() -> None:
    """To the bit, below 8, within a block of 128 and past it (numpy's order is the same on
    every machine)."""
    rng = np.random.default_rng(0)
    for n in [*range(1, 40), 127, 128, 129, 200, 256, 300, 1000]:
        a = rng.normal(size=n) * 10.0 ** rng.integers(-3, 4, size=n)
        assert dec._pairwise_sum(a) == a.sum(), n


@pytest.mark.parametrize("power", [2.0, 1.0, 0.5, 0.0, -1.0, 4.0, 3.3])
def test_power_is_numpys(power: float) -> None:
    """numpy's fast paths of a scalar exponent (2, 1, 0.5, 0, -1) to the bit, else ``pow``."""
    x = np.random.default_rng(1).uniform(0.0, 3.0, 2000)
    got = np.array([dec._power(v, power) for v in x])
    if power in (2.0, 1.0, 0.5, 0.0, -1.0):
        np.testing.assert_array_equal(got, x**power)
    np.testing.assert_allclose(got, x**power, rtol=1e-15)
