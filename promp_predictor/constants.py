"""Constants shared by the pure core and the ROS shell: the time unit, the node and its topic
names, and the label published when no class reaches the threshold. Imports nothing."""

from __future__ import annotations

NS = 10**9
"""Nanoseconds per second: header stamps are integer ns."""

STAMP0_NS = 1_700_000_000 * NS
"""The header stamp of the first pose of a synthetic recording (a realistic epoch, 2023)."""

MAX_RATE_HZ = 10000.0
"""The fastest sample rate a model, ``train`` or a recording command takes (Hz)."""

MAX_REACH_M = 10.0
"""The farthest a movement's sample may lie from its first (m): no hand reaches further, and
positions further apart are in another unit than metres (millimetres) or not a hand. The library
refuses such trajectories; the path record of a stream stops growing there."""



NODE_NAME = "promp_predictor"

# Topics relative to the node (``~/...``); ``node_topic`` gives the absolute name.
POSE_TOPIC = "~/pose"
GOAL_TOPIC = "~/goal"
PATH_TOPIC = "~/predicted_path"
PROBABILITIES_TOPIC = "~/probabilities"
LABEL_TOPIC = "~/label"
REASON_TOPIC = "~/reason"  # why the label is None (core.silence.REASONS), or KNOWN_REACH
KNOWN_REACH = "reach"  # the reason published with a class label: a known reach under way
CLASSES_TOPIC = "~/classes"
MARKERS_TOPIC = "~/markers"
# The forecast of a prediction (where and when the hand goes, how sure), rate-limited
FORECAST_GOAL_TOPIC = "~/forecast/goal"
FORECAST_PATH_TOPIC = "~/forecast/path"
FORECAST_UNCERTAINTY_TOPIC = "~/forecast/uncertainty"
FORECAST_ARRIVAL_TOPIC = "~/forecast/arrival"
COMMITMENT_TOPIC = "~/commitment"  # what a robot acts on (online.commitment), latched
DIAGNOSTICS_TOPIC = "/diagnostics"

NONE_LABEL = "None"
"""The text of ``~/label`` (and the report's column) when no class reaches the threshold."""


def node_topic(topic: str, node_name: str = NODE_NAME) -> str:
    """The absolute name of a ``~/`` topic of the node (``~/goal`` -> ``/promp_predictor/goal``)."""
    return f"/{node_name}/{topic[2:]}" if topic.startswith("~/") else topic
