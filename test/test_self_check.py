"""The self-check's findings and their words (``online.self_check``, pure): what the node says in
/diagnostics and ``promp-predictor doctor`` prints."""

from __future__ import annotations

import pytest

from promp_predictor.constants import NS
from promp_predictor.online.self_check import (
    GRACE_S,
    NODE_CHECK,
    NODE_SAYS,
    POSE_TYPE,
    Endpoint,
    Finding,
    diagnostic_rates,
    format_findings,
    frame_finding,
    frames_seen,
    lookalikes,
    node_findings,
    problems,
    qos_fix,
    rate_finding,
    stamp_rate_hz,
    summary,
    topic_findings,
)

TOPIC = "/promp_predictor/pose"
POINT = "geometry_msgs/msg/PointStamped"
BEST_EFFORT = Endpoint("/promp_predictor", POSE_TYPE, reliable=False, transient_local=False)
STRICT = Endpoint("/promp_predictor", POSE_TYPE, reliable=True, transient_local=False)
LATCHED = Endpoint("/promp_predictor", POSE_TYPE, reliable=True, transient_local=True)


def publisher(node: str = "/mocap", topic_type: str = POSE_TYPE, reliable: bool = False,
              transient_local: bool = False) -> Endpoint:
    return Endpoint(node, topic_type, reliable, transient_local)


def by_check(findings: list[Finding]) -> dict[str, Finding]:
    return {f.check: f for f in findings}


def test_qos_fix_names_the_override_for_a_reliable_subscription() -> None:
    fix = qos_fix(TOPIC, STRICT, publisher())
    assert fix == ("/mocap publishes /promp_predictor/pose best effort but the subscription asks "
                   "reliable: nothing arrives; set qos_overrides./promp_predictor/pose."
                   "subscription.reliability:=best_effort (or make the publisher reliable)")


def test_qos_fix_names_the_override_for_a_transient_local_subscription() -> None:
    fix = qos_fix(TOPIC, LATCHED, publisher(reliable=True))
    assert fix == ("/mocap publishes /promp_predictor/pose volatile but the subscription asks "
                   "transient local: nothing arrives; set qos_overrides./promp_predictor/pose."
                   "subscription.durability:=volatile")


@pytest.mark.parametrize(("subscription", "pub"), [
    (BEST_EFFORT, publisher()),  # the node's default takes every publisher
    (BEST_EFFORT, publisher(reliable=True, transient_local=True)),
    (STRICT, publisher(reliable=True)),
    (LATCHED, publisher(reliable=True, transient_local=True)),
])
def test_qos_fix_is_none_where_the_publisher_reaches_the_subscription(subscription, pub) -> None:
    assert qos_fix(TOPIC, subscription, pub) is None


def test_a_silent_topic_is_a_problem_only_after_the_grace() -> None:
    early = by_check(topic_findings(TOPIC, BEST_EFFORT, [], waited_s=GRACE_S - 1.0))
    assert early["publishers"] == Finding("publishers", True,
                                          "waiting for a publisher on /promp_predictor/pose")
    assert early["type"].ok and early["qos"].ok
    late = by_check(topic_findings(TOPIC, BEST_EFFORT, [], waited_s=4.0))
    assert not late["publishers"].ok
    assert late["publishers"].message == (
        "no geometry_msgs/msg/PoseStamped publisher on /promp_predictor/pose after 4 s: start "
        "the mocap driver, or remap the pose topic to the one it publishes (--ros-args -r "
        "'~/pose:=/vrpn_mocap/<rigid body>/pose')")
    assert not by_check(topic_findings(TOPIC, BEST_EFFORT, [], 0.5, grace_s=0.0))[
        "publishers"].ok  # the doctor: no grace


def test_the_publishers_are_named() -> None:
    found = by_check(topic_findings(TOPIC, BEST_EFFORT, [publisher("/b"), publisher("/a")], 9.0))
    assert found["publishers"] == Finding(
        "publishers", True, "2 publisher(s) on /promp_predictor/pose: /a, /b")
    assert found["type"] == Finding("type", True,
                                    "/promp_predictor/pose: geometry_msgs/msg/PoseStamped")
    assert found["qos"] == Finding("qos", True, "QoS compatible")
    assert not problems(list(found.values()))


def test_a_publisher_of_another_type_is_a_problem() -> None:
    found = by_check(topic_findings(TOPIC, BEST_EFFORT, [publisher("/tf", POINT)], 9.0))
    assert not found["type"].ok and not found["publishers"].ok  # none of the right type either
    assert found["type"].message == (
        "/promp_predictor/pose is published as geometry_msgs/msg/PointStamped (/tf); this node "
        "takes geometry_msgs/msg/PoseStamped: remap the pose topic to a PoseStamped one, or "
        "convert (a topic of another type never reaches the node)")
    beside = by_check(topic_findings(TOPIC, BEST_EFFORT, [publisher(), publisher("/tf", POINT)],
                                     9.0))
    assert beside["publishers"].ok and not beside["type"].ok


def test_a_qos_mismatch_is_a_problem_with_each_fix() -> None:
    pubs = [publisher("/a"), publisher("/b"), publisher("/c", reliable=True)]
    qos = by_check(topic_findings(TOPIC, STRICT, pubs, 9.0))["qos"]
    assert not qos.ok
    assert qos.message.count("subscription.reliability:=best_effort") == 2
    assert qos.message.startswith("/a publishes") and "; /b publishes" in qos.message
    other_type = [publisher("/tf", POINT)]  # never matched: its QoS is no finding
    assert by_check(topic_findings(TOPIC, STRICT, other_type, 9.0))["qos"].ok


