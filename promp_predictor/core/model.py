"""The learned movement model: one ProMP per class, and its versioned file (npz, no pickle)."""

from __future__ import annotations

import io
import json
import math
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from promp_predictor.constants import MAX_RATE_HZ, NONE_LABEL
from promp_predictor.core.dataset import (
    MIN_SAMPLES,
    Movement,
    atomic_write_bytes,
    check_class_name,
    resample,
)
from promp_predictor.core.paths import PathIndex
from promp_predictor.core.promp import MAX_BASIS, MIN_BASIS, N_DOF, ProMP, fit_weights
from promp_predictor.core.samples import checked_trajectory

FORMAT = "promp_predictor.model"
VERSION = 3  # 2: the calibration learned at training time; 3: the path records (paths.py)
READABLE_VERSIONS = (1, 2, 3)  # older files load without what they lack
DEFAULT_N_BASIS = None  # chosen from the data, see choose_n_basis
BASIS_CHOICES = (12, 16, 20, 24)
FIT_TOLERANCE_M = 0.0015
DEFAULT_RATE_HZ = 100.0
SAME_RATE_TOLERANCE = 0.01  # a sensor this close to the model's rate (jittery stamps) is at it
# Where a movement starts is only known to a few samples online (the segmenter's onset, the
# rest before it), and ``default`` reads each sample at a phase counted from the first. Its
# relative ProMPs therefore learn from every demonstration started this much earlier (rest
# samples before it) and later (its first samples dropped) too, in seconds.
ONSET_SHIFTS_S = (-0.02, 0.0, 0.02)


MIN_CLASS_MOVEMENTS = 2  # demonstrations a class needs (a mean and a covariance)


class ModelError(ValueError):
    """A model file that cannot be loaded, or a model that cannot be learned."""


def choose_n_basis(
    trajectories: Sequence[np.ndarray], labels: Sequence[str],
    choices: Sequence[int] = BASIS_CHOICES, tolerance: float = FIT_TOLERANCE_M,
) -> int:
    """The fewest basis functions that fit every class to within ``tolerance`` (RMS, metres).

    A class that the basis fits worse than the others gets a broader ProMP and loses likelihood
    for that alone; enough basis functions to fit all classes to mocap accuracy avoid that bias.
    """
    for n_basis in choices:
        worst = 0.0
        for label in set(labels):
            residuals = [fit_weights(x - x[0], n_basis)[1].mean()
                         for x, lab in zip(trajectories, labels) if lab == label]
            worst = max(worst, float(np.sqrt(np.mean(residuals))))
        if worst <= tolerance:
            return n_basis
    return choices[-1]


def onset_shifted(x: np.ndarray, rate_hz: float,
                  shifts_s: Sequence[float] = ONSET_SHIFTS_S) -> list[np.ndarray]:
    """``x`` as seen from onsets shifted by ``shifts_s``: earlier repeats the first sample,
    later drops samples (never below 3 left)."""
    out = []
    for shift in shifts_s:
        k = round(shift * rate_hz)
        if k < 0:
            out.append(np.concatenate([np.repeat(x[:1], -k, axis=0), x]))
        else:
            out.append(x[min(k, len(x) - 3):])
    return out


