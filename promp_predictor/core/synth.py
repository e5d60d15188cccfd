"""Seeded synthetic reaching movements (metres, z up, 100 Hz).

The table set-up of paper §4.1 (start S, targets Box, BC, LT, LB; Box/BC and LT/LB share the
first half of their path), the 5-trajectory set of §4.2, and a continuous wrist stream for a bag.
Paths are cubic Hermite curves through waypoints, timed by a minimum-jerk profile along the arc
length, so the hand starts and ends at rest. Everything is drawn from
``numpy.random.default_rng(seed)``: the same seed gives byte-identical output.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from promp_predictor.core.dataset import Movement, write_dataset

Seed = int | np.random.SeedSequence

TABLE_LABELS = ("Box", "BC", "LT", "LB")
START = (0.0, 0.0, 0.0)
TARGETS = {
    "Box": (0.45, 0.15, 0.12),
    "BC": (0.45, -0.15, 0.0),
    "LT": (0.15, 0.45, 0.0),
    "LB": (-0.10, 0.40, 0.0),
}
# Waypoints between S and the target. The first is shared by each pair; Box and LT then hook
# past their sibling's target before turning to their own, so the paths are not direct and the
# last position alone points to the wrong target for much of the second half.
VIAS = {
    "Box": ((0.25, 0.0, 0.08), (0.40, -0.10, 0.14)),
    "BC": ((0.25, 0.0, 0.08),),
    "LT": ((0.05, 0.25, 0.08), (-0.06, 0.36, 0.10)),
    "LB": ((0.05, 0.25, 0.08),),
}
SIBLINGS = {"Box": ("Box", "BC"), "BC": ("Box", "BC"), "LT": ("LT", "LB"), "LB": ("LT", "LB")}
TABLE_PATH_SIGMA_M = 0.012  # per-trial smooth path variation, first mode
TREMOR_M = 0.0015  # rest tremor in the continuous stream
OWN_TURN = 0.6  # how much a route's own next leg bends its tangent at the shared via point
LEAN = 0.3  # how much the lift-off leans towards the final target
LIFT_PER_HEIGHT = 2.0  # extra lift-off steepness per metre of target height
LIFT = 0.6  # vertical part of the start (up) and end (down) tangents

FIVE_LABELS = ("traj1", "traj2", "traj3", "traj4", "traj5")
FIVE_WAYPOINTS = {
    "traj1": ((0.0, 0.0, 0.0), (0.15, 0.10, 0.10), (0.35, 0.25, 0.04)),
    "traj2": ((0.0, 0.0, 0.0), (0.15, 0.10, 0.10), (0.33, -0.07, 0.17)),
    "traj3": ((0.0, 0.0, 0.0), (-0.05, 0.20, 0.12), (0.10, 0.40, 0.02)),
    "traj4": ((0.0, 0.0, 0.0), (-0.05, 0.20, 0.12), (-0.27, 0.34, 0.06)),
    "traj5": ((0.0, 0.0, 0.0), (0.12, -0.15, 0.06), (0.25, -0.10, 0.16), (0.38, -0.25, 0.10)),
}
FIVE_SIBLINGS = {"traj1": ("traj1", "traj2"), "traj2": ("traj1", "traj2"),
                 "traj3": ("traj3", "traj4"), "traj4": ("traj3", "traj4")}
FIVE_PATH_SIGMA_M = 0.004
FIVE_NOISE_M = 0.0005
LAYOUTS = {"table": TABLE_LABELS, "five": FIVE_LABELS}  # continuous_stream's layouts


@dataclass(frozen=True)
class Person:
    """A person's movement style: timing, arc height, lateral bias and small offsets (m)."""

    name: str
    duration_s: float
    arc_m: float
    lateral_m: float
    via_offset: tuple[float, float, float]
    start_offset: tuple[float, float, float]
    target_offset: tuple[float, float, float]
    duration_sd: float = 0.08  # relative per-trial duration variation


