"""Tests of the ROS 2 node (``promp_predictor.ros.node``) and the replay tool over DDS.

Each test runs the node as a subprocess (``python -m promp_predictor.ros.node``, as its console
script would) and talks to it from an rclpy context of its own. DDS stays on this machine: every
process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` of its own
(conftest's ``domain_id``: held for one test alone, so parallel runs do not collide). Timeouts are
generous and nothing asserts on timing, for a loaded 2-core machine.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import REPO, node_env, stop
from std_msgs.msg import Float64MultiArray, String

from promp_predictor.constants import NS
from promp_predictor.core import MovementModel, synth
from promp_predictor.online.segmenter import REJECTIONS
from promp_predictor.recordings import bagfile
from promp_predictor.ros.replay import ReplayError, format_replay_summary, replay_bag
from promp_predictor.ros.replay_client import OwnContext

STAMP0_NS = 1_700_000_000 * NS
STEP_NS = 10_000_000  # 100 Hz
NODE = "/promp_predictor"
TABLE = ["BC", "Box", "LB", "LT"]
FIVE = ["traj1", "traj2", "traj3", "traj4", "traj5"]


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("models")
    paths = {"table": root / "table.npz", "five": root / "five.npz",
             "broken": root / "broken.npz"}
    MovementModel.from_movements(
        synth.table_set(0, dict.fromkeys(synth.TABLE_LABELS, 30))).save(paths["table"])
    MovementModel.from_movements(synth.five_set(0, 10)).save(paths["five"])
    paths["broken"].write_bytes(paths["table"].read_bytes()[:500])  # truncated
    return paths


class NodeProcess:
    """The node as a subprocess, its stderr in a temporary file."""

    def __init__(self, domain: int, *ros_args: str, cmd: list[str] | None = None,
                 env: dict | None = None) -> None:
        self.err = tempfile.TemporaryFile()
        base = cmd or [sys.executable, "-m", "promp_predictor.ros.node"]
        self.cmd = [*base, "--ros-args", *ros_args] if ros_args else base
        self.proc = subprocess.Popen(self.cmd, env=env or node_env(domain),
                                     cwd=tempfile.gettempdir(), stdin=subprocess.DEVNULL,
                                     stdout=self.err, stderr=subprocess.STDOUT)

    def stderr(self) -> str:
        self.err.flush()
        self.err.seek(0)
        return self.err.read().decode(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 30.0) -> int:
        return stop(self.proc, sig, timeout, log=self.stderr())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.err.close()


@pytest.fixture
def start_node(domain_id: int):
    started: list[NodeProcess] = []

    def start(*ros_args: str, **kwargs) -> NodeProcess:
        node = NodeProcess(domain_id, *ros_args, **kwargs)
        started.append(node)
        return node

    yield start
    for node in started:
        node.close()


class Client(OwnContext):
    """The test side: a node in its own context listening to every output of the node;
    ``~/predicted_path`` only with ``paths`` (the node fills it only while someone listens, and
    it is the largest message: the tests that do not look at it leave both sides that work)."""

    def __init__(self, domain: int, paths: bool = False) -> None:
        super().__init__(domain, f"test_client_{os.getpid()}")
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.goals: list[int] = []
        self.probas: list[tuple[list[float], str]] = []
        self.labels: list[str] = []
        self.paths: list[int] = []
        self.classes: list[list[str]] = []
        self.diagnostics: list[dict[str, str]] = []
        n = self.node
        n.create_subscription(PointStamped, f"{NODE}/goal", lambda m: self.goals.append(
            m.header.stamp.sec * NS + m.header.stamp.nanosec), reliable)
        n.create_subscription(Float64MultiArray, f"{NODE}/probabilities", lambda m: self.probas
                              .append((list(m.data), m.layout.dim[0].label)), reliable)
        self.label_sub = n.create_subscription(String, f"{NODE}/label",
                                               lambda m: self.labels.append(m.data), reliable)
        if paths:
            from nav_msgs.msg import Path as PathMsg

            n.create_subscription(PathMsg, f"{NODE}/predicted_path",
                                  lambda m: self.paths.append(len(m.poses)), reliable)
        self.classes_sub = self.subscribe_classes(self.classes)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, reliable)
        self.pose_pub = n.create_publisher(
            PoseStamped, f"{NODE}/pose", QoSProfile(depth=1000,
                                                    reliability=ReliabilityPolicy.RELIABLE))
        self.params = AsyncParameterClient(n, "promp_predictor")
        self.stamp_ns = STAMP0_NS
        self.sent = 0

    def subscribe_classes(self, into: list):
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return self.node.create_subscription(String, f"{NODE}/classes",
                                             lambda m: into.append(json.loads(m.data)), latched)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith("promp_predictor:"):
                self.diagnostics.append({kv.key: kv.value for kv in status.values}
                                        | {"status": status.message})

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str,
                   node: NodeProcess | None = None) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if node is not None and not node.alive():
                raise AssertionError(f"node exited ({node.proc.returncode}) while waiting for "
                                     f"{what}:\n{node.stderr()}")
            if time.monotonic() > deadline:
                log = node.stderr() if node is not None else ""
                raise AssertionError(f"timed out after {timeout} s waiting for {what}\n{log}")
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_ready(self, node: NodeProcess, timeout: float = 60.0) -> None:
        self.spin_until(lambda: bool(self.classes) and self.pose_pub.get_subscription_count() > 0
                        and self.label_sub.get_publisher_count() > 0, timeout,
                        "the node's classes and topics", node)
        assert self.params.wait_for_services(timeout_sec=timeout), "no parameter services"

    # ----- input -----
    def pose(self, stamp_ns: int, xyz, frame_id: str = "world") -> PoseStamped:
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in xyz)
        msg.pose.orientation.w = 1.0
        return msg

    def send(self, msgs: list[PoseStamped], period_s: float = 0.005, pub=None) -> None:
        """Publish at a steady pace from a thread while this one spins (with ``pub``, default
        the client's reliable pose publisher)."""
        pub = pub or self.pose_pub

        def run() -> None:
            start = time.monotonic()
            for i, msg in enumerate(msgs):
                delay = start + i * period_s - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                pub.publish(msg)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        while thread.is_alive():
            self.executor.spin_once(timeout_sec=0.02)
        self.sent += len(msgs)

    def stamped(self, xyz, frame_id: str = "world", step_ns: int = STEP_NS) -> list[PoseStamped]:
        """Poses every ``step_ns`` of stamp, continuing the stamps made so far."""
        msgs = []
        for p in xyz:
            self.stamp_ns += step_ns
            msgs.append(self.pose(self.stamp_ns, p, frame_id))
        return msgs

    def feed(self, xyz: np.ndarray, frame_id: str = "world") -> None:
        """Good poses every 10 ms of stamp, continuing the stamps sent so far."""
        self.send(self.stamped(xyz, frame_id))

    def set_params(self, **values):
        future = self.params.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        self.spin_until(future.done, 60.0, f"set_parameters {values}")
        return future.result().results

    def get_param(self, name: str):
        future = self.params.get_parameters([name])
        self.spin_until(future.done, 60.0, f"get_parameters {name}")
        return Parameter.from_parameter_msg(
            _named(name, future.result().values[0])).value

    def settle(self, node: NodeProcess, timeout: float = 30.0) -> dict[str, str]:
        """Wait until the node's diagnostics account for every pose sent; its last counts."""
        def done() -> bool:
            return bool(self.diagnostics) and int(self.diagnostics[-1]["received"]) >= self.sent

        self.spin_until(done, timeout, f"diagnostics counting {self.sent} poses", node)
        n = len(self.diagnostics)
        self.spin_until(lambda: len(self.diagnostics) > n, 10.0, "one more diagnostics", node)
        return self.diagnostics[-1]


def _named(name: str, value_msg):
    from rcl_interfaces.msg import Parameter as ParameterMsg

    return ParameterMsg(name=name, value=value_msg)


@pytest.fixture
def client(domain_id: int):
    c = Client(domain_id)
    yield c
    c.close()


@pytest.fixture
def path_client(domain_id: int):
    """A ``Client`` that also listens to ``~/predicted_path``."""
    c = Client(domain_id, paths=True)
    yield c
    c.close()


def movement(seed: int, label: str, rest: int = 60) -> np.ndarray:
    """Rest, a table movement to ``label``, hold, the way back, rest (each rest and the hold
    ``rest`` samples): (n, 3) at 100 Hz. The pieces meet within millimetres, far below a jump
    (max_speed 10 m/s: 0.1 m per sample)."""
    rng = np.random.default_rng(seed)
    out = synth.table_movement(rng, label, "anna").xyz
    back = synth.table_movement(rng, label, "anna").xyz[::-1]
    return np.concatenate([np.repeat(out[:1], rest, axis=0), out,
                           np.repeat(out[-1:], rest, axis=0), back,
                           np.repeat(back[-1:], rest, axis=0)])


# ----- bag replay -----
def test_bag_replay_through_the_node(tmp_path: Path, models: dict[str, Path],
                                     domain_id: int) -> None:
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=3, movements_per_class=2)
    report = replay_bag(bag, model_path=models["table"], rate=2.0, domain_id=domain_id)
    r = report["replay"]
    assert r["node_returncode"] == 0, r["node_stderr_tail"]
    assert report["movements"] == 8
    assert r["movements_without_predictions"] == 0
    assert report["predictions"] > 0 and r["labels_received"] >= report["predictions"]
    assert report["last_correct"]["all"] >= 0.75, report
    assert report["latency_ms"]["p50"] is not None and report["latency_ms"]["p50"] > 0
    assert report["classes"][:4] == TABLE
    counts = report["counts"]
    assert counts["method"] == "default" and int(counts["accepted"]) > 0
    assert all(int(counts[k]) == 0 for k in REJECTIONS)
    assert r["unanswered_poses"] + r["answered_poses"] == r["poses_published"]


