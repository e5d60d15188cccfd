"""Silence when no known reach is under way: the label is None during a return to rest and
during a movement to a target the model does not know, whatever the class probabilities say.

A class posterior always names a class, so a movement that is no reach of a known class gets
one too (a return, the reach for an unknown object). Two facts of a movement decide, each with a
bound learned at training time on held-out folds of the training data (``learn_silence``, the
folds of ``calibration.held_out_folds``: leave-one-person-out with several persons, else
k-fold), stored in the model's calibration (``"silence"``) and used by every method:

- *return*: where the movement starts. ``start_figures``: d_s / (d_s + d_e), d_s the distance of
  the first sample to the nearest class's mean start (the absolute ProMP at phase 0), d_e to the
  nearest class's mean end point: 0 at a start, 1 at a target. A reach starts near a start; a
  return starts where the hand held, at a target. Above ``start_bound`` (the largest share of the
  held-out reaches plus ``START_MARGIN``, at least ``START_MIN_BOUND``) the movement is a return;
  and so it is when d_s itself is above ``start_distance`` (``START_DISTANCE_MARGIN`` times the
  largest of the held-out reaches, at least ``START_DISTANCE_FLOOR_M``): a return from a target
  the model does not know starts far from every start and every known end point.
- *unknown*: how far its path is from every demonstration's. ``novelty`` is the smallest class
  distance of ``paths.PathIndex`` (the speed profile and the direction at equal distances from
  the start, compared with each demonstration). It is large for every reach near its start and
  small once the hand is on its way, so its bound depends on how far the hand has come from the
  start (in ``REACH_BINS`` of the demonstrations' median reach ``reach_m``): above
  ``novelty_bounds[bin]`` (``NOVELTY_MARGIN`` times the largest novelty of the prefixes of the
  held-out reaches of known classes in that bin, at least ``NOVELTY_FLOOR``; beyond the last
  bin held out, the last) it is a movement the model does not know.

Both need only the reaches (a dataset folder holds nothing else) and the model. A model without
a ``"silence"`` entry (an older file) is never silenced. Pure core.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from promp_predictor.core.model import MovementModel
from promp_predictor.core.paths import PathRecorder, prefix_reach

if TYPE_CHECKING:  # calibration imports the methods, which import this
    from promp_predictor.core.calibration import Fold

RETURN, UNKNOWN, UNDECIDED, REST = "return", "unknown target", "undecided", "rest"
REASONS = (REST, RETURN, UNKNOWN, UNDECIDED)  # why a label is None
START_MARGIN = 0.1
START_MIN_BOUND = 0.5  # a start nearer a start than an end point is never a return
START_MAX_BOUND = 0.9  # a learned bound above this: the starts do not tell (no start rule)
START_DISTANCE_MARGIN = 2.0
START_DISTANCE_FLOOR_M = 0.03
START_DISTANCE_MAX = 0.5  # of the median reach: a larger bound does not tell (no such rule)
NOVELTY_MARGIN = 3
NOVELTY_FLOOR = 0.02
REACH_BIN = 0.1  # the bins' width, a share of the median reach
REACH_BINS = 12  # the last one holds all further
MIN_PREFIX = 3  # the shortest prefix of a held-out reach read (the segmenter's min_points)


@dataclasses.dataclass(frozen=True)
class Silence:
    """The learned bounds (module docstring); None: that rule is off."""

    start_bound: float | None = None
    start_distance: float | None = None
    novelty_bounds: tuple[float, ...] | None = None
    reach_m: float = 1.0

    def to_dict(self) -> dict:
        return {"start_bound": self.start_bound, "start_distance": self.start_distance,
                "reach_m": self.reach_m,
                "novelty_bounds": None if self.novelty_bounds is None
                else list(self.novelty_bounds)}

    def novelty_bound(self, travelled: float) -> float | None:
        """The novelty bound where the hand is ``travelled`` m from the start; None: off."""
        if self.novelty_bounds is None:
            return None
        return self.novelty_bounds[reach_bin(travelled, self.reach_m)]

    @classmethod
    def from_calibration(cls, calibration: dict) -> Silence | None:
        """The silence of a model's calibration; None without one."""
        entry = calibration.get("silence")
        if not isinstance(entry, dict):
            return None
        bounds = entry.get("novelty_bounds")
        return cls(_number(entry, "start_bound"), _number(entry, "start_distance"),
                   None if bounds is None else tuple(float(b) for b in bounds),
                   float(entry.get("reach_m", 1.0)))


