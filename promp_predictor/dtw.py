"""Dynamic Time Warping: fastdtw alignment with the paper's "jump" rescaling (§3.2.2).

The exact dynamic programme it is tested against lives in ``test/dtw_reference.py``.
"""

from __future__ import annotations

import numpy as np
from fastdtw import fastdtw


def fastdtw_align(
    template: np.ndarray, observed: np.ndarray, radius: int = 1
) -> tuple[float, list[tuple[int, int]]]:
    """fastdtw with Euclidean local distance (its default would be L1).

    Returns the distance and the warp path of (template index j, observed index i) pairs.
    """
    distance, path = fastdtw(np.asarray(template, float), np.asarray(observed, float),
                             radius=radius, dist=2)
    return float(distance), [(int(j), int(i)) for j, i in path]


def jump_rescale(observed: np.ndarray, path: list[tuple[int, int]]) -> np.ndarray:
    """The observed movement at the template's time scale (paper §3.2.2).

    The warp path is walked pair by pair; ``observed[i]`` is appended each time both the template
    index ``j`` and the observed index ``i`` differ from the pair last appended (a "jump"). The
    path's first pair is appended first. Our reading: "since the last stored value" means the
    last appended pair, so a stretch where only one index moves contributes one sample.
    """
    observed = np.asarray(observed, float)
    j0, i0 = path[0]
    out = [observed[i0]]
    for j, i in path[1:]:
        if j != j0 and i != i0:
            out.append(observed[i])
            j0, i0 = j, i
    return np.array(out)
