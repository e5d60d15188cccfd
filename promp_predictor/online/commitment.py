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

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.assist.rules import Commitment, Event, describe
from promp_predictor.core.methods import Prediction
from promp_predictor.core.silence import RETURN, UNKNOWN

COMMIT, RETRACT, RELEASE = "commit", "retract", "release"


class OnlineCommitment:
    """The commitment of the movement under way under ``rule`` (None: no rule, nothing is
    ever committed). ``update`` and ``end`` return the messages to publish (dicts)."""

    def __init__(self, rule) -> None:
        self.rule = rule
        self._movement: int | None = None
        self._state: Commitment | None = None
        self._start_ns = 0

    @property
    def standing(self) -> Event | None:
        return self._state.standing if self._state is not None else None

    def update(self, movement_id: int, stamp_ns: int, n_points: int, rate_hz: float,
               classes, prediction: Prediction, arrival_s: float = math.nan) -> list[dict]:
        """The messages of the prediction of ``movement_id``'s first ``n_points`` samples
        (stamped ``stamp_ns``, at the model's ``rate_hz``), with the forecast's time until
        the arrival ``arrival_s`` (s after the stamp). A new movement ends the last one."""
        if self.rule is None:
            return []
        out = []
        if movement_id != self._movement:
            out += self.end()
            self._movement, self._state = movement_id, Commitment(self.rule)
            self._start_ns = stamp_ns - round((n_points - 1) / rate_hz * NS)
        t = (stamp_ns - self._start_ns) / NS
        known = prediction.reason not in (RETURN, UNKNOWN)
        label = None if prediction.label is None else list(classes).index(prediction.label)
        for e in self._state.update(t, np.asarray(prediction.proba), known, arrival_s, label):
            out.append(self._message(e.kind, e, classes))
        return out

    def end(self) -> list[dict]:
        """The movement under way has ended: a ``release`` if a commitment stands."""
        if self._state is None:
            return []
        standing, self._state = self._state.standing, None
        if standing is None:
            return []
        return [self._message(RELEASE, standing, None)]

    def _message(self, state: str, e: Event, classes) -> dict:
        arrival = (self._start_ns + round(e.arrival * NS)) if math.isfinite(e.arrival) \
            else None
        return {"state": state, "target": None if classes is None else classes[e.target],
                "movement": self._movement, "stamp": self._start_ns + round(e.t * NS),
                "start": self._start_ns, "arrival": arrival, "probability": e.probability,
                "rule": describe(self.rule)}


def encode(message: dict) -> str:
    """A message as the JSON text ``~/commitment`` carries."""
    return json.dumps(message, sort_keys=True)


def decode(text: str) -> dict:
    """A ``~/commitment`` message back; ValueError naming what is wrong."""
    try:
        message = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"commitment message is not JSON: {exc}") from None
    missing = {"state", "target", "movement", "stamp", "start", "arrival", "probability"} \
        - set(message)
    if missing or message.get("state") not in (COMMIT, RETRACT, RELEASE):
        raise ValueError(f"commitment message lacks {sorted(missing)} or has state "
                         f"{message.get('state')!r}: {text[:200]}")
    return message
