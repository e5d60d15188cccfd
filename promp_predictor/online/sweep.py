"""Tune the threshold from a recording: one online pass, every threshold applied afterwards.

The pass runs at threshold 0, so each prediction carries the class the method chose and its
probability. For the methods whose decision is "the chosen class if its probability reaches the
threshold, else None" (``default`` and ``euclidean``) the label at any threshold follows
exactly, without running the recording again. ``paper`` thresholds its window score, not the
probability it reports, so it cannot be swept this way.
"""

from __future__ import annotations

import argparse
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from promp_predictor.core.tables import format_rows, percent
from promp_predictor.online.trace import OnlineTrace

SWEEPABLE = ("default", "euclidean")
DEFAULT_MIN_PRECISION = 0.9
COLUMNS = ("first_correct", "last_correct", "decision_fraction", "precision", "none_share",
           "worst_precision_published", "gap_share", "outside_labelled_share")


MAX_THRESHOLDS = 1001  # a sweep's thresholds: 0:1:0.001 at the finest


def parse_sweep(text: str) -> list[float]:
    """``START:STOP:STEP`` (inclusive, in [0, 1]) as a list of thresholds."""
    try:
        start, stop, step = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--sweep: {text!r} is not START:STOP:STEP, e.g. 0.5:0.95:0.05") from None
    if not (0.0 <= start <= stop <= 1.0 and math.isfinite(step) and step > 0):
        raise argparse.ArgumentTypeError(
            f"--sweep: need 0 <= START <= STOP <= 1 and STEP > 0, got {text!r}")
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count > MAX_THRESHOLDS:
        raise argparse.ArgumentTypeError(
            f"--sweep: {count} thresholds; at most {MAX_THRESHOLDS} (a larger STEP)")
    return [round(start + k * step, 10) for k in range(count)]


def labels_at(trace: OnlineTrace, threshold: float) -> list[str | None]:
    """The labels the run would have published at ``threshold`` (the trace ran at 0)."""
    if trace.threshold != 0.0:
        raise ValueError(f"a sweep needs a run at threshold 0, got {trace.threshold}")
    index = {c: i for i, c in enumerate(trace.classes)}
    out: list[str | None] = []
    for row, label in zip(trace.proba, trace.labels):
        keep = label is not None and row[index[label]] >= threshold
        out.append(label if keep else None)
    return out


def scores(report: dict) -> dict:
    """The sweep's columns of one online report: first and last correct, decision fraction,
    precision over all non-None predictions during movements, the share of None, the worst
    class's ``precision_published`` (outside movements counting as wrong; the classes never
    published left out) and the false alarms: the share of gaps with a class label and of the
    predictions outside movements that carry one."""
    confusion = report["confusion"]
    decided = sum(n for row in confusion.values() for c, n in row.items() if c != "None")
    correct = sum(row.get(a, 0) for a, row in confusion.items())
    nones = sum(row["None"] for row in confusion.values())
    total = decided + nones
    published = [v for v in report["precision_published"].values() if v is not None]
    return {"first_correct": report["first_correct"]["all"],
            "last_correct": report["last_correct"]["all"],
            "decision_fraction": report["decision_fraction"],
            "precision": correct / decided if decided else None,
            "none_share": nones / total if total else None,
            "worst_precision_published": min(published) if published else None,
            "gap_share": report["false_alarms"]["gap_share"],
            "outside_labelled_share": report["false_alarms"]["labelled_share"]}


def sweep(trace: OnlineTrace, thresholds: Sequence[float]) -> list[dict]:
    """One row of ``scores`` per threshold, with its ``threshold``."""
    return [{"threshold": float(t), **scores(trace.report(labels_at(trace, t)))}
            for t in thresholds]


def choose(rows: Sequence[dict], min_precision: float = DEFAULT_MIN_PRECISION) -> dict | None:
    """The row of the lowest threshold whose worst class's ``precision_published`` is at least
    ``min_precision``."""
    key = "worst_precision_published"
    good = [r for r in rows if r[key] is not None and r[key] >= min_precision]
    return min(good, key=lambda r: r["threshold"]) if good else None


def _pct(value: float | None) -> str:
    return "-" if value is None else percent(value)


def format_sweep(rows: Sequence[dict], chosen: dict | None, min_precision: float) -> str:
    """The table, one row per threshold, the chosen one marked, and the proposal."""
    table = [["threshold", "first correct", "last correct", "decision fraction", "precision",
              "None share", "worst class precision published", "gaps with a label",
              "outside labelled"]]
    for r in rows:
        mark = " *" if chosen is not None and r["threshold"] == chosen["threshold"] else ""
        table.append([f"{r['threshold']:g}{mark}", *(_pct(r[c]) for c in COLUMNS)])
    if chosen is None:
        best = max((r["worst_precision_published"] or 0.0 for r in rows), default=0.0)
        tail = (f"no threshold reaches precision {percent(min_precision)} for its worst class, "
                f"published labels (best {percent(best)}); lower --min-precision or widen "
                "--sweep")
    else:
        tail = (f"proposed threshold: {chosen['threshold']:g} (the lowest whose worst class's "
                f"precision, of every label published, is >= {percent(min_precision)}: "
                f"{percent(chosen['worst_precision_published'])})")
    return format_rows(table) + "\n" + tail


def write_threshold(path: str | Path, threshold: float,
                    node_name: str = "promp_predictor") -> None:
    """Set ``threshold`` in the ROS parameter file ``path`` (``write_parameters``)."""
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(f"threshold must be in [0, 1], got {threshold}")
    write_parameters(path, {"threshold": float(np.round(threshold, 10))}, node_name)


def write_parameters(path: str | Path, values: dict, node_name: str = "promp_predictor"
                     ) -> None:
    """Set ``values`` (parameter: value) in the ROS parameter file ``path`` (made if missing),
    keeping every other value and comment (ruamel.yaml round trip), atomically. The entry that
    wins for the node (``node_name``, then ``/node_name``, then ``/**``) gets them."""
    from ruamel.yaml import YAML, YAMLError
    from ruamel.yaml.comments import CommentedMap

    from promp_predictor.core.dataset import atomic_write_text

    path = Path(path)
    yaml = YAML()
    yaml.preserve_quotes = True
    try:
        data = yaml.load(path.read_text(encoding="utf-8")) if path.exists() else None
    except (OSError, UnicodeDecodeError, YAMLError) as exc:
        raise ValueError(f"{path}: cannot read parameter file: "
                         f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                         ) from None
    if data is None:
        data = CommentedMap()
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of node names")
    key = next((k for k in (f"/**/{node_name}", node_name, f"/{node_name}", "/**")
                if isinstance(data.get(k), dict)), node_name)
    entry = data.setdefault(key, CommentedMap())
    params = entry.setdefault("ros__parameters", CommentedMap())
    if not isinstance(params, dict):
        raise ValueError(f"{path}: {key!r} must hold a 'ros__parameters' mapping")
    for name, value in values.items():
        params[name] = value
    buffer = io.StringIO()
    yaml.dump(data, buffer)
    atomic_write_text(path, buffer.getvalue())
