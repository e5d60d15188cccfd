"""Checks of the positions the library takes from its user: an (n, 3) array of finite
positions in metres. Every error says which sample and what is wrong, before any numbers are
computed from it (a NaN made ``default``'s probabilities NaN for the rest of a stream, and
fastdtw crash the interpreter in ``paper``). Pure core: numpy only."""

from __future__ import annotations

import math

import numpy as np

from promp_predictor.constants import MAX_REACH_M
from promp_predictor.core.promp import N_DOF

MAX_COORDINATE_M = 1e100
"""No frame's coordinate is larger (ECEF's are 6.4e6 m), and the squares of differences of
smaller ones stay finite (those of 1e200 overflowed in the path record)."""


def checked_points(points: object, what: str = "samples") -> np.ndarray:
    """``points`` as a float (k, 3) array (one position (3,) is k = 1): finite coordinates
    of at most ``MAX_COORDINATE_M``, k may be 0. ValueError naming ``what`` and the first bad
    sample otherwise."""
    array = np.asarray(points, dtype=float)
    if array.shape == (N_DOF,):
        array = array.reshape(1, N_DOF)
    if array.ndim != 2 or array.shape[1] != N_DOF:
        raise ValueError(f"{what}: expected positions (k, {N_DOF}) or one position "
                         f"({N_DOF},), got shape {array.shape}")
    if array.size == N_DOF and all(abs(v) <= MAX_COORDINATE_M for v in array.flat):
        return array  # the online case, one pose a call: no numpy reductions (NaN fails <=)
    if not array.size or np.abs(array).max() <= MAX_COORDINATE_M:  # NaN fails <=
        return array
    usable = (np.abs(array) <= MAX_COORDINATE_M).all(axis=1)
    if not usable.all():
        i = int(np.argmin(usable))
        kind = "not finite" if not np.isfinite(array[i]).all() else "no position in metres"
        raise ValueError(f"{what}: sample {i} is {kind}: {array[i].tolist()}")
    return array


def checked_trajectory(x: object, what: str = "trajectory", min_len: int = 1) -> np.ndarray:
    """``x`` as a float (n, 3) array of ``min_len`` or more finite positions, none further than
    ``MAX_REACH_M`` from the first. ValueError naming ``what`` otherwise."""
    array = np.asarray(x, dtype=float)
    if array.ndim != 2 or array.shape[1] != N_DOF or len(array) < min_len:
        hint = (" (one trajectory where a sequence of them is expected?)"
                if array.ndim == 1 else "")
        raise ValueError(f"{what}: expected an (n >= {min_len}, {N_DOF}) array of positions, "
                         f"got shape {array.shape}{hint}")
    array = checked_points(array, what)
    if np.abs(array - array[0]).max() <= MAX_REACH_M / math.sqrt(N_DOF):
        return array  # every coordinate this close: every sample within the reach
    squared = ((array - array[0]) ** 2).sum(axis=1)  # no overflow: coordinates <= 1e100
    if squared.max() > MAX_REACH_M**2:
        i = int(np.argmax(squared))
        raise ValueError(f"{what}: sample {i} lies {math.sqrt(squared[i]):.4g} m from the "
                         f"first, more than any reach ({MAX_REACH_M:g} m): positions must be "
                         "in metres")
    return array
