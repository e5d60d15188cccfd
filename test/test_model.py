"""The movement model and its file (promp_predictor.core.model)."""

from __future__ import annotations

import dataclasses
import os
import re
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core import Movement, ProMP, interpolate, make_method, resample, synth
from promp_predictor.core.model import (
    FORMAT,
    READABLE_VERSIONS,
    VERSION,
    ModelError,
    MovementModel,
    median_rate,
    sensor_rate,
)

FIELDS = (
    "format", "version", "classes", "rate_hz", "template_len", "end_points", "durations",
    "duration_counts", "metadata", "calibration",
    "absolute_mu_w", "absolute_cov_w", "absolute_noise_var",
    "relative_mu_w", "relative_cov_w", "relative_noise_var",
    "path_positions", "path_log_speeds", "path_reach", "path_labels", "path_step_m",
    "sensor_rate_hz",
)


def same_values(a: object, b: object, rtol: float) -> bool:
    """``a == b``, floats (also inside dicts and lists) within ``rtol`` of each other."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_values(a[k], b[k], rtol) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same_values(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == b or abs(a - b) <= rtol * max(abs(a), abs(b))
    return a == b


def assert_same_model(a: MovementModel, b: MovementModel, rtol: float = 0.0) -> None:
    """The same model; with ``rtol`` > 0 its floats within ``rtol`` of each other, an array's
    within ``rtol`` of its largest entry (a model built on another machine: BLAS kernels differ
    in the last digits), else to the bit."""
    def same(x: np.ndarray, y: np.ndarray) -> None:  # within rtol of the array's scale
        scale = float(np.max(np.abs(y), initial=0.0))
        np.testing.assert_allclose(x, y, rtol=0.0, atol=rtol * scale)

    assert a.classes == b.classes
    assert a.rate_hz == b.rate_hz and a.template_len == b.template_len
    assert a.sensor_rate_hz == b.sensor_rate_hz
    assert a.metadata == b.metadata
    assert same_values(a.calibration, b.calibration, rtol), (a.calibration, b.calibration)
    same(a.end_points, b.end_points)
    assert len(a.durations) == len(b.durations)
    for x, y in zip(a.durations, b.durations):
        same(x, y)
    for pa, pb in zip(a.absolute + a.relative, b.absolute + b.relative, strict=True):
        same(pa.mu_w, pb.mu_w)
        same(pa.cov_w, pb.cov_w)
        same(pa.noise_var, pb.noise_var)
    for name in ("positions", "log_speeds", "reach", "labels"):
        if name == "labels":
            np.testing.assert_array_equal(a.paths.labels, b.paths.labels)
        else:
            same(getattr(a.paths, name), getattr(b.paths, name))


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as npz:
        return {key: npz[key] for key in npz.files}


def rewrite(src: Path, dst: Path, **changes) -> Path:
    """A copy of a model file with fields replaced (value) or removed (None)."""
    arrays = arrays_of(src)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = np.asarray(value)
    np.savez_compressed(dst, **arrays)
    return dst


@pytest.fixture(scope="module")
def model_file(tmp_path_factory: pytest.TempPathFactory, table_model: MovementModel) -> Path:
    path = tmp_path_factory.mktemp("model") / "model.npz"
    table_model.save(path)
    return path


def test_contents(table_train: list[Movement], table_model: MovementModel) -> None:
    m = table_model
    assert m.classes == ("BC", "Box", "LB", "LT")  # sorted
    assert m.rate_hz == 100.0 and m.index("LB") == 2
    assert all(len(p.mu_w) == 3 * m.n_basis for p in m.absolute + m.relative)
    trajs = [resample(x.t, x.xyz, 100.0) for x in table_train]
    assert m.template_len == round(float(np.median([len(x) for x in trajs])))
    for c, label in enumerate(m.classes):
        mine = [x for x, mv in zip(trajs, table_train) if mv.label == label]
        np.testing.assert_allclose(m.end_points[c], np.mean([x[-1] for x in mine], axis=0))
        np.testing.assert_allclose(sorted(m.durations[c]), sorted((len(x) - 1) / 100.0
                                                                  for x in mine))
        # The relative ProMP starts at the origin; the absolute one near its class's start.
        assert np.abs(m.relative[c].mean(0.0)).max() < 2e-3
        start = np.mean([x[0] for x in mine], axis=0)
        np.testing.assert_allclose(m.absolute[c].mean(0.0)[0], start, atol=2e-3)
    assert m.metadata == {"dataset": "table_set(1, 40)"}


def test_round_trip(model_file: Path, table_model: MovementModel) -> None:
    loaded = MovementModel.load(model_file)
    assert_same_model(loaded, table_model)
    assert isinstance(loaded.classes, tuple) and all(type(c) is str for c in loaded.classes)
    assert MovementModel.load(str(model_file)).classes == table_model.classes  # str paths too


def test_file_has_no_pickle(model_file: Path) -> None:
    arrays = arrays_of(model_file)  # allow_pickle=False
    assert set(arrays) == set(FIELDS)
    assert all(a.dtype != object for a in arrays.values())
    assert str(arrays["format"]) == FORMAT and int(arrays["version"]) == VERSION
    with zipfile.ZipFile(model_file) as z:
        assert all(info.filename.endswith(".npy") for info in z.infolist())


def test_file_mode_follows_the_umask(model_file: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(model_file.stat().st_mode) == 0o666 & ~umask


def test_save_refuses_to_overwrite(tmp_path: Path, table_model: MovementModel) -> None:
    path = tmp_path / "m.npz"
    table_model.save(path)
    before = path.read_bytes()
    other = MovementModel.fit(
        [np.zeros((5, 3)), np.ones((6, 3)), np.full((7, 3), 2.0), np.full((5, 3), 3.0)],
        ["a", "a", "b", "b"], metadata={"other": True})
    with pytest.raises(FileExistsError, match=re.escape(str(path))):
        other.save(path)
    assert path.read_bytes() == before
    assert_same_model(MovementModel.load(path), table_model)
    other.save(path, force=True)
    assert_same_model(MovementModel.load(path), other)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]  # no temporary left


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "none.npz"
    with pytest.raises(ModelError, match=re.escape(f"{path}: no such model file")):
        MovementModel.load(path)


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_file(tmp_path: Path, model_file: Path, keep: float) -> None:
    data = model_file.read_bytes()
    path = tmp_path / "truncated.npz"
    path.write_bytes(data[: int(keep * len(data))])
    with pytest.raises(ModelError, match=re.escape(str(path)) + ": not a readable model file"):
        MovementModel.load(path)


@pytest.mark.parametrize(("content", "kind"), [
    (b"", "empty"), (b"hello, not a model", "it starts with b'hell'"),
    (b"\x93NUMPY\x01\x00", "a bare numpy array")])
def test_a_file_that_is_no_archive_says_what_it_is(tmp_path: Path, content: bytes,
                                                   kind: str) -> None:
    """Not numpy's advice to load pickles unsafely: what the file is."""
    path = tmp_path / "model.npz"
    path.write_bytes(content)
    with pytest.raises(ModelError, match=re.escape(
            f"{path}: not a readable model file (not an npz archive: {kind})")):
        MovementModel.load(path)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_bytes(tmp_path: Path, seed: int) -> None:
    path = tmp_path / "random.npz"
    path.write_bytes(np.random.default_rng(seed).bytes(4096))
    with pytest.raises(ModelError, match=re.escape(str(path))):
        MovementModel.load(path)


