"""The floor of ``bench --e2e``: a bare rclpy echo node, the least any rclpy node can do per pose.

It subscribes ``/promp_echo/pose`` (``geometry_msgs/msg/PoseStamped``) with the predictor node's
QoS (``pose_input.POSE_QOS``) and, in the callback, publishes at once on ``/promp_echo/echo``
(``std_msgs/msg/String``, reliable) the pose's header stamp in ns as text: one message in, one out,
``SingleThreadedExecutor`` (``rclpy.spin``), nothing else. ``bench --e2e`` drives it with the
same poses, rate and driver as the node, so that the node's latency and CPU time per pose can be
read as a multiple of what rclpy itself costs on this machine. Run it with
``python -m promp_predictor.ros.echo``; SIGINT stops it (exit code 0).
"""

from __future__ import annotations

import sys

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import String

from promp_predictor.constants import NS
from promp_predictor.ros.outputs import RELIABLE
from promp_predictor.ros.pose_input import POSE_QOS

ECHO_NODE = "promp_echo"
ECHO_POSE_TOPIC = f"/{ECHO_NODE}/pose"
ECHO_TOPIC = f"/{ECHO_NODE}/echo"


class EchoNode(Node):
    """PoseStamped in, its stamp (ns, as text) out, at once."""

    def __init__(self) -> None:
        super().__init__(ECHO_NODE)
        self._out = self.create_publisher(String, ECHO_TOPIC, RELIABLE)
        self._msg = String()
        self.create_subscription(PoseStamped, ECHO_POSE_TOPIC, self._on_pose, POSE_QOS)

    def _on_pose(self, msg: PoseStamped) -> None:
        self._msg.data = str(msg.header.stamp.sec * NS + msg.header.stamp.nanosec)
        self._out.publish(self._msg)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = EchoNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
