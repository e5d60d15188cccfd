"""The calibration of ``default``'s probabilities, learned at training time from the training data.

``default``'s class posterior comes from likelihoods that treat the residuals of successive samples
as independent; real residuals are correlated, so its probabilities are too flat or too sharp by a
factor that depends on the data. We learn one temperature ``T`` (``p ∝ p_raw^(1/T)``, which keeps
the most probable class) on held-out folds *inside the training data*: leave-one-person-out when
the training set has several persons, else ``ONE_PERSON_FOLDS``-fold over its movements. Each fold
trains a model on the rest, predicts its held-out movements cut to ``FRACTIONS``, and ``T``
minimises the negative log likelihood of the true classes over all of them. The test person is
never seen: ``leave_one_person_out`` hands this only its training persons.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import minimize_scalar

from .model import MovementModel

FRACTIONS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
ONE_PERSON_FOLDS = 3
TEMPERATURE_BOUNDS = (0.05, 20.0)
MIN_PROBABILITY = 1e-12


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


def _fold_log_proba(model: MovementModel, trajs: list[np.ndarray], labels: np.ndarray,
                    test: np.ndarray, params: dict) -> tuple[list[np.ndarray], list[int]]:
    """Uncalibrated log probabilities (in ``model``'s class order) of one fold's held-out
    movements at every fraction, and the index of their true class."""
    from .evaluate import cut_length
    from .methods.default import DefaultMethod

    train = np.setdiff1d(np.arange(len(trajs)), test)
    train_labels = labels[train]
    if any((train_labels == c).sum() < 2 for c in model.classes):
        return [], []  # a class this fold cannot learn: it would only add noise
    fold_model = MovementModel.fit([trajs[i] for i in train], list(train_labels),
                                   rate_hz=model.rate_hz, n_basis=model.n_basis)
    method = DefaultMethod(**params).use_model(fold_model)
    out, truth = [], []
    for i in test:
        lengths = [cut_length(len(trajs[i]), f) for f in FRACTIONS]
        for prediction in method.predict_prefixes(trajs[i], lengths):
            out.append(np.log(np.maximum(prediction.proba, MIN_PROBABILITY)))
            truth.append(model.classes.index(labels[i]))
    return out, truth


def fit_temperature(log_proba: np.ndarray, truth: np.ndarray) -> float:
    """The ``T`` minimising the NLL of ``softmax(log_proba / T)`` at the true classes."""
    def nll(log_t: float) -> float:
        z = log_proba / math.exp(log_t)
        z = z - z.max(axis=1, keepdims=True)
        log_norm = np.log(np.exp(z).sum(axis=1))
        return float(np.mean(log_norm - z[np.arange(len(truth)), truth]))

    lo, hi = (math.log(b) for b in TEMPERATURE_BOUNDS)
    return float(math.exp(minimize_scalar(nll, bounds=(lo, hi), method="bounded").x))


def calibrate(model: MovementModel, trajectories: Sequence[np.ndarray], labels: Sequence[str],
              groups: Sequence[str] | None = None, params: dict | None = None) -> MovementModel:
    """``model`` (learned from exactly these movements) with its calibration learned from them.

    ``params`` are the ``default`` method's parameters the calibration is for (its defaults when
    None). With no usable fold the model is returned without calibration.
    """
    params = {k: v for k, v in (params or {}).items() if k != "threshold"}
    trajs = [np.asarray(x, dtype=float) for x in trajectories]
    labels = np.asarray(labels)
    folds = held_out_folds(labels, groups)
    log_proba: list[np.ndarray] = []
    truth: list[int] = []
    for test in folds:
        fold_out, fold_truth = _fold_log_proba(model, trajs, labels, test, params)
        log_proba += fold_out
        truth += fold_truth
    if not truth:
        return model
    scheme = ("leave-one-person-out" if groups is not None and len(set(groups)) >= 2
              else f"{ONE_PERSON_FOLDS}-fold")
    temperature = fit_temperature(np.array(log_proba), np.array(truth))
    calibration = {"temperature": temperature, "scheme": scheme, "folds": len(folds),
                   "predictions": len(truth), "fractions": list(FRACTIONS)}
    return dataclasses.replace(model, calibration=calibration)


def train_model(movements, rate_hz: float | None = None, n_basis: int | None = None,
                metadata: dict | None = None, params: dict | None = None) -> MovementModel:
    """Learn a model from dataset movements and its calibration from the same movements."""
    from .dataset import resample
    from .model import DEFAULT_RATE_HZ

    rate = DEFAULT_RATE_HZ if rate_hz is None else rate_hz
    model = MovementModel.from_movements(movements, rate_hz=rate, n_basis=n_basis,
                                         metadata=metadata)
    trajs = [resample(m.t, m.xyz, rate) for m in movements]
    return calibrate(model, trajs, [m.label for m in movements],
                     [m.person for m in movements], params)
