"""What ``default`` learns at training time on held-out folds of the training data.

``default``'s class posterior comes from likelihoods that treat the residuals of successive samples
as independent; real residuals are correlated, so its probabilities are too flat or too sharp by a
factor that depends on the data, and how much the absolute position near the goal should count
(the goal term, ``methods/posterior.py``) depends on how alike the persons are. Both are learned
on held-out folds *inside the training data*: leave-one-person-out when the training set has
several persons, else ``ONE_PERSON_FOLDS``-fold over its movements. Each fold trains a model on
the rest and reads out its held-out movements cut to ``FRACTIONS``. For every goal term of
``GOAL_CHOICES`` (the first is "off") the temperature ``T`` (``p ∝ exp(log p / T)``, which keeps
the most probable class) minimises the negative log likelihood (NLL) of the true classes; the
pair with the lowest NLL is kept (with the path term's choices too). The test person is never
seen: ``leave_one_person_out`` hands this only its training persons.

With one person only, the folds show how reliable the model is for *that* person, which overstates
it for the next one (on a synthetic one-person-train/other-person-test set the raw probabilities
are already over-confident, and the folds ask to sharpen them 3 to 5 times). So there the
temperature never sharpens, ``T >= 1``, and it may change on the way, from ``T_0`` at the start
to ``T_1`` at an end point (``fit_progress_temperature``). Nor can those folds show how far the
next person's end points and speed differ, so they never ask for the goal term (near the goal a
nearest-end-point rule then beats the shape model for the next person). With one person the goal
term is therefore fixed, ``ONE_PERSON_GOAL``, gated by the spatial progress and the arrival
(``posterior.py``), which do not depend on the person's speed. What the folds of one person do
show is where the objects are: whether the nearest end point names the right one half-way
(objects in different directions from the start) or a wrong one (an object on the way to
another). So the near term (``posterior.NearTerm``) is chosen on them, from ``NEAR_CHOICES``
("off" first), each choice compared at the temperatures it would be given. Measured on 20 Hz,
6-target, one-person-train synthetic proxies (several table layouts) and on the 12
one-person-train pairs of ``icub_heights`` (README).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from promp_predictor.core.fractions import CALIBRATION_FRACTIONS as FRACTIONS
from promp_predictor.core.fractions import cut_length
from promp_predictor.core.library_warnings import LibraryWarning
from promp_predictor.core.methods.posterior import Readout
from promp_predictor.core.model import MIN_CLASS_MOVEMENTS, MovementModel

ONE_PERSON_FOLDS = 3
TEMPERATURE_BOUNDS = (0.05, 20.0)
# Goal terms tried: (weight, phase power, scale as a multiple of the end points' spread).
GOAL_CHOICES = ((0.0, 4.0, 1.0), *((w, p, s) for w in (0.3, 1.0, 3.0, 10.0) for p in (2.0, 4.0, 8.0)
                                   for s in (1.0, 3.0)))
MIN_SPREAD_M = 0.01  # floor on the end points' spread (m)
# The goal term with one training person: (weight, power of the spatial progress, scale as a
# multiple of the end points' spread).
ONE_PERSON_GOAL = (30.0, 4.0, 3.0)
# Path terms tried (weight, power of 1 - progress; ``methods/posterior.PathTerm``), "off" first,
# and the one used with one training person (whose folds cannot show how far the next person's
# time course differs).
PATH_CHOICES = ((0.0, 1.0), (3.0, 1.0), (10.0, 1.0), (30.0, 1.0))
ONE_PERSON_PATH = (3.0, 1.0)
# Near terms tried with one training person (weight, power of the spatial progress;
# ``methods/posterior.NearTerm``), "off" first: whether the nearest end point can be trusted
# half-way is a matter of where the objects are, which that person's folds do show. With several
# persons the phase-gated goal term, chosen on their folds, is the one that opens half-way.
# Its scale: a multiple of the end points' spread.
NEAR_CHOICES = ((0.0, 2.0), *((w, p) for w in (1.0, 3.0, 10.0, 30.0, 100.0)
                             for p in (1.0, 2.0, 4.0, 8.0, 16.0)))
NEAR_SCALE = 3.0
# ... and kept only where the folds show it: its held-out gain in NLL per movement at least this
# many standard errors above 0 (else it is a tilt of the folds, not a fact of the layout).
NEAR_MIN_Z = 1.0


def held_out_folds(labels: Sequence[str], groups: Sequence[str] | None) -> list[np.ndarray]:
    """Index arrays of the held-out part of each fold: one per person (``groups``) when there
    are at least 2, else ``ONE_PERSON_FOLDS`` interleaved folds within each class."""
    labels = np.asarray(labels)
    if groups is not None and len(set(groups)) >= 2:
        groups = np.asarray(groups)
        return [np.flatnonzero(groups == g) for g in sorted(set(groups))]
    rank = np.zeros(len(labels), dtype=int)
    for label in set(labels):
        idx = np.flatnonzero(labels == label)
        rank[idx] = np.arange(len(idx))
    return [np.flatnonzero(rank % ONE_PERSON_FOLDS == f) for f in range(ONE_PERSON_FOLDS)]


Fold = tuple[np.ndarray, MovementModel | None]  # held-out indices, the model of the rest


def held_out_models(model: MovementModel, trajs: Sequence[np.ndarray], labels: Sequence[str],
                    groups: Sequence[str] | None) -> list[Fold]:
    """Each of the ``held_out_folds`` and the model learnt from the rest (as ``model`` was, its
    rate, basis and sensor rate), None where the rest cannot learn every class. The calibration
    and the silence (``silence.learn_silence``) both read them."""
    labels = np.asarray(labels)
    out: list[Fold] = []
    for test in held_out_folds(labels, groups):
        train = np.setdiff1d(np.arange(len(trajs)), test)
        fold = None
        if all((labels[train] == c).sum() >= MIN_CLASS_MOVEMENTS for c in model.classes):
            fold = MovementModel.fit([trajs[i] for i in train], list(labels[train]),
                                     rate_hz=model.rate_hz, n_basis=model.n_basis,
                                     sensor_rate_hz=model.sensor_rate_hz)
        out.append((test, fold))
    return out


def _fold_readouts(model: MovementModel, trajs: list[np.ndarray], labels: np.ndarray,
                   fold: Fold, method_type: type, params: dict, evidence: dict
                   ) -> tuple[list[Readout], list[int]]:
    """The readouts (``DefaultMethod.prefix_readouts``) of one fold's held-out movements at every
    fraction, from its model of the rest weighing its samples as ``evidence`` says, and the index
    of their true class; nothing for a fold whose rest cannot learn every class (it would only
    add noise)."""
    test, fold_model = fold
    if fold_model is None:
        return [], []
    method = method_type(**params).use_model(
        dataclasses.replace(fold_model, calibration=evidence))
    out, truth = [], []
    for i in test:
        lengths = [cut_length(len(trajs[i]), f) for f in FRACTIONS]
        out += method.prefix_readouts(trajs[i], lengths)
        truth += [model.classes.index(labels[i])] * len(lengths)
    return out, truth


def end_spread(trajs: Sequence[np.ndarray], labels: np.ndarray) -> float:
    """RMS distance of the demonstrations' end points to their class's mean end point (m)."""
    sq = []
    for label in set(labels):
        ends = np.array([x[-1] for x, lab in zip(trajs, labels) if lab == label])
        sq += list(((ends - ends.mean(axis=0)) ** 2).sum(axis=1))
    return max(float(np.sqrt(np.mean(sq))), MIN_SPREAD_M)


def choose(readouts: list[Readout], truth: np.ndarray, spread: float,
           one_person: bool = False, movement: np.ndarray | None = None) -> dict:
    """The goal term, path term and temperature with the lowest held-out NLL (see the module
    docstring); with ``one_person`` the goal and path terms are ``ONE_PERSON_GOAL`` and
    ``ONE_PERSON_PATH``, then the near term with the lowest NLL, each compared at the
    temperatures it would be given: at the start and at an end point (``fit_progress_temperature``),
    never below 1; the near term is kept if its gain per held-out movement (``movement``: the
    movement of each readout, else each its own) is ``NEAR_MIN_Z`` standard errors above 0. With
    several persons the temperature is the same at every progress."""
    from promp_predictor.core.methods.posterior import (
        GoalTerm,
        NearTerm,
        PathTerm,
        combine,
        spatial_progress,
    )

    goals = ([(*ONE_PERSON_GOAL, "rest")] if one_person
             else [(*c, "phase") for c in GOAL_CHOICES])
    paths = [ONE_PERSON_PATH] if one_person else PATH_CHOICES
    ev = evidence(readouts)
    progress = spatial_progress(ev[3], ev[2])

    def fitted(log_post: np.ndarray) -> tuple[tuple[float, float], float]:
        if one_person:
            start, end, nll = fit_progress_temperature(log_post, progress, truth, floor=1.0)
            return (start, end), nll
        temperature, nll = fit_temperature(log_post, truth)
        return (temperature, temperature), nll

    best: dict = {}
    for weight, power, scale, gate in goals:
        goal = GoalTerm(weight, power, scale * spread, gate)
        for path in (PathTerm(*p) for p in paths):
            log_post = combine(*ev, goal, path)
            temperatures, nll = fitted(log_post)
            if not best or nll < best["nll"]:
                best = {"temperatures": temperatures, "nll": nll, "goal": goal, "path": path,
                        "near": NearTerm(), "log_post": log_post}
    goal, path = best["goal"], best["path"]
    off = best.copy()
    nears = [(w, p) for w, p in NEAR_CHOICES if w > 0.0] if one_person else []
    for near in (NearTerm(w, p, NEAR_SCALE * spread) for w, p in nears):
        log_post = combine(*ev, goal, path, near)
        temperatures, nll = fitted(log_post)
        if nll < best["nll"]:
            best |= {"temperatures": temperatures, "nll": nll, "near": near,
                     "log_post": log_post}
    if best["near"].weight > 0.0:
        gain = (nll_each(off["log_post"], off["temperatures"], progress, truth)
                - nll_each(best["log_post"], best["temperatures"], progress, truth))
        if standard_errors(gain, movement) < NEAR_MIN_Z:
            best = off
    (start, end), near = best["temperatures"], best["near"]
    chosen = {"temperature": start, "temperature_end": end, **goal.to_dict(), **path.to_dict(),
              **near.to_dict(), "nll": best["nll"]}
    if one_person:  # the one temperature the folds ask for, below the floor or not
        chosen["fitted_temperature"] = fit_temperature(best["log_post"], truth)[0]
    return chosen


def nll_each(log_post: np.ndarray, temperatures: tuple[float, float], progress: np.ndarray,
             truth: np.ndarray) -> np.ndarray:
    """The NLL of each readout's true class (n,) at the temperatures ``(T_0, T_1)``
    (``posterior.progress_temperature``; ``progress`` (n, 1))."""
    from promp_predictor.core.methods.posterior import progress_temperature

    return _nll_at(log_post, truth)(progress_temperature(*temperatures, progress))


def _nll_at(log_proba: np.ndarray, truth: np.ndarray
            ) -> Callable[[float | np.ndarray], np.ndarray]:
    """The NLL of each readout's true class under ``softmax(log_proba / T)`` (n,) as a function
    of ``T`` (a number, or (n, 1)), for the optimisers: the row maxima and the true classes'
    entries taken once (``max(a / T) = max(a) / T`` for ``T > 0``, to the bit)."""
    top = log_proba.max(axis=1, keepdims=True)
    true = log_proba[np.arange(len(truth)), truth][:, None]

    def nll(temperature: float | np.ndarray) -> np.ndarray:
        shift = top / temperature
        z = log_proba / temperature - shift
        return np.log(np.exp(z).sum(axis=1)) - (true / temperature - shift)[:, 0]

    return nll


def standard_errors(gain: np.ndarray, movement: np.ndarray | None) -> float:
    """How many standard errors the mean gain per movement lies above 0 (each readout its own
    movement when ``movement`` is None)."""
    if movement is not None:
        _, index = np.unique(movement, return_inverse=True)
        gain = np.bincount(index, gain) / np.bincount(index)
    if len(gain) < 2:
        return 0.0
    se = gain.std(ddof=1) / math.sqrt(len(gain))
    return float(gain.mean() / se) if se > 0 else (math.inf if gain.mean() > 0 else 0.0)


def evidence(readouts: list[Readout]) -> tuple[np.ndarray, ...]:
    """The readouts as the arrays ``posterior.combine`` takes: shape evidence (n, C), mean phase
    (n,), end-point distances (n, C), distance travelled (n,), path distances (n, C), arrival
    (n,), rest-point distances (n, C)."""
    from promp_predictor.core.methods.posterior import shape_evidence

    shapes, phases = zip(*(shape_evidence(r.joint, r.phases) for r in readouts))
    return (np.array(shapes), np.array(phases), np.array([r.distances for r in readouts]),
            np.array([r.travelled for r in readouts]),
            np.array([r.path_distances for r in readouts]),
            np.array([r.arrival for r in readouts]),
            np.array([r.rest_distances for r in readouts]))


def log_posteriors(readouts: list[Readout], goal, path=None) -> np.ndarray:
    """``posterior.class_log_posterior`` of every readout (no near term): (n, C)."""
    from promp_predictor.core.methods.posterior import PathTerm, combine

    return combine(*evidence(readouts), goal, path or PathTerm())


def fit_temperature(log_proba: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """The ``T`` minimising the mean NLL of ``softmax(log_proba / T)`` at the true classes, and
    that NLL."""
    nll_at = _nll_at(log_proba, truth)

    def nll(log_t: float) -> float:
        return float(np.mean(nll_at(math.exp(log_t))))

    lo, hi = (math.log(b) for b in TEMPERATURE_BOUNDS)
    result = minimize_scalar(nll, bounds=(lo, hi), method="bounded")
    return float(math.exp(result.x)), float(result.fun)


def fit_progress_temperature(log_proba: np.ndarray, progress: np.ndarray, truth: np.ndarray,
                             floor: float = 0.0) -> tuple[float, float, float]:
    """``T_0`` and ``T_1`` minimising the mean NLL of ``softmax(log_proba / T(g))`` at the true
    classes, ``T(g) = T_0^(1-g) T_1^g`` (``posterior.temperature_at``; ``progress`` (n, 1) the
    spatial progress ``g``), both within ``TEMPERATURE_BOUNDS`` and at least ``floor``; and that
    NLL."""
    from promp_predictor.core.methods.posterior import progress_temperature

    progress = np.asarray(progress).reshape(len(truth), 1)
    nll_at = _nll_at(log_proba, truth)

    def nll(log_t: np.ndarray) -> float:
        return float(np.mean(nll_at(progress_temperature(*np.exp(log_t), progress))))

    lo, hi = (math.log(max(b, floor)) for b in TEMPERATURE_BOUNDS)
    x0 = float(np.clip(0.0, lo, hi))
    result = minimize(nll, np.array([x0, x0]), method="L-BFGS-B", bounds=[(lo, hi)] * 2)
    return float(math.exp(result.x[0])), float(math.exp(result.x[1])), float(result.fun)


UNCALIBRATED = ("not calibrated: too few movements per class for held-out folds; the "
                "probabilities are the uncalibrated posterior's")


EVIDENCE_PARAMS = ("n_durations", "duration_range", "duration_spread", "noise_floor",
                   "temperature", "frames")
"""The ``default`` parameters that shape the evidence the calibration is fitted to (the
others: the threshold, the predicted path's length, a table size, whether to calibrate)."""


def evidence_params(params: dict) -> dict:
    """The ``EVIDENCE_PARAMS`` of ``params`` (all of a method's, as ``get_params`` gives
    them), as JSON keeps them."""
    return json.loads(json.dumps({k: params[k] for k in EVIDENCE_PARAMS}))


class CalibrationMismatch(LibraryWarning):
    """A model's calibration used with other evidence parameters than it was learned for."""


def calibration_mismatch(calibration: dict, params: dict) -> str | None:
    """What differs between the evidence parameters ``calibration`` was learned for and
    ``params`` (all of ``default``'s, as ``get_params`` gives them), said in a line; None if
    nothing does, none is recorded or the method is not calibrated (``calibrated`` false)."""
    learned = calibration.get("method_params") or {}
    if not learned or not params.get("calibrated", True):
        return None
    now = evidence_params(params)
    differ = {k: (v, now[k]) for k, v in learned.items() if now.get(k, v) != v}
    if not differ:
        return None
    said = ", ".join(f"{k} {a!r} (now {b!r})" for k, (a, b) in differ.items())
    return (f"the model's calibration was learned for {said}: its probabilities are not "
            "calibrated for these parameters (fit the method with them to calibrate it for them)")


def calibrate(model: MovementModel, trajectories: Sequence[np.ndarray], labels: Sequence[str],
              groups: Sequence[str] | None, params: dict | None, method_type: type,
              folds: list[Fold] | None = None) -> MovementModel:
    """``model`` (learned from exactly these movements) with its calibration learned from them.

    ``method_type`` is the method calibrated (``DefaultMethod``: it reads out the held-out
    folds with ``prefix_readouts``); ``params`` are its parameters the calibration is for (its
    defaults when None); ``calibrated`` is forced off inside the folds. ``folds``: the
    ``held_out_models`` of these movements, if already learnt. With no usable fold the model
    is returned without calibration.
    """
    params = {k: v for k, v in (params or {}).items() if k != "threshold"} | {"calibrated": False}
    trajs = [np.asarray(x, dtype=float) for x in trajectories]
    labels = np.asarray(labels)
    if folds is None:
        folds = held_out_models(model, trajs, labels, groups)
    scheme = ("leave-one-person-out" if groups is not None and len(set(groups)) >= 2
              else f"{ONE_PERSON_FOLDS}-fold")
    one_person = scheme != "leave-one-person-out"
    evidence = {"samples_per_frame": model.samples_per_frame if one_person else 1.0}
    readouts: list[Readout] = []
    truth: list[int] = []
    for fold in folds:
        fold_out, fold_truth = _fold_readouts(model, trajs, labels, fold, method_type, params,
                                              evidence)
        readouts += fold_out
        truth += fold_truth
    if not truth:
        return model
    calibration = choose(readouts, np.array(truth), end_spread(trajs, labels),
                         one_person=one_person, movement=np.arange(len(truth)) // len(FRACTIONS))
    calibration |= evidence | {"scheme": scheme, "folds": len(folds), "predictions": len(truth),
                               "fractions": list(FRACTIONS),
                               "method_params": evidence_params(method_type(**params).get_params())}
    return dataclasses.replace(model, calibration=calibration)
