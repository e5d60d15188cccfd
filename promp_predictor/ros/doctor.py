"""``promp-predictor doctor``: the node's self-check run from outside, against a running graph
(the one this process's environment points at: ``ROS_DOMAIN_ID`` etc. as set). It finds the
node, the pose topic it really listens on and with which QoS, the publishers on that topic,
watches the poses for a few seconds (their rate by their stamps, their frame), asks the node's
``frame_id`` parameter and reads its ``/diagnostics`` (the model's rate, and the node's own
``check_*``), and says it all with ``online.self_check``'s words: the node's."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo

from promp_predictor.constants import DIAGNOSTICS_TOPIC, NODE_NAME, NS
from promp_predictor.online.self_check import (
    MIN_RATE_STEPS,
    NODE_CHECK,
    POSE_TYPE,
    Endpoint,
    Finding,
    diagnostic_rates,
    frame_finding,
    frames_seen,
    lookalikes,
    node_findings,
    rate_finding,
    stamp_rate_hz,
    topic_findings,
)
from promp_predictor.ros.outputs import RELIABLE
from promp_predictor.ros.replay_client import OwnContext
from promp_predictor.ros.self_check import UNKNOWN_NODE, endpoint, publishers_on

DISCOVERY_S = 5.0  # how long to look for the node and its pose subscription in the graph
# After the watch, how much longer to wait for what may come late: the node's diagnostics and
# parameter, and a publisher discovery brings late (DDS announces a participant every 3 s) with
# poses enough to name their rate.
SETTLE_S = 3.5
# Best effort and volatile: matches every publisher, reliable or not, transient local or not.
WATCH_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)


def fully_qualified(name: str) -> str:
    """``promp_predictor`` -> ``/promp_predictor``; ``left/promp_predictor/`` ->
    ``/left/promp_predictor``."""
    return "/" + name.strip("/")


def qos_words(qos: QoSProfile) -> str:
    """``best effort, volatile`` (the graph does not carry the depth)."""
    return (f"{qos.reliability.name.lower().replace('_', ' ')}, "
            f"{qos.durability.name.lower().replace('_', ' ')}")


class Doctor(OwnContext):
    """An rclpy context of its own (no signal handlers) in this process's environment, and what
    it has seen of the node ``target`` (fully qualified): its last diagnostics values, its
    ``frame_id`` parameter, and the stamps and frames of the poses on its topic."""

    def __init__(self, target: str) -> None:
        self.target = target
        self.namespace, _, self.name = target.rpartition("/")
        self.namespace = self.namespace or "/"
        super().__init__(None, f"{NODE_NAME}_doctor_{os.getpid()}",
                         start_parameter_services=False)
        self.values: dict[str, str] | None = None  # the node's newest /diagnostics status
        self.frame_id: str | None = None  # the node's frame_id parameter, once it answered
        self.stamps: list[int] = []
        self.frames: list[str] = []
        self._status = f"{target.lstrip('/')}: prediction"
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag,
                                      RELIABLE)
        self._parameters = self.node.create_client(GetParameters, f"{target}/get_parameters")
        self._asked = None  # the parameter request's future, once sent

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self._status:
                self.values = {kv.key: kv.value for kv in status.values}

    def _on_pose(self, msg: PoseStamped) -> None:
        self.stamps.append(msg.header.stamp.sec * NS + msg.header.stamp.nanosec)
        self.frames.append(msg.header.frame_id)

    def _ask_frame(self) -> None:
        """Ask the node's ``frame_id`` once its parameter service is there (a request sent
        before may be lost)."""
        if self._asked is None and self._parameters.service_is_ready():
            self._asked = self._parameters.call_async(GetParameters.Request(names=["frame_id"]))
            self._asked.add_done_callback(self._on_frame)

    def _on_frame(self, future) -> None:
        result = future.result()
        value = result.values[0] if result is not None and result.values else None
        if value is not None and value.type == ParameterType.PARAMETER_STRING:
            self.frame_id = value.string_value

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Spin (asking the parameter when it can) until ``done()`` or ``timeout_s``; whether
        it was done."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() >= deadline:
                return False
            self._ask_frame()
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def streaming(self, topic: str) -> bool:
        """A publisher of poses on ``topic``, poses enough from it to name their rate, and the
        names of the nodes that publish there (the graph learns them after their endpoints)."""
        publishers = publishers_on(self.node, topic)
        return len(self.stamps) > MIN_RATE_STEPS and any(
            p.topic_type == POSE_TYPE for p in publishers) and not any(
            p.node == UNKNOWN_NODE for p in publishers)

    def pose_subscription(self) -> tuple[str, TopicEndpointInfo] | None:
        """The PoseStamped topic the node subscribes to (its ``~/pose``, remapped or not) and
        that subscription's ``TopicEndpointInfo``; None while the graph does not show them."""
        if (self.name, self.namespace) not in self.node.get_node_names_and_namespaces():
            return None
        try:
            topics = [t for t, types in self.node.get_subscriber_names_and_types_by_node(
                self.name, self.namespace) if POSE_TYPE in types]
        except Exception:  # the node left the graph between the two calls
            return None
        for topic in sorted(topics, key=lambda t: not t.endswith("/pose")):
            for info in self.node.get_subscriptions_info_by_topic(topic):
                if (info.node_name, info.node_namespace) == (self.name, self.namespace):
                    return topic, info
        return None

    def missing(self, waited_s: float) -> Finding:
        """The finding when the node or its pose subscription did not show up."""
        names = self.node.get_node_names_and_namespaces()
        if (self.name, self.namespace) in names:
            return Finding(NODE_CHECK, False, (
                f"{self.target} is running but subscribes to no {POSE_TYPE} topic: a managed "
                f"node not active yet (ros2 lifecycle set {self.target} activate), or not a "
                "promp_predictor node"))
        own = self.node.get_fully_qualified_name()
        seen = lookalikes([f"{ns.rstrip('/')}/{n}" for n, ns in names
                           if f"{ns.rstrip('/')}/{n}" != own], self.target)
        where = (f"ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}, discovery range "
                 f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')}")
        return Finding(NODE_CHECK, False, (
            f"no node {self.target} in the graph after {waited_s:.0f} s ({where}); " + (
                f"nodes like it: {', '.join(seen)}: give --node with one of them" if seen
                else "none like it either: is it running, in this domain?")))

    def findings(self, topic: str, subscription: Endpoint, watched_s: float) -> list[Finding]:
        """Every check, after watching ``topic`` for ``watched_s``."""
        found = topic_findings(topic, subscription, publishers_on(self.node, topic), watched_s,
                               grace_s=0.0)
        expected = self.frame_id
        if expected is None:  # no parameter service: the node's diagnostics say it too
            expected = (self.values or {}).get("expected_frame", "")
        found.append(frame_finding(expected, *frames_seen(self.frames, expected)))
        pose_hz = stamp_rate_hz(self.stamps)
        if self.values is None:
            found.append(Finding("rate", True, "the model's rate is unknown (no /diagnostics)"
                                 + (f"; poses at {pose_hz:.0f} Hz" if pose_hz else "")))
        else:
            found.append(rate_finding(pose_hz, diagnostic_rates(self.values)))
        return found + node_findings(self.values or {})


def doctor(node_name: str = f"/{NODE_NAME}", duration_s: float = 3.0,
           discovery_s: float = DISCOVERY_S) -> list[Finding]:
    """The self-check of the running node ``node_name`` from outside: found within
    ``discovery_s``, its pose topic watched for ``duration_s``. The findings: the node's
    (``NODE_CHECK``), then the publishers, type, QoS, frame and rate checks, then the node's own
    (``self_check.node_findings``)."""
    d = Doctor(fully_qualified(node_name))
    try:
        start = time.monotonic()
        d.spin_until(lambda: d.pose_subscription() is not None, discovery_s)
        found = d.pose_subscription()
        if found is None:
            return [d.missing(time.monotonic() - start)]
        topic, info = found
        d.node.create_subscription(PoseStamped, topic, d._on_pose, WATCH_QOS)
        watch = time.monotonic()
        d.spin_until(lambda: False, duration_s)
        d.spin_until(lambda: d.values is not None and d.frame_id is not None
                     and d.streaming(topic), SETTLE_S)
        watched_s = time.monotonic() - watch
        listens = f"{d.target} listens on {topic} ({qos_words(info.qos_profile)})"
        silent = "" if d.values is not None else (
            f" but sent no /diagnostics in {time.monotonic() - watch:.0f} s: with "
            "use_sim_time, is /clock published (its diagnostics follow ROS time)? Else is it "
            "stuck? (its log says why)")
        listens = Finding(NODE_CHECK, not silent, listens + silent)
        subscription = endpoint(d.target, POSE_TYPE, info.qos_profile)
        return [listens, *d.findings(topic, subscription, watched_s)]
    finally:
        d.close()
