"""Scores of an online run: predictions made while labelled movements were under way.

A prediction is (header stamp ns of the newest pose it used, label or None). It belongs to the
labelled movement whose [onset, end] contains its stamp; those outside every labelled movement
(rest, hold, return) are scored as what they are, false alarms when they carry a class label
(``false_alarms``). Ratios with nothing to count (0/0) are None, so that
the report stays valid JSON.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence

import numpy as np

from promp_predictor.constants import NONE_LABEL as NONE
from promp_predictor.core.tables import format_rows, percent
from promp_predictor.online.false_alarms import NO_REACH, TAIL_S, false_alarms, precision_published


def _ratio(num: float, den: float) -> float | None:
    return float(num) / den if den else None


def _assign(
    segments: Sequence[tuple[int, int, str]], predictions: Sequence[tuple[int, str | None]]
) -> list[list[tuple[int, str | None]]]:
    """The predictions of each segment (in the given order), sorted by stamp."""
    order = sorted(range(len(segments)), key=lambda i: segments[i][0])
    onsets = [segments[i][0] for i in order]
    per: list[list[tuple[int, str | None]]] = [[] for _ in segments]
    for stamp, label in sorted(predictions, key=lambda p: p[0]):
        j = bisect.bisect_right(onsets, stamp) - 1
        # segments do not overlap in a bag; check the one before too in case they touch
        for k in (j, j - 1):
            if 0 <= k < len(order) and segments[order[k]][0] <= stamp <= segments[order[k]][1]:
                per[order[k]].append((stamp, label))
                break
    return per


def _decision_fraction(onset: int, end: int, preds: list[tuple[int, str | None]],
                       label: str) -> float:
    """Elapsed fraction at the first prediction from which all later ones are ``label``."""
    i = len(preds)
    while i > 0 and preds[i - 1][1] == label:
        i -= 1
    return (preds[i][0] - onset) / (end - onset) if end > onset else 0.0


def online_report(
    classes: Sequence[str],
    segments: Sequence[tuple[int, int, str]],
    predictions: Sequence[tuple[int, str | None]],
    latencies_ms: Sequence[float] | None = None,
    tail_s: float = TAIL_S,
) -> dict:
    """Confusion (with a None column), first/last correct per class, accuracy, precision,
    decision fraction and latency percentiles of an online run.

    - ``first_correct``: fraction of movements whose first non-None prediction is right;
      ``last_correct``: fraction whose last prediction (None included) is right. A movement
      without any prediction counts as not correct for both; ``movements`` counts it.
    - ``accuracy``: over every prediction during labelled movements, None counting wrong;
      ``precision[c]``: TP / (TP + FP) over non-None predictions (0.0 if ``c`` never predicted).
    - ``decision_fraction``: over the movements that end correct, the mean fraction of the
      movement's duration (from its onset) elapsed at the first prediction from which it was
      correct and stayed correct to the end; movements that do not end correct are left out.
    - ``false_alarms``: the predictions outside every labelled movement, a reach's tail
      (``tail_s``) left out: per gap whether a class label was published in it, the shares
      and seconds of class labels, and the ``no_reach`` confusion row (``false_alarms.py``);
      ``precision_published[c]``: correct ``c`` labels over every ``c`` label published,
      outside movements counting as wrong (None if never published).
    - ``latency_ms``: p50, p99 and max of ``latencies_ms``; None values without latencies.

    Labels in ``segments`` or ``predictions`` that are not in ``classes`` are appended to it;
    ``unknown_classes``: the movements' labels among them (the model cannot name them)."""
    report = _in_movements(classes, segments, predictions, latencies_ms)
    labels = report["classes"]
    alarms = false_alarms(segments, predictions, labels, tail_s)
    return {**report, "false_alarms": alarms,
            "precision_published": precision_published(report["confusion"], alarms["no_reach"],
                                                       labels)}


