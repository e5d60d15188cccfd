"""Where models come from: a model file, or the demo model shipped in the package. Pure core:
no rclpy."""

from __future__ import annotations

from pathlib import Path

from .model import MovementModel


def demo_model_path() -> Path:
    """The demo model shipped inside the package."""
    return Path(__file__).resolve().parent / "data" / "demo_model.npz"


def load_model(model_path: str | Path | None) -> tuple[str, MovementModel]:
    """The model file ``model_path`` (None or "": the demo model shipped in the package) and
    the path it was read from. Raises ModelError."""
    path = Path(model_path).expanduser() if model_path else demo_model_path()
    return str(path), MovementModel.load(path)
