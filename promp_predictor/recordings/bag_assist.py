"""A recording with the robot in the loop, without DDS (``stream --assist``): the online path's
predictions of every pose, each policy's commitment messages made from them as the node makes
its own (``online.commitment``: ours from a forecast every ``forecast_period`` s of stamps, the
paper's from every label), and the simulated collaborator's reaches (``online.robot_loop``, the
code the robot node runs). With ``tune``, every candidate rule (``core.assist.tuning``) is run
on the same predictions and the one with the lowest task time under the wrong-commitment cap
is proposed."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

from promp_predictor.constants import NS
from promp_predictor.core.assist.policies import mean_travel, model_scene
from promp_predictor.core.assist.robot import DEFAULT_ROBOT, RobotSpec
from promp_predictor.core.assist.rules import LabelRule, ThresholdRule, describe
from promp_predictor.core.assist.scores import compared, summarise
from promp_predictor.core.assist.traces import PAPER_THRESHOLD
from promp_predictor.core.assist.tuning import MAX_WRONG_PER_100, candidates, ranked
from promp_predictor.core.model_loading import load_model
from promp_predictor.core.params import check_params
from promp_predictor.online.commitment import OnlineCommitment, commitment_rule
from promp_predictor.online.handoff import ForecastClock
from promp_predictor.online.passes import pass_starts
from promp_predictor.online.pipeline import OnlinePrediction
from promp_predictor.online.robot_loop import ONLINE_POLICIES, RobotLoop, replayed
from promp_predictor.online.segmenter import segmenter_config
from promp_predictor.recordings.bag_stream import stream_poses
from promp_predictor.recordings.bagfile import read_bag


def forecast_every(period_s: float) -> Callable[[int], bool]:
    """Which stamps get a forecast: the node's ``ForecastClock`` at ``forecast_period``, by
    the poses' stamps instead of its wall clock (one pass: ``assist_bag`` refuses more)."""
    clock, period_ns = ForecastClock(), period_s * NS

    def wants(stamp_ns: int) -> bool:
        if clock.due(stamp_ns, period_ns):
            clock.mark(stamp_ns)
            return True
        return False
    return wants


def messages_of(predictions: Sequence[OnlinePrediction], rule, classes, rate_hz: float,
                forecast_only: bool) -> list[dict]:
    """``rule``'s commitment messages over ``predictions`` as the node makes them:
    ``forecast_only`` from the predictions that carry a forecast (its arrival), else from
    every prediction."""
    commitment, out = OnlineCommitment(rule), []
    for o in predictions:
        if forecast_only and o.forecast is None:
            continue
        arrival = o.forecast.arrival if o.forecast is not None else math.nan
        out += commitment.update(o.movement_id, o.stamp_ns, o.n_points, rate_hz, classes,
                                 o.prediction, arrival)
    return out + commitment.end()


def assist_bag(bag_path: str | Path, model_path: str | Path | None, params: dict | None = None,
               pose_topic: str | None = None, spec: RobotSpec = DEFAULT_ROBOT,
               tune: bool = False, max_wrong: float = MAX_WRONG_PER_100,
               thresholds: Sequence[float] | None = None) -> dict:
    """The policies' scores on a recording (``scores.compared``, the ``false_commitments``
    made in returns, the rules used), the first reaches for ``plots.timeline`` (``timeline``,
    not JSON), and with ``tune`` the candidates' table and the proposed rule: of
    ``tuning.candidates("expected_gain")``, or with ``thresholds`` (``stream --sweep``'s) the
    threshold rule at each of them."""
    checked = check_params(dict(params or {}), "stream_bag parameters")
    path, model = load_model(model_path or checked["model_path"])
    bag = read_bag(bag_path, pose_topic)
    if not bag.poses:
        raise ValueError(f"{bag_path}: no poses to stream (topic {bag.pose_topic})")
    passes = pass_starts(bag.stamps_ns.tolist(), round(checked["max_gap"] * NS),
                         bag.counted(checked["frame_id"]))
    if len(passes) > 1:
        raise ValueError(f"{bag_path}: its stamps go back {len(passes) - 1} time(s) (played "
                         "more than once): the robot's movements are cut by stamps, one pass")
    poses = [(p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses]
    predictions, _, _ = stream_poses(iter(poses), {**checked, "threshold": PAPER_THRESHOLD},
                                     model, None,
                                     forecast_every(checked["forecast_period"]))
    scene = model_scene(model, spec)
    rules = {"first_label": LabelRule(), "commitment": commitment_rule(checked)}
    if tune:
        tried = ([ThresholdRule(float(t)) for t in thresholds] if thresholds is not None
                 else candidates("expected_gain", mean_travel(scene, spec)))
        for k, cand in enumerate(tried):
            rules[f"candidate_{k}"] = cand
    loop = RobotLoop(scene, spec, segmenter_config(checked, model.rate_hz),
                     ("reactive", *rules))
    for name, rule in rules.items():
        if rule is None:
            continue
        for message in messages_of(predictions, rule, model.classes, model.rate_hz,
                                   forecast_only=name != "first_label"):
            loop.message(name, message)
    replayed(loop, poses)
    results = loop.results
    summaries = {p: summarise(results.reaches[p]) | {
        "false_commitments": results.false_commitments[p]} for p in ("reactive", *rules)}
    out = {"bag": str(bag_path), "model": path, "robot": spec.as_dict(),
           "max_wrong_per_100": max_wrong,
           "returns": results.returns, "rests": results.rests, "unknown": results.unknown,
           "rules": {p: describe(r) for p, r in rules.items() if r is not None
                     and not p.startswith("candidate_")},
           "policies": compared({p: summaries[p] for p in ONLINE_POLICIES})}
    out["timeline"] = [(points, rate, {p: r[p] for p in ONLINE_POLICIES if p in r},
                        {p: e[p] for p in ONLINE_POLICIES if p in e})
                       for points, rate, r, e in results.kept]
    if tune:
        table = [describe(rules[p]) | summaries[p] for p in rules if p.startswith("candidate_")]
        out["tuning"] = ranked(table, max_wrong)
        out["proposed"] = {k: v for k, v in out["tuning"][0].items()
                           if k in describe(rules["candidate_0"])}
    return out

