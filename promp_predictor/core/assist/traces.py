"""What a robot sees of a movement: the predictions a node makes of it, every ``STEP_S`` s from
its start (as the node's forecast thread does: ``forecast_period``), each with its class
probabilities, whether it names a known reach, and its forecast's time until the arrival."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.assist.rules import Commitment, Event
from promp_predictor.core.dataset import Movement, resample
from promp_predictor.core.methods import make_method
from promp_predictor.core.model import MovementModel
from promp_predictor.core.params import PARAMS
from promp_predictor.core.silence import RETURN, UNKNOWN

STEP_S = 0.05  # the node's default forecast_period
PAPER_THRESHOLD = 0.8  # the labels' threshold: the paper's (and the node's default)
NOT_A_KNOWN_REACH = (RETURN, UNKNOWN)


@dataclass(frozen=True)
class Trace:
    """One movement as the robot sees it: ``hand`` (n, 3) at ``rate_hz``; per prediction its
    time ``t`` (s from the start), ``proba`` (m, K), ``known`` (a known reach: no return, no
    unknown target) and ``remaining`` (the forecast's time until the arrival, s), ``labels``
    (the index of the class the node labels, -1: "None"); ``label`` the true class and
    ``person``."""

    hand: np.ndarray
    rate_hz: float
    t: np.ndarray
    proba: np.ndarray
    known: np.ndarray
    remaining: np.ndarray
    labels: np.ndarray
    label: str
    person: str


def events_of(trace: Trace, rule) -> list[Event]:
    """The events ``rule`` causes over ``trace``'s predictions (none for no rule: reactive)."""
    if rule is None:
        return []
    commitment = Commitment(rule)
    out: list[Event] = []
    for t, p, known, r, k in zip(trace.t, trace.proba, trace.known, trace.remaining,
                                 trace.labels):
        out += commitment.update(float(t), p, bool(known), float(r), None if k < 0 else int(k))
    return out


def movement_traces(model: MovementModel, movements: Sequence[Movement],
                    params: dict | None = None, step_s: float = STEP_S,
                    method: str = "default") -> list[Trace]:
    """The trace of each of ``movements`` under ``model``'s ``method`` (``params``: its
    parameters; its threshold, deciding the labels, ``PAPER_THRESHOLD`` unless given): a
    prediction (and ``default``'s forecast: the others have no arrival) every ``step_s`` s,
    from the first sample a node predicts from to the last."""
    decider = make_method(method, model, **({"threshold": PAPER_THRESHOLD} | (params or {})))
    rate = model.rate_hz
    step = max(1, round(step_s * rate))
    out = []
    for m in movements:
        x = resample(m.t, m.xyz, rate)
        stream = decider.new_stream()
        rows_t, rows_p, rows_k, rows_r, rows_l = [], [], [], [], []
        for n in range(min(PARAMS["min_points"].default, len(x)), len(x) + 1, step):
            stream.extend(x[len(stream):n])
            prediction = stream.predict()
            arrival = stream.forecast().arrival if method == "default" else math.nan
            rows_t.append((n - 1) / rate)
            rows_p.append(prediction.proba)
            rows_k.append(prediction.reason not in NOT_A_KNOWN_REACH)
            rows_r.append(arrival if math.isfinite(arrival) else math.nan)
            rows_l.append(-1 if prediction.label is None else model.index(prediction.label))
        out.append(Trace(x, rate, np.array(rows_t), np.array(rows_p), np.array(rows_k),
                         np.array(rows_r), np.array(rows_l, dtype=int), m.label, m.person))
    return out
