"""The online path without ROS: segment poses and predict after every accepted pose,
deterministic, the same code the node runs (``recordings.bag_stream`` runs a bag through it).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.methods import Method, Prediction
from promp_predictor.online.adapting import OnlineAdaptation
from promp_predictor.online.handoff import Predictor, Snapshot
from promp_predictor.online.passes import unrolled
from promp_predictor.online.segmenter import Segmenter, SegmenterConfig


@dataclass(frozen=True)
class OnlinePrediction:
    """One prediction of the online path and the movement state it was made from."""

    stamp_ns: int
    movement_id: int
    n_points: int
    prediction: Prediction
    forecast: Forecast | None = None  # with run_stream(forecast=True)


def run_stream(
    poses: Iterable[tuple[int, str, Sequence[float]]],
    method: Method,
    config: SegmenterConfig,
    threshold: float,
    latencies_ms: list[float] | None = None,
    adaptation: OnlineAdaptation | None = None,
    *,
    forecast: bool | Callable[[int], bool] = False,
) -> tuple[list[OnlinePrediction], Segmenter]:
    """Segment (stamp ns, frame, xyz) poses and predict after every accepted pose once ready.

    Deterministic. If ``latencies_ms`` is given, the compute time of each prediction (wall
    clock, ms) is appended to it; it does not affect the results. With ``adaptation``, each
    movement that ends adapts the method of the next ones (``adapting.OnlineAdaptation``).
    With ``forecast`` True, each prediction carries its forecast (``Predictor.forecast``),
    made after its latency is taken; a function of the stamp (ns): those whose stamp it
    accepts.
    """
    segmenter, predictor = Segmenter(config), Predictor()
    wants = forecast if callable(forecast) else (lambda _stamp: bool(forecast))
    out: list[OnlinePrediction] = []
    last: tuple[int, object] | None = None  # the newest snapshot's movement id and points
    for stamp, frame, xyz in poses:
        rejected = segmenter.push(stamp, frame, xyz) is not None
        if adaptation is not None and last is not None and segmenter.movement_id != last[0]:
            method = adaptation.finished(last[1], method) or method
            last = None
        if rejected or not segmenter.ready:
            continue
        start = time.perf_counter()
        snap = Snapshot(segmenter.movement_id, segmenter.points(), segmenter.last_stamp_ns,
                        method, threshold)
        prediction = predictor.predict(snap)
        last = (snap.movement_id, snap.points)
        if latencies_ms is not None:
            latencies_ms.append(1e3 * (time.perf_counter() - start))
        out.append(OnlinePrediction(snap.stamp_ns, snap.movement_id, len(snap.points),
                                    prediction,
                                    predictor.forecast(snap) if wants(snap.stamp_ns) else None))
    return out, segmenter


def laid_out_stamps(stamps: Sequence[int], predictions: Sequence[OnlinePrediction],
                    max_gap_ns: int, counts: Sequence[bool] | None = None) -> list[int]:
    """The stamp of each prediction with its pass laid end to end (``passes.unrolled``), as
    ``label`` writes the ground truth of a recording played more than once. ``stamps``: every
    pose's, in recorded order; the predictions were made from them in that order; ``counts``:
    which are in the segmenter's timeline (``passes.counted``)."""
    laid = unrolled(stamps, max_gap_ns, counts)
    out, i = [], 0
    for o in predictions:
        while i < len(stamps) and stamps[i] != o.stamp_ns:
            i += 1
        if i == len(stamps):
            raise ValueError(f"prediction at {o.stamp_ns} ns made from no pose, in order")
        out.append(laid[i])
    return out
