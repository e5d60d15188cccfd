"""A model adapted to one person from that person's own labelled movements.

The base model's ProMPs, duration priors and end points describe the training persons; a new
person has a style of their own (speed profile, duration per target, where exactly the hand
stops). ``Adapter`` folds in that person's movements one at a time and gives the adapted model:

- each class's ProMP weight distribution (both frames) is the posterior of a conjugate
  normal-inverse-Wishart update of the base ProMP with the person's weights: the mean moves
  to the person's, ``mu = (k mu_0 + n w_bar) / (k + n)``, and the covariance
  ``(v S_0 + S + k n / (k + n) (w_bar - mu_0)(w_bar - mu_0)^T) / (v + n)`` keeps the base
  one's weight ``v`` (a few movements cannot estimate a covariance of 3 x basis weights);
  ``k`` and ``v`` of ``AdaptationPrior``;
- each class's duration prior is the person's: the log durations' posterior mean (the base
  class's mean weighted as ``k`` movements) and a spread from the pooled
  within-person scatter, ``duration_spread`` times wider (``model.duration_prior``);
- each class's end point moves to the person's in the same way as the mean weights;
- the person's last ``max_paths`` movements of each class join the path records
  (``paths.py``): the path term compares with the nearest demonstration of a class.

The calibration (temperature, goal, path and near terms) is the base model's, learned on held-out
*persons*: the adapted model is scored with it, and ``evaluate --adapt-per-class`` reports the ECE
it then has. Memory is bounded whatever the number of movements: per class and frame a count, a
weight sum and a scatter matrix, the durations' sums, and at most ``max_paths`` path
records. The base model is never changed (models are frozen; the adapted one is a new model).

``labelled`` decides, as the node does, which label a finished movement gets: the given one
(a targets file), else the model's own prediction at the end when it is at least
``min_probability``; either way a label the model itself finds implausible at the end (below
``MIN_LABEL_PROBABILITY``) is refused: a wrong label must not teach a class another's shape.

The constants (``AdaptationPrior``) are fixed a priori and checked on synthetic persons
(``synth``), never chosen on ``icub_heights``; ``docs/adaptation_ceiling.py`` measures how far other
values would go there (docs/adaptation.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from promp_predictor.core.model import MovementModel, onset_shifted
from promp_predictor.core.paths import PathIndex, record
from promp_predictor.core.promp import ProMP, fit_weights

MIN_LOG_DURATION_STD = 0.05
MIN_PROBABILITY = 0.95  # a self-label needs the model this sure at the movement's end
MIN_LABEL_PROBABILITY = 0.05  # a given label the model finds less likely at the end is refused


@dataclasses.dataclass(frozen=True)
class AdaptationPrior:
    """How much the base model weighs against the person's movements."""

    k: float = 1.0  # the base mean (weights, end point, log duration) counts as k movements
    v: float = 10.0  # the base covariance counts as v movements
    # the adapted duration prior's width over the person's scatter (not the method parameter
    # duration_spread, which widens the base model's prior)
    duration_spread: float = 3.0
    max_paths: int = 10  # the person's last path records kept per class

    def __post_init__(self) -> None:
        positive = (self.k, self.v, self.duration_spread)
        if not all(math.isfinite(x) and x > 0 for x in positive) or not (
                isinstance(self.max_paths, int) and self.max_paths >= 0):
            raise ValueError("k, v and duration_spread must be finite and > 0 and max_paths an "
                             f"int >= 0: {self}")


DEFAULT_PRIOR = AdaptationPrior()


class _Moments:
    """Weighted count, sum and sum of outer products of weight vectors (bounded memory)."""

    def __init__(self, dim: int) -> None:
        self.n = 0.0
        self.s1 = np.zeros(dim)
        self.s2 = np.zeros((dim, dim))

    def add(self, weights: np.ndarray, each: float) -> None:
        for w in weights:
            self.n += each
            self.s1 += each * w
            self.s2 += each * np.outer(w, w)

    def posterior(self, base: ProMP, prior: AdaptationPrior) -> ProMP:
        if self.n == 0.0:
            return base
        k, v, n = prior.k, prior.v, self.n
        mean = self.s1 / n
        scatter = self.s2 - n * np.outer(mean, mean)
        shift = mean - base.mu_w
        mu = (k * base.mu_w + n * mean) / (k + n)
        cov = (v * base.cov_w + scatter + (k * n / (k + n)) * np.outer(shift, shift)) / (v + n)
        cov = 0.5 * (cov + cov.T) + 1e-10 * np.eye(len(mu))
        return ProMP(mu, cov, base.noise_var)


@dataclasses.dataclass
class _ClassState:
    relative: _Moments
    absolute: _Moments
    log_durations: list[float]  # sum and sum of squares, see below
    end_sum: np.ndarray
    paths: deque