def _number(entry: dict, key: str) -> float | None:
    return None if entry.get(key) is None else float(entry[key])


def reach_bin(travelled: float | np.ndarray, reach_m: float) -> int | np.ndarray:
    """The ``REACH_BINS`` bin of a hand ``travelled`` m from the start (an array of bins for an
    array: training bins the held-out prefixes as the online path bins a movement)."""
    if isinstance(travelled, float) and math.isfinite(travelled):  # one hand: the same in floats
        return min(REACH_BINS - 1, int(travelled / (REACH_BIN * reach_m)))
    bins = np.minimum(REACH_BINS - 1,
                      (np.asarray(travelled, dtype=float) / (REACH_BIN * reach_m)).astype(int))
    return int(bins) if bins.ndim == 0 else bins


def median_reach(trajectories: Sequence[np.ndarray]) -> float:
    """The median of the movements' largest distance from their start (m), at least 1 mm."""
    reach = [float(np.sqrt(((x - x[0]) ** 2).sum(axis=1)).max()) for x in trajectories]
    return max(float(np.median(reach)), 1e-3)


def start_points(model: MovementModel) -> np.ndarray:
    """Each class's mean start (C, 3): its absolute ProMP at phase 0."""
    return np.array([p.mean(np.zeros(1))[0] for p in model.absolute])


def start_figures(model: MovementModel, origin: np.ndarray, starts: np.ndarray | None = None
                  ) -> tuple[float, float]:
    """d_s / (d_s + d_e) of a movement's first sample and d_s (module docstring)."""
    starts = start_points(model) if starts is None else starts
    d_s = float(np.sqrt(((starts - origin) ** 2).sum(axis=1)).min())
    d_e = float(np.sqrt(((model.end_points - origin) ** 2).sum(axis=1)).min())
    return (d_s / (d_s + d_e) if d_s + d_e > 0 else 0.0), d_s


def novelty(model: MovementModel, recorder: PathRecorder) -> float:
    """The smallest class path distance of the movement recorded so far (0 without paths)."""
    if model.paths is None:
        return 0.0
    return float(np.min(model.paths.distances(recorder)))


def prefix_novelty(model: MovementModel, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reach and ``novelty`` of each prefix of ``x`` of at least ``MIN_PREFIX`` samples, as a
    recorder fed sample by sample gives them (novelty 0 without paths)."""
    if model.paths is None:
        reach = prefix_reach(x, MIN_PREFIX)
        return reach, np.zeros(len(reach))
    reach, distances = model.paths.prefix_distances(x, model.rate_hz, MIN_PREFIX)
    return reach, distances.min(axis=1)


class SilenceTracker:
    """One movement's silence, fed sample by sample (the same in any chunking): ``reason()`` is
    RETURN or UNKNOWN when the movement is no reach of a known class, else None. A stream that
    keeps the movement's path record already gives it as ``recorder`` (then ``extend`` is
    left to the stream)."""

    def __init__(self, model: MovementModel, silence: Silence | None,
                 recorder: PathRecorder | None = None) -> None:
        self.model, self.silence = model, silence
        self._own = recorder is None
        self.recorder = PathRecorder(model.rate_hz) if recorder is None else recorder
        self._return: bool | None = None

    def extend(self, points: np.ndarray) -> None:
        if self._own and self.silence is not None and len(points):
            self.recorder.extend(points)

    def reason(self, distances: np.ndarray | None = None) -> str | None:
        """The reason; ``distances``: the path record's class distances, if already known."""
        s = self.silence
        if s is None or self.recorder.count == 0:
            return None
        if self._return is None:
            share, distance = start_figures(self.model, self.recorder.origin)
            self._return = ((s.start_bound is not None and share > s.start_bound)
                            or (s.start_distance is not None and distance > s.start_distance))
        if self._return:
            return RETURN
        bound = s.novelty_bound(self.recorder.reach)
        if bound is None:
            return None
        if distances is not None and self.model.paths is not None:
            value = float(distances.min())
        else:
            value = novelty(self.model, self.recorder)
        if value > bound:
            return UNKNOWN
        return None