@dataclass(frozen=True)
class MovementModel:
    """ProMPs learned per class, on absolute positions and on positions relative to the start.

    ``absolute`` serves the paper's method, ``relative`` our default one. ``durations`` holds the
    demonstration durations (s) per class, ``end_points`` the mean absolute end position per class.
    """

    classes: tuple[str, ...]
    rate_hz: float
    absolute: tuple[ProMP, ...]
    relative: tuple[ProMP, ...]
    durations: tuple[np.ndarray, ...]
    end_points: np.ndarray  # (C, 3)
    template_len: int
    metadata: dict = field(default_factory=dict)
    calibration: dict = field(default_factory=dict)  # e.g. {"temperature": ...}, calibration.py
    paths: PathIndex | None = None  # the demonstrations' path records (paths.py)
    sensor_rate_hz: float | None = None  # the recordings' own rate; None: ``rate_hz``
    # Per class (C, 2): mean and std of the log duration (s) that ``default``'s duration prior
    # takes as it is, instead of one from ``durations`` (an adapted model, ``adaptation.py``).
    duration_prior: np.ndarray | None = None

    @property
    def n_basis(self) -> int:
        return self.absolute[0].n_basis

    @property
    def samples_per_frame(self) -> float:
        """Model samples per sensor frame, at least 1: a sensor slower than ``rate_hz`` is
        resampled by linear interpolation, and the samples between two of its frames are not
        new evidence (how ``default`` weighs them is the calibration's ``samples_per_frame``)."""
        if self.sensor_rate_hz is None or not slower(self.sensor_rate_hz, self.rate_hz):
            return 1.0
        return self.rate_hz / self.sensor_rate_hz

    def index(self, label: str) -> int:
        return self.classes.index(label)

    @classmethod
    def fit(
        cls,
        trajectories: Sequence[np.ndarray],
        labels: Sequence[str],
        rate_hz: float = DEFAULT_RATE_HZ,
        n_basis: int | None = DEFAULT_N_BASIS,
        metadata: dict | None = None,
        sensor_rate_hz: float | None = None,
    ) -> MovementModel:
        """Learn from whole demonstrations, each (n_i, 3) sampled at ``rate_hz``.

        ``n_basis`` None chooses the number of basis functions with ``choose_n_basis``;
        ``sensor_rate_hz`` is the rate they were recorded at (None: ``rate_hz``).
        """
        trajs, classes = _checked_demonstrations(trajectories, labels)
        if n_basis is None:
            n_basis = choose_n_basis(trajs, labels)
        elif not (isinstance(n_basis, int) and MIN_BASIS <= n_basis <= MAX_BASIS):
            raise ValueError(f"n_basis must be a whole number from {MIN_BASIS} to {MAX_BASIS}, "
                             f"got {n_basis!r}")
        absolute, relative, durations, ends = [], [], [], []
        for label in classes:
            demos = [x for x, lab in zip(trajs, labels) if lab == label]
            if len(demos) < MIN_CLASS_MOVEMENTS:
                raise ModelError(f"class {label!r}: {len(demos)} demonstration(s), need >= "
                                 f"{MIN_CLASS_MOVEMENTS}")
            absolute.append(ProMP.fit(demos, n_basis))
            relative.append(ProMP.fit([s - s[0] for d in demos
                                       for s in onset_shifted(d, rate_hz)], n_basis))
            durations.append(np.array([(len(d) - 1) / rate_hz for d in demos]))
            ends.append(np.mean([d[-1] for d in demos], axis=0))
        template_len = round(float(np.median([len(x) for x in trajs])))
        paths = PathIndex.fit(trajs, [classes.index(lab) for lab in labels], len(classes),
                              rate_hz)
        return cls(
            classes=classes,
            rate_hz=float(rate_hz),
            absolute=tuple(absolute),
            relative=tuple(relative),
            durations=tuple(durations),
            end_points=np.array(ends),
            template_len=template_len,
            metadata=dict(metadata or {}),
            paths=paths,
            sensor_rate_hz=None if sensor_rate_hz is None else float(sensor_rate_hz),
        )

    @classmethod
    def from_movements(
        cls,
        movements: Sequence[Movement],
        rate_hz: float = DEFAULT_RATE_HZ,
        n_basis: int | None = DEFAULT_N_BASIS,
        metadata: dict | None = None,
    ) -> MovementModel:
        """Learn from loaded dataset movements, resampled to ``rate_hz``; a movement too short
        for that rate is an error naming its file. Their own rate is kept (``sensor_rate``)."""
        trajs = [resample(m.t, m.xyz, rate_hz) for m in movements]
        for m, x in zip(movements, trajs):
            if len(x) < MIN_SAMPLES:
                raise ModelError(
                    f"{m.source or m.label}: {float(m.t[-1] - m.t[0]):.3g} s long, "
                    f"{len(x)} sample(s) at {rate_hz:g} Hz; a movement needs at least "
                    f"{MIN_SAMPLES}")
        return cls.fit(trajs, [m.label for m in movements], rate_hz, n_basis, metadata,
                       sensor_rate(movements))

    # ----- file -----
    def to_bytes(self) -> bytes:
        arrays = {
            "format": np.array(FORMAT),
            "version": np.array(VERSION),
            "classes": np.array(self.classes, dtype=str),
            "rate_hz": np.array(self.rate_hz),
            "template_len": np.array(self.template_len),
            "end_points": self.end_points,
            "durations": np.concatenate(self.durations),
            "duration_counts": np.array([len(d) for d in self.durations]),
            "metadata": np.array(json.dumps(self.metadata, sort_keys=True)),
            "calibration": np.array(json.dumps(self.calibration, sort_keys=True)),
        }
        if self.paths is not None:
            arrays |= self.paths.to_arrays()
        if self.sensor_rate_hz is not None:
            arrays["sensor_rate_hz"] = np.array(self.sensor_rate_hz)
        if self.duration_prior is not None:
            arrays["duration_prior"] = np.asarray(self.duration_prior, dtype=float)
        for name, promps in (("absolute", self.absolute), ("relative", self.relative)):
            arrays[f"{name}_mu_w"] = np.stack([p.mu_w for p in promps])
            arrays[f"{name}_cov_w"] = np.stack([p.cov_w for p in promps])
            arrays[f"{name}_noise_var"] = np.stack([p.noise_var for p in promps])
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        return buffer.getvalue()

    def save(self, path: str | Path, force: bool = False) -> None:
        """Write the model atomically; an existing file is replaced only with ``force``."""
        path = Path(path)
        check_model_output(path, force)
        atomic_write_bytes(path, self.to_bytes())

    @classmethod
    def load(cls, path: str | Path) -> MovementModel:
        """Load and validate a model file. Raises ModelError naming the file and the problem."""
        path = Path(path)
        try:
            with path.open("rb") as head:
                magic = head.read(4)
            if magic != b"PK\x03\x04":  # an npz is a zip archive
                kind = ("a bare numpy array" if magic == b"\x93NUM" else "empty" if not magic
                        else f"it starts with {magic!r}")
                raise ModelError(f"{path}: not a readable model file (not an npz archive: {kind})")
            loaded = np.load(path, allow_pickle=False)
            with loaded as npz:
                data = {key: npz[key] for key in npz.files}
        except FileNotFoundError:
            raise ModelError(f"{path}: no such model file") from None
        except ModelError:
            raise
        except IsADirectoryError:
            raise ModelError(f"{path}: a directory, not a model file") from None
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as exc:
            raise ModelError(
                f"{path}: not a readable model file (corrupt or truncated): {exc}"
            ) from None
        return _from_arrays(data, path)


