"""Soak test: the node fed continuous reaching motion over DDS for minutes, with model reloads and
threshold changes, and what it proves (``promp-predictor soak --minutes N``).

The node runs as a subprocess in a DDS domain of its own on loopback (as ``replay`` runs it). A
publisher thread sends synthetic continuous wrist motion (rest, reach, hold, return) as
``PoseStamped`` at ``rate_hz`` on a monotonic schedule, with synthetic header stamps; every
``reload_every_s`` the same model file is reloaded through the parameter service (setting
``model_path`` to its value), every ``threshold_every_s`` the threshold changes. The poses the node
must classify are those the deterministic ``pipeline.run_stream`` classifies on the same input;
a pose counts as classified when the node's ``~/goal`` carries its stamp.

Reported, and checked (``checks``): poses sent = received by the node; every expected pose
classified, and none missed within ``SWAP_WINDOW_S`` of a model swap; node RSS growth from minute
1 to the end at most 2%; label latency p99 of the first and the last tenth of the run within 25%
of each other; no errors and no rejections in ``/diagnostics``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from promp_predictor.constants import NODE_NAME, NS, STAMP0_NS
from promp_predictor.ros.replay_client import OwnContext

SWAP_WINDOW_S = 1.0  # poses published this long before a reload request or after its answer
THRESHOLDS = (0.7, 0.9, 0.8, 0.6)
ERROR_KEYS = ("callback_errors", "prediction_errors", "publish_errors")
RSS_GROWTH_MAX = 0.02
P99_SPREAD_MAX = 0.25


def vm_rss_mb(pid: int) -> float:
    """Resident memory of process ``pid`` in MB (``VmRSS`` of /proc/<pid>/status); nan if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return math.nan