def test_replay_command_reports_the_node_counters(tmp_path: Path, models: dict[str, Path],
                                                domain_id: int,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from promp_predictor.cli import main

    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=4, movements_per_class=1)
    out = tmp_path / "replay.json"
    assert main(["replay", str(bag), "--model", str(models["table"]), "--rate", "4",
                 "--json", str(out), "--domain-id", str(domain_id)]) == 0
    assert "received by the node" in capsys.readouterr().out
    data = json.loads(out.read_text())
    assert data["movements"] == 4 and data["method"] == "default"
    assert 0 < int(data["counts"]["received"]) <= data["replay"]["poses_published"]
    assert "slot_overwrites" in data["counts"] and data["replay"]["node_returncode"] == 0
    assert data["replay"]["domain_id"] == domain_id  # --domain-id


def test_a_bag_replayed_twice_is_scored_pass_by_pass(tmp_path: Path, models: dict[str, Path],
                                                     domain_id: int) -> None:
    """The same stamps again (``ros2 bag play`` twice): the node makes one time reset, and the
    replay scores each pass on its own (before, the second pass's labels fell into the first
    pass's movements and their latency was measured from the first pass's poses)."""
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=6, movements_per_class=1)
    report = replay_bag(bag, model_path=models["table"], rate=4.0, domain_id=domain_id,
                        passes=2)
    r, counts = report["replay"], report["counts"]
    assert r["node_returncode"] == 0, r["node_stderr_tail"]
    n = len(bagfile.read_bag(bag).poses)
    assert r["passes"] == 2 and r["poses_published"] == 2 * n
    assert int(counts["time_resets"]) == 1 and int(counts["received"]) <= 2 * n
    assert all(int(counts[k]) == 0 for k in REJECTIONS), counts
    assert report["movements"] == 8 and [p["movements"] for p in report["passes"]] == [4, 4]
    assert all(p["predictions"] > 0 for p in report["passes"])
    assert report["predictions"] == sum(p["predictions"] for p in report["passes"])
    assert report["latency_ms"]["max"] < 1000.0  # from each pose's own pass (bag: 10 s)
    assert r["unanswered_poses"] + r["answered_poses"] == r["poses_published"]
    assert "2 passes" in format_replay_summary(report)


