"""The ``promp-predictor`` command: synth, train, evaluate, plot, extract, label, stream, replay,
bench, soak, build-demo-model, demo and doctor."""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from promp_predictor.cli import assist_commands as ac
from promp_predictor.cli import doctor_command as dc
from promp_predictor.cli import forecast_commands as fc
from promp_predictor.cli import recording_commands as rec
from promp_predictor.cli.arg_types import (
    fraction_list,
    number_in,
    png_path,
    rate_list,
    sample_rate,
    whole_number,
)
from promp_predictor.cli.progress import say as progress
from promp_predictor.core.calibration import UNCALIBRATED
from promp_predictor.core.dataset import DatasetError, Movement, atomic_write_json, load_dataset
from promp_predictor.core.library_warnings import library_warnings_to
from promp_predictor.core.model import ModelError, MovementModel, check_model_output, sensor_rate
from promp_predictor.core.promp import MAX_BASIS, MIN_BASIS
from promp_predictor.core.training import train_model


class CommandError(Exception):
    """A failure to report as one line and exit code 1."""


def _replay_error() -> type[Exception]:
    """replay.ReplayError (replay, bench --e2e and demo raise it) if that module was imported;
    the other commands never import it."""
    module = sys.modules.get("promp_predictor.ros.replay")
    return module.ReplayError if module else CommandError


def method_params(text: str) -> dict[str, dict]:
    """An argparse type: ``--params``, a JSON object of method name -> object of parameters,
    each a parameter that the method takes, with a value its constructor accepts."""
    import inspect

    from promp_predictor.core.methods import METHODS
    from promp_predictor.core.reference import REFERENCE_METHODS

    try:
        params = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from None
    if not isinstance(params, dict):
        raise argparse.ArgumentTypeError(
            f'must be a JSON object of method -> parameters, e.g. {{"default": {{...}}}}, '
            f"got {text!r}")
    for name, values in params.items():
        if name in REFERENCE_METHODS:
            raise argparse.ArgumentTypeError(f"method {name!r} takes no parameters")
        if name not in METHODS:
            raise argparse.ArgumentTypeError(
                f"unknown method {name!r}; choose from {', '.join(METHODS)}")
        if not isinstance(values, dict):
            raise argparse.ArgumentTypeError(f"{name}: parameters must be a JSON object, "
                                             f"got {values!r}")
        known = [k for k in inspect.signature(METHODS[name]).parameters if k != "self"]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise argparse.ArgumentTypeError(
                f"{name}: unknown parameter(s) {', '.join(unknown)}; it takes "
                f"{', '.join(known)}")
        try:  # the constructor checks every value; nothing is read or fitted yet
            METHODS[name](**values)
        except (TypeError, ValueError) as exc:
            raise argparse.ArgumentTypeError(f"{name}: {exc}") from None
    return params


def domain_id(text: str) -> int:
    """An argparse type: a DDS domain, 0 to 232."""
    if not text.strip().isdigit() or int(text) > 232:
        raise argparse.ArgumentTypeError(f"must be 0 to 232, got {text!r}")
    return int(text)


def add_domain_id(parser: argparse.ArgumentParser) -> None:
    """``--domain-id``: the DDS domain of the node and the client."""
    parser.add_argument("--domain-id", type=domain_id, metavar="0..232",
                        help="ROS_DOMAIN_ID of the run (default: 100 + pid %% 100)")


def parse_methods(text: str) -> list[str]:
    from promp_predictor.core.methods import METHODS
    from promp_predictor.core.reference import REFERENCE_METHODS

    known = [*METHODS, *REFERENCE_METHODS]
    names = [v.strip() for v in text.split(",") if v.strip()]
    unknown = [n for n in names if n not in known]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"--methods: unknown {', '.join(unknown) or '(none)'}; choose from "
            f"{', '.join(known)}"
        )
    return names


