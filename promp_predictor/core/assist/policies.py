"""The robot's policies side by side, on the same movements: ``reactive`` (no prediction: it
goes when the hand has stopped), ``paper`` (the paper's system: its method, and its rule, act on
the first label above 0.8), ``first_label`` (the paper's rule on ``default``'s labels: what the
node's ``~/label`` gives), ``threshold`` (a threshold on ``default``'s probability, it and its
hold tuned by the task) and ``commitment`` (ours: ``rules.ExpectedGainRule`` on ``default``'s
probabilities and forecast, tuned). ``METHOD_OF``: whose predictions each acts on."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from promp_predictor.core.assist.robot import RobotSpec, Scene, scene_of, travel_time
from promp_predictor.core.assist.rules import LabelRule
from promp_predictor.core.assist.simulation import ReachResult, simulate_reach
from promp_predictor.core.assist.traces import Trace, events_of
from promp_predictor.core.model import MovementModel

PAPER_RULE = LabelRule()  # on labels at traces.PAPER_THRESHOLD
POLICIES = ("reactive", "paper", "first_label", "threshold", "commitment")
METHOD_OF = {"paper": "paper"}  # the others: default's


def model_scene(model: MovementModel, spec: RobotSpec) -> Scene:
    """The bench of ``model``'s targets (its mean end points), the feeder placed from where its
    classes' mean movements start (``scene_of``): what the robot node builds too."""
    start = np.mean([p.mean(np.zeros(1))[0] for p in model.absolute], axis=0)
    return scene_of(model.classes, model.end_points, start, spec)


def mean_travel(scene: Scene, spec: RobotSpec) -> float:
    """The arm's mean travel time from the feeder to a target (s): what a commitment can gain
    at most (``ExpectedGainRule.travel``)."""
    return float(np.mean([travel_time(float(np.linalg.norm(t - scene.home)), spec)
                          for t in scene.targets]))


def run_policy(traces: Sequence[Trace], rule, scene: Scene, spec: RobotSpec
               ) -> list[ReachResult]:
    """Each trace's reach with a robot acting on ``rule``'s events (None: reactive)."""
    return [simulate_reach(tr.hand, tr.rate_hz, events_of(tr, rule), scene, spec)
            for tr in traces]
