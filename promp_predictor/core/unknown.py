"""``evaluate --unknown``: how a model answers the movements of classes it was not trained on.

A model is trained without the unknown classes (in each fold with leave-one-person-out) and one
with every class, on the same training movements; both are tested on the same movements. Per
method and fraction: the share of the unknown classes' prefixes answered None (``unknown_none``,
what the silence of ``silence.py`` is for), the known classes' accuracy of the model without
them (``known_accuracy``) and of the model with every class (``known_accuracy_all``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from promp_predictor.core.dataset import Movement, resample
from promp_predictor.core.evaluate import predict_fractions
from promp_predictor.core.fractions import PAPER_FRACTIONS
from promp_predictor.core.tables import format_rows, percent
from promp_predictor.core.training import train_model


def _counts(model, name: str, test: Sequence[Movement], unknown: set[str],
            fractions: Sequence[float], params: dict | None, jobs: int) -> dict:
    """Per fraction: [unknown None, unknown total, known correct, known total]."""
    trajs = [resample(m.t, m.xyz, model.rate_hz) for m in test]
    answers = predict_fractions(model, name, trajs, fractions, params, jobs)
    out = {}
    for j, f in enumerate(fractions):
        c = [0, 0, 0, 0]
        for m, row in zip(test, answers):
            label = row[j][0]
            if m.label in unknown:
                c[0] += label is None
                c[1] += 1
            else:
                c[2] += label == m.label
                c[3] += 1
        out[str(float(f))] = c
    return out


def _add(total: dict, part: dict) -> None:
    for f, c in part.items():
        total[f] = [a + b for a, b in zip(total.get(f, [0, 0, 0, 0]), c)]


def evaluate_unknown(train: Sequence[Movement], test: Sequence[Movement],
                     unknown: Sequence[str], methods: Sequence[str],
                     fractions: Sequence[float] = PAPER_FRACTIONS,
                     params: dict[str, dict] | None = None, jobs: int = 1, lopo: bool = False,
                     progress: Callable[[str], None] | None = None) -> dict:
    """The module docstring's figures per method and fraction. With ``lopo`` ``train`` and
    ``test`` are the same movements, split by person; else the models learn from ``train``."""
    unknown_set = set(unknown)
    missing = unknown_set - {m.label for m in test}
    if missing:
        raise ValueError(f"--unknown: no movement of class(es) {', '.join(sorted(missing))} "
                         "to test")
    if lopo:
        persons = sorted({m.person for m in train})
        folds = [([m for m in train if m.person != p], [m for m in test if m.person == p], p)
                 for p in persons]
    else:
        folds = [(list(train), list(test), "all")]
    without: dict[str, dict] = {n: {} for n in methods}
    full: dict[str, dict] = {n: {} for n in methods}
    for fold_train, fold_test, name in folds:
        if progress:
            progress(f"fold {name}: train {len(fold_train)}, test {len(fold_test)}")
        known_train = [m for m in fold_train if m.label not in unknown_set]
        models = (train_model(known_train, params=(params or {}).get("default")),
                  train_model(fold_train, params=(params or {}).get("default")))
        for method in methods:
            p = (params or {}).get(method)
            _add(without[method], _counts(models[0], method, fold_test, unknown_set, fractions,
                                          p, jobs))
            _add(full[method], _counts(models[1], method, fold_test, unknown_set, fractions,
                                       p, jobs))
    return {method: {f: {"unknown_none": _share(c[0], c[1]),
                         "known_accuracy": _share(c[2], c[3]),
                         "known_accuracy_all": _share(full[method][f][2], full[method][f][3]),
                         "unknown_movements": c[1], "known_movements": c[3]}
                     for f, c in without[method].items()}
            for method in methods}


def _share(num: int, den: int) -> float | None:
    return num / den if den else None


def format_unknown(results: dict, unknown: Sequence[str]) -> str:
    """One table per method: per fraction, the unknown classes' prefixes answered None and the
    known classes' accuracy without and with them in training."""
    parts = []
    for method, per in results.items():
        rows = [["observed", f"{'+'.join(unknown)}: None", "known accuracy",
                 "known accuracy (all classes trained)"]]
        for f in sorted(per, key=float, reverse=True):
            r = per[f]
            rows.append([percent(float(f)), *("-" if r[k] is None else percent(r[k]) for k in
                                              ("unknown_none", "known_accuracy",
                                               "known_accuracy_all"))])
        parts.append(f"method {method} (unknown classes left out of training)\n"
                     + format_rows(rows))
    return "\n\n".join(parts)
