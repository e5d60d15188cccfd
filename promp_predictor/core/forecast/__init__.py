"""Where and when the hand goes: the forecast of a prediction (goal, timed path, arrival, each
with its uncertainty), the baselines it is measured against and its scores. Pure: no rclpy."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_MODULES = {  # module: its public names
    "forecast": "CHI2_95_3D Forecast",
}
_EXPORTS = {name: mod for mod, names in _MODULES.items() for name in names.split()}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
