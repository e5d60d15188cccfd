"""A recorded bag through the online path, deterministic and without DDS (``stream``): every
pose as the node would take it, and the online report of what it predicted."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from promp_predictor.constants import NS
from promp_predictor.core.methods import make_method
from promp_predictor.core.model_loading import load_model
from promp_predictor.core.params import check_params
from promp_predictor.online.adapting import OnlineAdaptation
from promp_predictor.online.pipeline import OnlinePrediction, laid_out_stamps, run_stream
from promp_predictor.online.report import online_report
from promp_predictor.online.segmenter import Segmenter, segmenter_config
from promp_predictor.recordings.bagfile import labelled_segments, read_bag
from promp_predictor.recordings.targets import load_targets


def stream_bag(bag_path: str | Path, model_path: str | Path | None,
               params: dict | None = None, pose_topic: str | None = None,
               trace=None, advance: Callable[[int], None] | None = None) -> dict:
    """Replay a bag through the online path and score it: ``report.online_report`` plus
    ``bag``, ``model``, ``method``, ``threshold`` and the segmenter ``counts``.

    ``model_path`` None or "" falls back to ``params["model_path"]``, then to the demo model
    shipped in the package. Latencies are the compute time per prediction on this machine.
    ``pose_topic`` None reads the bag's only pose topic; a ``trace.OnlineTrace`` given as
    ``trace`` records every prediction; ``advance(k)`` is told of each k poses done. A bag
    whose stamps go back in time (played more than once) is scored pass by pass, each
    prediction against the ground truth of its own pass (``passes``).
    """
    checked = check_params(dict(params or {}), "stream_bag parameters")
    path, model = load_model(model_path or checked["model_path"])
    bag = read_bag(bag_path, pose_topic)
    if not bag.poses:
        raise ValueError(f"{bag_path}: no poses to stream (topic {bag.pose_topic})")
    segments = labelled_segments(bag)
    latencies: list[float] = []

    def poses() -> Iterable[tuple[int, str, Sequence[float]]]:
        for i, p in enumerate(bag.poses, start=1):
            yield p.stamp_ns, p.frame_id, p.xyz
            if advance is not None and (i % 500 == 0 or i == len(bag.poses)):
                advance(i % 500 or 500)

    predictions, segmenter, adaptation = stream_poses(poses(), checked, model, latencies)
    laid = laid_out_stamps([p.stamp_ns for p in bag.poses], predictions,
                           round(checked["max_gap"] * NS), bag.counted(checked["frame_id"]))
    labelled_predictions = [(s, o.prediction.label) for s, o in zip(laid, predictions)]
    report = online_report(model.classes, segments, labelled_predictions, latencies)
    if trace is not None:
        trace.record(model.classes, segments, [(s, o.prediction.proba, o.prediction.label)
                                               for s, o in zip(laid, predictions)],
                     checked["threshold"])
    extra = {"second_half": second_half(model.classes, segments, labelled_predictions)}
    if adaptation is not None:
        extra["adaptation"] = dict(adaptation.counts)
    return {**report, "bag": str(bag_path), "model": path, "method": checked["method"],
            "threshold": checked["threshold"], "counts": dict(segmenter.counts), **extra}


def stream_poses(poses: Iterable[tuple[int, str, Sequence[float]]], params: dict, model,
                 latencies: list[float] | None = None
                 ) -> tuple[list[OnlinePrediction], Segmenter, OnlineAdaptation | None]:
    """(stamp ns, frame, xyz) poses through the online path as the node runs it with the checked
    ``params``: ``model``'s method, the segmenter, the threshold and the adaptation they ask for
    (``online_adaptation``). The predictions, the segmenter and the adaptation (None without
    ``adapt``)."""
    method = make_method(params["method"], model)
    adaptation = online_adaptation(params, model)
    predictions, segmenter = run_stream(poses, method, segmenter_config(params, model.rate_hz),
                                        params["threshold"], latencies, adaptation)
    return predictions, segmenter, adaptation


def second_half(classes, segments, predictions) -> dict:
    """First correct and decision fraction over the later half of the movements (by onset):
    where an adapting model has seen the first half."""
    late = sorted(segments)[len(segments) // 2:]
    report = online_report(classes, late, predictions)
    return {"movements": len(late), "first_correct": report["first_correct"]["all"],
            "decision_fraction": report["decision_fraction"]}


def online_adaptation(params: dict, model) -> OnlineAdaptation | None:
    """The ``OnlineAdaptation`` the checked parameters ``params`` ask for (``adapt``), of
    ``model``; None without ``adapt``. ValueError for a targets file that does not load."""
    if not params["adapt"]:
        return None
    targets = None
    if params["targets_path"]:
        targets = load_targets(params["targets_path"])
    return OnlineAdaptation(model, params["method"], params["adapt_min_probability"], targets,
                            params["onset_distance"])
