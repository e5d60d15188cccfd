"""The library's estimator conventions (scikit-learn's, without needing it) and its refusal of
positions it cannot use: each a defect a library user met (a NaN crashed the interpreter in
``paper``, one outlier allocated gigabytes in ``default``, ``clone`` and ``set_params`` failed)."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

from promp_predictor.core import (
    DefaultMethod,
    EuclideanMethod,
    ModelError,
    MovementModel,
    PaperMethod,
    demo_model_path,
    table_set,
)
from promp_predictor.core.methods.base import NotFittedError
from promp_predictor.core.paths import MAX_ROWS

METHODS = (DefaultMethod, PaperMethod, EuclideanMethod)


@pytest.fixture(scope="module")
def data() -> tuple[list[np.ndarray], list[str], list[str]]:
    movements = table_set(0, dict.fromkeys(("Box", "BC", "LT", "LB"), 4))
    return ([m.xyz for m in movements], [m.label for m in movements],
            [m.person for m in movements])


@pytest.fixture(scope="module")
def fitted(table_model: MovementModel) -> dict[type, object]:
    return {kind: kind().use_model(table_model) for kind in METHODS}


@pytest.mark.parametrize("kind", METHODS)
def test_params_survive_scikit_learns_clone(kind: type) -> None:
    """sklearn.base.clone: get_params, deep-copied, given back to the constructor, must come
    out as the very same objects; set_params checks as the constructor does."""
    method = kind()
    params = method.get_params(deep=False)
    again = kind(**copy.deepcopy(params)).get_params()
    assert all(again[k] is v or (again[k] == v and type(v) in (int, bool)) for k, v in
               copy.deepcopy(params).items()), (params, again)
    assert method.set_params(threshold=0.5) is method and method.threshold == 0.5
    with pytest.raises(ValueError, match="must be"):
        method.set_params(threshold=2.0)
    assert method.threshold == 0.5
    with pytest.raises(ValueError, match="no parameter"):
        method.set_params(thresold=0.5)


def test_numpy_scalars_are_numbers() -> None:
    assert DefaultMethod(threshold=np.float32(0.5)).threshold == 0.5
    assert PaperMethod(threshold=np.int64(1)).threshold == 1.0


def test_default_pair_parameters_keep_their_identity() -> None:
    given = (0.5, 2.0)
    assert DefaultMethod(duration_range=given).duration_range is given
    assert DefaultMethod(duration_range=[0.5, 2]).duration_range == (0.5, 2.0)


@pytest.mark.parametrize("kind", METHODS)
def test_not_fitted_is_said(kind: type) -> None:
    for call in (lambda m: m.predict([np.zeros((5, 3))]), lambda m: m.classes_,
                 lambda m: m.new_stream()):
        with pytest.raises(NotFittedError, match="not fitted: call fit"):
            call(kind())


@pytest.mark.parametrize("kind", METHODS)
@pytest.mark.parametrize(("bad", "words"), [
    (np.nan, "sample 10 is not finite"), (np.inf, "sample 10 is not finite"),
    (1e200, "sample 10 is no position in metres"), (1e4, "positions must be in metres")])
def test_unusable_positions_are_refused(fitted: dict, holdout_trajs: list[np.ndarray],
                                        kind: type, bad: float, words: str) -> None:
    """(``paper``: a segmentation fault in fastdtw; ``default``: NaN probabilities or an
    allocation growing with the outlier's distance.)"""
    x = holdout_trajs[0][:40].copy()
    x[10, 0] = bad if not np.isfinite(bad) else x[10, 0] + bad
    with pytest.raises(ValueError, match=words):
        fitted[kind].predict_proba([x])


@pytest.mark.parametrize("kind", METHODS)
def test_a_stream_refuses_a_nan_and_goes_on(fitted: dict, holdout_trajs: list[np.ndarray],
                                            kind: type) -> None:
    x = holdout_trajs[0]
    stream = fitted[kind].new_stream()
    stream.extend(x[:30])
    with pytest.raises(ValueError, match="sample 1 is not finite"):
        stream.extend(np.array([x[30], [np.nan, 0.0, 0.0]]))
    assert len(stream) == 30  # nothing of the bad chunk taken
    stream.extend(x[30:60])
    proba = stream.predict().proba
    assert np.all(np.isfinite(proba)) and proba.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="expected positions"):
        stream.extend(np.arange(6.0))  # not silently two samples


