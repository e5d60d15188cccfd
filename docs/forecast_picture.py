"""Draw docs/forecast_markers.png: the forecast's markers on ``~/markers`` as RViz shows them
from above, made from the messages the node publishes.

As ``markers_picture.py`` (whose recording and drawing it reuses): the node (the demo model,
threshold 0.8, the default ``forecast_period``) in a DDS domain of its own on this machine, one
synthetic table movement to LT as poses at 100 Hz, every MarkerArray recorded. Three arrays
that carry a forecast are drawn: the classes' spheres, their texts and the predicted path as
in docs/markers.png, and the forecast's markers, each 95% ellipsoid (a SPHERE scaled and turned
by its covariance) as the ellipse RViz's top-down view shows (the ellipsoid's outline seen
along z: the x-y block of its shape matrix): the goal's (namespace ``forecast_goal``), those
along the path every 0.25 s (``forecast_path``) and the time to the arrival
(``forecast_arrival``).

    .venv/bin/python docs/forecast_picture.py docs/forecast_markers.png [--domain-id N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from markers_picture import STAMP0_NS, draw, record
from visualization_msgs.msg import Marker

from promp_predictor.constants import NS
from promp_predictor.ros.markers import FORECAST_GOAL_NS, FORECAST_PATH_NS, FORECAST_TEXT_NS
from promp_predictor.ros.ros_env import default_domain_id

MOMENTS = (0.15, 0.3, 0.5)  # of the movement's poses: the forecast arrays nearest are drawn


def outline(marker: Marker) -> tuple[float, float, float]:
    """The top-down outline of an ellipsoid SPHERE marker: width, height (m) and angle (deg)
    of the ellipse, from the x-y block of R diag(semi-axes²) Rᵀ."""
    o = marker.pose.orientation
    x, y, z, w = o.x, o.y, o.z, o.w
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    semi = np.array([marker.scale.x, marker.scale.y, marker.scale.z]) / 2
    values, vectors = np.linalg.eigh((r @ np.diag(semi ** 2) @ r.T)[:2, :2])
    angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
    return 2 * np.sqrt(values[1]), 2 * np.sqrt(values[0]), float(angle)


def draw_forecast(ax, markers: list[Marker]) -> None:
    """The forecast markers of one array, from above."""
    from matplotlib.patches import Ellipse

    labels = {FORECAST_GOAL_NS: "forecast goal, 95%", FORECAST_PATH_NS: "forecast path, 95%"}
    for m in markers:
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        if m.ns in labels and m.action == Marker.ADD:
            width, height, angle = outline(m)
            goal = m.ns == FORECAST_GOAL_NS
            ax.add_patch(Ellipse((m.pose.position.x, m.pose.position.y), width, height,
                                 angle=angle, fc=rgba, ec=rgba[:3], lw=1.2 if goal else 0.6,
                                 ls="-" if goal else "--", label=labels.pop(m.ns)))
        elif m.ns == FORECAST_TEXT_NS and m.action == Marker.ADD:
            # RViz shows it above the goal; seen from above it goes below here
            ax.text(m.pose.position.x, m.pose.position.y - 0.08, f"arrival in {m.text}",
                    color=rgba[:3], ha="center", va="top", fontsize=8)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--domain-id", type=int, default=default_domain_id())
    args = parser.parse_args()
    xyz, arrays = record(args.domain_id)
    forecasts = [a for a in arrays if any(m.ns == FORECAST_GOAL_NS for m in a[1])]
    assert forecasts, "no forecast markers received"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(MOMENTS), figsize=(4 * len(MOMENTS), 4.9), sharey=True)
    onset = 60  # the rest poses before the movement
    for ax, fraction in zip(axes, MOMENTS):
        k = onset + round(fraction * (len(xyz) - 100))
        stamp, markers = min(forecasts, key=lambda a: abs(a[0] - (STAMP0_NS + k * NS // 100)))
        shown = (stamp - STAMP0_NS) * 100 // NS
        draw(ax, [m for m in markers if not m.ns.startswith("forecast_")], xyz[: shown + 1])
        draw_forecast(ax, markers)
        ax.set_title(f"{(shown - onset) / (len(xyz) - 100):.0%} of the movement to LT",
                     fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-0.25, 0.6)
        ax.set_ylim(-0.25, 0.6)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="lower left", fontsize=7)
    fig.suptitle("~/markers from above with the forecast: the 95% ellipsoids of the goal "
                 "(solid) and of the path every 0.25 s (dashed), the time to the arrival",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"{args.out}: {len(arrays)} marker arrays received, {len(forecasts)} with a "
          f"forecast, {len(MOMENTS)} drawn")


if __name__ == "__main__":
    main()
