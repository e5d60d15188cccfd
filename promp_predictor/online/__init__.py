"""The online path, one for the node, ``stream`` and ``replay``: the segmenter that cuts the pose
stream into movements, the hand-off of the newest movement to the predictor, the scores of an
online run (the paper's Tables 5-6), the threshold sweep, the parameter files. No rclpy."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_EXPORTS = {
    "Segmenter": "segmenter",
    "SegmenterConfig": "segmenter",
    "segmenter_config": "segmenter",
    "Predictor": "handoff",
    "Snapshot": "handoff",
    "LatestSlot": "handoff",
    "OnlinePrediction": "pipeline",
    "run_stream": "pipeline",
    "online_report": "report",
    "format_online_report": "report",
    "OnlineTrace": "trace",
    "parse_sweep": "sweep",
    "format_sweep": "sweep",
    "load_params": "param_file",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
