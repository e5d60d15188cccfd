"""The forecast scores as text: per observed fraction (and over all), every forecaster side by
side, from a ``protocols.forecast_report`` (``evaluate --forecast``) or any summaries keyed by
fraction (``stream --forecast``'s bins)."""

from __future__ import annotations

from collections.abc import Callable

from promp_predictor.core.tables import format_rows, percent

ALL = "all"  # the row of every fraction together


def _number(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _pair(first: float | None, second: float | None, digits: int = 1) -> str:
    if first is None and second is None:
        return "-"
    return f"{_number(first, digits)} / {_number(second, digits)}"


def _observed(fraction: str) -> str:
    """A fraction key ("0.3") as its row's name ("30%")."""
    return f"{100 * float(fraction):.0f}%"


def _fraction_rows(per_fraction: dict[str, dict], overall: dict | None) -> list[tuple[str, dict]]:
    """(row name, summary) per fraction ("30%"), then ``ALL``."""
    rows = [(_observed(f), s) for f, s in per_fraction.items()]
    return rows + ([(ALL, overall)] if overall is not None else [])


def side_by_side(report: dict, cell: Callable[[dict], str]) -> str | None:
    """One row per fraction (and ``ALL``), one column per forecaster with any figure in it;
    None when none has one."""
    names = [n for n in report["forecasters"]
             if any(cell(s) != "-" for s in [*report["per_fraction"].get(n, {}).values(),
                                              report["pooled"].get(n, {})])]
    if not names:
        return None
    fractions = sorted({f for n in names for f in report["per_fraction"].get(n, {})}, key=float)
    rows = [["observed", *names]]
    for f in fractions:
        rows.append([_observed(f), *(cell(report["per_fraction"].get(n, {}).get(f, {}))
                                     for n in names)])
    rows.append([ALL, *(cell(report["pooled"].get(n, {})) for n in names)])
    return format_rows(rows)


def coverage_table(per_fraction: dict[str, dict], overall: dict | None = None) -> str:
    """Coverage of one forecaster's 95% regions, with their mean sizes, per fraction."""
    horizons = sorted({h for s in per_fraction.values() for h in s.get("path_coverage", {})},
                      key=float)
    rows = [["observed", "goal", *(f"path {h} s" for h in horizons), "arrival"]]
    for name, s in _fraction_rows(per_fraction, overall):
        cov = s.get("path_coverage", {})
        size = s.get("path_radius_cm", {})
        rows.append([name, _covered(s.get("goal_coverage"), s.get("goal_radius_cm"), "cm"),
                     *(_covered(cov.get(h), size.get(h), "cm") for h in horizons),
                     _covered(s.get("arrival_coverage"), s.get("arrival_width_s"), "s", 2)])
    return format_rows(rows)


def errors_table(per_fraction: dict[str, dict], overall: dict | None = None) -> str:
    """One forecaster's goal, path (per horizon) and arrival errors per fraction."""
    horizons = sorted({h for s in per_fraction.values() for h in s.get("path_error_median_cm",
                                                                      {})}, key=float)
    rows = [["observed", "goal", *(f"path {h} s" for h in horizons), "arrival"]]
    for name, s in _fraction_rows(per_fraction, overall):
        median, p90 = s.get("path_error_median_cm", {}), s.get("path_error_p90_cm", {})
        rows.append([name, _pair(s.get("goal_error_median_cm"), s.get("goal_error_p90_cm")),
                     *(_pair(median.get(h), p90.get(h)) for h in horizons), _arrival(s)])
    return format_rows(rows)


def _arrival(s: dict) -> str:
    """Median |arrival error| (s) / its median share of the duration."""
    if s.get("arrival_error_median_s") is None:
        return "-"
    return (f"{s['arrival_error_median_s']:.2f} s / "
            f"{_share(s.get('arrival_error_median_share'))}")


def _share(value: float | None) -> str:
    return "-" if value is None else percent(value)


def _covered(share: float | None, size: float | None, unit: str, digits: int = 1) -> str:
    if share is None:
        return "-"
    return f"{percent(share)} ({_number(size, digits)} {unit})"


def error_tables(report: dict) -> list[str]:
    """The goal, path (one per horizon) and arrival error tables of every forecaster."""
    parts = []
    goal = side_by_side(report, lambda s: _pair(s.get("goal_error_median_cm"),
                                                s.get("goal_error_p90_cm")))
    if goal:
        parts.append("goal error (cm, median / p90)\n" + goal)
    for h in report["horizons_s"]:
        key = f"{float(h):g}"
        table = side_by_side(report, lambda s, k=key: _pair(
            s.get("path_error_median_cm", {}).get(k), s.get("path_error_p90_cm", {}).get(k)))
        if table:
            parts.append(f"path error {key} s ahead (cm, median / p90)\n" + table)
    arrival = side_by_side(report, _arrival)
    if arrival:
        parts.append("arrival error (median |error|, s / median share of the movement's "
                     "duration)\n" + arrival)
    return parts


def format_forecast(report: dict, title: str = "") -> str:
    """``forecast_report`` as text: the error tables, then the coverage of each forecaster
    that has 95% regions."""
    counts = {n: report["pooled"].get(n, {}).get("count", 0) for n in report["forecasters"]}
    head = [f"forecasts{': ' + title if title else ''} ({max(counts.values(), default=0)} "
            f"predictions per forecaster, observed {_span(report['fractions'])})"]
    head += [f"{name} left out: {why}" for name, why in report.get("left_out", {}).items()]
    parts = ["\n".join(head), *error_tables(report)]
    for name in report["forecasters"]:
        overall = report["pooled"].get(name, {})
        if overall.get("goal_coverage") is not None or overall.get("arrival_coverage") is not None:
            parts.append(f"coverage of {name}'s 95% regions (mean size: radius, interval "
                         "width)\n" + coverage_table(report["per_fraction"][name], overall))
    return "\n\n".join(parts)


def _span(fractions: list[float]) -> str:
    if not fractions:
        return "-"
    return f"{100 * min(fractions):.0f}% to {100 * max(fractions):.0f}%"
