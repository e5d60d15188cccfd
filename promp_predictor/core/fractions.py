"""How much of a movement is observed: the fractions of the paper's tables and of the pooled
calibration scores, and the samples kept at a fraction."""

from __future__ import annotations

import math

PAPER_FRACTIONS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)
"""The observed fractions of the paper's Tables 2-4."""

CALIBRATION_FRACTIONS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
"""The fractions the calibration is learned at and the ECE and Brier score are pooled over."""


def cut_length(n: int, fraction: float) -> int:
    """Samples kept when observing ``fraction`` of an n-sample movement (at least 2)."""
    return max(2, min(n, math.ceil(fraction * n - 1e-9)))
