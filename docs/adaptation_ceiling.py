"""How far adaptation could go on a dataset if its constants were chosen on the test persons.

An oracle, for docs/adaptation.md only: it scores choices on the persons it tests, which the
method never does. For each person (leave one person out), the model trained on the others is
adapted with N self-labelled movements per class (``evaluate --adapt-per-class N``), and the
person's other movements are scored at every fraction:

1. over a grid of the adaptation's constants (``AdaptationPrior``: k, v, duration spread, path
   records kept);
2. with the default constants, plus a same-person template term: the mean squared distance of the
   movement so far (start moved to the origin) to each adaptation movement over the same elapsed
   samples, the nearest of each class, weighed as ``-w d / (2 sigma^2)`` in the log posterior;
3. with the default constants, over a grid of the calibration's term weights, which were
   learned for the base model (the path term's scaled, the goal and near terms' set) and of
   ``samples_per_frame`` (scaled; it divides the weight of the shape evidence).

    python docs/adaptation_ceiling.py ../shared/data/icub_heights --per-class 2
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools

import numpy as np

from promp_predictor.core.adaptation import AdaptationPrior
from promp_predictor.core.adapted_evaluation import AdaptSpec, adapt_model, split_person
from promp_predictor.core.dataset import load_dataset, resample
from promp_predictor.core.evaluate import (
    add_pooled,
    evaluate,
    evaluate_adapted,
    finish_pooled,
    predict_fractions,
)
from promp_predictor.core.fractions import PAPER_FRACTIONS, cut_length
from promp_predictor.core.training import train_model

PRIORS = [AdaptationPrior(k, v, s, paths) for k, v, s, paths in itertools.product(
    (0.3, 1.0, 3.0), (3.0, 10.0, 30.0), (1.5, 3.0, 6.0), (0, 10))]
TEMPLATE_TERMS = list(itertools.product((0.01, 0.02, 0.04, 0.08), (0.25, 1.0, 4.0)))
TERM_WEIGHTS = list(itertools.product((0.0, 0.5, 1.0, 2.0, 4.0), (0.0, 1.0, 3.0), (0.0, 1.0, 3.0),
                                      (0.5, 1.0, 2.0)))


def row(name: str, acc: np.ndarray, base: np.ndarray | None = None) -> str:
    text = f"{name:<44}" + " ".join(f"{a:5.1f}" for a in acc)
    return text + ("" if base is None else f"   min vs unadapted {np.min(acc - base):+.1f}")


def prior_grid(models: dict, movements: list, per_class: int) -> None:
    for prior in PRIORS:
        adapted: dict = {}
        unadapted: dict = {}
        for person, model in models.items():
            test = [m for m in movements if m.person == person]
            a, u, _ = evaluate_adapted(model, test, ["default"],
                                       AdaptSpec(per_class, prior=prior), PAPER_FRACTIONS)
            add_pooled(adapted, a)
            add_pooled(unadapted, u)
        acc = [100 * r["accuracy"] for r in finish_pooled(adapted)["default"].values()]
        base = [100 * r["accuracy"] for r in finish_pooled(unadapted)["default"].values()]
        name = f"k={prior.k} v={prior.v} s={prior.duration_spread} paths={prior.max_paths}"
        print(row(name, np.array(acc), np.array(base)), flush=True)


def template_term(models: dict, movements: list, per_class: int) -> None:
    scored_rows = []  # (fraction index, log posterior (C,), template distances (C,), truth)
    for person, model in models.items():
        classes = list(model.classes)
        adapt, scored = split_person([m for m in movements if m.person == person], per_class, 0)
        adapted, used, _ = adapt_model(model, adapt, AdaptSpec(per_class))
        templates = [(classes.index(u.label), resample(u.t, u.xyz, model.rate_hz)) for u in used]
        trajs = [resample(m.t, m.xyz, model.rate_hz) for m in scored]
        answers = predict_fractions(adapted, "default", trajs, PAPER_FRACTIONS)
        for m, x, per_fraction in zip(scored, trajs, answers):
            for i, f in enumerate(PAPER_FRACTIONS):
                n = cut_length(len(x), f)
                d = np.full(len(classes), np.inf)
                for c, t in templates:
                    t = np.concatenate([t[:n], np.repeat(t[-1:], max(0, n - len(t)), 0)])
                    d[c] = min(d[c], np.mean(np.sum((x[:n] - x[0] - t + t[0]) ** 2, axis=1)))
                log_p = np.log(np.maximum(per_fraction[i][1], 1e-300))
                scored_rows.append((i, log_p, d, classes.index(m.label)))

    def accuracy(w: float, sigma: float) -> np.ndarray:
        right, count = np.zeros(len(PAPER_FRACTIONS)), np.zeros(len(PAPER_FRACTIONS))
        for i, log_p, d, truth in scored_rows:
            right[i] += int(np.argmax(log_p - w * d / (2 * sigma**2)) == truth)
            count[i] += 1
        return 100 * right / count

    print(row("default constants, no template", accuracy(0.0, 1.0)))
    for sigma, w in TEMPLATE_TERMS:
        print(row(f"template sigma={sigma} m, w={w}", accuracy(w, sigma)), flush=True)


def term_weights(models: dict, movements: list, per_class: int) -> None:
    folds = []
    for person, model in models.items():
        adapt, scored = split_person([m for m in movements if m.person == person], per_class, 0)
        folds.append((adapt_model(model, adapt, AdaptSpec(per_class))[0], scored))
    for path_scale, goal, near, spf_scale in TERM_WEIGHTS:
        pooled: dict = {}
        for adapted, scored in folds:
            cal = adapted.calibration
            cal = cal | {"path_weight": cal["path_weight"] * path_scale, "goal_weight": goal,
                         "near_weight": near,
                         "samples_per_frame": cal.get("samples_per_frame", 1.0) * spf_scale}
            add_pooled(pooled, evaluate(dataclasses.replace(adapted, calibration=cal), scored,
                                        ["default"], PAPER_FRACTIONS))
        acc = [100 * r["accuracy"] for r in finish_pooled(pooled)["default"].values()]
        print(row(f"path x{path_scale} goal {goal} near {near} samples/frame x{spf_scale}",
                  np.array(acc)), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset")
    parser.add_argument("--per-class", type=int, default=2)
    args = parser.parse_args()
    movements = load_dataset(args.dataset)
    persons = sorted({m.person for m in movements})
    models = {p: train_model([m for m in movements if m.person != p]) for p in persons}
    print(f"{'accuracy (%) at':<44}" + " ".join(f"{f:5.0%}" for f in PAPER_FRACTIONS))
    prior_grid(models, movements, args.per_class)
    template_term(models, movements, args.per_class)
    term_weights(models, movements, args.per_class)


if __name__ == "__main__":
    main()
