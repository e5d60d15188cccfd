"""Replay a bag through the ROS node over DDS, on loopback, and score what comes back.

``replay_bag`` starts the node as a subprocess in a DDS domain of its own, with discovery limited
to this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), waits for its latched
``~/classes``, publishes the bag's poses as their recorded CDR bytes on ``/promp_predictor/pose``
at the recorded timing (scaled by ``rate``, on a monotonic-clock schedule), collects every label,
stops the node with SIGINT and returns ``report.online_report`` with the end-to-end latency
(pose published -> label received).

Matching a label to its pose: the node publishes, per snapshot, ``~/goal`` (stamped with the
newest pose used) and then ``~/label``, both reliable. Each topic arrives in publication order,
so the k-th label answers the k-th goal; if their counts differ (a lost message), each label is
paired with the newest goal received before it instead.
"""

from __future__ import annotations

import argparse
import bisect
import gc
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path

import promp_predictor

from .bagfile import labelled_segments, read_bag
from .constants import NODE_NAME, NONE_LABEL, NS
from .dataset import atomic_write_json
from .param_file import load_params
from .report import format_online_report, online_report

POSE_TOPIC = f"/{NODE_NAME}/pose"
TEXT_KEYS = ("model_path", "method", "classes")  # diagnostics values kept as text


class ReplayError(RuntimeError):
    """The node did not start, or the replay could not run; the message says why."""


def default_domain_id() -> int:
    """A DDS domain for this process (100-199: away from the tests' 40-99 and the CI's 31)."""
    return 100 + os.getpid() % 100


def node_command(node_cmd: Sequence[str] | str | None = None, params_path: str | None = None,
                 model_path: str | None = None, method: str | None = None) -> list[str]:
    """The node's command line: ``node_cmd`` (default: this Python running the module) plus
    the ROS arguments for the parameter file, the model and the method."""
    if node_cmd is None:
        cmd = [sys.executable, "-m", "promp_predictor.node"]
    elif isinstance(node_cmd, str | os.PathLike):
        cmd = [os.fspath(node_cmd)]
    else:
        cmd = [os.fspath(c) for c in node_cmd]
    ros = []
    if params_path is not None:
        ros += ["--params-file", str(Path(params_path).resolve())]
    if model_path is not None:
        ros += ["-p", f"model_path:={Path(model_path).resolve()}"]
    if method is not None:
        ros += ["-p", f"method:={method}"]
    return [*cmd, "--ros-args", *ros] if ros else cmd


def ros_env(domain_id: int, base: dict | None = None) -> dict:
    """An environment with DDS confined to loopback in ``domain_id``."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_STATIC_PEERS"] = ""
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _tail(path_or_file, limit: int = 4000) -> str:
    try:
        path_or_file.flush()
        path_or_file.seek(0)
        text = path_or_file.read().decode(errors="replace")
    except (OSError, ValueError):
        return ""
    return text[-limit:].strip()


def stop_process(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    """SIGINT, wait, then kill. The exit code (negative: the signal that ended it)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10.0)
    return proc.returncode


def _value(text: str) -> int | float | str:
    """A diagnostics value as the number it holds, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def process_usage(pid: int) -> tuple[float, float]:
    """CPU time (s, user + system) and resident memory (MB) of a process, from /proc."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        rss = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, IndexError, ValueError):
        return math.nan, math.nan
    return cpu, rss


def _pair(goals: list[tuple[int, float]], labels: list[tuple[str, float]]
          ) -> tuple[list[tuple[int, str, float]], str]:
    """(stamp, label, label receive time) per label, and how they were paired."""
    if len(goals) == len(labels):
        return [(s, lab, t) for (s, _), (lab, t) in zip(goals, labels)], "index"
    times = [t for _, t in goals]
    out = []
    for lab, t in labels:
        i = bisect.bisect_right(times, t) - 1
        if i >= 0:
            out.append((goals[i][0], lab, t))
    return out, "receive_time"


