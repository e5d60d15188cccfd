"""Classification methods: ``default`` (ours), ``paper`` (the paper's) and ``euclidean``."""

from __future__ import annotations

from promp_predictor.core.methods.base import Method, Prediction, Stream
from promp_predictor.core.methods.default import DefaultMethod
from promp_predictor.core.methods.euclidean import EuclideanMethod
from promp_predictor.core.methods.names import METHOD_NAMES
from promp_predictor.core.methods.paper import PaperMethod
from promp_predictor.core.model import MovementModel

METHODS: dict[str, type[Method]] = {
    "default": DefaultMethod,
    "paper": PaperMethod,
    "euclidean": EuclideanMethod,
}
assert tuple(METHODS) == METHOD_NAMES, "methods/names.py names the methods of METHODS"


def make_method(name: str, model: MovementModel, **params) -> Method:
    """A method by name, using an already learned model."""
    try:
        cls = METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose from {', '.join(METHODS)}") from None
    return cls(**params).use_model(model)


__all__ = [
    "METHODS",
    "DefaultMethod",
    "EuclideanMethod",
    "Method",
    "PaperMethod",
    "Prediction",
    "Stream",
    "make_method",
]
