"""The robot in the loop over DDS: the node's ``~/commitment`` (latched JSON messages made on its
forecast thread) and the robot node (``ros.assist``) beside it, on a synthetic recording; the
pieces without DDS first (the commitment from labels, the forecast thread's hand-over, the
robot's pairing of labels with their goals, the parameters).

Over DDS the node runs as test_node.py runs it (a subprocess, DDS on loopback in a leased
domain) and the robot node in this process (``run_assist``, a context of its own, in a thread),
as ``promp-predictor assist`` runs it.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from test_node import NODE, start_node  # noqa: F401 (a fixture)

from promp_predictor.constants import NS, POSE_TOPIC, STAMP0_NS, node_topic
from promp_predictor.core import synth
from promp_predictor.core.assist.rules import RULES, ExpectedGainRule, LabelRule, ThresholdRule
from promp_predictor.core.methods import Prediction
from promp_predictor.core.params import COMMITMENT_RULES, DEFAULT_PARAMS
from promp_predictor.online.commitment import OnlineCommitment, decode, encode
from promp_predictor.recordings import bagfile
from promp_predictor.recordings.bag_assist import commitment_rule

TOPIC = "/optitrack/wrist/pose"
LATCHED = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CLASSES = ("BC", "Box", "LB", "LT")


# ----- without DDS -----
def test_the_parameters_make_the_rules() -> None:
    """The defaults are ours (expected_gain) with the schema's values; each choice makes its
    rule, ``off`` none; the choices are the library's rules."""
    assert set(COMMITMENT_RULES) == {*RULES, "none"}
    rule = commitment_rule(DEFAULT_PARAMS)
    assert isinstance(rule, ExpectedGainRule)
    assert (rule.price, rule.travel, rule.hold, rule.retract_below) == (4.0, 0.37, 0.0, 0.3)
    assert commitment_rule(DEFAULT_PARAMS | {"commitment_rule": "threshold",
                                             "commitment_threshold": 0.9}) == ThresholdRule(0.9)
    assert commitment_rule(DEFAULT_PARAMS | {"commitment_rule": "label"}) == LabelRule()
    assert commitment_rule(DEFAULT_PARAMS | {"commitment_rule": "none"}) is None


def test_the_commitment_of_labels_is_the_papers_rule() -> None:
    """``OnlineCommitment.label``: the first label commits, None keeps it, another label
    retracts and commits, a return retracts; a new movement releases; a late label of an
    ended movement is left out."""
    oc = OnlineCommitment(LabelRule())
    start = STAMP0_NS

    def states(movement, k, label, known=True):
        return [(m["state"], m["target"]) for m in oc.label(
            movement, start + k * 10**7, start, CLASSES, label, known)]

    assert states(1, 3, None) == []
    assert states(1, 4, "LT") == [("commit", "LT")]
    assert states(1, 5, None) == [] and states(1, 6, "LT") == []
    assert states(1, 7, "LB") == [("retract", "LT"), ("commit", "LB")]
    assert states(1, 8, None, known=False) == [("retract", "LB")]
    assert states(1, 9, "nope") == []  # no class of ours: no label
    assert states(1, 10, "BC") == [("commit", "BC")]
    [release] = oc.label(2, start + 2 * NS, start + NS, CLASSES, None)
    assert (release["state"], release["movement"], release["target"]) == ("release", 1, None)
    assert states(1, 11, "LT") == []  # movement 1 has ended: a late label goes


def a_prediction(p0: float, label: str | None = None) -> Prediction:
    proba = np.array([p0, (1 - p0) / 3, (1 - p0) / 3, (1 - p0) / 3])
    return Prediction(proba, label, np.zeros(3), np.zeros((0, 3)), None)


def test_end_of_a_movement_by_id_and_a_rule_changed_for_the_next() -> None:
    """``end(id)``: the movement's release, its late predictions left out, a newer movement
    left standing; a new rule applies from the next movement, and its messages name it."""
    oc = OnlineCommitment(ThresholdRule(0.8))
    [commit] = oc.update(4, STAMP0_NS, 21, 100.0, CLASSES, a_prediction(0.9), 0.3)
    oc.rule = None  # off: from the next movement
    assert oc.active
    [release] = oc.end(4)
    assert release["state"] == "release" and release["rule"] == commit["rule"]
    assert oc.update(4, STAMP0_NS + 10**7, 22, 100.0, CLASSES, a_prediction(0.95)) == []
    assert oc.update(5, STAMP0_NS + NS, 21, 100.0, CLASSES, a_prediction(0.99)) == []
    assert not oc.active  # movement 5 under no rule, and none next
    oc.rule = ThresholdRule(0.5)
    [c6] = oc.update(6, STAMP0_NS + 2 * NS, 21, 100.0, CLASSES, a_prediction(0.6))
    assert c6["rule"]["threshold"] == 0.5 and oc.end(5) == [] and oc.standing is not None
    for bad in ("[]", "7", json.dumps(c6 | {"stamp": "soon"}), json.dumps(c6 | {"target": None}),
                json.dumps(c6 | {"movement": True})):
        with pytest.raises(ValueError):
            decode(bad)
    assert decode(encode(c6)) == c6


