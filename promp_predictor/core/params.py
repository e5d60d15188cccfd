"""The one parameter schema of the online path: every parameter's name, type, default, range and
description, and the checks that use it.

The node builds its ROS parameter descriptors from ``PARAMS``; ``param_file.load_params``,
``pipeline.stream_bag`` and ``SegmenterConfig`` validate with ``check_params`` and
``check_value``; ``config/params.yaml`` is tested against it. Pure Python: no rclpy, and the
method names are looked up only when a check needs them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from promp_predictor.core.methods.names import METHOD_NAMES


def _method_names() -> tuple[str, ...]:
    return METHOD_NAMES


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. ``low``/``high`` bound a number (inclusive; ``positive`` also refuses 0);
    ``choices`` gives the allowed strings."""

    name: str
    default: str | bool | int | float
    description: str
    low: float | None = None
    high: float | None = None
    positive: bool = False
    choices: Callable[[], tuple[str, ...]] | None = None

    @property
    def type(self) -> type:
        return type(self.default)

    def check(self, value: object) -> str | None:
        """Why ``value`` is unusable for this parameter, or None."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else (f"{self.name} must be true or false, "
                                                         f"got {value!r}")
        if isinstance(self.default, str):
            if not isinstance(value, str):
                return f"{self.name} must be a string, got {value!r}"
            if self.choices is not None and value not in self.choices():
                return f"{self.name} must be one of {', '.join(self.choices())}, got {value!r}"
            return None
        integer = isinstance(self.default, int)
        if isinstance(value, bool) or not isinstance(value, int if integer else int | float):
            return f"{self.name} must be {'an integer' if integer else 'a number'}, got {value!r}"
        if self.low is not None and self.high is not None \
                and not (math.isfinite(value) and self.low <= value <= self.high):
            return f"{self.name} must be in [{self.low}, {self.high}], got {value!r}"
        if not math.isfinite(value):
            return f"{self.name} must be a finite number, got {value!r}"
        if self.positive and value <= 0:
            return f"{self.name} must be > 0, got {value!r}"
        return None


# The shortest reset_time and max_gap: several frames of a 20-100 Hz sensor (shorter, every pose
# is a gap or a rest, and nothing is ever predicted).
MIN_WINDOW_S = 0.05
# ~/commitment's rules (core.assist.rules.RULES) and "none"
COMMITMENT_RULES = ("expected_gain", "threshold", "label", "none")
# ROS's own parameters of every node: the node and the parameter files leave them to ROS.
ROS_OWN = frozenset({"use_sim_time", "start_type_description_service"})

_SPECS = (
    ParamSpec("model_path", "", "model file (.npz); empty: the demo model shipped with the "
              "package"),
    ParamSpec("method", "default", "classification method: default, paper or euclidean",
              choices=_method_names),
    ParamSpec("threshold", 0.8, "minimum class probability to publish a label, else 'None'",
              0.0, 1.0),
    ParamSpec("markers", True, "publish ~/markers (visualization_msgs/MarkerArray) for RViz: "
              "per class a sphere at its end point (alpha: its probability) and its text, and "
              "the predicted path; the node only"),
    ParamSpec("forecast_period", 0.05, "s: at most one forecast (~/forecast/*, the markers' "
              "ellipsoids) this often; 0: one per prediction; the node only", 0.0, 1.0),
    ParamSpec("reset_time", 0.3, "s of stillness (within reset_distance) that end a movement",
              MIN_WINDOW_S, 60.0),
    ParamSpec("reset_distance", 0.05, "m: radius of stillness for reset_time", 0.0, 10.0,
              positive=True),
    ParamSpec("onset_distance", 0.005, "m around the rest position where a movement starts",
              0.0, 10.0),
    ParamSpec("min_points", 3, "samples of a movement before the first prediction", 1, 100000),
    ParamSpec("max_gap", 0.5, "s: a longer gap between poses starts a new movement, and a "
              "longer step back in time is a time reset", MIN_WINDOW_S, 60.0),
    ParamSpec("max_speed", 10.0, "m/s: a faster jump between poses is rejected", 0.0, 1000.0,
              positive=True),
    ParamSpec("frame_id", "", "accepted header frame_id; empty: the first frame seen"),
    ParamSpec("max_points", 3000, "samples in one movement before it is reset", 3, 10_000_000),
    # Adaptation to the person (docs/adaptation.md)
    ParamSpec("adapt", False, "adapt the model to the person after each movement that ends "
              "with a label (targets_path, else the model's own prediction)"),
    ParamSpec("adapt_min_probability", 0.95, "with adapt and no targets_path: the probability "
              "the model's prediction at a movement's end needs to label it", 0.5, 1.0),
    ParamSpec("targets_path", "", "targets file (YAML, as extract takes): with adapt, a "
              "movement is labelled by the nearest target within its radius; empty: none"),
    # The commitment a robot acts on (~/commitment, docs/ros.md); each from the next movement
    ParamSpec("commitment_rule", "expected_gain", "when ~/commitment commits: expected_gain "
              "(ours: p * min(arrival, travel) >= (1 - p) * price), threshold (a class at "
              "commitment_threshold), label (the first ~/label) or off (never; no forecast "
              "made for it)", choices=lambda: COMMITMENT_RULES),
    ParamSpec("commitment_threshold", 0.8, "with commitment_rule threshold: the probability "
              "a class needs", 0.0, 1.0),
    ParamSpec("commitment_price", 4.0, "s a wrong commitment costs (expected_gain)", 0.0,
              100.0),
    ParamSpec("commitment_travel", 0.37, "s: the robot's travel time to a target, the most a "
              "commitment gains (expected_gain)", 0.0, 10.0),
    ParamSpec("commitment_hold", 0.0, "s the rule's criterion must hold for the same class "
              "before it commits", 0.0, 10.0),
    ParamSpec("commitment_retract_below", 0.3, "a commitment is retracted when its class's "
              "probability falls below this (expected_gain)", 0.0, 1.0),
)
PARAMS: dict[str, ParamSpec] = {spec.name: spec for spec in _SPECS}
DEFAULT_PARAMS: dict = {spec.name: spec.default for spec in _SPECS}
SEGMENTER_PARAMS = ("reset_time", "reset_distance", "onset_distance", "min_points", "max_gap",
                    "max_speed", "frame_id", "max_points")
"""The parameters that make a SegmenterConfig (its ``rate_hz`` comes from the model)."""


def check_value(name: str, value: object) -> str | None:
    """Why ``value`` is unusable for parameter ``name``, or None."""
    return PARAMS[name].check(value)


def check_values(values: Mapping[str, object]) -> str | None:
    """Why these values (any subset of the parameters) are unusable together, or None."""
    for name, value in values.items():
        reason = check_value(name, value)
        if reason:
            return reason
    if "min_points" in values and "max_points" in values \
            and values["max_points"] < values["min_points"]:
        return (f"max_points ({values['max_points']}) must be >= min_points "
                f"({values['min_points']})")
    return None


def check_params(params: Mapping[str, object], where: str,
                 extra_keys: Iterable[str] = ()) -> dict:
    """``params`` over the defaults, checked; ``extra_keys`` pass through unchecked. Raises
    ValueError starting with ``where`` for an unknown key or a bad value. An int given for a
    float parameter becomes a float."""
    extra = set(extra_keys)
    unknown = sorted(set(params) - set(PARAMS) - extra)
    if unknown:
        raise ValueError(f"{where}: unknown parameter(s) {', '.join(unknown)}; known: "
                         f"{', '.join([*PARAMS, *sorted(extra)])}")
    out = dict(DEFAULT_PARAMS)
    out.update(params)
    reason = check_values({k: v for k, v in out.items() if k in PARAMS})
    if reason:
        raise ValueError(f"{where}: parameter {reason}")
    for name, spec in PARAMS.items():
        if spec.type is float:
            out[name] = float(out[name])
    return out
