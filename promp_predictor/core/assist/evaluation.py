"""The robot in the loop offline (``evaluate --assist``): every policy on a test set's traces,
the rules' parameters tuned on the training data's held-out folds (by person: leave one
training person out; one training person: folds of its movements, as the calibration's), never
on the person tested."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from promp_predictor.core.assist.policies import (
    PAPER_RULE,
    POLICIES,
    mean_travel,
    model_scene,
    run_policy,
)
from promp_predictor.core.assist.robot import RobotSpec, Scene
from promp_predictor.core.assist.rules import describe
from promp_predictor.core.assist.scores import compared, summarise
from promp_predictor.core.assist.simulation import ReachResult
from promp_predictor.core.assist.traces import Trace, movement_traces
from promp_predictor.core.assist.tuning import MAX_WRONG_PER_100, tune
from promp_predictor.core.calibration import held_out_folds
from promp_predictor.core.dataset import Movement
from promp_predictor.core.evaluate import lopo_folds
from promp_predictor.core.model import MovementModel
from promp_predictor.core.training import train_model

Progress = Callable[[str], None] | None


def held_out_traces(train: Sequence[Movement], params: dict | None = None,
                    progress: Progress = None) -> list[Trace]:
    """Traces of every training movement by a model that never saw it: a model per held-out
    fold of ``train`` (``calibration.held_out_folds``), trained on the rest."""
    labels = [m.label for m in train]
    persons = [m.person for m in train]
    out: list[Trace] = []
    for k, idx in enumerate(held_out_folds(labels, persons)):
        held = set(idx.tolist())
        rest = [m for i, m in enumerate(train) if i not in held]
        if progress:
            progress(f"  tuning fold {k + 1}: train {len(rest)}, held out {len(held)}")
        model = train_model(rest, params=(params or {}).get("default"))
        kept = [train[i] for i in sorted(held) if train[i].label in model.classes]
        out += movement_traces(model, kept, (params or {}).get("default"))
    return out


def tuned_rules(traces: Sequence[Trace], scene: Scene, spec: RobotSpec,
                max_wrong: float = MAX_WRONG_PER_100) -> dict[str, object]:
    """The rule of each policy: ``threshold`` and ``commitment`` tuned on ``traces``."""
    travel = mean_travel(scene, spec)
    threshold, _ = tune(traces, scene, spec, "threshold", travel, max_wrong)
    commitment, _ = tune(traces, scene, spec, "expected_gain", travel, max_wrong)
    return {"reactive": None, "paper": PAPER_RULE, "threshold": threshold,
            "commitment": commitment}


def assist_fold(model: MovementModel, train: Sequence[Movement], test: Sequence[Movement],
                spec: RobotSpec, params: dict | None = None,
                max_wrong: float = MAX_WRONG_PER_100, progress: Progress = None
                ) -> tuple[dict[str, list[ReachResult]], dict[str, object], list[Trace]]:
    """One fold: the rules tuned on ``train``'s held-out traces, then each policy's reaches on
    ``test``'s traces by ``model`` (trained on ``train``); also the rules and test traces."""
    scene = model_scene(model, spec)
    rules = tuned_rules(held_out_traces(train, params, progress), scene, spec, max_wrong)
    traces = movement_traces(model, [m for m in test if m.label in model.classes],
                             (params or {}).get("default"))
    return {p: run_policy(traces, rules[p], scene, spec) for p in POLICIES}, rules, traces


def assist_lopo(movements: Sequence[Movement], spec: RobotSpec = RobotSpec(),
                params: dict | None = None, max_wrong: float = MAX_WRONG_PER_100,
                progress: Progress = None) -> dict:
    """Leave one person out: per fold ``assist_fold``; the policies' scores pooled over every
    test person (``scores.compared``), the rules each fold chose, and the robot."""
    results: dict[str, list[ReachResult]] = {p: [] for p in POLICIES}
    chosen = {}
    for person, train, test, model in lopo_folds(movements, params, progress):
        got, rules, _ = assist_fold(model, train, test, spec, params, max_wrong, progress)
        for p in POLICIES:
            results[p] += got[p]
        chosen[person] = {p: describe(r) for p, r in rules.items() if r is not None}
    return assist_report(results, chosen, spec, max_wrong)


def assist_report(results: dict[str, list[ReachResult]], rules: dict, spec: RobotSpec,
                  max_wrong: float) -> dict:
    """The ``"assist"`` section of ``evaluate --json`` (docs/assist.md)."""
    return {"robot": spec.as_dict(), "max_wrong_per_100": max_wrong, "rules": rules,
            "policies": compared({p: summarise(r) for p, r in results.items()})}

