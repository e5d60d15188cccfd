"""The robot node ``promp_predictor_assist``: a simulated collaborator beside the node, which
brings the part to where the hand goes (``online.robot_loop.RobotLoop``, ``core.assist``) under
three policies at once, on the same poses: ``reactive`` (it waits until the hand has stopped),
``first_label`` (the paper's rule: it acts on the node's first label, ``rules.LabelRule``) and
``commitment`` (it acts on the node's ``~/commitment``).

Subscribes:

- ``~/pose`` (``geometry_msgs/msg/PoseStamped``, the node's QoS: ``pose_input.POSE_QOS``); remap it
  to the node's input, as the node's own (``-r '~/pose:=/vrpn_mocap/wrist/pose'``);
- ``<predictor>/commitment`` (``std_msgs/msg/String``, transient local: the latched message
  too), decoded with ``online.commitment.decode``; a bad message is counted and logged
  (throttled);
- ``<predictor>/goal``, ``/label`` and ``/reason``: each label paired with the goal received
  just before it (the stamp of its pose) and the reason after it, turned into the paper's
  commit and retract messages by the rule the offline path uses
  (``OnlineCommitment(LabelRule()).label``);
- ``<predictor>/classes`` (latched): a warning when they are not the model's.

Publishes ``~/reaches`` (``std_msgs/msg/String``, reliable): per movement simulated (a reach,
``GRACE_S`` of stamps after it ended; a return; a rest) its row as JSON (``RobotLoop``'s);
``~/summary`` (``std_msgs/msg/String``, latched): at the end, the policies' scores
(``scores.compared``), the false commitments (made in returns) and the counts; and
``/diagnostics`` once a second (``<name>: robot``). The end: the service ``~/finish``
(``std_srvs/srv/Trigger``, the summary in ``message``), ``idle_timeout`` s without a pose after
the first one, or SIGINT (the summary printed on stdout). After the end poses are ignored.

Parameters (read-only): ``model_path`` ("" the demo model: the node's loader), ``predictor``
(the node's name, default ``/promp_predictor``), ``idle_timeout`` (s, 0: never), the node's
segmentation parameters (``params.SEGMENTER_PARAMS``: give it the node's, so that its movements
are the node's) and ``robot.<field>`` for each field of ``RobotSpec`` (the defaults: a Panda).

Run it with ``ros2 run promp_predictor assist`` (colcon install) or ``python -m
promp_predictor.ros.assist``; ``run_assist`` runs it in-process until the poses stop.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections import deque
from dataclasses import fields

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from std_srvs.srv import Trigger

from promp_predictor.constants import (
    CLASSES_TOPIC,
    COMMITMENT_TOPIC,
    DIAGNOSTICS_TOPIC,
    GOAL_TOPIC,
    LABEL_TOPIC,
    NODE_NAME,
    NONE_LABEL,
    NS,
    POSE_TOPIC,
    REASON_TOPIC,
    node_topic,
)
from promp_predictor.core.assist.policies import model_scene
from promp_predictor.core.assist.robot import RobotSpec
from promp_predictor.core.assist.rules import LabelRule
from promp_predictor.core.assist.scores import compared, summarise
from promp_predictor.core.model import ModelError
from promp_predictor.core.model_loading import load_model
from promp_predictor.core.params import PARAMS, SEGMENTER_PARAMS, check_values
from promp_predictor.core.silence import REST, RETURN, UNKNOWN
from promp_predictor.online.commitment import OnlineCommitment, decode
from promp_predictor.online.robot_loop import ONLINE_POLICIES, RobotLoop
from promp_predictor.online.segmenter import segmenter_config
from promp_predictor.ros.bring_up import LOG_THROTTLE_S, StartupError
from promp_predictor.ros.fault_log import Throttle
from promp_predictor.ros.outputs import LATCHED, RELIABLE, diagnostic_array
from promp_predictor.ros.parameters import descriptor
from promp_predictor.ros.pose_input import POSE_QOS
from promp_predictor.ros.replay import _environ
from promp_predictor.ros.ros_env import ros_env
from promp_predictor.ros.stats import NodeStats

ASSIST_NODE_NAME = "promp_predictor_assist"
REACHES_TOPIC = "~/reaches"
SUMMARY_TOPIC = "~/summary"
FINISH_SERVICE = "~/finish"
POLICIES = ONLINE_POLICIES
INPUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
# ~/commitment is latched (depth 1 at the node): transient local gets the message standing
COMMITMENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
MAX_ROBOT_VALUE = 1000.0
_OWN = {"model_path": ("", "model file (.npz); empty: the demo model shipped with the package"),
        "predictor": ("/" + NODE_NAME, "the prediction node's name: its commitment, goal, label, "
                      "reason and classes topics are under it"),
        "idle_timeout": (0.0, "s without a pose (after the first) that end the run; 0: never")}


def declare_assist_parameters(node: Node) -> dict:
    """Declare the robot node's parameters (module docstring), read-only; their values.
    ValueError with one line for a bad override."""
    specs = [(name, default, ParameterDescriptor(name=name, description=text, read_only=True))
             for name, (default, text) in _OWN.items()]
    for _, default, d in specs:
        if isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=3600.0)]
    for name in SEGMENTER_PARAMS:
        d = descriptor(PARAMS[name])
        d.read_only = True
        specs.append((name, PARAMS[name].default, d))
    for f in fields(RobotSpec):
        d = ParameterDescriptor(name=f"robot.{f.name}", read_only=True,
                                description=f"the simulated arm's {f.name} (core.assist.robot."
                                            "RobotSpec; m, s)")
        if f.type in (float, "float"):
            d.floating_point_range = [FloatingPointRange(from_value=0.0,
                                                         to_value=MAX_ROBOT_VALUE)]
        specs.append((f"robot.{f.name}", f.default, d))
    values = {}
    for name, default, d in specs:
        try:
            values[name] = node.declare_parameter(name, default, d).value
        except ParameterException as exc:
            raise ValueError(f"parameter {name}: {exc}") from None
    reason = check_values({k: values[k] for k in SEGMENTER_PARAMS})
    if reason:
        raise ValueError(f"invalid parameters: {reason}")
    return values


class PaperLabels:
    """The paper's policy from the node's outputs: each ``~/label`` paired with the stamp of the
    ``~/goal`` received just before it and the ``~/reason`` of the same prediction, fed to
    ``OnlineCommitment(LabelRule())`` in the movement (``movements``: (id, start ns), the
    newest last) that holds its stamp. ``take`` returns the messages to act on."""

    def __init__(self, classes) -> None:
        self.classes = tuple(classes)
        self.commitment = OnlineCommitment(LabelRule())
        self.movements: deque[tuple[int, int]] = deque(maxlen=32)
        self._goal_ns: int | None = None
        self._parts: dict[str, str] = {}

    def moved(self, movement: tuple[int, int] | None) -> None:
        """After each pose: the robot's movement under way (``RobotLoop.movement``)."""
        if movement is not None and (not self.movements or self.movements[-1] != movement):
            self.movements.append(movement)

    def goal(self, stamp_ns: int) -> None:
        self._goal_ns, self._parts = stamp_ns, {}

    def take(self, kind: str, text: str) -> list[dict]:
        """A ``label`` or ``reason`` (``rest`` is none: it comes alone); the messages."""
        if self._goal_ns is None or (kind == "reason" and text == REST):
            return []
        self._parts[kind] = text
        if len(self._parts) < 2:
            return []
        label, reason = self._parts["label"], self._parts["reason"]
        self._parts = {}
        movement = next((m for m in reversed(self.movements) if m[1] <= self._goal_ns), None)
        if movement is None:
            return []
        return self.commitment.label(movement[0], self._goal_ns, movement[1], self.classes,
                                     None if label == NONE_LABEL else label,
                                     reason not in (RETURN, UNKNOWN))


