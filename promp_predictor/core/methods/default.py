"""Our method: a joint posterior over class, frame and speed, updated sample by sample.

For every class ``c`` and every candidate movement duration ``T_k`` (a log-spaced grid), sample
``i`` of the movement lies at phase ``z = min(i / (rate T_k), 1)``. Each sample is a
linear-Gaussian observation of a class's ProMP weights, ``y_i = (I ⊗ φ(z)ᵀ) w + ε``, in two
frames:

- the *relative* frame: the ProMP of the start-relative positions ``x_i - x_0`` (the shape of the
  movement, which carries over between persons and set-ups early on);
- the *absolute* frame: the ProMP of the absolute positions conditioned on the observed start
  ``x_0`` (where the hand is going in the room, which decides near the goal).

A Kalman filter per (frame, class, duration) in weight space gives the exact marginal likelihood
``p(x_1..x_n | x_0, c, T_k)`` under the full-covariance ProMP, with no T×T matrix (Maeda et al.
2017). Both frames observe ``y_i = x_i - x_0``: an absolute ProMP is the same filter started from
its mean shifted by ``-x_0`` (the basis rows sum to 1), so both share one gain table. The
covariance half of the filters does not depend on the data, so it is computed once per model
(``gain_table.py``) and a stream carries only the means: O(basis) per filter and sample. A model
too large for ``max_table_mb`` falls back to full filters (``kalman.py``), O(basis²).

The class posterior mixes the frames and durations,
``p(c | x) ∝ Σ_f Σ_k p(f) p(T_k | c) p(x | x_0, c, f, T_k)^(1/τ)``: fixed frame weights, a broad
log-normal duration prior per class, and a fixed likelihood temperature ``τ``. The probabilities
are then calibrated, ``p ∝ p(c | x)^(1/T)``, with a temperature ``T`` learned at training time from
the training data alone (``calibration.py``) and stored in the model; the most probable class
does not change.
"""

from __future__ import annotations

import warnings

import numpy as np

from promp_predictor.core.forecast.components import filter_mixture, filter_weights
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.forecast.mixture import ProMPMixture
from promp_predictor.core.forecast.scales import ForecastCalibration
from promp_predictor.core.library_warnings import LibraryWarning
from promp_predictor.core.methods.base import (
    Method,
    Prediction,
    Stream,
    check_groups,
    check_same_model,
    checked_number,
)
from promp_predictor.core.methods.decision import (
    decide,
    posterior_terms,
    predicted_path,
    readout_arrays,
    warm_up,
)
from promp_predictor.core.methods.gain_table import GainTable, TabledBank
from promp_predictor.core.methods.kalman import FilterBank
from promp_predictor.core.methods.posterior import (
    GoalTerm,
    NearTerm,
    PathTerm,
    Readout,
    temperature_at,
)
from promp_predictor.core.model import DEFAULT_RATE_HZ, MovementModel
from promp_predictor.core.paths import PathRecorder, no_distances
from promp_predictor.core.promp import N_DOF, basis
from promp_predictor.core.samples import checked_points, checked_trajectory
from promp_predictor.core.silence import SilenceTracker, learn_silence, silence_outcome

FRAMES = ("relative", "absolute")


# duration_range: the candidate durations span these multiples of the demonstrations' shortest
# and longest at most (a wider grid only thins the candidates out).
DURATION_RANGE_BOUNDS = (0.05, 20.0)


