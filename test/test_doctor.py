"""``promp-predictor doctor`` over DDS: the node runs as a subprocess (as in test_node.py), the
test publishes on its pose topic from an rclpy context of its own, and the doctor (a context of
its own too, in this process's environment: conftest's ``domain_id``) says what is wrong. One
node serves every case that does not need its own start-up; nothing asserts on timing."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import REPO, node_env, spin_until
from test_node import NodeProcess

from promp_predictor.cli import main
from promp_predictor.constants import NS, STAMP0_NS
from promp_predictor.online.self_check import NODE_CHECK, NODE_SAYS, Finding, problems
from promp_predictor.ros.replay_client import OwnContext

DURATION_S = 2.0  # the doctor's watch of the pose topic in these tests
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


class Graph(OwnContext):
    """The test's side: publishers on the node's pose topic, its diagnostics, its parameters."""

    def __init__(self, domain: int, node: str) -> None:
        super().__init__(domain, "doctor_test")
        self.target = node
        self.stamp_ns = STAMP0_NS
        self.diagnostics = 0
        status = f"{node.lstrip('/')}: prediction"
        self.node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: self._on_diag(
            m, status), QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.params = AsyncParameterClient(self.node, node)

    def _on_diag(self, msg: DiagnosticArray, status: str) -> None:
        self.diagnostics += sum(s.name == status for s in msg.status)

    def spin_until(self, done: Callable[[], bool], what: str, node: NodeProcess,
                   timeout: float = 60.0) -> None:
        spin_until(self.executor, done, timeout, what, node)

    def wait_ready(self, node: NodeProcess) -> None:
        """The node subscribes to its pose topic, reports and answers parameter calls."""
        pose = f"{self.target}/pose"
        self.spin_until(lambda: self.node.count_subscribers(pose) > 0 and self.diagnostics > 0
                        and self.params.services_are_ready(), "node", node)

    def set_frame_id(self, frame: str, node: NodeProcess) -> None:
        future = self.params.set_parameters([Parameter("frame_id", value=frame)])
        self.spin_until(future.done, "set_parameters frame_id", node)
        assert future.result().results[0].successful, future.result()

    @contextlib.contextmanager
    def publishing(self, rate_hz: float = 100.0, frame: str = "world",
                   msg_type: type = PoseStamped, qos: QoSProfile = BEST_EFFORT) -> Iterator[None]:
        """A publisher on the pose topic while the block runs: poses at ``rate_hz`` (of stamp
        and of wall time) in ``frame``, the stamps going on from the last block's; a message of
        another ``msg_type`` is only advertised, never sent."""
        pub = self.node.create_publisher(msg_type, f"{self.target}/pose", qos)
        stop = threading.Event()

        def run() -> None:
            step = 1.0 / rate_hz
            while not stop.wait(step):
                self.stamp_ns += round(step * NS)
                msg = PoseStamped()
                msg.header.frame_id = frame
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self.stamp_ns, NS)
                msg.pose.position.x, msg.pose.orientation.w = 0.3, 1.0
                pub.publish(msg)

        thread = threading.Thread(target=run, daemon=True)
        if msg_type is PoseStamped:
            thread.start()
        try:
            yield
        finally:
            stop.set()
            if thread.is_alive():
                thread.join(5.0)
            self.node.destroy_publisher(pub)


def doctor(domain: int, node: str = "/promp_predictor",
           duration_s: float = DURATION_S) -> tuple[int, list[Finding], str]:
    """``promp-predictor doctor`` in a process of its own, as a user runs it (a process of its
    own, too, for DDS: contexts made one after the other in one process take seconds to be
    discovered); its exit code, its findings read back from its lines, and its stderr."""
    done = subprocess.run([sys.executable, "-m", "promp_predictor.cli", "doctor", "--node", node,
                           "--duration", str(duration_s)], capture_output=True, text=True,
                          timeout=120, env=node_env(domain), cwd=REPO)
    lines = done.stdout.splitlines()
    found = [Finding(check, verdict == "OK", message) for line in lines
             if line.startswith(("OK ", "PROBLEM "))
             for verdict, (check, _, message) in [(line[:8].strip(), line[9:].partition(": "))]]
    assert len(found) == len(lines) - (done.returncode == 0), done.stdout + done.stderr
    return done.returncode, found, done.stderr


def checks(findings: list[Finding], node_says: bool = False) -> set[str]:
    """The checks that are problems: the doctor's own (``node_says``: the node's own)."""
    return {f.check for f in problems(findings) if f.message.startswith(NODE_SAYS) == node_says}


def text(findings: list[Finding]) -> str:
    return "\n".join(f"{f.check} {f.ok} {f.message}" for f in findings)


def message(findings: list[Finding], check: str) -> str:
    """The doctor's own message of ``check``."""
    return next(f.message for f in findings if f.check == check
                and not f.message.startswith(NODE_SAYS))


