"""End-to-end benchmark: the node fed over DDS on loopback for a minute, at 100 Hz and at 1000 Hz
(or the rates asked for, e.g. 100, 360 and 1000 Hz).

A synthetic continuous wrist stream (rest, reach, hold, return) is written as a bag and replayed
in real time through the node (``replay.replay_bag``). Reported: the poses the node received (its
subscription is best effort and keeps the newest 100), pose-published to label-received latency,
predictions per second, poses whose snapshot the latest-wins slot replaced before the worker took
it (never classified on their own), the node's CPU use and its resident memory at the start and
the end of the stream. Each run is checked against the deterministic online path
(``pipeline.run_stream`` on the same poses): the poses the node answered against the predictions
``stream`` makes, and poses in against poses received.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from promp_predictor.core import synth
from promp_predictor.core.dataset import interpolate
from promp_predictor.core.model_loading import demo_model_path
from promp_predictor.core.tables import format_rows
from promp_predictor.recordings.bagfile import write_bag
from promp_predictor.ros.replay import replay_bag

SEED = 11


def stream_for(duration_s: float, rate_hz: float) -> synth.Recording:
    """``duration_s`` of continuous synthetic wrist motion sampled at ``rate_hz`` (no drops)."""
    per_class = max(1, int(np.ceil(duration_s / 4.0 / len(synth.TABLE_LABELS))) + 1)
    base = synth.continuous_stream(SEED, per_class, drop_prob=0.0)
    while base.t[-1] < duration_s:  # long runs: movements average under 4 s
        per_class = int(np.ceil(per_class * duration_s / base.t[-1])) + 1
        base = synth.continuous_stream(SEED, per_class, drop_prob=0.0)
    t = np.arange(0.0, min(duration_s, base.t[-1]), 1.0 / rate_hz)
    xyz = interpolate(t, base.t, base.xyz)
    segments = [s for s in base.segments if s[1] <= t[-1]]
    return synth.Recording(t=t, xyz=xyz, segments=segments, person=base.person)


def stream_predictions(bag: Path, method: str, model_path: str | Path | None = None,
                       pose_topic: str | None = None) -> int:
    """How many predictions the deterministic online path makes on the bag's poses (node
    defaults, the demo model unless ``model_path``): what the node should answer."""
    from promp_predictor.core.methods import make_method
    from promp_predictor.core.model_loading import load_model
    from promp_predictor.core.params import DEFAULT_PARAMS
    from promp_predictor.online.pipeline import run_stream
    from promp_predictor.online.segmenter import segmenter_config
    from promp_predictor.recordings.bagfile import read_bag

    _, model = load_model(str(model_path or ""))
    poses = read_bag(bag, pose_topic).poses
    out, _ = run_stream(((p.stamp_ns, p.frame_id, p.xyz) for p in poses),
                        make_method(method, model), segmenter_config(DEFAULT_PARAMS,
                                                                     model.rate_hz),
                        DEFAULT_PARAMS["threshold"])
    return len(out)


def run_e2e(duration_s: float = 60.0, rates_hz: tuple[float, ...] = (100.0, 1000.0),
            method: str = "default",
            progress: Callable[[str], None] | None = None,
            domain_id: int | None = None) -> dict:
    """One replay per input rate; the numbers of each."""
    say = progress or (lambda _m: None)
    out = {"duration_s": duration_s, "method": method, "runs": {}}
    with tempfile.TemporaryDirectory(prefix="promp_e2e_") as tmp:
        for rate_hz in rates_hz:
            bag = Path(tmp) / f"stream_{int(rate_hz)}hz"
            write_bag(bag, stream_for(duration_s, rate_hz))
            say(f"end to end: {duration_s:g} s at {rate_hz:g} Hz through the node ({method})")
            report = replay_bag(bag, model_path=demo_model_path(), rate=1.0, method=method,
                                domain_id=domain_id)
            out["runs"][str(int(rate_hz))] = run_row(report, stream_predictions(bag, method))
    return out


def run_e2e_bag(bag: str | Path, model_path: str | Path | None = None,
                pose_topic: str | None = None, method: str = "default",
                progress: Callable[[str], None] | None = None,
                domain_id: int | None = None) -> dict:
    """One replay of a recorded bag (its own rate and length) through the node."""
    from promp_predictor.recordings.bagfile import read_bag

    recorded = read_bag(bag, pose_topic)
    stamps = recorded.stamps_ns
    duration = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0
    rate_hz = (len(stamps) - 1) / duration if duration > 0 else 0.0
    (progress or (lambda _m: None))(f"end to end: {bag} ({duration:.0f} s, {rate_hz:.0f} Hz) "
                                    f"through the node ({method})")
    report = replay_bag(bag, model_path=model_path or demo_model_path(), rate=1.0,
                        method=method, pose_topic=pose_topic, domain_id=domain_id)
    expected = stream_predictions(Path(bag), method, model_path, pose_topic)
    return {"duration_s": duration, "method": method, "bag": str(bag),
            "runs": {f"{rate_hz:.0f}": run_row(report, expected)}}


def run_row(report: dict, expected: int) -> dict:
    """The benchmark's numbers of one replay report; ``expected``: the stream's predictions."""
    replay, counts = report["replay"], report["counts"]
    return {
        "stream_predictions": expected,
        "answered_poses": replay["answered_poses"],
        "missed": expected - replay["answered_poses"],
        "node_returncode": replay["node_returncode"],
        "poses": replay["poses_published"],
        "received": int(counts.get("received", -1)),  # by the node (best effort)
        "latency_ms": report["latency_ms"],
        "predictions_per_s": replay["labels_received"] / replay["duration_s"],
        "never_classified": int(counts.get("slot_overwrites", -1)),
        "node_cpu_percent": replay["node_cpu_percent"],
        "node_rss_mb_start": replay["node_rss_mb_start"],
        "node_rss_mb_end": replay["node_rss_mb_end"],
        "last_correct": report["last_correct"]["all"],
        "rejected": {k: counts.get(k, 0) for k in ("nonfinite", "stamp_duplicate",
                                                   "stamp_backwards", "jump")},
    }


def format_e2e(results: dict) -> str:
    rows = [["input Hz", "poses", "received", "p50 ms", "p99 ms", "max ms", "pred/s",
             "answered/stream", "never classified", "CPU %", "RSS start MB", "RSS end MB"]]
    for rate, r in results["runs"].items():
        lat = r["latency_ms"]
        rows.append([rate, str(r["poses"]), str(r["received"]), f"{lat['p50']:.2f}",
                     f"{lat['p99']:.2f}", f"{lat['max']:.2f}", f"{r['predictions_per_s']:.0f}",
                     f"{r['answered_poses']}/{r['stream_predictions']}",
                     str(r["never_classified"]), f"{r['node_cpu_percent']:.0f}",
                     f"{r['node_rss_mb_start']:.0f}", f"{r['node_rss_mb_end']:.0f}"])
    source = f", {results['bag']}" if results.get("bag") else ""
    return (f"end to end over DDS, {results['method']}{source}, {results['duration_s']:g} s\n"
            + format_rows(rows))
