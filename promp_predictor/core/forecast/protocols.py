"""The protocols of ``evaluate --forecast``: the forecasts of a model on a test set, or of each
fold's model in leave-one-person-out, either one adapted to each test person first; every
forecaster's rows (``evaluation.forecast_rows``) pooled over the folds and persons, then
summarised per observed fraction and over all of them (``forecast_report``).

Leave one person out trains each fold as ``core.evaluate.leave_one_person_out`` does (its
``lopo_folds``: ``train_model`` on the other persons, a class with too few movements there left
out). Adapted (``adapted_evaluation``), each test person's first N movements per class adapt the
model (``split_person``, ``adapt_model``) and the forecasts of their other movements are scored,
by the adapted model (``nearest_demonstration`` also given the adaptation movements, as the
reference methods are) and by the base model (``unadapted``, the same movements).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from promp_predictor.core.adapted_evaluation import AdaptSpec, each_adapted, split_person
from promp_predictor.core.dataset import Movement
from promp_predictor.core.evaluate import lopo_folds
from promp_predictor.core.forecast.evaluation import (
    FORECASTERS,
    GOAL_ONLY,
    Rows,
    forecast_rows,
    summarise_rows,
)
from promp_predictor.core.forecast.scores import DEFAULT_HORIZONS_S, summarise
from promp_predictor.core.fractions import CALIBRATION_FRACTIONS
from promp_predictor.core.model import MovementModel

NEEDS_TRAINING = ("nearest_demonstration",)
NO_TRAINING = "needs the training movements (--train DATASET, or --lopo)"

Fold = tuple[str, list[Movement], list[Movement], MovementModel]


def usable_forecasters(names: Sequence[str], has_training: bool
                       ) -> tuple[list[str], dict[str, str]]:
    """``names`` without those that need training movements where there are none, and why
    each was left out."""
    left_out = {n: NO_TRAINING for n in names if n in NEEDS_TRAINING and not has_training}
    return [n for n in names if n not in left_out], left_out


def add_rows(total: Rows, rows: Rows) -> None:
    """Pool ``rows`` (of one fold or person) into ``total``."""
    for name, got in rows.items():
        total.setdefault(name, []).extend(got)


def scored_count(movements: Sequence[Movement], spec: AdaptSpec | None) -> int:
    """How many movements are scored: all of them, or adapted those not adapted on."""
    if spec is None:
        return len(movements)
    return sum(len(split_person([m for m in movements if m.person == p], spec.per_class,
                                spec.seed)[1]) for p in {m.person for m in movements})


def adapted_rows(model: MovementModel, test: Sequence[Movement],
                 train: Sequence[Movement] | None, spec: AdaptSpec, names: Sequence[str],
                 fractions: Sequence[float] = CALIBRATION_FRACTIONS, params: dict | None = None,
                 jobs: int = 1, advance: Callable[[int], None] | None = None
                 ) -> tuple[Rows, Rows]:
    """For each person of ``test``: ``model`` adapted to them, its rows and the base model's
    on the movements it was not adapted on (``evaluate_adapted``'s protocol)."""
    adapted: Rows = {}
    unadapted: Rows = {}
    for _, scored, person_model, more, _ in each_adapted(model, test, spec, train):
        add_rows(adapted, forecast_rows(person_model, scored, more, fractions, names, params,
                                        jobs, advance))
        add_rows(unadapted, forecast_rows(model, scored, train, fractions, names, params,
                                          jobs, advance))
    return adapted, unadapted


def model_rows(model: MovementModel, test: Sequence[Movement],
               train: Sequence[Movement] | None, names: Sequence[str] = FORECASTERS,
               fractions: Sequence[float] = CALIBRATION_FRACTIONS, params: dict | None = None,
               jobs: int = 1, advance: Callable[[int], None] | None = None,
               adapt: AdaptSpec | None = None) -> tuple[Rows, Rows | None]:
    """The rows of ``model`` on ``test`` (``train``: the movements it learnt from, None if
    unknown), and with ``adapt`` those of the adapted models and of the base one
    (``adapted_rows``); else None for the latter."""
    if adapt is not None:
        return adapted_rows(model, test, train, adapt, names, fractions, params, jobs, advance)
    return forecast_rows(model, test, train, fractions, names, params, jobs, advance), None


def lopo_rows(movements: Sequence[Movement], names: Sequence[str] = FORECASTERS,
              fractions: Sequence[float] = CALIBRATION_FRACTIONS, params: dict | None = None,
              jobs: int = 1, progress: Callable[[str], None] | None = None,
              advance: Callable[[int], None] | None = None, adapt: AdaptSpec | None = None,
              folds: Iterable[Fold] | None = None) -> tuple[Rows, Rows | None]:
    """``model_rows`` of each fold of leave-one-person-out (``folds``: ``lopo_folds``' where
    already trained), pooled over the folds."""
    total: Rows = {}
    total_unadapted: Rows = {}
    for _person, train, test, model in (lopo_folds(movements, params, progress)
                                        if folds is None else folds):
        rows, unadapted = model_rows(model, test, train, names, fractions, params, jobs,
                                     advance, adapt)
        add_rows(total, rows)
        if unadapted is not None:
            add_rows(total_unadapted, unadapted)
    return total, (total_unadapted if adapt is not None else None)


def pooled(rows: Rows) -> dict[str, dict]:
    """Per forecaster, ``summarise`` of its rows of every fraction together (``label_goal``:
    its goal figures)."""
    out = {}
    for name, got in rows.items():
        summary = summarise(row for _, row in got)
        if name in GOAL_ONLY:
            summary = {k: v for k, v in summary.items()
                       if k == "count" or k.startswith("goal_error")}
        out[name] = summary
    return out


def forecast_report(rows: Rows, names: Sequence[str], unadapted: Rows | None = None,
                    left_out: dict[str, str] | None = None,
                    fractions: Sequence[float] = CALIBRATION_FRACTIONS) -> dict:
    """The ``"forecast"`` section of ``evaluate --json`` (docs/usage.md): the fractions and
    horizons, the forecasters, those left out and why, and per forecaster its summaries per
    fraction (``per_fraction``) and over all (``pooled``); adapted, the base model's too
    (``unadapted``)."""
    ordered = {n: rows.get(n, []) for n in names}
    out = {"fractions": [float(f) for f in fractions],
           "horizons_s": [float(h) for h in DEFAULT_HORIZONS_S],
           "forecasters": list(names), "left_out": dict(left_out or {}),
           "per_fraction": summarise_rows(ordered), "pooled": pooled(ordered)}
    if unadapted is not None:
        base = {n: unadapted.get(n, []) for n in names}
        out["unadapted"] = {"per_fraction": summarise_rows(base), "pooled": pooled(base)}
    return out
