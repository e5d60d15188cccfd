"""Classification methods: ``default`` (ours), ``paper`` (the paper's) and ``euclidean``."""

from __future__ import annotations

from ..model import MovementModel
from .base import Method, Prediction, Stream
from .default import DefaultMethod
from .euclidean import EuclideanMethod
from .paper import PaperMethod

METHODS: dict[str, type[Method]] = {
    "default": DefaultMethod,
    "paper": PaperMethod,
    "euclidean": EuclideanMethod,
}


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
