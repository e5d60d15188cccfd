"""``evaluate --forecast``: the forecasts of where and when the hand goes, scored per observed
fraction for every forecaster (``core.forecast.protocols``), printed, in ``--json`` under
``"forecast"`` and, with ``--plot P.png``, drawn in ``P_forecast.png`` and
``P_forecast_coverage.png``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from promp_predictor.cli import progress as bars
from promp_predictor.core.dataset import Movement
from promp_predictor.core.model import MovementModel


def parse_forecasters(text: str) -> list[str]:
    """An argparse type: a comma list of forecasters (``evaluation.FORECASTERS``)."""
    from promp_predictor.core.forecast.evaluation import FORECASTERS

    names = list(dict.fromkeys(v.strip() for v in text.split(",") if v.strip()))
    unknown = [n for n in names if n not in FORECASTERS]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown {', '.join(unknown) or '(none)'}; choose from {', '.join(FORECASTERS)}")
    return names


def add_forecast_arguments(s: argparse.ArgumentParser) -> None:
    """evaluate's --forecast and --forecasters."""
    s.add_argument("--forecast", action="store_true",
                   help="also score the forecasts (goal, path, arrival and their 95%% regions) "
                        "at 30%% to 90%% observed, every forecaster side by side")
    s.add_argument("--forecasters", type=parse_forecasters, metavar="NAME[,NAME...]",
                   help="with --forecast: only these (default: all of default, label_goal, "
                        "paper, euclidean, the baselines and oracle)")


def check_forecast_options(args) -> None:
    """Before anything is read: ValueError for --forecasters without --forecast, --forecast
    with --unknown, and forecasters asked for by name that cannot be scored (``forecasters``)."""
    from promp_predictor.cli.recording_commands import only_with

    if not args.forecast:
        only_with((("--forecasters", args.forecasters is not None),), "--forecast",
                  "evaluate: ")
    elif args.unknown:
        raise ValueError("evaluate: --forecast does not go with --unknown")
    else:
        forecasters(args, bool(args.lopo or args.train))


def forecasters(args, has_training: bool) -> tuple[list[str], dict[str, str]]:
    """The forecasters to score and those left out (with why): ``nearest_demonstration``
    needs the training movements; asked for by name without them, it is an error."""
    from promp_predictor.core.forecast.evaluation import FORECASTERS
    from promp_predictor.core.forecast.protocols import usable_forecasters

    names, left_out = usable_forecasters(args.forecasters or FORECASTERS, has_training)
    if left_out and args.forecasters is not None:
        raise ValueError(f"evaluate --forecasters: {', '.join(left_out)} "
                         f"{next(iter(left_out.values()))}")
    if not names:
        raise ValueError("evaluate --forecasters: nothing left to score")
    return names, left_out


def evaluate_forecasts(args, movements: Sequence[Movement], params: dict,
                       say: Callable[[str], None], adapt, folds=None,
                       model: MovementModel | None = None,
                       train: Sequence[Movement] | None = None, title: str = "") -> dict:
    """Score the forecasts (of the lopo ``folds``, or of ``model`` learnt from ``train``),
    print their tables and return the JSON section (``protocols.forecast_report``)."""
    from promp_predictor.core.forecast import protocols
    from promp_predictor.core.forecast.report import format_forecast
    from promp_predictor.core.fractions import CALIBRATION_FRACTIONS

    names, left_out = forecasters(args, bool(args.lopo or args.train))
    for name, why in left_out.items():
        print(f"warning: forecaster {name} left out: it {why}", file=sys.stderr)
    total = protocols.scored_count(movements, adapt) * (1 if adapt is None else 2)
    say(f"forecasts of {', '.join(names)} at {len(CALIBRATION_FRACTIONS)} fractions")
    with bars.bar(total, "forecast", "movements", args.quiet) as advance:
        if args.lopo:
            rows, unadapted = protocols.lopo_rows(movements, names, CALIBRATION_FRACTIONS,
                                                  params, args.jobs, None, advance, adapt, folds)
        else:
            rows, unadapted = protocols.model_rows(model, movements, train, names,
                                                   CALIBRATION_FRACTIONS, params, args.jobs,
                                                   advance, adapt)
    report = protocols.forecast_report(rows, names, unadapted, left_out)
    print("\n" + format_forecast(report, title))
    if unadapted is not None:
        base = {**report, **report["unadapted"], "left_out": {}}
        print("\n" + format_forecast(base, f"{title}, unadapted (the same scored movements)"))
    return report


def forecast_pictures(report: dict, plot_png: str, title: str,
                      say: Callable[[str], None]) -> None:
    """``P_forecast.png`` and ``P_forecast_coverage.png`` beside ``plot_png``."""
    from promp_predictor.core.forecast.plots import plot_forecast

    for path in plot_forecast(report, plot_png, title):
        say(f"wrote {path}")
