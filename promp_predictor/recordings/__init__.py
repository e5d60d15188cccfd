"""Recordings: rosbag2 files (read, written, labelled), the targets file, and the movements
extracted from a recording into the dataset layout. No rclpy (the bags go through rosbags)."""

from __future__ import annotations

from promp_predictor.recordings.bag_stream import stream_bag
from promp_predictor.recordings.bagfile import (
    BagData,
    BagReadError,
    PoseRecord,
    labelled_segments,
    read_bag,
    write_bag,
)
from promp_predictor.recordings.extraction import (
    Labelling,
    extract_bags,
    label_bag,
    label_recording,
)
from promp_predictor.recordings.targets import Targets, load_targets

__all__ = [
    "BagData",
    "BagReadError",
    "Labelling",
    "PoseRecord",
    "Targets",
    "extract_bags",
    "label_bag",
    "label_recording",
    "labelled_segments",
    "load_targets",
    "read_bag",
    "stream_bag",
    "write_bag",
]
