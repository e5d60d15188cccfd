"""One reach with the robot in the loop: the person reaches for a target, the robot brings the
part there, and the handover happens once both have arrived.

The arm waits at the feeder with the part. It moves to the target of a commitment as soon as
it gets it (``RobotSpec.latency`` after its stamp), stops where it is on a retraction, and goes
to the target the hand stopped at once it knows (``stop_detect`` after the arrival; a reactive
robot knows nothing else). The simulation is causal: the arm at time t uses only what was
stamped before ``t - latency``. The same function scores a test set offline and what a node
published over DDS (``ros.assist``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.assist.robot import PointArm, RobotSpec, Scene
from promp_predictor.core.assist.rules import COMMIT, Event

MAX_WAIT_S = 10.0  # a handover later than this after the arrival: the arm never got there


@dataclass(frozen=True)
class ReachResult:
    """What one reach cost, times in s from the movement's start.

    ``arrival``: when the hand arrived; ``handover``: when both had (the person's task ends
    there); ``wait``: the person's wait for the part (``handover - arrival``); ``idle``: the
    time the arm stood still before the handover; ``lead``: how long before the arrival the
    commitment that stood at the arrival was made, when it was to the right target (else 0);
    ``commitments``/``wrong``: commitments made, and those wrong (to another target, or
    retracted); ``safety``: the time the hand was within the safety distance of the moving
    arm; ``target``: the target the hand stopped at (index); ``robot``: the arm's path, (n, 3)
    at the hand's samples until the handover."""

    arrival: float
    handover: float
    wait: float
    idle: float
    lead: float
    commitments: int
    wrong: int
    safety: float
    target: int
    robot: np.ndarray


def arrival_index(hand: np.ndarray, radius: float) -> int:
    """The first sample from which the hand stays within ``radius`` of where it stops."""
    far = np.flatnonzero(np.linalg.norm(hand - hand[-1], axis=1) > radius)
    return int(far[-1]) + 1 if len(far) else 0


def count_commitments(events: Sequence[Event], target: int, arrival: float
                      ) -> tuple[int, int, float]:
    """(commitments, wrong ones, lead) of ``events`` for a hand arriving at ``target`` at
    ``arrival``: a commitment is wrong when retracted or to another target; the lead is the
    correct standing commitment's time before the arrival (0 without one)."""
    events = sorted(events, key=lambda e: e.t)  # stable: a retraction before its re-commit
    made = [e for e in events if e.kind == COMMIT and e.t <= arrival]
    retracted = len([e for e in events if e.kind != COMMIT and e.t <= arrival])
    standing = made[-1] if made and len(made) > retracted else None
    wrong = retracted + (1 if standing is not None and standing.target != target else 0)
    lead = arrival - standing.t if standing is not None and standing.target == target else 0.0
    return len(made), wrong, lead


def simulate_reach(hand: np.ndarray, rate_hz: float, events: Sequence[Event], scene: Scene,
                   spec: RobotSpec, target: int | None = None) -> ReachResult:
    """The reach of ``hand`` ((n, 3) at ``rate_hz``, from the movement's start to where it
    stops) with a robot acting on ``events`` (none: the reactive robot). ``target``: the target
    the hand stopped at (default: the nearest to its last sample)."""
    hand = np.asarray(hand, float)
    dt = 1.0 / rate_hz
    k = scene.nearest(hand[-1]) if target is None else int(target)
    arrival = arrival_index(hand, spec.arrival_radius) * dt
    knows = arrival + spec.stop_detect
    pending = sorted(events, key=lambda e: e.t)
    arm = PointArm(scene.home, spec)
    goal: np.ndarray | None = None
    idle = safety = 0.0
    path = [arm.position.copy()]
    i, t, handover = 0, 0.0, math.nan
    while t <= arrival + MAX_WAIT_S:
        while i < len(pending) and pending[i].t + spec.latency <= t + 1e-9:
            e = pending[i]
            goal = scene.targets[e.target] if e.kind == COMMIT else None
            i += 1
        if t + 1e-9 >= knows:
            goal = scene.targets[k]
        h = hand[min(round(t * rate_hz), len(hand) - 1)]
        at_target = np.linalg.norm(arm.position - scene.targets[k]) <= spec.tolerance
        if t + 1e-9 >= arrival and at_target and arm.speed == 0.0:
            handover = t
            break
        before = arm.position.copy()
        arm.step(dt, goal, h)
        moved = np.linalg.norm(arm.position - before) > 0
        if not moved:
            idle += dt
        elif np.linalg.norm(h - before) < spec.safety_distance:
            safety += dt
        path.append(arm.position.copy())
        t += dt
    if math.isnan(handover):
        handover = t
    made, wrong, lead = count_commitments(events, k, arrival)
    return ReachResult(arrival, handover, handover - arrival, idle, lead, made, wrong, safety,
                       k, np.array(path))
