"""Reference methods from general time-series libraries, for comparison in ``evaluate`` only.

``aeon_knn_dtw``: aeon's ``KNeighborsTimeSeriesClassifier`` (1-NN, DTW), the kind of classifier a
user might pick instead of ours. Unlike ``default`` it is told the observed fraction: for every
fraction it is trained on the training movements cut to that fraction, made start-relative and
resampled to ``N_POINTS`` points, and classifies the test movements cut the same way.
``aeon_knn_dtw_cuts`` is the same classifier told nothing, as ``default``: it is trained once on
every training movement cut at each of ``CUTS`` (10% to 100% of it), so that a partial movement
goes to the class of the nearest cut of any length. Both need the training movements themselves
(not a model file), so they run in ``evaluate --lopo`` or with ``evaluate --train``. aeon is a
benchmark-only dependency (``requirements-bench.txt``), imported only here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from promp_predictor.core.fractions import cut_length

REFERENCE_METHODS = ("aeon_knn_dtw", "aeon_knn_dtw_cuts")
N_POINTS = 30
CUTS = tuple(np.round(np.linspace(0.1, 1.0, 37), 3))  # aeon_knn_dtw_cuts: 10%, 12.5% ... 100%


class ReferenceUnavailable(ValueError):
    """A reference method whose library is not installed."""


def _classifier():
    try:
        from aeon.classification.distance_based import KNeighborsTimeSeriesClassifier
    except ImportError as exc:
        raise ReferenceUnavailable(
            f"method aeon_knn_dtw needs aeon, a benchmark-only dependency ({exc}) whose pins "
            "conflict with this venv's: make a venv of its own, as requirements-bench.txt "
            "says, and run .venv-bench/bin/promp-predictor") from None
    return KNeighborsTimeSeriesClassifier(n_neighbors=1, distance="dtw")


def series(x: np.ndarray, n: int, points: int = N_POINTS) -> np.ndarray:
    """The first ``n`` samples of ``x`` (m, 3), start-relative, resampled: (3, points)."""
    from promp_predictor.core.dataset import interpolate

    part = np.asarray(x[:n], dtype=float) - x[0]
    return interpolate(np.linspace(0.0, len(part) - 1, points), np.arange(len(part)), part).T


def knn_dtw_answers(train: Sequence[np.ndarray], train_labels: Sequence[str],
                    test: Sequence[np.ndarray], fractions: Sequence[float],
                    classes: Sequence[str], told_fraction: bool = True,
                    ) -> list[list[tuple[str, np.ndarray]]]:
    """(label, probabilities in the order of ``classes``) [test movement][fraction] of
    ``aeon_knn_dtw`` (``told_fraction``) or ``aeon_knn_dtw_cuts``."""
    out: list[list] = [[] for _ in test]
    if not told_fraction:
        clf = _classifier()
        clf.fit(np.stack([series(x, cut_length(len(x), c)) for x in train for c in CUTS]),
                np.repeat(np.asarray(train_labels), len(CUTS)))
    for f in fractions:
        if told_fraction:
            clf = _classifier()
            clf.fit(np.stack([series(x, cut_length(len(x), f)) for x in train]),
                    np.asarray(train_labels))
        proba = clf.predict_proba(np.stack([series(x, cut_length(len(x), f)) for x in test]))
        order = [list(clf.classes_).index(c) if c in clf.classes_ else -1 for c in classes]
        for i, row in enumerate(proba):
            aligned = np.array([row[j] if j >= 0 else 0.0 for j in order])
            out[i].append((str(classes[int(np.argmax(aligned))]), aligned))
    return out
