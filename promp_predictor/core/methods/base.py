"""What every classification method shares: scikit-learn style fit/predict/predict_proba/classes_,
the decision rule with a threshold, and a per-sample stream for online use."""

from __future__ import annotations

import copy
import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.model import DEFAULT_N_BASIS, DEFAULT_RATE_HZ, MovementModel
from promp_predictor.core.samples import checked_points, checked_trajectory
from promp_predictor.core.silence import Silence, SilenceTracker, learn_silence, silenced

FORECAST_NOISE_FLOOR_M = 0.005  # the paper's mocap-level noise (paper.py), in its forecast


class NotFittedError(ValueError, AttributeError):
    """A method asked to predict before ``fit`` or ``use_model`` (as scikit-learn's)."""


@dataclass(frozen=True)
class Prediction:
    """One prediction for a partial movement.

    ``proba`` sums to 1 over the classes; ``label`` is None below the threshold, or when the
    movement is no reach of a known class (``silence.py``); ``goal`` is the predicted end
    position (3,) and ``path`` the predicted rest of the movement (m, 3). ``reason``: why the
    label is None (one of ``silence.REASONS``), None with a label. ``choice``: the index of the
    class the method recognised (the label's, also below the threshold; None: the most
    probable) and ``phase`` where it puts the newest sample (0..1; None: by the class's mean
    duration), which its forecast reads (``Method.forecast_one``).
    """

    proba: np.ndarray
    label: str | None
    goal: np.ndarray
    path: np.ndarray
    reason: str | None = None
    choice: int | None = None
    phase: float | None = None


