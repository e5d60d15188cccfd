"""Scoring a replay without DDS: match the labels that came back to the poses they answer, and
summarise what the node left unanswered. Pure core: no rclpy.

The node publishes, per snapshot, ``~/goal`` (stamped with the newest pose used) and then
``~/label``, both reliable. Each topic arrives in publication order, so the k-th label answers
the k-th goal; if their counts differ (a lost message), each label is paired with the newest
goal received before it instead.

Stamps that go back in time (a bag played again or in a loop, or a recording of such a replay)
are scored in passes, as the node sees them: a pass ends where a stamp is more than ``max_gap``
earlier than the latest of its pass (the node's time reset). A goal belongs to the pass that
published its stamp last before the goal came, a label to the pass of the goals received just
before it, and labels are paired with goals within their pass. A movement belongs to each pass
that published a pose inside it; the ground truth of a bag that itself holds several passes
(``label`` of a looped recording lays them end to end, ``passes``) goes to the passes played
from its own pass. The report lays the passes end to end (pass k's stamps
shifted by k spans of the whole replay), as if they had been recorded one after the other, and
adds each pass's own report under ``"passes"``; a single pass is scored as it always was.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from promp_predictor.constants import NONE_LABEL, NS
from promp_predictor.core.params import DEFAULT_PARAMS
from promp_predictor.online.passes import counted_stamps, folded, pass_span, pass_starts
from promp_predictor.online.report import online_report

Segment = tuple[int, int, str]


@dataclass
class ReplayCapture:
    """What a replay sent and got back; times are ``time.monotonic()`` s."""

    classes: list[list[str]] = field(default_factory=list)  # each ~/classes received
    goals: list[tuple[int, float]] = field(default_factory=list)  # (stamp ns, received)
    labels: list[tuple[str, float]] = field(default_factory=list)  # (text, received)
    diagnostics: list[tuple[float, dict]] = field(default_factory=list)  # (received, values)
    published: list[tuple[int, float]] = field(default_factory=list)
    """(stamp ns, published) of each pose, in the order they went out"""
    probabilities: list[tuple[tuple[float, ...], float]] = field(default_factory=list)
    """(values, received) of each ~/probabilities, when the replay asked for them"""
    forecast_paths: list[tuple[int, np.ndarray]] = field(default_factory=list)
    """(stamp ns, positions (n, 3)) of each ~/forecast/path, when the replay asked for them"""
    forecast_rows: list[np.ndarray] = field(default_factory=list)
    """each ~/forecast/uncertainty's rows (n, 7: t, xx, xy, xz, yy, yz, zz)"""
    forecast_arrivals: list[tuple[float, float, float]] = field(default_factory=list)
    """each ~/forecast/arrival (median, lo95, hi95)"""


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


def _split(items: Sequence, starts: Sequence[int]) -> list[list]:
    return [list(items[a:b]) for a, b in zip(starts, [*starts[1:], len(items)])]


@dataclass
class ReplayPass:
    """One pass of a replay: what it sent, what came back for it, its movements."""

    published: dict[int, float]  # stamp ns -> first published in this pass
    stamps: set[int]  # the stamps the replay was to send in this pass
    segments: list[Segment] = field(default_factory=list)
    goals: list[tuple[int, float]] = field(default_factory=list)
    labels: list[tuple[str, float]] = field(default_factory=list)
    probabilities: list[tuple[tuple[float, ...], float]] = field(default_factory=list)


def _first_published(sent: Sequence[tuple[int, float]]) -> dict[int, float]:
    out: dict[int, float] = {}
    for stamp, t in sent:
        out.setdefault(stamp, t)
    return out


def _goal_pass(passes: list[ReplayPass]) -> Callable[[tuple[int, float]], int]:
    """goal -> the index of the pass that published its stamp last before it came."""
    when: dict[int, list[tuple[float, int]]] = {}
    for k, p in enumerate(passes):
        for stamp, t in p.published.items():
            when.setdefault(stamp, []).append((t, k))
    starts = [min(p.published.values(), default=0.0) for p in passes]

    def of(goal: tuple[int, float]) -> int:
        sent = when.get(goal[0], [])
        i = bisect.bisect_right(sent, (goal[1], len(passes))) - 1
        return sent[i][1] if i >= 0 else max(bisect.bisect_right(starts, goal[1]) - 1, 0)

    return of


