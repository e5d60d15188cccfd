"""``evaluate --assist`` and ``stream --assist``: the robot in the loop (``core.assist``), its
policies' scores printed, in ``--json`` under ``"assist"`` and, with ``--plot``, drawn."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence

from promp_predictor.cli import progress as bars
from promp_predictor.core.dataset import Movement
from promp_predictor.core.model import MovementModel


def robot_spec(path: str | None):
    """The ``RobotSpec`` of a YAML file of its fields (None: the defaults); ValueError naming
    the file."""
    from promp_predictor.core.assist.robot import DEFAULT_ROBOT, RobotSpec

    if not path:
        return DEFAULT_ROBOT
    import yaml

    from promp_predictor.yaml_unique import safe_load_unique

    try:
        with open(path, encoding="utf-8") as f:
            values = safe_load_unique(f.read())
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: cannot read the robot file: {exc}") from None
    if not isinstance(values, dict):
        raise ValueError(f"{path}: expected a mapping of the robot's fields")
    try:
        return RobotSpec.from_dict(values.get("robot", values))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def add_robot_arguments(s: argparse.ArgumentParser) -> None:
    """--robot and --max-wrong (evaluate --assist, stream --assist)."""
    from promp_predictor.cli.arg_types import number_in
    from promp_predictor.core.assist.tuning import MAX_WRONG_PER_100

    s.add_argument("--robot", metavar="YAML",
                   help="with --assist: the simulated arm and the bench (core.assist.robot."
                        "RobotSpec's fields; default: a Franka Panda's limits, docs/assist.md)")
    s.add_argument("--max-wrong", type=number_in(0.0, 100.0), default=MAX_WRONG_PER_100,
                   metavar="N", help="with --assist: the tuning keeps at most N wrong "
                   f"commitments per 100 reaches (default {MAX_WRONG_PER_100:g})")


def add_assist_arguments(s: argparse.ArgumentParser) -> None:
    """evaluate's --assist."""
    s.add_argument("--assist", action="store_true",
                   help="also simulate a robot that brings the part to the target, acting on "
                        "the predictions: reactive, the paper's rule and ours side by side "
                        "(docs/assist.md); the rules tuned on the training persons")
    add_robot_arguments(s)


def check_assist_options(args) -> None:
    from promp_predictor.cli.recording_commands import only_with

    if not args.assist:
        only_with((("--robot", bool(args.robot)),), "--assist", f"{args.command}: ")
    elif getattr(args, "unknown", None):
        raise ValueError("evaluate: --assist does not go with --unknown")


def evaluate_assist(args, movements: Sequence[Movement], params: dict,
                    say: Callable[[str], None], adapt, folds=None,
                    model: MovementModel | None = None,
                    train: Sequence[Movement] | None = None, title: str = "") -> dict:
    """The policies' scores (of the lopo ``folds``, or of ``model`` learnt from ``train``),
    printed; the JSON section (``evaluation.assist_folds``)."""
    from promp_predictor.core.assist.evaluation import assist_folds
    from promp_predictor.core.assist.report import format_assist

    spec = robot_spec(args.robot)
    if folds is None:
        folds = [("test", list(train or []), list(movements), model)]
        if not train:
            say("assist: no --train to tune the rules on: the paper's rule and the "
                "defaults")
    say("assist: the robot in the loop, rules tuned on each fold's training persons")
    with bars.bar(len(movements), "assist", "movements", args.quiet) as advance:
        report = assist_folds(folds, spec, params, args.max_wrong, say, adapt, advance)
    print("\n" + format_assist(report, f"{title}: the robot in the loop"))
    if "unadapted" in report:
        base = {**report, **report["unadapted"], "rules": {}}
        print("\n" + format_assist(base, f"{title}: unadapted (the same scored movements)"))
    return report