# ----- subcommands -----
def cmd_synth(args) -> None:
    from promp_predictor.core import synth

    if args.bag:
        rec.synth_bag(args)
        return
    if not args.out:
        raise CommandError("synth: give OUT (a folder for the datasets) or --bag BAG")
    rec.check_synth_sets(args)
    progress(f"generating synthetic sets (seed {args.seed}) into {args.out}")
    folders = synth.write_sets(args.out, args.seed, force=args.force)
    for name, folder in folders.items():
        count = sum(1 for _ in folder.rglob("*.csv"))
        print(f"{name}: {count} movements in {folder}")


def cmd_train(args) -> None:
    check_model_output(args.output, args.force)  # before minutes of training, not after
    movements = load_dataset(args.dataset)
    progress(f"learning from {len(movements)} movements of {args.dataset}")
    meta = {"dataset": str(args.dataset), "movements": len(movements)}
    model = train_model(movements, rate_hz=args.rate, n_basis=args.n_basis, metadata=meta)
    model.save(args.output, force=args.force)
    print(f"wrote {args.output}: classes {', '.join(model.classes)}, {model.n_basis} basis "
          f"functions, template {model.template_len} samples")
    rates = recording_rates(movements)
    if rates is not None:
        (slow, slow_hz), (fast, fast_hz) = rates
        print(f"warning: recordings at {slow_hz:.3g} Hz ({slow.source}) and {fast_hz:.3g} Hz "
              f"({fast.source}); the model takes them as recorded at "
              f"{model.sensor_rate_hz or model.rate_hz:.3g} Hz: learn from one sensor's")
    if model.samples_per_frame > 1.0:
        frames = model.calibration.get("samples_per_frame")
        how = ("every sample counts (no calibration)" if frames is None else
               f"each frame counts once ({frames:.3g} samples)" if frames > 1.0 else
               "every sample counts, weighed by the folds of several persons")
        print(f"recorded at {model.sensor_rate_hz:.3g} Hz, learned at {model.rate_hz:g} Hz: "
              f"{how}")
    cal = model.calibration
    if cal:
        print(f"calibration ({cal['scheme']}, {cal['predictions']} held-out predictions): "
              f"temperature {temperature_text(cal)}, goal weight {cal['goal_weight']:g}, "
              f"near weight {cal.get('near_weight', 0.0):g} (power {cal.get('near_power', 0.0):g})")
    else:
        print(f"warning: {UNCALIBRATED}")


def recording_rates(movements: Sequence[Movement]
                    ) -> tuple[tuple[Movement, float], tuple[Movement, float]] | None:
    """The slowest and the fastest recording, with their rates (Hz), where those differ by more
    than ``RATE_SPREAD`` times; else None."""
    rated = [(m, r) for m in movements if (r := sensor_rate([m])) is not None]
    if not rated:
        return None
    slow, fast = min(rated, key=lambda mr: mr[1]), max(rated, key=lambda mr: mr[1])
    return (slow, fast) if fast[1] > RATE_SPREAD * slow[1] else None


RATE_SPREAD = 1.5  # recordings whose rates differ more than this come from different sensors


def temperature_text(calibration: dict) -> str:
    """``T`` or ``T_0 -> T_1`` (at the start, at an end point) when they differ."""
    start = calibration["temperature"]
    end = calibration.get("temperature_end", start)
    return f"{start:.3g}" if end == start else f"{start:.3g} -> {end:.3g}"


