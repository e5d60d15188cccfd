"""ROS parameter files (``node_name: ros__parameters: {...}``) read without ROS, checked
against the schema in ``params``. Pure core: no rclpy.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path

from promp_predictor.constants import NODE_NAME
from promp_predictor.core.params import DEFAULT_PARAMS, PARAMS, ROS_OWN, check_params


def applies(key: str, node: str) -> bool:
    """Whether a parameter file's entry ``key`` is for the node of fully qualified name
    ``node`` as ROS reads it: ``*`` one part of the name, ``**`` any number of parts, a key
    without a leading ``/`` relative to the root."""
    pattern = ""
    for part in key.strip("/").split("/"):
        pattern += {"**": r"(/[^/]+)*", "*": r"/[^/]+"}.get(part, "/" + re.escape(part))
    return re.fullmatch(pattern, node) is not None


def load_params(path: str | Path | None, node_name: str = NODE_NAME,
                extra_keys: Iterable[str] = ()) -> dict:
    """Parameters from a ROS parameter file (``node_name: ros__parameters: {...}``; every
    entry that ``applies`` to the node counts, e.g. ``/**`` and ``/node_name``, a later one
    winning, as in ROS), over
    ``DEFAULT_PARAMS``. None gives the defaults. ``extra_keys`` are accepted as they are (the
    node's own parameters) and ROS's own (``params.ROS_OWN``, e.g. ``use_sim_time``) are left
    out, as the node leaves them to ROS; any other unknown key is an error naming the file.
    """
    if path is None:
        return dict(DEFAULT_PARAMS)
    import yaml  # only needed here

    from promp_predictor.yaml_unique import safe_load_unique

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read parameter file: {exc}") from None
    try:
        data = safe_load_unique(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of node names, got {type(data).__name__}")
    params: dict = {}
    keys = [key for key in data if applies(str(key), f"/{node_name}")]
    if data and not keys:
        raise ValueError(f"{path}: no entry for node {node_name!r} (the file has "
                         f"{', '.join(repr(str(k)) for k in data)}); ROS gives the node those "
                         f"such as '/**', '/{node_name}' or '{node_name}'")
    for key in keys:  # in the file's order: a later entry wins, as in ROS
        entry = data[key]
        inner = entry.get("ros__parameters") if isinstance(entry, dict) else None
        if not isinstance(inner, dict) or set(entry) != {"ros__parameters"}:
            raise ValueError(f"{path}: {key!r} must hold exactly a 'ros__parameters' mapping")
        params.update(inner)
    params = {k: v for k, v in params.items() if k not in ROS_OWN}  # ROS's, as the node does
    for name, value in params.items():
        if (name in PARAMS and PARAMS[name].type is float and isinstance(value, int)
                and not isinstance(value, bool)):
            raise ValueError(f"{path}: parameter {name} must be written with a decimal point "
                             f"({value}.0): ROS reads {value} as an integer and the node's "
                             f"{name} is a double")
    return check_params(params, str(path), extra_keys)
