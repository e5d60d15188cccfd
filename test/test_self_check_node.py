"""The node's self-check over DDS, as a user starting it meets it: a pose topic nobody
publishes, a publisher of another type on it, poses slower than the model's rate, poses in
another frame than ``frame_id``: each said in ``/diagnostics`` (``check_<name>``, the status
message) and logged once, in words that name the fix."""

from __future__ import annotations

import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import spin_until
from test_node import NODE, NS, models, start_node  # noqa: F401 (fixtures)

from promp_predictor.ros.replay_client import OwnContext

STAMP0_NS = 1_700_000_000 * NS


class Watcher(OwnContext):
    """The node's diagnostics, and publishers made on demand (none at first)."""

    def __init__(self, domain: int) -> None:
        super().__init__(domain, "self_check_watcher")
        self.statuses: list[DiagnosticStatus] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      QoSProfile(depth=100,
                                                 reliability=ReliabilityPolicy.RELIABLE))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.statuses += [s for s in msg.status if s.name.startswith("promp_predictor:")]

    def spin_until(self, cond, timeout: float, what: str, node) -> None:
        spin_until(self.executor, cond, timeout, what, node)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.statuses[-1].values}

    def until(self, check: str, state: str, node, timeout: float = 30.0) -> dict[str, str]:
        """Spin until the newest diagnostics say ``check_<check>`` is ``state``; its values."""
        def said() -> bool:
            return bool(self.statuses) and self.values()[f"check_{check}"].startswith(state)
        self.spin_until(said, timeout, f"check_{check} {state}", node)
        return self.values()


def poses(pub, n: int, step_ns: int, frame: str, start_ns: int) -> int:
    """Publish ``n`` still poses ``step_ns`` of stamp apart; the next stamp."""
    for k in range(n):
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start_ns + k * step_ns, NS)
        msg.pose.orientation.w = 1.0
        pub.publish(msg)
    return start_ns + n * step_ns


def test_the_node_says_what_is_wrong_with_its_input(domain_id: int, start_node,  # noqa: F811
                                                    models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}", "-p", "frame_id:=world")
    w = Watcher(domain_id)
    try:
        v = w.until("publishers", "problem", node)
        assert "no geometry_msgs/msg/PoseStamped publisher on /promp_predictor/pose" in \
            v["check_publishers"] and "-r '~/pose:=" in v["check_publishers"]
        assert w.statuses[-1].level == DiagnosticStatus.WARN
        assert "self-check: no geometry_msgs/msg/PoseStamped publisher" in node.stderr()

        other = w.node.create_publisher(PointStamped, f"{NODE}/pose", 10)
        v = w.until("type", "problem", node)
        assert "geometry_msgs/msg/PointStamped" in v["check_type"]
        w.node.destroy_publisher(other)
        w.until("type", "ok", node)

        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        pub = w.node.create_publisher(PoseStamped, f"{NODE}/pose", reliable)
        v = w.until("publishers", "ok", node)
        assert "self_check_watcher" in v["check_publishers"]
        stamp = STAMP0_NS
        for _ in range(6):  # 20 Hz by the stamps, to a model of 100 Hz recordings
            stamp = poses(pub, 20, 50_000_000, "world", stamp)
            w.spin_for(0.5)
        v = w.until("rate", "problem", node)
        assert "poses at 20 Hz, slower than the 100 Hz" in v["check_rate"]
        stamp = poses(pub, 20, 10_000_000, "mocap", stamp)  # another frame than frame_id
        v = w.until("frame", "problem", node)
        assert "'mocap' is not 'world'" in v["check_frame"], v
        for _ in range(10):  # 100 Hz in the right frame again: both clear
            stamp = poses(pub, 50, 10_000_000, "world", stamp)
            w.spin_for(0.5)
        v = w.until("frame", "ok", node, timeout=15.0)
        assert v["check_rate"].startswith("ok"), v
    finally:
        w.close()
    log = node.stderr()
    for words in ("self-check: no geometry", "geometry_msgs/msg/PointStamped",
                  "slower than the 100 Hz", "'mocap' is not 'world'"):
        assert sum(words in line for line in log.splitlines()) == 1, (words, log)
    assert node.stop() == 0, log