PERSONS = (
    Person("anna", 0.90, 0.020, 0.015, (0.010, 0.008, 0.000), (0.012, -0.008, 0.0),
           (0.006, 0.007, 0.001)),
    Person("ben", 1.15, 0.045, -0.012, (-0.008, 0.012, 0.010), (-0.010, 0.013, 0.0),
           (-0.008, 0.004, 0.002)),
    Person("carla", 1.40, 0.030, 0.020, (0.012, -0.010, -0.006), (0.015, 0.010, 0.0),
           (0.004, -0.009, 0.000)),
    Person("dmitri", 1.70, 0.060, -0.020, (-0.012, -0.008, 0.012), (-0.008, -0.016, 0.0),
           (-0.007, -0.006, 0.002)),
)
PERSON_NAMES = tuple(p.name for p in PERSONS)
_NEUTRAL = Person("synth", 1.0, 0.0, 0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, duration_sd=0.05)


@dataclass(frozen=True)
class Recording:
    """A continuous wrist recording with the outbound movements marked (times in s)."""

    t: np.ndarray  # (n,) seconds from 0, gaps where frames were dropped
    xyz: np.ndarray  # (n, 3)
    segments: list[tuple[float, float, str]]  # (onset, end, label) of each outbound movement
    dropped: int = 0  # number of frames removed
    person: str = "anna"


@dataclass(frozen=True)
class _Route:
    """Waypoints of a path with a unit tangent at each and the lateral (horizontal) normal."""

    points: np.ndarray  # (k, 3)
    tangents: np.ndarray  # (k, 3)
    lateral: np.ndarray  # (3,)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _route(points: np.ndarray, sibling_next: list[np.ndarray] | None = None) -> _Route:
    """Tangents: lift off at the start, set down at the end, averaged directions between.

    ``sibling_next`` lists the second-leg end points of all routes sharing the first leg, so
    that the tangent at the shared via point (and hence the first leg) is mostly the same for
    all. People anticipate their goal from the start (coarticulation): the lift-off leans by
    ``LEAN`` towards the final target and lifts more for a raised target.
    """
    points = np.asarray(points, dtype=float)
    up = np.array([0.0, 0.0, LIFT + LIFT_PER_HEIGHT * max(points[-1][2] - points[0][2], 0.0)])
    lean = LEAN * _unit(points[-1] - points[0])
    tangents = [_unit(_unit(points[1] - points[0]) + up + lean)]
    for i in range(1, len(points) - 1):
        out = _unit(points[i + 1] - points[i])
        if i == 1 and sibling_next:  # mostly shared, partly the route's own (coarticulation)
            shared = np.mean([_unit(p - points[i]) for p in sibling_next], axis=0)
            out = (1.0 - OWN_TURN) * shared + OWN_TURN * out
        tangents.append(_unit(_unit(points[i] - points[i - 1]) + out))
    tangents.append(_unit(_unit(points[-1] - points[-2]) - up))
    first = points[1] - points[0]
    lateral = _unit(np.array([-first[1], first[0], 0.0]))
    return _Route(points, np.array(tangents), lateral)


def _hermite(route: _Route, u: np.ndarray) -> np.ndarray:
    """Piecewise cubic Hermite curve at parameters u in [0, 1], one equal share per segment."""
    k = len(route.points) - 1
    seg = np.minimum((u * k).astype(int), k - 1)
    v = (u * k - seg)[:, None]
    p0, p1 = route.points[seg], route.points[seg + 1]
    chord = np.linalg.norm(p1 - p0, axis=1)[:, None]
    m0, m1 = route.tangents[seg] * chord, route.tangents[seg + 1] * chord
    v2, v3 = v * v, v * v * v
    return ((2 * v3 - 3 * v2 + 1) * p0 + (v3 - 2 * v2 + v) * m0
            + (-2 * v3 + 3 * v2) * p1 + (v3 - v2) * m1)


