"""Dynamic Time Warping: fastdtw alignment with the paper's "jump" rescaling (§3.2.2).

The exact dynamic programme it is tested against lives in ``test/dtw_reference.py``.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import fastdtw as _fastdtw_package
import numpy as np

try:  # what ``from fastdtw import fastdtw`` gives, without its name clash (see fastdtw_backends)
    from fastdtw._fastdtw import fastdtw
except ImportError:
    from fastdtw.fastdtw import fastdtw


def fastdtw_backend() -> str:
    """``"compiled"`` when fastdtw runs its C++ extension, ``"pure"`` for its Python fallback.

    fastdtw 0.3.4 is an sdist; built without Cython and numpy at hand it silently installs
    only the pure-Python version, about 50x slower.
    """
    return "pure" if fastdtw.__module__ == "fastdtw.fastdtw" else "compiled"


def fastdtw_backends() -> dict[str, Callable]:
    """fastdtw's functions by backend: ``"pure"`` always, ``"compiled"`` if its extension is built.

    Importing the submodule ``fastdtw.fastdtw`` rebinds the package's ``fastdtw`` attribute to
    that module; it is put back, so that ``from fastdtw import fastdtw`` still gives a function.
    """
    exported = _fastdtw_package.fastdtw
    backends = {"pure": importlib.import_module("fastdtw.fastdtw").fastdtw}
    _fastdtw_package.fastdtw = exported
    try:
        backends["compiled"] = importlib.import_module("fastdtw._fastdtw").fastdtw
    except ImportError:
        pass
    return backends


def fastdtw_path(
    template: np.ndarray, observed: np.ndarray, radius: int = 1
) -> tuple[float, np.ndarray]:
    """fastdtw with Euclidean local distance (its default would be L1).

    Returns the distance and the warp path as an (P, 2) int array of (template index j,
    observed index i) pairs.
    """
    distance, path = fastdtw(np.asarray(template, float), np.asarray(observed, float),
                             radius=radius, dist=2)
    return float(distance), np.array(path, dtype=np.int64).reshape(-1, 2)


def fastdtw_align(
    template: np.ndarray, observed: np.ndarray, radius: int = 1
) -> tuple[float, list[tuple[int, int]]]:
    """``fastdtw_path`` with the warp path as a list of (template index j, observed index i)."""
    distance, path = fastdtw_path(template, observed, radius)
    return distance, [(int(j), int(i)) for j, i in path]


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
