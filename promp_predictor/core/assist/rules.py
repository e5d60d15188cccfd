"""When a robot commits to a prediction: the rules and the commitment they keep.

A rule sees each prediction of a movement in turn (its time from the movement's start, the class
probabilities, whether the method named a known reach, the forecast's time until the hand
arrives) and keeps at most one commitment standing. It never drops one silently: a commitment
ends in a retraction (an ``Event`` of its own), which the scores count as a wrong commitment.

- ``LabelRule`` (the paper's, today's ``~/label`` at its threshold 0.8): commit to the first
  label the node publishes; a different label retracts and commits anew.
- ``ThresholdRule``: commit to the first class whose probability reaches ``threshold`` (for
  ``hold`` s); a different class reaching it retracts and commits anew.
- ``ExpectedGainRule`` (ours): commit to the likeliest class ``c`` when acting now is worth
  more than it risks, ``p_c * min(r, travel) >= (1 - p_c) * price``: ``r`` the forecast time
  until the hand arrives, ``travel`` the robot's travel time to a target (the seconds it can
  gain at most), ``price`` the seconds a wrong commitment costs. The criterion must hold for
  ``hold`` s in a row for the same class. A standing commitment is retracted when its class's
  probability falls below ``retract_below``, or when no known reach is under way any more.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Protocol

import numpy as np

COMMIT, RETRACT = "commit", "retract"


@dataclass(frozen=True)
class Event:
    """A commitment (``kind`` COMMIT) or its retraction (RETRACT), at ``t`` s from the movement's
    start, to class index ``target``, with the ``probability`` behind it and the predicted
    time of ``arrival`` (s from the start; NaN: none)."""

    kind: str
    t: float
    target: int
    probability: float
    arrival: float = math.nan


class Rule(Protocol):
    name: str

    def wants(self, proba: np.ndarray, remaining: float, label: int | None) -> int | None:
        """The class to commit to now (before ``hold``), or None; ``label``: the class the
        node labels (None: "None")."""
        ...

    def keeps(self, target: int, proba: np.ndarray, label: int | None) -> bool:
        """Whether a standing commitment to ``target`` still stands."""
        ...


def _check(name: str, value: float, low: float, high: float) -> float:
    if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value)
                                       and low <= value <= high):
        raise ValueError(f"commitment: {name} must be in [{low}, {high}], got {value!r}")
    return float(value)


@dataclass(frozen=True)
class LabelRule:
    """The paper's: act on the first label (the node's threshold decides it)."""

    hold: float = 0.0
    name: str = "label"

    def __post_init__(self) -> None:
        _check("hold", self.hold, 0.0, 10.0)

    def wants(self, proba: np.ndarray, remaining: float, label: int | None) -> int | None:
        return label

    def keeps(self, target: int, proba: np.ndarray, label: int | None) -> bool:
        return label is None or label == target


@dataclass(frozen=True)
class ThresholdRule:
    """The first class whose probability reaches ``threshold`` (the paper's rule on the
    probabilities instead of the labels)."""

    threshold: float = 0.8
    hold: float = 0.0
    name: str = "threshold"

    def __post_init__(self) -> None:
        _check("threshold", self.threshold, 0.0, 1.0)
        _check("hold", self.hold, 0.0, 10.0)

    def wants(self, proba: np.ndarray, remaining: float, label: int | None) -> int | None:
        k = int(np.argmax(proba))
        return k if proba[k] >= self.threshold else None

    def keeps(self, target: int, proba: np.ndarray, label: int | None) -> bool:
        k = int(np.argmax(proba))
        return not (k != target and proba[k] >= self.threshold)


@dataclass(frozen=True)
class ExpectedGainRule:
    """Ours: commit when ``p * min(remaining, travel) >= (1 - p) * price`` (module docstring)."""

    price: float = 4.0
    travel: float = 0.4
    hold: float = 0.0
    retract_below: float = 0.3
    name: str = "expected_gain"

    def __post_init__(self) -> None:
        _check("price", self.price, 0.0, 100.0)
        _check("travel", self.travel, 0.0, 10.0)
        _check("hold", self.hold, 0.0, 10.0)
        _check("retract_below", self.retract_below, 0.0, 1.0)

    def needed(self, remaining: float) -> float:
        """The probability a commitment needs with ``remaining`` s until the arrival (NaN:
        unknown, the whole ``travel`` to gain)."""
        gain = min(max(remaining, 0.0), self.travel) if math.isfinite(remaining) else \
            self.travel
        if gain <= 0:
            return math.inf
        return self.price / (self.price + gain)

    def wants(self, proba: np.ndarray, remaining: float, label: int | None) -> int | None:
        k = int(np.argmax(proba))  # never below retract_below: it would retract at once
        return k if proba[k] >= max(self.needed(remaining), self.retract_below) else None

    def keeps(self, target: int, proba: np.ndarray, label: int | None) -> bool:
        return proba[target] >= self.retract_below


RULES = {"label": LabelRule, "threshold": ThresholdRule, "expected_gain": ExpectedGainRule}


def rule_from(values: dict) -> LabelRule | ThresholdRule | ExpectedGainRule:
    """A rule from a mapping ``{"rule": name, param: value, ...}`` (a parameter file's or the
    tuning's); an unknown rule or parameter is an error naming it."""
    values = dict(values)
    name = values.pop("rule", "expected_gain")
    if name not in RULES:
        raise ValueError(f"commitment: unknown rule {name!r}; choose from {', '.join(RULES)}")
    cls = RULES[name]
    known = {f.name for f in fields(cls)} - {"name"}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"commitment: rule {name} has no parameter(s) {', '.join(unknown)}; "
                         f"it takes {', '.join(sorted(known))}")
    return cls(**values)


class Commitment:
    """The commitment of one movement under ``rule``: ``update`` with each prediction in turn
    returns the events it causes (a retraction, a commitment, or both)."""

    def __init__(self, rule) -> None:
        self.rule = rule
        self.standing: Event | None = None
        self._candidate: tuple[int, float] | None = None  # class, since when

    def update(self, t: float, proba: np.ndarray, known_reach: bool = True,
               remaining: float = math.nan, label: int | None = None) -> list[Event]:
        """Events at ``t`` s (from the movement's start) for a prediction with probabilities
        ``proba``; ``known_reach`` False (the method names no known reach: a return, an
        unknown target) retracts and commits nothing; ``remaining``: the forecast's time until
        the arrival (s; NaN: unknown); ``label``: the class the node labels (None: none)."""
        proba = np.asarray(proba, float)
        events: list[Event] = []
        arrival = t + remaining if math.isfinite(remaining) else math.nan
        s = self.standing
        if s is not None and not (known_reach and self.rule.keeps(s.target, proba, label)):
            events.append(Event(RETRACT, t, s.target, float(proba[s.target]), arrival))
            self.standing = s = None
        if s is not None or not known_reach:
            self._candidate = None
            return events
        k = self.rule.wants(proba, remaining, label)
        if k is None:
            self._candidate = None
            return events
        if self._candidate is None or self._candidate[0] != k:
            self._candidate = (k, t)
        if t - self._candidate[1] + 1e-9 >= self.rule.hold:
            self.standing = Event(COMMIT, t, k, float(proba[k]), arrival)
            events.append(self.standing)
            self._candidate = None
        return events


def describe(rule) -> dict:
    """The rule's parameters (as ``rule_from`` reads them back)."""
    return {k: v for k, v in asdict(rule).items() if k != "name"} | {"rule": rule.name}
