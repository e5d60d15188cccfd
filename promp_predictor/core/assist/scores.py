"""The robot's scores of a policy over many reaches, and the policies compared.

Per policy, over its reaches: the task time (the sum of the handovers' times: the person's time
to the part, reaches laid end to end), the robot's idle time (standing still before the
handover), the person's wait, the lead time (median over every reach, 0 where no correct
commitment stood at the arrival; and over the reaches that had one), wrong commitments per 100
reaches, and the time the hand spent within the safety distance of the moving arm. Against the
reactive robot: the task and idle time's change (negative: less).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from promp_predictor.core.assist.simulation import ReachResult

REACTIVE = "reactive"


def summarise(results: Sequence[ReachResult]) -> dict:
    """The scores of one policy's reaches (module docstring); NaN-free, JSON-ready."""
    n = len(results)
    if n == 0:
        return {"reaches": 0}
    lead = np.array([r.lead for r in results])
    led = lead[lead > 0]
    return {
        "reaches": n,
        "task_s": float(sum(r.handover for r in results)),
        "idle_s": float(sum(r.idle for r in results)),
        "wait_s": float(sum(r.wait for r in results)),
        "safety_s": float(sum(r.safety for r in results)),
        "lead_median_s": float(np.median(lead)),
        "lead_median_committed_s": float(np.median(led)) if len(led) else 0.0,
        "committed_share": float(len(led) / n),
        "commitments_per_100": float(100.0 * sum(r.commitments for r in results) / n),
        "wrong_per_100": float(100.0 * sum(r.wrong for r in results) / n),
    }


def compared(summaries: dict[str, dict]) -> dict[str, dict]:
    """``summaries`` with each policy's task and idle time against the reactive robot's
    (``task_change``, ``idle_change``: shares, negative is less) and its safety time's
    difference (s)."""
    base = summaries.get(REACTIVE)
    out = {}
    for name, s in summaries.items():
        s = dict(s)
        if base and base.get("reaches") and s.get("reaches"):
            s["task_change"] = s["task_s"] / base["task_s"] - 1.0 if base["task_s"] else 0.0
            s["idle_change"] = s["idle_s"] / base["idle_s"] - 1.0 if base["idle_s"] else 0.0
            s["safety_change_s"] = s["safety_s"] - base["safety_s"]
        out[name] = s
    return out
