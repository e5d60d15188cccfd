"""A recorded bag through the online path, deterministic and without DDS (``stream``): every
pose as the node would take it, and the online report of what it predicted."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.methods import make_method
from promp_predictor.core.model_loading import load_model
from promp_predictor.core.params import check_params
from promp_predictor.online.adapting import OnlineAdaptation
from promp_predictor.online.forecast_scoring import TruthTrack, forecast_scores, in_movements
from promp_predictor.online.passes import unrolled
from promp_predictor.online.pipeline import OnlinePrediction, laid_out_stamps, run_stream
from promp_predictor.online.report import online_report
from promp_predictor.online.segmenter import Segmenter, segmenter_config
from promp_predictor.recordings.bagfile import labelled_segments, read_bag
from promp_predictor.recordings.targets import load_targets


def stream_bag(bag_path: str | Path, model_path: str | Path | None,
               params: dict | None = None, pose_topic: str | None = None,
               trace=None, advance: Callable[[int], None] | None = None,
               forecast: bool = False) -> dict:
    """Replay a bag through the online path and score it: ``report.online_report`` plus
    ``bag``, ``model``, ``method``, ``threshold`` and the segmenter ``counts``.

    ``model_path`` None or "" falls back to ``params["model_path"]``, then to the demo model
    shipped in the package. Latencies are the compute time per prediction on this machine.
    ``pose_topic`` None reads the bag's only pose topic; a ``trace.OnlineTrace`` given as
    ``trace`` records every prediction; ``advance(k)`` is told of each k poses done. A bag
    whose stamps go back in time (played more than once) is scored pass by pass, each
    prediction against the ground truth of its own pass (``passes``). With ``forecast``, each
    prediction's forecast during a labelled movement is scored against the recording's own
    future (``"forecast"``: ``online.forecast_scoring``).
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

    track, wanted = forecast_plan(bag, checked, segments) if forecast else (None, False)
    predictions, segmenter, adaptation = stream_poses(poses(), checked, model, latencies,
                                                      wanted)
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
    if track is not None:
        made = [(s, o.forecast) for s, o in zip(laid, predictions) if o.forecast is not None]
        extra["forecast"] = forecast_scores(made, segments, track, model.rate_hz,
                                            checked["method"])
    return {**report, "bag": str(bag_path), "model": path, "method": checked["method"],
            "threshold": checked["threshold"], "counts": dict(segmenter.counts), **extra}


def forecast_plan(bag, params: dict, segments: Sequence[tuple[int, int, str]]
                  ) -> tuple[TruthTrack, Callable[[int], bool]]:
    """What ``stream --forecast`` scores against: the bag's poses (``TruthTrack``), laid out and
    counted as ``bagfile.truth_movements`` reads them, and which poses' predictions to
    forecast: those during a labelled movement (by their stamp as recorded; in any pass)."""
    counts = bag.counted(params["frame_id"])
    laid = np.array(unrolled(bag.stamps_ns.tolist(), round(params["max_gap"] * NS), counts),
                    dtype=np.int64)
    keep = np.array(counts, dtype=bool)
    wanted = set(bag.stamps_ns[keep & in_movements(laid, segments)].tolist())
    return TruthTrack.of(laid[keep], bag.xyz[keep]), wanted.__contains__


def stream_poses(poses: Iterable[tuple[int, str, Sequence[float]]], params: dict, model,
                 latencies: list[float] | None = None,
                 forecast: bool | Callable[[int], bool] = False
                 ) -> tuple[list[OnlinePrediction], Segmenter, OnlineAdaptation | None]:
    """(stamp ns, frame, xyz) poses through the online path as the node runs it with the checked
    ``params``: ``model``'s method, the segmenter, the threshold and the adaptation they ask for
    (``online_adaptation``). The predictions (with their forecasts with ``forecast``:
    ``run_stream``'s), the segmenter and the adaptation (None without ``adapt``)."""
    method = make_method(params["method"], model)
    adaptation = online_adaptation(params, model)
    predictions, segmenter = run_stream(poses, method, segmenter_config(params, model.rate_hz),
                                        params["threshold"], latencies, adaptation,
                                        forecast=forecast)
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