def test_a_far_outlier_in_a_stream_costs_bounded_memory(fitted: dict,
                                                        holdout_trajs: list[np.ndarray]) -> None:
    stream = fitted[DefaultMethod].new_stream()
    stream.extend(holdout_trajs[0][:30])
    stream.extend(holdout_trajs[0][30] + np.array([1e5, 0.0, 0.0]))  # one sample
    assert stream.path.size <= MAX_ROWS + 1
    stream.extend(holdout_trajs[0][31:40])
    assert stream.path.size <= MAX_ROWS + 1


@pytest.mark.parametrize("kind", METHODS)
def test_batches_and_scores(fitted: dict, holdout_trajs: list[np.ndarray], kind: type) -> None:
    method = fitted[kind]
    n_classes = len(method.classes_)
    assert method.predict_proba([]).shape == (0, n_classes)
    assert method.predict([]) == []
    with pytest.raises(ValueError, match="one trajectory where a sequence"):
        method.predict(holdout_trajs[0])
    labels = method.predict(holdout_trajs[:4])
    truth = [labels[0], "nothing", labels[2], "nothing"]
    assert method.score(holdout_trajs[:4], truth) == pytest.approx(
        np.mean([a == b for a, b in zip(labels, truth)]))


def test_refitting_ends_open_streams(data: tuple, holdout_trajs: list[np.ndarray]) -> None:
    X, y, _ = data
    method = EuclideanMethod().fit(X, y)
    stream = method.new_stream()
    stream.extend(holdout_trajs[0][:20])
    method.fit(X[: len(X) // 2], y[: len(y) // 2])
    with pytest.raises(ValueError, match="start a new stream"):
        stream.predict()


@pytest.mark.parametrize("kind", METHODS)
def test_fit_checks_labels_groups_and_units(data: tuple, kind: type) -> None:
    X, y, groups = data
    with pytest.raises(ModelError, match="1 cannot be a class name"):
        kind().fit(X, [1] * len(X))  # saved as '1': predictions would no longer match y
    with pytest.raises(ValueError, match="groups: 13 given for 16 labels"):
        kind().fit(X, y, groups=groups[:-3])
    with pytest.raises(ModelError, match=r"trajectory 0: sample \d+ lies .* in metres"):
        kind().fit([x * 1000.0 for x in X], y)  # millimetres
    assert kind().fit(X, y, groups=groups).classes_.tolist() == sorted(set(y))


def test_default_says_when_it_cannot_calibrate() -> None:
    movements = table_set(0, dict.fromkeys(("Box", "BC", "LT", "LB"), 2))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        method = DefaultMethod().fit([m.xyz for m in movements], [m.label for m in movements])
    assert not method.model_.calibration
    assert any("not calibrated" in str(w.message) for w in caught)


def test_other_evidence_parameters_than_calibrated_for_are_said(data: tuple,
                                                               tmp_path) -> None:
    X, y, groups = data
    trained = DefaultMethod(temperature=5.0, threshold=0.3).fit(X, y, groups=groups)
    assert trained.model_.calibration["method_params"]["temperature"] == 5.0
    trained.model_.save(tmp_path / "m.npz")
    model = MovementModel.load(tmp_path / "m.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        DefaultMethod(temperature=5.0, threshold=0.9, path_points=7).use_model(model)
    with pytest.warns(UserWarning, match=r"learned for temperature 5\.0 \(now 10\.0\)"):
        DefaultMethod().use_model(model)
    with pytest.warns(UserWarning, match="learned for n_durations 24 \\(now 12\\)"):
        trained.set_params(n_durations=12)


@pytest.fixture(scope="module")
def demo_model() -> MovementModel:
    """A calibrated model (with the parameters its calibration was learned for)."""
    return MovementModel.load(demo_model_path())


def test_a_stream_begun_before_set_params_refuses(demo_model: MovementModel,
                                                  holdout_trajs: list[np.ndarray]) -> None:
    method = DefaultMethod().use_model(demo_model)
    kept, stale = method.new_stream(), method.new_stream()
    kept.extend(holdout_trajs[0][:40])
    stale.extend(holdout_trajs[0][:40])
    method.set_params(threshold=0.3)  # decided at predict: the streams stay good
    assert kept.predict().label is not None
    with pytest.warns(UserWarning, match="n_durations"):
        method.set_params(n_durations=10)  # the filters differ: mixing them broadcast-failed
    with pytest.raises(ValueError, match="start a new stream"):
        stale.predict()
    with pytest.raises(ValueError, match="start a new stream"):
        stale.extend(holdout_trajs[0][40:50])  # (the fallback filters read past an array)


def test_a_failed_set_params_changes_nothing(demo_model: MovementModel) -> None:
    """(The warning raised as an error, as under -W error, left n_durations and the gain table
    of different sizes: every prediction failed.)"""
    method = DefaultMethod().use_model(demo_model)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UserWarning, match="n_durations"):
            method.set_params(n_durations=10)
        with pytest.raises(UserWarning, match="temperature"):
            DefaultMethod(temperature=3.0).use_model(method.model_)
    assert method.n_durations == 24 and len(method.durations_) == 24
    assert method.gain_table_.n_durations == 24
    assert np.isfinite(method.predict_proba([np.zeros((20, 3))])).all()


@pytest.mark.parametrize("kind", METHODS)
def test_online_streams_do_not_bound_the_reach(fitted: dict, kind: type) -> None:
    """The segmenter decides what a movement is online: a rigid body that travels 12 m in
    one (1 m/s for 12 s) still gets predictions, as before the library's reach check."""
    stream = fitted[kind].new_stream()
    for i in range(0, 1200, 50):
        stream.extend(np.outer(np.arange(i, i + 50), [0.01, 0.0, 0.0]))
    assert np.isfinite(stream.predict().proba).all()
    with pytest.raises(ValueError, match="sample 0 is no position in metres"):
        stream.extend(np.array([1e200, 0.0, 0.0]))  # its square overflowed in the path record


@pytest.mark.parametrize("kind", METHODS)
def test_a_world_frame_far_from_its_origin_is_a_frame(fitted: dict, kind: type) -> None:
    """UTM or ECEF coordinates (millions of metres): every pose was refused as no position."""
    stream = fitted[kind].new_stream()
    stream.extend(np.array([4.5e6, 5.3e5, 1.2]) + np.cumsum(np.full((40, 3), 0.004), axis=0))
    assert np.isfinite(stream.predict().proba).all()


def test_numpy_booleans_are_booleans() -> None:
    assert DefaultMethod(calibrated=np.bool_(False)).calibrated is False


def test_the_package_warnings_go_where_they_are_said() -> None:
    """The CLI's one-line 'warning:' and the node's logger take the package's warnings only."""
    from promp_predictor.core.library_warnings import LibraryWarning, library_warnings_to
    from promp_predictor.core.methods.paper import PureFastdtwWarning

    said, shown = [], []
    route = library_warnings_to(said.append, lambda *a: shown.append(a[1]))
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = route
        warnings.warn("the model's calibration ...", LibraryWarning, stacklevel=1)
        warnings.warn("fastdtw runs in pure Python", PureFastdtwWarning, stacklevel=1)
        warnings.warn("numpy's own", RuntimeWarning, stacklevel=1)
    assert said == ["the model's calibration ...", "fastdtw runs in pure Python"]
    assert shown == [RuntimeWarning]
