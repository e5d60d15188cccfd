"""Propose a rule's parameters from traces by the task: the candidate with the lowest task time
among those with at most ``max_wrong`` wrong commitments per 100 reaches (none: the fewest wrong,
then the lowest task time). Never on the person tested: ``evaluation`` hands it the training
persons' held-out traces only."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

from promp_predictor.core.assist.robot import RobotSpec, Scene
from promp_predictor.core.assist.rules import ExpectedGainRule, ThresholdRule, describe
from promp_predictor.core.assist.scores import summarise
from promp_predictor.core.assist.simulation import simulate_reach
from promp_predictor.core.assist.traces import Trace, events_of

MAX_WRONG_PER_100 = 3.0
PRICES = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)  # s a wrong commitment costs
HOLDS = (0.0, 0.1, 0.2, 0.3)  # s the criterion must hold
RETRACT_BELOW = (0.3, 0.5)
THRESHOLDS = (*(round(0.5 + 0.05 * k, 2) for k in range(10)), 0.97, 0.99)


def candidates(rule: str, travel: float) -> list:
    """The rules tried: ``expected_gain`` (price x hold x retract_below, ``travel`` the scene's)
    or ``threshold`` (threshold x hold)."""
    if rule == "expected_gain":
        return [ExpectedGainRule(p, travel, h, r)
                for p, h, r in itertools.product(PRICES, HOLDS, RETRACT_BELOW)]
    if rule == "threshold":
        return [ThresholdRule(t, h) for t, h in itertools.product(THRESHOLDS, HOLDS)]
    raise ValueError(f"no tuning for rule {rule!r}; choose expected_gain or threshold")


def _key(summary: dict, max_wrong: float) -> tuple:
    ok = summary["wrong_per_100"] <= max_wrong + 1e-9
    return (not ok, 0.0 if ok else summary["wrong_per_100"], summary["task_s"],
            summary["wrong_per_100"])


def tune(traces: Sequence[Trace], scene: Scene, spec: RobotSpec, rule: str = "expected_gain",
         travel: float = 0.4, max_wrong: float = MAX_WRONG_PER_100) -> tuple[object, list[dict]]:
    """The best candidate rule on ``traces`` (module docstring) and every candidate's scores
    (its parameters and ``summarise``'s figures), best first. A reach's simulation is shared
    by the candidates that cause the same events on it."""
    if not traces:
        raise ValueError("tuning a rule needs at least one trace")
    cache: dict[tuple, object] = {}
    table = []
    for cand in candidates(rule, travel):
        results = []
        for i, tr in enumerate(traces):
            events = events_of(tr, cand)
            key = (i, tuple((e.kind, round(e.t, 9), e.target) for e in events))
            if key not in cache:
                cache[key] = simulate_reach(tr.hand, tr.rate_hz, events, scene, spec)
            results.append(cache[key])
        table.append((cand, summarise(results)))
    table.sort(key=lambda row: _key(row[1], max_wrong))
    return table[0][0], [describe(c) | s for c, s in table]


def ranked(rows: Sequence[dict], max_wrong: float = MAX_WRONG_PER_100) -> list[dict]:
    """Candidates' rows (their parameters and ``summarise``'s figures), best first."""
    return sorted(rows, key=lambda row: _key(row, max_wrong))