class DefaultMethod(Method):
    """Joint class, frame and speed posterior with incremental Kalman filters in ProMP weight
    space."""

    name = "default"
    silences_itself = True  # through its stream

    def __init__(
        self,
        threshold: float = 0.0,
        n_durations: int = 24,
        duration_range: tuple[float, float] = (0.5, 2.0),
        duration_spread: float = 20.0,
        noise_floor: float = 0.002,
        temperature: float = 10.0,
        path_points: int = 20,
        frames: tuple[str, ...] = ("relative",),
        max_table_mb: float = 512.0,
        calibrated: bool = True,
    ) -> None:
        super().__init__(threshold)
        if (isinstance(frames, str) or not isinstance(frames, (tuple, list)) or not frames
                or any(f not in FRAMES for f in frames) or len(set(frames)) < len(frames)):
            raise ValueError(f"frames must be a non-empty subset of {FRAMES}, got {frames!r}")
        lo, hi = DURATION_RANGE_BOUNDS
        if (not isinstance(duration_range, (tuple, list)) or len(duration_range) != 2
                or not lo <= checked_number("duration_range", duration_range[0])
                <= checked_number("duration_range", duration_range[1]) <= hi):
            raise ValueError(f"duration_range must be two numbers {lo:g} <= low <= high <= "
                             f"{hi:g} (multiples of the demonstrations' durations), got "
                             f"{duration_range!r}")
        if not isinstance(calibrated, (bool, np.bool_)):
            raise ValueError(f"calibrated must be true or false, got {calibrated!r}")
        calibrated = bool(calibrated)
        self.n_durations = checked_number("n_durations", n_durations, low=1, high=1000,
                                          integer=True)
        # Kept as given where it is already a pair of floats (scikit-learn's clone checks that
        # the constructor stores what it was given).
        self.duration_range = (duration_range if isinstance(duration_range, tuple) and all(
            type(v) is float for v in duration_range) else
            (float(duration_range[0]), float(duration_range[1])))
        self.duration_spread = checked_number("duration_spread", duration_spread, low=0.01,
                                              high=1e6)
        self.noise_floor = checked_number("noise_floor", noise_floor, low=0.0, high=1.0)
        self.temperature = checked_number("temperature", temperature, positive=True, high=1e6)
        self.path_points = checked_number("path_points", path_points, low=2, high=10000,
                                          integer=True)
        self.frames = tuple(frames)
        self.max_table_mb = checked_number("max_table_mb", max_table_mb, low=0.0, high=1e6)
        self.calibrated = calibrated


    def _prepare(self) -> None:
        model = self.model_
        all_durations = np.concatenate(model.durations)
        lo = all_durations.min() * self.duration_range[0]
        hi = all_durations.max() * self.duration_range[1]
        self.durations_ = np.geomspace(lo, hi, self.n_durations)  # (K,)
        self._rate_durations = model.rate_hz * self.durations_  # samples to phase 1 (K,)
        log_t = np.log(self.durations_)
        priors = []
        for c, d in enumerate(model.durations):
            mean, std = np.log(d).mean(), max(np.log(d).std(), 0.1) * self.duration_spread
            if model.duration_prior is not None:  # an adapted model's own (adaptation.py)
                mean, std = model.duration_prior[c]
            lp = -0.5 * ((log_t - mean) / std) ** 2
            priors.append(lp - np.logaddexp.reduce(lp))
        self.log_prior_ = np.array(priors)  # (C, K)
        promps = [p for f in self.frames for p in getattr(model, f)]  # frame-major, (F*C)
        self._mu0 = np.array([p.mu_w for p in promps])  # (F*C, D*B)
        self._cov0 = np.array([p.cov_w for p in promps])  # (F*C, D*B, D*B)
        # The positions' own noise, as a forecast's covariance adds it (components.py).
        self._position_noise = np.array([p.noise_var for p in promps]) + self.noise_floor**2
        # With one training person, the samples interpolated between a slower sensor's frames
        # count as one frame's evidence (calibration.calibrate says so: samples_per_frame).
        # It is how the evidence is weighed, so it holds with calibrated=False too (the folds).
        self._noise = self._position_noise * float(model.calibration.get("samples_per_frame",
                                                                          1.0))
        self._absolute = np.array([f == "absolute" for f in self.frames for _ in model.classes])
        self._log_frames = float(np.log(len(self.frames)))  # the frames' prior, log 1/F
        self._end_points = np.array(model.end_points, dtype=float)  # writable: one compiled type
        # What the calibration learned (calibration.py); none when uncalibrated.
        cal = model.calibration if self.calibrated else {}
        self._warn_other_params(model.calibration)
        self.calibration_temperature_ = float(cal.get("temperature", 1.0))
        self.calibration_temperature_end_ = float(cal.get("temperature_end",
                                                          self.calibration_temperature_))
        self.goal_ = GoalTerm.from_dict(cal)
        self.path_ = PathTerm.from_dict(cal)
        self.near_ = NearTerm.from_dict(cal)
        self.forecast_calibration_ = ForecastCalibration.from_dict(cal)
        self.terms_ = posterior_terms(self.goal_, self.path_, self.near_,
                                      self.calibration_temperature_,
                                      self.calibration_temperature_end_)  # decision.py's
        # The covariance half of every update depends on the sample index only: precompute it
        # once (gain_table.py) unless that table would be larger than max_table_mb.
        n = int(np.ceil(model.rate_hz * self.durations_.max())) + 2
        phases = self.phases(np.arange(n)[:, None])
        size = GainTable.nbytes_for(len(promps), self._mu0.shape[1], phases)
        self.gain_table_ = None
        if size <= self.max_table_mb * 2**20:
            self.gain_table_ = GainTable(self._cov0, self._noise, phases,
                                         lambda z: basis(z, model.n_basis))
        if model.paths is not None:  # load the compiled distance loop now, not at a first pose
            warm = PathRecorder(model.rate_hz)
            warm.extend(np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]]))
            model.paths.distances(warm)
        warm_up()  # and the decision's

    def _warn_other_params(self, calibration: dict) -> None:
        """Warn when the calibration was learned for other evidence parameters than these."""
        from promp_predictor.core.calibration import CalibrationMismatch, calibration_mismatch

        text = calibration_mismatch(calibration, self.get_params())
        if text:
            warnings.warn(text, CalibrationMismatch, stacklevel=5)

    def fit(self, X, y, rate_hz: float = DEFAULT_RATE_HZ, n_basis: int | None = None,
            groups=None) -> DefaultMethod:
        """Learn the model and its calibration from ``X``, ``y``; ``groups`` names the person of
        each movement (leave-one-person-out calibration), else it is k-fold."""
        from promp_predictor.core.calibration import UNCALIBRATED, calibrate, held_out_models
        from promp_predictor.core.forecast.scales import learn_forecast

        check_groups(groups, y)
        model = MovementModel.fit(X, y, rate_hz=rate_hz, n_basis=n_basis)
        folds = held_out_models(model, X, y, groups)
        model = calibrate(model, X, y, groups, self.get_params(), type(self), folds)
        model = learn_forecast(model, X, y, folds, self.get_params(), type(self))
        model = learn_silence(model, X, y, groups, folds)
        if self.calibrated and not model.calibration:
            warnings.warn(UNCALIBRATED, LibraryWarning, stacklevel=2)
        return self.use_model(model)

    def new_stream(self) -> DefaultStream:
        self.fitted_model()
        return DefaultStream(self)

    def _predict_one(self, x: np.ndarray) -> Prediction:
        stream = self.new_stream()
        stream.extend(x)
        return stream.predict()

    def predict_prefixes(self, x: np.ndarray, lengths) -> list[Prediction]:
        """One pass over ``x``, read out after each prefix length (same result as predict_one)."""
        return self._prefixes(x, lengths, raw=False)

    def prefix_readouts(self, x: np.ndarray, lengths) -> list[Readout]:
        """``DefaultStream.readout`` after each prefix length: all that the goal and path terms
        and the calibration act on (``posterior.class_log_posterior``)."""
        return self._prefixes(x, lengths, raw=True)

    def _prefixes(self, x: np.ndarray, lengths, raw: bool) -> list:
        x = checked_trajectory(x)  # as predict_one checks it
        stream, out = self.new_stream(), []
        for n in sorted(lengths):
            stream.extend(x[len(stream):n])
            out.append(stream.readout() if raw else stream.predict())
        order = np.argsort(np.argsort(lengths))
        return [out[i] for i in order]

    def temperature_at(self, readout: Readout) -> float | np.ndarray:
        """The calibration temperature where ``readout`` is (``posterior.temperature_at``); the
        one temperature of a model whose start and end temperatures are the same."""
        start, end = self.calibration_temperature_, self.calibration_temperature_end_
        if end == start:
            return start
        return temperature_at(start, end, readout.travelled, readout.distances)

    def phases(self, i: int | np.ndarray) -> np.ndarray:
        """Phase of sample ``i`` under every candidate duration: (K,) (or broadcast with i)."""
        return np.minimum(i / self._rate_durations, 1.0)