class Method:
    """Base of the classification methods (scikit-learn's estimator conventions: the
    constructor's parameters are attributes of the same names, ``get_params``/``set_params``,
    ``fit`` returns the method, learned state ends in ``_``). Subclasses implement
    ``_predict_one``."""

    name = "base"
    prepared_: object | None = None  # a new token each time it is prepared (streams keep it)
    silence_: Silence | None = None  # the model's (silence.py), None: never silenced
    silences_itself = False  # its _predict_one applies the silence already

    def __init__(self, threshold: float = 0.0) -> None:
        self.threshold = checked_threshold(threshold)

    # ----- parameters -----
    @classmethod
    def _param_names(cls) -> tuple[str, ...]:
        return tuple(p for p in inspect.signature(cls.__init__).parameters if p != "self")

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters, as checked (``deep`` is scikit-learn's: no method
        holds another estimator)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params) -> Method:
        """Change parameters, each checked as the constructor checks it. A fitted method
        prepares again for its model (the calibration learned at ``fit`` is kept; streams begun
        before refuse to predict), unless only the threshold changes. If that fails, nothing
        has changed."""
        unknown = sorted(set(params) - set(self._param_names()))
        if unknown:
            raise ValueError(f"{type(self).__name__} has no parameter(s) {', '.join(unknown)}; "
                             f"its parameters: {', '.join(self._param_names())}")
        checked = type(self)(**{**self.get_params(), **params})
        before = self.get_params()
        for name in params:
            setattr(self, name, getattr(checked, name))
        if hasattr(self, "model_") and set(params) - {"threshold"}:
            try:
                self._prepare_for(self.model_)
            except BaseException:
                for name, value in before.items():
                    setattr(self, name, value)
                raise
        return self

    def __sklearn_tags__(self):
        """A classifier to scikit-learn (``cross_val_score``, ``GridSearchCV``); called by
        scikit-learn only, which this package does not need."""
        from sklearn.utils import ClassifierTags, InputTags, Tags, TargetTags

        return Tags(estimator_type="classifier", target_tags=TargetTags(required=True),
                    classifier_tags=ClassifierTags(), no_validation=True,
                    input_tags=InputTags(two_d_array=False, three_d_array=True))

    # ----- estimator API -----
    def fit(self, X: Sequence[np.ndarray], y: Sequence[str], rate_hz: float = DEFAULT_RATE_HZ,
            n_basis: int | None = DEFAULT_N_BASIS, groups: Sequence[str] | None = None
            ) -> Method:
        """Learn from whole demonstrations ``X`` (each (n_i, 3) at ``rate_hz``), labels ``y``
        (``groups``, the person of each: the held-out folds of the silence, ``silence.py``)."""
        check_groups(groups, y)
        model = MovementModel.fit(X, y, rate_hz=rate_hz, n_basis=n_basis)
        return self.use_model(learn_silence(model, X, y, groups))

    def use_model(self, model: MovementModel) -> Method:
        """Use an already learned model (as loaded from a file) instead of fitting."""
        self._prepare_for(model)
        return self

    def _prepare_for(self, model: MovementModel) -> None:
        """``model_`` and what ``_prepare`` computes from it and the parameters, all or nothing
        (a copy is prepared, then taken); a new ``prepared_`` token, which streams keep."""
        ready = copy.copy(self)
        ready.model_ = model
        ready.silence_ = Silence.from_calibration(model.calibration)
        ready._prepare()
        ready.prepared_ = object()
        self.__dict__.update(ready.__dict__)

    @property
    def classes_(self) -> np.ndarray:
        return np.array(self.fitted_model().classes)

    def fitted_model(self) -> MovementModel:
        """The model learned or given; NotFittedError before ``fit`` or ``use_model``."""
        model = getattr(self, "model_", None)
        if model is None:
            raise NotFittedError(f"this {type(self).__name__} is not fitted: call fit(X, y) or "
                                 "use_model(MovementModel.load(path)) first")
        return model

    def predict_proba(self, X: Sequence[np.ndarray]) -> np.ndarray:
        """Class probabilities (n, n_classes) of partial trajectories of unknown total length."""
        n_classes = len(self.fitted_model().classes)
        return np.array([self.predict_one(x).proba for x in X]).reshape(-1, n_classes)

    def predict(self, X: Sequence[np.ndarray]) -> list[str | None]:
        """The label of each partial trajectory, or None below the threshold."""
        return [self.predict_one(x).label for x in X]

    def score(self, X: Sequence[np.ndarray], y: Sequence[str]) -> float:
        """The share of ``X`` labelled ``y`` (a None counts as wrong), as scikit-learn's
        classifiers score."""
        labels = self.predict(X)
        if len(labels) != len(y):
            raise ValueError(f"{len(labels)} trajectories but {len(y)} labels")
        return float(np.mean([a == b for a, b in zip(labels, y)])) if labels else 0.0

    def predict_one(self, x: np.ndarray) -> Prediction:
        """Prediction for one partial trajectory (n, 3), sampled at the model's rate."""
        model = self.fitted_model()
        x = checked_trajectory(x)
        prediction = self._predict_one(x)
        if self.silences_itself:
            return prediction
        tracker = SilenceTracker(model, self.silence_)
        tracker.extend(x)
        return silenced(prediction, tracker.reason())

    def predict_prefixes(self, x: np.ndarray, lengths: Sequence[int]) -> list[Prediction]:
        """Predictions for the first ``n`` samples of ``x``, for each ``n`` in ``lengths``."""
        return [self.predict_one(x[:n]) for n in lengths]

    def forecast_one(self, x: np.ndarray, prediction: Prediction) -> Forecast:
        """The forecast of ``prediction`` for the prefix ``x`` (n, 3), the paper's way: the
        recognised class's absolute ProMP conditioned on ``x`` at the method's phase (by the
        class's mean duration where it has none), timed by the duration that phase implies."""
        from promp_predictor.core.forecast.components import conditioned_mixture

        model = self.fitted_model()
        c = int(np.argmax(prediction.proba)) if prediction.choice is None else prediction.choice
        durations = np.concatenate(model.durations)
        elapsed = (len(x) - 1) / model.rate_hz
        phase = prediction.phase
        if phase is None:
            phase = min(elapsed / float(np.mean(model.durations[c])), 1.0)
        duration = float(np.clip(elapsed / max(phase, 1e-9), 0.5 * durations.min(),
                                 2.0 * durations.max()))
        mixture = conditioned_mixture(model.absolute[c], x, phase, duration,
                                      FORECAST_NOISE_FLOOR_M, c)
        return mixture.forecast()

    def with_threshold(self, threshold: float) -> Method:
        """This method deciding at ``threshold``: a shallow copy (the learned state is shared)
        when it differs, else ``self``. Nothing of ``self`` changes."""
        threshold = checked_threshold(threshold)
        if threshold == self.threshold:
            return self
        clone = copy.copy(self)
        clone.threshold = threshold
        return clone

    def new_stream(self) -> Stream:
        """A stream that takes one movement sample by sample (the online path)."""
        self.fitted_model()
        return Stream(self)

    # ----- for subclasses -----
    def _prepare(self) -> None:
        """Precompute what predictions need from ``self.model_``."""

    def _predict_one(self, x: np.ndarray) -> Prediction:
        raise NotImplementedError

    def _decide(self, proba: np.ndarray, choice: int | None = None) -> str | None:
        """The chosen class (argmax by default), or None when its probability is below threshold."""
        k = int(np.argmax(proba)) if choice is None else choice
        return self.model_.classes[k] if proba[k] >= self.threshold else None


