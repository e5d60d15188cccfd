"""The replay's DDS side: an rclpy context of its own that publishes poses to the node and
records its goals, labels, class list and diagnostics (and forecasts: ``ForecastClient``) into a
``ReplayCapture``; with a ``BagClock``, it publishes ``/clock`` too, as ``ros2 bag play
--clock`` does (``ClockPublisher``)."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, String

from promp_predictor.constants import (
    CLASSES_TOPIC,
    DIAGNOSTICS_TOPIC,
    FORECAST_ARRIVAL_TOPIC,
    FORECAST_PATH_TOPIC,
    FORECAST_UNCERTAINTY_TOPIC,
    GOAL_TOPIC,
    LABEL_TOPIC,
    NODE_NAME,
    NS,
    POSE_TOPIC,
    PROBABILITIES_TOPIC,
    node_topic,
)
from promp_predictor.online.replay_scoring import ReplayCapture

TEXT_KEYS = ("model_path", "method", "classes", "followed_frame")  # values kept as text
CLOCK_TOPIC = "/clock"
# rosbag2's /clock QoS, rclcpp::ClockQoS: the sensor-data profile (best effort, volatile) at
# depth 1; rclpy's time source subscribes best effort, depth 1.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
DEFAULT_CLOCK_HZ = 40.0  # ros2 bag play --clock without a value


def diagnostic_value(text: str) -> int | float | str:
    """A diagnostics value as the number it holds, else the text."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


