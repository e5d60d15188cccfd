"""The pictures of ``evaluate --forecast --plot P.png``: ``P_forecast.png``, the goal error and
the path error at each horizon against the observed fraction, one line per forecaster, and
``P_forecast_coverage.png``, the coverage of each 95% region against it with the 92-97% band
a calibrated forecaster falls in, and the goal region's mean size."""

from __future__ import annotations

from pathlib import Path

from promp_predictor.core.plots import _save, plt

COVERAGE_BAND = (0.92, 0.97)  # where a 95% region's coverage should be


def forecast_paths(plot_png: str | Path) -> tuple[Path, Path]:
    """Where ``--plot P.png`` puts the forecast's pictures: ``P_forecast.png`` and
    ``P_forecast_coverage.png``."""
    path = Path(plot_png)
    return (path.with_name(f"{path.stem}_forecast{path.suffix or '.png'}"),
            path.with_name(f"{path.stem}_forecast_coverage{path.suffix or '.png'}"))


def _curve(per_fraction: dict[str, dict], figure) -> tuple[list[float], list[float]]:
    """(observed %, value) of the fractions where ``figure(summary)`` is a number."""
    points = [(100 * float(f), figure(s)) for f, s in per_fraction.items()]
    points = [(x, y) for x, y in points if y is not None]
    return [x for x, _ in points], [y for _, y in points]


def _panel(ax, report: dict, figure, ylabel: str, title: str) -> bool:
    """One line per forecaster with any value of ``figure`` (the k-th of the report's in
    colour Ck); whether any was drawn."""
    drawn = False
    for k, name in enumerate(report["forecasters"]):
        xs, ys = _curve(report["per_fraction"].get(name, {}), figure)
        if xs:  # each forecaster in its own colour in every panel
            ax.plot(xs, ys, "o-", label=name, markersize=3, color=f"C{k % 10}")
            drawn = True
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("observed part of the movement (%)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    return drawn


def plot_errors(report: dict, path: str | Path, title: str = "") -> Path:
    """Median goal error and median path error at each horizon vs the observed fraction (log
    scale)."""
    horizons = [f"{float(h):g}" for h in report["horizons_s"]]
    fig, axes = plt.subplots(1, 1 + len(horizons), figsize=(4.2 * (1 + len(horizons)), 4.0),
                             squeeze=False)
    _panel(axes[0, 0], report, lambda s: s.get("goal_error_median_cm"), "median error (cm)",
           "goal")
    for ax, h in zip(axes[0, 1:], horizons):
        _panel(ax, report, lambda s, k=h: s.get("path_error_median_cm", {}).get(k),
               "median error (cm)", f"path {h} s ahead")
    for ax in axes.flat:  # the baselines' errors span two orders of magnitude
        ax.set_yscale("log")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    more = axes[0, 1].get_legend_handles_labels() if len(horizons) else ([], [])
    for handle, label in zip(*more):
        if label not in labels:
            handles.append(handle)
            labels.append(label)
    fig.suptitle(f"{title}: forecast errors" if title else "forecast errors")
    fig.tight_layout()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 5), fontsize=8,
               bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)


def plot_coverage(report: dict, path: str | Path, title: str = "") -> Path:
    """Coverage of the goal, path and arrival regions vs the observed fraction, the
    ``COVERAGE_BAND`` shaded; and the goal region's mean radius."""
    horizons = [f"{float(h):g}" for h in report["horizons_s"]]
    panels = [("goal", lambda s: s.get("goal_coverage"))]
    panels += [(f"path {h} s ahead", lambda s, k=h: s.get("path_coverage", {}).get(k))
               for h in horizons]
    panels.append(("arrival", lambda s: s.get("arrival_coverage")))
    fig, axes = plt.subplots(2, 3, figsize=(13.0, 7.6), squeeze=False)
    cells = list(axes.flat)
    for ax, (name, figure) in zip(cells, panels):
        ax.axhspan(100 * COVERAGE_BAND[0], 100 * COVERAGE_BAND[1], color="tab:green",
                   alpha=0.15, label="92-97%")
        _panel(ax, report, lambda s, f=figure: None if f(s) is None else 100 * f(s),
               "truth inside the 95% region (%)", name)
        ax.set_ylim(0, 102)
    last = cells[len(panels)] if len(panels) < len(cells) else None
    if last is not None:
        _panel(last, report, lambda s: s.get("goal_radius_cm"), "mean radius (cm)",
               "goal region's size")
    for ax in cells[len(panels) + 1:]:
        ax.axis("off")
    cells[0].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{title}: forecast coverage" if title else "forecast coverage")
    fig.tight_layout()
    return _save(fig, path)


def plot_forecast(report: dict, plot_png: str | Path, title: str = "") -> tuple[Path, Path]:
    """Both pictures beside ``plot_png`` (``forecast_paths``)."""
    errors, coverage = forecast_paths(plot_png)
    return plot_errors(report, errors, title), plot_coverage(report, coverage, title)
