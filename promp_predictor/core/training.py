"""Training from a dataset: a movement model and ``default``'s calibration, both learned from
the same movements (what ``train``, ``evaluate --lopo`` and the demo do)."""

from __future__ import annotations

from promp_predictor.core.calibration import calibrate, held_out_models
from promp_predictor.core.dataset import resample
from promp_predictor.core.forecast.scales import learn_forecast
from promp_predictor.core.methods.default import DefaultMethod
from promp_predictor.core.model import DEFAULT_RATE_HZ, MovementModel
from promp_predictor.core.silence import learn_silence


def train_model(movements, rate_hz: float | None = None, n_basis: int | None = None,
                metadata: dict | None = None, params: dict | None = None) -> MovementModel:
    """Learn a model from dataset movements, and its calibration and silence (``silence.py``)
    from the same movements (both on the same held-out folds, learnt once)."""
    rate = DEFAULT_RATE_HZ if rate_hz is None else rate_hz
    model = MovementModel.from_movements(movements, rate_hz=rate, n_basis=n_basis,
                                         metadata=metadata)
    trajs = [resample(m.t, m.xyz, rate) for m in movements]
    labels, groups = [m.label for m in movements], [m.person for m in movements]
    folds = held_out_models(model, trajs, labels, groups)
    model = calibrate(model, trajs, labels, groups, params, DefaultMethod, folds)
    model = learn_forecast(model, trajs, labels, folds, params, DefaultMethod)
    return learn_silence(model, trajs, labels, groups, folds)
