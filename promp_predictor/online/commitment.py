"""The commitment of the online path: ``core.assist.rules.Commitment`` per movement, fed each
forecast prediction of the movement under way, as messages a robot reads.

The node decides on its forecast thread (each prediction there has the forecast's arrival) and
publishes each message on ``~/commitment`` (latched); ``stream --assist`` runs the same object
over a recording without DDS. A message is a JSON object (docs/assist.md):

- ``state``: ``commit`` (a commitment now stands), ``retract`` (the standing one is withdrawn:
  the evidence turned against it) or ``release`` (the movement ended: nothing stands);
- ``target`` (class name; None in ``release``), ``movement`` (the segmenter's movement id),
  ``stamp`` (ns, the prediction's pose stamp), ``start`` (ns, the movement's first sample),
  ``arrival`` (ns, the predicted arrival; None: unknown), ``probability``, ``rule`` (the rule's
  parameters).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import fields

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.assist.rules import RULES, Commitment, Event, describe, rule_from
from promp_predictor.core.methods import Prediction
from promp_predictor.core.silence import RETURN, UNKNOWN

COMMIT, RETRACT, RELEASE = "commit", "retract", "release"
NO_RULE = "none"  # commitment_rule: no commitment


class OnlineCommitment:
    """The commitment of the movement under way under ``rule`` (None: no rule, nothing is
    ever committed). ``update`` (``label``: from a label alone) and ``end`` return the
    messages to publish (dicts). ``rule`` may be replaced at any time: it applies from the
    next movement on (the messages name the rule of their movement)."""

    def __init__(self, rule) -> None:
        self.rule = rule
        self._movement: int | None = None
        self._state: Commitment | None = None
        self._start_ns = 0
        self._ended: int | None = None  # the newest movement ended: late predictions of it go

    @property
    def standing(self) -> Event | None:
        return self._state.standing if self._state is not None else None

    @property
    def active(self) -> bool:
        """Whether predictions matter: a rule for the next movement, or a movement under one."""
        return self.rule is not None or self._state is not None

    def update(self, movement_id: int, stamp_ns: int, n_points: int, rate_hz: float,
               classes, prediction: Prediction, arrival_s: float = math.nan) -> list[dict]:
        """The messages of the prediction of ``movement_id``'s first ``n_points`` samples
        (stamped ``stamp_ns``, at the model's ``rate_hz``), with the forecast's time until
        the arrival ``arrival_s`` (s after the stamp). A new movement ends the last one."""
        label = None if prediction.label is None else list(classes).index(prediction.label)
        return self._feed(movement_id, stamp_ns, stamp_ns - round((n_points - 1) / rate_hz * NS),
                          classes, np.asarray(prediction.proba, float),
                          prediction.reason not in (RETURN, UNKNOWN), arrival_s, label)

    def label(self, movement_id: int, stamp_ns: int, start_ns: int, classes: Sequence[str],
              label: str | None, known: bool = True) -> list[dict]:
        """The messages of a label the node published (a class of ``classes``; None or
        another name: none) for the pose stamped ``stamp_ns`` of ``movement_id``, which
        started at ``start_ns``; ``known`` False: the node said the movement is no known
        reach (a return, an unknown target). For ``LabelRule`` (the paper's), which reads the
        label alone: the probabilities are the label's (1 for it, 0 for the others)."""
        index = list(classes).index(label) if label in classes else None
        proba = np.zeros(len(classes))
        if index is not None:
            proba[index] = 1.0
        return self._feed(movement_id, stamp_ns, start_ns, classes, proba, known, math.nan,
                          index)

    def _feed(self, movement_id: int, stamp_ns: int, start_ns: int, classes, proba: np.ndarray,
              known: bool, arrival_s: float, label: int | None) -> list[dict]:
        if self._ended is not None and movement_id <= self._ended:
            return []  # a prediction of a movement that has ended (ids increase), come late
        out = []
        if movement_id != self._movement:
            if self._movement is not None:
                out += self.end(self._movement)
            self._movement, self._start_ns = movement_id, start_ns
            self._state = None if self.rule is None else Commitment(self.rule)
        if self._state is None:
            return out
        t = (stamp_ns - self._start_ns) / NS
        for e in self._state.update(t, proba, known, arrival_s, label):
            out.append(self._message(e.kind, e, classes, self._state.rule, self._movement))
        return out

    def end(self, movement_id: int | None = None) -> list[dict]:
        """The movement under way has ended: a ``release`` if a commitment stands. The next
        prediction starts a movement afresh, even of the same id (a model swapped in);
        ``movement_id``: the movement that ended (ids increase), whose later predictions are
        then left out; a newer movement under way goes on."""
        if movement_id is not None:  # the newest ended: a late end of an older one is no news
            self._ended = movement_id if self._ended is None else max(self._ended, movement_id)
            if self._movement is not None and self._movement > movement_id:
                return []
        state, movement = self._state, self._movement
        self._state, self._movement = None, None
        if state is None or state.standing is None:
            return []
        return [self._message(RELEASE, state.standing, None, state.rule, movement)]

    def _message(self, state: str, e: Event, classes, rule, movement: int | None) -> dict:
        arrival = (self._start_ns + round(e.arrival * NS)) if math.isfinite(e.arrival) \
            else None
        return {"state": state, "target": None if classes is None else classes[e.target],
                "movement": movement, "stamp": self._start_ns + round(e.t * NS),
                "start": self._start_ns, "arrival": arrival, "probability": e.probability,
                "rule": describe(rule)}


def encode(message: dict) -> str:
    """A message as the JSON text ``~/commitment`` carries."""
    return json.dumps(message, sort_keys=True)


_FIELDS = {"state": str, "target": (str, type(None)), "movement": (int, type(None)),
           "stamp": int, "start": int, "arrival": (int, type(None)),
           "probability": (int, float, type(None))}


def decode(text: str) -> dict:
    """A ``~/commitment`` message back; ValueError naming what is wrong (not JSON, not an
    object, a field missing or of the wrong type, an unknown state)."""
    try:
        message = json.loads(text)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"commitment message is not JSON: {exc}") from None
    if not isinstance(message, dict):
        raise ValueError(f"commitment message is no JSON object: {str(text)[:200]}")
    missing = set(_FIELDS) - set(message)
    if missing or message.get("state") not in (COMMIT, RETRACT, RELEASE):
        raise ValueError(f"commitment message lacks {sorted(missing)} or has state "
                         f"{message.get('state')!r}: {text[:200]}")
    wrong = sorted(k for k, kind in _FIELDS.items()
                   if not isinstance(message[k], kind) or isinstance(message[k], bool))
    if wrong or (message["state"] != RELEASE and message["target"] is None):
        raise ValueError(f"commitment message has a bad {', '.join(wrong) or 'target'}: "
                         f"{text[:200]}")
    return message


def commitment_rule(params: dict):
    """The node's commitment rule from its ``commitment_*`` parameters (None: ``none``)."""
    name = params.get("commitment_rule", "expected_gain")
    if name == NO_RULE:
        return None
    keys = [f.name for f in fields(RULES[name]) if f.name != "name"] if name in RULES else []
    return rule_from({"rule": name} | {k: params[f"commitment_{k}"] for k in keys
                                       if f"commitment_{k}" in params})