class FakePublishers:
    """The forecaster's view of ``Publishers``: nobody listens to the forecasts; the
    commitment messages are kept."""

    def __init__(self) -> None:
        self.on_rest = None
        self.texts: list[str] = []

    def wants_forecast(self) -> bool:
        return False

    def commitment(self, text: str) -> None:
        self.texts.append(text)


def test_the_forecast_thread_commits_and_releases_on_rest_and_swap() -> None:
    """With nobody listening the forecast thread still forecasts for the rule; a movement's
    rest (from the executor thread) and a model swap release what stands; counted."""
    from promp_predictor.core.model_loading import load_active
    from promp_predictor.online.handoff import Snapshot
    from promp_predictor.ros.forecaster import Forecaster
    from promp_predictor.ros.outputs import LatchedClasses
    from promp_predictor.ros.stats import NodeStats

    active = load_active("", "default")
    publish, latched, stats, errors = FakePublishers(), LatchedClasses(), NodeStats(), []
    latched.latch(active.classes, lambda: None)
    context = type("Context", (), {"ok": lambda self: True})()
    f = Forecaster(publish, latched, stats, lambda *a: errors.append(a),
                   lambda: active.method, context,
                   DEFAULT_PARAMS | {"commitment_rule": "threshold"})
    try:
        xyz = synth.table_movement(np.random.default_rng(3), "LT", "anna").xyz

        def feed(movement: int, n: int) -> None:
            snap = Snapshot(movement, xyz[:n], STAMP0_NS + n * 10**7, active.method, 0.8)
            f.offer(snap, 0.0)
            deadline = time.monotonic() + 30
            while stats.total("forecasts") < feed.made + 1 and time.monotonic() < deadline:
                time.sleep(0.005)
            feed.made += 1

        feed.made = 0
        for n in range(10, len(xyz), 10):
            feed(1, n)
        states = [json.loads(t)["state"] for t in publish.texts]
        assert states == ["commit"], (states, errors)
        publish.on_rest(1)  # the executor thread: movement 1 at rest

        def wait(count: int) -> list[str]:
            deadline = time.monotonic() + 30
            while len(publish.texts) < count and time.monotonic() < deadline:
                time.sleep(0.005)
            return [json.loads(t)["state"] for t in publish.texts]

        assert wait(2) == ["commit", "release"]
        feed(1, len(xyz))  # a late one of movement 1: nothing
        for n in range(10, len(xyz), 10):
            feed(2, n)
        latched.latch(active.classes, lambda: None)  # a model swapped in
        assert wait(4) == ["commit", "release", "commit", "release"]
        assert [stats.total(k) for k in ("commitments", "releases", "retractions")] == [2, 2, 0]
        assert f.rule == "threshold" and not errors
        f.configure(DEFAULT_PARAMS)
        assert f.rule == "expected_gain"
    finally:
        f.close()


def test_the_robot_pairs_each_label_with_its_goal_and_reason() -> None:
    """``PaperLabels``: a label and the reason of one prediction, in either order, with the
    goal's stamp, in the robot's movement that holds it; ``rest`` is no prediction's."""
    from promp_predictor.ros.assist import PaperLabels

    paper = PaperLabels(CLASSES)
    assert paper.take("label", "LT") == []  # no goal yet
    paper.moved((3, STAMP0_NS))
    paper.goal(STAMP0_NS + 5 * 10**7)
    assert paper.take("label", "LT") == []
    [commit] = paper.take("reason", "reach")
    assert (commit["state"], commit["target"], commit["stamp"], commit["movement"],
            commit["start"]) == ("commit", "LT", STAMP0_NS + 5 * 10**7, 3, STAMP0_NS)
    paper.goal(STAMP0_NS + 6 * 10**7)
    assert paper.take("reason", "rest") == [] and paper.take("reason", "return") == []
    assert [m["state"] for m in paper.take("label", "None")] == ["retract"]
    paper.moved((4, STAMP0_NS + NS))
    paper.goal(STAMP0_NS + NS + 10**7)
    assert paper.take("label", "BC") == []
    assert [m["state"] for m in paper.take("reason", "reach")] == ["commit"]


