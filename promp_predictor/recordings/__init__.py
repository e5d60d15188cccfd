"""Recordings: rosbag2 files (read, written, labelled), the targets file, and the movements
extracted from a recording into the dataset layout. No rclpy (the bags go through rosbags)."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_EXPORTS = {
    "BagData": "bagfile",
    "PoseRecord": "bagfile",
    "BagReadError": "bagfile",
    "read_bag": "bagfile",
    "write_bag": "bagfile",
    "labelled_segments": "bagfile",
    "Targets": "targets",
    "load_targets": "targets",
    "Labelling": "extraction",
    "extract_bags": "extraction",
    "label_bag": "extraction",
    "label_recording": "extraction",
    "stream_bag": "bag_stream",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