def silenced(prediction, reason: str | None):
    """``prediction`` with its label None and ``reason`` given, or as it is (UNDECIDED when its
    label is None) without one."""
    if reason is None and (prediction.label is not None or prediction.reason):
        return prediction
    label, reason = silence_outcome(prediction.label, reason)
    return dataclasses.replace(prediction, label=label, reason=reason)


def silence_outcome(label: str | None, reason: str | None) -> tuple[str | None, str | None]:
    """The label and reason of a prediction of ``label`` (None: below the threshold) that the
    silence gives ``reason``: None and ``reason``, else the label (and UNDECIDED without one)."""
    if reason is not None:
        return None, reason
    return label, (UNDECIDED if label is None else None)


def held_out_figures(fold: MovementModel | None, trajs: list[np.ndarray], test: np.ndarray,
                     reach_m: float) -> tuple[list[tuple[float, float]], np.ndarray]:
    """The ``start_figures`` of one fold's held-out movements (``test``) under its model of the
    rest (``fold``), and the largest novelty of their prefixes in each reach bin (-inf where
    none is); nothing if the rest cannot learn every class (``fold`` None)."""
    worst = np.full(REACH_BINS, -np.inf)
    if fold is None:
        return [], worst
    starts = start_points(fold)
    shares = []
    for i in test:
        shares.append(start_figures(fold, trajs[i][0], starts))
        if len(trajs[i]) < MIN_PREFIX:
            continue
        reach, values = prefix_novelty(fold, trajs[i])
        np.maximum.at(worst, reach_bin(reach, reach_m), values)
    return shares, worst


def novelty_bounds(worst: np.ndarray, margin: float = NOVELTY_MARGIN,
                   floor: float = NOVELTY_FLOOR) -> tuple[float, ...]:
    """The novelty bound of each reach bin from the held-out prefixes' largest novelty in it and
    in every further bin (a non-increasing envelope: the further bins hold few prefixes)."""
    envelope = np.maximum.accumulate(np.asarray(worst)[::-1])[::-1]
    return tuple(float(b) for b in margin * np.maximum(envelope, floor))


def learn_silence(model: MovementModel, trajectories: Sequence[np.ndarray],
                  labels: Sequence[str], groups: Sequence[str] | None,
                  folds: list[Fold] | None = None) -> MovementModel:
    """``model`` (learned from these movements) with the silence's bounds learned on held-out
    folds of them in its calibration (``"silence"``); as it is when no fold is usable.
    ``folds``: the ``calibration.held_out_models`` of these movements, if already learnt."""
    from promp_predictor.core.calibration import held_out_models

    trajs = [np.asarray(x, dtype=float) for x in trajectories]
    labels = np.asarray(labels)
    reach_m = median_reach(trajs)
    shares: list[tuple[float, float]] = []
    worst = np.full(REACH_BINS, -np.inf)
    if folds is None:
        folds = held_out_models(model, trajs, labels, groups)
    for test, fold in folds:
        fold_shares, fold_worst = held_out_figures(fold, trajs, test, reach_m)
        shares += fold_shares
        worst = np.maximum(worst, fold_worst)
    if not shares:
        return model
    share, distance = np.max(shares, axis=0)
    start = max(START_MIN_BOUND, share + START_MARGIN)
    distance = max(START_DISTANCE_FLOOR_M, START_DISTANCE_MARGIN * distance)
    for k in range(1, REACH_BINS):  # a bin no held-out prefix reached: the one before it
        if not np.isfinite(worst[k]):
            worst[k] = worst[k - 1]
    bounds = None
    if model.paths is not None:
        bounds = novelty_bounds(worst)
    silence = Silence(start if start <= START_MAX_BOUND else None,
                      distance if distance <= START_DISTANCE_MAX * reach_m else None, bounds,
                      reach_m)
    entry = silence.to_dict() | {"held_out_start": [float(v) for v in np.max(shares, axis=0)],
                                 "movements": len(shares),
                                 "held_out_novelty": [float(w) for w in worst]}
    return dataclasses.replace(model, calibration={**model.calibration, "silence": entry})