def test_replay_reports_a_node_that_does_not_start(tmp_path: Path, models: dict[str, Path],
                                                   domain_id: int) -> None:
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=4, movements_per_class=1)
    with pytest.raises(ReplayError, match="cannot load the model") as info:
        replay_bag(bag, model_path=models["broken"], domain_id=domain_id)
    assert "broken.npz" in str(info.value)


# ----- bad input -----
def test_bad_input_is_rejected_counted_and_survived(client: Client, start_node,
                                                    models: dict[str, Path]) -> None:
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0")
    client.wait_ready(node)
    start = movement(1, "Box")[:1]
    client.feed(np.repeat(start, 50, axis=0))  # rest: frame "world" and a last stamp
    last = client.stamp_ns
    nxt = last + STEP_NS
    p = start[0]
    bad = [
        ("nonfinite", client.pose(nxt, (math.nan, p[1], p[2]))),
        ("nonfinite", client.pose(nxt, (p[0], math.inf, p[2]))),
        ("stamp_zero", client.pose(0, p)),
        ("stamp_duplicate", client.pose(last, p)),
        ("stamp_backwards", client.pose(last - 5_000_000, p)),
        ("frame_id", client.pose(nxt, p, "other_frame")),
        ("jump", client.pose(nxt, p + np.array([0.5, 0.0, 0.0]))),
    ]
    client.send([msg for _, msg in bad], period_s=0.02)
    labels_before = len(client.labels)
    client.feed(movement(2, "Box"))
    counts = client.settle(node)
    assert node.alive()
    assert len(client.labels) > labels_before, "no predictions after the bad input"
    expected = {k: sum(1 for kind, _ in bad if kind == k) for k in REJECTIONS}
    got = {k: int(counts[k]) for k in REJECTIONS}
    if int(counts["received"]) == client.sent:  # nothing lost in DDS: exact counts
        assert got == expected, counts
        assert int(counts["accepted"]) == client.sent - len(bad)
    else:  # pragma: no cover - a best-effort sample lost under load
        assert all(got[k] >= 1 for k in REJECTIONS), counts
    for key in ("input_rate_hz", "pose_rate_hz", "model_frame_rate_hz", "prediction_rate_hz",
                "latency_mean_ms", "latency_max_ms", "queued_taken",
                "slot_overwrites", "resets", "gaps_filled", "gap_resets", "overlong_resets",
                "model_path", "method", "followed_frame"):
        assert key in counts
    assert counts["model_path"] == str(models["table"]) and counts["method"] == "default"
    assert counts["followed_frame"] == "world"  # the first pose's, the frame_id left empty
    log = node.stderr()
    assert "rejected pose" in log and "Traceback" not in log
    assert node.stop() == 0, node.stderr()