def _by_receive_time(items: Sequence[tuple], passes: list[ReplayPass]) -> list[int]:
    """The pass of each (value, received) item: that of the goals received just before it."""
    firsts = [(p.goals[0][1], k) for k, p in enumerate(passes) if p.goals] or [(0.0, 0)]
    times = [t for t, _ in firsts]
    return [firsts[max(bisect.bisect_right(times, t) - 1, 0)][1] for _, t in items]


def split_passes(capture: ReplayCapture, stamps: Sequence[int], segments: Sequence[Segment],
                 max_gap_ns: int, counts: Sequence[bool] | None = None) -> list[ReplayPass]:
    """The passes of a replay (see the module docstring); ``counts``: which of ``stamps`` are
    in the node's timeline (``passes.counted``; all if None), the poses published being
    ``stamps`` in that order."""
    sent = counts if counts is None else list(counts)[:len(capture.published)]
    starts = pass_starts([s for s, _ in capture.published], max_gap_ns, sent)
    intended = _split(list(stamps), pass_starts(list(stamps), max_gap_ns, counts))
    passes = [ReplayPass(_first_published(sent), set(intended[k]) if k < len(intended) else set())
              for k, sent in enumerate(_split(capture.published, starts))]
    if len(passes) == 1:  # scored as it always was: every movement, every answer
        passes[0].segments = list(segments)
        passes[0].goals, passes[0].labels = list(capture.goals), list(capture.labels)
        passes[0].probabilities = list(capture.probabilities)
        return passes
    sorted_sent = [sorted(p.published) for p in passes]
    truth = folded(segments, counted_stamps(stamps, counts))  # by its own pass q
    laps = max((q for q, _ in truth), default=0) + 1
    for q, seg in truth:
        inside = [k for k, sent in enumerate(sorted_sent) if k % laps == q
                  and bisect.bisect_right(sent, seg[1]) > bisect.bisect_left(sent, seg[0])]
        for k in inside or [q if q < len(passes) else 0]:
            passes[k].segments.append(seg)
    goal_pass = _goal_pass(passes)
    for goal in capture.goals:
        passes[goal_pass(goal)].goals.append(goal)
    for label, k in zip(capture.labels, _by_receive_time(capture.labels, passes)):
        passes[k].labels.append(label)
    for proba, k in zip(capture.probabilities, _by_receive_time(capture.probabilities, passes)):
        passes[k].probabilities.append(proba)
    return passes


def pass_offsets(passes: Sequence[ReplayPass]) -> list[int]:
    """The shift of each pass's stamps that lays the passes end to end: k spans of the replay
    (its stamps and movements) plus a second."""
    bounds = [v for p in passes for v in (*p.published, *p.stamps)]
    bounds += [v for p in passes for a, b, _ in p.segments for v in (a, b)]
    span = pass_span(bounds)
    return [k * span for k in range(len(passes))]


def unrolled_segments(passes: Sequence[ReplayPass]) -> list[Segment]:
    """Every pass's movements, its stamps shifted by ``pass_offsets``."""
    return [(a + off, b + off, label) for p, off in zip(passes, pass_offsets(passes))
            for a, b, label in p.segments]


def _pass_figures(p: ReplayPass, answered: set[int]) -> dict[str, int]:
    """What the node left unanswered in one pass."""
    in_movement = {s for s in p.stamps if any(a <= s <= b for a, b, _ in p.segments)}
    answered_sorted = sorted(answered)
    silent = [label for a, b, label in p.segments
              if bisect.bisect_right(answered_sorted, b) == bisect.bisect_left(answered_sorted, a)]
    return {"answered_poses": len(answered & p.stamps),
            "unanswered_poses": len(p.stamps - answered),
            "unanswered_in_movements": len(in_movement - answered),
            "movements_without_predictions": len(silent)}


