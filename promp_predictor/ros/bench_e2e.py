"""End-to-end benchmark: the node fed over DDS on loopback, beside the floor of a bare rclpy
echo node (``echo.EchoNode``) under the same driver, in the same run (``bench --e2e``).

A synthetic continuous wrist stream (rest, reach, hold, return) at each rate asked for (or a
recording, at its own rate) is restamped to the wall clock (the stamps shifted to the run's start,
their intervals kept to the ns, so that the node makes the very predictions the deterministic
``stream`` makes on the recording) and published reliably, on its recorded timing, first to the
echo node and then to the node (``replay.drive_process``, one driver for both). Timed: pose sent
to the answer stamped with it, in the driver's callback: the echo's String, the node's
``~/goal`` (its first output; ``~/probabilities`` and ``~/label`` follow it at once; the driver
subscribes to nothing else per pose, so that it serves one message per answer for both).
Reported for each: latency p50, p99 and max, the CPU time of its process per pose sent, the poses
answered; for the node also the ratios of its p50 and p99 to the echo's, the poses it answered
against the predictions ``stream`` makes (``pipeline.run_stream`` on the same poses), the poses it
received and the snapshots it skipped (``/diagnostics``), and its resident memory. The machine's
load average before and after the run is part of the result: the machine is shared.
"""

from __future__ import annotations

import os
import struct
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from promp_predictor.constants import NODE_NAME, NS
from promp_predictor.core import synth
from promp_predictor.core.dataset import interpolate
from promp_predictor.core.model_loading import demo_model_path
from promp_predictor.core.tables import format_rows
from promp_predictor.online.report import latency_summary
from promp_predictor.recordings.bagfile import BagData, read_bag, write_bag
from promp_predictor.ros.replay import _node_env, drive_process, node_command
from promp_predictor.ros.ros_env import default_domain_id

SEED = 11
TARGETS = ("echo", "node")


@dataclass(frozen=True)
class NodeSetup:
    """What the node runs with: ``model_path`` (None: the parameter file's, else the demo
    model), ``method`` (None: the parameter file's) and ``params_path`` (a ROS parameter file,
    e.g. with ``adapt: true``; None: the defaults); ``namespace`` ("": the root; "left": the
    node ``/left/promp_predictor``, which reads the file's entries for that name); ``ros_args``:
    more ROS arguments of its command line (e.g. a remapped ``~/pose``: ``bench_wrists``)."""

    model_path: str | Path | None = None
    method: str | None = None
    params_path: str | Path | None = None
    namespace: str = ""
    ros_args: tuple[str, ...] = ()

    @cached_property
    def file_params(self) -> dict:
        """The parameter file's values over the defaults (read once)."""
        from promp_predictor.online.param_file import load_params

        return load_params(self.params_path, "/".join(filter(None, (self.namespace, NODE_NAME))))

    @cached_property
    def params(self) -> dict:
        """The node's parameters, with the model and the method it runs."""
        params = self.file_params
        model = self.model_path or params["model_path"] or demo_model_path()
        return params | {"model_path": str(model), "method": self.method or params["method"]}

    def command(self) -> list[str]:
        """The node's command line (``_command``), then its namespace and ``ros_args``."""
        cmd = self._command()
        more = [*(("-r", f"__ns:=/{self.namespace}") if self.namespace else ()), *self.ros_args]
        if not more:
            return cmd
        return [*cmd, *([] if "--ros-args" in cmd else ["--ros-args"]), *more]

    def _command(self) -> list[str]:
        """The parameter file, and ``-p`` for the model and the method given here (and for the
        demo model when neither names a model), which win over the file's; what only the file
        names the node reads from it."""
        if self.params_path is None:  # no file: both given, the demo model by default
            return node_command(None, None, self.params["model_path"], self.params["method"])
        named_by_file = bool(self.file_params["model_path"]) and not self.model_path
        return node_command(None, str(self.params_path),
                            None if named_by_file else self.params["model_path"], self.method)


def stream_for(duration_s: float, rate_hz: float, seed: int = SEED) -> synth.Recording:
    """``duration_s`` of continuous synthetic wrist motion sampled at ``rate_hz`` (no drops),
    the movements of ``seed``."""
    per_class = max(1, int(np.ceil(duration_s / 4.0 / len(synth.TABLE_LABELS))) + 1)
    base = synth.continuous_stream(seed, per_class, drop_prob=0.0)
    while base.t[-1] < duration_s:  # long runs: movements average under 4 s
        per_class = int(np.ceil(per_class * duration_s / base.t[-1])) + 1
        base = synth.continuous_stream(seed, per_class, drop_prob=0.0)
    t = np.arange(0.0, min(duration_s, base.t[-1]), 1.0 / rate_hz)
    xyz = interpolate(t, base.t, base.xyz)
    segments = [s for s in base.segments if s[1] <= t[-1]]
    return synth.Recording(t=t, xyz=xyz, segments=segments, person=base.person)