def _stamp(header) -> int:
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


class AssistNode(Node):
    """poses -> RobotLoop; the node's commitment and labels -> its policies; reaches out."""

    def __init__(self, record: bool = False, **kwargs) -> None:
        super().__init__(ASSIST_NODE_NAME, **kwargs)
        self._stats = NodeStats()
        self._throttle = Throttle(LOG_THROTTLE_S)
        self._lock = threading.Lock()  # the loop: the callbacks and finish
        self.summary: dict | None = None
        self.done = False  # finished (service, idle timeout)
        self.trace = {"poses": [], "messages": {p: [] for p in POLICIES}, "rows": []} \
            if record else None
        self._last_pose: float | None = None

    def start(self) -> None:
        """Parameters, model, scene and loop, then the interfaces (StartupError: one line)."""
        try:
            v = self._values = declare_assist_parameters(self)
            self._model_path, model = load_model(v["model_path"] or None)
            self._spec = RobotSpec.from_dict({f.name: v[f"robot.{f.name}"]
                                              for f in fields(RobotSpec)})
        except (ModelError, OSError) as exc:
            raise StartupError(f"cannot load the model: {exc}") from None
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        scene = model_scene(model, self._spec)
        self._loop = RobotLoop(scene, self._spec, segmenter_config(v, model.rate_hz), POLICIES)
        self._paper = PaperLabels(scene.classes)
        self._reaches = self.create_publisher(String, REACHES_TOPIC, RELIABLE)
        self._summary = self.create_publisher(String, SUMMARY_TOPIC, LATCHED)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, RELIABLE)
        self._sub = self.create_subscription(PoseStamped, POSE_TOPIC, self._on_pose, POSE_QOS)
        self._subscribe(v["predictor"].rstrip("/") or "/" + NODE_NAME)
        self.create_service(Trigger, FINISH_SERVICE, self._on_finish)
        self.create_timer(0.1, self._check_idle)
        self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f"robot {self._spec.arm} on {self._sub.topic_name}, model {self._model_path}: "
            f"classes {', '.join(scene.classes)}; policies {', '.join(POLICIES)}")

    def _subscribe(self, predictor: str) -> None:
        def topic(t: str) -> str:
            return predictor + "/" + node_topic(t).rsplit("/", 1)[1]

        paper = self._paper
        self.create_subscription(String, topic(COMMITMENT_TOPIC), self._on_commitment,
                                 COMMITMENT_QOS)
        self.create_subscription(PointStamped, topic(GOAL_TOPIC),
                                 lambda m: paper.goal(_stamp(m.header)), INPUT_QOS)
        self.create_subscription(String, topic(LABEL_TOPIC),
                                 lambda m: self._on_label("label", m.data), INPUT_QOS)
        self.create_subscription(String, topic(REASON_TOPIC),
                                 lambda m: self._on_label("reason", m.data), INPUT_QOS)
        self.create_subscription(String, topic(CLASSES_TOPIC), self._on_classes,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))

    # ----- input (executor thread) -----
    def _on_pose(self, msg: PoseStamped) -> None:
        self._stats.add("received")
        self._last_pose = time.monotonic()
        try:
            with self._lock:
                if self.summary is not None:
                    self._stats.add("after_finish")
                    return
                p = msg.pose.position
                stamp, xyz = _stamp(msg.header), (p.x, p.y, p.z)
                rows = self._loop.pose(stamp, msg.header.frame_id, xyz)
                self._paper.moved(self._loop.movement)
                if self.trace is not None:
                    self.trace["poses"].append((stamp, msg.header.frame_id, xyz))
            for row in rows:
                self._row(row)
        except Exception as exc:  # bad input must never stop the node
            self._error("pose callback", "callback_errors", exc)

    def _on_commitment(self, msg: String) -> None:
        try:
            message = decode(msg.data)
        except ValueError as exc:  # counted and logged; the node goes on
            self._error("commitment message", "bad_messages", exc)
            return
        self._message("commitment", message)

    def _on_label(self, kind: str, text: str) -> None:
        try:
            for message in self._paper.take(kind, text):
                self._message("first_label", message)
        except Exception as exc:
            self._error("label", "callback_errors", exc)

    def _on_classes(self, msg: String) -> None:
        try:
            classes = json.loads(msg.data)
        except ValueError as exc:
            self._error("classes message", "bad_messages", exc)
            return
        if list(classes) != list(self._loop.scene.classes):
            self.get_logger().warning(
                f"the predictor's classes {classes} are not the model's "
                f"{list(self._loop.scene.classes)}: commitments to others are ignored; give "
                "both nodes the same model_path")

    def _message(self, policy: str, message: dict) -> None:
        with self._lock:
            self._loop.message(policy, message)
            if self.trace is not None:
                self.trace["messages"][policy].append(message)
        self._stats.add(f"{policy}_messages")

    def _row(self, row: dict) -> None:
        text = json.dumps(row, default=float)
        self._stats.add("movements")
        if self.trace is not None:
            self.trace["rows"].append(row)
        self.get_logger().debug(f"reach: {text}")
        if self.context.ok():
            self._reaches.publish(String(data=text))

    def _error(self, what: str, counter: str, exc: Exception) -> None:
        self._stats.add(counter)
        if self._throttle.due(what, time.monotonic()):
            self.get_logger().error(f"{what} failed ({self._stats.total(counter)} so far): "
                                    f"{type(exc).__name__}: {exc}")

    # ----- the end -----
    def finish(self) -> dict:
        """Every movement simulated (the one under way ends); the summary, published on
        ``~/summary`` (idempotent: later calls return it)."""
        with self._lock:
            if self.summary is not None:
                return self.summary
            rows = self._loop.finish()
            r = self._loop.results
            self.summary = {
                "policies": compared({p: summarise(r.reaches[p]) for p in POLICIES}),
                "false_commitments": dict(r.false_commitments), "returns": r.returns,
                "rests": r.rests, "unknown": r.unknown, "model": self._model_path,
                "robot": self._spec.as_dict(),
                "counts": self._counts()}
        for row in rows:
            self._row(row)
        self.summary["counts"] = self._counts()
        if self.context.ok():  # not after SIGINT: rclpy has shut the context down
            self._summary.publish(String(data=json.dumps(self.summary)))
            self.get_logger().info(f"finished: {self.summary['counts']['movements']} "
                                   f"movements, {self.summary['returns']} returns")
        return self.summary

    def _counts(self) -> dict:
        keys = ("received", "movements", "bad_messages", "callback_errors", "after_finish",
                *(f"{p}_messages" for p in POLICIES))
        return {k: self._stats.total(k) for k in keys}

    def _on_finish(self, _request, response):
        response.message = json.dumps(self.finish())
        response.success = self.done = True
        return response

    def _check_idle(self) -> None:
        timeout = self._values["idle_timeout"]
        if timeout > 0 and self._last_pose is not None and not self.done \
                and time.monotonic() - self._last_pose >= timeout:
            self.finish()
            self.done = True

    def _publish_diagnostics(self) -> None:
        stats = self._stats.take_window()
        bad = sum(stats.window.get(k, 0) for k in ("bad_messages", "callback_errors"))
        level = (DiagnosticStatus.WARN, f"{bad} bad message(s) or error(s) in the last second") \
            if bad else (DiagnosticStatus.OK, "finished" if self.summary is not None else
                         "receiving poses" if stats.window.get("received") else
                         "waiting for poses")
        r = self._loop.results
        values = {**self._counts(), "reaches": len(r.reaches[POLICIES[0]]),
                  "returns": r.returns, "rests": r.rests, "model_path": self._model_path}
        self._diagnostics.publish(diagnostic_array(
            self.get_fully_qualified_name().lstrip("/"), level, values,
            self.get_clock().now().to_msg(), what="robot"))


