"""``default``'s class posterior from its filters, with the goal term and the calibration.

The filters give ``log p(c, f, T_k, x)`` (F, C, K). Summing over frames and durations gives the
shape evidence of each class. Near the end of a movement the absolute hand position says more:
the *goal term* adds ``-w ẑ^γ d_c² / (2 σ²)``, where ``d_c`` is the distance of the newest
position to class ``c``'s mean end point, ``σ`` the end points' spread and ``ẑ`` the posterior
mean phase (how far the movement has come), so that it counts near the goal and not early. Its
weight ``w``, power ``γ`` and scale of ``σ`` are chosen at training time on held-out folds of the
training data (``calibration.py``), with ``w = 0`` (shape only) among the choices.

While the hand is on its way, the *path term* (``PathTerm``) adds the time-free evidence of
``paths.py``, its weight chosen with the goal term's.

With the ``rest`` gate ``ẑ^γ`` is instead ``g^γ (a min(1, r / 2 cm)²)^2``: ``g`` the spatial
progress ``r / (r + min_c d_c)``, ``r`` the distance travelled from the start in a straight line
(how far the hand is on its way to the nearest end point, whatever its speed: the posterior phase
is wrong by the ratio of two persons' speeds), and ``a`` the arrival ``1 - v / v_peak`` (the hand
comes to rest). Both must hold: a hand that passes near one end point on its way to another is
fast there, and one that slows down on its way (a via point) is far from every end point.
There ``d_c`` is also the nearer of the hand's distance and its rest point's
(``paths.PathRecorder.rest_point``: where a slowing hand will stop), so that a hand slowing down
near one end point on its way to another fits both. Calibration uses it with one training
person, where the folds cannot choose a goal term (``calibration.ONE_PERSON_GOAL``).

The *near term* (``NearTerm``) adds ``-u g^κ d_c² / (2 σ_n²)``: the nearest-end-point evidence
of the ``euclidean`` baseline, gated only by the spatial progress ``g``, so that it can count
half-way, while the hand is still fast. Whether it helps depends on where the objects are (it
does when they lie in different directions from the start, it misleads when one lies on the way
to another), not on the person, so held-out folds can show it even with one person: ``u`` and
``κ`` are chosen on them (``calibration.NEAR_CHOICES``, "off" first). Last the calibration
temperature ``T``: ``p ∝ exp(log p(c | x) / T)``, which may change with the spatial progress
(``temperature_at``).

These functions take many readouts at once (``calibration.py``); a stream's one readout per pose
goes through the compiled loops of ``decision.py``, which give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class Readout(NamedTuple):
    """What ``default``'s class posterior is made from, read out of a stream
    (``DefaultStream.readout``)."""

    joint: np.ndarray  # log p(c, f, T_k, x | x_0) (F, C, K)
    phases: np.ndarray  # the newest sample's phase under each duration (K,)
    distances: np.ndarray  # its distance to each class's mean end point (C,), m
    travelled: float  # its distance to the start, m
    path_distances: np.ndarray  # the classes' path distances (C,), ``paths.py``
    arrival: float  # 1 - speed / peak speed so far (``paths.PathRecorder.arrival``)
    rest_distances: np.ndarray  # of where the hand will rest to each end point (C,), m; the
    # hand's own ``distances`` when the readout skips the rest point


@dataclass(frozen=True)
class GoalTerm:
    """Weight ``w`` (0: off), power ``γ``, length scale ``σ`` (m) and gate (``GATES``: what
    ``ẑ`` is) of the goal term."""

    weight: float = 0.0
    power: float = 4.0
    scale_m: float = 0.01
    gate: str = "phase"

    def __post_init__(self) -> None:
        check_gate(self.gate)

    def reads(self, gate: str) -> bool:
        """Whether the term is on and gated by ``gate`` (what a readout must then hold)."""
        return self.weight > 0.0 and self.gate == gate

    def to_dict(self) -> dict:
        return {"goal_weight": self.weight, "goal_power": self.power,
                "goal_scale_m": self.scale_m, "goal_gate": self.gate}

    @classmethod
    def from_dict(cls, calibration: dict) -> GoalTerm:
        if "goal_weight" not in calibration:
            return cls()
        return cls(float(calibration["goal_weight"]), float(calibration["goal_power"]),
                   float(calibration["goal_scale_m"]), str(calibration.get("goal_gate", "phase")))


GATES = ("phase", "rest")


def check_gate(gate: str) -> None:
    """ValueError unless ``gate`` is one of ``GATES``; ``progress``, the one-person gate before
    the rest point, is named as such (its weight and power meant another formula)."""
    if gate == "progress":
        raise ValueError("goal gate 'progress' is the one-person gate of an earlier version; "
                         "retrain the model (promp-predictor train)")
    if gate not in GATES:
        raise ValueError(f"goal gate {gate!r} is not one of {GATES}")
ARRIVAL_POWER = 2.0  # the rest gate is progress^γ (fade-in · arrival)^2 (module docstring)
# The path term grows in as (r / PATH_FADE_IN_M)^2 over the first centimetres (r: distance from
# the start): before, direction and speed are mostly the hand's tremor and the onset's.
PATH_FADE_IN_M = 0.02


@dataclass(frozen=True)
class PathTerm:
    """Weight ``v`` (0: off) and power ``q`` of the time-free path term (``paths.py``): it adds
    ``-v (1 - ẑ)^q min(1, r / r_in)^2 D_c``, ``ẑ`` the spatial progress, so that it counts while
    the hand is on its way (past ``r_in = PATH_FADE_IN_M``) and fades near the goal, where the
    goal term takes over."""

    weight: float = 0.0
    power: float = 1.0

    def to_dict(self) -> dict:
        return {"path_weight": self.weight, "path_power": self.power}

    @classmethod
    def from_dict(cls, calibration: dict) -> PathTerm:
        if "path_weight" not in calibration:
            return cls()
        return cls(float(calibration["path_weight"]), float(calibration["path_power"]))


@dataclass(frozen=True)
class NearTerm:
    """Weight ``u`` (0: off), power ``κ`` of the spatial progress and length scale ``σ_n`` (m) of
    the near term: ``-u g^κ d_c² / (2 σ_n²)`` (module docstring)."""

    weight: float = 0.0
    power: float = 2.0
    scale_m: float = 0.03

    def to_dict(self) -> dict:
        return {"near_weight": self.weight, "near_power": self.power,
                "near_scale_m": self.scale_m}

    @classmethod
    def from_dict(cls, calibration: dict) -> NearTerm:
        if "near_weight" not in calibration:  # a model calibrated before the near term
            return cls()
        return cls(float(calibration["near_weight"]), float(calibration["near_power"]),
                   float(calibration["near_scale_m"]))


def shape_evidence(joint: np.ndarray, phases: np.ndarray | None) -> tuple[np.ndarray, float]:
    """From ``joint`` (F, C, K) and the newest sample's phase under each duration (K,): the shape
    evidence log p(c, x) summed over frames and durations (C,), and the posterior mean phase
    (NaN when ``phases`` is None: only the phase-gated goal term reads it)."""
    top = joint.max(axis=(0, 2))  # (C,): per class, so that no class underflows to log 0
    weights = np.exp(joint - top[None, :, None])  # (F, C, K)
    log_post = np.log(weights.sum(axis=(0, 2))) + top
    if phases is None:
        return log_post, float("nan")
    scale = np.exp(top - top.max())  # p(c, f, k) ∝ weights[f, c, k] exp(top[c])
    mass = (weights * scale[None, :, None]).sum(axis=(0, 1))  # (K,)
    return log_post, float(mass @ phases / mass.sum())


def spatial_progress(travelled: np.ndarray | float, distances: np.ndarray) -> np.ndarray:
    """``r / (r + min_c d_c)`` (..., 1)."""
    return np.asarray(travelled / (travelled + distances.min(axis=-1) + 1e-12))[..., None]


def combine(shape: np.ndarray, phase: np.ndarray | float, distances: np.ndarray,
            travelled: np.ndarray | float, path_distances: np.ndarray,
            arrival: np.ndarray | float, rest_distances: np.ndarray, goal: GoalTerm,
            path: PathTerm, near: NearTerm = NearTerm()) -> np.ndarray:
    """Unnormalised log p(c | x): the shape evidence (..., C) with the goal, path and near
    terms; any leading dimensions (one readout, or many at once in ``calibration.py``)."""
    log_post = shape
    progress = spatial_progress(travelled, distances)
    fade_in = np.minimum(1.0, np.asarray(travelled)[..., None] / PATH_FADE_IN_M) ** 2
    if goal.weight > 0.0:
        goal_d = distances
        if goal.gate == "rest":  # near an end point, or will rest there; and slowing
            goal_d = np.minimum(distances, rest_distances)
            rest = fade_in * np.asarray(arrival)[..., None]
            reach = spatial_progress(travelled, goal_d)**goal.power * rest**ARRIVAL_POWER
        else:
            reach = np.asarray(phase)[..., None] ** goal.power
        log_post = log_post - goal.weight * reach * 0.5 * (goal_d / goal.scale_m) ** 2
    if path.weight > 0.0:
        log_post = log_post - (path.weight * (1.0 - progress) ** path.power * fade_in
                               * path_distances)
    if near.weight > 0.0:
        log_post = log_post - (near.weight * progress**near.power * 0.5
                               * (distances / near.scale_m) ** 2)
    return log_post


def class_log_posterior(readout: Readout, goal: GoalTerm, path: PathTerm = PathTerm(),
                        near: NearTerm = NearTerm()) -> np.ndarray:
    """Unnormalised log p(c | x) (C,) of one readout."""
    r = readout
    phases = r.phases if goal.reads("phase") else None
    return combine(*shape_evidence(r.joint, phases), r.distances, r.travelled,
                   r.path_distances, r.arrival, r.rest_distances, goal, path, near)


def progress_temperature(temperature: float, temperature_end: float,
                         progress: np.ndarray) -> np.ndarray:
    """The calibration temperature at the spatial progress ``g`` (``progress``, (..., 1)):
    ``T_0`` at the start, ``T_1`` at an end point, log-linear between, ``T_0^(1-g) T_1^g``."""
    return temperature * (temperature_end / temperature) ** progress


def temperature_at(temperature: float, temperature_end: float,
                   travelled: np.ndarray | float, distances: np.ndarray) -> np.ndarray:
    """``progress_temperature`` where the hand is (..., 1)."""
    return progress_temperature(temperature, temperature_end,
                                spatial_progress(travelled, distances))


def calibrated_proba(log_post: np.ndarray, temperature: float | np.ndarray) -> np.ndarray:
    """``softmax(log_post / T)`` over the classes (the last axis)."""
    z = log_post / temperature
    proba = np.exp(z - z.max(axis=-1, keepdims=True))
    return proba / proba.sum(axis=-1, keepdims=True)