# ----- over DDS -----
class CommitmentClient:
    """Publishes a bag's poses to the node (``ReplayClient``) and keeps every ``~/commitment``
    text; ``connected`` once the node and the robot both listen."""

    def __init__(self, domain: int) -> None:
        from promp_predictor.ros.replay_client import ReplayClient

        self.replay = ReplayClient(domain)
        self.texts: list[str] = []
        self.sub = self.replay.node.create_subscription(
            String, f"{NODE}/commitment", lambda m: self.texts.append(m.data), LATCHED)

    def connected(self) -> bool:
        node = self.replay.node
        return self.replay.connected() and self.sub.get_publisher_count() > 0 \
            and node.count_subscribers(node_topic(POSE_TOPIC)) >= 2  # the node and the robot

    def close(self) -> None:
        self.replay.close()


def check_commitments(messages: list[dict]) -> None:
    """Per movement (in order): at most one commitment stands, a retraction or release ends
    one, a commit comes before its release, nothing after the release."""
    movements = [m["movement"] for m in messages]
    assert movements == sorted(movements)
    for movement in dict.fromkeys(movements):
        standing, released = 0, False
        for m in (x for x in messages if x["movement"] == movement):
            assert not released, f"a message after the release of movement {movement}"
            if m["state"] == "commit":
                assert standing == 0 and m["target"] in CLASSES
                standing = 1
            else:
                assert standing == 1, f"{m['state']} with nothing standing: {messages}"
                standing, released = 0, m["state"] == "release"
            assert m["start"] <= m["stamp"]