def evaluate_unknown_classes(args, params: dict) -> None:
    """``evaluate --unknown``: models trained without those classes (``core.unknown``)."""
    from promp_predictor.core.unknown import evaluate_unknown, format_unknown

    if args.model or not (args.lopo or args.train):
        raise CommandError("evaluate --unknown trains the models itself: give --lopo (each "
                           "fold's training persons) or --train DATASET, not --model")
    test = load_dataset(args.dataset)
    train = test if args.lopo else load_dataset(args.train)
    unknown = [c.strip() for c in args.unknown.split(",") if c.strip()]
    known = {m.label for m in train} - set(unknown)
    if not unknown or len(known) < 2:
        raise CommandError(f"evaluate --unknown {args.unknown}: leave at least two known "
                           f"classes of {', '.join(sorted({m.label for m in train}))}")
    say = (lambda _m: None) if args.quiet else progress
    results = evaluate_unknown(train, test, unknown, args.methods, args.fractions, params,
                               args.jobs, args.lopo, say)
    print(format_unknown(results, unknown))
    if args.json:
        atomic_write_json(args.json, {"dataset": str(args.dataset), "unknown": unknown,
                                      "lopo": bool(args.lopo), "results": results})
        say(f"wrote {args.json}")


def cmd_evaluate(args) -> None:
    from promp_predictor.core import evaluate, tables

    params = dict(args.params or {})
    if args.threshold is not None:
        for name in args.methods:
            params.setdefault(name, {})["threshold"] = args.threshold
    fc.check_forecast_options(args)
    ac.check_assist_options(args)
    if args.unknown:
        evaluate_unknown_classes(args, params)
        return
    if args.lopo and (args.model or args.train):
        raise CommandError("evaluate: --lopo trains a model of each fold's training persons: "
                           "--model and --train are for an evaluation without it")
    movements = load_dataset(args.dataset)
    say = (lambda _m: None) if args.quiet else progress
    total = len(movements) * len(args.methods)
    adapt = adapt_spec(args)
    learnt: dict = {}  # what the forecasts are of: the folds, or the model and its training set
    if args.lopo:
        say(f"leave-one-person-out over {len(movements)} movements")
        folds = evaluate.lopo_folds(movements, params, say)
        if args.forecast:  # the forecasts of the same fold models, trained once
            folds, learnt["folds"] = itertools.tee(folds)
        if args.assist:  # and the robot on them
            folds, learnt["assist_folds"] = itertools.tee(folds)
        with rec.bars.bar(total, "evaluate", "movements", args.quiet) as advance:
            results = evaluate.leave_one_person_out(movements, args.methods, args.fractions,
                                                    params, jobs=args.jobs, progress=say,
                                                    advance=advance, adapt=adapt, folds=folds)
        title = f"{args.dataset}: leave-one-person-out"
    else:
        results, title, learnt = _evaluate_model(args, movements, params, say, total, adapt)
    extra: dict = {}
    if adapt is not None:
        results, unadapted, info = results
        extra = adapted_report(adapt, unadapted, info, title)
        title += f", adapted ({adapt.per_class} per class, {adapt.labels} labels)"
    calibration = {name: evaluate.pooled_calibration(r) for name, r in results.items()}
    print(tables.report(results, title))
    print("\n" + tables.calibration_table(results, calibration))
    if args.forecast:
        extra["forecast"] = fc.evaluate_forecasts(
            args, movements, params, say, adapt, title=title,
            **{k: v for k, v in learnt.items() if k != "assist_folds"})
    if args.assist:
        extra["assist"] = ac.evaluate_assist(
            args, movements, params, say, adapt, title=title,
            **{("folds" if k == "assist_folds" else k): v for k, v in learnt.items()
               if k != "folds"})
    if args.json:
        atomic_write_json(args.json, {"dataset": str(args.dataset),
                                      "fractions": [float(f) for f in args.fractions],
                                      "calibration": calibration, "results": results, **extra})
        say(f"wrote {args.json}")
    if args.plot:
        _evaluate_pictures(args, results, extra, title, say)


def _evaluate_pictures(args, results: dict, extra: dict, title: str, say) -> None:
    """evaluate --plot: accuracy, reliability, and the forecasts' and the robot's pictures."""
    from promp_predictor.core.plots import plot_accuracy, plot_reliability, reliability_path

    plot_accuracy(results, args.plot, title)
    plot_reliability(results, reliability_path(args.plot), title)
    say(f"wrote {args.plot} and {reliability_path(args.plot)}")
    if args.forecast:
        fc.forecast_pictures(extra["forecast"], args.plot, title, say)
    if args.assist:
        ac.assist_pictures(extra["assist"], args.plot, title, say)