def stream_stamps(bag: BagData, setup: NodeSetup = NodeSetup()) -> list[int]:
    """The stamps of the poses the deterministic online path predicts after, with the node's
    ``setup`` (its adaptation too): what the node should answer."""
    from promp_predictor.core.model_loading import load_model
    from promp_predictor.recordings.bag_stream import stream_poses

    _, model = load_model(setup.params["model_path"])
    out, _, _ = stream_poses(((p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses), setup.params,
                             model)
    return [o.stamp_ns for o in out]


def restamped(bag: BagData, base_ns: int) -> BagData:
    """``bag`` with every pose's header stamp moved by ``base_ns - the first stamp`` (intervals
    unchanged), in its record and in its CDR bytes (little-endian: the stamp follows the
    4-byte encapsulation header)."""
    shift = base_ns - bag.poses[0].stamp_ns
    poses = []
    for p in bag.poses:
        if p.raw[1] != 1:
            raise ValueError("restamping needs little-endian CDR poses")
        stamp = p.stamp_ns + shift
        raw = p.raw[:4] + struct.pack("<iI", *divmod(stamp, NS)) + p.raw[12:]
        poses.append(replace(p, stamp_ns=stamp, raw=raw))
    return replace(bag, poses=poses)


def drive(target: str, bag: BagData, domain: int, setup: NodeSetup = NodeSetup(),
          expected: list[int] | None = None, client: Callable | None = None) -> dict:
    """Publish ``bag`` (restamped to now) to ``target`` ("echo", or "node" run with ``setup``)
    and time its answers; ``expected``: the stamps the node should answer (of ``bag`` before
    restamping); ``client``: the DDS side (default ``EchoClient`` or ``GoalClient``). Counted
    too: the answers to no pose sent (``foreign``: another's)."""
    from promp_predictor.ros.replay_client import EchoClient, GoalClient

    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    echo = target == "echo"
    cmd = [sys.executable, "-m", "promp_predictor.ros.echo"] if echo else setup.command()
    sent = restamped(bag, time.time_ns())
    shift = sent.poses[0].stamp_ns - bag.poses[0].stamp_ns
    capture, usage, returncode, stderr = drive_process(
        cmd, _node_env(domain, None), domain, sent, 1.0,
        client_type=client or (EchoClient if echo else GoalClient))
    published: dict[int, float] = {}
    for stamp, t in capture.published:
        published.setdefault(stamp, t)
    latencies = [(t - published[s]) * 1e3 for s, t in capture.goals if s in published]
    answered = {s for s, _ in capture.goals}
    counts = capture.diagnostics[-1][1] if capture.diagnostics else {}
    row = {"poses": len(capture.published), "answered": len(answered),
           "foreign": len(answered.difference(published)),
           "latency_ms": latency_summary(latencies),
           "cpu_ms_per_pose": 1e3 * usage["node_cpu_s"] / max(len(capture.published), 1),
           "cpu_percent": usage["node_cpu_percent"], "rss_mb_end": usage["node_rss_mb_end"],
           "returncode": returncode, "stderr_tail": stderr[-2000:]}
    if not echo:
        want = {s + shift for s in expected or []}
        row.update(stream_predictions=len(want), missed=len(want - answered),
                   received=int(counts.get("received", -1)),
                   skipped=int(counts.get("slot_overwrites", -1)),
                   adapted=int(counts.get("adapt_adapted", 0)))
    return row


def compared(echo: dict, node: dict) -> dict:
    """The node's p50 and p99 as multiples of the echo's."""
    e, n = echo["latency_ms"], node["latency_ms"]
    return {f"{k}_ratio": (n[k] / e[k] if e[k] and n[k] is not None else None)
            for k in ("p50", "p99")}


def _run_pair(bag: BagData, domain: int, setup: NodeSetup, say: Callable[[str], None],
              what: str, with_echo: bool = True) -> dict:
    """The echo (unless not ``with_echo``: the node alone, no ratios) and then the node."""
    expected = stream_stamps(bag, setup)
    out = {}
    if with_echo:
        say(f"end to end: {what}: the bare rclpy echo")
        out["echo"] = drive("echo", bag, domain)
    say(f"end to end: {what}: the node ({setup.params['method']})")
    out["node"] = drive("node", bag, domain, setup, expected)
    return out | (compared(out["echo"], out["node"]) if with_echo else {})


def run_e2e(duration_s: float = 60.0, rates_hz: tuple[float, ...] = (100.0, 1000.0),
            method: str | None = None, progress: Callable[[str], None] | None = None,
            domain_id: int | None = None, model_path: str | Path | None = None,
            with_echo: bool = True, params_path: str | Path | None = None) -> dict:
    """At each input rate, the echo then the node under the same driver; the numbers of each
    (``with_echo`` False: the node's only). ``method``, ``model_path`` and ``params_path``: as
    ``NodeSetup``."""
    say = progress or (lambda _m: None)
    domain = default_domain_id() if domain_id is None else int(domain_id)
    setup = NodeSetup(model_path, method, params_path)
    out = {"duration_s": duration_s, **_described(setup), "load_before": os.getloadavg(),
           "runs": {}}
    with tempfile.TemporaryDirectory(prefix="promp_e2e_") as tmp:
        for rate_hz in rates_hz:
            path = Path(tmp) / f"stream_{int(rate_hz)}hz"
            write_bag(path, stream_for(duration_s, rate_hz))
            out["runs"][f"{rate_hz:g}"] = _run_pair(
                read_bag(path), domain, setup, say, f"{duration_s:g} s at {rate_hz:g} Hz",
                with_echo)
    out["load_after"] = os.getloadavg()
    return out


def run_e2e_bag(bag: str | Path, model_path: str | Path | None = None,
                pose_topic: str | None = None, method: str | None = None,
                progress: Callable[[str], None] | None = None,
                domain_id: int | None = None, params_path: str | Path | None = None) -> dict:
    """A recorded bag (its own rate and length) through the echo and the node."""
    domain = default_domain_id() if domain_id is None else int(domain_id)
    recorded = read_bag(bag, pose_topic)
    stamps = recorded.stamps_ns
    duration = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0
    rate_hz = (len(stamps) - 1) / duration if duration > 0 else 0.0
    setup = NodeSetup(model_path, method, params_path)
    out = {"duration_s": duration, **_described(setup), "bag": str(bag),
           "load_before": os.getloadavg()}
    out["runs"] = {f"{rate_hz:.0f}": _run_pair(recorded, domain, setup,
                                               progress or (lambda _m: None),
                                               f"{bag} ({duration:.0f} s, {rate_hz:.0f} Hz)")}
    out["load_after"] = os.getloadavg()
    return out


def _described(setup: NodeSetup) -> dict:
    """The method, model ("demo" for the shipped one) and parameter file of a run."""
    params = setup.params
    model = params["model_path"]
    return {"method": params["method"],
            "model": "demo" if Path(model) == Path(demo_model_path()) else model,
            "params": None if setup.params_path is None else str(setup.params_path)}


def _ms(lat: dict) -> str:
    return "-" if lat["p50"] is None else f"{lat['p50']:.2f} / {lat['p99']:.2f}"


def _ratio(r: dict, digits: int = 1) -> str:
    if r["p50_ratio"] is None or r["p99_ratio"] is None:
        return "-"
    return f"{r['p50_ratio']:.{digits}f}x / {r['p99_ratio']:.{digits}f}x"


def format_e2e(results: dict) -> str:
    """The table of ``run_e2e``: per rate, the echo's and the node's latency, their ratio, CPU
    per pose, what the node answered and skipped (with a parameter file, the reaches it adapted
    on); then the load average."""
    with_file = bool(results.get("params"))
    rows = [["input Hz", "poses", "echo p50 / p99 ms", "node p50 / p99 ms", "ratio p50 / p99",
             "node max ms", "CPU ms/pose echo / node", "echo answered/sent",
             "node answered/stream", "received", "skipped", *(["adapted"] if with_file else [])]]
    for rate, r in results["runs"].items():
        e, n = r["echo"], r["node"]
        rows.append([rate, str(n["poses"]), _ms(e["latency_ms"]), _ms(n["latency_ms"]),
                     _ratio(r), "-" if n["latency_ms"]["max"] is None
                     else f"{n['latency_ms']['max']:.1f}",
                     f"{e['cpu_ms_per_pose']:.3f} / {n['cpu_ms_per_pose']:.3f}",
                     f"{e['answered']}/{e['poses']}",
                     f"{n['stream_predictions'] - n['missed']}/{n['stream_predictions']}",
                     str(n["received"]), str(n["skipped"]),
                     *([str(n.get("adapted", 0))] if with_file else [])])
    source = f", {results['bag']}" if results.get("bag") else ""
    load = " -> ".join(f"{v[0]:.2f}" for v in (results["load_before"], results["load_after"]))
    if with_file:
        source += f", parameters {results['params']}"
    return (f"end to end over DDS, {results['method']}, model {results['model']}{source}, "
            f"{results['duration_s']:g} s per run; echo and node under one driver\n"
            + format_rows(rows) + f"\nload average (1 min) before -> after: {load}")
