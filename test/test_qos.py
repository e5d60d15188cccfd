"""The pose subscription's QoS over DDS: overridable with the standard
``qos_overrides./<topic>.subscription.*`` parameters, and a publisher it cannot take (a
best-effort mocap driver against a reliable subscription) caught: logged once with the fix,
counted in ``/diagnostics``, and named by the self-check."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from test_node import NODE, Client, client, models, start_node  # noqa: F401 (fixtures)

OVERRIDE = f"qos_overrides.{NODE}/pose.subscription"
POSES = 40


def poses_arrive(side: Client, node, reliability: ReliabilityPolicy,
                 durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> bool:
    """Publish POSES poses with a publisher of ``reliability`` and ``durability``; did the node
    receive them?"""
    pub = side.node.create_publisher(PoseStamped, f"{NODE}/pose", QoSProfile(
        depth=100, reliability=reliability, durability=durability))
    side.spin_until(lambda: pub.get_subscription_count() > 0
                    or "incompatible QoS" in node.stderr(), 30.0, "the publisher matched", node)
    side.spin_for(0.5)
    before = int(side.settle(node)["received"])
    side.send(side.stamped([(0.0, 0.0, 0.0)] * POSES), pub=pub)
    side.spin_for(1.5)
    n = len(side.diagnostics)
    side.spin_until(lambda: len(side.diagnostics) > n, 10.0, "diagnostics", node)
    side.node.destroy_publisher(pub)
    return int(side.diagnostics[-1]["received"]) - before == POSES


@pytest.mark.parametrize("setting", ["default", "reliable"])
def test_publishers_against_each_subscription_setting(setting: str, client: Client,  # noqa: F811
                                                       start_node,  # noqa: F811
                                                       models: dict[str, Path]) -> None:  # noqa: F811
    args = ["-p", f"model_path:={models['table']}"]
    if setting == "reliable":
        args += ["-p", f"{OVERRIDE}.reliability:=reliable", "-p", f"{OVERRIDE}.depth:=50"]
    node = start_node(*args)
    client.wait_ready(node)
    listening = next(line for line in node.stderr().splitlines() if "listening on" in line)
    assert ("reliable, volatile, depth 50" if setting == "reliable"
            else "best_effort, volatile, depth 100") in listening, listening
    assert "unknown parameter" not in node.stderr()

    assert poses_arrive(client, node, ReliabilityPolicy.RELIABLE)
    best_effort = poses_arrive(client, node, ReliabilityPolicy.BEST_EFFORT)
    values = client.diagnostics[-1]
    if setting == "default":  # best effort takes both
        assert best_effort
        assert int(values["incompatible_qos"]) == 0
        assert values["check_qos"].startswith("ok")
        return
    assert not best_effort  # nothing arrives: caught, counted, said once with the fix
    log = node.stderr()
    lines = [line for line in log.splitlines() if "incompatible QoS" in line]
    assert len(lines) == 1, log
    assert f"{OVERRIDE}.reliability:=best_effort" in lines[0]
    assert int(values["incompatible_qos"]) >= 1
    assert node.stop() == 0, node.stderr()


def test_a_transient_local_subscription_takes_only_transient_local(
        client: Client, start_node, models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}",
                      "-p", f"{OVERRIDE}.reliability:=reliable",
                      "-p", f"{OVERRIDE}.durability:=transient_local")
    # the client's own pose publisher (reliable, volatile) is one it cannot take: said at once
    client.spin_until(lambda: bool(client.classes) and "incompatible QoS" in node.stderr(),
                      60.0, "the classes and the incompatible-QoS line", node)
    line = next(x for x in node.stderr().splitlines() if "incompatible QoS" in x)
    assert f"{OVERRIDE}.durability:=volatile" in line, line
    assert "reliable, transient_local, depth 100" in node.stderr()
    assert poses_arrive(client, node, ReliabilityPolicy.RELIABLE,
                        DurabilityPolicy.TRANSIENT_LOCAL)
    assert int(client.diagnostics[-1]["incompatible_qos"]) >= 1
    assert client.diagnostics[-1]["check_qos"].startswith("problem"), client.diagnostics[-1]
    assert node.stop() == 0, node.stderr()


def test_an_override_for_the_topic_before_remapping_is_said(start_node,  # noqa: F811
                                                           models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}", "-r", "~/pose:=/vrpn/wrist/pose",
                      "-p", f"{OVERRIDE}.reliability:=reliable")
    deadline = time.monotonic() + 60.0
    while "listening on" not in node.stderr() and time.monotonic() < deadline:
        time.sleep(0.2)
    log = node.stderr()
    assert "listening on /vrpn/wrist/pose (best_effort" in log, log
    assert (f"ignoring {OVERRIDE}.reliability: the pose subscription is on /vrpn/wrist/pose"
            in log), log
    assert "qos_overrides./vrpn/wrist/pose.subscription.<policy>" in log
    assert node.stop() == 0, node.stderr()


def test_a_bad_override_is_one_line_at_start(start_node,  # noqa: F811
                                             models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}",
                      "-p", f"{OVERRIDE}.reliability:=sometimes")
    assert node.proc.wait(60) == 1
    log = node.stderr()
    errors = [line for line in log.splitlines() if "FATAL" in line or "ERROR" in line]
    assert len(errors) == 1 and "reliability" in errors[0], log
