"""The recording side of the ``promp-predictor`` command: ``extract`` and ``label`` of a user's
bags, ``synth --bag``'s recording options, and ``stream``/``replay``'s pictures, threshold
sweep and progress. ``cli`` registers these; errors are one-line ValueErrors.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path

from promp_predictor.cli import progress as bars
from promp_predictor.cli.arg_types import number_in, sample_rate, whole_number
from promp_predictor.core.model import DEFAULT_RATE_HZ
from promp_predictor.recordings.targets import DEFAULT_RADIUS_M


def _say(args, message: str) -> None:
    if not getattr(args, "quiet", False):
        bars.say(message)


# ----- arguments -----
def add_topic(s: argparse.ArgumentParser) -> None:
    s.add_argument("--topic", help="the PoseStamped topic to read (default: the bag's only one)")


def add_quiet(s: argparse.ArgumentParser) -> None:
    s.add_argument("--quiet", "-q", action="store_true",
                   help="no progress bar or progress messages on stderr")


def add_labelling(s: argparse.ArgumentParser, model: bool) -> None:
    """--targets / --label (or --model), --radius, --params, --rate."""
    how = s.add_mutually_exclusive_group(required=model)
    how.add_argument("--targets", help="targets YAML (frame_id, targets: name: [x, y, z]): "
                                       "label each movement by the nearest target")
    if model:
        how.add_argument("--model", help="use the classes' mean end points of this model as "
                                         "the targets")
    else:
        how.add_argument("--label", help="label every forward movement with this class")
    s.add_argument("--radius", type=number_in(0.0, 10.0, above_low=True), default=DEFAULT_RADIUS_M,
                   help=f"a movement must end this close to a target (m, default "
                        f"{DEFAULT_RADIUS_M})")
    s.add_argument("--params", help="the node's parameter YAML: the segmenter's parameters")
    s.add_argument("--rate", type=sample_rate,
                   help="sample rate of the movements in Hz (default 100"
                        + ("; with --model the model's)" if model else ")"))
    add_topic(s)
    add_quiet(s)


def add_extract(sub) -> None:
    s = sub.add_parser("extract", help="cut bags into a dataset: by ground truth, targets or "
                                       "one label")
    s.add_argument("bag", nargs="+", help="one or more bags")
    s.add_argument("--output", "-o", required=True, help="dataset folder to write")
    s.add_argument("--person", action="append",
                   help="person name for the files, once per bag (default: each bag's name)")
    s.add_argument("--force", action="store_true", help="write into a non-empty folder")
    add_labelling(s, model=False)
    s.set_defaults(func=cmd_extract)


def add_label(sub) -> None:
    s = sub.add_parser("label", help="write a copy of a recording with /wrist/ground_truth")
    s.add_argument("bag")
    s.add_argument("--output", "-o", required=True, help="the labelled bag to write")
    s.add_argument("--storage", choices=("sqlite3", "mcap"),
                   help="storage of the new bag (default: the input's)")
    s.add_argument("--force", action="store_true", help="overwrite an existing output bag")
    add_labelling(s, model=True)
    s.set_defaults(func=cmd_label)


def add_online(s: argparse.ArgumentParser, sweep: bool) -> None:
    """stream/replay: --topic, --plot, --plot-movements, --quiet (and stream's sweep)."""
    from promp_predictor.online.trace import DEFAULT_MOVEMENTS

    add_topic(s)
    s.add_argument("--plot", metavar="DIR",
                   help="write confusion.png and timeline.png into DIR"
                   + (" (--sweep: threshold.png)" if sweep else ""))
    s.add_argument("--plot-movements", type=whole_number(1, 10000), default=DEFAULT_MOVEMENTS,
                   metavar="N",
                   help=f"movements shown in timeline.png (default {DEFAULT_MOVEMENTS})")
    add_quiet(s)
    if sweep:
        from promp_predictor.online.sweep import DEFAULT_MIN_PRECISION, parse_sweep

        s.add_argument("--sweep", type=parse_sweep, metavar="START:STOP:STEP",
                       help="score every threshold of the range from one pass, e.g. "
                            "0.5:0.95:0.05")
        s.add_argument("--min-precision", type=number_in(0.0, 1.0),
                       help="--sweep proposes the lowest threshold with at least this "
                            f"precision (default {DEFAULT_MIN_PRECISION})")
        s.add_argument("--write-params", metavar="PARAMS_YAML",
                       help="--sweep: write the proposed threshold into this parameter file")


def add_synth_bag(s: argparse.ArgumentParser) -> None:
    s.add_argument("--topic", help="--bag: pose topic (default /wrist/pose)")
    s.add_argument("--no-truth", action="store_true",
                   help="--bag: no ground-truth topic (a bag as ros2 bag record writes it)")
    s.add_argument("--targets-out", metavar="YAML", help="--bag: write the targets file too")
    s.add_argument("--person",
                   help="--bag: whose movement style: anna, ben, carla or dmitri (default anna)")
    s.add_argument("--storage", default="sqlite3", choices=("sqlite3", "mcap"))
    s.add_argument("--layout", choices=("table", "five"),
                   help="--bag: the paper's table (default) or the five trajectories of its "
                        "§4.2 (traj1..traj5)")


# ----- commands -----
def check_synth_sets(args) -> None:
    """The recording options mean nothing for the datasets: say so rather than ignore them."""
    only_with((("--topic", args.topic is not None), ("--no-truth", args.no_truth),
               ("--targets-out", bool(args.targets_out)), ("--storage", args.storage != "sqlite3"),
               ("--movements-per-class", args.movements_per_class is not None),
               ("--person", args.person is not None), ("--layout", args.layout is not None)),
              "--bag BAG")


def only_with(options: Iterable[tuple[str, bool]], kind: str, command: str = "") -> None:
    """ValueError naming the ``options`` given (``(option, given)`` pairs) that only go with
    ``kind`` (a run of another kind would ignore them); ``command``: the message's prefix."""
    given = [name for name, on in options if on]
    if given:
        raise ValueError(f"{command}{', '.join(given)} only go with {kind}")


def synth_bag(args) -> None:
    from promp_predictor.core import synth
    from promp_predictor.core.dataset import atomic_write_text
    from promp_predictor.recordings import bagfile
    from promp_predictor.recordings.targets import targets_text

    if args.targets_out and Path(args.targets_out).is_dir():
        raise IsADirectoryError(f"{args.targets_out}: a folder; --targets-out names a file")
    if args.targets_out and Path(args.targets_out).exists() and not args.force:
        raise FileExistsError(f"{args.targets_out}: exists; pass --force to overwrite it")
    topic = args.topic or bagfile.POSE_TOPIC
    stream = bagfile.synth_bag(args.bag, args.seed, args.movements_per_class or 5,
                               force=args.force, pose_topic=topic, truth=not args.no_truth,
                               person=args.person or "anna", storage=args.storage,
                               layout=args.layout or "table")
    print(f"wrote {args.bag}: {len(stream.t)} poses on {topic}, {len(stream.segments)} "
          f"movements{' (no ground truth)' if args.no_truth else ''}, {stream.dropped} "
          "dropped frames")
    if args.targets_out:
        targets = synth.TARGETS if args.layout != "five" else {
            label: points[-1] for label, points in synth.FIVE_WAYPOINTS.items()}
        atomic_write_text(args.targets_out, targets_text("world", targets))
        print(f"wrote {args.targets_out}: {len(targets)} targets")


def _labelling(args, model=None):
    from promp_predictor.recordings.extraction import Labelling, model_targets
    from promp_predictor.recordings.targets import load_targets

    if getattr(args, "model", None):
        return Labelling(targets=model_targets(model, args.model), radius=args.radius)
    if args.targets:
        return Labelling(targets=load_targets(args.targets, args.radius), radius=args.radius)
    if getattr(args, "label", None):
        return Labelling(label=args.label, radius=args.radius)
    return None


def _segmenter(args, rate_hz: float):
    from promp_predictor.online.param_file import load_params
    from promp_predictor.online.segmenter import segmenter_config

    return segmenter_config(load_params(args.params), rate_hz)


def cmd_extract(args) -> None:
    from promp_predictor.recordings.bagfile import read_bag
    from promp_predictor.recordings.extraction import extract_bags

    how = _labelling(args)
    config = _segmenter(args, args.rate or DEFAULT_RATE_HZ)
    bags = [read_bag(path, args.topic) for path in args.bag]
    with bars.bar(sum(len(b.poses) for b in bags), "extract", quiet=args.quiet) as advance:
        paths, lines = extract_bags(bags, args.output, config, how, args.person, args.force,
                                    advance)
    for line in lines:
        print(line)
    if not paths:
        raise ValueError(f"{', '.join(args.bag)}: no movement to write (see above); "
                         f"{args.output} not written")
    print(f"wrote {len(paths)} movements to {args.output}")


def cmd_label(args) -> None:
    from promp_predictor.core.model import MovementModel
    from promp_predictor.recordings.bagfile import read_bag
    from promp_predictor.recordings.extraction import label_bag

    model = MovementModel.load(args.model) if args.model else None
    if model is not None and args.rate is not None:
        raise ValueError(f"--rate: label --model cuts at the model's rate ({model.rate_hz:g} Hz)")
    how = _labelling(args, model)
    config = _segmenter(args, model.rate_hz if model else args.rate or DEFAULT_RATE_HZ)
    bag = read_bag(args.bag, args.topic)
    with bars.bar(len(bag.poses), "label", quiet=args.quiet) as advance:
        line = label_bag(bag, args.output, config, how, args.force, args.storage, advance)
    print(line)
    print(f"wrote {args.output}")


def run_online(args, run, trace=None) -> dict:
    """``run(trace, advance)`` under a progress bar over the bag's poses."""
    from promp_predictor.recordings.bagfile import pose_count

    total = pose_count(args.bag, args.topic) * getattr(args, "passes", 1)
    with bars.bar(total, args.command, quiet=args.quiet) as advance:
        return run(trace, advance)


def online_pictures(args, report: dict, trace) -> None:
    from promp_predictor.online.plots import plot_online

    title = f"{args.command} {Path(args.bag).name}, {report.get('method')}"
    for path in plot_online(report, trace, args.plot, args.plot_movements, title):
        _say(args, f"wrote {path}")


def cmd_sweep(args, params: dict) -> None:
    """stream --sweep: one pass at threshold 0, every threshold applied afterwards."""
    from promp_predictor.core.dataset import atomic_write_json
    from promp_predictor.online.plots import plot_threshold
    from promp_predictor.online.sweep import (
        DEFAULT_MIN_PRECISION,
        SWEEPABLE,
        choose,
        format_sweep,
        sweep,
        write_threshold,
    )
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.recordings.bag_stream import stream_bag

    if args.min_precision is None:
        args.min_precision = DEFAULT_MIN_PRECISION
    method = params.get("method", "default")
    if method not in SWEEPABLE:
        raise ValueError(f"--sweep needs a method that thresholds its probabilities "
                           f"({', '.join(SWEEPABLE)}), not {method}")
    trace = OnlineTrace()
    report = run_online(args, lambda tr, adv: stream_bag(
        args.bag, args.model, {**params, "threshold": 0.0}, args.topic, tr, adv), trace)
    if not trace.segments:
        raise ValueError(f"{args.bag}: no labelled movements to score; write a labelled copy "
                           "with promp-predictor label first")
    rows = sweep(trace, args.sweep)
    chosen = choose(rows, args.min_precision)
    print(f"{report['movements']} labelled movements, {report['predictions']} predictions during "
          f"them, method {method}\n" + format_sweep(rows, chosen, args.min_precision))
    if args.json:
        atomic_write_json(args.json, {"bag": str(args.bag), "method": method, "rows": rows,
                                      "proposed": chosen and chosen["threshold"],
                                      "min_precision": args.min_precision})
    if args.plot:
        path = plot_threshold(rows, Path(args.plot) / "threshold.png", chosen,
                              args.min_precision, f"Threshold sweep, {Path(args.bag).name}")
        _say(args, f"wrote {path}")
    if args.write_params:
        if chosen is None:
            raise ValueError(f"no threshold to write: none reaches precision "
                               f"{args.min_precision:g}; {args.write_params} left unchanged")
        write_threshold(args.write_params, chosen["threshold"])
        print(f"wrote threshold {chosen['threshold']:g} into {args.write_params}")
