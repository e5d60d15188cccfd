"""The paper's tables as text: per-class correct/total and total accuracy per observed fraction."""

from __future__ import annotations

from collections.abc import Sequence

from promp_predictor.constants import NONE_LABEL


def percent(value: float) -> str:
    return f"{100.0 * value:.1f}%"


def method_table(name: str, results: dict, classes: Sequence[str]) -> str:
    """One method's table, one row per fraction, as in the paper's Tables 1 to 4."""
    head = ["observed", *classes, "accuracy", NONE_LABEL]
    rows = [head]
    for fraction, res in results.items():
        cells = [percent(float(fraction))]
        for c in classes:
            v = res["per_class"].get(c, {"correct": 0, "total": 0})
            cells.append(f"{v['correct']}/{v['total']}")
        cells += [percent(res["accuracy"]), str(res["none"])]
        rows.append(cells)
    return f"method {name}\n" + format_rows(rows)


def side_by_side(results: dict[str, dict]) -> str:
    """Total accuracy of every method per fraction, in adjacent columns."""
    names = list(results)
    fractions = list(next(iter(results.values())))
    rows = [["observed", *names]]
    for f in fractions:
        rows.append([percent(float(f))] + [percent(results[n][f]["accuracy"]) for n in names])
    return format_rows(rows)


def format_rows(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def report(results: dict[str, dict], title: str = "") -> str:
    """Every method's table, then the methods side by side."""
    classes = sorted({c for r in results.values() for f in r.values() for c in f["per_class"]})
    parts = [title] if title else []
    parts += [method_table(n, r, classes) for n, r in results.items()]
    parts.append("total accuracy, methods side by side\n" + side_by_side(results))
    return "\n\n".join(parts)


def calibration_table(results: dict[str, dict], pooled: dict[str, dict]) -> str:
    """ECE and Brier score per fraction and pooled, one column pair per method."""
    names = list(results)
    fractions = list(next(iter(results.values())))
    rows = [["observed", *[f"{n} {k}" for n in names for k in ("ECE", "Brier")]]]
    for f in fractions:
        rows.append([percent(float(f))] + [f"{results[n][f][k]:.3f}" for n in names
                                           for k in ("ece", "brier")])
    pooled_at = pooled[names[0]]["fractions"]
    if not pooled_at:
        return (f"calibration (ECE: {10} bins of the top probability; nothing pooled: no "
                f"fraction from 30% to 90% observed)\n" + format_rows(rows))
    rows.append(["pooled"] + [f"{pooled[n][k]:.3f}" for n in names for k in ("ece", "brier")])
    span = f"{percent(min(pooled_at))} to {percent(max(pooled_at))}"
    return (f"calibration (ECE: {10} bins of the top probability; pooled over {span})\n"
            + format_rows(rows))
