"""Passes of a recording whose header stamps go back in time (a bag played again or with
``--loop``, a clock set back): the one rule the node's time reset, replay scoring, ``label``,
``stream`` and ``extract`` share. Pure core: no rclpy.

A pass ends where a stamp is more than ``max_gap`` earlier than the latest stamp of its pass.
Ground truth of a recording with several passes is kept in one timeline without overlap by
laying the passes end to end: pass k's stamps shifted by k spans of the whole recording (its
latest stamp minus its earliest, plus a second). A single pass is not shifted.

A pose the segmenter rejects for what it is (``counted``: a zero stamp, a position that is not
finite, another frame) is not in its timeline: its stamp neither starts a pass nor extends one,
so that a driver's zero stamp or another sensor's clock on the topic is not a replay.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from promp_predictor.constants import NS


def is_time_reset(stamp: int, latest: int, max_gap_ns: int) -> bool:
    """Whether ``stamp`` starts a new pass: more than ``max_gap_ns`` earlier than ``latest``, the
    latest stamp of the pass so far (the rule the segmenter applies pose by pose)."""
    return stamp < latest - max_gap_ns


def unusable(stamp: int, xyz: Sequence[float]) -> str | None:
    """Why the segmenter rejects a pose whatever came before it: "nonfinite" (a coordinate
    that is not finite) or "stamp_zero" (a stamp not after 0); None if neither."""
    if not all(math.isfinite(float(v)) for v in xyz):
        return "nonfinite"
    if int(stamp) <= 0:
        return "stamp_zero"
    return None


def counted(poses: Iterable[tuple[int, str, Sequence[float]]], frame: str = "") -> list[bool]:
    """Whether each (stamp ns, frame, xyz) pose is in the segmenter's timeline: not
    ``unusable`` and in the frame it follows (``frame``, or where that is empty the first
    such pose's, as the node's ``frame_id``)."""
    out, locked = [], frame
    for stamp, frame_id, xyz in poses:
        ok = unusable(stamp, xyz) is None
        if ok and not locked:
            locked = frame_id
        out.append(ok and frame_id == locked)
    return out


def pass_starts(stamps: Sequence[int], max_gap_ns: int,
                counts: Sequence[bool] | None = None) -> list[int]:
    """Where each pass of ``stamps`` (in the order sent) begins: 0, then each time reset
    (``is_time_reset``) among the stamps that ``counts`` (``counted``; all if None)."""
    starts: list[int] = [0]
    latest: int | None = None
    for i, stamp in enumerate(stamps):
        if counts is not None and not counts[i]:
            continue
        if latest is not None and is_time_reset(stamp, latest, max_gap_ns):
            starts.append(i)
            latest = stamp
        latest = stamp if latest is None else max(latest, stamp)
    return starts


def pass_indices(stamps: Sequence[int], max_gap_ns: int,
                 counts: Sequence[bool] | None = None) -> list[int]:
    """The pass of each stamp (in the order sent); a stamp that does not count is in the pass
    it comes in."""
    starts = pass_starts(stamps, max_gap_ns, counts)
    ends = [*starts[1:], len(stamps)]
    return [k for k, (a, b) in enumerate(zip(starts, ends)) for _ in range(a, b)]


def pass_span(stamps: Sequence[int]) -> int:
    """The shift between consecutive passes laid end to end (ns): the stamps' range plus 1 s."""
    return int(max(stamps)) - int(min(stamps)) + NS if len(stamps) else NS


def timeline_span(stamps: Sequence[int], counts: Sequence[bool] | None) -> int:
    """``pass_span`` of the stamps that ``counts`` (``counted``; all if None): the one shift
    that ``label`` writes a recording's passes with and every reader takes."""
    return pass_span(counted_stamps(stamps, counts))


def counted_stamps(stamps: Sequence[int], counts: Sequence[bool] | None) -> list[int]:
    """The stamps that count (all where ``counts`` is None): what ``pass_span`` is taken over."""
    return list(stamps) if counts is None else [s for s, c in zip(stamps, counts) if c]


def unrolled(stamps: Sequence[int], max_gap_ns: int,
             counts: Sequence[bool] | None = None) -> list[int]:
    """Each stamp shifted by its pass times ``pass_span`` (of the stamps that count): the
    passes laid end to end."""
    span = timeline_span(stamps, counts)
    return [int(s) + k * span
            for s, k in zip(stamps, pass_indices(stamps, max_gap_ns, counts))]


def folded(segments: Sequence[tuple[int, int, str]], stamps: Sequence[int]
           ) -> list[tuple[int, tuple[int, int, str]]]:
    """(pass, (onset, end, label)) of ground truth laid end to end (as ``unrolled``), each
    movement back in its own pass's stamps; ``stamps``: the recording's."""
    if not len(stamps):
        return [(0, seg) for seg in segments]
    span, first = pass_span(stamps), int(min(stamps))
    out = []
    for onset, end, label in segments:
        k = max(0, (onset - first) // span)
        out.append((k, (onset - k * span, end - k * span, label)))
    return out