class Adapter:
    """Adapts ``base`` to ``person``, one labelled movement at a time (``add``); ``model()`` is
    the adapted model (the base model itself before any movement)."""

    def __init__(self, base: MovementModel, person: str = "",
                 prior: AdaptationPrior = DEFAULT_PRIOR) -> None:
        self.base, self.person, self.prior = base, str(person), prior
        dim = len(base.relative[0].mu_w)
        self._state = [
            _ClassState(_Moments(dim), _Moments(dim), [0.0, 0.0, 0.0], np.zeros(3),
                        deque(maxlen=prior.max_paths))
            for _ in base.classes]
        self.refused = 0

    @property
    def movements(self) -> int:
        return int(sum(s.log_durations[0] for s in self._state))

    def counts(self) -> dict[str, int]:
        return {c: int(s.log_durations[0]) for c, s in zip(self.base.classes, self._state)}

    def add(self, x: np.ndarray, label: str) -> None:
        """Fold in one whole movement ``x`` (n, 3), sampled at the model's rate, of class
        ``label``. ValueError for an unknown class or a movement too short."""
        if label not in self.base.classes:
            raise ValueError(f"class {label!r} is not in the model "
                             f"({', '.join(self.base.classes)})")
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3 or len(x) < 3 or not np.all(np.isfinite(x)):
            raise ValueError(f"a movement must be (n >= 3, 3) finite positions, got {x.shape}")
        state = self._state[self.base.index(label)]
        b, rate = self.base.n_basis, self.base.rate_hz
        shifted = [s - s[0] for s in onset_shifted(x, rate)]
        state.relative.add([fit_weights(s, b)[0] for s in shifted], 1.0 / len(shifted))
        state.absolute.add([fit_weights(x, b)[0]], 1.0)
        log_t = float(np.log((len(x) - 1) / rate))
        state.log_durations[0] += 1.0
        state.log_durations[1] += log_t
        state.log_durations[2] += log_t * log_t
        state.end_sum += x[-1]
        state.paths.append(record(x, rate))

    def model(self) -> MovementModel:
        """The adapted model (a new one; ``base`` is not changed)."""
        if self.movements == 0:
            return self.base
        base, k = self.base, self.prior.k
        relative = tuple(s.relative.posterior(p, self.prior)
                         for s, p in zip(self._state, base.relative))
        absolute = tuple(s.absolute.posterior(p, self.prior)
                         for s, p in zip(self._state, base.absolute))
        ends = np.array([(k * e + s.end_sum) / (k + s.log_durations[0])
                         for s, e in zip(self._state, base.end_points)])
        adapted = {"person": self.person, "movements": self.movements,
                   "per_class": self.counts(), "refused": self.refused}
        if self.prior != DEFAULT_PRIOR:  # the defaults' files stay as they were
            adapted["prior"] = dataclasses.asdict(self.prior)
        metadata = dict(base.metadata) | {"adapted": adapted}
        return dataclasses.replace(
            base, relative=relative, absolute=absolute, end_points=ends, metadata=metadata,
            duration_prior=self._duration_prior(), paths=self._paths())

    def _duration_prior(self) -> np.ndarray:
        """(C, 2) log-duration mean and std: the person's where seen, else the base class's."""
        states = self._state
        n = np.array([s.log_durations[0] for s in states])
        sums = np.array([s.log_durations[1] for s in states])
        squares = np.array([s.log_durations[2] for s in states])
        base_mean = np.array([np.log(d).mean() for d in self.base.durations])
        base_std = np.array([np.log(d).std() for d in self.base.durations])
        k = self.prior.k
        mean = (k * base_mean + sums) / (k + n)
        # the person's scatter, pooled over classes (a class with one movement has none), with
        # the base spread as one more movement's worth
        within = squares - np.divide(sums**2, n, out=np.zeros_like(sums), where=n > 0)
        pooled = (within.sum() + k * np.mean(base_std**2)) / (max(n.sum() - len(n), 0) + k)
        std = np.sqrt(pooled + base_std**2 / (k + n))  # + the uncertainty of the mean
        std = np.maximum(std, MIN_LOG_DURATION_STD) * self.prior.duration_spread
        flat = max(self.base.calibration.get("method_params", {}).get("duration_spread", 20.0),
                   1.0)
        base_prior = np.maximum(base_std, 0.1) * flat
        return np.column_stack([mean, np.where(n > 0, std, base_prior)])

    def _paths(self) -> PathIndex | None:
        """The base path records and the person's last ones of each class."""
        base = self.base.paths
        records = [(c, rec) for c, s in enumerate(self._state) for rec in s.paths]
        if base is None or not records:
            return base
        size = max(base.positions.shape[1], *(len(s) for _, (_, s) in records))
        positions = np.zeros((len(records), size, 3), dtype=np.float32)
        log_speeds = np.zeros((len(records), size), dtype=np.float32)
        for j, (_, (p, s)) in enumerate(records):
            positions[j, : len(s)], positions[j, len(s):] = p, p[-1]
            log_speeds[j, : len(s)], log_speeds[j, len(s):] = s, s[-1]
        pad = size - base.positions.shape[1]
        base_pos = np.concatenate([base.positions, np.repeat(base.positions[:, -1:], pad, 1)], 1)
        base_speeds = np.concatenate([base.log_speeds,
                                      np.repeat(base.log_speeds[:, -1:], pad, 1)], 1)
        return PathIndex(np.concatenate([base_pos, positions]),
                         np.concatenate([base_speeds, log_speeds]),
                         np.concatenate([base.reach, [len(s) - 1 for _, (_, s) in records]]),
                         np.concatenate([base.labels, [c for c, _ in records]]).astype(int),
                         base.n_classes)


def labelled(proba: np.ndarray, classes: Sequence[str], given: str | None,
             min_probability: float = MIN_PROBABILITY) -> tuple[str | None, str]:
    """The label a finished movement adapts with, and why (``"given"``, ``"self"``, or the reason
    it has none): ``given`` (e.g. from a targets file) unless the model's probability of it at
    the movement's end (``proba``, in ``classes`` order) is below ``MIN_LABEL_PROBABILITY``; with
    no given label, the most probable class if it is at least ``min_probability``."""
    if given is not None:
        if given not in classes:
            return None, "unknown class"
        if proba[list(classes).index(given)] < MIN_LABEL_PROBABILITY:
            return None, "implausible label"
        return given, "given"
    top = int(np.argmax(proba))
    if proba[top] < min_probability:
        return None, "unsure"
    return classes[top], "self"
