"""Two wrists side by side (``bench --e2e --wrists 2``): in one run, the bare rclpy echo (the
floor), one node alone fed one stream, then two node processes, namespaces ``left`` and
``right`` (each ``~/pose`` remapped to a pose topic of its own, as a user runs them), each fed
its own stream at the same time (two synthetic streams of different movements, seeds, at the
same rate), then the one node alone again (the two alone: the noise of a run). Reported per
node as ``bench_e2e`` does (latency pose -> ``~/goal`` p50, p99 and max, CPU per pose, the
node's and its driver's, the poses answered against the predictions ``stream`` makes, the poses
received, the snapshots skipped, the answers to poses it was not sent), with the ratios of each
node's p50 and p99 to the first single run's and to the echo's, and the load average before and
after.

Every node, and the echo, is driven by a driver process of its own (``python -m
promp_predictor.ros.bench_wrists JOB.json --ros-args -r ...``, running ``bench_e2e.drive``): the
two wrists' publisher threads and executors then share no interpreter lock, so that the driver
is not what slows a wrist down, and the single node's driver is the very same, so that the two
figures differ by the other node beside alone. Each driver says ``ready`` on stdout once its
node is connected and publishes on the parent's ``go`` (stdin), sent when every driver is
ready: the two streams go out together (within a few ms; each on its driver's own schedule). A
driver takes its wrist's remaps on its command line, as any ROS program does (its context reads
them), so that ``replay_client``'s clients serve a node in a namespace unchanged.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from functools import partial
from math import nan
from pathlib import Path

from promp_predictor.constants import (
    CLASSES_TOPIC,
    GOAL_TOPIC,
    LABEL_TOPIC,
    NODE_NAME,
    POSE_TOPIC,
    PROBABILITIES_TOPIC,
    node_topic,
)
from promp_predictor.core.tables import format_rows
from promp_predictor.recordings.bagfile import read_bag, write_bag
from promp_predictor.ros.bench_e2e import (
    SEED,
    NodeSetup,
    _described,
    _ms,
    _ratio,
    compared,
    drive,
    stream_for,
    stream_stamps,
)
from promp_predictor.ros.replay import ReplayError, _node_env, _tail
from promp_predictor.ros.replay_client import EchoClient, GoalClient
from promp_predictor.ros.ros_env import default_domain_id, stop_process

WRISTS = ("left", "right")
SEEDS = {"left": SEED, "right": SEED + 1}  # the movements of each wrist's stream
READY, GO = "ready", "go"
CLIENT_TOPICS = (GOAL_TOPIC, LABEL_TOPIC, CLASSES_TOPIC, PROBABILITIES_TOPIC)


def wrist_pose_topic(wrist: str) -> str:
    """The pose topic of ``wrist`` (as a motion capture's: the node's ``~/pose`` remapped)."""
    return f"/wrists/{wrist}/pose"


def wrist_setup(setup: NodeSetup, wrist: str) -> NodeSetup:
    """``setup`` for the node of ``wrist``: in the namespace ``wrist``, ``~/pose`` remapped to
    the wrist's pose topic."""
    return replace(setup, namespace=wrist,
                   ros_args=("-r", f"{POSE_TOPIC}:={wrist_pose_topic(wrist)}"))


def driver_args(wrist: str | None) -> list[str]:
    """The driver's ROS arguments for ``wrist`` (None: the echo's, none): the node's topics the
    clients name (``/promp_predictor/...``) remapped to the wrist's node."""
    if wrist is None:
        return []
    remaps = [f"{node_topic(POSE_TOPIC)}:={wrist_pose_topic(wrist)}"]
    remaps += [f"{node_topic(t)}:=/{wrist}{node_topic(t)}" for t in CLIENT_TOPICS]
    return ["--ros-args", *(a for r in remaps for a in ("-r", r))]


class StartTogether:
    """A driver's client that, once connected, says ``ready`` on stdout and sends its poses on
    ``go`` from stdin."""

    _started = False

    def connected(self) -> bool:
        if not super().connected():
            return False
        if not self._started:
            self._started = True
            print(READY, flush=True)
            if sys.stdin.readline().strip() != GO:
                raise ReplayError("the benchmark gave no go")
        return True