def _evaluate_model(args, movements, params, say, total, adapt):
    """evaluate with --model (not --lopo): the results, the title, and the model and training
    movements (None without --train) the forecasts are of."""
    from promp_predictor.core import evaluate

    if not args.model:
        raise CommandError("evaluate: --model MODEL is required (or --lopo)")
    model = MovementModel.load(args.model)
    labels = {m.label for m in movements}
    unknown = sorted(labels - set(model.classes))
    if len(unknown) == len(labels):
        raise CommandError(f"{args.dataset}: none of its classes ({', '.join(unknown)}) "
                           f"is in the model {args.model} ({', '.join(model.classes)})")
    if unknown:
        from promp_predictor.online.report import unknown_classes_warning

        print(unknown_classes_warning(unknown, model.classes, str(args.dataset)),
              file=sys.stderr)
    train = load_dataset(args.train) if args.train else None
    with rec.bars.bar(total, "evaluate", "movements", args.quiet) as advance:
        if adapt is None:
            results = evaluate.evaluate(model, movements, args.methods, args.fractions,
                                        params, jobs=args.jobs, progress=say, train=train,
                                        advance=advance)
        else:
            from promp_predictor.core.evaluate import evaluate_adapted

            results = evaluate_adapted(model, movements, args.methods, adapt,
                                       args.fractions, params, args.jobs, train, advance)
    return results, f"{args.dataset} with model {args.model}", {"model": model, "train": train}


def add_adapt_arguments(s) -> None:
    """evaluate's --adapt-* options (docs/adaptation.md)."""
    s.add_argument("--adapt-per-class", type=whole_number(0, 1000), metavar="N",
                   help="adapt the model to each test person with N of their movements per "
                        "class (seeded order), score the rest (docs/adaptation.md)")
    s.add_argument("--adapt-labels", choices=("self", "true"), default="self",
                   help="label the adaptation movements as the node does (self: its own "
                        "prediction at the end, >= 0.95) or with the known label (true)")
    s.add_argument("--adapt-wrong", type=number_in(0.0, 1.0), default=0.0, metavar="SHARE",
                   help="replace this share of the adaptation labels by a wrong class (a fault)")
    s.add_argument("--adapt-seed", type=whole_number(0, 2**31), default=0,
                   help="seed of the adaptation order (default 0)")


def adapt_spec(args):
    """The ``AdaptSpec`` of evaluate's --adapt-* options, or None without --adapt-per-class."""
    if args.adapt_per_class is None:
        if args.adapt_labels != "self" or args.adapt_wrong:
            raise CommandError("evaluate: --adapt-labels and --adapt-wrong need "
                               "--adapt-per-class N")
        return None
    from promp_predictor.core.adapted_evaluation import AdaptSpec

    return AdaptSpec(args.adapt_per_class, args.adapt_labels, args.adapt_wrong, args.adapt_seed)


def adapted_report(adapt, unadapted: dict, info: dict, title: str) -> dict:
    """Print the base model's table on the same scored movements and what was adapted on; the
    JSON fields of an adapted evaluation."""
    from promp_predictor.core import evaluate, tables

    print(tables.report(unadapted, f"{title}, unadapted (the same scored movements)"))
    for person, record in info.items():
        print(f"adapted to {person}: {record['used']} of {record['offered']} movements "
              f"({record['correct_labels']} correctly labelled; {record['reasons']})")
    print()
    return {"results_unadapted": unadapted,
            "calibration_unadapted": {n: evaluate.pooled_calibration(r)
                                      for n, r in unadapted.items()},
            "adaptation": {"per_class": adapt.per_class, "labels": adapt.labels,
                           "wrong": adapt.wrong, "seed": adapt.seed, "persons": info}}


