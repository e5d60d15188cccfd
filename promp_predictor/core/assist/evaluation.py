"""The robot in the loop offline (``evaluate --assist``): every policy on a test set's traces,
the rules' parameters tuned on the training data's held-out folds (by person: leave one
training person out; one training person: folds of its movements, as the calibration's), never
on the person tested."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from promp_predictor.core.adapted_evaluation import AdaptSpec, each_adapted
from promp_predictor.core.assist.policies import (
    METHOD_OF,
    PAPER_RULE,
    POLICIES,
    mean_travel,
    model_scene,
    run_policy,
)
from promp_predictor.core.assist.robot import DEFAULT_ROBOT, RobotSpec, Scene
from promp_predictor.core.assist.rules import ExpectedGainRule, ThresholdRule, describe
from promp_predictor.core.assist.scores import compared, summarise
from promp_predictor.core.assist.simulation import ReachResult
from promp_predictor.core.assist.traces import Trace, movement_traces
from promp_predictor.core.assist.tuning import MAX_WRONG_PER_100, candidates, tune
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
    return {"reactive": None, "paper": PAPER_RULE, "first_label": PAPER_RULE,
            "threshold": threshold, "commitment": commitment}


def assist_fold(model: MovementModel, train: Sequence[Movement] | None,
                test: Sequence[Movement], spec: RobotSpec, params: dict | None = None,
                max_wrong: float = MAX_WRONG_PER_100, progress: Progress = None,
                adapt: AdaptSpec | None = None) -> dict:
    """One fold: the rules tuned on ``train``'s held-out traces (without ``train``: the
    paper's and the default rules, untuned), then each policy's reaches on ``test``'s traces
    by ``model`` (trained on ``train``). With ``adapt``, the model adapted to each test person
    first (``adapted_evaluation.each_adapted``), and the base model's on the same scored
    movements too. A dict: ``results`` (policy: reaches), ``unadapted`` (the same, or None),
    ``rules`` (policy: rule), ``traces`` (the scored ones)."""
    scene = model_scene(model, spec)
    if train:
        rules = tuned_rules(held_out_traces(train, params, progress), scene, spec, max_wrong)
    else:
        rules = default_rules(scene, spec)
    if adapt is None:
        traces = policy_traces(model, test, params)
        return {"results": _run(traces, rules, scene, spec), "unadapted": None,
                "rules": rules, "traces": traces["default"],
                "curves": curve_results(traces["default"], scene, spec)}
    traces: dict[str, list[Trace]] = {}
    base: dict[str, list[Trace]] = {}
    for _person, scored, adapted, _more, _info in each_adapted(model, test, adapt):
        for name, got in policy_traces(adapted, scored, params).items():
            traces.setdefault(name, []).extend(got)
        for name, got in policy_traces(model, scored, params).items():
            base.setdefault(name, []).extend(got)
    return {"results": _run(traces, rules, scene, spec),
            "unadapted": _run(base, rules, scene, spec), "rules": rules,
            "traces": traces["default"], "curves": curve_results(traces["default"], scene, spec)}


CURVES = {"threshold": "threshold", "commitment": "expected_gain"}  # policy: its rule's grid


def curve_results(traces: Sequence[Trace], scene: Scene, spec: RobotSpec
                  ) -> dict[str, dict[tuple, list[ReachResult]]]:
    """For the picture of lead against wrong commitments (never for a choice): every candidate
    of the tuned policies' grids on the scored traces, keyed by its parameters (without the
    scene's ``travel``)."""
    travel = mean_travel(scene, spec)
    out: dict[str, dict[tuple, list[ReachResult]]] = {}
    for policy, rule in CURVES.items():
        for cand in candidates(rule, travel):
            key = tuple(sorted((k, v) for k, v in describe(cand).items() if k != "travel"))
            out.setdefault(policy, {})[key] = run_policy(traces, cand, scene, spec)
    return out


def default_rules(scene: Scene, spec: RobotSpec) -> dict[str, object]:
    """Without training data to tune on: the threshold rule at the paper's 0.8 and the
    expected-gain rule's defaults (its ``travel`` the scene's)."""
    return {"reactive": None, "paper": PAPER_RULE, "first_label": PAPER_RULE,
            "threshold": ThresholdRule(),
            "commitment": ExpectedGainRule(travel=mean_travel(scene, spec))}


def policy_traces(model: MovementModel, movements: Sequence[Movement],
                  params: dict | None) -> dict[str, list[Trace]]:
    """The traces each method's policies act on (``policies.METHOD_OF``), by method name."""
    kept = [m for m in movements if m.label in model.classes]
    return {name: movement_traces(model, kept, (params or {}).get(name), method=name)
            for name in {"default", *METHOD_OF.values()}}


def _run(traces: dict[str, list[Trace]], rules: dict, scene: Scene, spec: RobotSpec
         ) -> dict[str, list[ReachResult]]:
    return {p: run_policy(traces[METHOD_OF.get(p, "default")], rules[p], scene, spec)
            for p in POLICIES}


def assist_folds(folds: Iterable[tuple[str, list[Movement], list[Movement], MovementModel]],
                 spec: RobotSpec = DEFAULT_ROBOT, params: dict | None = None,
                 max_wrong: float = MAX_WRONG_PER_100, progress: Progress = None,
                 adapt: AdaptSpec | None = None,
                 advance: Callable[[int], None] | None = None) -> dict:
    """``assist_fold`` of each fold (``evaluate.lopo_folds``'), pooled over every test person
    (``assist_report``); ``advance(k)`` told of each fold's k test movements."""
    results: dict[str, list[ReachResult]] = {p: [] for p in POLICIES}
    unadapted: dict[str, list[ReachResult]] = {p: [] for p in POLICIES}
    chosen = {}
    curves: dict[str, dict[tuple, list[ReachResult]]] = {}
    for person, train, test, model in folds:
        got = assist_fold(model, train, test, spec, params, max_wrong, progress, adapt)
        for policy, by_key in got["curves"].items():
            for key, reaches in by_key.items():
                curves.setdefault(policy, {}).setdefault(key, []).extend(reaches)
        for p in POLICIES:
            results[p] += got["results"][p]
            if got["unadapted"] is not None:
                unadapted[p] += got["unadapted"][p]
        chosen[person] = {p: describe(r) for p, r in got["rules"].items() if r is not None}
        if advance is not None:
            advance(len(test))
    report = assist_report(results, chosen, spec, max_wrong)
    report["curves"] = {policy: [dict(key) | summarise(r) for key, r in by_key.items()]
                        for policy, by_key in curves.items()}
    if adapt is not None:
        report["unadapted"] = {"policies": compared({p: summarise(r)
                                                     for p, r in unadapted.items()})}
    return report


def assist_lopo(movements: Sequence[Movement], spec: RobotSpec = DEFAULT_ROBOT,
                params: dict | None = None, max_wrong: float = MAX_WRONG_PER_100,
                progress: Progress = None, adapt: AdaptSpec | None = None) -> dict:
    """Leave one person out (``assist_folds`` of ``evaluate.lopo_folds``)."""
    return assist_folds(lopo_folds(movements, params, progress), spec, params, max_wrong,
                        progress, adapt)


def assist_report(results: dict[str, list[ReachResult]], rules: dict, spec: RobotSpec,
                  max_wrong: float) -> dict:
    """The ``"assist"`` section of ``evaluate --json`` (docs/assist.md)."""
    return {"robot": spec.as_dict(), "max_wrong_per_100": max_wrong, "rules": rules,
            "policies": compared({p: summarise(r) for p, r in results.items()})}