def test_a_folder_is_not_a_model(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=re.escape(str(tmp_path))):
        MovementModel.load(tmp_path)


def test_wrong_version(tmp_path: Path, model_file: Path) -> None:
    path = rewrite(model_file, tmp_path / "v99.npz", version=99)
    with pytest.raises(ModelError, match=re.escape(
            f"{path}: model version 99, this code reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}")):
        MovementModel.load(path)


def test_version_1_files_load_without_calibration(tmp_path: Path, model_file: Path) -> None:
    """A model written before the calibration existed (version 1, no such field) still loads;
    ``default`` then uses its probabilities as they are."""
    path = rewrite(model_file, tmp_path / "v1.npz", version=1, calibration=None)
    assert MovementModel.load(path).calibration == {}


def test_version_2_files_load_without_path_records(tmp_path: Path, model_file: Path) -> None:
    """A model written before the path records (version 2) loads without them; ``default``
    then has no path term (its path distances are zeros)."""
    fields = {k: None for k in FIELDS if k.startswith("path_")}
    path = rewrite(model_file, tmp_path / "v2.npz", version=2, **fields)
    model = MovementModel.load(path)
    assert model.paths is None
    stream = make_method("default", model).new_stream()
    stream.extend(np.cumsum(np.full((30, 3), 0.003), axis=0))
    assert np.all(stream.readout()[4] == 0.0)
    assert stream.predict().label in model.classes