def motion(duration_s: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Header stamps (ns) and positions of ``duration_s`` of continuous reaching at ``rate_hz``."""
    from promp_predictor.ros.bench_e2e import stream_for

    stream = stream_for(duration_s, rate_hz)
    stamps = STAMP0_NS + np.round(np.asarray(stream.t) * NS).astype(np.int64)
    return stamps, np.asarray(stream.xyz, dtype=float)


def expected_stamps(stamps: np.ndarray, xyz: np.ndarray, model_path: str | None) -> set[int]:
    """The stamps the deterministic online path (``run_stream``) predicts for, default params."""
    from promp_predictor.core.methods import make_method
    from promp_predictor.core.model_loading import load_model
    from promp_predictor.core.params import DEFAULT_PARAMS
    from promp_predictor.online.pipeline import run_stream
    from promp_predictor.online.segmenter import segmenter_config

    _, model = load_model(model_path or "")
    method = make_method(DEFAULT_PARAMS["method"], model)
    out, _ = run_stream(((int(s), "world", p) for s, p in zip(stamps, xyz)), method,
                        segmenter_config(DEFAULT_PARAMS, model.rate_hz),
                        DEFAULT_PARAMS["threshold"])
    return {o.stamp_ns for o in out}


@dataclass
class Record:
    """What the driver saw, all times monotonic s."""

    published: dict[int, float] = field(default_factory=dict)  # stamp -> publish time
    goals: list[tuple[int, float]] = field(default_factory=list)  # stamp, receive time
    labels: list[tuple[str, float]] = field(default_factory=list)  # label, receive time
    diagnostics: list[dict[str, str]] = field(default_factory=list)
    rss: list[tuple[float, float]] = field(default_factory=list)  # time, MB
    reloads: list[tuple[float, float, bool, str]] = field(default_factory=list)
    thresholds: list[tuple[float, bool]] = field(default_factory=list)
    start: float = 0.0
    end: float = 0.0


class Driver(OwnContext):
    """The client side: an rclpy context of its own that publishes poses to the node, listens to
    its goal, label and diagnostics, and sets its parameters. ``node_name`` is the node's fully
    qualified name without the leading slash (``left/promp_predictor`` under ``__ns:=/left``)."""

    def __init__(self, domain_id: int, node_name: str = NODE_NAME) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        super().__init__(domain_id, f"promp_predictor_soak_{os.getpid()}")
        self.record = Record()
        self.classes: list[str] = []
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        rec, n, base = self.record, self.node, f"/{node_name}"
        self.goal_sub = n.create_subscription(PointStamped, f"{base}/goal", lambda m: rec.goals
                                              .append((m.header.stamp.sec * NS
                                                       + m.header.stamp.nanosec,
                                                       time.monotonic())), reliable)
        self.label_sub = n.create_subscription(String, f"{base}/label", lambda m: rec.labels
                                               .append((m.data, time.monotonic())), reliable)
        n.create_subscription(String, f"{base}/classes", self._on_classes, latched)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, reliable)
        self.pose_pub = n.create_publisher(PoseStamped, f"{base}/pose", reliable)
        self.params = AsyncParameterClient(n, f"/{node_name}")
        self._pose_type = PoseStamped
        self._status_name = f"{node_name}: "

    def _on_classes(self, msg) -> None:
        self.classes = json.loads(msg.data)

    def _on_diag(self, msg) -> None:
        for status in msg.status:
            if status.name.startswith(self._status_name):
                values = {kv.key: kv.value for kv in status.values}
                values["_level"] = str(int.from_bytes(status.level, "little")
                                       if isinstance(status.level, bytes) else status.level)
                self.record.diagnostics.append(values)

    def pose(self, stamp_ns: int, xyz, frame_id: str = "world"):
        msg = self._pose_type()
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
        msg.pose.orientation.w = 1.0
        return msg

    def wait_ready(self, proc: subprocess.Popen, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while not (self.classes and self.pose_pub.get_subscription_count() > 0
                   and self.goal_sub.get_publisher_count() > 0
                   and self.label_sub.get_publisher_count() > 0):
            if proc.poll() is not None:
                raise RuntimeError(f"the node exited with code {proc.returncode} at start-up")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the node did not come up within {timeout:g} s")
            self.executor.spin_once(timeout_sec=0.1)
        if not self.params.wait_for_services(timeout_sec=timeout):
            raise RuntimeError("the node's parameter services did not come up")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)


def _publisher(driver: Driver, stamps: np.ndarray, xyz: np.ndarray, rate_hz: float,
               failure: list[BaseException]) -> threading.Thread:
    rec = driver.record

    def run() -> None:
        try:
            start = time.monotonic() + 0.1
            period = 1.0 / rate_hz
            for i, (stamp, p) in enumerate(zip(stamps.tolist(), xyz)):
                delay = start + i * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                msg = driver.pose(stamp, p)
                rec.published[stamp] = time.monotonic()
                driver.pose_pub.publish(msg)
        except BaseException as exc:  # reported by the main thread
            failure.append(exc)

    return threading.Thread(target=run, name="soak_publisher", daemon=True)


def _set_param(driver: Driver, name: str, value) -> tuple[float, object]:
    from rclpy.parameter import Parameter

    return time.monotonic(), driver.params.set_parameters([Parameter(name, value=value)])


def drive(driver: Driver, proc: subprocess.Popen, stamps: np.ndarray, xyz: np.ndarray,
          rate_hz: float, model_path: str, reload_every_s: float, threshold_every_s: float,
          progress: Callable[[str], None]) -> None:
    """Publish every pose on schedule while reloading the model, changing the threshold and
    sampling the node's RSS; then wait for the stragglers and one more diagnostics."""
    rec = driver.record
    failure: list[BaseException] = []
    thread = _publisher(driver, stamps, xyz, rate_hz, failure)
    pending: list[tuple[str, float, object]] = []
    rec.start = now = time.monotonic()
    next_reload, next_threshold, next_rss = now + reload_every_s, now + threshold_every_s, now
    next_say, k = now + 60.0, 0
    thread.start()
    while thread.is_alive():
        driver.executor.spin_once(timeout_sec=0.02)
        now = time.monotonic()
        if proc.poll() is not None:
            raise RuntimeError(f"the node exited with code {proc.returncode} during the soak")
        if now >= next_rss:
            rec.rss.append((now - rec.start, vm_rss_mb(proc.pid)))
            next_rss += 1.0
        if reload_every_s > 0 and now >= next_reload:
            pending.append(("model_path", *_set_param(driver, "model_path", model_path)))
            next_reload += reload_every_s
        if threshold_every_s > 0 and now >= next_threshold:
            pending.append(("threshold", *_set_param(driver, "threshold", THRESHOLDS[k % 4])))
            k += 1
            next_threshold += threshold_every_s
        for item in [p for p in pending if p[2].done()]:
            pending.remove(item)
            name, asked, future = item
            result = future.result().results[0]
            if name == "model_path":
                rec.reloads.append((asked, now, result.successful, result.reason))
            else:
                rec.thresholds.append((asked, result.successful))
        if now >= next_say:
            progress(f"soak: {(now - rec.start) / 60:.0f} min, {len(rec.published)} poses sent, "
                     f"{len(rec.goals)} predictions, node RSS {rec.rss[-1][1]:.1f} MB")
            next_say += 60.0
    if failure:
        raise RuntimeError(f"publishing failed: {failure[0]!r}")
    rec.end = time.monotonic()
    driver.spin_for(1.0)
    n = len(rec.diagnostics)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (pending or len(rec.diagnostics) < n + 2):
        driver.executor.spin_once(timeout_sec=0.05)
        for item in [p for p in pending if p[2].done()]:
            pending.remove(item)
    # at the end, once a reload still under way is done and the worker has let the old go
    rec.rss.append((time.monotonic() - rec.start, vm_rss_mb(proc.pid)))


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "count": 0}
    return {"p50": float(np.percentile(values, 50)), "p99": float(np.percentile(values, 99)),
            "count": len(values)}