# ----- parameters -----
def _pairs(client: Client, since: int) -> list[tuple[list[float], str]]:
    assert len(client.probas) == len(client.labels), "probabilities and labels out of step"
    return [(p, lab) for (p, _), lab in zip(client.probas[since:], client.labels[since:])]


def test_threshold_and_range_checks(client: Client, start_node,
                                    models: dict[str, Path]) -> None:
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0")
    client.wait_ready(node)
    client.feed(movement(3, "LT"))
    client.settle(node)
    first = _pairs(client, 0)
    assert first and all(lab in TABLE for _, lab in first)  # threshold 0: always a class

    (result,) = client.set_params(threshold=1.0)
    assert result.successful, result.reason
    assert client.get_param("threshold") == 1.0
    n = len(client.labels)
    client.feed(movement(4, "LT"))
    client.settle(node)
    second = _pairs(client, n)
    assert second and any(lab == "None" for _, lab in second)
    for proba, lab in second:  # the default method: a label iff the class reaches threshold
        assert (lab == "None") == (max(proba) < 1.0)

    for name, value, words in (("threshold", 1.5, "threshold"), ("reset_time", -1.0, "reset_time"),
                               ("max_gap", 0.0, "max_gap"), ("min_points", 0, "min_points"),
                               ("method", "bogus", "method"), ("threshold", math.nan, "threshold"),
                               ("max_points", 2, "max_points"), ("threshold", 1, "type")):
        (result,) = client.set_params(**{name: value})
        assert not result.successful, (name, value)
        assert words in result.reason.lower(), result.reason
    assert client.get_param("threshold") == 1.0
    assert client.get_param("reset_time") == 0.3

    results = client.set_params(reset_time=0.4, min_points=5)  # rebuilds the segmenter
    assert all(r.successful for r in results), [r.reason for r in results]
    n = len(client.labels)
    client.feed(movement(5, "LB"))
    counts = client.settle(node)
    assert len(client.labels) > n
    assert int(counts["accepted"]) == client.sent
    assert node.alive()
    assert node.stop() == 0, node.stderr()


