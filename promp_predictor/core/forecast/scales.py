"""What a forecast learns on held-out folds of the training data (``ForecastCalibration``).

The training persons' folds (``calibration.held_out_models``: leave one person out with several
persons, else 3-fold within the one) each forecast their held-out movements at
``FORECAST_FRACTIONS`` from a model of the rest, with the class probabilities as the calibrated
model gives them. In turn, on those forecasts:

1. the goal: the class sharpening (``SHARPEN_CHOICES``) and, per progress bin, the anchor
   (how much of the hand's residual now still moves the goal), by the goal error
   (``choose_goal``);
2. the arrival model (``arrival.py``), fitted to the true times to go;
3. the velocity offset's time constant (``VELOCITY_CHOICES``), by the path error 0.25 and
   0.5 s ahead; then the position scale of each progress bin, for the goal and each of
   ``HORIZONS_S``: the one that puts 95% of the truth inside the 95% ellipsoids. The squared
   Mahalanobis distances scale as ``1 / s²``, so ``s² = quantile_95(d²) / CHI2_95_3D`` (times
   ``ONE_PERSON_SCALE`` with one training person).

The test person is never seen: ``evaluate --lopo`` trains each fold's model, this included, on
the others.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.forecast.arrival import (
    PROGRESS_BINS,
    ArrivalModel,
    arrival_features,
    fit_arrival,
    progress,
)
from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast
from promp_predictor.core.forecast.mixture import (
    SCALE_HORIZONS_S,
    ProMPMixture,
    velocity_offset,
)

FORECAST_FRACTIONS = (0.15, 0.3, 0.45, 0.6, 0.75, 0.9)
HORIZONS_S = SCALE_HORIZONS_S
SCALE_BOUNDS = (0.5, 10.0)
SHARPEN_CHOICES = (1.0, 2.0, 4.0, 8.0, 16.0)
# With one training person its folds cannot show how far the next person's movements differ
# (as the class calibration's T >= 1 rule says, ``calibration.py``): the scales its folds
# give are multiplied by this. It is the median, over the 12 one-person-train pairs of
# icub_heights, of the scale that covers 95% of the other person's truth over the scale that
# covers 95% of the folds' (0.87 to 3.87, median 1.96; docs/forecast.md).
ONE_PERSON_SCALE = 2.0
VELOCITY_CHOICES = (0.0, 0.05, 0.1, 0.2, 0.4)  # s
MIN_BIN_POINTS = 20


@dataclass(frozen=True)
class ForecastCalibration:
    """The arrival model (None: the filters' own timing), the power the class weights are
    raised to (``ProMPMixture.sharpened``), and per bin of the spatial progress
    (``arrival.PROGRESS_BINS``) the position scale and the anchor (the share of the residual
    at the newest sample that still moves the goal; ``None``: the forecast is not anchored,
    as in a model file from before the forecast)."""

    arrival: ArrivalModel | None = None
    sharpen: float = 1.0
    position_scale: tuple[tuple[float, ...], ...] = ((1.0,) * (len(HORIZONS_S) + 1),) * (
        len(PROGRESS_BINS) + 1)
    anchor: tuple[float, ...] | None = None
    velocity_time: float = 0.0

    def to_dict(self) -> dict:
        out = {"forecast_position_scale": [[float(v) for v in row]
                                           for row in self.position_scale],
               "forecast_sharpen": float(self.sharpen),
               "forecast_velocity_time": float(self.velocity_time)}
        if self.anchor is not None:
            out["forecast_anchor"] = [float(v) for v in self.anchor]
        return out | (self.arrival.to_dict() if self.arrival is not None else {})

    @classmethod
    def from_dict(cls, calibration: dict) -> ForecastCalibration:
        scale = calibration.get("forecast_position_scale")
        anchor = calibration.get("forecast_anchor")
        return cls(ArrivalModel.from_dict(calibration),
                   float(calibration.get("forecast_sharpen", 1.0)),
                   tuple(tuple(float(v) for v in row) for row in scale)
                   if isinstance(scale, list) else cls.position_scale,
                   tuple(float(v) for v in anchor) if isinstance(anchor, list) else None,
                   float(calibration.get("forecast_velocity_time", 0.0)))

    def anchor_at(self, bin_index: int) -> float | None:
        return None if self.anchor is None else self.anchor[bin_index]

    def forecast(self, mixture: ProMPMixture, newest: np.ndarray, elapsed_s: float,
                 speed: float, peak_speed: float, velocity: np.ndarray | None = None,
                 times: np.ndarray | None = None) -> Forecast:
        """The forecast of ``mixture`` for a hand at ``newest`` that has moved ``elapsed_s``
        since its start (the mixture's origin), now at ``speed`` (m/s), at most
        ``peak_speed`` so far, at ``velocity`` (3,) (None: the components' own)."""
        mixture = mixture.sharpened(self.sharpen)
        g = self.progress_of(mixture, newest)
        b = int(np.searchsorted(PROGRESS_BINS, g))
        anchor = self.anchor_at(b)
        at = None if anchor is None else newest
        moving = (velocity, self.velocity_time) if (
            velocity is not None and self.velocity_time > 0) else None
        if self.arrival is None:
            return mixture.forecast(self.position_scale[b], newest=at, anchor=anchor or 0.0,
                                    velocity=moving, times=times)
        features = features_of(mixture, newest, elapsed_s, speed, peak_speed, anchor or 0.0)
        return mixture.forecast(self.position_scale[b], self.arrival.predict(features, g),
                                at, anchor or 0.0, moving, times=times)

    @staticmethod
    def progress_of(mixture: ProMPMixture, newest: np.ndarray) -> float:
        return progress(float(np.linalg.norm(newest - mixture.origin)),
                        float(np.linalg.norm(mixture.goal() - newest)))


def features_of(mixture: ProMPMixture, newest: np.ndarray, elapsed_s: float, speed: float,
                peak_speed: float, anchor: float = 0.0) -> np.ndarray:
    """``arrival_features`` of a hand at ``newest`` with the mixture's goal (anchored by
    ``anchor``) and time to go."""
    filters = float(np.exp(mixture.weights @ np.log(mixture.remaining)))
    goal = mixture.goal(newest, anchor)
    return arrival_features(elapsed_s, speed, peak_speed,
                            float(np.linalg.norm(newest - mixture.origin)),
                            float(np.linalg.norm(goal - newest)), filters)


def anchors(goals: np.ndarray, residuals: np.ndarray, ends: np.ndarray,
            at_progress: np.ndarray) -> tuple[float, ...]:
    """Per progress bin, the least-squares share ``λ`` in [0, 1] of the mean residual that
    moves the goal nearest the true end points: ``Σ r·(end - goal) / Σ |r|²`` (that of all in
    a bin of fewer than ``MIN_BIN_POINTS``)."""
    def share(rows: np.ndarray) -> float:
        r, e = residuals[rows], ends[rows] - goals[rows]
        total = float((r * r).sum())
        return float(np.clip((r * e).sum() / total, 0.0, 1.0)) if total > 0 else 0.0

    whole = share(np.ones(len(goals), bool))
    bins = np.searchsorted(PROGRESS_BINS, at_progress)
    return tuple(share(bins == b) if (bins == b).sum() >= MIN_BIN_POINTS else whole
                 for b in range(len(PROGRESS_BINS) + 1))


@dataclass
class FoldForecasts:
    """What the folds' forecasts give, per prediction: arrival features, true time to go,
    progress, fold, goal, mean residual, true end, and the squared Mahalanobis distances of
    the truth (``truth_distances``)."""

    features: list = dataclasses.field(default_factory=list)
    groups: list = dataclasses.field(default_factory=list)
    ends: list = dataclasses.field(default_factory=list)
    components: list = dataclasses.field(default_factory=list)  # (w, p_c, goals, residuals)
    component_remaining: list = dataclasses.field(default_factory=list)  # (M,) each
    motion: list = dataclasses.field(default_factory=list)  # (elapsed s, speed, peak speed)
    newest: list = dataclasses.field(default_factory=list)
    travelled: list = dataclasses.field(default_factory=list)
    fractions: list = dataclasses.field(default_factory=list)
    remaining: list = dataclasses.field(default_factory=list)
    progress: list = dataclasses.field(default_factory=list)
    horizon_means: list = dataclasses.field(default_factory=list)  # (goal, *HORIZONS_S)
    horizon_covs: list = dataclasses.field(default_factory=list)
    truths: list = dataclasses.field(default_factory=list)
    mismatch: list = dataclasses.field(default_factory=list)  # velocity now - the mixture's


def horizon_truths(future: np.ndarray, end: np.ndarray, rate_hz: float) -> np.ndarray:
    """The true goal and the true positions ``HORIZONS_S`` ahead (the end point past the
    end): (4, 3)."""
    truths = [future[i] if i < len(future) else end
              for i in (round(h * rate_hz) - 1 for h in HORIZONS_S)]
    return np.array([end, *truths])


def squared_distances(means: np.ndarray, covs: np.ndarray, truths: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances of ``truths`` (..., 3) under ``means``, ``covs``."""
    diff = truths - means
    return np.einsum("...i,...i->...", diff, np.linalg.solve(covs, diff[..., None])[..., 0])


def choose_velocity_time(folds: FoldForecasts) -> float:
    """The time constant of ``VELOCITY_CHOICES`` (0: off) whose velocity offset gives the
    lowest sum of the median and 90th-percentile path errors ``HORIZONS_S[:2]`` ahead on the
    folds."""
    means, truths = np.array(folds.horizon_means), np.array(folds.truths)
    mismatch = np.array(folds.mismatch)
    best = None
    for tc in VELOCITY_CHOICES:
        offset = velocity_offset(np.array(HORIZONS_S[:2]), tc)
        moved = means[:, 1:3] + offset[None, :, None] * mismatch[:, None, :]
        error = np.linalg.norm(moved - truths[:, 1:3], axis=2)
        cost = float((np.median(error, axis=0) + np.percentile(error, 90, axis=0)).sum())
        if best is None or cost < best[0]:
            best = (cost, tc)
    return best[1]


def fold_distances(folds: FoldForecasts, velocity_time: float) -> np.ndarray:
    """The folds' squared Mahalanobis distances (N, 4) of the truth under their forecasts with
    the velocity offset of ``velocity_time``."""
    means = np.array(folds.horizon_means)
    offset = velocity_offset(np.array([np.inf, *HORIZONS_S]), velocity_time)
    means = means + offset[None, :, None] * np.array(folds.mismatch)[:, None, :]
    return squared_distances(means, np.array(folds.horizon_covs), np.array(folds.truths))


def position_scales(distances: np.ndarray, at_progress: np.ndarray
                    ) -> tuple[tuple[float, ...], ...]:
    """Per progress bin, for the goal and each of ``HORIZONS_S`` (``distances`` (N, 4) in that
    order), the scale that covers 95% of the squared distances (that of the whole column
    where a bin holds fewer than ``MIN_BIN_POINTS``), within ``SCALE_BOUNDS``."""
    def scale(d: np.ndarray) -> float:
        return float(np.clip(np.sqrt(np.quantile(d, 0.95) / CHI2_95_3D), *SCALE_BOUNDS))

    bins = np.searchsorted(PROGRESS_BINS, at_progress)
    out = []
    for b in range(len(PROGRESS_BINS) + 1):
        rows = bins == b
        out.append(tuple(scale(column[rows]) if rows.sum() >= MIN_BIN_POINTS else scale(column)
                         for column in distances.T))
    return tuple(out)


def sharpened_weights(w: np.ndarray, p: np.ndarray, power: float) -> np.ndarray:
    """``ProMPMixture.sharpened``'s weights from the components' weights and class
    probabilities."""
    log_w = np.log(w) + (power - 1.0) * np.log(np.maximum(p, 1e-300))
    v = np.exp(log_w - log_w.max())
    return v / v.sum()


def stored_features(folds: FoldForecasts, sharpen: float, anchor: tuple[float, ...]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``features_of`` and the progress of every fold prediction, from what
    ``_record_mixture`` kept of its mixture (its components' goals, residuals and times to
    go), as the mixture sharpened by ``sharpen`` and anchored by ``anchor`` gives them."""
    features, at = [], []
    for (w, p, goals, residuals), remaining, newest, travelled, (elapsed, speed, peak) in zip(
            folds.components, folds.component_remaining, folds.newest, folds.travelled,
            folds.motion):
        v = sharpened_weights(w, p, sharpen)
        g = progress(travelled, float(np.linalg.norm(v @ goals - newest)))
        share = anchor[int(np.searchsorted(PROGRESS_BINS, g))]
        goal = v @ (goals + share * residuals)
        features.append(arrival_features(elapsed, speed, peak, travelled,
                                         float(np.linalg.norm(goal - newest)),
                                         float(np.exp(v @ np.log(remaining)))))
        at.append(g)
    return np.array(features), np.array(at)


def choose_goal(folds: FoldForecasts) -> tuple[float, tuple[float, ...]]:
    """The class sharpening of ``SHARPEN_CHOICES`` and its anchors (``anchors``) whose goals
    have the lowest sum over the fractions 30% to 90% of the goal error's median and 90th
    percentile on the folds: the mixture's mean (1) is nearest on average, the likeliest
    class's (larger powers) more often near."""
    ends, newest = np.array(folds.ends), np.array(folds.newest)
    travelled, fractions = np.array(folds.travelled), np.array(folds.fractions)
    scored = (fractions >= 0.3 - 1e-9) & (fractions <= 0.9 + 1e-9)
    best = None
    for power in SHARPEN_CHOICES:
        goals, residuals = [], []
        for w, p, g, r in folds.components:
            v = sharpened_weights(w, p, power)
            goals.append(v @ g)
            residuals.append(v @ r)
        goals, residuals = np.array(goals), np.array(residuals)
        at = np.array([progress(t, float(np.linalg.norm(g - x)))
                       for t, g, x in zip(travelled, goals, newest)])
        shares = anchors(goals, residuals, ends, at)
        moved = goals + np.array(shares)[np.searchsorted(PROGRESS_BINS, at)][:, None] * residuals
        error = np.linalg.norm(moved - ends, axis=1)
        cost = sum(np.median(error[fractions == f]) + np.percentile(error[fractions == f], 90)
                   for f in np.unique(fractions[scored]))
        if best is None or cost < best[0]:
            best = (cost, power, shares)
    return best[1], best[2]


def learn_forecast(model, trajs: Sequence[np.ndarray], labels: Sequence[str], folds,
                   params: dict | None, method_type: type):
    """``model`` with its ``ForecastCalibration`` learned on ``folds`` (as ``calibrate``'s),
    added to its calibration; unchanged where no fold can learn every class."""
    usable = [(test, fold) for test, fold in folds if fold is not None]
    if not usable or not model.calibration:
        return model
    params = {k: v for k, v in (params or {}).items() if k not in ("threshold", "calibrated")}
    base = {k: v for k, v in model.calibration.items() if not k.startswith("forecast_")}
    methods = [(test, method_type(**params).use_model(
        dataclasses.replace(fold, calibration=base))) for test, fold in usable]
    first = FoldForecasts()
    for g, (test, method) in enumerate(methods):
        _fold_forecasts(method, [trajs[i] for i in test], ForecastCalibration(), first)
        first.groups += [g] * (len(first.remaining) - len(first.groups))
    sharpen, anchor = choose_goal(first)
    features, at = stored_features(first, sharpen, anchor)
    arrival = fit_arrival(features, np.array(first.remaining), at, np.array(first.groups))
    third = FoldForecasts()
    for test, method in methods:
        _fold_forecasts(method, [trajs[i] for i in test],
                        ForecastCalibration(arrival, sharpen, anchor=anchor), third, scored=True)
    velocity_time = choose_velocity_time(third)
    scales = position_scales(fold_distances(third, velocity_time), np.array(third.progress))
    if model.calibration.get("scheme") != "leave-one-person-out":  # one training person
        scales = tuple(tuple(v * ONE_PERSON_SCALE for v in row) for row in scales)
    learned = ForecastCalibration(arrival, sharpen, scales, anchor, velocity_time).to_dict() | {
        "forecast_predictions": len(first.remaining)}
    return dataclasses.replace(model, calibration=base | learned)


def _fold_forecasts(method, trajs: Sequence[np.ndarray], calibration: ForecastCalibration,
                    out: FoldForecasts, scored: bool = False) -> None:
    """Each held-out movement's mixture at ``FORECAST_FRACTIONS`` into ``out`` (the goal's
    and the arrival's inputs), and with ``scored`` its forecast ``HORIZONS_S`` ahead (read
    there only) with the truth."""
    from promp_predictor.core.fractions import cut_length

    for x in trajs:
        stream = method.new_stream()
        for f in FORECAST_FRACTIONS:
            n = cut_length(len(x), f)
            if n >= len(x):
                continue
            stream.extend(x[len(stream):n])
            stream.predict()
            raw = stream.mixture()
            mixture, g = _record_mixture(raw, x, n, f, stream.path, calibration, out)
            if scored:
                _record_forecast(raw, mixture, x, n, g, stream.path, calibration, out)


def _record_mixture(raw: ProMPMixture, x: np.ndarray, n: int, fraction: float, path,
                    calibration: ForecastCalibration, out: FoldForecasts
                    ) -> tuple[ProMPMixture, float]:
    """What ``choose_goal`` and ``fit_arrival`` read of one prediction (the prefix ``x[:n]``,
    its stream's ``path`` record); the mixture as sharpened and its progress."""
    rate, newest = path.rate_hz, x[n - 1]
    goals, _ = raw.positions(np.ones((len(raw.phase), 1)))
    out.components.append((raw.weights, raw.class_proba, goals[:, 0], raw.residuals(newest)))
    out.component_remaining.append(raw.remaining)
    out.motion.append(((n - 1) / rate, path.speed, path.peak_speed))
    out.newest.append(newest)
    out.travelled.append(float(np.linalg.norm(newest - raw.origin)))
    out.fractions.append(fraction)
    mixture = raw.sharpened(calibration.sharpen)
    g = ForecastCalibration.progress_of(mixture, newest)
    anchor = calibration.anchor_at(int(np.searchsorted(PROGRESS_BINS, g))) or 0.0
    out.features.append(features_of(mixture, newest, (n - 1) / rate, path.speed,
                                    path.peak_speed, anchor))
    out.ends.append(x[-1])
    out.remaining.append((len(x) - n) / rate)
    out.progress.append(g)
    return mixture, g


def _record_forecast(raw: ProMPMixture, mixture: ProMPMixture, x: np.ndarray, n: int,
                     g: float, path, calibration: ForecastCalibration,
                     out: FoldForecasts) -> None:
    """One prediction's forecast at the goal and ``HORIZONS_S`` ahead, the truth there and
    its velocity's mismatch (``choose_velocity_time``, ``fold_distances``)."""
    rate, newest = path.rate_hz, x[n - 1]
    forecast = calibration.forecast(raw, newest, (n - 1) / rate, path.speed, path.peak_speed,
                                    times=np.array([0.0, *HORIZONS_S]))
    means, covs = forecast.at(np.array(HORIZONS_S))
    out.horizon_means.append(np.concatenate([forecast.goal[None], means]))
    out.horizon_covs.append(np.concatenate([forecast.goal_cov[None], covs]))
    out.truths.append(horizon_truths(x[n:], x[-1], rate))
    timed = (mixture.retimed(calibration.arrival.predict(out.features[-1], g)[0])
             if calibration.arrival is not None else mixture)
    out.mismatch.append(path.velocity - timed.weights @ timed.velocities())
