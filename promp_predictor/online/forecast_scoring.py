"""Scores of the forecasts an online run made (``stream --forecast``), against the recording's
own future. Pure core: no rclpy.

A prediction is scored when its stamp lies in a labelled movement of the ground truth
(``[onset, end]``, as ``report.online_report`` assigns it) before that movement's end. Its
forecast is read as the node publishes it: time 0 is the prediction's stamp (the newest pose
used). The true future is the recording's own, resampled to the model's rate: the positions
``i / rate`` s after the stamp for ``i = 1 .. k``, ``k = round((end - stamp) * rate)`` (at least
1), interpolated linearly between the poses of the movement by stamp, the last one the
movement's end point (its last pose at or before ``end``). So the true arrival is ``k / rate``
(the time to the end within half a sample) and the rows are ``core.forecast.scores.score_one``'s,
with the movement's duration ``end - onset``. The observed fraction of a prediction is
``(stamp - onset) / (end - onset)``; the summaries are pooled over every scored prediction
(``all``) and per bin of that fraction rounded to a tenth (``by_fraction``: "0.3" holds 25% to
35% observed, comparable to ``evaluate --forecast``'s 30%).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.forecast.scores import (
    DEFAULT_HORIZONS_S,
    score_one,
    summarise,
    summarise_by_fraction,
)

Segment = tuple[int, int, str]  # (onset ns, end ns, label)
BIN = 0.1  # the width of the observed-fraction bins


@dataclass(frozen=True)
class TruthTrack:
    """The recording's poses, in its ground truth's timeline: ``stamps_ns`` (n,) increasing
    (passes laid end to end, as the ground truth of a recording played more than once) and
    their positions ``xyz`` (n, 3)."""

    stamps_ns: np.ndarray
    xyz: np.ndarray

    def __post_init__(self) -> None:
        if self.xyz.shape != (len(self.stamps_ns), 3) or np.any(np.diff(self.stamps_ns) < 0):
            raise ValueError("a truth track is increasing stamps (n,) and positions (n, 3)")

    @classmethod
    def of(cls, stamps_ns: Sequence[int], xyz: np.ndarray) -> TruthTrack:
        """The track of poses in any order (sorted by stamp, stably)."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        return cls(stamps[order], np.asarray(xyz, dtype=float).reshape(-1, 3)[order])


def true_future(track: TruthTrack, segment: Segment, stamp_ns: int,
                rate_hz: float) -> np.ndarray | None:
    """The true future (k, 3) of a prediction at ``stamp_ns`` in ``segment`` (the module
    docstring's); None where the movement has no pose or ends at the stamp."""
    onset, end, _ = segment
    k = round((end - stamp_ns) * rate_hz / NS)
    lo = int(np.searchsorted(track.stamps_ns, onset, "left"))
    hi = int(np.searchsorted(track.stamps_ns, end, "right"))
    if k < 1 or hi - lo < 1:
        return None
    t = (track.stamps_ns[lo:hi] - onset).astype(float)
    at = np.minimum(stamp_ns - onset + np.arange(1, k + 1) * NS / rate_hz, float(end - onset))
    at[-1] = float(end - onset)
    points = track.xyz[lo:hi]
    return np.column_stack([np.interp(at, t, points[:, d]) for d in range(3)])


def _segment_of(segments: Sequence[Segment], onsets: list[int], stamp_ns: int
                ) -> Segment | None:
    """The segment (sorted by onset, ``onsets`` theirs) whose [onset, end] holds the stamp."""
    j = bisect.bisect_right(onsets, stamp_ns) - 1
    for k in (j, j - 1):  # movements do not overlap; they may touch
        if 0 <= k < len(segments) and segments[k][0] <= stamp_ns <= segments[k][1]:
            return segments[k]
    return None


def in_movements(stamps_ns: Sequence[int] | np.ndarray, segments: Sequence[Segment]
                 ) -> np.ndarray:
    """Whether each stamp lies in a segment's [onset, end] (bool, one per stamp)."""
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    if not segments:
        return np.zeros(len(stamps), dtype=bool)
    ordered = sorted(segments)
    onsets = np.array([s[0] for s in ordered], dtype=np.int64)
    ends = np.maximum.accumulate(np.array([s[1] for s in ordered], dtype=np.int64))
    j = np.searchsorted(onsets, stamps, "right") - 1
    return (j >= 0) & (stamps <= ends[np.maximum(j, 0)])


UPPER = (np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2]))  # xx xy xz yy yz zz


