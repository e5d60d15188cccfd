"""Offline scores of the forecasts (``evaluate --forecast``): each test movement cut to each
observed fraction, every forecaster's forecast of its rest scored against the truth
(``scores.py``), pooled per fraction.

The forecasters, side by side:

- ``default``: our forecast (``DefaultStream.forecast``: the mixture over classes, durations
  and the person's spread, timed by the arrival model);
- ``label_goal``: the goal the node publishes on ``~/goal`` (the top filter's end point), goal
  error only;
- ``paper``, ``euclidean``: their forecast, the paper's way (``Method.forecast_one``);
- ``constant_velocity``, ``minimum_jerk`` (to the likeliest class's mean end point),
  ``nearest_demonstration`` (1-NN open-end DTW over the training movements) and
  ``class_mean`` (the top class's unconditioned mean): the baselines (``baselines.py``);
- ``oracle``: ``default``'s forecast told the true class (a ceiling on what knowing the class
  is worth).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from promp_predictor.core.dataset import Movement, resample
from promp_predictor.core.forecast import baselines
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.forecast.scores import score_one, summarise_by_fraction
from promp_predictor.core.fractions import CALIBRATION_FRACTIONS, cut_length
from promp_predictor.core.methods import make_method
from promp_predictor.core.model import MovementModel

FORECASTERS = ("default", "label_goal", "paper", "euclidean", "constant_velocity",
               "minimum_jerk", "nearest_demonstration", "class_mean", "oracle")
BASELINES = ("constant_velocity", "minimum_jerk", "nearest_demonstration", "class_mean")
GOAL_ONLY = ("label_goal",)

Rows = dict[str, list[tuple[float, dict]]]  # forecaster: (fraction, scores.score_one row)


def _goal_only(x: np.ndarray, goal: np.ndarray) -> Forecast:
    return Forecast(np.zeros(1), x[-1:].copy(), None, np.asarray(goal, float), None,
                    float("nan"))


def _forecast(name: str, prefix: np.ndarray, stream, prediction, model: MovementModel,
              methods: dict, nearest, truth: np.ndarray | None) -> Forecast | None:
    """Forecaster ``name``'s forecast of ``prefix``; ``stream`` is default's, fed the prefix,
    and ``prediction`` its prediction; ``truth`` the true class's one-hot (None: unknown)."""
    rate, top = model.rate_hz, int(np.argmax(prediction.proba))
    if name == "default":
        return stream.forecast()
    if name == "oracle":
        return stream.forecast(proba=truth) if truth is not None else None
    if name == "label_goal":
        return _goal_only(prefix, prediction.goal)
    if name in ("paper", "euclidean"):
        method = methods[name]
        return method.forecast_one(prefix, method.predict_one(prefix))
    if name == "constant_velocity":
        return baselines.constant_velocity(prefix, rate)
    if name == "minimum_jerk":
        return baselines.minimum_jerk_to_class(prefix, rate, model, top)
    if name == "nearest_demonstration":
        return nearest.forecast(prefix) if nearest is not None else None
    return baselines.class_mean(prefix, rate, model, top)


def _movement_forecasts(x: np.ndarray, label: str, model: MovementModel, methods: dict,
                        nearest, fraction_lengths: Sequence[int], names: Sequence[str]
                        ) -> dict[str, list[Forecast | None]]:
    """Every forecaster's forecast of ``x`` (at the model's rate) cut to each length."""
    out: dict[str, list[Forecast | None]] = {n: [] for n in names}
    stream = methods["default"].new_stream()
    truth = np.eye(len(model.classes))[model.classes.index(label)] if (
        label in model.classes) else None
    for n in fraction_lengths:
        stream.extend(x[len(stream):n])
        prediction = stream.predict()
        for name in names:
            out[name].append(_forecast(name, x[:n], stream, prediction, model, methods,
                                       nearest, truth))
    return out


def _worker(args) -> list[Rows]:
    model, train, trajs, labels, fractions, names, params = args
    methods = {n: make_method(n, model, **(params or {}).get(n, {}))
               for n in {"default", *(set(names) & {"paper", "euclidean"})}}
    nearest = (baselines.NearestDemonstration(train, model.rate_hz)
               if "nearest_demonstration" in names and train else None)
    out = []
    for x, label in zip(trajs, labels):
        lengths = [cut_length(len(x), f) for f in fractions]
        kept = [(f, n) for f, n in zip(fractions, lengths) if n < len(x)]
        forecasts = _movement_forecasts(x, label, model, methods, nearest,
                                        [n for _, n in kept], names)
        rows: Rows = {name: [] for name in names}
        for name, made in forecasts.items():
            for (f, n), forecast in zip(kept, made):
                if forecast is not None:
                    rows[name].append((f, score_one(forecast, x[n:], model.rate_hz,
                                                    (len(x) - 1) / model.rate_hz)))
        out.append(rows)
    return out


def forecast_rows(model: MovementModel, test: Sequence[Movement],
                  train: Sequence[Movement] | None = None,
                  fractions: Sequence[float] = CALIBRATION_FRACTIONS,
                  names: Sequence[str] = FORECASTERS, params: dict | None = None,
                  jobs: int = 1, advance: Callable[[int], None] | None = None) -> Rows:
    """Every forecaster's scored rows over ``test`` (``nearest_demonstration`` needs ``train``,
    the movements the model learnt from), over ``jobs`` processes."""
    unknown = sorted(set(names) - set(FORECASTERS))
    if unknown:
        raise ValueError(f"unknown forecaster(s) {', '.join(unknown)}; choose from "
                         f"{', '.join(FORECASTERS)}")
    trajs = [resample(m.t, m.xyz, model.rate_hz) for m in test]
    demos = [resample(m.t, m.xyz, model.rate_hz) for m in train or []]
    labels = [m.label for m in test]
    chunks = 1 if jobs <= 1 or len(trajs) < 2 * jobs else min(4 * jobs, len(trajs) // 2)
    args = [(model, demos, trajs[i::chunks], labels[i::chunks], fractions, tuple(names), params)
            for i in range(chunks)]
    rows: Rows = {name: [] for name in names}
    if chunks == 1:
        _gather(rows, map(_worker, args), advance)
        return rows
    with ProcessPoolExecutor(jobs) as pool:
        _gather(rows, pool.map(_worker, args), advance)
    return rows


def _gather(rows: Rows, parts, advance: Callable[[int], None] | None) -> None:
    """The workers' rows, as they come, into ``rows``; ``advance(k)`` told of each part."""
    for part in parts:
        for movement in part:
            for name, got in movement.items():
                rows[name] += got
        if advance is not None:
            advance(len(part))


def summarise_rows(rows: Rows) -> dict[str, dict]:
    """Per forecaster, per fraction, ``scores.summarise`` (``label_goal``: its goal figures)."""
    out = {}
    for name, got in rows.items():
        summary = summarise_by_fraction(got)
        if name in GOAL_ONLY:
            summary = {f: {k: v for k, v in s.items() if k.startswith("goal_error") or
                           k == "count"} for f, s in summary.items()}
        out[name] = summary
    return out
