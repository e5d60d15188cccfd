"""The targets file: where the objects a person reaches for are, in the frame of the recording.

```yaml
frame_id: world
targets:
  box: [0.45, 0.15, 0.12]
  left_bin: [0.10, 0.40, 0.00]
```

Every problem is a one-line ValueError naming the file and the field: not valid YAML, a missing
``frame_id`` or ``targets``, a target that is not three finite numbers, a name that cannot be a
class folder, two targets closer than twice the labelling radius.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from promp_predictor.core.dataset import check_class_name

DEFAULT_RADIUS_M = 0.08


@dataclass(frozen=True)
class Targets:
    """Named target positions (m) in ``frame_id``; ``frame_id`` "" means the bag's frame."""

    frame_id: str
    names: tuple[str, ...]
    positions: np.ndarray  # (k, 3)
    source: str = ""

    def nearest(self, point: np.ndarray) -> tuple[str, float]:
        """The target nearest to ``point`` and its distance (m)."""
        dist = np.linalg.norm(self.positions - np.asarray(point, dtype=float), axis=1)
        k = int(np.argmin(dist))
        return self.names[k], float(dist[k])

    def check_spacing(self, radius: float) -> None:
        """Two targets closer than ``2 * radius`` would make the labels ambiguous."""
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"radius must be a positive number of metres, got {radius!r}")
        for i in range(len(self.names)):
            for j in range(i + 1, len(self.names)):
                d = float(np.linalg.norm(self.positions[i] - self.positions[j]))
                if d < 2 * radius:
                    raise ValueError(
                        f"{self.source or 'targets'}: targets {self.names[i]} and "
                        f"{self.names[j]} are {d:.3f} m apart, closer than 2 x radius "
                        f"({2 * radius:.3f} m); move them apart or lower --radius")


def _position(value: object, where: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ValueError(f"{where}: expected three coordinates [x, y, z], got {value!r}")
    out = []
    for axis, v in zip("xyz", value):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{where}: coordinate {axis} {v!r} is not a finite number")
        out.append(float(v))
    return out


def targets_from_mapping(data: object, source: str) -> Targets:
    """Targets from the parsed YAML ``data`` (see the module docstring)."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a mapping with frame_id and targets")
    unknown = sorted(set(map(str, data)) - {"frame_id", "targets"})
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {', '.join(unknown)}; expected frame_id "
                         "and targets")
    frame = data.get("frame_id")
    if not isinstance(frame, str) or not frame:
        raise ValueError(f"{source}: frame_id must be the frame of the recording, e.g. world")
    targets = data.get("targets")
    if not isinstance(targets, Mapping) or not targets:
        raise ValueError(f"{source}: targets must map each name to [x, y, z]")
    names = tuple(check_class_name(n, f"{source}: targets") for n in targets)
    positions = np.array([_position(targets[n], f"{source}: targets.{n}") for n in names])
    return Targets(frame, names, positions, source)


def load_targets(path: str | Path, radius: float = DEFAULT_RADIUS_M) -> Targets:
    """Read and check a targets file, including the spacing for ``radius``."""
    import yaml

    from promp_predictor.yaml_unique import safe_load_unique

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read targets file: {exc}") from None
    try:
        data = safe_load_unique(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise ValueError(f"{where}: not valid YAML: {problem}") from None
    targets = targets_from_mapping(data, str(path))
    targets.check_spacing(radius)
    return targets


def targets_text(frame_id: str, positions: Mapping[str, tuple[float, float, float]]) -> str:
    """A targets file for ``positions`` in ``frame_id``."""
    lines = [f"frame_id: {frame_id}", "targets:"]
    lines += [f"  {name}: [{p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}]" for name, p in positions.items()]
    return "\n".join(lines) + "\n"