def replay_bag(
    bag_path: str | Path,
    model_path: str | Path | None = None,
    params_path: str | Path | None = None,
    rate: float = 1.0,
    method: str | None = None,
    domain_id: int | None = None,
    node_cmd: Sequence[str] | str | None = None,
    startup_timeout: float = 60.0,
    settle_s: float = 1.0,
) -> dict:
    """Replay ``bag_path`` through the node and score it (see the module docstring).

    ``model_path`` None lets the node use its default (the demo model); ``params_path`` is a
    ``ros__parameters`` YAML passed with ``--params-file``; ``method`` overrides its method.
    The result is ``report.online_report`` plus ``bag``, ``method``, ``threshold``, ``counts``
    (the node's last diagnostics) and ``replay`` (poses published, labels received, poses never
    answered, pairing, node exit code and command).
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number, got {rate!r}")
    if model_path is not None and not Path(model_path).is_file():
        raise FileNotFoundError(f"{model_path}: no such model file")
    if params_path is not None:
        load_params(params_path, NODE_NAME, extra_keys=("model_path",))  # fail early, clearly
    bag = read_bag(bag_path)
    if not bag.poses:
        raise ValueError(f"{bag_path}: no poses to replay")
    segments = labelled_segments(bag)
    domain = default_domain_id() if domain_id is None else int(domain_id)
    if not 0 <= domain <= 232:
        raise ValueError(f"domain_id must be in [0, 232], got {domain}")
    cmd = node_command(node_cmd, params_path, model_path, method)
    env = ros_env(domain)
    if node_cmd is None:  # run this very package, wherever it is imported from
        root = str(Path(promp_predictor.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)

    saved_env = {k: os.environ.get(k) for k in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")}
    os.environ.update({k: env[k] for k in saved_env})
    out_file = tempfile.TemporaryFile()
    err_file = tempfile.TemporaryFile()
    proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=out_file,
                            stderr=err_file)
    context = Context()
    node = executor = None
    returncode = None
    gc_was_enabled = gc.isenabled()
    try:
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node(f"promp_predictor_replay_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        classes: list[list[str]] = []
        goals: list[tuple[int, float]] = []
        labels: list[tuple[str, float]] = []
        diagnostics: list[tuple[float, dict]] = []

        def on_goal(msg: PointStamped) -> None:
            goals.append((msg.header.stamp.sec * NS + msg.header.stamp.nanosec,
                          time.monotonic()))

        def on_label(msg: String) -> None:
            labels.append((msg.data, time.monotonic()))

        def on_diag(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.name.startswith(f"{NODE_NAME}:"):
                    diagnostics.append((time.monotonic(),
                                        {kv.key: kv.value if kv.key in TEXT_KEYS
                                         else _value(kv.value) for kv in status.values}))

        # goal before label: when both are ready at once the executor takes the goal first
        goal_sub = node.create_subscription(PointStamped, f"/{NODE_NAME}/goal", on_goal,
                                            reliable)
        label_sub = node.create_subscription(String, f"/{NODE_NAME}/label", on_label, reliable)
        node.create_subscription(String, f"/{NODE_NAME}/classes",
                                 lambda m: classes.append(json.loads(m.data)), latched)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
        pose_pub = node.create_publisher(PoseStamped, POSE_TOPIC,
                                         QoSProfile(depth=100,
                                                    reliability=ReliabilityPolicy.RELIABLE))

        deadline = time.monotonic() + startup_timeout
        while not (classes and pose_pub.get_subscription_count() > 0
                   and goal_sub.get_publisher_count() > 0
                   and label_sub.get_publisher_count() > 0):
            if proc.poll() is not None:
                raise ReplayError(f"the node exited with code {proc.returncode} before it was "
                                  f"ready: {' '.join(cmd)}\n{_tail(err_file)}")
            if time.monotonic() > deadline:
                raise ReplayError(f"the node did not come up within {startup_timeout:g} s (no "
                                  f"{NODE_NAME}/classes or no matched topics): {' '.join(cmd)}"
                                  f"\n{_tail(err_file)}")
            executor.spin_once(timeout_sec=0.1)

        # No collection pauses in the measurement: what is allocated so far is frozen (see
        # node.main), and the collector stays off while the poses go out, or its passes over
        # the growing lists of answers would stall the publisher and send poses in bursts.
        gc.freeze()
        gc.disable()
        published: dict[int, float] = {}
        failure: list[BaseException] = []
        stamp0 = bag.poses[0].stamp_ns

        def publish_all() -> None:
            try:
                start = time.monotonic() + 0.1
                for record in bag.poses:
                    target = start + (record.stamp_ns - stamp0) / NS / rate
                    delay = target - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    published.setdefault(record.stamp_ns, time.monotonic())
                    pose_pub.publish(record.raw)
            except BaseException as exc:  # reported by the main thread
                failure.append(exc)

        publisher = threading.Thread(target=publish_all, name="replay_publisher", daemon=True)
        usage_start, wall_start = process_usage(proc.pid), time.monotonic()
        publisher.start()
        while publisher.is_alive():
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None:
                raise ReplayError(f"the node exited with code {proc.returncode} during the "
                                  f"replay\n{_tail(err_file)}")
        if failure:
            raise ReplayError(f"publishing failed: {failure[0]!r}")
        usage_end, wall_end = process_usage(proc.pid), time.monotonic()
        last_pose = time.monotonic()
        end = last_pose + settle_s
        while time.monotonic() < end:  # stragglers
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 3.0
        while time.monotonic() < end and not (diagnostics and diagnostics[-1][0] > last_pose):
            executor.spin_once(timeout_sec=0.05)
        returncode = stop_process(proc)
    finally:
        if gc_was_enabled:
            gc.enable()
        if returncode is None and proc.poll() is None:
            returncode = stop_process(proc)
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        stderr_tail = _tail(err_file)
        out_file.close()
        err_file.close()

    pairs, pairing = _pair(goals, labels)
    predictions = [(stamp, None if lab == NONE_LABEL else lab) for stamp, lab, _ in pairs]
    latencies = [(t - published[s]) * 1e3 for s, _, t in pairs if s in published]
    report = online_report(classes[-1], segments, predictions, latencies)
    answered = {s for s, _ in goals}
    stamps = [p.stamp_ns for p in bag.poses]
    in_movement = [s for s in stamps if any(a <= s <= b for a, b, _ in segments)]
    answered_sorted = sorted(answered)
    silent = [
        label for a, b, label in segments
        if bisect.bisect_right(answered_sorted, b) == bisect.bisect_left(answered_sorted, a)
    ]
    counts = diagnostics[-1][1] if diagnostics else {}
    return {
        **report,
        "bag": str(bag_path),
        "model": counts.get("model_path", None if model_path is None else str(model_path)),
        "method": counts.get("method", method),
        "threshold": float(counts["threshold"]) if "threshold" in counts else None,
        "counts": counts,
        "replay": {
            "rate": float(rate),
            "domain_id": domain,
            "poses_published": len(published),
            "labels_received": len(labels),
            "goals_received": len(goals),
            "pairing": pairing,
            "answered_poses": len(answered & set(stamps)),
            "unanswered_poses": len(set(stamps) - answered),
            "unanswered_in_movements": len(set(in_movement) - answered),
            "movements_without_predictions": len(silent),
            "node_cmd": cmd,
            "node_returncode": returncode,
            "node_cpu_percent": 100.0 * (usage_end[0] - usage_start[0])
            / max(wall_end - wall_start, 1e-9),
            "node_rss_mb_start": usage_start[1],
            "node_rss_mb_end": usage_end[1],
            "duration_s": wall_end - wall_start,
            "node_stderr_tail": stderr_tail[-2000:],
        },
    }


def format_replay_summary(report: dict) -> str:
    """One line of what went over DDS: poses out and in, labels, what the node left unanswered."""
    r, counts = report["replay"], report["counts"]
    return (f"{r['poses_published']} poses published, {counts.get('received', '?')} received by "
            f"the node, {r['labels_received']} labels, {r['unanswered_poses']} poses never "
            f"answered ({r['unanswered_in_movements']} during labelled movements); snapshots "
            f"dropped by the worker's slot: {counts.get('slot_overwrites', '?')}")


def main(argv: list[str] | None = None) -> int:
    """``python -m promp_predictor.replay BAG [--model M] [--params P] [--rate R] ...``"""
    p = argparse.ArgumentParser(prog="python -m promp_predictor.replay",
                                description="Replay a bag through the ROS node on loopback.")
    p.add_argument("bag")
    p.add_argument("--model")
    p.add_argument("--params")
    p.add_argument("--method")
    p.add_argument("--rate", type=float, default=1.0)
    p.add_argument("--domain-id", type=int)
    p.add_argument("--node-cmd", help="the node executable (default: python -m ...node)")
    p.add_argument("--json", help="write the report as JSON")
    args = p.parse_args(argv)
    try:
        report = replay_bag(args.bag, args.model, args.params, args.rate, args.method,
                            args.domain_id, args.node_cmd)
    except (ReplayError, ValueError, OSError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 1
    print(format_online_report(report))
    print("\n" + format_replay_summary(report))
    if args.json:
        atomic_write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