@pytest.fixture
def graph(domain_id: int):
    """A ``Graph`` of the default node, started with it."""
    node = NodeProcess(domain_id)
    g = Graph(domain_id, "/promp_predictor")
    try:
        g.wait_ready(node)
        yield g, node
    finally:
        g.close()
        node.close()


def test_the_doctor_finds_each_problem_of_the_pose_topic(graph, domain_id: int) -> None:
    """(a) no publisher, (b) a good one, (c) another type, (d) 20 Hz poses to a model of 100 Hz
    recordings, (e) poses in another frame than the node's frame_id: each named, and only it;
    the exit code 1 for a problem, 0 for none."""
    g, node = graph
    code, found, err = doctor(domain_id)  # (a)
    assert code == 1 and checks(found) == {"publishers"}, text(found) + err
    assert found[0] == Finding(NODE_CHECK, True, "/promp_predictor listens on "
                                                 "/promp_predictor/pose (best effort, volatile)")
    assert message(found, "publishers").startswith(
        "no geometry_msgs/msg/PoseStamped publisher on /promp_predictor/pose after")
    assert err.splitlines()[-1] == "promp-predictor doctor: error: 1 problem(s): publishers"
    with g.publishing(100.0):  # (b)
        code, found, err = doctor(domain_id)
    assert code == 0 and not problems(found), text(found) + err + node.stderr()
    assert message(found, "rate") == "poses at 100 Hz; the model's recordings at 100 Hz"
    assert message(found, "frame") == "frame 'world'"
    assert message(found, "publishers") == "1 publisher(s) on /promp_predictor/pose: /doctor_test"
    with g.publishing(msg_type=PointStamped):  # (c)
        code, found, err = doctor(domain_id)
    assert code == 1 and {"type"} <= checks(found) <= {"type", "publishers"}, text(found) + err
    assert message(found, "type").startswith("/promp_predictor/pose is published as "
                                             "geometry_msgs/msg/PointStamped (/doctor_test)")
    with g.publishing(20.0):  # (d)
        code, found, err = doctor(domain_id)
    assert code == 1 and checks(found) == {"rate"}, text(found) + err
    assert message(found, "rate").startswith(
        "poses at 20 Hz, slower than the 100 Hz of the recordings the model was learned from")
    g.set_frame_id("world", node)
    with g.publishing(100.0, frame="mocap"):  # (e)
        code, found, err = doctor(domain_id)
    assert code == 1 and checks(found) == {"frame"}, text(found) + err
    assert "pose(s) refused: their frame 'mocap' is not 'world'" in message(found, "frame")


def test_the_doctor_finds_a_qos_the_node_cannot_take(domain_id: int) -> None:
    """(f) A node in a namespace whose pose subscription is overridden to reliable, and a best
    effort publisher: the QoS problem and its fix, from the doctor and from the node; asked for
    the node by its name without the namespace, the doctor names the one it sees."""
    override = "qos_overrides./strict/promp_predictor/pose.subscription.reliability:=reliable"
    node = NodeProcess(domain_id, "-r", "__ns:=/strict", "-p", override)
    g = Graph(domain_id, "/strict/promp_predictor")
    try:
        g.wait_ready(node)
        with g.publishing(100.0):
            code, found, err = doctor(domain_id, "strict/promp_predictor")
        assert code == 1 and checks(found) == {"qos"}, text(found) + err + node.stderr()
        assert "set qos_overrides./strict/promp_predictor/pose.subscription.reliability:=" \
               "best_effort" in message(found, "qos")
        assert message(found, "qos").startswith("/doctor_test publishes")
        assert "qos" in checks(found, node_says=True), text(found)  # the node says so too
        assert found[0].message == ("/strict/promp_predictor listens on "
                                    "/strict/promp_predictor/pose (reliable, volatile)")
        assert "Traceback" not in err, err
        code, found, err = doctor(domain_id, "/promp_predictor", 0.5)
        assert code == 1 and [f.check for f in found] == [NODE_CHECK], text(found) + err
        assert found[0].message.startswith("no node /promp_predictor in the graph after")
        assert "nodes like it: /strict/promp_predictor: give --node" in found[0].message
    finally:
        g.close()
        node.close()


def test_the_command_without_ros_is_one_line(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "promp_predictor.ros.doctor", None)  # import fails
    assert main(["doctor", "--duration", "1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "promp-predictor doctor: error: ROS 2 is not importable"), err
