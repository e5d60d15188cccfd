"""The node's ROS parameters, built from the one schema (``params.PARAMS``): descriptors with
ranges, declaration at start-up, and the check of a proposed change."""

from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from promp_predictor.core.model_loading import ActiveModel, ModelChange, load_model
from promp_predictor.core.params import PARAMS, ROS_OWN, ParamSpec, check_values
from promp_predictor.online.commitment import commitment_rule
from promp_predictor.online.segmenter import segmenter_config

QOS_OVERRIDES = "qos_overrides."  # rclpy's QoS override parameters: /<topic>.subscription.*


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter of the schema: description, range, choices."""
    d = ParameterDescriptor(name=spec.name, description=spec.description)
    if spec.low is not None and spec.type is float:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    elif spec.low is not None and spec.type is int:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    if spec.choices is not None:
        d.additional_constraints = "one of: " + ", ".join(spec.choices())
    return d


def declare_parameters(node: Node, extra: set[str] = frozenset()) -> dict:
    """Declare every parameter of the schema on ``node`` (those declared already are read: a
    managed node configured again); their values. Raises ValueError with one line for a bad
    value, and warns about overrides that are neither ours, nor ``extra`` (the node's own
    beyond the schema), nor QoS overrides: a typo."""
    values = {}
    for name, spec in PARAMS.items():
        if node.has_parameter(name):
            values[name] = node.get_parameter(name).value
            continue
        try:
            values[name] = node.declare_parameter(name, spec.default, descriptor(spec)).value
        except ParameterException as exc:  # out of range or wrong type in an override
            raise ValueError(f"parameter {name}: {exc}") from None
    reason = check_values(values)
    if reason:
        raise ValueError(f"invalid parameters: {reason}")
    check_targets(values)
    unknown = sorted(n for n in set(getattr(node, "_parameter_overrides", {})) - set(PARAMS)
                     - ROS_OWN - extra if not n.startswith(QOS_OVERRIDES))
    if unknown:
        node.get_logger().warning(f"ignoring unknown parameter(s): {', '.join(unknown)}; "
                                  f"known: {', '.join(PARAMS)}")
    return values


def proposed(values: dict, params: list[Parameter]) -> dict:
    """``values`` with the changes of ``params`` (ours only) applied."""
    return {**values, **{p.name: p.value for p in params if p.name in PARAMS}}


def prepare_change(values: dict, new: dict, names: set[str],
                   active: ActiveModel) -> ModelChange | None:
    """Check the proposed parameter values ``new`` (``names`` were set); the model to build and
    swap in (read and checked here, its method built later, off the executor thread), or None
    when the model stays. Raises ValueError with the reason, ModelError or OSError for a model
    that does not load. Setting ``model_path``, even to its value, reloads the file."""
    reason = check_values(new)
    if reason:
        raise ValueError(reason)
    change = None
    if "model_path" in names:
        change = ModelChange(*load_model(new["model_path"]), new["method"], new["model_path"])
    elif new["method"] != values["method"]:
        change = ModelChange(active.path, active.model, new["method"], active.model_path)
    segmenter_config(new, (change or active).model.rate_hz)
    commitment_rule(new)  # ValueError for a rule its parameters cannot make
    if "targets_path" in names:
        check_targets(new)
    return change


def check_targets(values: dict) -> None:
    """ValueError naming the file and the problem unless ``targets_path`` is empty or a
    targets file that loads (``recordings.targets``)."""
    if values["targets_path"]:
        from promp_predictor.recordings.targets import load_targets

        load_targets(values["targets_path"])
