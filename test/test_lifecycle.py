"""The managed node (``ros2 run promp_predictor lifecycle_node``) over DDS, driven through the
``lifecycle_msgs`` services as a lifecycle manager or ``ros2 lifecycle set`` drives it: silent
until active, silent again once deactivated, a bad model fails configure with the reason and
leaves it unconfigured, cleanup and configure again, shutdown; and ``autostart``."""

from __future__ import annotations

import sys
from pathlib import Path

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from test_node import NODE, Client, client, models, movement, start_node  # noqa: F401 (fixtures)

from promp_predictor.online.commitment import decode

MANAGED = [sys.executable, "-m", "promp_predictor.ros.managed_node"]


class Manager:
    """A lifecycle manager's view of the node: its state, and transitions asked for."""

    def __init__(self, side: Client) -> None:
        self.client = side
        self.change = side.node.create_client(ChangeState, f"{NODE}/change_state")
        self.get = side.node.create_client(GetState, f"{NODE}/get_state")

    def ready(self, node) -> None:
        self.client.spin_until(lambda: self.change.service_is_ready()
                               and self.get.service_is_ready(), 60.0,
                               "the lifecycle services", node)

    def _call(self, cli, request, node):
        future = cli.call_async(request)
        self.client.spin_until(future.done, 60.0, f"{request}", node)
        return future.result()

    def state(self, node) -> str:
        return self._call(self.get, GetState.Request(), node).current_state.label

    def set(self, transition: int, node) -> bool:
        return self._call(self.change, ChangeState.Request(
            transition=Transition(id=transition)), node).success


def answered(side: Client, label: str = "LT") -> int:
    """Feed one movement; the labels it got."""
    n = len(side.labels)
    side.feed(movement(n, label))
    side.spin_for(1.0)
    return len(side.labels) - n


def test_transitions_over_the_lifecycle_services(client: Client, start_node,  # noqa: F811
                                                 models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}", cmd=MANAGED)
    manager = Manager(client)
    manager.ready(node)
    assert manager.state(node) == "unconfigured"
    assert manager.set(Transition.TRANSITION_CONFIGURE, node)
    assert manager.state(node) == "inactive"
    client.spin_for(1.5)  # inactive: no subscription, nothing latched, no diagnostics
    assert client.pose_pub.get_subscription_count() == 0
    assert not client.classes and not client.diagnostics

    assert manager.set(Transition.TRANSITION_ACTIVATE, node)
    client.wait_ready(node)
    assert client.classes[-1] == ["BC", "Box", "LB", "LT"]
    assert answered(client) > 0
    client.settle(node)

    assert manager.set(Transition.TRANSITION_DEACTIVATE, node)
    assert manager.state(node) == "inactive"
    client.spin_until(lambda: client.pose_pub.get_subscription_count() == 0, 10.0,
                      "the pose subscription gone", node)
    diagnostics = len(client.diagnostics)
    assert answered(client) == 0  # deactivated: silent
    client.spin_for(1.5)
    assert len(client.diagnostics) == diagnostics

    assert manager.set(Transition.TRANSITION_ACTIVATE, node)
    client.spin_until(lambda: client.pose_pub.get_subscription_count() > 0, 10.0,
                      "the pose subscription back", node)
    assert answered(client, "BC") > 0

    for transition, state in ((Transition.TRANSITION_DEACTIVATE, "inactive"),
                              (Transition.TRANSITION_CLEANUP, "unconfigured"),
                              (Transition.TRANSITION_CONFIGURE, "inactive"),
                              (Transition.TRANSITION_ACTIVATE, "active")):
        assert manager.set(transition, node), (transition, node.stderr())
        assert manager.state(node) == state
    client.spin_until(lambda: client.pose_pub.get_subscription_count() > 0, 10.0,
                      "the pose subscription after cleanup and configure", node)
    assert answered(client, "Box") > 0  # made afresh, it predicts again
    assert manager.set(Transition.TRANSITION_ACTIVE_SHUTDOWN, node)
    assert manager.state(node) == "finalized"
    assert node.stop() == 0, node.stderr()
    assert "Traceback" not in node.stderr()


def test_a_bad_model_fails_configure_with_the_reason(client: Client, start_node,  # noqa: F811
                                                     models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['broken']}", cmd=MANAGED)
    manager = Manager(client)
    manager.ready(node)
    assert not manager.set(Transition.TRANSITION_CONFIGURE, node)
    assert manager.state(node) == "unconfigured"
    log = node.stderr()
    assert "configure failed: cannot load the model" in log and "broken.npz" in log, log
    assert node.alive()  # a manager may set another model and configure again
    (result,) = client.set_params(model_path=str(models["table"]))
    assert result.successful, result.reason
    assert manager.set(Transition.TRANSITION_CONFIGURE, node), node.stderr()
    assert manager.set(Transition.TRANSITION_ACTIVATE, node)
    client.wait_ready(node)
    assert answered(client) > 0
    for transition, state in ((Transition.TRANSITION_DEACTIVATE, "inactive"),
                              (Transition.TRANSITION_CLEANUP, "unconfigured"),
                              (Transition.TRANSITION_UNCONFIGURED_SHUTDOWN, "finalized")):
        assert manager.set(transition, node), (transition, node.stderr())
        assert manager.state(node) == state
    assert node.stop() == 0, node.stderr()


def test_autostart_brings_it_up_without_a_manager(client: Client, start_node,  # noqa: F811
                                                  models: dict[str, Path]) -> None:  # noqa: F811
    node = start_node("-p", f"model_path:={models['table']}", "-p", "autostart:=true",
                      cmd=MANAGED)
    client.wait_ready(node)
    manager = Manager(client)
    manager.ready(node)
    assert manager.state(node) == "active"
    assert answered(client) > 0
    assert node.stop() == 0, node.stderr()

    bad = start_node("-p", f"model_path:={models['broken']}", "-p", "autostart:=true",
                     cmd=MANAGED)
    assert bad.proc.wait(60) == 1
    log = bad.stderr()
    errors = [line for line in log.splitlines() if "FATAL" in line or "ERROR" in line]
    assert len(errors) == 1 and "broken.npz" in errors[0], log


def test_deactivate_releases_the_commitment_standing(client: Client, start_node,  # noqa: F811
                                                     models: dict[str, Path]) -> None:  # noqa: F811
    """A robot acting on ``~/commitment`` is told to stand down when the node deactivates in
    the middle of a reach, and nothing of that reach is committed after."""
    node = start_node("-p", f"model_path:={models['table']}", "-p", "autostart:=true",
                      "-p", "commitment_rule:=threshold", "-p", "commitment_threshold:=0.0",
                      cmd=MANAGED)
    messages: list[dict] = []
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.node.create_subscription(String, f"{NODE}/commitment",
                                    lambda m: messages.append(decode(m.data)), latched)
    client.wait_ready(node)
    client.feed(movement(3, "LT")[:100])  # the rest, then the reach under way: no end
    client.spin_until(lambda: any(m["state"] == "commit" for m in messages), 30.0,
                      "a commitment", node)
    manager = Manager(client)
    manager.ready(node)
    assert manager.set(Transition.TRANSITION_DEACTIVATE, node)
    client.spin_until(lambda: messages[-1]["state"] == "release", 10.0, "the release", node)
    client.spin_for(1.0)
    assert messages[-1]["state"] == "release", messages
    assert node.stop() == 0, node.stderr()

