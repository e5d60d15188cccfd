"""The online path, one for the node, ``stream`` and ``replay``: the segmenter that cuts the pose
stream into movements, the hand-off of the newest movement to the predictor, the scores of an
online run (the paper's Tables 5-6), the threshold sweep, the parameter files. No rclpy."""

from __future__ import annotations

from promp_predictor.online.handoff import LatestSlot, Predictor, Snapshot
from promp_predictor.online.param_file import load_params
from promp_predictor.online.pipeline import OnlinePrediction, run_stream
from promp_predictor.online.report import format_online_report, online_report
from promp_predictor.online.segmenter import Segmenter, SegmenterConfig, segmenter_config
from promp_predictor.online.sweep import format_sweep, parse_sweep
from promp_predictor.online.trace import OnlineTrace

__all__ = [
    "LatestSlot",
    "OnlinePrediction",
    "OnlineTrace",
    "Predictor",
    "Segmenter",
    "SegmenterConfig",
    "Snapshot",
    "format_online_report",
    "format_sweep",
    "load_params",
    "online_report",
    "parse_sweep",
    "run_stream",
    "segmenter_config",
]