def cmd_plot(args) -> None:
    from promp_predictor.core.plots import plot_dtw_rescaling, plot_promps

    model = MovementModel.load(args.model)
    out = Path(args.out)
    for path in (plot_promps(model, out / "promps.png"),
                 plot_dtw_rescaling(model, out / "dtw_rescaling.png")):
        print(f"wrote {path}")


def _online_output(report: dict, args) -> None:
    from promp_predictor.online.report import format_online_report, unknown_classes_warning

    unknown = report.get("unknown_classes") or []
    if unknown:
        known = [c for c in report["classes"] if c not in unknown]
        print(unknown_classes_warning(unknown, known, args.bag), file=sys.stderr)
    print(format_online_report(report))
    if "second_half" in report:
        late = report["second_half"]
        print(f"second half ({late['movements']} movements): first correct "
              f"{late['first_correct']}, decision fraction {late['decision_fraction']}")
    if "adaptation" in report:
        print(f"adaptation: {report['adaptation']}")
    if "forecast" in report:
        from promp_predictor.online.forecast_scoring import format_forecast_scores

        print("\n" + format_forecast_scores(report["forecast"]))
    if args.json:
        keys = ("classes", "movements", "predictions", "confusion", "first_correct",
                "last_correct", "accuracy", "precision", "decision_fraction", "latency_ms",
                "method", "threshold", "counts", "replay", "passes",
                "unknown_classes", "false_alarms", "precision_published", "second_half",
                "adaptation", "forecast")  # stream: no replay;
        # passes: a replay whose stamps went back in time (played twice, --passes)
        atomic_write_json(args.json, {k: report[k] for k in keys if k in report})
        progress(f"wrote {args.json}")


def _params(args) -> dict:
    from promp_predictor.online.param_file import load_params

    params = load_params(args.params) if args.params else {}
    if getattr(args, "method", None):
        params["method"] = args.method
    return params


def cmd_stream(args) -> None:
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.recordings.bag_stream import stream_bag

    if not args.sweep:
        rec.only_with((("--min-precision", args.min_precision is not None),), "--sweep",
                      "stream: ")
        if not (args.assist and args.tune):
            rec.only_with((("--write-params", bool(args.write_params)),),
                          "--sweep or --assist --tune", "stream: ")
    params = _params(args)
    ac.check_stream_assist_options(args)
    if args.assist and not args.sweep:
        ac.stream_assist(args, params)
        return
    if args.sweep:
        if args.forecast:
            raise CommandError("stream: --forecast does not go with --sweep")
        rec.cmd_sweep(args, params)
        if args.assist:  # the same thresholds by the robot's task
            task = ac.sweep_by_task(args, params)
            if args.write_params:
                ac.write_commitment(args.write_params, task)
        return
    trace = OnlineTrace() if args.plot else None
    report = rec.run_online(args, lambda tr, adv: stream_bag(
        args.bag, args.model, params, args.topic, tr, adv, forecast=args.forecast), trace)
    _online_output(report, args)
    if args.plot:
        rec.online_pictures(args, report, trace)


def cmd_replay(args) -> None:
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.ros.replay import format_replay_summary, replay_bag
    from promp_predictor.ros.ros_env import default_domain_id

    domain = default_domain_id() if args.domain_id is None else args.domain_id
    robot = ac.robot_beside(args, domain) if args.assist else None
    trace = OnlineTrace() if args.plot else None
    report = rec.run_online(args, lambda tr, adv: replay_bag(
        args.bag, model_path=args.model, params_path=args.params, rate=args.rate,
        method=args.method, pose_topic=args.topic, trace=tr, advance=adv,
        domain_id=domain, passes=args.passes, forecast=args.forecast,
        clock_hz=args.clock), trace)
    _online_output(report, args)
    print("\n" + format_replay_summary(report))
    if robot is not None:
        ac.replay_assist(args, robot, report)
    if args.plot:
        rec.online_pictures(args, report, trace)