@pytest.mark.parametrize(("field", "value", "message"), [
    ("path_positions", None, "field 'path_positions' missing"),
    ("path_labels", [99], "field 'path_labels' or 'path_reach' is out of range"),
    ("path_step_m", 0.005, "field 'path_step_m' is 0.005"),
    ("path_reach", [1, 2], "field 'path_log_speeds' or 'path_reach' does not match"),
])
def test_bad_path_records_are_named(tmp_path: Path, model_file: Path, field: str, value,
                                    message: str) -> None:
    if field == "path_labels":
        value = np.full(len(arrays_of(model_file)["path_labels"]), 99)
    path = rewrite(model_file, tmp_path / "bad_paths.npz", **{field: value})
    with pytest.raises(ModelError, match=re.escape(f"{path}: {message}")):
        MovementModel.load(path)


def test_calibration_round_trip_and_bad_values(tmp_path: Path,
                                               table_model: MovementModel) -> None:
    calibrated = dataclasses.replace(table_model, calibration={"temperature": 0.4,
                                                               "scheme": "3-fold"})
    path = tmp_path / "calibrated.npz"
    calibrated.save(path)
    assert MovementModel.load(path).calibration == {"temperature": 0.4, "scheme": "3-fold"}
    # What train writes for one person (start and end temperatures, a rest gate, a near term)
    # and hand-written integers, a term that is off, all load as they were.
    good = {"temperature": 1, "temperature_end": 3.5, "goal_weight": 30, "goal_power": 4,
            "goal_scale_m": 0.03, "goal_gate": "rest", "path_weight": 0, "path_power": 1,
            "near_weight": 0, "near_power": 2, "near_scale_m": 0.05, "samples_per_frame": 5.0,
            "scheme": "3-fold"}
    slow = dataclasses.replace(table_model, calibration=good,
                               sensor_rate_hz=table_model.rate_hz / 5)
    slow.save(tmp_path / "good.npz")
    assert MovementModel.load(tmp_path / "good.npz").calibration == good
    # ... but not a weight that its recordings' rate does not give (a hand-edited file).
    dataclasses.replace(slow, sensor_rate_hz=None).save(tmp_path / "edited.npz")
    with pytest.raises(ModelError, match=re.escape(
            f"{tmp_path / 'edited.npz'}: field 'calibration': samples_per_frame 5 does not "
            "match the recordings' 1 (sensor_rate_hz None, rate_hz 100); retrain the model")):
        MovementModel.load(tmp_path / "edited.npz")
    for bad, field in (('{"temperature": 1, "near_weight": 3, "near_power": 2}',
                        "near_scale_m missing"),
                       ('{"temperature_end": 2}', "temperature missing"),
                       ('{"temperature": 1, "path_weight": true, "path_power": 1}',
                        "path_weight True is not a non-negative number"),
                       ('{"temperature": 1, "samples_per_frame": 0.5}',
                        "samples_per_frame 0.5 is not a number >= 1")):
        broken = rewrite(path, tmp_path / "bad.npz", calibration=bad)
        with pytest.raises(ModelError, match=re.escape(f"{broken}: field 'calibration': {field}")):
            MovementModel.load(broken)
    for bad in ("{not json", "[1, 2]", '{"temperature": -1}', '{"temperature": "hot"}',
                '{"temperature": 1, "goal_gate": "sideways"}',
                '{"temperature": 1, "temperature_end": 0}',
                '{"temperature": 1, "near_weight": 3, "near_power": 2}',
                '{"temperature": 1, "near_weight": -1, "near_power": 2, "near_scale_m": 0.03}',
                '{"temperature": 1, "near_weight": 1, "near_power": 2, "near_scale_m": 0}',
                '{"temperature": 1, "goal_weight": "x", "goal_power": 2, "goal_scale_m": 0.03}',
                '{"temperature": 1, "path_weight": NaN, "path_power": 1}'):
        broken = rewrite(path, tmp_path / "bad.npz", calibration=bad)
        with pytest.raises(ModelError, match=re.escape(f"{broken}: field 'calibration'")):
            MovementModel.load(broken)


