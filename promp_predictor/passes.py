"""Passes of a recording whose header stamps go back in time (a bag played again or with
``--loop``, a clock set back): the one rule the node's time reset, replay scoring, ``label``,
``stream`` and ``extract`` share. Pure core: no rclpy.

A pass ends where a stamp is more than ``max_gap`` earlier than the latest stamp of its pass.
Ground truth of a recording with several passes is kept in one timeline without overlap by
laying the passes end to end: pass k's stamps shifted by k spans of the whole recording (its
latest stamp minus its earliest, plus a second). A single pass is not shifted.
"""

from __future__ import annotations

from collections.abc import Sequence

from .constants import NS


def is_time_reset(stamp: int, latest: int, max_gap_ns: int) -> bool:
    """Whether ``stamp`` starts a new pass: more than ``max_gap_ns`` earlier than ``latest``, the
    latest stamp of the pass so far (the rule the segmenter applies pose by pose)."""
    return stamp < latest - max_gap_ns


def pass_starts(stamps: Sequence[int], max_gap_ns: int) -> list[int]:
    """Where each pass of ``stamps`` (in the order sent) begins: 0, then each time reset
    (``is_time_reset``)."""
    starts: list[int] = [0]
    latest = stamps[0] if len(stamps) else 0
    for i, stamp in enumerate(stamps):
        if is_time_reset(stamp, latest, max_gap_ns):
            starts.append(i)
            latest = stamp
        latest = max(latest, stamp)
    return starts


def pass_indices(stamps: Sequence[int], max_gap_ns: int) -> list[int]:
    """The pass of each stamp (in the order sent)."""
    starts = pass_starts(stamps, max_gap_ns)
    ends = [*starts[1:], len(stamps)]
    return [k for k, (a, b) in enumerate(zip(starts, ends)) for _ in range(a, b)]


def pass_span(stamps: Sequence[int]) -> int:
    """The shift between consecutive passes laid end to end (ns): the stamps' range plus 1 s."""
    return int(max(stamps)) - int(min(stamps)) + NS if len(stamps) else NS


def unrolled(stamps: Sequence[int], max_gap_ns: int) -> list[int]:
    """Each stamp shifted by its pass times ``pass_span``: the passes laid end to end."""
    span = pass_span(stamps)
    return [int(s) + k * span for s, k in zip(stamps, pass_indices(stamps, max_gap_ns))]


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
