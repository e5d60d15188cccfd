"""``default``'s class posterior from its filters, with the goal term and the calibration.

The filters give ``log p(c, f, T_k, x)`` (F, C, K). Summing over frames and durations gives the
shape evidence of each class. Near the end of a movement the absolute hand position says more:
the *goal term* adds ``-w ẑ^γ d_c² / (2 σ²)``, where ``d_c`` is the distance of the newest
position to class ``c``'s mean end point, ``σ`` the end points' spread and ``ẑ`` the posterior
mean phase (how far the movement has come), so that it counts near the goal and not early. Its
weight ``w``, power ``γ`` and scale of ``σ`` are chosen at training time on held-out folds of the
training data (``calibration.py``), with ``w = 0`` (shape only) among the choices.

With the ``progress`` gate ``ẑ`` is instead the spatial progress ``r / (r + min_c d_c)``, ``r``
the distance travelled from the start in a straight line: how far the hand is on its way to the
nearest end point, whatever its speed (the posterior phase is wrong by the ratio of two persons'
speeds). Calibration uses it with one training person, where the folds cannot choose a goal term
(``calibration.ONE_PERSON_GOAL``). Last the calibration temperature ``T``:
``p ∝ exp(log p(c | x) / T)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GoalTerm:
    """Weight ``w`` (0: off), power ``γ``, length scale ``σ`` (m) and gate (``GATES``: what
    ``ẑ`` is) of the goal term."""

    weight: float = 0.0
    power: float = 4.0
    scale_m: float = 0.01
    gate: str = "phase"

    def __post_init__(self) -> None:
        if self.gate not in GATES:
            raise ValueError(f"goal gate must be one of {GATES}, got {self.gate!r}")

    def to_dict(self) -> dict:
        return {"goal_weight": self.weight, "goal_power": self.power,
                "goal_scale_m": self.scale_m, "goal_gate": self.gate}

    @classmethod
    def from_dict(cls, calibration: dict) -> GoalTerm:
        if "goal_weight" not in calibration:
            return cls()
        return cls(float(calibration["goal_weight"]), float(calibration["goal_power"]),
                   float(calibration["goal_scale_m"]), str(calibration.get("goal_gate", "phase")))


GATES = ("phase", "progress")


def class_log_posterior(joint: np.ndarray, phases: np.ndarray, distances: np.ndarray,
                        travelled: float, goal: GoalTerm) -> np.ndarray:
    """Unnormalised log p(c | x) (C,) from ``joint`` (F, C, K), the phase of the newest sample
    under each duration (K,), its distance to each class's end point (C,) and to the start."""
    top = joint.max(axis=(0, 2))  # (C,): per class, so that no class underflows to log 0
    weights = np.exp(joint - top[None, :, None])  # (F, C, K)
    log_post = np.log(weights.sum(axis=(0, 2))) + top
    if goal.weight > 0.0:
        if goal.gate == "progress":
            z_hat = travelled / (travelled + float(distances.min()) + 1e-12)
        else:  # the posterior mean phase: p(c, f, k) ∝ weights[f, c, k] exp(top[c])
            scale = np.exp(top - top.max())
            mass = (weights * scale[None, :, None]).sum(axis=(0, 1))  # (K,)
            z_hat = float(mass @ phases / mass.sum())
        reach = goal.weight * z_hat**goal.power
        log_post = log_post - reach * 0.5 * (distances / goal.scale_m) ** 2
    return log_post


def calibrated_proba(log_post: np.ndarray, temperature: float) -> np.ndarray:
    """``softmax(log_post / T)``."""
    z = log_post / temperature
    proba = np.exp(z - z.max())
    return proba / proba.sum()