def _bench_options(args) -> None:
    """Refuse the options a bench of this kind would ignore."""
    given = {o: on for o, on in (
        ("--method", args.method), ("--bag", args.bag), ("--model", args.model),
        ("--topic", args.topic), ("--params", args.params),
        ("--rate-hz", args.rate_hz is not None),
        ("--duration", args.duration is not None), ("--domain-id", args.domain_id is not None),
        ("--quick", args.quick), ("--wrists", args.wrists is not None)) if on}
    kinds = ((not args.e2e, [o for o in given if o != "--quick"], "--e2e"),
             (args.e2e and bool(args.bag), ["--rate-hz", "--duration", "--quick", "--wrists"],
              "--e2e without --bag"),
             (args.e2e and not args.bag, ["--topic"], "--e2e --bag"))
    for applies, options, kind in kinds:
        if applies:
            rec.only_with(((o, o in given) for o in options), kind, "bench: ")
    if args.wrists and len(args.rate_hz or ()) > 1:
        raise ValueError("bench: --wrists takes one --rate-hz (each wrist's stream)")


def _bench_wrists(args) -> dict:
    """``bench --e2e --wrists 2``: its table printed, its results."""
    from promp_predictor.ros.bench_wrists import format_wrists, run_wrists

    results = run_wrists(args.duration or (15.0 if args.quick else 60.0),
                         rate_hz=(args.rate_hz or (100.0,))[0], method=args.method,
                         progress=progress, domain_id=args.domain_id, model_path=args.model,
                         params_path=args.params)
    print(format_wrists(results))
    return results


def cmd_bench(args) -> None:
    from promp_predictor.ros import bench

    _bench_options(args)
    if args.wrists:
        results = _bench_wrists(args)
    elif args.e2e:
        from promp_predictor.ros.bench_e2e import format_e2e, run_e2e, run_e2e_bag

        if args.bag:
            results = run_e2e_bag(args.bag, args.model, pose_topic=args.topic,
                                  method=args.method, progress=progress,
                                  domain_id=args.domain_id, params_path=args.params)
        else:
            duration = args.duration or (15.0 if args.quick else 60.0)  # > 0 if given
            results = run_e2e(duration, rates_hz=tuple(args.rate_hz or (100.0, 1000.0)),
                              method=args.method, progress=progress,
                              domain_id=args.domain_id, model_path=args.model,
                              params_path=args.params)
        print(format_e2e(results))
    else:
        results = bench.run(quick=args.quick, progress=progress)
        print(bench.format_results(results))
    if args.json:
        atomic_write_json(args.json, results)
        progress(f"wrote {args.json}")


def cmd_soak(args) -> None:
    from promp_predictor.ros.soak import format_soak, run_soak

    results = run_soak(args.minutes, model_path=args.model, domain_id=args.domain_id,
                       progress=progress)
    print(format_soak(results))
    if args.json:
        atomic_write_json(args.json, results)
        progress(f"wrote {args.json}")
    failed = [k for k, ok in results["checks"].items() if not ok]
    if failed:
        raise CommandError(f"soak checks failed: {', '.join(failed)}")


def cmd_build_demo_model(args) -> None:
    from promp_predictor.cli.demo import build_demo_model
    from promp_predictor.core.model_loading import demo_model_path

    path = Path(args.output) if args.output else demo_model_path()
    build_demo_model(path, force=args.force)
    print(f"wrote {path}")