def latency_by_tenth(rec: Record) -> dict[str, dict]:
    """Pose published to label received (ms), for the first and the last tenth of the run. The
    k-th label answers the k-th goal (both reliable, in publication order); if a message was
    lost the goal's own arrival is used instead."""
    paired = len(rec.labels) == len(rec.goals)
    times = [t for _, t in (rec.labels if paired else rec.goals)]
    span = max(rec.end - rec.start, 1e-9)
    first, last = [], []
    for (stamp, _), received in zip(rec.goals, times):
        sent = rec.published.get(stamp)
        if sent is None:
            continue
        ms = (received - sent) * 1e3
        if sent - rec.start <= span / 10:
            first.append(ms)
        elif sent - rec.start >= span * 9 / 10:
            last.append(ms)
    return {"first_tenth": _percentiles(first), "last_tenth": _percentiles(last),
            "measured_on": "label" if paired else "goal"}


def missed_around_swaps(rec: Record, expected: set[int]) -> list[int]:
    """Per model reload: the expected poses published within SWAP_WINDOW_S of it (before the
    request, after the answer) that got no prediction."""
    answered = {s for s, _ in rec.goals}
    sent = sorted((t, s) for s, t in rec.published.items() if s in expected)
    out = []
    for asked, done, _ok, _reason in rec.reloads:
        out.append(sum(1 for t, s in sent if asked - SWAP_WINDOW_S <= t <= done + SWAP_WINDOW_S
                       and s not in answered))
    return out


def rss_at(rec: Record, at_s: float, span_s: float = 10.0) -> float:
    """The median RSS sample in [at_s, at_s + span_s) s into the run (a sample taken during a
    swap holds two models for a moment), else the last one."""
    window = [mb for t, mb in rec.rss if at_s <= t < at_s + span_s]
    if window:
        return float(np.median(window))
    return rec.rss[-1][1] if rec.rss else math.nan


def summarize(rec: Record, expected: set[int], minutes: float) -> dict:
    """The soak's figures and its checks."""
    last = rec.diagnostics[-1] if rec.diagnostics else {}
    answered = {s for s, _ in rec.goals}
    from promp_predictor.online.segmenter import REJECTIONS

    errors = {k: int(last.get(k, -1)) for k in ERROR_KEYS}
    rejected = {k: int(last.get(k, -1)) for k in REJECTIONS}
    lat = latency_by_tenth(rec)
    p99_first, p99_last = lat["first_tenth"]["p99"], lat["last_tenth"]["p99"]
    spread = (abs(p99_last - p99_first) / p99_first
              if p99_first and p99_last is not None else None)
    rss_1, rss_end = rss_at(rec, 60.0), rec.rss[-1][1] if rec.rss else math.nan
    swaps = missed_around_swaps(rec, expected)
    out = {
        "minutes": minutes,
        "duration_s": rec.end - rec.start,
        "poses_sent": len(rec.published),
        "poses_received": int(last.get("received", -1)),
        "poses_classified": len(answered & set(rec.published)),
        "poses_expected": len(expected),
        "never_classified": len(expected - answered),
        "slot_overwrites": int(last.get("slot_overwrites", -1)),
        "reloads": len(rec.reloads),
        "reloads_refused": [r[3] for r in rec.reloads if not r[2]],
        "threshold_changes": len(rec.thresholds),
        "missed_around_swaps": sum(swaps),
        "missed_per_swap_max": max(swaps, default=0),
        "rss_mb_minute_1": rss_1,
        "rss_mb_end": rss_end,
        "rss_growth": (rss_end - rss_1) / rss_1 if rss_1 else None,
        "rss_mb_every_10s": [round(mb, 1) for t, mb in rec.rss[::10]],
        "latency_ms": lat,
        "p99_spread": spread,
        "diagnostics_errors": errors,
        "diagnostics_rejections": rejected,
        "diagnostics_levels_max": max((int(d["_level"]) for d in rec.diagnostics), default=-1),
    }
    out["checks"] = {
        "received_all": out["poses_received"] == out["poses_sent"],
        "classified_all": out["never_classified"] == 0,
        "no_missed_around_swaps": out["missed_around_swaps"] == 0,
        "reloads_accepted": out["reloads"] > 0 and not out["reloads_refused"],
        "rss_growth_le_2pct": out["rss_growth"] is not None
        and out["rss_growth"] <= RSS_GROWTH_MAX,
        "p99_within_25pct": spread is not None and spread <= P99_SPREAD_MAX,
        "no_errors": all(v == 0 for v in errors.values()),
        "no_rejections": all(v == 0 for v in rejected.values()),
    }
    return out