def _movement(rng: np.random.Generator, route: _Route, person: Person, label: str,
              path_sigma: float, noise_m: float, rate_hz: float) -> Movement:
    """One movement along a route in the person's style, with per-trial variation and noise."""
    modes = rng.normal(size=(3, 3)) * path_sigma * np.array([[1.0], [0.5], [0.25]])
    modes[:, 2] *= 0.5  # less vertical variation
    duration = person.duration_s * (1.0 + person.duration_sd * rng.normal())
    duration = float(np.clip(duration, 0.6 * person.duration_s, 1.5 * person.duration_s))
    up = np.array([0.0, 0.0, 1.0])

    def path(u: np.ndarray) -> np.ndarray:
        s1 = np.sin(np.pi * u)[:, None]
        wiggle = np.sin(np.pi * np.outer(u, [1.0, 2.0, 3.0])) @ modes
        return (_hermite(route, u) + wiggle + person.lateral_m * s1 * route.lateral
                + person.arc_m * s1 * s1 * up)

    dense_u = np.linspace(0.0, 1.0, 501)
    dense = path(dense_u)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    n = max(3, round(duration * rate_hz) + 1)
    tau = np.arange(n) / (n - 1)
    progress = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)  # minimum jerk, 0 -> 1
    xyz = path(np.interp(progress * arc[-1], arc, dense_u))
    if noise_m > 0:
        xyz = xyz + rng.normal(scale=noise_m, size=xyz.shape)
    return Movement(label=label, person=person.name, t=np.arange(n) / rate_hz, xyz=xyz)


def _person(name: str) -> Person:
    for p in PERSONS:
        if p.name == name:
            return p
    raise ValueError(f"unknown person {name!r}; known: {', '.join(PERSON_NAMES)}")


def _table_route(label: str, person: Person) -> _Route:
    if label not in TARGETS:
        raise ValueError(f"unknown table label {label!r}; known: {', '.join(TABLE_LABELS)}")
    start = np.add(START, person.start_offset)
    vias = [np.add(v, person.via_offset) for v in VIAS[label]]
    target = np.add(TARGETS[label], person.target_offset)

    def after_shared(name: str) -> np.ndarray:
        rest = VIAS[name][1:]
        return np.add(rest[0], person.via_offset) if rest else np.add(TARGETS[name],
                                                                       person.target_offset)

    siblings = [after_shared(s) for s in SIBLINGS[label]]
    return _route(np.array([start, *vias, target]), siblings)


def table_movement(rng: np.random.Generator, label: str, person: str, noise_m: float = 0.001,
                   rate_hz: float = 100.0) -> Movement:
    """One table movement S -> ``label`` by ``person``, t from 0 at ``rate_hz``."""
    style = _person(person)
    return _movement(rng, _table_route(label, style), style, label, TABLE_PATH_SIGMA_M, noise_m,
                     rate_hz)


def table_set(seed: Seed, counts: dict[str, int], noise_m: float = 0.001) -> list[Movement]:
    """``counts[label]`` table movements per class; persons cycle over each class's movements."""
    rng = np.random.default_rng(seed)
    return [table_movement(rng, label, PERSON_NAMES[i % len(PERSON_NAMES)], noise_m)
            for label, n in counts.items() for i in range(n)]


def paper_sets(seed: int) -> dict[str, list[Movement]]:
    """The paper's table sets: train800, train200 and test116, each from its own stream."""
    s800, s200, stest = np.random.SeedSequence([seed, 41]).spawn(3)
    return {
        "train800": table_set(s800, dict.fromkeys(TABLE_LABELS, 200)),
        "train200": table_set(s200, dict.fromkeys(TABLE_LABELS, 50)),
        "test116": table_set(stest, {"Box": 27, "BC": 30, "LT": 29, "LB": 30}),
    }


def _five_route(label: str) -> _Route:
    points = np.array(FIVE_WAYPOINTS[label], dtype=float)
    siblings = [np.array(FIVE_WAYPOINTS[s][2]) for s in FIVE_SIBLINGS.get(label, ())]
    return _route(points, siblings or None)


def five_set(seed: Seed, per_class: int, scale: float = 1.0) -> list[Movement]:
    """``per_class`` movements of each §4.2 trajectory; ``scale`` multiplies variation and noise."""
    rng = np.random.default_rng(seed)
    return [_movement(rng, _five_route(label), _NEUTRAL, label, FIVE_PATH_SIGMA_M * scale,
                      FIVE_NOISE_M * scale, 100.0)
            for label in FIVE_LABELS for _ in range(per_class)]