def test_model_swap_and_refused_model(client: Client, start_node,
                                      models: dict[str, Path]) -> None:
    node = start_node("-p", f"model_path:={models['table']}")
    client.wait_ready(node)
    assert client.classes[-1] == TABLE

    for bad in (models["broken"], models["broken"].with_name("missing.npz")):
        (result,) = client.set_params(model_path=str(bad))
        assert not result.successful
        assert str(bad) in result.reason and "model" in result.reason
    assert client.get_param("model_path") == str(models["table"])
    client.feed(movement(6, "BC"))
    client.settle(node)
    assert client.probas and all(len(p) == 4 and lab == ",".join(TABLE)
                                 for p, lab in client.probas)
    assert client.classes[-1] == TABLE

    (result,) = client.set_params(model_path=str(models["five"]))
    assert result.successful, result.reason
    client.spin_until(lambda: client.classes[-1] == FIVE, 30.0, "the new classes", node)
    late: list[list[str]] = []  # a late subscriber gets the latched, new class list
    client.subscribe_classes(late)
    client.spin_until(lambda: bool(late), 30.0, "latched classes for a late subscriber", node)
    assert late[-1] == FIVE
    n = len(client.probas)
    five = synth.five_set(1, 1)[0].xyz
    client.feed(np.concatenate([np.repeat(five[:1], 60, axis=0), five]))
    client.settle(node)
    new = client.probas[n:]
    assert new and all(len(p) == 5 and lab == ",".join(FIVE) for p, lab in new)
    assert all(lab in [*FIVE, "None"] for lab in client.labels[n:])

    (result,) = client.set_params(method="euclidean")
    assert result.successful, result.reason
    assert client.get_param("method") == "euclidean"
    assert node.stop(signal.SIGTERM) == 0, node.stderr()  # SIGTERM is a clean stop too


# ----- start-up -----
@pytest.mark.parametrize("case", ["missing", "broken", "out_of_range"])
def test_bad_startup_exits_nonzero_with_one_line(case: str, start_node,
                                                 models: dict[str, Path]) -> None:
    args = {
        "missing": ("-p", f"model_path:={models['table'].with_name('nope.npz')}"),
        "broken": ("-p", f"model_path:={models['broken']}"),
        "out_of_range": ("-p", f"model_path:={models['table']}", "-p", "threshold:=1.5"),
    }[case]
    node = start_node(*args)
    code = node.proc.wait(60)
    log = node.stderr()
    assert code != 0
    assert "Traceback" not in log
    errors = [line for line in log.splitlines() if "FATAL" in line or "ERROR" in line]
    assert len(errors) == 1, log
    word = {"missing": "nope.npz", "broken": "broken.npz", "out_of_range": "threshold"}[case]
    assert word in errors[0]