def cmd_demo(args) -> None:
    from promp_predictor.cli.demo import run_demo

    run_demo(Path(args.out), icub=args.icub, jobs=args.jobs, progress=progress,
             force=args.force, domain_id=args.domain_id)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="promp-predictor",
        description="Learn reaching movements as ProMPs and predict their goal from partial "
                    "observations (offline and over ROS 2).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("synth", help="generate synthetic datasets, or a synthetic bag")
    s.add_argument("out", nargs="?", help="folder for the datasets (train800, test116, ...)")
    s.add_argument("--seed", type=whole_number(0, 2**32 - 1), default=0)
    s.add_argument("--bag", help="write a rosbag2 of continuous wrist motion instead")
    s.add_argument("--movements-per-class", type=whole_number(1, 10000),
                   help="for --bag (default 5)")
    rec.add_synth_bag(s)
    s.add_argument("--force", action="store_true", help="overwrite existing output")
    s.set_defaults(func=cmd_synth)

    s = sub.add_parser("train", help="learn a model from a dataset")
    s.add_argument("dataset")
    s.add_argument("--output", "-o", required=True, help="model file to write (.npz)")
    s.add_argument("--n-basis", type=whole_number(MIN_BASIS, MAX_BASIS), default=None,
                   help="basis functions per DOF (default: chosen from the data)")
    s.add_argument("--rate", type=sample_rate, default=100.0,
                   help="sample rate in Hz (default 100)")
    s.add_argument("--force", action="store_true", help="overwrite an existing model")
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("evaluate", help="offline accuracy per observed fraction (paper tables)")
    s.add_argument("dataset")
    s.add_argument("--model", help="model file (not needed with --lopo)")
    s.add_argument("--methods", type=parse_methods,
                   default=parse_methods("default,paper,euclidean"))
    s.add_argument("--fractions", type=fraction_list,
                   default=fraction_list("1.0,0.9,0.8,0.7,0.6,0.5,0.4,0.3"))
    s.add_argument("--lopo", action="store_true", help="leave-one-person-out on DATASET")
    s.add_argument("--unknown", metavar="CLASS[,CLASS...]",
                   help="train without these classes (with --lopo or --train) and report the "
                        "share of their prefixes answered None")
    s.add_argument("--threshold", type=number_in(0.0, 1.0), help="override each method's threshold")
    s.add_argument("--params", type=method_params,
                   help='JSON of method parameters, e.g. {"default": {...}}')
    s.add_argument("--jobs", type=whole_number(1, 64), default=2,
                   help="worker processes (default 2)")
    s.add_argument("--json", help="write the results as JSON")
    s.add_argument("--plot", type=png_path,
                   help="write the accuracy-vs-fraction plot (PNG) and, beside it, "
                                  "the reliability diagram (NAME_reliability.png)")
    s.add_argument("--train", help="the training dataset, for the reference methods "
                                   "(aeon_knn_dtw, aeon_knn_dtw_cuts) when not --lopo")
    add_adapt_arguments(s)
    fc.add_forecast_arguments(s)
    ac.add_assist_arguments(s)
    rec.add_quiet(s)
    s.set_defaults(func=cmd_evaluate)

    s = sub.add_parser("plot", help="draw the learned ProMPs and a DTW rescaling example")
    s.add_argument("model")
    s.add_argument("--out", default=".", help="folder for the PNG files")
    s.set_defaults(func=cmd_plot)

    rec.add_extract(sub)
    rec.add_label(sub)

    for name, func, help_text in (
        ("stream", cmd_stream, "online pipeline on a bag without DDS, deterministic"),
        ("replay", cmd_replay, "replay a bag through the ROS node over DDS (loopback)"),
    ):
        s = sub.add_parser(name, help=help_text)
        s.add_argument("bag")
        s.add_argument("--model", help="model file (default: the shipped demo model)")
        s.add_argument("--params", help="parameter YAML (ros__parameters form)")
        s.add_argument("--method", help="override the method parameter")
        s.add_argument("--json", help="write the online report as JSON")
        if name == "replay":
            s.add_argument("--rate", type=number_in(0.0, 100.0, above_low=True), default=1.0,
                           help="replay speed factor")
            s.add_argument("--passes", type=whole_number(1, 1000), default=1, metavar="N",
                           help="play the bag N times in a row, as ros2 bag play again or "
                           "--loop (the same stamps again); each pass scored, and pooled")
            s.add_argument("--clock", type=number_in(0.0, 1000.0, above_low=True), nargs="?",
                           const=40.0, metavar="HZ",  # ros2 bag play --clock's default
                           help="sim time: publish /clock at HZ (default 40), the bag's time at "
                           "the replay rate, as ros2 bag play --clock does, and start the node "
                           "with use_sim_time:=true")
            add_domain_id(s)
        s.add_argument("--forecast", action="store_true",
                       help="also score each prediction's forecast (as the node publishes it "
                            "on ~/forecast/*) against the recording's own future (its "
                            "labelled movements)" + ("; one pass" if name == "replay" else ""))
        rec.add_online(s, sweep=name == "stream")
        if name == "stream":
            ac.add_stream_assist_arguments(s)
        else:
            s.add_argument("--assist", action="store_true",
                           help="run the robot node beside the node (ros/assist.py): its "
                                "three policies' scores on the replayed reaches; one pass")
            s.add_argument("--robot", metavar="YAML",
                           help="with --assist: the simulated arm (docs/assist.md)")
        s.set_defaults(func=func)

    s = sub.add_parser("bench", help="per-update classification latency benchmark")
    s.add_argument("--quick", action="store_true", help="a shorter run (under a minute)")
    s.add_argument("--e2e", action="store_true",
                   help="end to end: the node over DDS on loopback, 60 s at 100 and 1000 Hz, "
                   "beside a bare rclpy echo node under the same driver")
    s.add_argument("--method", help="method for --e2e (default: the parameter file's, else "
                   "default)")
    s.add_argument("--bag", help="--e2e: replay this recording instead of the synthetic streams")
    s.add_argument("--model", help="--e2e: the node's model (default: the parameter file's, "
                   "else the demo model)")
    s.add_argument("--params", help="--e2e: the node's ROS parameter file (e.g. with adapt: "
                   "true); stream predicts with it too")
    rec.add_topic(s)
    s.add_argument("--rate-hz", type=rate_list,
                   help="input rates for --e2e, comma-separated (default 100,1000)")
    s.add_argument("--duration", type=number_in(0.0, 86400.0, above_low=True),
                   help="seconds per --e2e run (default 60)")
    s.add_argument("--wrists", type=int, choices=(2,),
                   help="--e2e: two nodes side by side (namespaces left and right), each fed "
                   "its own stream at once (default 100 Hz), beside one node alone and the "
                   "echo, in one run")
    add_domain_id(s)
    s.add_argument("--json", help="write the results as JSON")
    s.set_defaults(func=cmd_bench)

    s = sub.add_parser("soak", help="the node over DDS for N minutes with model reloads and "
                       "threshold changes; checks that nothing degrades")
    s.add_argument("--minutes", type=number_in(0.0, 100000.0, above_low=True), default=2.0,
                   help="duration (default 2)")
    s.add_argument("--model", help="model file to reload (default: the shipped demo model)")
    add_domain_id(s)
    s.add_argument("--json", help="write the figures as JSON")
    s.set_defaults(func=cmd_soak)

    s = sub.add_parser("build-demo-model", help="rebuild the demo model shipped with the node")
    s.add_argument("--output", help="where to write it (default: the package's data folder)")
    s.add_argument("--force", action="store_true")
    s.set_defaults(func=cmd_build_demo_model)

    s = sub.add_parser("demo", help="generate, train, evaluate, plot, replay: the whole system")
    s.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    s.add_argument("--icub", help="the icub_heights dataset, for leave-one-person-out")
    s.add_argument("--jobs", type=whole_number(1, 64), default=2)
    s.add_argument("--force", action="store_true", help="replace an earlier demo's output")
    add_domain_id(s)
    s.set_defaults(func=cmd_demo)

    dc.add_doctor(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = library_warnings_to(
                lambda text: print(f"warning: {text}", file=sys.stderr), warnings.showwarning)
            args.func(args)
    except (CommandError, DatasetError, ModelError, FileExistsError, FileNotFoundError,
            ValueError, RuntimeError, OSError, _replay_error()) as exc:
        print(f"promp-predictor {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0