def five_sets(seed: int) -> dict[str, list[Movement]]:
    """The §4.2 sets: five_train (200 per class) and five_test (40 per class, 3x the noise)."""
    s_train, s_test = np.random.SeedSequence([seed, 42]).spawn(2)
    return {"five_train": five_set(s_train, 200), "five_test": five_set(s_test, 40, scale=3.0)}


def write_sets(out_dir: str | Path, seed: int, force: bool = False) -> dict[str, Path]:
    """Write all five sets as ``out_dir/<set>/<label>/<person>_<NNN>.csv``; return the folders."""
    out_dir = Path(out_dir)
    sets = {**paper_sets(seed), **five_sets(seed)}
    folders = {name: out_dir / name for name in sets}
    for folder in folders.values():
        if not force and folder.exists() and any(folder.iterdir()):
            raise FileExistsError(f"{folder}: not empty; write into it with --force (force=True)")
    for name, movements in sets.items():
        write_dataset(folders[name], movements)
    return folders


def _drop_mask(rng: np.random.Generator, n: int, drop_prob: float) -> np.ndarray:
    """Frames kept: each frame starts a drop with ``drop_prob``; one in five drops is a burst."""
    keep = np.ones(n, dtype=bool)
    for i in np.flatnonzero(rng.random(n) < drop_prob):
        burst = 1 if rng.random() < 0.8 else int(rng.integers(2, 6))
        keep[i:i + burst] = False
    return keep


def continuous_stream(seed: int, movements_per_class: int, rate_hz: float = 100.0,
                      drop_prob: float = 0.01, noise_m: float = 0.001,
                      person: str = "anna", classes: Sequence[str] | None = None,
                      layout: str = "table") -> Recording:
    """Rest, outbound movement (labelled), hold, return, rest ... at ``rate_hz``, shuffled classes
    (``movements_per_class`` of each of ``classes``, default all of the layout's): ``layout``
    "table" (the paper's table, ``TABLE_LABELS``, in the style of ``person``) or "five" (the
    five §4.2 trajectories, ``FIVE_LABELS``, from the origin).

    Onset/end samples of the outbound movements are never dropped.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    rng = np.random.default_rng(seed)
    style = _person(person) if layout == "table" else _NEUTRAL
    classes = LAYOUTS[layout] if classes is None else classes
    labels = [str(x) for x in rng.permutation(np.repeat(list(classes), movements_per_class))]
    start = np.add(START, style.start_offset)

    def reach(label: str) -> np.ndarray:
        if layout == "table":
            return table_movement(rng, label, person, noise_m=0.0, rate_hz=rate_hz).xyz
        return _movement(rng, _five_route(label), style, label, FIVE_PATH_SIGMA_M, 0.0,
                         rate_hz).xyz

    def still(at: np.ndarray, low: float, high: float) -> np.ndarray:
        return np.repeat(at[None], round(rng.uniform(low, high) * rate_hz), axis=0)

    pieces = [still(start, 0.6, 1.2)]
    marks: list[tuple[int, int, str]] = []
    size = len(pieces[0])
    for label in labels:
        out, back = reach(label), reach(label)[::-1]
        marks.append((size, size + len(out) - 1, label))
        for piece in (out, still(out[-1], 0.5, 1.0), back, still(start, 0.6, 1.2)):
            pieces.append(piece)
            size += len(piece)
    xyz = np.concatenate(pieces)
    n = len(xyz)
    from scipy.signal import butter, sosfiltfilt  # here: importing it takes about 1 s

    sos = butter(2, 6.0, fs=rate_hz, output="sos")
    tremor = sosfiltfilt(sos, rng.normal(size=(n, 3)), axis=0)
    xyz = xyz + tremor * (TREMOR_M / tremor.std(axis=0)) + rng.normal(scale=noise_m, size=(n, 3))
    keep = _drop_mask(rng, n, drop_prob)
    keep[[i for a, b, _ in marks for i in (a, b)]] = True
    t = np.arange(n) / rate_hz
    segments = [(float(t[a]), float(t[b]), label) for a, b, label in marks]
    return Recording(t=t[keep], xyz=xyz[keep], segments=segments, dropped=int(n - keep.sum()),
                  person=person)