def published_forecast(positions: np.ndarray, rows: np.ndarray,
                       arrival: Sequence[float]) -> Forecast:
    """The ``Forecast`` of what the node published for one prediction: ``~/forecast/path``'s
    positions (n, 3) (the last one the goal, at the arrival), ``~/forecast/uncertainty``'s rows
    (n, 7: the time ahead and the covariance's upper triangle, NaN without one) and
    ``~/forecast/arrival`` (median, lo95, hi95; NaN without an interval). docs/ros.md."""
    positions, rows = np.asarray(positions, float), np.asarray(rows, float).reshape(-1, 7)
    if len(positions) != len(rows) or len(rows) == 0:
        raise ValueError(f"a published forecast's path ({len(positions)} poses) and "
                         f"uncertainty ({len(rows)} rows) do not match")
    covs = None
    if np.isfinite(rows[:, 1:]).all():
        covs = np.empty((len(rows), 3, 3))
        covs[:, UPPER[0], UPPER[1]] = rows[:, 1:]
        covs[:, UPPER[1], UPPER[0]] = rows[:, 1:]
    median, lo, hi = (float(v) for v in arrival)
    interval = (lo, hi) if np.isfinite([lo, hi]).all() else None
    return Forecast(rows[:, 0], positions, covs, positions[-1].copy(),
                    None if covs is None else covs[-1].copy(), median, interval)


def captured_forecasts(paths: Sequence[tuple[int, np.ndarray]], rows: Sequence[np.ndarray],
                       arrivals: Sequence[Sequence[float]]) -> list[tuple[int, Forecast]]:
    """(stamp, forecast) of each forecast a replay received: the i-th path, uncertainty and
    arrival are one forecast's (the node publishes them in that order, reliably)."""
    if not len(paths) == len(rows) == len(arrivals):
        raise ValueError(f"forecast messages do not pair: {len(paths)} paths, {len(rows)} "
                         f"uncertainties, {len(arrivals)} arrivals")
    return [(stamp, published_forecast(p, r, a))
            for (stamp, p), r, a in zip(paths, rows, arrivals)]


def forecast_rows(forecasts: Sequence[tuple[int, Forecast]], segments: Sequence[Segment],
                  track: TruthTrack, rate_hz: float,
                  horizons: Sequence[float] = DEFAULT_HORIZONS_S) -> list[tuple[float, dict]]:
    """(observed fraction, ``score_one`` row) of each (stamp ns, forecast) made during a
    labelled movement and before its end."""
    ordered = sorted(segments)
    onsets = [s[0] for s in ordered]
    rows = []
    for stamp, forecast in forecasts:
        segment = _segment_of(ordered, onsets, stamp)
        if segment is None:
            continue
        future = true_future(track, segment, stamp, rate_hz)
        if future is None:
            continue
        duration = (segment[1] - segment[0]) / NS
        fraction = (stamp - segment[0]) / (segment[1] - segment[0])
        rows.append((fraction, score_one(forecast, future, rate_hz, duration, horizons)))
    return rows


def observed_bin(fraction: float) -> float:
    """The bin of an observed fraction: the nearest multiple of ``BIN``, halves up (0.25 <= f
    < 0.35: 0.3)."""
    return round(math.floor(fraction / BIN + 0.5 + 1e-9) * BIN, 10)


def forecast_scores(forecasts: Sequence[tuple[int, Forecast]], segments: Sequence[Segment],
                    track: TruthTrack, rate_hz: float, method: str = "",
                    horizons: Sequence[float] = DEFAULT_HORIZONS_S) -> dict:
    """The ``"forecast"`` section of the online report: the method, the horizons, how many
    forecasts were made and scored, ``summarise`` over all scored ones (``all``) and per
    observed-fraction bin (``by_fraction``)."""
    rows = forecast_rows(forecasts, segments, track, rate_hz, horizons)
    return {"method": method, "horizons_s": [float(h) for h in horizons],
            "forecasts": len(forecasts), "scored": len(rows),
            "all": summarise(row for _, row in rows),
            "by_fraction": summarise_by_fraction((observed_bin(f), row) for f, row in rows)}


def format_forecast_scores(section: dict) -> str:
    """The ``"forecast"`` section as text: the errors and the coverage per fraction bin."""
    from promp_predictor.core.forecast.report import coverage_table, errors_table

    head = (f"forecasts of {section['method'] or 'the method'}: {section['scored']} of "
            f"{section['forecasts']} scored against the recording's own future (those during "
            "labelled movements, before their end); observed: the fraction's bin")
    if not section["scored"]:
        return head + "\nno forecast to score: none was made during a labelled movement"
    return "\n\n".join([head, "errors (cm: median / p90; arrival: median |error|, s / share "
                              "of the duration)\n"
                        + errors_table(section["by_fraction"], section["all"]),
                        "coverage of the 95% regions (mean size: radius, interval width)\n"
                        + coverage_table(section["by_fraction"], section["all"])])
