"""What an online run publishes outside the labelled movements: the false alarms.

A robot acts on every label published, not only on those during the labelled reaches. The gaps
between labelled movements (and the stretch before the first and after the last) hold the hold
at the target, the return to rest and the rest; a class label published there is a false alarm,
except the *tail* of a reach: its own label, from its end on, while the hand holds at the target
until the segmenter's rest rule restarts the movement. That lasts ``reset_time`` (0.3 s by
default) once the hand is still, plus the time it takes to settle after the labelled end, so a
tail is bounded by ``TAIL_S``: the predictions after a movement's end that carry its own label,
from its end up to the first that does not, and at most ``TAIL_S`` after the end. Pure core.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

from promp_predictor.constants import NONE_LABEL as NONE

TAIL_S = 0.5  # the longest tail: reset_time 0.3 s + 0.2 s for the hand to settle at the target
NO_REACH = "no reach"  # the confusion row of the predictions outside every labelled movement
# Seconds of labels: each labelled prediction holds the topic until the next prediction, but
# counts for at most this long (a prediction is followed by the next pose's, 10 ms at 100 Hz).
MAX_HOLD_S = 0.1


def _ratio(num: float, den: float) -> float | None:
    return float(num) / den if den else None


def gaps_of(segments: Sequence[tuple[int, int, str]]) -> list[tuple[float, float, str | None]]:
    """The gaps around the labelled movements, in time order: (start ns, end ns, label of the
    movement that ends at its start, None before the first); open ends are infinite."""
    ordered = sorted(segments)
    starts = [float("-inf"), *(float(s[1]) for s in ordered)]
    ends = [*(float(s[0]) for s in ordered), float("inf")]
    labels = [None, *(s[2] for s in ordered)]
    return list(zip(starts, ends, labels))


def outside(segments: Sequence[tuple[int, int, str]],
            predictions: Sequence[tuple[int, str | None]], tail_s: float = TAIL_S
            ) -> tuple[list[list[tuple[int, str | None]]], int]:
    """The predictions of each gap (``gaps_of``) that are neither inside a labelled movement
    nor a tail, sorted by stamp, and how many were tails."""
    gaps = gaps_of(segments)
    starts = [g[0] for g in gaps]
    per: list[list[tuple[int, str | None]]] = [[] for _ in gaps]
    in_tail = [True] * len(gaps)
    tails = 0
    tail_ns = tail_s * 1e9
    for stamp, label in sorted(predictions, key=lambda p: p[0]):
        j = bisect.bisect_left(starts, stamp) - 1  # the gap that starts strictly before
        if j < 0 or stamp >= gaps[j][1]:
            continue  # inside (or at an edge of) a labelled movement
        start, _, own = gaps[j]
        if in_tail[j] and own is not None and label == own and stamp - start <= tail_ns:
            tails += 1
            continue
        in_tail[j] = False
        per[j].append((stamp, label))
    return per, tails


def false_alarms(segments: Sequence[tuple[int, int, str]],
                 predictions: Sequence[tuple[int, str | None]], labels: Sequence[str],
                 tail_s: float = TAIL_S) -> dict:
    """The false alarms of an online run: per gap whether a class label was published in it
    (``gap_alarm``, in time order), the share of gaps with one, the share of the predictions
    outside movements (tails left out) that carry a class label, the seconds of class labels
    outside movements, the tails left out, and the ``no_reach`` row: those predictions by label
    (None included)."""
    per, tails = outside(segments, predictions, tail_s)
    alarm = [any(label is not None for _, label in preds) for preds in per]
    n_out = sum(len(p) for p in per)
    labelled = sum(label is not None for preds in per for _, label in preds)
    stamps = sorted(p[0] for p in predictions)
    seconds = 0.0
    for (_, end, _), preds in zip(gaps_of(segments), per):
        for stamp, label in preds:
            if label is None:
                continue
            k = bisect.bisect_right(stamps, stamp)
            following = stamps[k] if k < len(stamps) else stamp
            seconds += min(following, end, stamp + MAX_HOLD_S * 1e9) - stamp
    row = dict.fromkeys([*labels, NONE], 0)
    for preds in per:
        for _, label in preds:
            key = NONE if label is None else label
            row[key] = row.get(key, 0) + 1
    return {"gaps": len(per), "gaps_with_label": sum(alarm),
            "gap_share": _ratio(sum(alarm), len(per)), "predictions": n_out,
            "labelled": labelled, "labelled_share": _ratio(labelled, n_out),
            "labelled_seconds": seconds / 1e9, "tail_predictions": tails, "tail_s": tail_s,
            "gap_alarm": alarm, "no_reach": row}


def precision_published(confusion: dict, no_reach: dict, labels: Sequence[str]
                        ) -> dict[str, float | None]:
    """Per class: its correct labels during movements over every label of it published, inside
    movements and outside them (outside counting as wrong; tails left out); None if never
    published."""
    out = {}
    for c in labels:
        published = sum(row.get(c, 0) for row in confusion.values()) + no_reach.get(c, 0)
        out[c] = _ratio(confusion.get(c, {}).get(c, 0), published)
    return out
