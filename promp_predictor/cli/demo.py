"""The whole system end to end: synthetic data, training, the paper's tables, plots, the real
dataset leave-one-person-out, and the shipped bag through the online pipeline and the node."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from promp_predictor.core import evaluate, synth, tables
from promp_predictor.core.dataset import atomic_write_json, load_dataset
from promp_predictor.core.fractions import PAPER_FRACTIONS
from promp_predictor.core.model import MovementModel
from promp_predictor.core.model_loading import demo_model_path
from promp_predictor.core.training import train_model

DEMO_SEED = 0
REPO = Path(__file__).resolve().parents[2]


def demo_bag_path() -> Path:
    """The small bag shipped in ``bags/demo`` (in the source tree or the installed share)."""
    source = REPO / "bags" / "demo"
    if source.exists():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("promp_predictor")) / "bags" / "demo"
    except Exception:
        return source


def build_demo_model(path: str | Path, force: bool = False) -> MovementModel:
    """The demo model: the synthetic 200-movement training set of seed 0 (paper §4.5 size)."""
    movements = synth.paper_sets(DEMO_SEED)["train200"]
    model = train_model(
        movements, metadata={"dataset": f"synth.paper_sets({DEMO_SEED})['train200']",
                             "movements": len(movements)})
    model.save(path, force=force)
    return model


def _table(title: str, results: dict, out: Path, name: str, fractions) -> None:
    print(tables.report(results, title), flush=True)
    print(flush=True)
    atomic_write_json(out / f"{name}.json",
                      {"dataset": title, "fractions": list(fractions), "results": results})


def run_demo(out: Path, icub: str | None = None, jobs: int = 2,
             progress: Callable[[str], None] = print, force: bool = False,
             domain_id: int | None = None) -> None:
    """Generate, train, evaluate, plot and replay (in DDS domain ``domain_id``; None: the
    replay's own default); tables on stdout, files under ``out``."""
    from promp_predictor.core.plots import plot_accuracy, plot_dtw_rescaling, plot_promps

    fractions = PAPER_FRACTIONS
    if out.exists() and any(out.iterdir()) and not force:
        raise FileExistsError(f"{out}: not empty; pass --force to replace the demo's output")
    progress(f"synthetic sets (seed {DEMO_SEED}) -> {out / 'data'}")
    folders = synth.write_sets(out / "data", DEMO_SEED, force=True)
    sets = {name: load_dataset(folder) for name, folder in folders.items()}
    models = {}
    for name, train in (("table800", "train800"), ("table200", "train200"),
                        ("five", "five_train")):
        progress(f"training {name} on {len(sets[train])} movements")
        models[name] = train_model(sets[train], metadata={"dataset": train})
        models[name].save(out / "models" / f"{name}.npz", force=True)

    def run(model: str, test: str, methods: list[str]) -> dict:
        return evaluate.evaluate(models[model], sets[test], methods, fractions, jobs=jobs,
                                 progress=progress)

    results_dir = out / "results"
    five = run("five", "five_test", ["default", "paper"])
    _table("Table 1: 5-trajectory synthetic set (train 200/class, test 40/class, 3x noise)",
           five, results_dir, "table1_five", fractions)
    t800 = run("table800", "test116", ["default", "paper", "euclidean"])
    _table("Tables 2 and 3: table set, 800 training movements, 116 test movements", t800,
           results_dir, "table2_3_train800", fractions)
    t200 = run("table200", "test116", ["default", "paper"])
    _table("Table 4: table set, 200 training movements, 116 test movements", t200,
           results_dir, "table4_train200", fractions)

    plots = out / "plots"
    plot_promps(models["table800"], plots / "promps.png")
    plot_dtw_rescaling(models["table800"], plots / "dtw_rescaling.png", "Box")
    plot_accuracy(t800, plots / "accuracy_train800.png", "Fig. 7: 800 training movements")
    plot_accuracy({f"{m} 800": t800[m] for m in ("default", "paper")}
                  | {f"{m} 200": t200[m] for m in ("default", "paper")},
                  plots / "accuracy_800_vs_200.png", "Fig. 8: 800 vs 200 training movements")
    progress(f"plots -> {plots}")

    if icub:
        if Path(icub).is_dir():
            movements = load_dataset(icub)
            lopo = evaluate.leave_one_person_out(movements, ["default", "paper", "euclidean"],
                                                 fractions, jobs=jobs, progress=progress)
            _table(f"{icub}: leave-one-person-out", lopo, results_dir, "icub_lopo", fractions)
            plot_accuracy(lopo, plots / "accuracy_icub_lopo.png", "icub_heights, LOPO")
        else:
            progress(f"skipping the real dataset: {icub} is not a folder")

    run_online(out, progress, domain_id)


def run_online(out: Path, progress: Callable[[str], None], domain_id: int | None = None) -> None:
    """The shipped bag through the deterministic stream and through the node over DDS; the
    confusion matrix and the timeline of each in ``out/plots/online_{stream,replay}``."""
    from promp_predictor.online.plots import plot_online
    from promp_predictor.online.report import format_online_report
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.recordings.bag_stream import stream_bag
    from promp_predictor.ros.replay import replay_bag

    bag = demo_bag_path()
    model = demo_model_path()
    traces = {"online_stream": OnlineTrace(), "online_replay": OnlineTrace()}
    progress(f"online: stream {bag} (no DDS)")
    streamed = stream_bag(bag, model, {"method": "default"}, trace=traces["online_stream"])
    print(f"Online, stream (deterministic), {bag.name}:\n{format_online_report(streamed)}\n")
    progress(f"online: replay {bag} through the node over DDS on loopback")
    replayed = replay_bag(bag, model_path=model, rate=1.0, method="default",
                          trace=traces["online_replay"], domain_id=domain_id)
    print(f"Online, replay through the node, {bag.name}:\n{format_online_report(replayed)}\n")
    for name, report in (("online_stream", streamed), ("online_replay", replayed)):
        atomic_write_json(out / "results" / f"{name}.json", report)
        plot_online(report, traces[name], out / "plots" / name,
                    title=f"{name.replace('_', ' ')}, {bag.name}, default")
    progress(f"online pictures -> {out / 'plots' / 'online_stream'}, "
             f"{out / 'plots' / 'online_replay'}")