def _in_movements(classes: Sequence[str], segments: Sequence[tuple[int, int, str]],
                  predictions: Sequence[tuple[int, str | None]],
                  latencies_ms: Sequence[float] | None) -> dict:
    """``online_report`` but its scores of what is published outside the movements."""
    labels = list(dict.fromkeys(classes))
    unknown = sorted({s[2] for s in segments} - set(labels))
    extra = {s[2] for s in segments} | {p[1] for p in predictions if p[1] is not None}
    labels += sorted(extra - set(labels))
    per = _assign(segments, predictions)
    confusion = {a: dict.fromkeys([*labels, NONE], 0) for a in labels}
    first = dict.fromkeys(labels, 0)
    last = dict.fromkeys(labels, 0)
    total = dict.fromkeys(labels, 0)
    fractions: list[float] = []
    for (onset, end, actual), preds in zip(segments, per):
        total[actual] += 1
        for _, label in preds:
            confusion[actual][NONE if label is None else label] += 1
        decided = [lab for _, lab in preds if lab is not None]
        first[actual] += int(bool(decided) and decided[0] == actual)
        if preds and preds[-1][1] == actual:
            last[actual] += 1
            fractions.append(_decision_fraction(onset, end, preds, actual))
    n_pred = sum(len(p) for p in per)
    correct = sum(confusion[c][c] for c in labels)
    predicted = {c: sum(confusion[a][c] for a in labels) for c in labels}
    latency = latency_summary(latencies_ms)
    n_mov = len(segments)
    return {
        "classes": labels,
        "movements": n_mov,
        "predictions": n_pred,
        "confusion": confusion,
        "first_correct": {**{c: _ratio(first[c], total[c]) for c in labels},
                          "all": _ratio(sum(first.values()), n_mov)},
        "last_correct": {**{c: _ratio(last[c], total[c]) for c in labels},
                         "all": _ratio(sum(last.values()), n_mov)},
        "accuracy": _ratio(correct, n_pred),
        "precision": {c: _ratio(confusion[c][c], predicted[c]) or 0.0 for c in labels},
        "decision_fraction": float(np.mean(fractions)) if fractions else None,
        "latency_ms": latency,
        "unknown_classes": unknown,
    }


def unknown_classes_warning(unknown: Sequence[str], known: Sequence[str], where: str) -> str:
    """The warning for movements of classes the model does not know."""
    return (f"warning: {where}: class(es) {', '.join(unknown)} not in the model "
            f"({', '.join(known)}): their movements count as wrong")


def latency_summary(latencies_ms: Sequence[float] | np.ndarray | None) -> dict:
    """p50, p99 and max (ms) of latencies; None values when there are none."""
    if latencies_ms is None or len(latencies_ms) == 0:
        return {"p50": None, "p99": None, "max": None}
    lat = np.asarray(latencies_ms, dtype=float)
    return {"p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max())}


def _pct(value: float | None) -> str:
    return "-" if value is None else percent(value)


def format_online_report(report: dict) -> str:
    """The paper's Table 5 (confusion with None), Table 6 (first/last correct), precision,
    decision fraction and latency, as text."""
    labels = report["classes"]
    cols = [*labels, NONE]
    rows = [["actual \\ predicted", *cols]]
    rows += [[a, *(str(report["confusion"][a][c]) for c in cols)] for a in labels]
    alarms = report.get("false_alarms")
    if alarms is not None:  # the predictions outside every movement
        rows.append([NO_REACH, *(str(alarms["no_reach"].get(c, 0)) for c in cols)])
    parts = [f"{report['movements']} labelled movements, {report['predictions']} predictions "
             "during them", "Table 5: predictions during movements (and outside them: "
             f"{NO_REACH})\n" + format_rows(rows)]
    rows = [["", *labels, "All"]]
    for key, name in (("first_correct", "first prediction"), ("last_correct", "last prediction")):
        rows.append([name, *(_pct(report[key][c]) for c in [*labels, "all"])])
    parts.append("Table 6: movements correctly predicted\n" + format_rows(rows)
                 + f"\naccuracy over all predictions: {_pct(report['accuracy'])}")
    rows = [["precision", *(_pct(report["precision"][c]) for c in labels)]]
    if "precision_published" in report:
        rows.append(["precision published", *(_pct(report["precision_published"][c])
                                              for c in labels)])
    parts.append(format_rows([["", *labels], *rows]))
    if alarms is not None:
        parts.append(format_false_alarms(alarms))
    parts.append("decision fraction (movements ending correct): "
                 + _pct(report["decision_fraction"]))
    lat = report["latency_ms"]
    if lat.get("p50") is not None:
        parts.append(f"latency: p50 {lat['p50']:.2f} ms, p99 {lat['p99']:.2f} ms, "
                     f"max {lat['max']:.2f} ms")
    return "\n\n".join(parts)


def format_false_alarms(alarms: dict) -> str:
    """The ``false_alarms`` of a report as text."""
    return (f"false alarms: a class label in {alarms['gaps_with_label']} of {alarms['gaps']} "
            f"gaps between movements ({_pct(alarms['gap_share'])}); on "
            f"{_pct(alarms['labelled_share'])} of the {alarms['predictions']} predictions "
            f"outside movements ({alarms['labelled_seconds']:.1f} s; row '{NO_REACH}'; "
            f"{alarms['tail_predictions']} tails, a reach's own label up to "
            f"{alarms['tail_s']:g} s after its end, left out)")
