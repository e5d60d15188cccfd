"""Cut a recording into movements with the node's own segmenter and label them by target.

A recording as a user makes it (``ros2 bag record /vrpn_mocap/wrist/pose``) has no labels: the
person reaches for objects in any order, with rests and returns. ``cut_poses`` feeds its poses to
``online.Segmenter`` with the node's parameters, so that the movements trained on are the ones the
node will see, and keeps each movement the segmenter showed (became ready to predict), from its
onset to where the hand came to rest. ``label_cuts`` then keeps the forward reaches:

- a "movement" in which the hand never gets ``still_m`` (the segmenter's ``reset_distance``)
  away from where it started is the tremor at rest, counted apart (``at_rest``): the segmenter
  cuts a still hand into many of these;
- a movement in another frame than the recording's is dropped (``other_frame``);
- one with fewer than ``min_samples`` samples, or whose end is within ``radius`` of its start,
  is too short to learn from (``too_short``);
- one that ends where the recording's movements start (within ``radius`` of the rest position,
  the start shared by most movements) is a return (``return``);
- with targets, the others are labelled by the target nearest to their end point when it is
  within ``radius``, else dropped (``no_target``); with a single label, all get that label.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.dataset import MIN_SAMPLES, interpolate
from promp_predictor.core.model import slower
from promp_predictor.online.passes import counted, pass_indices
from promp_predictor.online.segmenter import ONSET_REFINE, Segmenter, SegmenterConfig
from promp_predictor.recordings.targets import Targets

REASONS = ("return", "no_target", "too_short", "other_frame")
AT_REST = "at_rest"
MIN_DURATION_S = 0.2  # a movement shorter than this is too short to learn from
_HISTORY = 8192  # accepted poses kept to find a movement's onset stamp


@dataclass(frozen=True)
class Cut:
    """One movement as the segmenter cut it: grid samples from its onset to its end."""

    frame_id: str
    onset_ns: int  # header stamp of the first sample
    points: np.ndarray  # (n, 3) at ``rate_hz``
    rate_hz: float
    pass_index: int = 0  # the pass of the recording it is in (``passes``: after a time reset)

    @property
    def end_ns(self) -> int:
        """Header-stamp time of the last sample."""
        return self.onset_ns + round((len(self.points) - 1) * NS / self.rate_hz)

    @property
    def t(self) -> np.ndarray:
        """Sample times from 0 (s)."""
        return np.arange(len(self.points)) / self.rate_hz

    def at_sensor_rate(self, sensor_hz: float | None) -> tuple[np.ndarray, np.ndarray]:
        """(t, xyz) resampled at the sensor's own rate from the first sample (a pose) to the
        last, where the sensor is slower than the grid (whose samples between two frames are
        interpolated), so that a model learned from them knows its rate
        (``model.sensor_rate``); else, or if that leaves too few samples, the grid samples."""
        if sensor_hz is None or not slower(sensor_hz, self.rate_hz):
            return self.t, self.points
        t = np.arange(0.0, self.t[-1], 1.0 / sensor_hz)
        t = np.append(t[t < self.t[-1] - 0.5 / self.rate_hz], self.t[-1])  # and its end
        if len(t) < MIN_SAMPLES:
            return self.t, self.points
        return t, interpolate(t, self.t, self.points)


def trim_hold(points: np.ndarray, onset_distance: float) -> np.ndarray:
    """``points`` without the hold at its end: the mirror of the segmenter's onset rule. The
    movement ends at the first sample within ``ONSET_REFINE * onset_distance`` of the final
    position after the last sample outside ``onset_distance`` of it."""
    if len(points) < 3 or onset_distance <= 0:
        return points
    tail = max(1, len(points) // 10)
    final = points[-tail:].mean(axis=0)
    dist = np.linalg.norm(points - final, axis=1)
    outside = np.flatnonzero(dist > onset_distance)
    if not len(outside):
        return points
    last_out = int(outside[-1])
    inner = np.flatnonzero(dist[last_out + 1:] <= ONSET_REFINE * onset_distance)
    end = last_out + 1 + (int(inner[0]) if len(inner) else 0)
    return points[: min(end, len(points) - 1) + 1]


def _cuts_of_frame(poses: Iterable[tuple[int, np.ndarray, int]], frame: str,
                   config: SegmenterConfig) -> list[Cut]:
    segmenter = Segmenter(replace(config, frame_id=frame))
    history: deque[tuple[int, np.ndarray]] = deque(maxlen=_HISTORY)
    cuts: list[Cut] = []
    current: tuple[int, int, np.ndarray, int] | None = None  # movement id, onset, points, pass
    reset_ns = round(config.reset_time * NS)  # how far back a restart can move an onset

    def finish() -> None:
        if current is not None:
            points = trim_hold(np.array(current[2]), config.onset_distance)
            cuts.append(Cut(frame, current[1], points, config.rate_hz, current[3]))

    for stamp, xyz, pass_index in poses:
        if segmenter.push(stamp, frame, xyz) is not None:
            continue
        history.append((stamp, np.asarray(xyz, dtype=float)))
        if not segmenter.ready:
            continue
        if current is None or current[0] != segmenter.movement_id:
            points = segmenter.points()
            onset = next((s for s, p in reversed(history) if np.array_equal(p, points[0])),
                         segmenter.last_stamp_ns)
            if current is not None and current[1] - reset_ns <= onset <= current[1]:
                current = None  # the same movement, restarted at an earlier onset
            finish()
            current = (segmenter.movement_id, onset, points, pass_index)
        else:
            current = (current[0], current[1], segmenter.points(), current[3])
    finish()
    return cuts


def _counted(items: Sequence[tuple[int, np.ndarray, int]], advance: Callable[[int], None] | None,
             every: int = 1000) -> Iterable[tuple[int, np.ndarray, int]]:
    for i, item in enumerate(items, start=1):
        yield item
        if advance is not None and (i % every == 0 or i == len(items)):
            advance(i % every or every)


def cut_poses(poses: Iterable[tuple[int, str, np.ndarray]], config: SegmenterConfig,
              advance: Callable[[int], None] | None = None) -> list[Cut]:
    """The movements the node's segmenter finds in (stamp ns, frame, xyz) poses in recorded
    order, one segmenter per frame, sorted by pass and onset (``passes``: a recording played
    again has stamps that go back in time). ``advance(k)`` is told of each k poses done."""
    by_frame: dict[str, list[tuple[int, np.ndarray]]] = {}
    for stamp, frame, xyz in poses:
        by_frame.setdefault(frame, []).append((stamp, xyz))
    cuts: list[Cut] = []
    for frame, frame_poses in by_frame.items():  # each frame's clock its own passes
        stamps = [s for s, _ in frame_poses]
        counts = counted(((s, frame, x) for s, x in frame_poses), frame)
        in_pass = pass_indices(stamps, round(config.max_gap * NS), counts)
        items = [(s, x, k) for (s, x), k in zip(frame_poses, in_pass)]
        cuts += _cuts_of_frame(_counted(items, advance), frame, config)
    return sorted(cuts, key=lambda c: (c.pass_index, c.onset_ns))


def main_frame(poses: Sequence[tuple[int, str, np.ndarray]]) -> str:
    """The frame most poses are in ("" for no poses)."""
    counts = Counter(f for _, f, _ in poses)
    return counts.most_common(1)[0][0] if counts else ""


def rest_position(cuts: Sequence[Cut], radius: float) -> np.ndarray | None:
    """Where most movements start: the start points within ``radius`` of the start with the
    most such neighbours (ties: the earliest), averaged. None without movements."""
    if not cuts:
        return None
    starts = np.array([c.points[0] for c in cuts])
    near = np.linalg.norm(starts[:, None] - starts[None], axis=2) <= radius
    best = int(np.argmax(near.sum(axis=1)))  # argmax takes the first (earliest) of ties
    return starts[near[best]].mean(axis=0)


def label_cuts(cuts: Sequence[Cut], frame: str, radius: float, targets: Targets | None = None,
               label: str | None = None, still_m: float = 0.05
               ) -> tuple[list[tuple[Cut, str]], Counter]:
    """The forward reaches of ``cuts`` with their labels, and the counts of what was dropped by
    reason (``REASONS`` and ``AT_REST``); give exactly one of ``targets`` and ``label``."""
    if (targets is None) == (label is None):
        raise ValueError("label_cuts needs exactly one of targets and label")
    dropped: Counter = Counter(dict.fromkeys((*REASONS, AT_REST), 0))
    candidates = []
    for cut in cuts:
        if np.max(np.linalg.norm(cut.points - cut.points[0], axis=1)) < still_m:
            dropped[AT_REST] += 1
        elif cut.frame_id != frame:
            dropped["other_frame"] += 1
        elif (len(cut.points) < MIN_DURATION_S * cut.rate_hz
              or np.linalg.norm(cut.points[-1] - cut.points[0]) < radius):
            dropped["too_short"] += 1
        else:
            candidates.append(cut)
    rest = rest_position(candidates, radius)
    kept: list[tuple[Cut, str]] = []
    for cut in candidates:
        end = cut.points[-1]
        if rest is not None and np.linalg.norm(end - rest) <= radius:
            dropped["return"] += 1
            continue
        if targets is None:
            kept.append((cut, str(label)))
            continue
        name, dist = targets.nearest(end)
        if dist <= radius:
            kept.append((cut, name))
        else:
            dropped["no_target"] += 1
    return kept, dropped


def format_counts(name: str, kept: Sequence[tuple[Cut, str]], dropped: Counter) -> str:
    """One line: movements kept per label, then dropped per reason."""
    per = Counter(label for _, label in kept)
    labels = ", ".join(f"{k} {v}" for k, v in sorted(per.items())) or "none"
    reasons = ", ".join(f"{dropped[r]} {r.replace('_', ' ')}" for r in REASONS)
    moving = sum(per.values()) + sum(dropped[r] for r in REASONS)
    return (f"{name}: {moving} movements, kept {sum(per.values())} ({labels}); dropped "
            f"{reasons} (and {dropped[AT_REST]} stirrings at rest)")