def run_assist(model_path: str | None = None, domain_id: int = 0, until_idle_s: float = 2.0,
               pose_topic: str | None = None, predictor: str = "/" + NODE_NAME,
               params: dict | None = None, timeout_s: float | None = None,
               started: threading.Event | None = None, trace: dict | None = None) -> dict:
    """Run the robot node in an rclpy context of its own in ``domain_id`` (DDS on loopback)
    until no pose has come for ``until_idle_s`` s after the first one (or ``timeout_s`` s);
    the summary (``AssistNode.finish``). ``pose_topic``: the topic it reads the poses from
    (default its ``~/pose``); ``params``: more parameters (``robot.max_speed``, the
    segmentation); ``started`` is set once it listens; ``trace`` (a dict) gets the poses and
    messages it took and the rows it made."""
    overrides = [Parameter(k, value=v) for k, v in {
        "model_path": str(model_path or ""), "predictor": predictor,
        "idle_timeout": float(until_idle_s), **(params or {})}.items()]
    cli = ["--ros-args", "-r", f"~/pose:={pose_topic}"] if pose_topic else None
    context = Context()
    with _environ(ros_env(domain_id), ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID")):
        rclpy.init(context=context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
    node = executor = None
    try:
        node = AssistNode(record=trace is not None, context=context, cli_args=cli,
                          parameter_overrides=overrides)
        node.start()
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        if started is not None:
            started.set()
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not node.done and (deadline is None or time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        summary = node.finish()
        if trace is not None:
            trace.update(node.trace)
        return summary
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def main(args: list[str] | None = None) -> int:
    """Run the robot node until SIGINT/SIGTERM or its end (``idle_timeout``, ``~/finish``);
    the summary as JSON on stdout. 0, or 1 on a start-up error."""
    rclpy.init(args=args)
    node: AssistNode | None = None
    code = 0
    try:
        node = AssistNode()
        node.start()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
    except StartupError as exc:
        (node.get_logger() if node else get_logger(ASSIST_NODE_NAME)).fatal(str(exc))
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None and hasattr(node, "_loop"):
            print(json.dumps(node.finish(), indent=2), flush=True)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())


class RobotBeside:
    """``run_assist`` in a thread of this process beside a replay (``replay --assist``): the
    robot listens on the node's pose topic in ``domain_id`` before the replay starts;
    ``summary`` waits for it to finish (no pose for ``until_idle_s`` s) and returns its
    summary, or raises what it raised."""

    def __init__(self, domain_id: int, model_path: str | None, params: dict | None = None,
                 until_idle_s: float = 3.0, timeout_s: float = 3600.0) -> None:
        self._started, self._result = threading.Event(), {}

        def run() -> None:
            try:
                self._result["summary"] = run_assist(
                    model_path, domain_id, until_idle_s, pose_topic=node_topic(POSE_TOPIC),
                    params=params, timeout_s=timeout_s, started=self._started)
            except BaseException as exc:  # handed to the caller
                self._result["error"] = exc
                self._started.set()

        self._thread = threading.Thread(target=run, name="robot", daemon=True)
        self._thread.start()
        if not self._started.wait(60.0):
            raise RuntimeError("the robot node did not start within 60 s")
        if "error" in self._result:
            raise self._result["error"]

    def summary(self, timeout_s: float = 120.0) -> dict:
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            raise RuntimeError(f"the robot node did not finish within {timeout_s:g} s of the "
                               "replay's end")
        if "error" in self._result:
            raise self._result["error"]
        return self._result["summary"]