class DefaultStream(Stream):
    """Incremental state of one movement: O(F C K basis) per sample with the gain table (else
    O(F C K basis²)), constant in the movement's length."""

    def __init__(self, method: DefaultMethod) -> None:
        self.method = method
        self.model, self.prepared = method.fitted_model(), method.prepared_
        self.n = 0
        self.path = PathRecorder(method.model_.rate_hz)
        self.silence = SilenceTracker(self.model, method.silence_, self.path)
        table = method.gain_table_
        self.bank: TabledBank | FilterBank
        if table is not None:
            self.bank = TabledBank(table, method._mu0)
        else:
            self.bank = FilterBank(method._mu0, method._cov0, method._noise,
                                   len(method.durations_))
        # What the log likelihoods are conditioned on: x_0 under an absolute frame (``_start``)
        self._start_loglik = np.zeros_like(self.bank.loglik)
        self._decision: tuple[np.ndarray, np.ndarray, int] | None = None  # joint, proba, n

    def __len__(self) -> int:
        return self.n

    @property
    def origin(self) -> np.ndarray:
        """The first sample: the origin of both frames (kept by the path record)."""
        return self.path.origin

    def extend(self, points: np.ndarray) -> None:
        """Fold in samples (k, 3) (or one (3,)): one compiled call for all of them (two for the
        first); ValueError for a sample that is not finite (nothing of it is taken), or when
        the method was prepared again since the stream began."""
        check_same_model(self)
        points = checked_points(points)
        if len(points) == 0:
            return
        self.path.extend(points)  # the silence's path record too
        if self.n == 0:
            self._start()
            points = points[1:]
            if len(points) == 0:
                return
        self._update(points - self.origin)

    def _start(self) -> None:
        """The first sample ``x_0`` (``origin``, already in the path record). The absolute
        filters start from their means shifted by ``-x_0``; the log likelihoods from here on are
        conditioned on ``x_0``."""
        m = self.method
        b = m.model_.n_basis
        self.bank.mean[m._absolute] -= np.repeat(self.origin, b)
        self._update(np.zeros((1, N_DOF)))
        # Only the absolute frame is conditioned on x_0; x_0 - x_0 = 0 under the relative ProMP
        # is evidence of the start's spread, which differs between classes.
        if m._absolute.any():
            self._start_loglik = self.bank.loglik * m._absolute[:, None]

    def _update(self, ys: np.ndarray) -> None:
        m = self.method
        if isinstance(self.bank, TabledBank):
            self.bank.update_many(ys)
        else:
            z = m.phases(np.arange(self.n, self.n + len(ys))[:, None])  # (k, K)
            phis = basis(z.reshape(-1), m.model_.n_basis).reshape(*z.shape, -1)  # (k, K, B)
            self.bank.update_many(phis, ys)
        self.n += len(ys)

    def readout(self, paths: bool = True, rest: bool = True) -> Readout:
        """The filters' log p(c, f, T_k, x | x_0) and where the newest sample is
        (``posterior.Readout``; one compiled call, ``decision.readout_arrays``); path distances
        are zeros for a model without path records, or unless ``paths``; the rest point's
        distances are the newest sample's unless ``rest``."""
        m = self.method
        check_same_model(self)
        if self.n == 0:
            raise ValueError("no samples in the stream")
        newest = self.path.newest
        joint, phases, distances, travelled, rest_d = readout_arrays(
            self.bank.loglik, self._start_loglik, m.log_prior_, m.temperature, m._log_frames,
            m._rate_durations, self.n - 1, m._end_points, newest, self.origin,
            self.path.rest_point if rest else newest)
        index = m.model_.paths if paths else None
        path_d = index.distances(self.path) if index is not None else no_distances(len(distances))
        return Readout(joint, phases, distances, travelled, path_d, self.path.arrival, rest_d)

    def predict(self) -> Prediction:
        """The class probabilities, label (or why none: ``silence.py``), goal and predicted
        path (``decision.py``: one compiled call for the posterior, one for the path)."""
        m = self.method
        # Skip what the model's terms do not read: the path term off, the goal term not
        # gated by the rest gate (the only reader of the rest point).
        readout = self.readout(paths=m.path_.weight > 0.0, rest=m.goal_.reads("rest"))
        _, proba, c, f, k = decide(readout, m.terms_)
        self._decision = (readout.joint, proba, self.n)
        weights = self.bank.mean[f * len(m.model_.classes) + c, k]
        path = predicted_path(weights, float(readout.phases[k]), self.origin, m.path_points)
        known = readout.path_distances if m.path_.weight > 0.0 else None  # computed already
        label, reason = silence_outcome(m._decide(proba, c), self.silence.reason(known))
        return Prediction(proba, label, path[-1], path, reason)

    def mixture(self, proba: np.ndarray | None = None) -> ProMPMixture:
        """The filters as a mixture of trajectory distributions (``forecast.components``),
        weighted by the newest prediction's class probabilities or by ``proba`` (e.g. the true
        class's, for the oracle); it predicts first if no prediction was made at this
        sample."""
        m = self.method
        check_same_model(self)
        if self._decision is None or self._decision[2] != self.n:
            self.predict()
        joint, published, _ = self._decision
        weights = filter_weights(joint, published if proba is None else np.asarray(proba))
        return filter_mixture(self.bank.mean, m._cov0, m._noise, m._position_noise, weights,
                              self.n, m._rate_durations, m.model_.rate_hz, self.origin)

    def forecast(self, prediction: Prediction | None = None,
                 proba: np.ndarray | None = None) -> Forecast:
        """Where and when the movement goes from here: the ``mixture``'s forecast, timed and
        widened as the model's calibration learned (``forecast.scales``). ``prediction`` is
        not needed: the stream's state is read."""
        m = self.method
        return m.forecast_calibration_.forecast(
            self.mixture(proba), self.path.newest, (self.n - 1) / m.model_.rate_hz,
            self.path.speed, self.path.peak_speed, self.path.velocity)