def run_soak(minutes: float, model_path: str | Path | None = None, rate_hz: float = 100.0,
             reload_every_s: float = 10.0, threshold_every_s: float = 7.0,
             domain_id: int | None = None,
             progress: Callable[[str], None] | None = None) -> dict:
    """Run the soak (see the module docstring); its figures and checks. ``model_path`` None:
    the demo model, copied to a temporary file so that it can be reloaded by path."""
    import shutil

    from promp_predictor.core.model_loading import demo_model_path
    from promp_predictor.ros.replay import node_command
    from promp_predictor.ros.ros_env import (
        default_domain_id,
        ros_env,
        stop_process,
        with_pythonpath,
    )

    say = progress or (lambda _m: None)
    if not (isinstance(minutes, int | float) and math.isfinite(minutes) and minutes > 0):
        raise ValueError(f"minutes must be a positive number, got {minutes!r}")
    domain = default_domain_id() if domain_id is None else int(domain_id)
    with tempfile.TemporaryDirectory(prefix="promp_soak_") as tmp:
        model = Path(tmp) / "model.npz"
        shutil.copyfile(model_path or demo_model_path(), model)
        stamps, xyz = motion(minutes * 60.0, rate_hz)
        say(f"soak: {len(stamps)} poses at {rate_hz:g} Hz; the deterministic stream first")
        expected = expected_stamps(stamps, xyz, str(model))
        import promp_predictor

        env = with_pythonpath(ros_env(domain),
                              str(Path(promp_predictor.__file__).resolve().parent.parent))
        err = tempfile.TemporaryFile()
        proc = subprocess.Popen(node_command(None, None, str(model)), env=env,
                                stdin=subprocess.DEVNULL, stdout=err, stderr=subprocess.STDOUT)
        driver = None
        try:
            driver = Driver(domain)
            driver.wait_ready(proc)
            say(f"soak: node up (pid {proc.pid}, RSS {vm_rss_mb(proc.pid):.1f} MB); "
                f"{minutes:g} min at {rate_hz:g} Hz, reload every {reload_every_s:g} s, "
                f"threshold every {threshold_every_s:g} s")
            drive(driver, proc, stamps, xyz, rate_hz, str(model), reload_every_s,
                  threshold_every_s, say)
        except RuntimeError as exc:
            err.seek(0)
            tail = err.read().decode(errors="replace")[-2000:]
            raise RuntimeError(f"soak: {exc}\n{tail}") from None
        finally:
            returncode, _ = stop_process(proc)
            if driver is not None:
                driver.close()
            err.seek(0)
            log = err.read().decode(errors="replace")
            err.close()
    out = summarize(driver.record, expected, minutes)
    out["rate_hz"] = rate_hz
    out["node_returncode"] = returncode
    out["node_log_tracebacks"] = log.count("Traceback")
    out["checks"]["clean_exit"] = returncode == 0 and out["node_log_tracebacks"] == 0
    return out


def format_soak(r: dict) -> str:
    """The soak's figures, a few lines."""
    lat = r["latency_ms"]
    f, la = lat["first_tenth"], lat["last_tenth"]

    def ms(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f}"

    lines = [
        f"soak {r['minutes']:g} min at {r['rate_hz']:g} Hz ({r['duration_s']:.0f} s)",
        f"poses sent {r['poses_sent']}, received {r['poses_received']}, classified "
        f"{r['poses_classified']} of {r['poses_expected']} expected (never classified "
        f"{r['never_classified']}, slot overwrites {r['slot_overwrites']})",
        f"model reloads {r['reloads']} (refused {len(r['reloads_refused'])}), threshold changes "
        f"{r['threshold_changes']}; predictions missed around the swaps: "
        f"{r['missed_around_swaps']}",
        f"node RSS at minute 1 {r['rss_mb_minute_1']:.1f} MB, at the end {r['rss_mb_end']:.1f} MB"
        f" (growth {100 * (r['rss_growth'] or 0):+.2f}%)",
        f"latency ({lat['measured_on']}) first tenth p50 {ms(f['p50'])} / p99 {ms(f['p99'])} ms, "
        f"last tenth p50 {ms(la['p50'])} / p99 {ms(la['p99'])} ms (p99 spread "
        f"{'n/a' if r['p99_spread'] is None else f'{100 * r['p99_spread']:.0f}%'})",
        f"diagnostics errors {sum(r['diagnostics_errors'].values())}, rejections "
        f"{sum(r['diagnostics_rejections'].values())}; node exit code {r['node_returncode']}",
        "checks: " + ", ".join(f"{k} {'ok' if v else 'FAILED'}" for k, v in r["checks"].items()),
    ]
    return "\n".join(lines)