@dataclasses.dataclass
class BagClock:
    """The clock ``ros2 bag play --clock`` publishes: the bag's time, from ``start_ns`` (its
    first message) on, advancing at the playback ``rate`` on the monotonic clock from
    ``begun`` (when the first pose is due; held at ``start_ns`` until then); published at
    ``hz``. ``passes`` > 1 plays of ``pass_ns`` each (bag time): each starts at ``start_ns``
    again, as ``--loop`` jumps the player's clock back to the bag's start."""

    start_ns: int
    rate: float = 1.0
    hz: float = DEFAULT_CLOCK_HZ
    pass_ns: int = 0
    passes: int = 1
    begun: float | None = None

    def now_ns(self, wall_s: float) -> int:
        """The clock at the monotonic time ``wall_s``."""
        if self.begun is None or wall_s <= self.begun:
            return self.start_ns
        elapsed = round((wall_s - self.begun) * self.rate * NS)
        if self.pass_ns > 0:  # past the last pass the clock runs on (the replay's settle)
            elapsed -= min(elapsed // self.pass_ns, self.passes - 1) * self.pass_ns
        return self.start_ns + elapsed


class ClockPublisher:
    """Publishes ``clock`` (``rosgraph_msgs/msg/Clock``) on ``/clock`` at ``clock.hz``, with
    rosbag2's QoS (``CLOCK_QOS``), from a thread of its own on a monotonic schedule (rosbag2:
    a wall timer) until ``close``. ``sent``: how many; ``first_ns``, ``last_ns``: their
    times."""

    def __init__(self, node, clock: BagClock) -> None:
        self.clock = clock
        self.sent, self.first_ns, self.last_ns = 0, None, None
        self._pub = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay_clock", daemon=True)
        self._thread.start()

    def subscribed(self) -> bool:
        """Whether a subscription (the node's time source) matched ``/clock``."""
        return self._pub.get_subscription_count() > 0

    def _run(self) -> None:
        msg, period, due = Clock(), 1.0 / self.clock.hz, time.monotonic()
        while not self._stop.wait(max(0.0, due - time.monotonic())):
            now = time.monotonic()
            ns = self.clock.now_ns(now)
            msg.clock.sec, msg.clock.nanosec = divmod(ns, NS)
            try:
                self._pub.publish(msg)
            except Exception:  # the context went down under us: the replay is over
                return
            self.sent += 1
            self.first_ns = ns if self.first_ns is None else self.first_ns
            self.last_ns = ns
            due = max(due + period, now)  # behind: the next at once, no burst to catch up

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


class OwnContext:
    """A node in an rclpy context of its own (in ``domain_id``, without signal handlers, so it
    lives beside any other) and its executor: the replay's and the tests' side of DDS."""

    EXECUTOR: Callable = SingleThreadedExecutor

    def __init__(self, domain_id: int | None, node_name: str, **node_options) -> None:
        """``domain_id`` None: the environment's (``ROS_DOMAIN_ID``); ``node_options`` go to
        ``rclpy.create_node``."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(node_name, context=self.context, **node_options)
        self.executor = type(self).EXECUTOR(context=self.context)
        self.executor.add_node(self.node)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class ReplayClient(OwnContext):
    """Publishes raw PoseStamped bytes on the node's ``~/pose`` and captures what comes back
    (``~/probabilities`` too if asked: a subscription more for the client to serve)."""

    DIAGNOSTICS = True  # the node publishes /diagnostics: the replay waits for the last

    def __init__(self, domain_id: int, probabilities: bool = False,
                 pose_topic: str = node_topic(POSE_TOPIC), labels: bool = True) -> None:
        super().__init__(domain_id, f"{NODE_NAME}_replay_{os.getpid()}")
        self.capture = ReplayCapture()
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        c, n = self.capture, self.node
        # goal before label: when both are ready at once the executor takes the goal first
        self._goal_sub = n.create_subscription(PointStamped, node_topic(GOAL_TOPIC),
                                               self._on_goal, reliable)
        self._label_sub = n.create_subscription(
            String, node_topic(LABEL_TOPIC), lambda m: c.labels.append((m.data, time.monotonic())),
            reliable) if labels else None
        n.create_subscription(String, node_topic(CLASSES_TOPIC),
                              lambda m: c.classes.append(json.loads(m.data)), latched)
        n.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, reliable)
        if probabilities:
            n.create_subscription(
                Float64MultiArray, node_topic(PROBABILITIES_TOPIC),
                lambda m: c.probabilities.append((tuple(m.data), time.monotonic())), reliable)
        self._pose_pub = n.create_publisher(PoseStamped, pose_topic,
                                            QoSProfile(depth=100,
                                                       reliability=ReliabilityPolicy.RELIABLE))
        self.diagnostic_stamps: list[int] = []  # header stamp (ns) of each capture.diagnostics
        self.clock: ClockPublisher | None = None

    def _on_goal(self, msg: PointStamped) -> None:
        stamp = msg.header.stamp
        self.capture.goals.append((stamp.sec * NS + stamp.nanosec, time.monotonic()))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(f"{NODE_NAME}:"):
                self.capture.diagnostics.append((time.monotonic(), {
                    kv.key: kv.value if kv.key in TEXT_KEYS else diagnostic_value(kv.value)
                    for kv in status.values}))
                self.diagnostic_stamps.append(msg.header.stamp.sec * NS
                                              + msg.header.stamp.nanosec)

    def start_clock(self, clock: BagClock) -> None:
        """Publish ``clock`` on ``/clock`` from now until ``close`` (``ClockPublisher``): held
        at the bag's start until ``publish`` starts the poses' schedule."""
        self.clock = ClockPublisher(self.node, clock)

    def connected(self) -> bool:
        """The node's class list arrived and every topic is matched (``/clock`` too, if
        published)."""
        return bool(self.capture.classes and self._pose_pub.get_subscription_count() > 0
                    and self._goal_sub.get_publisher_count() > 0
                    and (self._label_sub is None or self._label_sub.get_publisher_count() > 0)
                    and (self.clock is None or self.clock.subscribed()))

    def clock_report(self) -> dict | None:
        """With a clock: its rate, start and the times it published, and per ``/diagnostics``
        received ``[s after the first pose was due, its header stamp, the clock then]`` (ns);
        the node on the bag's time has stamps just behind the clock (None without)."""
        if self.clock is None:
            return None
        c = self.clock
        origin = time.monotonic() if c.clock.begun is None else c.clock.begun
        return {"hz": c.clock.hz, "start_ns": c.clock.start_ns, "first_ns": c.first_ns,
                "last_ns": c.last_ns, "messages": c.sent,
                "diagnostics": [[t - origin, stamp, c.clock.now_ns(t)] for (t, _), stamp
                                in zip(self.capture.diagnostics, self.diagnostic_stamps)]}

    def close(self) -> None:
        if self.clock is not None:
            self.clock.close()
        super().close()

    def spin_while(self, cond: Callable[[], bool], check: Callable[[], None] = lambda: None,
                   until: float | None = None) -> None:
        """Spin while ``cond()`` holds (and until the monotonic time ``until``), calling
        ``check`` (which may raise) between spins."""
        while cond() and (until is None or time.monotonic() < until):
            check()
            self.executor.spin_once(timeout_sec=0.05)

    def publish(self, poses: Sequence[tuple[int, int, bytes]], rate: float,
                check: Callable[[], None]) -> None:
        """Publish (bag time ns, header stamp ns, CDR bytes) at their recorded timing (bag time,
        as ``ros2 bag play`` does) scaled by ``rate``, on a monotonic schedule, from a thread,
        while this one spins; ``check`` as in spin_while. A clock (``start_clock``) starts to
        run with the schedule."""
        failure: list[BaseException] = []
        t0, published = poses[0][0], self.capture.published

        def run() -> None:
            try:
                start = time.monotonic() + 0.1
                if self.clock is not None:  # the bag's clock runs from the first pose on
                    self.clock.clock.begun = start
                for bag_ns, stamp, raw in poses:
                    delay = start + (bag_ns - t0) / NS / rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    published.append((stamp, time.monotonic()))
                    self._pose_pub.publish(raw)
            except BaseException as exc:  # reported by the main thread
                failure.append(exc)

        thread = threading.Thread(target=run, name="replay_publisher", daemon=True)
        thread.start()
        self.spin_while(thread.is_alive, check)
        if failure:
            raise RuntimeError(f"publishing failed: {failure[0]!r}")