def sigint_blocked(pid: int) -> bool | None:
    """Whether process ``pid`` holds SIGINT back (its main thread's mask, /proc/PID/status
    SigBlk), as ``node_entry`` does while the node's modules import; None once it is gone."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    (mask,) = [line.split()[1] for line in status.splitlines() if line.startswith("SigBlk:")]
    return bool(int(mask, 16) >> (signal.SIGINT - 1) & 1)


def wait_for(cond: Callable[[], bool], node: NodeProcess, what: str) -> None:
    """Poll ``cond`` every millisecond while the node runs (two minutes at most)."""
    deadline = time.monotonic() + 120.0
    while not cond():
        assert node.alive(), f"exited ({node.proc.returncode}) before {what}:\n{node.stderr()}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}:\n{node.stderr()}"
        time.sleep(0.001)


@pytest.mark.skipif(sigint_blocked(os.getpid()) is None, reason="no /proc/PID/status SigBlk")
@pytest.mark.parametrize("moment", ["imports+0.05s", "imports done", "listening"])
def test_ctrl_c_while_the_node_starts_is_quiet(moment: str, start_node) -> None:
    """SIGINT at a moment of the start-up of the ``node`` command (``node_entry``, what ``ros2
    run`` runs), each found by an event, not a delay from the spawn (on a loaded machine the
    interpreter alone can take longer than any fixed delay): 50 ms after its code runs and
    holds SIGINT back for the imports (seen in /proc: SigBlk), the moment the imports are done
    (SIGINT let through again: rclpy.init, the model), and once it logs that it listens. What
    the user sees: during the imports nothing at all and exit code 130; after them exit code
    0 (130 where the signal beats node_entry's last lines); never a traceback or an
    interpreter error. (Before node_entry runs, the interpreter itself starts: a SIGINT there,
    e.g. before ``site`` is imported, gets CPython's own "Fatal Python error", whatever this
    package does; the old 50 ms after the spawn landed there on a loaded machine.)"""
    node = start_node(cmd=[sys.executable, "-m", "promp_predictor.ros.node_entry"])
    pid = node.proc.pid
    wait_for(lambda: sigint_blocked(pid), node, "its imports")
    if moment == "imports+0.05s":
        time.sleep(0.05)
    elif moment == "imports done":
        wait_for(lambda: not sigint_blocked(pid), node, "the end of its imports")
    else:
        wait_for(lambda: "listening on" in node.stderr(), node, "'listening on'")
    before = sigint_blocked(pid)
    node.proc.send_signal(signal.SIGINT)
    during_imports = before and sigint_blocked(pid)  # pending, still held back
    try:
        code = node.proc.wait(60)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"the node did not stop on SIGINT:\n{node.stderr()}") from None
    log = node.stderr()
    for seen in ("Traceback", "Fatal Python error", "Exception ignored", "ERROR", "FATAL"):
        assert seen not in log, (code, log)
    if during_imports:
        assert (code, log) == (130, ""), (code, log)
    else:
        assert code in ((0,) if moment == "listening" else (0, 130)), (code, log)


@pytest.mark.parametrize("cls", ["QuietExecutor", "SingleThreadedExecutor"])
def test_an_executor_cut_short_by_ctrl_c_is_quiet(cls: str, monkeypatch) -> None:
    """What the "listening" moment above caught now and then: a KeyboardInterrupt inside
    rclpy's Executor.__init__ left an object whose __del__ raised (printed as "Exception
    ignored"). The node's executor is quiet; rclpy's own is the control."""
    import gc

    import rclpy
    import rclpy.executors
    from rclpy.context import Context

    from promp_predictor.ros.node import QuietExecutor

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    make = {"QuietExecutor": QuietExecutor,
            "SingleThreadedExecutor": rclpy.executors.SingleThreadedExecutor}[cls]
    unraisable: list = []
    context = Context()
    rclpy.init(context=context)
    try:
        monkeypatch.setattr(rclpy.executors, "SignalHandlerGuardCondition", interrupted)
        monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
        with pytest.raises(KeyboardInterrupt):
            make(context=context)
        gc.collect()
    finally:
        rclpy.try_shutdown(context=context)
    assert bool(unraisable) == (cls == "SingleThreadedExecutor"), unraisable


@pytest.mark.skipif(not (REPO / "promp_predictor" / "data" / "demo_model.npz").exists(),
                    reason="no demo model built")
def test_default_is_the_demo_model(client: Client, start_node) -> None:
    node = start_node()
    client.wait_ready(node)
    assert client.classes[-1] == TABLE
    assert node.stop() == 0, node.stderr()
    assert "demo model" in node.stderr()


def test_defaults_agree_everywhere() -> None:
    """The node's parameter defaults, config/params.yaml and the stream path's defaults."""
    from promp_predictor.core.params import DEFAULT_PARAMS
    from promp_predictor.online import load_params

    assert load_params(REPO / "config" / "params.yaml") == DEFAULT_PARAMS


def test_diagnostics_warn_of_poses_at_a_rate_the_model_does_not_count() -> None:
    """A model of 100 Hz recordings fed a 20 Hz camera, or one of 20 Hz recordings fed 100 Hz
    mocap, sees evidence at another rate than its probabilities were calibrated for: both
    warn. The rate is the poses' stamps' (a replay at another speed is the same sensor), a
    faster sensor than a 100 Hz model's is fine (the grid takes 100 Hz), and a model file that
    does not say its recordings' rate, or a rate not yet known, gives no warning; nor does
    a time reset or two a window, where a storm of them does."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from promp_predictor.ros.outputs import health, model_rates
    from promp_predictor.ros.stats import StatsWindow

    def level(pose_hz, rates, received: int = 3):
        return health(StatsWindow({}, {"received": received}, []), 1.0, pose_hz, rates)

    mocap, camera = (100.0, 100.0), (20.0, 100.0)
    assert level(100.0, mocap) == (DiagnosticStatus.OK, "receiving poses")
    for fine in ((1000.0, mocap), (20.0, camera), (25.0, camera), (None, mocap), (20.0, None)):
        assert level(*fine)[0] == DiagnosticStatus.OK, fine
    warn, text = level(20.0, mocap)
    assert warn == DiagnosticStatus.WARN and text.startswith(
        "poses at 20 Hz, slower than the 100 Hz of the recordings the model was learned from; "
        "its probabilities are calibrated for that rate")
    assert level(100.0, camera)[1].startswith("poses at 100 Hz, faster than the 20 Hz of the "
                                              "recordings")
    assert level(5.0, camera)[0] == DiagnosticStatus.WARN
    assert level(20.0, mocap, received=0) == (DiagnosticStatus.OK, "waiting for poses")
    # stamps that go back and forth (two players on one topic): a bag played again is one
    # reset a window, this is no movement at all
    for resets, ok in ((1, True), (2, True), (3, False), (300, False)):
        status = health(StatsWindow({}, {"received": 200, "time_resets": resets}, []), 1.0,
                        100.0, mocap)
        assert (status[0] == DiagnosticStatus.OK) == ok, status
    assert status[1].startswith("300 time resets in the last 1.0 s: the stamps go back and "
                                "forth (two bag players or two clocks on one topic?)")
    demo = MovementModel.load(REPO / "promp_predictor" / "data" / "demo_model.npz")
    assert model_rates(demo) == (100.0, 100.0)
    assert model_rates(dataclasses.replace(demo, sensor_rate_hz=None)) is None


def test_output_messages_are_refilled_not_rebuilt() -> None:
    """The worker's reused messages carry each prediction whole, whatever the path length."""
    from promp_predictor.core import Prediction
    from promp_predictor.ros.outputs import Outputs

    out = Outputs()
    rng = np.random.default_rng(0)
    goal_msg, path_msg = out.goal, out.path
    for n_path, label in [(20, "Box"), (5, None), (12, "LT")]:
        path = rng.normal(size=(n_path, 3))
        proba = rng.dirichlet(np.ones(4))
        stamp = STAMP0_NS + n_path * STEP_NS + 123
        out.fill(stamp, "world", TABLE, Prediction(proba, label, path[-1], path))
        assert out.goal is goal_msg and out.path is path_msg
        for header in (out.goal.header, out.path.header, *(p.header for p in out.path.poses)):
            assert (header.stamp.sec, header.stamp.nanosec) == divmod(stamp, NS)
            assert header.frame_id == "world"
        assert [out.goal.point.x, out.goal.point.y, out.goal.point.z] == path[-1].tolist()
        assert list(out.proba.data) == proba.tolist()
        assert out.proba.layout.dim[0].label == ",".join(TABLE)
        assert out.label.data == str(label)
        got = [[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in out.path.poses]
        assert got == path.tolist()
        assert all(p.pose.orientation.w == 1.0 for p in out.path.poses)


# ----- time -----
def test_a_replay_played_again_is_a_time_reset(client: Client, start_node,
                                               models: dict[str, Path]) -> None:
    """The same stamps again (``ros2 bag play`` twice): one time reset, no rejections, one
    throttled log line, and predictions on the second pass too."""
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0")
    client.wait_ready(node)
    xyz = movement(7, "Box")
    msgs = [client.pose(STAMP0_NS + (i + 1) * STEP_NS, p) for i, p in enumerate(xyz)]
    client.send(msgs)
    client.settle(node)
    first = len(client.labels)
    client.send(msgs)  # played again: the stamps go back to the start
    counts = client.settle(node)
    assert first > 0 and len(client.labels) > first
    if int(counts["received"]) == client.sent:  # nothing lost in DDS: exact counts
        assert int(counts["accepted"]) == client.sent
        assert all(int(counts[k]) == 0 for k in REJECTIONS), counts
    assert int(counts["time_resets"]) == 1
    assert node.stderr().count("time reset:") == 1
    assert not any("time resets in the last" in d["status"] for d in client.diagnostics)
    # two players on one topic, 10 s apart: stamps back and forth, a warning
    later = [client.pose(STAMP0_NS + 10 * NS + (i + 1) * STEP_NS, p) for i, p in enumerate(xyz)]
    client.send([m for pair in zip(msgs, later) for m in pair])
    client.settle(node)
    assert any("time resets in the last" in d["status"] for d in client.diagnostics)
    assert node.stop() == 0, node.stderr()


def test_descriptors_come_from_the_schema() -> None:
    from promp_predictor.core.params import PARAMS
    from promp_predictor.ros.parameters import descriptor

    for name, spec in PARAMS.items():
        d = descriptor(spec)
        assert d.name == name and d.description == spec.description
        ranges = [*d.floating_point_range, *d.integer_range]
        if spec.low is None:
            assert not ranges
        else:
            (r,) = ranges
            assert (r.from_value, r.to_value) == (spec.low, spec.high)
    assert "euclidean" in descriptor(PARAMS["method"]).additional_constraints


# ----- markers -----
def test_markers_follow_the_predictions_and_the_model(path_client: Client, start_node,
                                                      models: dict[str, Path]) -> None:
    """~/markers over DDS: per prediction the probabilities as sphere alphas and texts at the
    classes' end points, the label's larger, the path, stamped and framed as ~/goal; a model
    swap sends a DELETEALL first; markers:=false clears them and sends no more. (Poses are
    best effort: the waits count what the node published, whatever it received.)"""
    from visualization_msgs.msg import Marker, MarkerArray

    from promp_predictor.ros.markers import CLASS_NS, LABEL_SPHERE_M, PATH_NS, SPHERE_M, TEXT_NS

    client = path_client

    arrays: list[list[Marker]] = []
    sub = client.node.create_subscription(
        MarkerArray, f"{NODE}/markers", lambda m: arrays.append(list(m.markers)),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))

    def caught_up(shown: Callable[[], int]) -> bool:
        """The node has stopped predicting (two diagnostics with the same count), and each
        of its predictions has come on each topic."""
        counts = {int(d["predictions"]) for d in client.diagnostics[-2:]}
        return len(client.diagnostics) >= 2 and len(counts) == 1 \
            and counts == {len(client.goals), len(client.labels), shown()}

    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.5")
    client.wait_ready(node)
    client.spin_until(lambda: sub.get_publisher_count() > 0, 30.0, "~/markers", node)
    client.feed(movement(11, "LT"))
    client.spin_until(lambda: caught_up(lambda: sum(len(a) > 1 for a in arrays)), 60.0,
                      "a marker array per prediction", node)
    shown = [a for a in arrays if len(a) > 1]
    ends = MovementModel.load(models["table"]).end_points
    for markers, stamp, (proba, _), label, n_path in zip(
            shown, client.goals, client.probas, client.labels, client.paths, strict=True):
        spheres = [m for m in markers if m.ns == CLASS_NS]
        texts = [m.text for m in markers if m.ns == TEXT_NS]
        (line,) = [m for m in markers if m.ns == PATH_NS]
        assert [m.type for m in spheres] == [Marker.SPHERE] * 4 and line.type == Marker.LINE_STRIP
        assert np.allclose([[s.pose.position.x, s.pose.position.y, s.pose.position.z]
                            for s in spheres], ends)
        assert np.allclose([s.color.a for s in spheres], proba, atol=1e-6)
        assert texts == [f"{c} {p:.2f}" for c, p in zip(TABLE, proba)]
        assert [s.scale.x for s in spheres] == [LABEL_SPHERE_M if c == label else SPHERE_M
                                                 for c in TABLE]
        assert len(line.points) == n_path
        for m in markers:
            assert m.header.stamp.sec * NS + m.header.stamp.nanosec == stamp
            assert m.header.frame_id == "world"  # the poses', as ~/goal's
    assert any(label in TABLE for label in client.labels)  # some marker stood out

    n = len(arrays)
    (result,) = client.set_params(model_path=str(models["five"]))
    assert result.successful, result.reason
    client.spin_until(lambda: client.classes[-1] == FIVE, 30.0, "the new classes", node)
    five = synth.five_set(1, 1)[0].xyz
    five = np.concatenate([np.repeat(five[:1], 60, axis=0), five])
    labels = len(client.labels)
    client.feed(five)
    client.spin_until(lambda: caught_up(lambda: len(client.goals)), 60.0, "the predictions",
                      node)
    assert len(client.labels) > labels
    names = [[m.text.split()[0] for m in a if m.ns == TEXT_NS] for a in arrays[n:]]
    first = names.index([])  # the DELETEALL: before it the old classes, after it the new
    assert [m.action for m in arrays[n + first]] == [Marker.DELETEALL]
    assert all(c == TABLE for c in names[:first]) and names[first + 1:], names
    assert all(c == FIVE for c in names[first + 1:]), names

    (result,) = client.set_params(markers=False)
    assert result.successful, result.reason
    client.spin_until(lambda: [m.action for m in arrays[-1]] == [Marker.DELETEALL], 30.0,
                      "the markers cleared", node)
    n, labels = len(arrays), len(client.labels)
    client.feed(five)
    client.spin_until(lambda: caught_up(lambda: len(client.goals)), 60.0, "the predictions",
                      node)
    assert len(client.labels) > labels and len(arrays) == n  # predictions, no markers
    assert node.stop() == 0, node.stderr()
