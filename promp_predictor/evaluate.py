"""Offline evaluation: cut each test movement to each observed fraction and count correct goals."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .dataset import Movement, resample
from .methods import Method, make_method
from .model import MovementModel

PAPER_FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)


def cut_length(n: int, fraction: float) -> int:
    """Samples kept when observing ``fraction`` of an n-sample movement (at least 2)."""
    return max(2, min(n, math.ceil(fraction * n - 1e-9)))


def _labels_for(method: Method, x: np.ndarray, fractions: Sequence[float]) -> list[str | None]:
    lengths = [cut_length(len(x), f) for f in fractions]
    return [p.label for p in method.predict_prefixes(x, lengths)]


def _worker(args) -> list[list[str | None]]:
    model, name, params, trajs, fractions = args
    method = make_method(name, model, **params)
    return [_labels_for(method, x, fractions) for x in trajs]


def predict_fractions(
    model: MovementModel,
    name: str,
    trajs: Sequence[np.ndarray],
    fractions: Sequence[float],
    params: dict | None = None,
    jobs: int = 1,
) -> list[list[str | None]]:
    """Labels [movement][fraction] of method ``name``, over ``jobs`` processes."""
    params = params or {}
    if jobs <= 1 or len(trajs) < 2 * jobs:
        return _worker((model, name, params, list(trajs), fractions))
    chunks = [list(trajs[i::jobs]) for i in range(jobs)]
    with ProcessPoolExecutor(jobs) as pool:
        parts = list(pool.map(_worker, [(model, name, params, c, fractions) for c in chunks]))
    out: list = [None] * len(trajs)
    for i, part in enumerate(parts):
        out[i::jobs] = part
    return out


def score(
    truth: Sequence[str], labels: list[list[str | None]], fractions: Sequence[float],
    classes: Sequence[str],
) -> dict:
    """Per fraction: accuracy, Nones, and per-class correct/total (the paper's tables)."""
    out = {}
    for j, f in enumerate(fractions):
        per_class = {c: {"correct": 0, "total": 0} for c in classes}
        none = 0
        for label, row in zip(truth, labels):
            per_class[label]["total"] += 1
            per_class[label]["correct"] += int(row[j] == label)
            none += int(row[j] is None)
        correct = sum(v["correct"] for v in per_class.values())
        out[str(float(f))] = {
            "accuracy": correct / max(1, len(truth)),
            "none": none,
            "per_class": per_class,
        }
    return out


def evaluate(
    model: MovementModel,
    test: Sequence[Movement],
    methods: Sequence[str],
    fractions: Sequence[float] = PAPER_FRACTIONS,
    params: dict[str, dict] | None = None,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict]:
    """Results per method and fraction for a model and a test set."""
    trajs = [resample(m.t, m.xyz, model.rate_hz) for m in test]
    truth = [m.label for m in test]
    classes = sorted(set(model.classes) | set(truth))
    results = {}
    for name in methods:
        if progress:
            progress(f"{name}: {len(trajs)} movements x {len(fractions)} fractions")
        labels = predict_fractions(model, name, trajs, fractions, (params or {}).get(name), jobs)
        results[name] = score(truth, labels, fractions, classes)
    return results


def leave_one_person_out(
    movements: Sequence[Movement],
    methods: Sequence[str],
    fractions: Sequence[float] = PAPER_FRACTIONS,
    params: dict[str, dict] | None = None,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict]:
    """Train on all persons but one, test on that one, for each person; counts are summed."""
    persons = sorted({m.person for m in movements})
    if len(persons) < 2:
        raise ValueError(f"leave-one-person-out needs >= 2 persons, found {persons}")
    total: dict[str, dict] = {}
    for person in persons:
        train = [m for m in movements if m.person != person]
        test = [m for m in movements if m.person == person]
        if progress:
            progress(f"fold {person}: train {len(train)}, test {len(test)}")
        model = MovementModel.from_movements(train)
        fold = evaluate(model, test, methods, fractions, params, jobs)
        for name, per_fraction in fold.items():
            acc = total.setdefault(name, {})
            for f, res in per_fraction.items():
                slot = acc.setdefault(f, {"none": 0, "per_class": {}})
                slot["none"] += res["none"]
                for c, v in res["per_class"].items():
                    pc = slot["per_class"].setdefault(c, {"correct": 0, "total": 0})
                    pc["correct"] += v["correct"]
                    pc["total"] += v["total"]
    for per_fraction in total.values():
        for slot in per_fraction.values():
            correct = sum(v["correct"] for v in slot["per_class"].values())
            count = sum(v["total"] for v in slot["per_class"].values())
            slot["accuracy"] = correct / max(1, count)
    return {name: {f: {"accuracy": s["accuracy"], "none": s["none"],
                       "per_class": s["per_class"]} for f, s in r.items()}
            for name, r in total.items()}