def events_executor(context: Context):
    """rclpy's ``EventsExecutor`` for ``context``. It enables ``faulthandler`` on ``sys.stderr``,
    which must then be a file: under a capture that is none (pytest's), the process's own."""
    saved, sys.stderr = sys.stderr, sys.__stderr__
    try:
        return EventsExecutor(context=context)
    finally:
        sys.stderr = saved


class GoalClient(ReplayClient):
    """The replay's side that times the node by its stamped answer alone, ``~/goal`` (the first
    output of a prediction): one message back per answered pose, as from the echo. Spun by
    rclpy's ``EventsExecutor`` (``spin_once`` by ``spin_once``), so that at 500 Hz and more the
    driver is not what falls behind."""

    EXECUTOR = staticmethod(events_executor)

    def __init__(self, domain_id: int, probabilities: bool = False) -> None:
        super().__init__(domain_id, probabilities, labels=False)


class EchoClient(ReplayClient):
    """The replay's side for ``echo.EchoNode``: poses to ``/promp_echo/pose``; each echo is
    captured as a goal (its stamp), so that it is timed as the node's answers are."""

    DIAGNOSTICS = False
    EXECUTOR = staticmethod(events_executor)

    def __init__(self, domain_id: int, probabilities: bool = False) -> None:
        from promp_predictor.ros.echo import ECHO_POSE_TOPIC, ECHO_TOPIC

        super().__init__(domain_id, probabilities, pose_topic=ECHO_POSE_TOPIC, labels=False)
        self._echo_sub = self.node.create_subscription(
            String, ECHO_TOPIC, self._on_echo, QoSProfile(depth=1000,
                                                          reliability=ReliabilityPolicy.RELIABLE))

    def _on_echo(self, msg: String) -> None:
        self.capture.goals.append((int(msg.data), time.monotonic()))

    def connected(self) -> bool:
        return (self._pose_pub.get_subscription_count() > 0
                and self._echo_sub.get_publisher_count() > 0)


class ForecastClient(ReplayClient):
    """A ``ReplayClient`` that also captures the forecasts (``~/forecast/path``,
    ``uncertainty`` and ``arrival``: ``replay --forecast``)."""

    def __init__(self, domain_id: int, probabilities: bool = False) -> None:
        super().__init__(domain_id, probabilities)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        c, n = self.capture, self.node
        self._forecast_subs = [
            n.create_subscription(PathMsg, node_topic(FORECAST_PATH_TOPIC), self._on_path,
                                  reliable),
            n.create_subscription(
                Float64MultiArray, node_topic(FORECAST_UNCERTAINTY_TOPIC),
                lambda m: c.forecast_rows.append(np.array(m.data).reshape(-1, 7)), reliable),
            n.create_subscription(
                Float64MultiArray, node_topic(FORECAST_ARRIVAL_TOPIC),
                lambda m: c.forecast_arrivals.append(tuple(m.data)), reliable)]

    def _on_path(self, msg: PathMsg) -> None:
        stamp = msg.header.stamp
        positions = np.array([(q.pose.position.x, q.pose.position.y, q.pose.position.z)
                              for q in msg.poses]).reshape(-1, 3)
        self.capture.forecast_paths.append((stamp.sec * NS + stamp.nanosec, positions))

    def connected(self) -> bool:
        """As ``ReplayClient``'s, and every forecast topic matched (the node forecasts only
        for a subscriber)."""
        return super().connected() and all(s.get_publisher_count() > 0
                                           for s in self._forecast_subs)