def _from_arrays(data: dict, path: Path) -> MovementModel:
    """The model held by a model file's arrays (``data``, read from ``path``), every field
    checked."""
    f = _Fields(data, path)
    if str(f.need("format")) != FORMAT:
        raise ModelError(f"{path}: not a promp_predictor model (format {data['format']!s})")
    version = f.number("version", int, 1)
    if version not in READABLE_VERSIONS:
        raise ModelError(f"{path}: model version {version}, this code reads versions "
                         f"{', '.join(map(str, READABLE_VERSIONS))}")
    n = len(classes := f.classes())
    counts = f.need("duration_counts").astype(int)
    values = f.need("durations")
    if len(counts) != n or counts.sum() != len(values):
        raise ModelError(f"{path}: field 'durations' does not match {n} classes")
    if not np.all(np.isfinite(values) & (values > 0)):
        raise ModelError(f"{path}: field 'durations' holds values that are not positive")
    end_points = f.need("end_points")
    if end_points.shape != (n, N_DOF):
        raise ModelError(f"{path}: field 'end_points' has shape {end_points.shape}")
    if not np.all(np.isfinite(end_points)):
        raise ModelError(f"{path}: field 'end_points' holds non-finite values")
    try:
        metadata = json.loads(str(f.need("metadata")))
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: field 'metadata' is not JSON: {exc}") from None
    rate_hz = f.rate("rate_hz")
    # No sensor rate (older files): as if recorded at rate_hz; no upper bound (faster = grid)
    sensor = f.rate("sensor_rate_hz", math.inf) if "sensor_rate_hz" in data else None
    paths = None
    if version >= 3:
        fields = {k: f.need(k) for k in ("path_positions", "path_log_speeds", "path_reach",
                                         "path_labels", "path_step_m")}
        try:
            paths = PathIndex.from_arrays(fields, n)
        except ValueError as exc:
            raise ModelError(f"{path}: {exc}") from None
    model = MovementModel(
        classes=classes,
        rate_hz=rate_hz,
        absolute=f.promps("absolute", n),
        relative=f.promps("relative", n),
        durations=tuple(np.split(values, np.cumsum(counts)[:-1])),
        end_points=end_points,
        template_len=f.number("template_len", int, 1),
        metadata=metadata,
        calibration=_calibration(data, path) if version >= 2 else {},
        paths=paths,
        sensor_rate_hz=sensor,
        duration_prior=_duration_prior(data, path, n),
    )
    if not MIN_BASIS <= model.n_basis <= MAX_BASIS:
        raise ModelError(f"{path}: {model.n_basis} basis functions; a model has {MIN_BASIS} to "
                         f"{MAX_BASIS}")
    frames = model.calibration.get("samples_per_frame", 1.0)
    if frames != 1.0 and not math.isclose(frames, model.samples_per_frame, rel_tol=1e-6):
        raise ModelError(f"{path}: field 'calibration': samples_per_frame {frames:g} does not "
                         f"match the recordings' {model.samples_per_frame:g} (sensor_rate_hz "
                         f"{sensor}, rate_hz {rate_hz:g}); retrain the model")
    return model