class EchoDriver(StartTogether, EchoClient):
    """The echo's side."""


class WristDriver(StartTogether, GoalClient):
    """A wrist's node's side; of ``/diagnostics``, its node's status alone."""

    def __init__(self, domain_id: int, probabilities: bool = False,
                 wrist: str = WRISTS[0]) -> None:
        self.wrist = wrist
        super().__init__(domain_id, probabilities)

    def _on_diag(self, msg) -> None:
        prefix = f"{self.wrist}/"
        msg.status = [s for s in msg.status if s.name.startswith(f"{prefix}{NODE_NAME}:")]
        for status in msg.status:
            status.name = status.name[len(prefix):]
        super()._on_diag(msg)


def main(argv: Sequence[str] | None = None) -> int:
    """A driver: ``python -m promp_predictor.ros.bench_wrists JOB.json [--ros-args ...]``; the
    job's row (``bench_e2e.drive``, with the driver's own CPU time per pose, from the node's
    start to its stop) written to its ``out``."""
    job = json.loads(Path((sys.argv if argv is None else argv)[1]).read_text())
    client = EchoDriver if job["wrist"] is None else partial(WristDriver, wrist=job["wrist"])
    setup = NodeSetup(**job["setup"] | {"ros_args": tuple(job["setup"]["ros_args"])})
    bag, cpu_s = read_bag(job["bag"]), time.process_time()
    row = drive(job["target"], bag, job["domain"], setup, job["expected"], client=client)
    row["driver_cpu_ms_per_pose"] = 1e3 * (time.process_time() - cpu_s) / max(row["poses"], 1)
    Path(job["out"]).write_text(json.dumps(row))
    return 0


def drive_together(jobs: Sequence[dict], tmp: Path, timeout_s: float) -> list[dict]:
    """A driver process per job, all publishing once every one is connected; their rows."""
    procs: list[tuple[subprocess.Popen, object]] = []
    with contextlib.ExitStack() as files:
        try:
            for k, job in enumerate(jobs):
                path = tmp / f"job_{k}.json"
                path.write_text(json.dumps(job | {"out": str(tmp / f"row_{k}.json")}))
                err = files.enter_context(tempfile.TemporaryFile())
                procs.append((subprocess.Popen(
                    [sys.executable, "-m", __name__, str(path), *driver_args(job["wrist"])],
                    env=_node_env(job["domain"], None), stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE, stderr=err, text=True), err))
            for proc, err in procs:
                if proc.stdout.readline().strip() != READY:
                    code, _ = stop_process(proc)
                    raise ReplayError(f"a driver stopped before its node was connected "
                                      f"(code {code})\n{_tail(err)}")
            for proc, _ in procs:
                proc.stdin.write(f"{GO}\n")
                proc.stdin.flush()
            for proc, err in procs:
                if proc.wait(timeout_s) != 0:
                    raise ReplayError(f"a driver failed (code {proc.returncode})\n{_tail(err)}")
        except subprocess.TimeoutExpired:
            raise ReplayError(f"a driver ran over {timeout_s:g} s") from None
        finally:
            for proc, _ in procs:
                stop_process(proc)
                proc.stdin.close()
                proc.stdout.close()
    return [json.loads((tmp / f"row_{k}.json").read_text()) for k in range(len(jobs))]


def wrist_jobs(duration_s: float, rate_hz: float, domain: int, setup: NodeSetup,
               tmp: Path) -> dict[str, dict]:
    """Per wrist, the job of its driver: its stream (written to ``tmp``), its node's setup and
    the stamps ``stream`` answers on it."""
    jobs = {}
    for wrist in WRISTS:
        path = tmp / f"stream_{wrist}"
        write_bag(path, stream_for(duration_s, rate_hz, SEEDS[wrist]))
        node = wrist_setup(setup, wrist)
        jobs[wrist] = {"target": "node", "wrist": wrist, "bag": str(path), "domain": domain,
                       "setup": {k: v if v is None or k in ("namespace", "ros_args") else str(v)
                                 for k, v in asdict(node).items()},
                       "expected": stream_stamps(read_bag(path), node)}
    return jobs


