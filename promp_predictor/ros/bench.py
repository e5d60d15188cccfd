"""Per-update classification latency of every method, measured in one run on seeded synthetic data.

For a stream at observed length ``n``, one update is what the node does for a new pose: ``default``
folds in one sample and reads out its posterior; ``paper`` and ``euclidean`` have no incremental
form and classify the whole buffer again.

``per_pose`` times the node's whole work per pose of a movement, part by part, as its threads do
it on a synthetic continuous stream at 100 Hz (rest, reach, hold, return): the segmenter
(``Segmenter.push`` and the snapshot's points), the update (the stream folds in the new
samples), the path term (``PathIndex.distances``, called first, so that ``predict`` finds it),
the decision (the rest of ``predict``: the readout, the posterior, the predicted path; none for a
pose that brought no new grid sample, as in ``handoff.Predictor``) and filling the output
messages the node always publishes (``outputs.Outputs.fill``; ``~/predicted_path`` only goes out
to a subscriber).
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable

import numpy as np

from promp_predictor.core import synth
from promp_predictor.core.dataset import interpolate
from promp_predictor.core.dtw import fastdtw_backend, fastdtw_backends
from promp_predictor.core.methods import make_method
from promp_predictor.core.model import MovementModel
from promp_predictor.core.model_loading import demo_model_path
from promp_predictor.core.tables import format_rows
from promp_predictor.online.report import latency_summary

LENGTHS = (10, 50, 100, 200, 300)
LONG_LENGTH = 1000
CLASS_COUNTS = (4, 16, 64)
N_BASIS = 16  # what the synthetic table set chooses


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def many_class_model(n_classes: int, seed: int = 0, per_class: int = 20,
                     n_basis: int = N_BASIS) -> MovementModel:
    """A model of ``n_classes`` distinct reaching classes: table movements whose end is shifted by a
    class-specific offset that grows smoothly over the movement."""
    rng = np.random.default_rng(seed)
    trajs, labels = [], []
    for c in range(n_classes):
        base = synth.TABLE_LABELS[c % len(synth.TABLE_LABELS)]
        offset = rng.normal(scale=0.08, size=3)
        for i in range(per_class):
            m = synth.table_movement(rng, base, synth.PERSON_NAMES[i % 4])
            ramp = np.linspace(0.0, 1.0, len(m.xyz))[:, None] ** 2
            trajs.append(m.xyz + ramp * offset)
            labels.append(f"c{c:02d}")
    return MovementModel.fit(trajs, labels, n_basis=n_basis)


def long_trajectory(n: int, seed: int = 1) -> np.ndarray:
    """A table movement slowed down to ``n`` samples (a long observation)."""
    m = synth.table_movement(np.random.default_rng(seed), "Box", "carla")
    u = np.linspace(0.0, len(m.xyz) - 1, n)
    return interpolate(u, np.arange(len(m.xyz)), m.xyz)


def _stats(samples_s: list[float]) -> dict[str, float]:
    return {**latency_summary(np.asarray(samples_s) * 1e3), "count": len(samples_s)}


def time_default(model: MovementModel, x: np.ndarray, lengths, updates: int) -> dict:
    """Latency of the ``updates`` updates that follow observed length n, for each n."""
    method = make_method("default", model)
    out = {}
    for n in lengths:
        stream = method.new_stream()
        stream.extend(x[: n - 1])
        stream.predict()
        times = []
        for i in range(n - 1, n - 1 + updates):
            t0 = time.perf_counter()
            stream.extend(x[i : i + 1])
            stream.predict()
            times.append(time.perf_counter() - t0)
        out[str(n)] = _stats(times)
    return out


def time_recompute(name: str, model: MovementModel, x: np.ndarray, lengths, repeats: int) -> dict:
    """Latency of a method that classifies the whole buffer of length n at every update."""
    method = make_method(name, model)
    out = {}
    for n in lengths:
        method.predict_one(x[:n])
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            method.predict_one(x[:n])
            times.append(time.perf_counter() - t0)
        out[str(n)] = _stats(times)
    return out


def time_fastdtw(template: np.ndarray, x: np.ndarray, repeats: int) -> dict[str, float]:
    """p50 ms of one fastdtw call (radius 1, Euclidean) with each backend that is installed."""
    out = {}
    for name, fn in fastdtw_backends().items():
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(template, x, radius=1, dist=2)
            times.append(time.perf_counter() - t0)
        out[name] = float(np.median(times) * 1e3)
    return out


POSE_PARTS = ("segmenter", "update", "path term", "decision", "messages")


def time_per_pose(model: MovementModel, duration_s: float = 60.0, rate_hz: float = 100.0) -> dict:
    """``POSE_PARTS`` of every pose of a movement (module docstring): p50 and p99 of each (ms)
    and its share of the total time; the poses at rest (segmenter only) are counted apart."""
    from promp_predictor.core.params import DEFAULT_PARAMS
    from promp_predictor.online.segmenter import Segmenter, segmenter_config
    from promp_predictor.ros.bench_e2e import stream_for
    from promp_predictor.ros.outputs import Outputs  # the node's messages: rclpy

    rec = stream_for(duration_s, rate_hz)
    method = make_method("default", model)
    segmenter = Segmenter(segmenter_config(DEFAULT_PARAMS, model.rate_hz))
    out, index, classes = Outputs(), model.paths, model.classes
    path_on = index is not None and method.path_.weight > 0.0
    parts: dict[str, list[float]] = {k: [] for k in POSE_PARTS}
    stream, movement, at_rest, prediction = None, -1, 0, None
    clock = time.perf_counter
    for t, xyz in zip(rec.t, rec.xyz):
        stamp = 10**18 + round(t * 1e9)
        t0 = clock()
        segmenter.push(stamp, "world", xyz)
        if not segmenter.ready:
            at_rest += 1
            continue
        points = segmenter.points()
        t1 = clock()
        if stream is None or segmenter.movement_id != movement or len(points) < len(stream):
            stream, movement, prediction = method.new_stream(), segmenter.movement_id, None
        grew = len(points) > len(stream)
        stream.extend(points[len(stream):])
        t2 = clock()
        if path_on:  # computed here, and found by predict (PathIndex.distances is incremental)
            index.distances(stream.path)
        t3 = clock()
        if grew or prediction is None:  # as handoff.Predictor: no new sample, same prediction
            prediction = stream.predict()
        t4 = clock()
        out.fill(stamp, "world", classes, prediction, path=False)
        t5 = clock()
        for name, dt in zip(POSE_PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
            parts[name].append(dt * 1e3)
    total = np.sum([parts[k] for k in POSE_PARTS], axis=0)
    return {"poses": len(total), "at_rest": at_rest, "path_term": path_on,
            "total": latency_summary(total),
            "parts": {k: {**latency_summary(v), "share": float(np.sum(v) / np.sum(total))}
                      for k, v in parts.items()}}


def run(quick: bool = False, progress: Callable[[str], None] | None = None) -> dict:
    """The benchmark; ``quick`` uses fewer repetitions and no 16/64-class long runs."""
    say = progress or (lambda _m: None)
    updates, paper_repeats = (30, 5) if quick else (200, 30)
    lengths = LENGTHS
    x = long_trajectory(LONG_LENGTH + updates + 1)
    say("training the 4-class synthetic model")
    model4 = MovementModel.from_movements(synth.paper_sets(0)["train200"], n_basis=N_BASIS)
    results: dict = {"quick": quick, "n_basis": N_BASIS, "methods": {}}
    say("default, 4 classes")
    results["methods"]["default"] = {"4": time_default(model4, x, (*lengths, LONG_LENGTH), updates)}
    say("euclidean, 4 classes")
    results["methods"]["euclidean"] = {
        "4": time_recompute("euclidean", model4, x, lengths, updates)
    }
    backend = fastdtw_backend()
    say(f"paper, 4 classes (fastdtw {backend})")
    results["methods"]["paper"] = {"4": time_recompute("paper", model4, x, lengths, paper_repeats)}
    template = make_method("paper", model4)._templates[0]
    results["fastdtw"] = {"backend": backend, "template_len": len(template), "observed": 100,
                          "call_ms": time_fastdtw(template, x[:100], paper_repeats)}
    for n_classes in CLASS_COUNTS[1:]:
        say(f"default, {n_classes} classes")
        model = many_class_model(n_classes)
        sizes = (50, 300) if quick else (*lengths, LONG_LENGTH)
        results["methods"]["default"][str(n_classes)] = time_default(model, x, sizes, updates)
    default4 = results["methods"]["default"]["4"]
    paper4 = results["methods"]["paper"]["4"]
    results["paper_over_default"] = {
        n: paper4[n]["p50"] / default4[n]["p50"] for n in paper4 if n in default4
    }
    results["default_growth_300_over_50"] = default4["300"]["p50"] / default4["50"]["p50"]
    say("the node's work per pose, the demo model (4 classes, 100 and 500 Hz) and 64 classes")
    duration = 20.0 if quick else 60.0
    demo = MovementModel.load(demo_model_path())
    results["per_pose"] = {"demo, 4 classes, 100 Hz": time_per_pose(demo, duration),
                           "demo, 4 classes, 500 Hz": time_per_pose(demo, duration / 5, 500.0),
                           "64 classes, 100 Hz": time_per_pose(many_class_model(64), duration)}
    results["peak_rss_mb"] = peak_rss_mb()
    return results


def format_results(results: dict) -> str:
    """The latency table, then the ratios, growth and memory."""
    rows = [["method", "classes", "observed", "p50 ms", "p99 ms", "max ms"]]
    for name, per_classes in results["methods"].items():
        for n_classes, per_length in per_classes.items():
            for n, s in per_length.items():
                rows.append([name, n_classes, n, f"{s['p50']:.3f}", f"{s['p99']:.3f}",
                             f"{s['max']:.3f}"])
    lines = [format_rows(rows), ""]
    if "per_pose" in results:
        lines += [format_per_pose(results["per_pose"]), ""]
    ratios = ", ".join(f"n={n}: {v:.0f}x" for n, v in results["paper_over_default"].items())
    if "fastdtw" in results:
        fd = results["fastdtw"]
        calls = ", ".join(f"{name} {ms:.2f} ms" for name, ms in fd["call_ms"].items())
        lines.append(f"fastdtw in use: {fd['backend']}; one {fd['template_len']}x"
                     f"{fd['observed']}x3 call: {calls}")
    lines += [
        f"paper/default per-update p50 (same run): {ratios}",
        f"default growth, p50 at 300 samples / at 50: {results['default_growth_300_over_50']:.2f}",
        f"peak resident memory: {results['peak_rss_mb']:.0f} MB",
    ]
    return "\n".join(lines)


def format_per_pose(per_pose: dict) -> str:
    """The per-pose table: each part's p50 and p99 (ms) and share of the time, per model."""
    rows = [["model", "part", "p50 ms", "p99 ms", "share"]]
    for name, r in per_pose.items():
        for part, v in [*r["parts"].items(), ("total", {**r["total"], "share": 1.0})]:
            rows.append([name, part, f"{v['p50']:.3f}", f"{v['p99']:.3f}",
                         f"{100 * v['share']:.0f}%"])
    counts = "; ".join(f"{name}: {r['poses']} poses of movements, {r['at_rest']} at rest"
                       + ("" if r["path_term"] else " (no path term: uncalibrated)")
                       for name, r in per_pose.items())
    return ("the node's work per pose of a movement (a synthetic stream)\n"
            + format_rows(rows) + "\n" + counts)
