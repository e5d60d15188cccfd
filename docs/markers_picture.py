"""Draw docs/markers.png: what RViz shows of ``~/markers``, made from the messages the node
publishes.

Starts the node (the demo model, threshold 0.8) in a DDS domain of its own on this machine,
sends it one synthetic table movement to LT as poses at 100 Hz, records every MarkerArray on
``/promp_predictor/markers`` and draws three of them, seen from above as RViz's top-down view
does: per class a disc of its sphere (its colour, alpha = the class's probability, the published
label's larger; a thin outline added, where RViz draws nothing at alpha 0), its text, the
LINE_STRIP of the predicted path, and (grey, no marker) the poses sent so far.

    .venv/bin/python docs/markers_picture.py docs/markers.png [--domain-id N]
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from promp_predictor.constants import MARKERS_TOPIC, NS, POSE_TOPIC, node_topic
from promp_predictor.core import synth
from promp_predictor.ros.replay_client import OwnContext
from promp_predictor.ros.ros_env import default_domain_id, ros_env, stop_process

REPO = Path(__file__).resolve().parents[1]
STAMP0_NS = 1_700_000_000 * NS
MOMENTS = (0.3, 0.5, 0.9)  # of the movement's poses, the arrays drawn


def record(domain_id: int) -> tuple[np.ndarray, list[tuple[int, list[Marker]]]]:
    """The poses sent and every marker array with ADDs, by the stamp of its newest pose."""
    xyz = synth.table_movement(np.random.default_rng(5), "LT", "anna").xyz
    xyz = np.concatenate([np.repeat(xyz[:1], 60, axis=0), xyz, np.repeat(xyz[-1:], 40, axis=0)])
    node = subprocess.Popen([sys.executable, "-m", "promp_predictor.ros.node", "--ros-args",
                             "-p", "threshold:=0.8"], env=ros_env(domain_id),
                            stdin=subprocess.DEVNULL)
    side = OwnContext(domain_id, "markers_picture")
    arrays: list[tuple[int, list[Marker]]] = []
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    sub = side.node.create_subscription(
        MarkerArray, node_topic(MARKERS_TOPIC),
        lambda m: arrays.append((m.markers[0].header.stamp.sec * NS
                                 + m.markers[0].header.stamp.nanosec, list(m.markers)))
        if m.markers and m.markers[0].action == Marker.ADD else None, reliable)
    pub = side.node.create_publisher(PoseStamped, node_topic(POSE_TOPIC), reliable)
    try:
        deadline = time.monotonic() + 60.0
        while not (sub.get_publisher_count() and pub.get_subscription_count()):
            assert time.monotonic() < deadline and node.poll() is None, "the node did not start"
            side.executor.spin_once(timeout_sec=0.05)
        for i, p in enumerate(xyz):
            msg = PoseStamped()
            msg.header.frame_id = "world"
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(STAMP0_NS + i * NS // 100, NS)
            msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = map(float, p)
            msg.pose.orientation.w = 1.0
            pub.publish(msg)
            side.executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            side.executor.spin_once(timeout_sec=0.05)
    finally:
        side.close()
        stop_process(node, 15.0, signal.SIGINT)
    return xyz, arrays


def draw(ax, markers: list[Marker], poses: np.ndarray) -> None:
    """One MarkerArray from above (x right, y up), as RViz's top-down view draws it."""
    from matplotlib.patches import Circle

    ax.plot(poses[:, 0], poses[:, 1], color="0.6", lw=1, label="poses so far (no marker)")
    for m in markers:
        if m.ns.startswith("forecast_"):  # the forecast's: docs/forecast_picture.py
            continue
        x, y = m.pose.position.x, m.pose.position.y
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        if m.type == Marker.SPHERE:
            # the thin outline is this picture's: at alpha 0 RViz draws nothing
            ax.add_patch(Circle((x, y), m.scale.x / 2, fc=rgba, ec=rgba[:3], lw=0.5))
        elif m.type == Marker.TEXT_VIEW_FACING:
            ax.text(x, y + 0.05, m.text, color=rgba[:3], ha="center", va="bottom",
                    fontsize=7 if m.scale.z < 0.04 else 10,
                    fontweight="normal" if m.scale.z < 0.04 else "bold")
        elif m.type == Marker.LINE_STRIP and m.points:
            pts = np.array([[p.x, p.y] for p in m.points])
            ax.plot(pts[:, 0], pts[:, 1], color=rgba[:3], lw=2, label="predicted path")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--domain-id", type=int, default=default_domain_id())
    args = parser.parse_args()
    xyz, arrays = record(args.domain_id)
    assert arrays, "no markers received"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(MOMENTS), figsize=(4 * len(MOMENTS), 4.7), sharey=True)
    onset = 60  # the rest poses before the movement
    for ax, fraction in zip(axes, MOMENTS):
        k = onset + round(fraction * (len(xyz) - 100))
        stamp = STAMP0_NS + k * NS // 100
        _, markers = min(arrays, key=lambda a: abs(a[0] - stamp))
        draw(ax, markers, xyz[: k + 1])
        ax.set_title(f"{fraction:.0%} of the movement to LT", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-0.25, 0.6)
        ax.set_ylim(-0.25, 0.6)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle("~/markers from above: a sphere per class at its mean end point "
                 "(alpha = probability; the label's larger), the predicted path", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"{args.out}: {len(arrays)} marker arrays received, {len(MOMENTS)} drawn")


if __name__ == "__main__":
    main()
