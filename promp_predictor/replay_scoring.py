"""Scoring a replay without DDS: match the labels that came back to the poses they answer, and
summarise what the node left unanswered. Pure core: no rclpy.

The node publishes, per snapshot, ``~/goal`` (stamped with the newest pose used) and then
``~/label``, both reliable. Each topic arrives in publication order, so the k-th label answers
the k-th goal; if their counts differ (a lost message), each label is paired with the newest
goal received before it instead.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field

from .constants import NONE_LABEL
from .report import online_report


@dataclass
class ReplayCapture:
    """What a replay sent and got back; times are ``time.monotonic()`` s."""

    classes: list[list[str]] = field(default_factory=list)  # each ~/classes received
    goals: list[tuple[int, float]] = field(default_factory=list)  # (stamp ns, received)
    labels: list[tuple[str, float]] = field(default_factory=list)  # (text, received)
    diagnostics: list[tuple[float, dict]] = field(default_factory=list)  # (received, values)
    published: dict[int, float] = field(default_factory=dict)  # stamp ns -> first published


def pair(goals: Sequence[tuple[int, float]], labels: Sequence[tuple[str, float]]
         ) -> tuple[list[tuple[int, str, float]], str]:
    """(stamp, label, label receive time) per label, and how they were paired."""
    if len(goals) == len(labels):
        return [(s, lab, t) for (s, _), (lab, t) in zip(goals, labels)], "index"
    times = [t for _, t in goals]
    out = []
    for lab, t in labels:
        i = bisect.bisect_right(times, t) - 1
        if i >= 0:
            out.append((goals[i][0], lab, t))
    return out, "receive_time"


def score(capture: ReplayCapture, stamps: Sequence[int],
          segments: Sequence[tuple[int, int, str]]) -> tuple[dict, dict]:
    """``report.online_report`` of a capture (latency: pose published -> label received), and
    the replay's own figures: what was published, received, paired and left unanswered."""
    pairs, pairing = pair(capture.goals, capture.labels)
    predictions = [(stamp, None if lab == NONE_LABEL else lab) for stamp, lab, _ in pairs]
    published = capture.published
    latencies = [(t - published[s]) * 1e3 for s, _, t in pairs if s in published]
    report = online_report(capture.classes[-1], segments, predictions, latencies)
    answered = {s for s, _ in capture.goals}
    answered_sorted = sorted(answered)
    in_movement = {s for s in stamps if any(a <= s <= b for a, b, _ in segments)}
    silent = [label for a, b, label in segments
              if bisect.bisect_right(answered_sorted, b) == bisect.bisect_left(answered_sorted, a)]
    figures = {
        "poses_published": len(published),
        "labels_received": len(capture.labels),
        "goals_received": len(capture.goals),
        "pairing": pairing,
        "answered_poses": len(answered & set(stamps)),
        "unanswered_poses": len(set(stamps) - answered),
        "unanswered_in_movements": len(in_movement - answered),
        "movements_without_predictions": len(silent),
    }
    return report, figures


def format_replay_summary(report: dict) -> str:
    """One line of what went over DDS: poses out and in, labels, what the node left unanswered."""
    r, counts = report["replay"], report["counts"]
    return (f"{r['poses_published']} poses published, {counts.get('received', '?')} received by "
            f"the node, {r['labels_received']} labels, {r['unanswered_poses']} poses never "
            f"answered ({r['unanswered_in_movements']} during labelled movements); snapshots "
            f"dropped by the worker's slot: {counts.get('slot_overwrites', '?')}")
