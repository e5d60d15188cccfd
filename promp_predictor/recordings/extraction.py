"""A user's recordings to a dataset (``extract``) or to a bag with ground truth (``label``).

Both cut the recording with the node's segmenter and label its forward reaches
(``labelling``); a bag that already has ground truth is cut by it instead (``extract``). All
checks (the bags, the targets, their frame) run before anything is written.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from promp_predictor.core.model import MovementModel, median_rate
from promp_predictor.online.passes import timeline_span
from promp_predictor.online.segmenter import SegmenterConfig
from promp_predictor.recordings.bagfile import (
    NS,
    TRUTH_TOPIC,
    BagData,
    check_output,
    person_name,
    truth_movements,
    write_labelled_bag,
    write_movements,
)
from promp_predictor.recordings.labelling import (
    Cut,
    cut_poses,
    format_counts,
    label_cuts,
    main_frame,
)
from promp_predictor.recordings.targets import DEFAULT_RADIUS_M, Targets, check_class_name

Advance = Callable[[int], None]


@dataclass(frozen=True)
class Labelling:
    """How to label a recording's forward reaches: by ``targets`` or all as ``label``."""

    targets: Targets | None = None
    label: str | None = None
    radius: float = DEFAULT_RADIUS_M

    def __post_init__(self) -> None:
        if (self.targets is None) == (self.label is None):
            raise ValueError("give exactly one of targets and label")
        if self.label is not None:
            check_class_name(self.label, "--label")
        if self.targets is not None:
            self.targets.check_spacing(self.radius)


def model_targets(model: MovementModel, source: str) -> Targets:
    """The classes' mean end points as targets, in the frame of whatever bag they label."""
    return Targets("", tuple(model.classes), np.asarray(model.end_points, dtype=float), source)


def label_recording(bag: BagData, config: SegmenterConfig, how: Labelling,
                    advance: Advance | None = None) -> tuple[list[tuple[Cut, str]], Counter]:
    """The labelled forward reaches of ``bag`` and the counts of the dropped, by reason. The
    recording's frame is the segmenter's ``frame_id`` if set, else the frame of most poses."""
    poses = bag.triples()
    frame = recording_frame(bag, config)
    if how.targets is not None and how.targets.frame_id and how.targets.frame_id != frame:
        raise ValueError(f"{how.targets.source}: frame_id {how.targets.frame_id!r} differs from "
                         f"the frame of {bag.path} ({frame!r})")
    cuts = cut_poses(poses, config, advance)
    return label_cuts(cuts, frame, how.radius, how.targets, how.label, config.reset_distance)


def _movements_of(bag: BagData, config: SegmenterConfig, how: Labelling | None,
                  advance: Advance | None) -> tuple[list[tuple[str, np.ndarray, np.ndarray]], str]:
    if how is None:
        if not bag.has_truth:
            raise ValueError(f"{bag.path}: no {TRUTH_TOPIC} topic; label the movements with "
                             "--targets FILE or --label NAME")
        movements = truth_movements(bag, round(config.max_gap * NS), config.frame_id)
        if advance is not None:
            advance(len(bag.poses))
        per = Counter(label for label, _, _ in movements)
        labels = ", ".join(f"{k} {v}" for k, v in sorted(per.items())) or "none"
        return movements, f"{bag.path}: {len(movements)} labelled movements ({labels})"
    kept, dropped = label_recording(bag, config, how, advance)
    sensor_hz = frame_rate(bag, recording_frame(bag, config))
    return [(label, *cut.at_sensor_rate(sensor_hz)) for cut, label in kept], format_counts(
        str(bag.path), kept, dropped)


def recording_frame(bag: BagData, config: SegmenterConfig) -> str:
    """The frame of a recording: the segmenter's ``frame_id`` (the node's parameter) if set,
    else the frame of most poses."""
    if not bag.poses:
        raise ValueError(f"{bag.path}: no poses on {bag.pose_topic}")
    return config.frame_id or main_frame(bag.triples())


def frame_rate(bag: BagData, frame: str) -> float | None:
    """The rate of the bag's poses in ``frame`` (Hz): the median interval between successive
    stamps in recorded order (a dropped frame or a time reset does not move it)."""
    stamps = np.array([p.stamp_ns for p in bag.poses if p.frame_id == frame], dtype=np.int64)
    return median_rate(np.diff(stamps) / NS)


def extract_bags(bags: Sequence[BagData], out_dir: str | Path, config: SegmenterConfig,
                 how: Labelling | None = None, persons: Sequence[str] | None = None,
                 force: bool = False, advance: Advance | None = None
                 ) -> tuple[list[Path], list[str]]:
    """Write the movements of every bag into the dataset ``out_dir`` (``<label>/<person>_<NNN>
    .csv``); return the files and one line of counts per bag. ``persons`` (one per bag) default
    to the bags' names. ``how`` None cuts by the bags' ground truth."""
    out_dir = Path(out_dir)
    if persons and len(persons) != len(bags):
        raise ValueError(f"--person given {len(persons)} time(s) for {len(bags)} bag(s); give "
                         "one per bag or none")
    names = [person_name(b.path, persons[i] if persons else None) for i, b in enumerate(bags)]
    if not force and out_dir.exists() and any(out_dir.iterdir()):
        raise FileExistsError(f"{out_dir}: not empty; pass --force to write into it")
    results = [_movements_of(bag, config, how, advance) for bag in bags]
    counters: dict[tuple[str, str], int] = {}
    written: list[Path] = []
    for name, (movements, _) in zip(names, results):
        written += write_movements(out_dir, name, movements, counters)
    return written, [line for _, line in results]


def label_bag(bag: BagData, out_path: str | Path, config: SegmenterConfig, how: Labelling,
              force: bool = False, storage: str | None = None,
              advance: Advance | None = None) -> str:
    """Write ``out_path``: ``bag``'s poses plus ground truth for its labelled forward reaches.
    Returns the line of counts. A recording played more than once (stamps that go back in
    time) gets the ground truth of its passes laid end to end (``passes``), which ``stream``,
    ``replay`` and ``extract`` read back pass by pass."""
    out_path = Path(out_path)
    check_output(out_path, force)  # before the labelling, not after it
    kept, dropped = label_recording(bag, config, how, advance)
    span = timeline_span([p.stamp_ns for p in bag.poses], bag.counted(config.frame_id))
    segments = [(c.onset_ns + c.pass_index * span, c.end_ns + c.pass_index * span, lab)
                for c, lab in kept]
    write_labelled_bag(out_path, bag, segments, force=force, storage=storage)
    return format_counts(str(bag.path), kept, dropped)