def assist_pictures(report: dict, plot_png: str, title: str,
                    say: Callable[[str], None]) -> None:
    """``P_assist_lead.png`` beside ``plot_png``: lead time against wrong commitments, a
    curve per tuned policy over its rule's parameters (on the scored persons: the picture
    only), the point of each policy as tuned on the training persons marked."""
    from pathlib import Path

    from promp_predictor.core.assist.plots import lead_vs_wrong

    path = Path(plot_png)
    out = path.with_name(f"{path.stem}_assist_lead.png")
    scored = {p: s for p, s in report["policies"].items() if s.get("reaches")}
    curves = dict(report.get("curves") or {})  # the tuned policies': a curve and their point
    points = {p: [s] for p, s in scored.items() if p not in curves}
    lead_vs_wrong(out, points | curves, tuned={p: scored[p] for p in curves if p in scored},
                  title=title)
    say(f"wrote {out}")


def add_stream_assist_arguments(s: argparse.ArgumentParser) -> None:
    """stream's --assist and --tune."""
    s.add_argument("--assist", action="store_true",
                   help="simulate the robot that brings the part, acting on what the node "
                        "would publish: reactive, the paper's rule (the first label) and the "
                        "commitment (the commitment_* parameters), side by side")
    s.add_argument("--tune", action="store_true",
                   help="with --assist: try every commitment rule of the tuning's grid on "
                        "the recording and propose the one with the lowest task time under "
                        "--max-wrong (--write-params writes it)")
    add_robot_arguments(s)


def check_stream_assist_options(args) -> None:
    from promp_predictor.cli.recording_commands import only_with

    if not args.assist:
        only_with((("--tune", args.tune), ("--robot", bool(args.robot))), "--assist",
                  "stream: ")
    elif args.forecast:
        raise ValueError("stream: --assist does not go with --forecast")
    elif args.sweep and args.tune:
        raise ValueError("stream: --sweep --assist tunes the threshold rule by the task; "
                         "--tune tunes ours: one or the other")


def stream_assist(args, params: dict) -> None:
    """stream --assist [--tune]: the policies on a recording, and the proposed rule."""
    from promp_predictor.core.assist.report import format_assist
    from promp_predictor.core.dataset import atomic_write_json
    from promp_predictor.recordings.bag_assist import assist_bag

    report = assist_bag(args.bag, args.model, params, args.topic, robot_spec(args.robot),
                        args.tune, args.max_wrong)
    print(format_assist(report, f"{args.bag}: the robot in the loop"))
    print(f"({report['returns']} returns and {report['rests']} rests between the reaches, and "
          f"{report['unknown']} reaches for a target the model does not know; a commitment "
          "there is a false one)")
    if args.tune:
        print("\n" + format_tuning(report["tuning"], args.max_wrong))
    timeline = report.pop("timeline")
    if args.json:
        atomic_write_json(args.json, report)
    if args.plot:
        from pathlib import Path

        from promp_predictor.core.assist.plots import lead_vs_wrong
        from promp_predictor.core.assist.plots import timeline as draw_timeline
        from promp_predictor.core.assist.policies import model_scene
        from promp_predictor.core.model_loading import load_model

        name = Path(args.bag).name
        out = Path(args.plot) / "assist_lead.png"
        curves = {p: [s] for p, s in report["policies"].items() if s.get("reaches")}
        if args.tune:
            curves["commitment (candidates)"] = report["tuning"]
        lead_vs_wrong(out, curves, title=f"{name}: the robot in the loop")
        print(f"wrote {out}")
        if timeline:
            _, model = load_model(report["model"])
            path = draw_timeline(Path(args.plot) / "assist_timeline.png", timeline,
                                 model_scene(model, robot_spec(args.robot)),
                                 title=f"{name}: the first reaches, and the first wrong "
                                       "commitments")
            print(f"wrote {path}")
    if args.write_params:
        write_commitment(args.write_params, report["proposed"])


def write_commitment(path: str, rule: dict) -> None:
    """Write ``rule`` (a description) into the parameter file as ``commitment_*``."""
    from promp_predictor.online.sweep import write_parameters

    values = commitment_parameters(rule)
    write_parameters(path, values)
    shown = ", ".join(f"{k} {v}" for k, v in values.items())
    print(f"wrote {shown} into {path}")


