"""Exact DTW, the reference that the fastdtw wrapper (promp_predictor.core.dtw) is tested
against."""

from __future__ import annotations

import numpy as np


def dtw_distance(observed: np.ndarray, template: np.ndarray) -> float:
    """Exact DTW distance: the least sum of Euclidean costs along a warp path with steps
    (1, 0), (0, 1) and (1, 1) from (0, 0) to both ends, by the row recurrence
    ``D[i, j] = cost[i, j] + min(D[i-1, j], D[i-1, j-1], D[i, j-1])``."""
    a, b = np.asarray(observed, float), np.asarray(template, float)
    cost = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=-1))
    row = np.cumsum(cost[0])
    for i in range(1, len(cost)):
        diag = np.minimum(row, np.concatenate(([np.inf], row[:-1])))
        acc = np.inf
        for j in range(len(row)):
            acc = cost[i, j] + min(diag[j], acc)
            row[j] = acc
    return float(row[-1])
