"""The entities a node made (publishers, subscriptions, services, clients, timers, guard
conditions), listed and destroyed: the managed node's cleanup undoes its configure with them."""

from __future__ import annotations

from rclpy.lifecycle import LifecyclePublisher
from rclpy.node import Node

KINDS = ("publishers", "subscriptions", "services", "clients", "timers", "guards")


def entities(node: Node) -> dict[str, list]:
    """``node``'s entities now, by kind."""
    return {kind: list(getattr(node, kind)) for kind in KINDS}


def made_since(node: Node, before: dict[str, list]) -> dict[str, list]:
    """The entities ``node`` has made since ``before`` (``entities``)."""
    return {kind: [e for e in now if e not in before[kind]]
            for kind, now in entities(node).items()}


def destroy(node: Node, made: dict[str, list]) -> None:
    """Destroy ``made`` (``made_since``) on ``node``."""
    for pub in made.get("publishers", []):
        if isinstance(pub, LifecyclePublisher):
            node.destroy_lifecycle_publisher(pub)
        else:
            node.destroy_publisher(pub)
    for kind, how in (("subscriptions", node.destroy_subscription),
                      ("services", node.destroy_service), ("clients", node.destroy_client),
                      ("timers", node.destroy_timer), ("guards", node.destroy_guard_condition)):
        for entity in made.get(kind, []):
            how(entity)
