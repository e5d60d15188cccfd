"""The classification methods (promp_predictor.core.methods): accuracy on a seeded synthetic set and
the scikit-learn style API."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.special import softmax

from promp_predictor.core import Movement, MovementModel, cut_length, evaluate, resample
from promp_predictor.core.dtw import fastdtw_align, jump_rescale
from promp_predictor.core.methods import (
    METHODS,
    DefaultMethod,
    EuclideanMethod,
    Method,
    PaperMethod,
    Prediction,
    make_method,
)
from promp_predictor.core.promp import basis

NAMES = ("default", "euclidean", "paper")


def accuracy(results: dict, name: str) -> dict[float, float]:
    return {float(f): r["accuracy"] for f, r in results[name].items()}


# ----- accuracy on a seeded synthetic set: train table_set(1, 40/class), test table_set(2, 6/class)


@pytest.fixture(scope="module")
def fast_results(table_model: MovementModel, table_test: list[Movement]) -> dict:
    return evaluate.evaluate(table_model, table_test, ["default", "euclidean"],
                             (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4))


def test_default_accuracy(fast_results: dict) -> None:
    # Measured: 1.0 at every fraction from 1.0 to 0.6, 0.917 at 0.5, 0.75 at 0.4 (the paired
    # classes share the first half of their path: early on only the pair is sure).
    acc = accuracy(fast_results, "default")
    assert acc[1.0] >= 0.95 and acc[0.9] >= 0.95 and acc[0.8] >= 0.95
    assert acc[0.6] >= 0.9
    assert acc[0.4] >= 0.4  # at least the pair is right
    assert all(r["none"] == 0 for r in fast_results["default"].values())  # threshold 0


def test_euclidean_accuracy(fast_results: dict) -> None:
    # Measured: 1.0 at 1.0 to 0.7, 0.5 at 0.6, 0.21 at 0.5: the hooked paths mislead it.
    acc = accuracy(fast_results, "euclidean")
    assert acc[1.0] >= 0.9
    assert acc[0.5] < accuracy(fast_results, "default")[0.5] - 0.3


def test_per_class_counts(fast_results: dict, table_test: list[Movement]) -> None:
    for per_fraction in fast_results.values():
        for res in per_fraction.values():
            assert {c: v["total"] for c, v in res["per_class"].items()} == {
                "BC": 6, "Box": 6, "LB": 6, "LT": 6}
            correct = sum(v["correct"] for v in res["per_class"].values())
            assert res["accuracy"] == correct / len(table_test)


def test_paper_accuracy_without_threshold(table_model: MovementModel,
                                          table_test: list[Movement]) -> None:
    # Paper method kept to two fractions (fastdtw is pure Python). Its label is the one of
    # Algorithm 3; with threshold 0 every prediction is a label. Measured: 1.0 at 1.0 and 0.8.
    results = evaluate.evaluate(table_model, table_test, ["paper"], (1.0, 0.8),
                                params={"paper": {"threshold": 0.0}})
    acc = accuracy(results, "paper")
    assert acc[1.0] >= 0.75 and acc[0.8] >= 0.75
    assert all(r["none"] == 0 for r in results["paper"].values())


def test_paper_accuracy_at_its_default_threshold(table_model: MovementModel,
                                                 table_test: list[Movement]) -> None:
    results = evaluate.evaluate(table_model, table_test[::3], ["paper"], (1.0,))
    assert accuracy(results, "paper")[1.0] >= 0.75


def test_parallel_evaluation_equals_serial(table_model: MovementModel,
                                           table_test: list[Movement], fast_results: dict) -> None:
    fractions = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4)
    parallel = evaluate.evaluate(table_model, table_test, ["default", "euclidean"], fractions,
                                 jobs=2)
    assert parallel == fast_results


def test_cut_length() -> None:
    assert cut_length(100, 1.0) == 100 and cut_length(100, 0.3) == 30
    assert cut_length(101, 0.3) == 31  # rounded up
    assert cut_length(100, 0.001) == 2  # at least 2 samples
    assert cut_length(3, 0.7) == 3


# ----- the estimator API


@pytest.fixture(scope="module")
def train_xy(table_model: MovementModel, table_train: list[Movement]):
    return ([resample(m.t, m.xyz, table_model.rate_hz) for m in table_train],
            [m.label for m in table_train])


@pytest.fixture(scope="module")
def fitted(train_xy) -> dict[str, Method]:
    x, y = train_xy
    params = {"paper": {"threshold": 0.0}}
    return {name: METHODS[name](**params.get(name, {})).fit(x, y) for name in NAMES}


@pytest.fixture(scope="module")
def few(holdout_trajs: list[np.ndarray], table_test: list[Movement]):
    """Two whole test movements per class (the paper method is slow)."""
    return holdout_trajs[::3], [m.label for m in table_test][::3]


@pytest.mark.parametrize("name", NAMES)
def test_fit_predict_proba_classes(fitted: dict[str, Method], few, name: str) -> None:
    method = fitted[name]
    x, labels = few
    assert isinstance(method.classes_, np.ndarray)
    assert list(method.classes_) == ["BC", "Box", "LB", "LT"]
    proba = method.predict_proba(x)
    assert proba.shape == (len(x), 4)
    assert np.all(proba >= 0)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    predicted = method.predict(x)
    assert isinstance(predicted, list) and predicted == labels  # whole movements, all right


@pytest.mark.parametrize("name", ["default", "euclidean"])
def test_label_is_the_most_probable_class(fitted: dict[str, Method], few, name: str) -> None:
    method = fitted[name]
    x, labels = few
    proba = method.predict_proba(x)
    assert list(method.classes_[np.argmax(proba, axis=1)]) == labels


@pytest.mark.parametrize("name", NAMES)
def test_columns_do_not_depend_on_training_order(fitted: dict[str, Method], train_xy, few,
                                                 name: str) -> None:
    x, y = train_xy
    params = {"threshold": 0.0} if name == "paper" else {}
    reverse = METHODS[name](**params).fit(x[::-1], y[::-1])
    np.testing.assert_array_equal(reverse.classes_, fitted[name].classes_)
    probe = [t[: len(t) // 2 + 1] for t in few[0][:4]]  # partial, so no probability is 0 or 1
    np.testing.assert_allclose(reverse.predict_proba(probe), fitted[name].predict_proba(probe),
                               atol=1e-9)


def test_euclidean_probabilities(fitted: dict[str, Method]) -> None:
    # A jump from the start to an end point is no path of a demonstration: the silence
    # (core.silence) would make it None; the decision rule is tested without it.
    model = fitted["euclidean"].model_
    bare = dataclasses.replace(model, calibration={k: v for k, v in model.calibration.items()
                                                   if k != "silence"})
    method = METHODS["euclidean"]().use_model(bare)
    ends = method.model_.end_points
    for k in range(4):
        x = np.array([[0.0, 0.0, 0.0], ends[k] + 0.01])
        proba = method.predict_proba([x])[0]
        d = np.linalg.norm(ends - x[-1], axis=1)
        np.testing.assert_allclose(proba, softmax(-d / method.scale), rtol=1e-9, atol=1e-300)
        assert np.argmax(proba) == k and method.predict([x]) == [method.classes_[k]]


def test_paper_probabilities_are_normalised_window_scores(fitted: dict[str, Method],
                                                          few) -> None:
    method = fitted["paper"]
    assert isinstance(method, PaperMethod)
    x = few[0][2][:70]
    scores = []
    for c in range(len(method.classes_)):  # column c is classes_[c]
        _, path = fastdtw_align(method._templates[c], x, method.radius)
        scores.append(method.window_score(c, jump_rescale(x, path))[0])
    np.testing.assert_allclose(method.predict_proba([x])[0], np.array(scores) / sum(scores),
                               rtol=1e-12)


def test_paper_window_score_of_its_own_template(fitted: dict[str, Method]) -> None:
    method = fitted["paper"]
    for c in range(4):
        template = method._templates[c]
        assert method.window_score(c, template) == pytest.approx((1.0, 0))
        score, offset = method.window_score(c, template[30:60])
        assert score == pytest.approx(1.0) and offset == 30  # found where it fits


def test_paper_refine_is_algorithm_3() -> None:
    # Class 1 is within the distance-based tolerance (10 - 5) / 10 of the best score: it wins.
    assert PaperMethod.refine(np.array([0.9, 0.85]), np.array([10.0, 5.0])) == 1
    assert PaperMethod.refine(np.array([0.9, 0.3]), np.array([10.0, 9.0])) == 0
    assert PaperMethod.refine(np.array([0.2, 0.9, 0.5]), np.array([1.0, 8.0, 8.0])) == 0
    assert PaperMethod.refine(np.array([0.5, 0.5]), np.array([0.0, 0.0])) == 1  # tie, dist 0


def test_threshold_gives_none(fitted: dict[str, Method], few) -> None:
    strict = DefaultMethod(threshold=1.0).use_model(fitted["default"].model_)
    short = few[0][0][:3]  # 3 samples: ambiguous
    prediction = strict.predict_one(short)
    assert prediction.proba.max() < 0.9
    assert prediction.label is None and strict.predict([short]) == [None]
    # The same prefix gets a label without threshold.
    assert fitted["default"].predict([short])[0] in fitted["default"].classes_
    # The paper method's threshold applies to its own score, not to the normalised probability.
    paper = PaperMethod(threshold=0.99).use_model(fitted["default"].model_)
    off_course = [x + np.array([0.0, 0.0, 0.1]) for x in few[0][:2]]  # 10 cm above every class
    assert paper.predict(off_course) == [None, None]


@pytest.mark.parametrize("cls", [DefaultMethod, EuclideanMethod, PaperMethod])
def test_threshold_must_be_a_probability(cls: type[Method]) -> None:
    for bad in (-0.01, 1.01, 2.0, float("nan")):
        with pytest.raises(ValueError, match="threshold must be in"):
            cls(threshold=bad)
    assert cls(threshold=0.0).threshold == 0.0 and cls(threshold=1.0).threshold == 1.0


@pytest.mark.parametrize(("cls", "params", "message"), [
    (DefaultMethod, {"n_durations": 2.5}, "n_durations must be a whole number, got 2.5"),
    (DefaultMethod, {"n_durations": 0}, "n_durations must be >= 1, got 0"),
    (DefaultMethod, {"n_durations": True}, "n_durations must be a whole number, got True"),
    (DefaultMethod, {"duration_range": (2.0, 1.0)}, "duration_range must be two numbers"),
    (DefaultMethod, {"duration_range": {"a": 1, "b": 2}}, "duration_range must be two"),
    (DefaultMethod, {"duration_range": 5}, "duration_range must be two numbers"),
    (DefaultMethod, {"duration_range": (1e-300, 1e300)}, "duration_range must be two"),
    (DefaultMethod, {"n_durations": 100_000_000}, "n_durations must be <= 1000"),
    (DefaultMethod, {"path_points": 100_000_000}, "path_points must be <= 10000"),
    (DefaultMethod, {"duration_spread": 1e-300}, "duration_spread must be >= 0.01"),
    (DefaultMethod, {"duration_range": (0.5,)}, "duration_range must be two numbers"),
    (DefaultMethod, {"duration_range": "ab"}, "duration_range must be two numbers"),
    (DefaultMethod, {"duration_spread": 0.0}, "duration_spread must be >= 0.01, got 0.0"),
    (DefaultMethod, {"noise_floor": -0.001}, "noise_floor must be >= 0"),
    (DefaultMethod, {"temperature": float("inf")}, "temperature must be a number, got inf"),
    (DefaultMethod, {"path_points": 1}, "path_points must be >= 2, got 1"),
    (DefaultMethod, {"max_table_mb": "big"}, "max_table_mb must be a number, got 'big'"),
    (DefaultMethod, {"calibrated": 1}, "calibrated must be true or false, got 1"),
    (DefaultMethod, {"frames": "relative"}, "frames must be a non-empty subset"),
    (DefaultMethod, {"frames": ("relative", "relative")}, "frames must be a non-empty subset"),
    (EuclideanMethod, {"scale": 0.0}, "scale must be > 0, got 0.0"),
    (PaperMethod, {"radius": 0}, r"radius \(fastdtw\) must be >= 1, got 0"),
    (PaperMethod, {"noise_floor": 0.0}, "noise_floor must be > 0, got 0.0"),
])
def test_constructors_refuse_bad_parameters(cls: type[Method], params: dict,
                                            message: str) -> None:
    with pytest.raises(ValueError, match=message):
        cls(**params)


def test_constructors_keep_good_parameters() -> None:
    method = DefaultMethod(n_durations=12.0, duration_range=[0.4, 2.5], noise_floor=0)
    assert method.n_durations == 12 and isinstance(method.n_durations, int)
    assert method.duration_range == (0.4, 2.5) and method.noise_floor == 0.0
    assert DefaultMethod(**method.get_params()).get_params() == method.get_params()
    assert PaperMethod(radius=3).radius == 3 and EuclideanMethod(scale=0.1).scale == 0.1


def test_make_method(table_model: MovementModel) -> None:
    method = make_method("default", table_model, threshold=0.4)
    assert isinstance(method, DefaultMethod) and method.threshold == 0.4
    assert method.model_ is table_model
    assert set(METHODS) == {"default", "paper", "euclidean"}
    with pytest.raises(ValueError, match="unknown method 'svm'"):
        make_method("svm", table_model)


@pytest.mark.parametrize("name", NAMES)
def test_predict_one_checks_its_input(fitted: dict[str, Method], name: str) -> None:
    for bad in (np.zeros((5, 2)), np.zeros(3), np.zeros((0, 3)), np.zeros((2, 3, 1))):
        with pytest.raises(ValueError, match="trajectory: expected an \\(n >= 1, 3\\) array"):
            fitted[name].predict_one(bad)


def assert_same_prediction(a: Prediction, b: Prediction, tol: float = 1e-12) -> None:
    np.testing.assert_allclose(a.proba, b.proba, rtol=0, atol=tol)
    assert a.label == b.label
    np.testing.assert_allclose(a.goal, b.goal, rtol=0, atol=tol)
    np.testing.assert_allclose(a.path, b.path, rtol=0, atol=tol)


def test_default_predict_prefixes_equals_predict_one(fitted: dict[str, Method], few) -> None:
    method = fitted["default"]
    x = few[0][5]
    lengths = [60, 1, len(x), 25, 60, 2, 90]  # unsorted, repeated, from 1 to all samples
    predictions = method.predict_prefixes(x, lengths)
    assert len(predictions) == len(lengths)
    for n, prediction in zip(lengths, predictions):
        assert_same_prediction(prediction, method.predict_one(x[:n]))


@pytest.mark.parametrize("name", ["euclidean", "paper"])
def test_base_predict_prefixes(fitted: dict[str, Method], few, name: str) -> None:
    x = few[0][1]
    for n, prediction in zip([40, 10], fitted[name].predict_prefixes(x, [40, 10])):
        assert_same_prediction(prediction, fitted[name].predict_one(x[:n]))


@pytest.mark.parametrize("name", NAMES)
def test_stream_sample_by_sample_equals_whole(fitted: dict[str, Method], few, name: str) -> None:
    method = fitted[name]
    x = few[0][6]
    stream = method.new_stream()
    for point in x:
        stream.extend(point)
    assert len(stream) == len(x)
    assert_same_prediction(stream.predict(), method.predict_one(x))
    # In uneven chunks.
    chunked = method.new_stream()
    for a, b in ((0, 1), (1, 17), (17, 18), (18, len(x))):
        chunked.extend(x[a:b])
    assert_same_prediction(chunked.predict(), method.predict_one(x))


@pytest.mark.parametrize("name", NAMES)
def test_empty_stream_cannot_predict(fitted: dict[str, Method], name: str) -> None:
    with pytest.raises(ValueError):
        fitted[name].new_stream().predict()


def test_default_stream_is_incremental(fitted: dict[str, Method], few) -> None:
    method = fitted["default"]
    x = few[0][3]
    stream = method.new_stream()
    stream.extend(x[:40])
    first = stream.predict()
    stream.extend(x[40:])
    assert_same_prediction(first, method.predict_one(x[:40]))
    assert_same_prediction(stream.predict(), method.predict_one(x))


@pytest.mark.parametrize("name", NAMES)
def test_goal_and_path_of_a_whole_movement(fitted: dict[str, Method], few, name: str) -> None:
    # Measured worst goal errors: default 5.3 mm, euclidean 11.6 mm, paper 12.1 mm.
    for x in few[0]:
        prediction = fitted[name].predict_one(x)
        assert prediction.goal.shape == (3,)
        assert np.linalg.norm(prediction.goal - x[-1]) < 0.03
        assert prediction.path.ndim == 2 and prediction.path.shape[1] == 3
        np.testing.assert_allclose(prediction.path[-1], prediction.goal, atol=1e-12)


def test_default_path_starts_where_the_hand_is(fitted: dict[str, Method],
                                               holdout_trajs: list[np.ndarray]) -> None:
    # Measured: the predicted rest starts within 6 mm of the last sample, for 30 % to 100 %.
    method = fitted["default"]
    assert isinstance(method, DefaultMethod)
    for x in holdout_trajs[::2]:
        lengths = [cut_length(len(x), f) for f in (0.3, 0.6, 0.8, 1.0)]
        for n, prediction in zip(lengths, method.predict_prefixes(x, lengths)):
            assert len(prediction.path) == method.path_points
            assert np.linalg.norm(prediction.path[0] - x[n - 1]) < 0.02


def test_default_phase_grid(fitted: dict[str, Method]) -> None:
    method = fitted["default"]
    assert isinstance(method, DefaultMethod)
    durations = np.concatenate(method.model_.durations)
    assert method.durations_[0] == pytest.approx(0.5 * durations.min())
    assert method.durations_[-1] == pytest.approx(2.0 * durations.max())
    np.testing.assert_allclose(np.exp(method.log_prior_).sum(axis=1), 1.0)
    assert np.all(method.phases(0) == 0.0) and np.all(method.phases(10**6) == 1.0)
    phi = basis(method.phases(50), method.model_.n_basis)
    assert phi.shape == (method.n_durations, method.model_.n_basis)
