"""Where models come from: a model file or the demo model shipped in the package, and the active
model of the node (the model and its method, swapped as a whole). Pure core: no rclpy."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from promp_predictor.core.methods import METHODS, Method, make_method
from promp_predictor.core.model import ModelError, MovementModel


def demo_model_path() -> Path:
    """The demo model shipped inside the package."""
    return Path(__file__).resolve().parents[1] / "data" / "demo_model.npz"


def load_model(model_path: str | Path | None) -> tuple[str, MovementModel]:
    """The model file ``model_path`` (None or "": the demo model shipped in the package) and
    the path it was read from. Raises ModelError."""
    path = Path(model_path).expanduser() if model_path else demo_model_path()
    return str(path), MovementModel.load(path)


@dataclass(frozen=True)
class ActiveModel:
    """The model in use: swapped as a whole, so a snapshot sees one consistent set;
    ``model_path``: the parameter that named it ("" for the demo model), ``path`` the file."""

    path: str
    method_name: str
    model: MovementModel
    method: Method
    model_path: str

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.model.classes)


def load_active(model_path: str, method_name: str) -> ActiveModel:
    """Load a model file ("" = the demo model) and build the method. Raises ModelError."""
    _known(method_name)  # an unknown method fails before the file is read
    return build_active(*load_model(model_path), method_name, model_path)


@dataclass(frozen=True)
class ModelChange:
    """A model read and checked, whose method is still to be built (``build_active``);
    ``model_path``: the parameter as set ("" for the demo model), ``path`` the file read."""

    path: str
    model: MovementModel
    method_name: str
    model_path: str


def build_active(path: str, model: MovementModel, method_name: str,
                 model_path: str) -> ActiveModel:
    """``model`` (read from ``path``, named by the parameter ``model_path``) under
    ``method_name``, built and warmed up (the slow part: the default method's gain table).
    Raises ModelError."""
    return ActiveModel(path, method_name, model, warm_up(_make(method_name, model)), model_path)


def _known(method_name: str) -> None:
    if method_name not in METHODS:
        raise ModelError(f"unknown method {method_name!r}; choose from {', '.join(METHODS)}")


def _make(method_name: str, model: MovementModel) -> Method:
    _known(method_name)
    try:
        return make_method(method_name, model)
    except Exception as exc:  # a model that loads but that the method cannot use
        raise ModelError(f"the {method_name} method cannot be built with this model: "
                         f"{type(exc).__name__}: {exc}") from None


def warm_up(method: Method) -> Method:
    """One throw-away prediction, so that lazy work (the compiled filter loop's cache, imports)
    is done before the first pose rather than stalling the first prediction. Raises ModelError."""
    try:
        stream = method.new_stream()
        stream.extend(np.zeros((5, 3)))
        stream.predict()
    except Exception as exc:
        raise ModelError(f"the {method.name} method cannot predict with this model: "
                         f"{type(exc).__name__}: {exc}") from None
    return method