def check_groups(groups: Sequence[str] | None, y: Sequence[str]) -> None:
    """ValueError unless ``groups`` is None or names one person per label."""
    if groups is not None and len(groups) != len(y):
        raise ValueError(f"groups: {len(groups)} given for {len(y)} labels (one person per "
                         "movement)")


def checked_threshold(threshold: float) -> float:
    """``threshold`` if it is a probability (the rule of ``params.PARAMS``), else ValueError."""
    from promp_predictor.core.params import check_value

    if isinstance(threshold, (np.integer, np.floating)):  # a numpy scalar, as the others take
        threshold = float(threshold)
    reason = check_value("threshold", threshold)
    if reason:
        raise ValueError(reason)
    return threshold


def checked_number(name: str, value: object, *, low: float | None = None,
                   high: float | None = None, positive: bool = False,
                   integer: bool = False) -> float | int:
    """``value`` if it is a finite number (a whole one with ``integer``) at least ``low``, at
    most ``high`` (and above 0 with ``positive``), else ValueError naming ``name``: the
    constructors' checks, so that ``evaluate --params`` and the library refuse a bad value
    before any model is read (and not with a 300 GiB allocation)."""
    kind = "a whole number" if integer else "a number"
    number = (isinstance(value, (int, float, np.integer, np.floating))
              and not isinstance(value, bool) and math.isfinite(value))
    if not number or (integer and value != int(value)):
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    if positive and not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low:g}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high:g}, got {value!r}")
    return int(value) if integer else float(value)


class Stream:
    """One movement fed sample by sample. This generic form keeps the samples and predicts on the
    whole buffer; methods with an incremental update override it. ``method`` decides the label
    (its threshold); it may be replaced by ``method.with_threshold(...)`` between predictions."""

    def __init__(self, method: Method) -> None:
        self.method = method
        self.model, self.prepared = method.fitted_model(), method.prepared_
        self._points: list[np.ndarray] = []
        self.silence = SilenceTracker(self.model, method.silence_)

    def __len__(self) -> int:
        return len(self._points)

    def extend(self, points: np.ndarray) -> None:
        """Append samples (k, 3) (or one (3,)) at the model's rate; ValueError for a sample
        that is not finite (nothing of it is taken)."""
        check_same_model(self)
        points = checked_points(points)
        self._points.extend(points)
        self.silence.extend(points)

    def predict(self) -> Prediction:
        """The prediction for the samples so far. Their reach is not bounded here, as online
        the segmenter decides what a movement is (a rigid body may travel on)."""
        check_same_model(self)
        if not self._points:
            raise ValueError("no samples in the stream")
        return silenced(self.method._predict_one(np.array(self._points)),
                        self.silence.reason())

    def forecast(self, prediction: Prediction | None = None) -> Forecast:
        """The forecast of the samples so far (``Method.forecast_one``), of ``prediction``
        (this stream's newest) or of a new one."""
        points = np.array(self._points)
        return self.method.forecast_one(points, prediction or self.predict())


def check_same_model(stream: Stream) -> None:
    """ValueError if the stream's method was fitted or prepared again since the stream began
    (its state belongs to what the method was then)."""
    if stream.method.fitted_model() is not stream.model or \
            stream.method.prepared_ is not stream.prepared:
        raise ValueError("the method was fitted again, given another model or other "
                         "parameters since this stream began: start a new stream")