def side_by_side(jobs: dict[str, dict], tmp: Path, timeout_s: float) -> dict[str, dict]:
    """The wrists' nodes (``wrist_jobs``) fed at once, each its own stream: per wrist, its row."""
    return dict(zip(WRISTS, drive_together([jobs[w] for w in WRISTS], tmp, timeout_s)))


def run_wrists(duration_s: float = 60.0, rate_hz: float = 100.0, method: str | None = None,
               progress: Callable[[str], None] | None = None, domain_id: int | None = None,
               model_path: str | Path | None = None,
               params_path: str | Path | None = None) -> dict:
    """In one run: the echo, the left wrist's node alone, both wrists' nodes at once, and the
    left one alone again (the difference of the two alone: the noise of a run)."""
    say = progress or (lambda _m: None)
    domain = default_domain_id() if domain_id is None else int(domain_id)
    setup = NodeSetup(model_path, method, params_path)
    left = wrist_setup(setup, WRISTS[0])  # what the file gives /left/promp_predictor
    out = {"duration_s": duration_s, "rate_hz": rate_hz, **_described(left),
           "load_before": os.getloadavg()}
    with tempfile.TemporaryDirectory(prefix="promp_wrists_") as tmp:
        jobs = wrist_jobs(duration_s, rate_hz, domain, setup, Path(tmp))
        timeout_s = duration_s + 180.0
        say(f"two wrists: {duration_s:g} s at {rate_hz:g} Hz: the bare rclpy echo")
        echo = jobs["left"] | {"target": "echo", "wrist": None, "expected": None}
        out["echo"] = drive_together([echo], Path(tmp), timeout_s)[0]
        say(f"two wrists: the left wrist's node alone ({left.params['method']})")
        out["single"] = drive_together([jobs["left"]], Path(tmp), timeout_s)[0]
        say("two wrists: the left and the right wrist's nodes side by side")
        out["side_by_side"] = side_by_side(jobs, Path(tmp), timeout_s)
        say("two wrists: the left wrist's node alone again")
        out["single_again"] = drive_together([jobs["left"]], Path(tmp), timeout_s)[0]
    for row in (out["single_again"], *out["side_by_side"].values()):
        row["vs_single"] = compared(out["single"], row)
    for row in (out["single"], out["single_again"], *out["side_by_side"].values()):
        row["vs_echo"] = compared(out["echo"], row)
    out["load_after"] = os.getloadavg()
    return out


def format_wrists(results: dict) -> str:
    """The table of ``run_wrists``: the echo, the node alone, each of the two side by side,
    the node alone again."""
    rows = [["run", "poses", "p50 / p99 ms", "max ms", "answered", "received", "skipped",
             "foreign", "CPU ms/pose target / driver", "vs single p50 / p99",
             "vs echo p50 / p99"]]
    e = results["echo"]
    side = results["side_by_side"]
    runs = [("echo", e), ("left alone", results["single"]),
            *((f"{w} beside {o}", side[w]) for w, o in zip(WRISTS, WRISTS[::-1])),
            ("left alone again", results["single_again"])]
    for name, r in runs:
        lat = r["latency_ms"]
        node = "stream_predictions" in r
        rows.append([name, str(r["poses"]), _ms(lat),
                     "-" if lat["max"] is None else f"{lat['max']:.1f}",
                     f"{r['stream_predictions'] - r['missed']}/{r['stream_predictions']}"
                     if node else f"{r['answered']}/{r['poses']}",
                     str(r.get("received", "-")), str(r.get("skipped", "-")),
                     str(r["foreign"]),
                     f"{r['cpu_ms_per_pose']:.3f} / {r.get('driver_cpu_ms_per_pose', nan):.3f}",
                     _ratio(r["vs_single"], 2) if "vs_single" in r else "-",
                     _ratio(r["vs_echo"], 2) if "vs_echo" in r else "-"])
    load = " -> ".join(f"{v[0]:.2f}" for v in (results["load_before"], results["load_after"]))
    return (f"two wrists over DDS, {results['method']}, model {results['model']}, "
            f"{results['duration_s']:g} s at {results['rate_hz']:g} Hz per stream; a driver "
            f"process per node; answered: of the poses stream answers (echo: of those sent)\n"
            + format_rows(rows) + f"\nload average (1 min) before -> after: {load}")


if __name__ == "__main__":
    sys.exit(main())