def test_a_one_person_model_of_the_old_gate_asks_to_be_retrained(
        tmp_path: Path, table_model: MovementModel) -> None:
    """A one-person model calibrated for the earlier 'progress' gate (whose weight and power
    meant another formula) is refused with the file's name, not read with another meaning."""
    old = dataclasses.replace(table_model, calibration={
        "temperature": 1.0, "goal_weight": 10.0, "goal_power": 16.0, "goal_scale_m": 0.03,
        "goal_gate": "progress", "scheme": "3-fold"})
    path = tmp_path / "old.npz"
    old.save(path)
    with pytest.raises(ModelError, match=re.escape(f"{path}: field 'calibration': goal gate "
                                                   "'progress'") + ".*retrain"):
        MovementModel.load(path)


def test_wrong_format(tmp_path: Path, model_file: Path) -> None:
    path = rewrite(model_file, tmp_path / "other.npz", format="someone.else")
    with pytest.raises(ModelError, match=re.escape(f"{path}: not a promp_predictor model")):
        MovementModel.load(path)
    # Another program's npz without our fields.
    other = tmp_path / "plain.npz"
    np.savez(other, a=np.arange(3))
    with pytest.raises(ModelError, match=re.escape(f"{other}: field 'format' missing")):
        MovementModel.load(other)


OPTIONAL_FIELDS = ("sensor_rate_hz",)  # older files lack it (test below)


@pytest.mark.parametrize("field", [f for f in FIELDS if f not in OPTIONAL_FIELDS])
def test_missing_field(tmp_path: Path, model_file: Path, field: str) -> None:
    path = rewrite(model_file, tmp_path / "missing.npz", **{field: None})
    with pytest.raises(ModelError, match=re.escape(f"{path}: field {field!r} missing")):
        MovementModel.load(path)


def test_inconsistent_fields(tmp_path: Path, model_file: Path) -> None:
    arrays = arrays_of(model_file)
    cases = {
        "durations": {"duration_counts": arrays["duration_counts"][:-1]},
        "absolute": {"absolute_cov_w": arrays["absolute_cov_w"][:, :-1]},
        "relative": {"relative_noise_var": arrays["relative_noise_var"][:, :2]},
        "end_points": {"end_points": arrays["end_points"][:2]},
        "metadata": {"metadata": "{not json"},
    }
    for field, change in cases.items():
        path = rewrite(model_file, tmp_path / f"bad_{field}.npz", **change)
        with pytest.raises(ModelError, match=re.escape(f"{path}: field '{field}'")):
            MovementModel.load(path)
    mu = arrays["absolute_mu_w"].copy()
    mu[1, 3] = np.nan
    path = rewrite(model_file, tmp_path / "nan.npz", absolute_mu_w=mu)
    with pytest.raises(ModelError, match=re.escape(f"{path}: field 'absolute' holds non-finite")):
        MovementModel.load(path)


@pytest.mark.parametrize(("field", "value", "words"), [
    ("end_points", "nan", "'end_points' holds non-finite"),
    ("classes", np.array("abc"), "'classes' must name 2 or more distinct"),
    ("classes", np.array(["Box", "Box", "LB", "LT"]), "'classes' must name 2 or more distinct"),
    ("version", np.array("abc"), "'version' must be an integer >= 1"),
    ("rate_hz", np.array(0.0), "'rate_hz' must be a rate in (0, 10000] Hz"),
    ("rate_hz", np.array(1e12), "'rate_hz' must be a rate in (0, 10000] Hz, got 1000000000000.0"),
    ("rate_hz", np.array(np.nan), "'rate_hz' must be a number"),
    ("sensor_rate_hz", np.array(0.0), "'sensor_rate_hz' must be a rate > 0 Hz"),
    ("sensor_rate_hz", np.array(np.inf), "'sensor_rate_hz' must be a number"),
    ("template_len", np.array(-1), "'template_len' must be an integer >= 1"),
    ("durations", "negative", "'durations' holds values that are not positive"),
    ("relative_cov_w", "negative", "'relative': a covariance is not positive definite"),
    ("absolute_noise_var", "negative", "'absolute': a covariance is not positive definite or a "
                                       "noise variance is negative"),
])
def test_values_that_would_break_predictions_are_named(tmp_path: Path, model_file: Path,
                                                        field: str, value, words: str) -> None:
    arrays = arrays_of(model_file)
    if isinstance(value, str):
        value = arrays[field] * (np.nan if value == "nan" else -1.0)
    path = rewrite(model_file, tmp_path / "bad.npz", **{field: value})
    with pytest.raises(ModelError, match=re.escape(f"{path}: field {words}")):
        MovementModel.load(path)