class _Fields:
    """The arrays of a model file (``data``, read from ``path``), checked as they are taken:
    every error names the file and the field."""

    def __init__(self, data: dict, path: Path) -> None:
        self.data, self.path = data, path

    def need(self, key: str) -> np.ndarray:
        if key not in self.data:
            raise ModelError(f"{self.path}: field {key!r} missing")
        return self.data[key]

    def number(self, key: str, kind: type, low: float) -> float | int:
        """A scalar field of ``kind`` (int or float), finite and >= ``low``."""
        value = self.need(key)
        try:
            out = kind(value.item()) if value.shape == () else None
        except (TypeError, ValueError, OverflowError):
            out = None
        if out is None or not math.isfinite(out) or out < low or (
                kind is int and out != value.item()):
            what = "an integer" if kind is int else "a number"
            raise ModelError(f"{self.path}: field {key!r} must be {what} >= {low:g}, "
                             f"got {value!r}")
        return out

    def rate(self, key: str, high: float = MAX_RATE_HZ) -> float:
        """A scalar float field, a rate in Hz: finite, > 0 and at most ``high``."""
        value = self.number(key, float, 0.0)
        if not 0.0 < value <= high:
            bound = f"in (0, {high:g}] Hz" if math.isfinite(high) else "> 0 Hz"
            raise ModelError(f"{self.path}: field {key!r} must be a rate {bound}, "
                             f"got {value!r}")
        return value

    def classes(self) -> tuple[str, ...]:
        names = self.need("classes")
        classes = tuple(str(c) for c in names) if names.ndim == 1 else ()
        if len(classes) < 2 or len(set(classes)) != len(classes) or not all(classes):
            raise ModelError(f"{self.path}: field 'classes' must name 2 or more distinct "
                             f"classes, got {names!r}")
        if NONE_LABEL in classes:
            raise ModelError(f"{self.path}: field 'classes' holds {NONE_LABEL!r}, the label of "
                             "no decision")
        return classes

    def promps(self, name: str, n: int) -> tuple[ProMP, ...]:
        """The ``n`` ProMPs of frame ``name``: shapes consistent, values finite, covariances
        positive definite, noise variances >= 0."""
        mu, cov, noise = (self.need(f"{name}_{k}") for k in ("mu_w", "cov_w", "noise_var"))
        d = mu.shape[-1] if mu.ndim == 2 else -1
        if mu.shape[0] != n or cov.shape != (n, d, d) or noise.shape != (n, N_DOF) or (
            d % N_DOF or d < N_DOF
        ):
            raise ModelError(f"{self.path}: field '{name}' has inconsistent shapes")
        if not (np.all(np.isfinite(mu)) and np.all(np.isfinite(cov))
                and np.all(np.isfinite(noise))):
            raise ModelError(f"{self.path}: field '{name}' holds non-finite values")
        if np.any(noise < 0) or not all(_positive_definite(c) for c in cov):
            raise ModelError(f"{self.path}: field '{name}': a covariance is not positive "
                             "definite or a noise variance is negative")
        return tuple(ProMP(mu[i], cov[i], noise[i]) for i in range(n))


def sensor_rate(movements: Sequence[Movement]) -> float | None:
    """The rate the movements were recorded at (Hz): the median over the movements of each
    one's median sample interval, so that a dropped frame or a jittery stamp does not move it
    (the last interval left out where there are three or more: a movement's end can come
    between two frames, as ``label`` writes it). None for movements without two distinct
    sample times."""
    steps = [d[:-1] if len(d) >= 3 else d for d in (np.diff(m.t) for m in movements)]
    return median_rate([np.median(d[d > 0]) for d in steps if np.any(d > 0)])


def check_model_output(path: str | Path, force: bool) -> None:
    """FileExistsError unless a model may be written at ``path`` (nothing there, or ``force``)."""
    if Path(path).exists() and not force:
        raise FileExistsError(f"{path}: exists; not overwriting a model without --force "
                              "(force=True)")


def _checked_demonstrations(trajectories: Sequence[np.ndarray], labels: Sequence[str]
                            ) -> tuple[list[np.ndarray], tuple[str, ...]]:
    """The demonstrations as float arrays and their sorted classes; ModelError naming the
    trajectory or label that cannot be learned from."""
    if len(trajectories) != len(labels):
        raise ModelError(f"{len(trajectories)} trajectories but {len(labels)} labels")
    try:
        for label in dict.fromkeys(labels):  # a class is a folder name; its file keeps text
            check_class_name(label, "labels")
        trajs = [checked_trajectory(x, f"trajectory {i}", MIN_SAMPLES)
                 for i, x in enumerate(trajectories)]
    except ValueError as exc:
        raise ModelError(str(exc)) from None
    classes = tuple(sorted(set(labels)))
    if len(classes) < 2:
        raise ModelError(f"need at least 2 classes to classify, got {list(classes)}")
    return trajs, classes


