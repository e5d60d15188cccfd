"""Offline evaluation: cut each test movement to each observed fraction and count correct goals."""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from promp_predictor.core.adapted_evaluation import AdaptSpec, each_adapted
from promp_predictor.core.calibration import CalibrationMismatch, calibration_mismatch
from promp_predictor.core.dataset import Movement, resample
from promp_predictor.core.fractions import CALIBRATION_FRACTIONS, PAPER_FRACTIONS, cut_length
from promp_predictor.core.methods import METHODS, Method, make_method
from promp_predictor.core.model import MIN_CLASS_MOVEMENTS, ModelError, MovementModel
from promp_predictor.core.reference import REFERENCE_METHODS, knn_dtw_answers
from promp_predictor.core.training import train_model

ECE_BINS = 10

Answer = tuple[str | None, np.ndarray]  # label (None below threshold), probabilities


def _answers_for(method: Method, x: np.ndarray, fractions: Sequence[float],
                 classes: Sequence[str]) -> list[Answer]:
    """(label, probabilities in the order of ``classes``) at each fraction."""
    lengths = [cut_length(len(x), f) for f in fractions]
    order = [list(method.classes_).index(c) if c in method.classes_ else -1 for c in classes]
    out = []
    for p in method.predict_prefixes(x, lengths):
        proba = np.array([p.proba[i] if i >= 0 else 0.0 for i in order])
        out.append((p.label, proba))
    return out


def _worker(args) -> list[list[Answer]]:
    model, name, params, trajs, fractions, classes = args
    with warnings.catch_warnings():  # said once, by predict_fractions
        warnings.simplefilter("ignore", CalibrationMismatch)
        method = make_method(name, model, **params)
    return [_answers_for(method, x, fractions, classes) for x in trajs]