def test_a_npy_file_is_not_a_model(tmp_path: Path) -> None:
    path = tmp_path / "array.npy"
    np.save(path, np.zeros(3))
    with pytest.raises(ModelError, match=re.escape(str(path))):
        MovementModel.load(path)


def test_corrupt_member_data(tmp_path: Path, model_file: Path) -> None:
    data = bytearray(model_file.read_bytes())
    with zipfile.ZipFile(model_file) as z:
        info = z.getinfo("end_points.npy")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    # Flip bytes inside the compressed data of end_points; the zip directory stays intact.
    for k in range(start + 8, start + 24):
        data[k] ^= 0xFF
    path = tmp_path / "corrupt.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(ModelError, match=re.escape(str(path))):
        MovementModel.load(path)


def test_fit_errors() -> None:
    x = [np.zeros((5, 3)), np.ones((6, 3)), np.zeros((5, 3)), np.ones((4, 3))]
    with pytest.raises(ModelError, match="4 trajectories but 3 labels"):
        MovementModel.fit(x, ["a", "a", "b"])
    with pytest.raises(ModelError, match="at least 2 classes"):
        MovementModel.fit(x, ["a"] * 4)
    with pytest.raises(ModelError, match="class 'b': 1 demonstration"):
        MovementModel.fit(x, ["a", "a", "a", "b"])
    with pytest.raises(ModelError, match=re.escape(
            "trajectory 1: expected an (n >= 3, 3) array of positions, got shape (6, 2)")):
        MovementModel.fit([x[0], np.ones((6, 2)), *x[2:]], ["a", "a", "b", "b"])
    with pytest.raises(ModelError, match=re.escape(
            "trajectory 3: expected an (n >= 3, 3) array of positions, got shape (2, 3)")):
        MovementModel.fit([*x[:3], np.ones((2, 3))], ["a", "a", "b", "b"])


def test_a_movement_too_short_for_the_rate_names_its_file() -> None:
    movements = synth.table_set(9, {"Box": 3, "LT": 3})
    short = dataclasses.replace(movements[1], t=np.array([0.0, 0.002, 0.004]),
                                xyz=movements[1].xyz[:3], source="data/Box/anna_1.csv")
    with pytest.raises(ModelError, match=re.escape("data/Box/anna_1.csv: 0.004 s long, 1 "
                                                   "sample(s) at 100 Hz")):
        MovementModel.from_movements([movements[0], short, *movements[2:]])


def test_from_movements_resamples() -> None:
    movements = synth.table_set(9, {"Box": 3, "LT": 3})
    # The same movements recorded at 200 Hz give the same model at 100 Hz (up to interpolation).
    fast = [Movement(m.label, m.person, np.arange(2 * len(m) - 1) / 200.0,
                     interpolate(np.arange(2 * len(m) - 1) / 200.0, m.t, m.xyz))
            for m in movements]
    a, b = MovementModel.from_movements(movements), MovementModel.from_movements(fast)
    assert a.template_len == b.template_len
    np.testing.assert_allclose(a.absolute[0].mu_w, b.absolute[0].mu_w, atol=1e-9)
    for x, y in zip(a.durations, b.durations):
        np.testing.assert_allclose(x, y, atol=1e-9)


