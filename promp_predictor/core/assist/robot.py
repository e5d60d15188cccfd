"""The simulated collaborator's arm: its tool point moves in straight lines towards a goal under
a Cartesian speed and acceleration limit, and slows to the collaborative speed while the hand
is within the safety distance (speed and separation monitoring).

The default limits are a Franka Emika Panda's Cartesian ones (Franka Control Interface
documentation, "Limits for Panda": translation 1.7 m/s, 13.0 m/s²); the reduced speed is ISO
10218-1's 0.25 m/s for collaborative operation. A point under two limits needs no kinematics
library: the arm's joints are not simulated (the limits are those of its tool point).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np


@dataclass(frozen=True)
class RobotSpec:
    """The arm and the task's geometry; distances in m, times in s.

    ``home_distance``: the parts feeder where the arm waits with the next part, this far
    beyond the targets' centre, away from where the hand starts (across the table);
    ``safety_distance``: within it of the hand the arm moves at ``reduced_speed`` at most, and
    the time the hand spends there while the arm moves is counted; ``latency``: the arm acts
    on a message this long after its stamp (all policies alike); ``stop_detect``: the reactive
    robot learns where the hand stopped this long after it arrived (a speed-based stop
    detector's delay); ``arrival_radius``: the hand has arrived once it stays within this of
    where it stops; ``target_radius``: over a recording, a reach that stops farther than this
    from every target the model knows is for a target it does not.
    """

    arm: str = "Franka Emika Panda"
    max_speed: float = 1.7
    max_accel: float = 13.0
    reduced_speed: float = 0.25
    safety_distance: float = 0.15
    home_distance: float = 0.4
    latency: float = 0.05
    stop_detect: float = 0.1
    arrival_radius: float = 0.02
    target_radius: float = 0.1
    tolerance: float = 0.002  # at the target: within this, and (nearly) at rest

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "arm":
                continue
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)
                                           and v >= 0):
                raise ValueError(f"robot: {f.name} must be a number >= 0, got {v!r}")
        for name in ("max_speed", "max_accel", "reduced_speed", "tolerance"):
            if getattr(self, name) <= 0:
                raise ValueError(f"robot: {name} must be > 0, got {getattr(self, name)!r}")

    @classmethod
    def from_dict(cls, values: dict) -> RobotSpec:
        """From a parameter file's ``robot:`` mapping; an unknown key is an error naming it."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"robot: unknown key(s) {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known))}")
        return cls(**values)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Scene:
    """Where the targets are (``targets`` (K, 3), named ``classes``), the feeder ``home`` and
    where the hand starts (``start``)."""

    classes: tuple[str, ...]
    targets: np.ndarray
    home: np.ndarray
    start: np.ndarray

    def is_reach(self, stop: np.ndarray) -> bool:
        """Whether a movement that stops at ``stop`` is a reach: it stops nearer a target than
        the start (else it is a return)."""
        return bool(np.min(np.linalg.norm(self.targets - stop, axis=1))
                    < np.linalg.norm(self.start - stop))

    def nearest(self, point: np.ndarray) -> int:
        """The index of the target nearest ``point``."""
        return int(np.argmin(np.linalg.norm(self.targets - point, axis=1)))


def scene_of(classes, targets: np.ndarray, start: np.ndarray, spec: RobotSpec) -> Scene:
    """The scene of ``targets`` (a model's mean end points) for a hand starting at ``start``:
    the feeder ``spec.home_distance`` beyond the targets' centre, away from the start."""
    targets = np.asarray(targets, float)
    centre = targets.mean(axis=0)
    away = centre - np.asarray(start, float)
    norm = float(np.linalg.norm(away))
    away = away / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    return Scene(tuple(classes), targets, centre + spec.home_distance * away,
                 np.asarray(start, float))


def travel_time(distance: float, spec: RobotSpec) -> float:
    """The time the arm needs for ``distance`` from rest to rest at its limits (no hand near)."""
    v, a = spec.max_speed, spec.max_accel
    if distance <= v * v / a:  # never reaches full speed
        return 2.0 * math.sqrt(distance / a)
    return distance / v + v / a


DEFAULT_ROBOT = RobotSpec()


class PointArm:
    """The arm's tool point: position and velocity, stepped towards a goal (None: stop)."""

    def __init__(self, position: np.ndarray, spec: RobotSpec) -> None:
        self.position = np.asarray(position, float).copy()
        self.velocity = np.zeros(3)
        self.spec = spec

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.velocity))

    def step(self, dt: float, goal: np.ndarray | None, hand: np.ndarray | None) -> None:
        """Advance ``dt`` s: towards ``goal`` at the speed that still stops there (and at most
        the reduced speed with ``hand`` within the safety distance), the velocity changed by at
        most ``max_accel * dt``."""
        s = self.spec
        limit = s.max_speed
        if hand is not None and np.linalg.norm(hand - self.position) < s.safety_distance:
            limit = s.reduced_speed
        if goal is None:
            desired = np.zeros(3)
        else:
            to_goal = np.asarray(goal, float) - self.position
            d = float(np.linalg.norm(to_goal))
            if d <= s.tolerance and self.speed <= s.max_accel * dt:
                self.position, self.velocity = np.asarray(goal, float).copy(), np.zeros(3)
                return
            # the speed from which it still stops at the goal in whole steps of dt, braking at
            # max_accel (the discrete form of sqrt(2 a d), which overshoots)
            a_dt = s.max_accel * dt
            v = min(limit, a_dt * (math.sqrt(0.25 + 2.0 * d / (a_dt * dt)) - 0.5), d / dt) \
                if d > 0 else 0.0
            desired = to_goal / d * v if d > 0 else np.zeros(3)
        change = desired - self.velocity
        n = float(np.linalg.norm(change))
        if n > s.max_accel * dt:
            change *= s.max_accel * dt / n
        self.velocity = self.velocity + change
        self.position = self.position + self.velocity * dt