def set_params(client, check, **values) -> bool:
    """Set the node's parameters over its parameter service; whether they were accepted."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    params = AsyncParameterClient(client.node, "promp_predictor")
    assert params.wait_for_services(timeout_sec=30.0)
    future = params.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    client.spin_while(lambda: not future.done(), check, until=time.monotonic() + 30)
    return all(r.successful for r in future.result().results)


def run_robot(domain: int, **kwargs) -> tuple[threading.Thread, dict, dict]:
    """``run_assist`` in a thread; (the thread, the result: summary or error, the trace)."""
    from promp_predictor.ros.assist import run_assist

    started, result, trace = threading.Event(), {}, {}

    def run() -> None:
        try:
            result["summary"] = run_assist(None, domain, started=started, trace=trace,
                                           timeout_s=120.0, **kwargs)
        except BaseException as exc:  # reported by the test
            result["error"] = exc
            started.set()

    thread = threading.Thread(target=run, name="robot", daemon=True)
    thread.start()
    assert started.wait(60.0) and "error" not in result, result
    return thread, result, trace


def test_the_node_commits_and_the_robot_acts_on_it(tmp_path: Path, domain_id: int,
                                                   start_node) -> None:  # noqa: F811
    """A synthetic recording (4 reaches, 4 returns) at rate 2 through the node, with the robot
    node beside it and no ``~/forecast/*`` subscriber: the node forecasts for its rule and its
    ``~/commitment`` messages decode and keep one commitment at most per movement; a late
    subscriber gets the last one; the rule changes at run time, out-of-range values refused.
    The robot scores its three policies on every reach, the reactive one without commitments,
    and its ``commitment`` rows are an offline ``RobotLoop``'s over the same poses and
    messages."""
    from promp_predictor.core.assist.policies import model_scene
    from promp_predictor.core.assist.robot import RobotSpec
    from promp_predictor.core.model_loading import load_model
    from promp_predictor.online.robot_loop import RobotLoop, replayed
    from promp_predictor.online.segmenter import segmenter_config
    from promp_predictor.ros.assist import POLICIES

    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=5, movements_per_class=1, pose_topic=TOPIC)
    data = bagfile.read_bag(bag)
    reaches = len(bagfile.labelled_segments(data))
    robot, result, trace = run_robot(domain_id, until_idle_s=3.0,
                                     pose_topic=node_topic(POSE_TOPIC))
    node = start_node()
    client = CommitmentClient(domain_id)
    try:
        def alive() -> None:
            assert node.alive(), node.stderr()

        c = client.replay
        c.spin_while(lambda: not client.connected(), alive, until=time.monotonic() + 60)
        assert client.connected(), node.stderr()
        c.publish([(p.bag_ns, p.stamp_ns, p.raw) for p in data.poses], 2.0, alive)
        c.spin_while(robot.is_alive, alive, until=time.monotonic() + 60)
        assert not robot.is_alive() and "error" not in result, result
        c.spin_while(lambda: not c.capture.diagnostics
                     or c.capture.diagnostics[-1][1]["received"] < len(c.capture.published),
                     alive, until=time.monotonic() + 10)
        counts = c.capture.diagnostics[-1][1]

        late: list[str] = []
        c.node.create_subscription(String, f"{NODE}/commitment", lambda m: late.append(m.data),
                                   LATCHED)
        c.spin_while(lambda: not late, alive, until=time.monotonic() + 20)
        assert late == client.texts[-1:]
        changed = set_params(c, alive, commitment_rule="threshold", commitment_threshold=0.9)
        refused = [set_params(c, alive, **{k: v}) for k, v in (
            ("commitment_rule", "maybe"), ("commitment_price", 200.0),
            ("commitment_hold", -1.0))]
        seen = len(c.capture.diagnostics)
        c.spin_while(lambda: len(c.capture.diagnostics) <= seen, alive,
                     until=time.monotonic() + 10)
        rule_now = c.capture.diagnostics[-1][1]["commitment_rule"]
        assert node.stop() == 0, node.stderr()
    finally:
        client.close()

    messages = [decode(t) for t in client.texts]
    check_commitments(messages)
    states = [m["state"] for m in messages]
    assert "commit" in states and states[-1] == "release"
    assert counts["commitments"] == states.count("commit") and counts["forecasts"] > 0
    assert counts["releases"] == states.count("release")
    assert counts["commitment_rule"] == "expected_gain"
    assert changed and not any(refused) and rule_now == "threshold"  # for the next movement

    summary = result["summary"]
    assert set(summary["policies"]) == set(POLICIES)
    assert all(summary["policies"][p]["reaches"] == reaches for p in POLICIES), summary
    assert summary["returns"] == reaches  # each reach and its way back
    assert summary["policies"]["reactive"]["commitments_per_100"] == 0.0
    assert summary["policies"]["first_label"]["commitments_per_100"] >= 100.0  # it acts on labels
    assert trace["messages"]["commitment"] == messages  # the robot got every one
    assert summary["counts"]["bad_messages"] == 0

    _, model = load_model(None)
    loop = RobotLoop(model_scene(model, RobotSpec()), RobotSpec(),
                     segmenter_config(DEFAULT_PARAMS, model.rate_hz), POLICIES)
    for policy in POLICIES:
        for m in trace["messages"][policy]:
            loop.message(policy, m)
    poses = data.triples() if len(trace["poses"]) == len(data.poses) else trace["poses"]
    rows = replayed(loop, poses)
    assert [r["commitment"] for r in rows] == [r["commitment"] for r in trace["rows"]]
    assert [r["first_label"] for r in rows] == [r["first_label"] for r in trace["rows"]]


def test_a_bad_commitment_message_is_counted_and_survived(domain_id: int) -> None:
    """Texts that are no commitment message on ``<predictor>/commitment`` are counted; the
    robot goes on: a good one after them and a reach are scored."""
    from promp_predictor.ros.replay_client import OwnContext

    robot, result, _ = run_robot(domain_id, until_idle_s=1.5, predictor="/test_predictor",
                                 pose_topic="/test_pose")
    side = OwnContext(domain_id, "test_side")
    try:
        n = side.node
        pub = n.create_publisher(String, "/test_predictor/commitment", LATCHED)
        poses = n.create_publisher(PoseStamped, "/test_pose", LATCHED)
        deadline = time.monotonic() + 30
        while (pub.get_subscription_count() == 0 or poses.get_subscription_count() == 0) \
                and time.monotonic() < deadline:
            side.executor.spin_once(timeout_sec=0.05)
        out = synth.table_movement(np.random.default_rng(7), "LT", "anna").xyz
        xyz = np.concatenate([np.repeat(out[:1], 80, axis=0), out,
                              np.repeat(out[-1:], 80, axis=0)])
        good = {"state": "commit", "target": "LT", "movement": 1,
                "stamp": STAMP0_NS + (80 + len(out) // 3) * 10**7, "start": STAMP0_NS,
                "arrival": None, "probability": 0.9, "rule": {"rule": "test"}}
        for text in ("no json", "3", json.dumps({"state": "commit"}),
                     json.dumps(good | {"stamp": math.pi}), encode(good)):
            pub.publish(String(data=text))
            time.sleep(0.05)  # the publisher's history is 1 deep: one at a time
            side.executor.spin_once(timeout_sec=0.05)
        for k, p in enumerate(xyz):
            msg = PoseStamped()
            msg.header.frame_id = "world"
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(STAMP0_NS + k * 10**7, NS)
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, p)
            poses.publish(msg)
            time.sleep(0.002)
        robot.join(60.0)
    finally:
        side.close()
    assert not robot.is_alive() and "error" not in result, result
    summary = result["summary"]
    assert summary["counts"]["bad_messages"] == 4, summary["counts"]
    assert summary["counts"]["commitment_messages"] == 1
    ours = summary["policies"]["commitment"]
    assert ours["reaches"] == 1 and ours["commitments_per_100"] == 100.0, summary
    assert ours["wrong_per_100"] == 0.0 and ours["lead_median_s"] > 0
