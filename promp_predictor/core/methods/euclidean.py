"""The Euclidean-distance baseline (paper §4.4): the last observed position goes to the nearest
learned end point."""

from __future__ import annotations

import numpy as np

from promp_predictor.core.methods.base import Method, Prediction, checked_number


class EuclideanMethod(Method):
    """Nearest learned end point to the last observed position.

    ``predict_proba`` is a softmax of minus the distances over ``scale`` (m), so that it sums to 1;
    the label is the nearest end point whatever ``scale``. No threshold by default, as in the paper.
    """

    name = "euclidean"

    def __init__(self, threshold: float = 0.0, scale: float = 0.05) -> None:
        super().__init__(threshold)
        self.scale = checked_number("scale", scale, positive=True, high=10.0)

    def _predict_one(self, x: np.ndarray) -> Prediction:
        ends = self.model_.end_points
        d = np.linalg.norm(ends - x[-1], axis=1)
        logits = -(d - d.min()) / self.scale
        proba = np.exp(logits) / np.exp(logits).sum()
        k = int(np.argmin(d))
        goal = ends[k]
        path = np.linspace(x[-1], goal, 20)
        return Prediction(proba, self._decide(proba, k), goal, path, choice=k)