def sweep_by_task(args, params: dict) -> dict:
    """stream --sweep --assist: the robot on the recording with the threshold rule at each of
    the sweep's thresholds; the table, and the rule with the lowest task time under
    --max-wrong (returned)."""
    from promp_predictor.recordings.bag_assist import assist_bag

    report = assist_bag(args.bag, args.model, params, args.topic, robot_spec(args.robot),
                        True, args.max_wrong, thresholds=args.sweep)
    table = [["threshold", "task s", "robot idle s", "lead s", "wrong /100", "false"]]
    for r in report["tuning"]:
        table.append([f"{r['threshold']:g}", f"{r['task_s']:.1f}", f"{r['idle_s']:.1f}",
                      f"{r['lead_median_s']:.2f}", f"{r['wrong_per_100']:.1f}",
                      str(r.get("false_commitments", 0))])
    from promp_predictor.core.tables import format_rows

    best = report["proposed"]
    print("\nby the robot's task (stream --assist: the part brought to the target, "
          f"{report['policies']['reactive']['reaches']} reaches), best first\n"
          + format_rows(table) + f"\nproposed by the task: commitment_rule threshold, "
          f"commitment_threshold {best['threshold']:g} ("
          + why_proposed(report["tuning"][0], args.max_wrong) + ")")
    return best


def why_proposed(row: dict, max_wrong: float) -> str:
    """Why the tuning's first row is the one proposed."""
    if row["wrong_per_100"] <= max_wrong + 1e-9:
        return f"the lowest task time with at most {max_wrong:g} wrong commitments per 100 reaches"
    return (f"none has at most {max_wrong:g} wrong commitments per 100 reaches: the fewest "
            f"wrong, {row['wrong_per_100']:.1f}, then the lowest task time")


def commitment_parameters(rule: dict) -> dict:
    """The node's ``commitment_*`` parameters of a rule's description."""
    out = {"commitment_rule": rule["rule"]}
    for key, value in rule.items():
        if key != "rule":
            out[f"commitment_{key}"] = float(round(value, 6))
    return out


def format_tuning(rows: Sequence[dict], max_wrong: float, top: int = 8) -> str:
    """The best ``top`` candidates of the tuning, and the one proposed."""
    from promp_predictor.core.tables import format_rows

    table = [["price s", "hold s", "retract below", "task s", "lead s", "wrong /100"]]
    for r in rows[:top]:
        table.append([f"{r['price']:g}", f"{r['hold']:g}", f"{r['retract_below']:g}",
                      f"{r['task_s']:.1f}", f"{r['lead_median_s']:.2f}",
                      f"{r['wrong_per_100']:.1f}"])
    return (f"tuning: {len(rows)} candidates, the lowest task time with at most "
            f"{max_wrong:g} wrong commitments per 100 reaches first\n" + format_rows(table)
            + f"\nproposed: the first ({why_proposed(rows[0], max_wrong)})")


def robot_beside(args, domain_id: int):
    """replay --assist: the robot node, started in ``domain_id`` before the replay, with the
    node's model and the segmentation and robot parameters of ``--params`` / ``--robot``."""
    from promp_predictor.online.param_file import load_params
    from promp_predictor.online.segmenter import SEGMENTER_PARAMS
    from promp_predictor.ros.assist import RobotBeside

    if args.passes > 1:
        raise ValueError("replay --assist: one pass (the robot's movements are cut by stamps)")
    params = load_params(args.params) if args.params else {}
    values = {k: v for k, v in params.items() if k in SEGMENTER_PARAMS}
    values |= {f"robot.{k}": v for k, v in robot_spec(args.robot).as_dict().items()
               if k != "arm"}
    return RobotBeside(domain_id, args.model or params.get("model_path") or None, values,
                       until_idle_s=max(2.0, 2.0 / args.rate))


def replay_assist(args, robot, report: dict) -> None:
    """Print (and add to ``--json``) the robot node's summary once the replay is over."""
    from promp_predictor.core.assist.report import format_assist
    from promp_predictor.core.dataset import atomic_write_json

    summary = robot.summary()
    print("\n" + format_assist(summary, f"{args.bag}: the robot node over DDS"))
    print(f"({summary.get('returns', 0)} returns and {summary.get('rests', 0)} rests between "
          f"the reaches, {summary.get('unknown', 0)} reaches for an unknown target)")
    if args.json:
        import json

        with open(args.json, encoding="utf-8") as f:
            written = json.load(f)
        atomic_write_json(args.json, {**written, "assist": summary})