def at_rate(movements: list[Movement], hz: float, drop: int | None = None) -> list[Movement]:
    """The movements as a sensor at ``hz`` gives them (optionally one frame of each dropped)."""
    out = []
    for m in movements:
        t = np.arange(0.0, m.t[-1] + 1e-9, 1.0 / hz)
        if drop is not None:
            t = np.delete(t, drop)
        out.append(dataclasses.replace(m, t=t, xyz=interpolate(t, m.t, m.xyz)))
    return out


def test_the_sensor_rate_is_kept_and_a_slow_sensor_counts_each_frame_once(
        tmp_path: Path) -> None:
    """Movements recorded at 20 Hz and learned at 100 Hz: 4 of every 5 model samples are
    interpolated, so the model keeps the sensor's rate (a dropped frame does not move it), and
    where its calibration says so ``default`` weighs each 100 Hz sample as a fifth of a frame:
    less evidence, so less sure, with the same answer. A sensor at or above the model's rate
    changes nothing."""
    movements = synth.table_set(9, {"Box": 4, "LT": 4})
    slow = MovementModel.from_movements(at_rate(movements, 20.0, drop=3))
    assert slow.sensor_rate_hz == pytest.approx(20.0)
    assert slow.samples_per_frame == pytest.approx(5.0)
    path = tmp_path / "slow.npz"
    slow.save(path)
    assert MovementModel.load(path).sensor_rate_hz == slow.sensor_rate_hz
    assert MovementModel.from_movements(at_rate(movements, 250.0)).samples_per_frame == 1.0
    assert MovementModel.from_movements(movements).samples_per_frame == 1.0  # 100 Hz
    assert dataclasses.replace(slow, sensor_rate_hz=None).samples_per_frame == 1.0
    # How default weighs the samples is the calibration's (calibration.calibrate: one person).
    weighed = dataclasses.replace(slow, calibration={"samples_per_frame": 5.0})
    x = resample(movements[5].t, movements[5].xyz, 100.0)[:40]
    told, untold = (make_method("default", m, calibrated=False).predict_one(x)
                    for m in (weighed, slow))
    assert told.label == untold.label == movements[5].label
    assert 0.5 < told.proba.max() < untold.proba.max()


def test_files_without_the_sensor_rate_load_as_recorded_at_the_model_rate(
        tmp_path: Path, model_file: Path) -> None:
    path = rewrite(model_file, tmp_path / "no_sensor.npz", sensor_rate_hz=None)
    model = MovementModel.load(path)
    assert model.sensor_rate_hz is None and model.samples_per_frame == 1.0


def test_the_sensor_rate_ignores_repeated_stamps_and_needs_two_times() -> None:
    t = np.array([0.0, 0.05, 0.05, 0.05, 0.10, 0.15, 0.20])  # repeated stamps (in memory)
    moving = Movement("a", "p", t, np.zeros((7, 3)))
    assert sensor_rate([moving, moving]) == pytest.approx(20.0)
    # The last interval is left out: a movement's end can come between two frames.
    cut = Movement("a", "p", np.array([0.0, 0.05, 0.10, 0.11]), np.zeros((4, 3)))
    assert sensor_rate([cut]) == pytest.approx(20.0)
    still = Movement("a", "p", np.zeros(3), np.zeros((3, 3)))
    assert sensor_rate([still]) is None
    assert median_rate([]) is None and median_rate([0.0, -1.0]) is None


def test_a_file_of_one_basis_function_is_refused(tmp_path: Path,
                                                 table_model: MovementModel) -> None:
    """One Gaussian has no width (basis() divides by n_basis - 1): a file that says so is
    refused at load, as fit refuses it, not a ZeroDivisionError at the first prediction."""
    one = ProMP(np.zeros(3), np.eye(3), np.full(3, 1e-6))
    n = len(table_model.classes)
    odd = dataclasses.replace(table_model, absolute=(one,) * n, relative=(one,) * n)
    path = tmp_path / "one.npz"
    odd.save(path)
    with pytest.raises(ModelError, match=re.escape(f"{path}: 1 basis functions; a model has 2 "
                                                   "to 64")):
        MovementModel.load(path)
    with pytest.raises(ValueError, match="n_basis must be a whole number from 2 to 64"):
        MovementModel.fit([np.zeros((10, 3))] * 4, ["a", "a", "b", "b"], n_basis=1)