def median_rate(steps: Sequence[float] | np.ndarray) -> float | None:
    """One over the median of the positive sample intervals ``steps`` (s): a rate in Hz, or
    None when there is none."""
    steps = np.asarray(steps, dtype=float)
    steps = steps[steps > 0]
    return float(1.0 / np.median(steps)) if len(steps) else None


def slower(sensor_hz: float, rate_hz: float) -> bool:
    """Whether a sensor at ``sensor_hz`` is slower than a ``rate_hz`` grid (by more than
    ``SAME_RATE_TOLERANCE``: jittery stamps at the grid's rate are at it)."""
    return rate_hz > sensor_hz * (1.0 + SAME_RATE_TOLERANCE)


def _positive_definite(cov: np.ndarray) -> bool:
    """Whether ``cov`` is symmetric and positive definite (a Cholesky factor exists)."""
    if not np.allclose(cov, cov.T, rtol=1e-9, atol=0.0):
        return False
    try:
        np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        return False
    return True


def _calibration(data: dict, path: Path) -> dict:
    """The ``calibration`` field of a version-2 file: a JSON object; its temperatures finite
    positive numbers, its terms' weights and powers finite and >= 0, scales > 0 (``TERM_KEYS``),
    its goal gate one of ``posterior.GATES``."""
    if "calibration" not in data:
        raise ModelError(f"{path}: field 'calibration' missing")
    try:
        calibration = json.loads(str(data["calibration"]))
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: field 'calibration' is not JSON: {exc}") from None
    if not isinstance(calibration, dict):
        raise ModelError(f"{path}: field 'calibration' is not a JSON object")
    for key in ("temperature", "temperature_end"):
        tau = calibration.get(key)
        if tau is not None and not (_is_number(tau) and tau > 0):
            raise ModelError(f"{path}: field 'calibration': {key} {tau!r} is not a positive "
                             "number")
    frames = calibration.get("samples_per_frame", 1.0)
    if not (_is_number(frames) and frames >= 1.0):
        raise ModelError(f"{path}: field 'calibration': samples_per_frame {frames!r} is not a "
                         "number >= 1")
    if "temperature_end" in calibration and "temperature" not in calibration:
        raise ModelError(f"{path}: field 'calibration': temperature missing (there is a "
                         "temperature_end)")
    for prefix, keys in TERM_KEYS.items():
        present = [k for k in keys if f"{prefix}_{k}" in calibration]
        if present and len(present) < len(keys):
            missing = ", ".join(f"{prefix}_{k}" for k in keys if k not in present)
            raise ModelError(f"{path}: field 'calibration': {missing} missing")
        for k in present:
            value = calibration[f"{prefix}_{k}"]
            scale = k == "scale_m"
            if not (_is_number(value) and (value > 0 if scale else value >= 0)):
                kind = "positive" if scale else "non-negative"
                raise ModelError(f"{path}: field 'calibration': {prefix}_{k} {value!r} is not a "
                                 f"{kind} number")
    from promp_predictor.core.methods.posterior import check_gate

    try:
        check_gate(calibration.get("goal_gate", "phase"))
    except ValueError as exc:
        raise ModelError(f"{path}: field 'calibration': {exc}") from None
    return calibration


def _duration_prior(data: dict, path: Path, n: int) -> np.ndarray | None:
    """The optional ``duration_prior`` field: (n, 2), finite, standard deviations > 0."""
    if "duration_prior" not in data:
        return None
    prior = data["duration_prior"]
    if prior.shape != (n, 2) or not np.all(np.isfinite(prior)) or np.any(prior[:, 1] <= 0):
        raise ModelError(f"{path}: field 'duration_prior' must be {n} finite (mean, std > 0) "
                         f"pairs, got shape {prior.shape}")
    return prior.astype(float)


def _is_number(value) -> bool:
    """A finite JSON number (not ``true``/``false``)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and bool(np.isfinite(value)))


# The class-posterior terms of a calibration (``methods/posterior.py``): all of a term's keys or
# none (a model calibrated before the term), each a finite number, >= 0 (scales > 0).
TERM_KEYS = {"goal": ("weight", "power", "scale_m"), "path": ("weight", "power"),
             "near": ("weight", "power", "scale_m")}
