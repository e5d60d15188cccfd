"""The pose subscription's QoS: sensor data with a deeper queue, and the standard QoS override
parameters (``qos_overrides./<ns>/promp_predictor/pose.subscription.<policy>``) on the node's."""

from __future__ import annotations

from collections.abc import Callable

from geometry_msgs.msg import PoseStamped
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSPolicyKind, QoSProfile, qos_profile_sensor_data
from rclpy.qos_overriding_options import InvalidQosOverridesError, QoSOverridingOptions
from rclpy.subscription import Subscription

# The policies a user may override, read when the subscription is made.
POSE_QOS_OVERRIDES = QoSOverridingOptions(policy_kinds=(
    QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY, QoSPolicyKind.HISTORY,
    QoSPolicyKind.DEPTH))
QOS_CHOICES = ("reliability: best_effort or reliable; durability: volatile or transient_local; "
               "history: keep_last or keep_all; depth: an integer")


def pose_qos() -> QoSProfile:
    """Sensor-data QoS (best effort, volatile: reliable publishers and bag players connect too)
    but with a queue of 1 s at 100 Hz instead of 5 samples: the segmenter wants every pose, and
    a short stall of the executor thread (the GIL held by the worker) must not drop them. A new
    profile each time: rclpy writes the overrides into the one it is given."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability)


POSE_QOS = pose_qos()  # for the nodes that take no overrides (the robot node, the echo)


def subscribe_poses(node: Node, topic: str, callback: Callable,
                    on_incompatible: Callable) -> Subscription:
    """``node``'s pose subscription, its QoS overridable; ``on_incompatible`` gets rclpy's
    incompatible-QoS events. ValueError naming the policies' choices for a bad override."""
    try:
        return node.create_subscription(
            PoseStamped, topic, callback, pose_qos(), qos_overriding_options=POSE_QOS_OVERRIDES,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=on_incompatible))
    except (InvalidQosOverridesError, RuntimeError, ValueError, TypeError) as exc:
        raise ValueError(f"pose subscription: {exc} ({QOS_CHOICES})") from None


def stray_overrides(names, topic: str) -> list[str]:
    """The QoS override parameters among ``names`` that name another topic than the pose
    subscription's ``topic`` (rclpy names them by the topic after remapping, and ignores the
    others without a word)."""
    return sorted(n for n in names if n.startswith("qos_overrides.")
                  and not n.startswith(f"qos_overrides.{topic}.subscription."))