def predict_fractions(
    model: MovementModel,
    name: str,
    trajs: Sequence[np.ndarray],
    fractions: Sequence[float],
    params: dict | None = None,
    jobs: int = 1,
    classes: Sequence[str] | None = None,
    advance: Callable[[int], None] | None = None,
) -> list[list[Answer]]:
    """(label, probabilities) [movement][fraction] of method ``name``, over ``jobs`` processes.
    Probabilities are in the order of ``classes`` (the model's by default); ``advance(k)`` is
    told of each k movements done."""
    params = params or {}
    mismatch = (calibration_mismatch(model.calibration, METHODS["default"](**params).get_params())
                if name == "default" else None)
    if mismatch:
        warnings.warn(mismatch, CalibrationMismatch, stacklevel=2)
    classes = list(model.classes if classes is None else classes)
    n_chunks = 1 if jobs <= 1 or len(trajs) < 2 * jobs else min(4 * jobs, len(trajs) // 2)
    args = [(model, name, params, list(trajs[i::n_chunks]), fractions, classes)
            for i in range(n_chunks)]
    out: list = [None] * len(trajs)
    if n_chunks == 1:
        return _gather(out, map(_worker, args), n_chunks, advance)
    with ProcessPoolExecutor(jobs) as pool:
        return _gather(out, pool.map(_worker, args), n_chunks, advance)


def _gather(out: list, parts, n_chunks: int, advance: Callable[[int], None] | None) -> list:
    """``out`` with the i-th of ``parts`` (as they come) in ``out[i::n_chunks]``."""
    for i, part in enumerate(parts):
        out[i::n_chunks] = part
        if advance is not None:
            advance(len(part))
    return out


def expected_calibration_error(top: np.ndarray, correct: np.ndarray, bins: int = ECE_BINS) -> float:
    """ECE over ``bins`` equal-width bins of the top probability."""
    top, correct = np.asarray(top, dtype=float), np.asarray(correct, dtype=float)
    if len(top) == 0:
        return 0.0
    idx = np.minimum((top * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        inside = idx == b
        if inside.any():
            total += inside.sum() * abs(top[inside].mean() - correct[inside].mean())
    return float(total / len(top))


def score(
    truth: Sequence[str], answers: list[list[Answer]], fractions: Sequence[float],
    classes: Sequence[str],
) -> dict:
    """Per fraction: accuracy, Nones, per-class correct/total (the paper's tables), and the
    calibration of the probabilities: ECE, Brier score, each movement's top probability and
    whether its most probable class was right (for pooling and reliability diagrams)."""
    out = {}
    truth_idx = np.array([list(classes).index(t) for t in truth], dtype=int)
    for j, f in enumerate(fractions):
        per_class = {c: {"correct": 0, "total": 0} for c in classes}
        none = 0
        for label, row in zip(truth, answers):
            per_class[label]["total"] += 1
            per_class[label]["correct"] += int(row[j][0] == label)
            none += int(row[j][0] is None)
        correct = sum(v["correct"] for v in per_class.values())
        proba = np.array([row[j][1] for row in answers]).reshape(len(truth), len(classes))
        top = proba.max(axis=1)
        top_correct = (proba.argmax(axis=1) == truth_idx).astype(int)
        brier = ((proba - np.eye(len(classes))[truth_idx]) ** 2).sum(axis=1)
        out[str(float(f))] = {
            "accuracy": correct / max(1, len(truth)),
            "none": none,
            "per_class": per_class,
            "ece": expected_calibration_error(top, top_correct),
            "brier": float(brier.mean()) if len(truth) else 0.0,
            "top_proba": [float(v) for v in top],
            "top_correct": [int(v) for v in top_correct],
            "brier_each": [float(v) for v in brier],
        }
    return out


def pooled_keys(per_fraction: dict) -> list[str]:
    """The fractions of ``per_fraction`` (its keys) that are pooled: those evaluated from
    ``CALIBRATION_FRACTIONS``' first to its last (30% to 90% observed), whichever they are."""
    lo, hi = CALIBRATION_FRACTIONS[0] - 1e-9, CALIBRATION_FRACTIONS[-1] + 1e-9
    return sorted((k for k in per_fraction if lo <= float(k) <= hi), key=float)


def pooled_calibration(per_fraction: dict) -> dict:
    """ECE and Brier of one method pooled over the fractions of ``pooled_keys``; None for each
    figure where none was evaluated (not a perfect 0)."""
    keys = pooled_keys(per_fraction)
    if not keys:
        return {"ece": None, "brier": None, "mean_top_proba": None, "accuracy_of_top": None,
                "predictions": 0, "fractions": []}
    top = np.concatenate([per_fraction[k]["top_proba"] for k in keys])
    correct = np.concatenate([per_fraction[k]["top_correct"] for k in keys])
    brier = np.concatenate([per_fraction[k]["brier_each"] for k in keys])
    return {"ece": expected_calibration_error(top, correct), "brier": float(brier.mean()),
            "mean_top_proba": float(top.mean()), "accuracy_of_top": float(correct.mean()),
            "predictions": len(top), "fractions": [float(k) for k in keys]}


def evaluate(model: MovementModel, test: Sequence[Movement], methods: Sequence[str],
             fractions: Sequence[float] = PAPER_FRACTIONS, params: dict[str, dict] | None = None,
             jobs: int = 1, progress: Callable[[str], None] | None = None,
             train: Sequence[Movement] | None = None,
             advance: Callable[[int], None] | None = None) -> dict[str, dict]:
    """Results per method and fraction for a model and a test set. The reference methods
    (``reference.py``) learn from ``train``, the movements the model was learned from.
    ``advance(k)``: k more (movement, method) pairs done."""
    trajs = [resample(m.t, m.xyz, model.rate_hz) for m in test]
    truth = [m.label for m in test]
    classes = sorted(set(model.classes) | set(truth))
    results = {}
    for name in methods:
        if progress:
            progress(f"{name}: {len(trajs)} movements x {len(fractions)} fractions")
        if name in REFERENCE_METHODS:
            if train is None:
                raise ValueError(f"method {name} learns from the training movements: use "
                                 "leave-one-person-out (--lopo) or give them (--train)")
            answers = knn_dtw_answers([resample(m.t, m.xyz, model.rate_hz) for m in train],
                                      [m.label for m in train], trajs, fractions, classes,
                                      told_fraction=name == "aeon_knn_dtw")
            if advance is not None:
                advance(len(trajs))
        else:
            answers = predict_fractions(model, name, trajs, fractions,
                                        (params or {}).get(name), jobs, classes, advance)
        results[name] = score(truth, answers, fractions, classes)
    return results


def lopo_folds(movements: Sequence[Movement], params: dict[str, dict] | None = None,
               progress: Callable[[str], None] | None = None
               ) -> Iterator[tuple[str, list[Movement], list[Movement], MovementModel]]:
    """The folds of leave-one-person-out, one person after the other: (person, training
    movements, test movements, the model trained on the others with ``train_model``). A class
    with fewer than ``MIN_CLASS_MOVEMENTS`` training movements is left out of its fold."""
    persons = sorted({m.person for m in movements})
    if len(persons) < 2:
        raise ValueError(f"leave-one-person-out needs >= 2 persons, found {persons}")
    for person in persons:
        train = [m for m in movements if m.person != person]
        test = [m for m in movements if m.person == person]
        counts = Counter(m.label for m in train)
        thin = sorted(c for c, k in counts.items() if k < MIN_CLASS_MOVEMENTS)
        if thin:  # too few to learn: this fold's model has no such class (its tests are wrong)
            train = [m for m in train if m.label not in thin]
        if progress:
            progress(f"fold {person}: train {len(train)}, test {len(test)}"
                     + (f"; class(es) {', '.join(thin)} left out: fewer than "
                        f"{MIN_CLASS_MOVEMENTS} training movements" if thin else ""))
        # Everything learned, the calibration included, sees the training persons only.
        try:
            model = train_model(train, params=(params or {}).get("default"))
        except ModelError as exc:
            raise ModelError(f"fold {person} (trained without that person): {exc}") from None
        yield person, train, test, model


def leave_one_person_out(
    movements: Sequence[Movement],
    methods: Sequence[str],
    fractions: Sequence[float] = PAPER_FRACTIONS,
    params: dict[str, dict] | None = None,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
    advance: Callable[[int], None] | None = None,
    adapt=None,
    folds: Iterable[tuple[str, list[Movement], list[Movement], MovementModel]] | None = None,
):
    """Train on all persons but one, test on that one, for each person; counts are summed.

    With ``adapt`` (an ``adapted_evaluation.AdaptSpec``) each fold's model is adapted to the
    test person first (``evaluate_adapted``): then the adapted results, the
    base model's on the same scored movements, and what was adapted on per person. ``folds``:
    ``lopo_folds(movements, params, progress)``'s, where already made (e.g. ``itertools.tee``d
    to evaluate the forecasts of the same models)."""
    total: dict[str, dict] = {}
    total_unadapted: dict[str, dict] = {}
    adapt_info: dict[str, dict] = {}
    for _person, train, test, model in (lopo_folds(movements, params, progress)
                                        if folds is None else folds):
        if adapt is None:
            add_pooled(total, evaluate(model, test, methods, fractions, params, jobs,
                                       train=train, advance=advance))
            continue
        adapted, unadapted, info = evaluate_adapted(model, test, methods, adapt, fractions,
                                                    params, jobs, train, advance)
        add_pooled(total, adapted)
        add_pooled(total_unadapted, unadapted)
        adapt_info |= info
    if adapt is None:
        return finish_pooled(total)
    return finish_pooled(total), finish_pooled(total_unadapted), adapt_info


def add_pooled(total: dict, fold: dict[str, dict]) -> None:
    """Add one fold's (or person's) results per method and fraction to ``total``."""
    for name, per_fraction in fold.items():
        acc = total.setdefault(name, {})
        for f, res in per_fraction.items():
            slot = acc.setdefault(f, {"none": 0, "per_class": {}, "top_proba": [],
                                      "top_correct": [], "brier_each": []})
            slot["none"] += res["none"]
            for key in ("top_proba", "top_correct", "brier_each"):
                slot[key] += res[key]
            for c, v in res["per_class"].items():
                pc = slot["per_class"].setdefault(c, {"correct": 0, "total": 0})
                pc["correct"] += v["correct"]
                pc["total"] += v["total"]


def finish_pooled(total: dict) -> dict[str, dict]:
    """The summed counts of ``add_pooled`` as ``evaluate``'s results (accuracy, ECE, Brier)."""
    for per_fraction in total.values():
        for slot in per_fraction.values():
            correct = sum(v["correct"] for v in slot["per_class"].values())
            count = sum(v["total"] for v in slot["per_class"].values())
            slot["accuracy"] = correct / max(1, count)
            slot["ece"] = expected_calibration_error(slot["top_proba"], slot["top_correct"])
            slot["brier"] = float(np.mean(slot["brier_each"])) if slot["brier_each"] else 0.0
    keys = ("accuracy", "none", "per_class", "ece", "brier", "top_proba", "top_correct",
            "brier_each")
    return {name: {f: {k: s[k] for k in keys} for f, s in r.items()}
            for name, r in total.items()}


def evaluate_adapted(model: MovementModel, test: Sequence[Movement], methods: Sequence[str],
                     spec: AdaptSpec, fractions: Sequence[float] = PAPER_FRACTIONS,
                     params: dict | None = None, jobs: int = 1,
                     train: Sequence[Movement] | None = None,
                     advance: Callable[[int], None] | None = None
                     ) -> tuple[dict, dict, dict]:
    """For each person of ``test``: adapt ``model`` to them (``adapt_model``) and score their
    other movements. The adapted results, the base model's on the same movements (both pooled
    over the persons as ``leave_one_person_out`` pools), and per person what was
    adapted on."""
    adapted: dict = {}
    unadapted: dict = {}
    info: dict = {}
    for person, scored, person_model, more, adapted_on in each_adapted(model, test, spec, train):
        info[person] = adapted_on
        add_pooled(adapted, evaluate(person_model, scored, methods, fractions, params, jobs,
                                     train=more, advance=advance))
        add_pooled(unadapted, evaluate(model, scored, methods, fractions, params, jobs,
                                       train=train))
    return finish_pooled(adapted), finish_pooled(unadapted), info
