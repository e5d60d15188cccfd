"""What an online run predicted, prediction by prediction: the record that the pictures
(``online_plots``) and the threshold sweep (``sweep``) are made from."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from promp_predictor.online.report import online_report

DEFAULT_MOVEMENTS = 8  # movements shown in a timeline


@dataclass
class OnlineTrace:
    """The predictions of one run (header stamp of the newest pose used, class probabilities in
    the order of ``classes``, published label or None), the labelled movements they are scored
    against (onset ns, end ns, label) and the threshold of the run. Empty until ``record``."""

    classes: list[str] = field(default_factory=list)
    segments: list[tuple[int, int, str]] = field(default_factory=list)
    stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    proba: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    labels: list[str | None] = field(default_factory=list)
    threshold: float = 0.0

    def record(self, classes: Sequence[str], segments: Sequence[tuple[int, int, str]],
               predictions: Sequence[tuple[int, Sequence[float] | None, str | None]],
               threshold: float) -> None:
        """Keep (stamp ns, probabilities or None, label) predictions; missing probabilities
        (a lost message) are NaN."""
        self.classes = list(classes)
        self.segments = [(int(a), int(b), str(c)) for a, b, c in segments]
        self.stamps_ns = np.array([p[0] for p in predictions], dtype=np.int64)
        width = len(self.classes)
        rows = [np.full(width, np.nan) if p[1] is None or len(p[1]) != width
                else np.asarray(p[1], dtype=float) for p in predictions]
        self.proba = np.array(rows).reshape(len(rows), width)
        self.labels = [p[2] for p in predictions]
        self.threshold = float(threshold)

    def report(self, labels: Sequence[str | None] | None = None) -> dict:
        """``report.online_report`` of these predictions (or of ``labels`` in their place)."""
        chosen = self.labels if labels is None else labels
        return online_report(self.classes, self.segments,
                             list(zip(self.stamps_ns.tolist(), chosen)))