def score(capture: ReplayCapture, stamps: Sequence[int], segments: Sequence[Segment],
          max_gap_s: float = DEFAULT_PARAMS["max_gap"],
          counts: Sequence[bool] | None = None) -> tuple[dict, dict]:
    """``report.online_report`` of a capture (latency: pose published -> label received), and
    the replay's own figures: what was published, received, paired and left unanswered.
    ``stamps``: the poses' stamps in the order the replay was to send them; ``max_gap_s``: the
    node's, which tells a time reset (a new pass) from a late pose; ``counts``: which poses
    are in its timeline (``passes.counted``)."""
    passes = split_passes(capture, stamps, segments, round(max_gap_s * NS), counts)
    classes = capture.classes[-1]
    pooled: dict[str, list] = {"predictions": [], "latencies": []}
    reports, hows = [], []
    figures = dict.fromkeys(("answered_poses", "unanswered_poses", "unanswered_in_movements",
                             "movements_without_predictions"), 0)
    for p, off in zip(passes, pass_offsets(passes)):
        pairs, how = pair(p.goals, p.labels)
        predictions = [(stamp, None if lab == NONE_LABEL else lab) for stamp, lab, _ in pairs]
        latencies = [(t - p.published[s]) * 1e3 for s, _, t in pairs if s in p.published]
        reports.append(online_report(classes, p.segments, predictions, latencies))
        pooled["predictions"] += [(stamp + off, lab) for stamp, lab in predictions]
        pooled["latencies"] += latencies
        hows.append(how)
        for key, value in _pass_figures(p, {s for s, _ in p.goals}).items():
            figures[key] += value
    report = reports[0] if len(passes) == 1 else {
        **online_report(classes, unrolled_segments(passes), pooled["predictions"],
                        pooled["latencies"]), "passes": reports}
    figures = {
        "poses_published": sum(len(p.published) for p in passes),
        "labels_received": len(capture.labels),
        "goals_received": len(capture.goals),
        "pairing": "index" if all(h == "index" for h in hows) else "receive_time",
        **figures,
        **({"passes": len(passes)} if len(passes) > 1 else {}),
    }
    return report, figures


def traced(capture: ReplayCapture, passes: Sequence[ReplayPass] | None = None
           ) -> list[tuple[int, tuple[float, ...] | None, str | None]]:
    """(stamp ns, probabilities or None, label or None) of each label that came back, for a
    ``trace.OnlineTrace``: the probabilities are paired with the goals as the labels are.
    With ``passes`` (``split_passes``), pass by pass, the stamps shifted as the report's are
    (score the trace against ``unrolled_segments(passes)``)."""
    if passes is None:
        passes = [ReplayPass({}, set(), [], capture.goals, capture.labels, capture.probabilities)]
    out = []
    for p, off in zip(passes, pass_offsets(passes) if len(passes) > 1 else [0]):
        proba_of = {s: v for s, v, _ in pair(p.goals, p.probabilities)[0]}
        out += [(s + off, proba_of.get(s), None if lab == NONE_LABEL else lab)
                for s, lab, _ in pair(p.goals, p.labels)[0]]
    return out


def record_trace(trace, capture: ReplayCapture, stamps: Sequence[int],
                 segments: Sequence[Segment], max_gap_s: float, threshold: float,
                 counts: Sequence[bool] | None = None) -> None:
    """Record a replay's answers in a ``trace.OnlineTrace``, pass by pass as ``score`` does."""
    passes = split_passes(capture, stamps, segments, round(max_gap_s * NS), counts)
    trace.record(capture.classes[-1], unrolled_segments(passes), traced(capture, passes),
                 threshold)


def format_replay_summary(report: dict) -> str:
    """One line of what went over DDS: poses out and in, labels, what the node left unanswered."""
    r, counts = report["replay"], report["counts"]
    line = (f"{r['poses_published']} poses published, {counts.get('received', '?')} received by "
            f"the node, {r['labels_received']} labels, {r['unanswered_poses']} poses never "
            f"answered ({r['unanswered_in_movements']} during labelled movements); snapshots "
            f"dropped by the worker's slot: {counts.get('slot_overwrites', '?')}")
    if "passes" not in r:
        return line
    last = ", ".join("-" if p["last_correct"]["all"] is None else f"{p['last_correct']['all']:.1%}"
                     for p in report.get("passes", []))
    return (f"{line}\n{r['passes']} passes (the stamps went back in time between them), "
            f"scored one by one and pooled; last prediction correct per pass: {last}")