def test_frame_finding() -> None:
    assert frame_finding("", "", 0) == Finding("frame", True, "no frame seen yet")
    assert frame_finding("", "world", 0) == Finding("frame", True, "frame 'world'")
    refused = frame_finding("world", "mocap", 12)
    assert not refused.ok and refused.message == (
        "12 pose(s) refused: their frame 'mocap' is not 'world' (the frame_id parameter); set "
        "frame_id to the mocap's frame, or \"\" to follow the first one seen")


MOCAP, CAMERA = (100.0, 100.0), (20.0, 100.0)  # recorded at, grid rate


def test_rate_finding() -> None:
    assert rate_finding(None, MOCAP) == Finding("rate", True, "rate not known yet")
    assert rate_finding(100.0, None) == Finding(
        "rate", True, "the model does not say its recordings' rate")
    assert rate_finding(None, None).ok
    assert rate_finding(100.0, MOCAP) == Finding(
        "rate", True, "poses at 100 Hz; the model's recordings at 100 Hz")
    slow = rate_finding(20.0, MOCAP)
    assert not slow.ok and slow.message == (
        "poses at 20 Hz, slower than the 100 Hz of the recordings the model was learned from; "
        "its probabilities are calibrated for that rate: train it on this sensor's recordings")
    fast = rate_finding(100.0, CAMERA)
    assert not fast.ok and fast.message.startswith("poses at 100 Hz, faster than the 20 Hz")
    assert rate_finding(1000.0, MOCAP).ok  # the grid takes 100 Hz of them
    assert rate_finding(50.0, MOCAP).ok and not rate_finding(49.0, MOCAP).ok  # the band's edge
    assert rate_finding(40.0, CAMERA).ok and not rate_finding(41.0, CAMERA).ok


def test_problems_come_in_check_order_the_node_first() -> None:
    findings = [Finding("rate", False, "r"), Finding("type", True, "t"),
                Finding("publishers", False, "p"), Finding(NODE_CHECK, False, "n")]
    assert [f.check for f in problems(findings)] == [NODE_CHECK, "publishers", "rate"]
    assert summary(findings) == "3 problem(s): node, publishers, rate"
    assert summary(findings[1:2]) == "no problem found"
    twice = [Finding("rate", False, "mine"), Finding("rate", False, NODE_SAYS + "its")]
    assert summary(twice) == "1 problem(s): rate"
    assert format_findings(findings[:2]).splitlines() == [
        "PROBLEM  rate: r", "OK       type: t", "1 problem(s): rate"]


def test_node_findings_read_the_diagnostics_values() -> None:
    values = {"check_publishers": "ok: 1 publisher(s) on /x: /mocap",
              "check_rate": "problem: poses at 20 Hz, slower: fix it",
              "check_frame": "garbled", "received": "12"}
    assert node_findings(values) == [
        Finding("publishers", True, NODE_SAYS + "1 publisher(s) on /x: /mocap"),
        Finding("rate", False, NODE_SAYS + "poses at 20 Hz, slower: fix it")]
    assert node_findings({}) == []  # a node that does not check itself


def test_diagnostic_rates() -> None:
    assert diagnostic_rates({"model_frame_rate_hz": "100.000"}) == (100.0, 100.0)
    assert diagnostic_rates({"model_frame_rate_hz": "20.000", "model_rate_hz": "100.000"}) == (
        20.0, 100.0)
    assert diagnostic_rates({"model_frame_rate_hz": "0.000"}) is None  # the model does not say
    assert diagnostic_rates({}) is None
    assert diagnostic_rates({"model_frame_rate_hz": "n/a"}) is None


def test_stamp_rate_is_the_median_interval() -> None:
    stamps = [k * NS // 100 for k in range(20)]
    assert stamp_rate_hz(stamps) == pytest.approx(100.0)
    late = [*stamps[:10], stamps[9] + NS, *(s + NS for s in stamps[10:])]  # one gap of 1 s
    assert stamp_rate_hz(late) == pytest.approx(100.0)
    assert stamp_rate_hz(stamps[:5]) is None  # 4 intervals: too few to say
    assert stamp_rate_hz([0, 0, 0, 0, 0, 0, 0]) is None  # duplicates: no interval


def test_frames_seen() -> None:
    assert frames_seen([], "") == ("", 0)
    assert frames_seen(["world", "world"], "") == ("world", 0)  # "": it follows the first
    assert frames_seen(["world", "mocap", "world"], "world") == ("mocap", 1)
    assert frames_seen(["world"], "world") == ("world", 0)


def test_lookalikes() -> None:
    nodes = ["/left/promp_predictor", "/promp_predictor_replay_1", "/vrpn_mocap", "/x/detector"]
    assert lookalikes(nodes, "/promp_predictor") == ["/left/promp_predictor",
                                                     "/promp_predictor_replay_1"]
    assert lookalikes(nodes, "/right/detector") == ["/left/promp_predictor",
                                                    "/promp_predictor_replay_1", "/x/detector"]
    assert lookalikes(["/vrpn_mocap"], "/promp_predictor") == []
