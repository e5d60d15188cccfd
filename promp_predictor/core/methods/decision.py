"""``default``'s work per pose after the filters' update, compiled, each part in one call: the
readout of a stream (``readout_arrays``: the filters' log joint, the phases, the distances to the
end points), the class posterior of ``posterior.py`` from it (``decide``: shape evidence, goal,
path and near terms, calibration temperature, softmax; the most probable class, frame and
duration) and the predicted path (``predicted_path``). ``warm_up`` loads them when a method is
prepared, not at a stream's first pose.
They hold the GIL, as every compiled call of a pose does (``gain_table._advance`` says why).

``posterior.py`` keeps the numpy form, which ``calibration.py`` runs over many readouts at once.
These loops do the same operations in numpy's order (its pairwise sums, the axes it merges to
sum, its fast paths of a power with a scalar exponent; inf and NaN, not an exception, for a
division by 0), without fastmath, so that they give numpy's numbers to the bit. The two
products, the posterior mean phase's (of the phase-gated goal term) and the predicted path's, go
to BLAS as numpy's do: numba calls scipy's BLAS, numpy its own, which give the same numbers when
both are the same library (OpenBLAS in the wheels) and may differ in the last bits otherwise; so
may ``exp``, ``log`` and ``pow`` where numpy has SIMD forms of its own (AVX-512) and these call
the C library's.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from promp_predictor.core.methods.posterior import (
    ARRIVAL_POWER,
    PATH_FADE_IN_M,
    GoalTerm,
    NearTerm,
    PathTerm,
    Readout,
)
from promp_predictor.core.paths import no_distances
from promp_predictor.core.promp import N_DOF

# The terms as one array (``posterior_terms``), by index.
(GOAL_WEIGHT, GOAL_POWER, GOAL_SCALE, GOAL_REST, PATH_WEIGHT, PATH_POWER, NEAR_WEIGHT, NEAR_POWER,
 NEAR_SCALE, TEMPERATURE, TEMPERATURE_END) = range(11)
PW_BLOCKSIZE = 128  # numpy's pairwise summation: blocks of up to this many, 8 accumulators


def posterior_terms(goal: GoalTerm, path: PathTerm, near: NearTerm, temperature: float,
                    temperature_end: float) -> np.ndarray:
    """The goal, path and near terms and the temperatures at the start and at an end point as
    the compiled posterior reads them (11,)."""
    terms = np.zeros(11)
    terms[[GOAL_WEIGHT, GOAL_POWER, GOAL_SCALE]] = goal.weight, goal.power, goal.scale_m
    terms[GOAL_REST] = 1.0 if goal.gate == "rest" else 0.0
    terms[[PATH_WEIGHT, PATH_POWER]] = path.weight, path.power
    terms[[NEAR_WEIGHT, NEAR_POWER, NEAR_SCALE]] = near.weight, near.power, near.scale_m
    terms[[TEMPERATURE, TEMPERATURE_END]] = temperature, temperature_end
    return terms


def readout_arrays(loglik: np.ndarray, start_loglik: np.ndarray, log_prior: np.ndarray,
                   temperature: float, log_frames: float, rate_durations: np.ndarray,
                   index: int, end_points: np.ndarray, newest: np.ndarray, origin: np.ndarray,
                   rest_point: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """A readout's joint, phases, distances, travelled and rest distances
    (``posterior.Readout``): ``log_prior + (loglik - start_loglik) / temperature - log_frames``
    (F, C, K) from the filters' (F·C, K), the phases of sample ``index`` (``index /
    rate_durations``, at most 1), the distances of ``newest`` and of ``rest_point`` to the
    end points (C, 3) and of ``newest`` to ``origin``."""
    return _readout(loglik, start_loglik, log_prior, temperature, log_frames, rate_durations,
                    index, end_points, newest, origin, rest_point)


def decide(readout: Readout, terms: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """``posterior.class_log_posterior`` (C,) and ``posterior.calibrated_proba`` (C,) of one
    readout at ``terms`` (``posterior_terms``), the most probable class ``c`` (the first of equal
    ones, as ``np.argmax``) and its most probable frame ``f`` and duration ``k``."""
    n_classes = len(readout.distances)
    log_post, proba = np.empty(n_classes), np.empty(n_classes)
    c, f, k = _decide(*readout, terms, log_post, proba)
    return log_post, proba, c, f, k


def predicted_path(weights: np.ndarray, phase: float, origin: np.ndarray,
                   n_points: int) -> np.ndarray:
    """``origin + basis(linspace(phase, 1, n_points)) @ weights.reshape(3, B).T`` (n_points, 3):
    the rest of the movement under one filter's weight mean (D,); its last row is the goal."""
    out = np.empty((n_points, N_DOF))
    _predicted_path(weights, phase, origin, out)
    return out


def warm_up() -> None:
    """Each loop run once on small arrays of the types a stream passes them, so that numba loads
    (or compiles) it now rather than at a stream's first pose."""
    ones, point = np.ones((2, 3)), np.zeros(3)
    joint, phases, distances, travelled, rest = readout_arrays(
        ones[:, :2].copy(), np.zeros((2, 2)), np.ones((2, 2)), 1.0, 0.0, np.ones(2), 1, ones,
        point, point, point)
    readout = Readout(joint, phases, distances, travelled, no_distances(2), 0.0, rest)
    decide(readout, posterior_terms(GoalTerm(), PathTerm(), NearTerm(), 1.0, 1.0))
    predicted_path(ones.reshape(-1), 0.5, point, 2)


@njit(cache=True, error_model="numpy")
def _readout(loglik, start_loglik, log_prior, temperature, log_frames, rate_durations, index,
             end_points, newest, origin, rest_point):  # pragma: no cover - compiled
    """``readout_arrays``'s loop."""
    n_filters, n_durations = loglik.shape
    n_classes = log_prior.shape[0]
    joint = np.empty((n_filters // n_classes, n_classes, n_durations))
    for i in range(n_filters):
        f, c = divmod(i, n_classes)
        for k in range(n_durations):
            joint[f, c, k] = (log_prior[c, k] + (loglik[i, k] - start_loglik[i, k]) / temperature
                              - log_frames)
    phases = np.empty(n_durations)
    for k in range(n_durations):
        z = index / rate_durations[k]
        phases[k] = z if not z > 1.0 else 1.0  # np.minimum(z, 1): NaN if it is
    travelled = math.sqrt(_squared_distance(newest, origin))
    return (joint, phases, _end_distances(end_points, newest), travelled,
            _end_distances(end_points, rest_point))


@njit(cache=True, error_model="numpy")
def _squared_distance(a, b):  # pragma: no cover - compiled
    """``((a - b) ** 2).sum()`` of two points (3,), in numpy's order."""
    total = -0.0
    for d in range(N_DOF):
        total += (a[d] - b[d]) * (a[d] - b[d])
    return total


@njit(cache=True, error_model="numpy")
def _end_distances(end_points, point):  # pragma: no cover - compiled
    """The distance of ``point`` to each end point (C,)."""
    out = np.empty(end_points.shape[0])
    for c in range(end_points.shape[0]):
        out[c] = math.sqrt(_squared_distance(end_points[c], point))
    return out


@njit(cache=True, error_model="numpy")
def _pairwise_sum(a):  # pragma: no cover - compiled
    """numpy's sum of a 1-D array (its pairwise summation, in its order)."""
    n = a.shape[0]
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    if n <= PW_BLOCKSIZE:
        r = np.empty(8)
        for j in range(8):
            r[j] = a[j]
        i = 8
        while i < n - n % 8:
            for j in range(8):
                r[j] += a[i + j]
            i += 8
        res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
        while i < n:
            res += a[i]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(a[:n2]) + _pairwise_sum(a[n2:])


@njit(cache=True, error_model="numpy")
def _power(x, p):  # pragma: no cover - compiled
    """``x ** p`` as numpy takes a scalar exponent: its fast paths, else ``pow``."""
    if p == 2.0:
        return x * x
    if p == 1.0:
        return x
    if p == 0.5:
        return math.sqrt(x)
    if p == 0.0:
        return 1.0
    if p == -1.0:
        return 1.0 / x
    return x**p


@njit(cache=True, error_model="numpy")
def _max(a):  # pragma: no cover - compiled
    """``a.max()`` of a 1-D array (NaN if any is)."""
    top = a[0]
    for i in range(1, a.shape[0]):
        if a[i] > top or a[i] != a[i]:
            top = a[i]
    return top


@njit(cache=True, error_model="numpy")
def _min(a):  # pragma: no cover - compiled
    """``a.min()`` of a 1-D array (NaN if any is)."""
    low = a[0]
    for i in range(1, a.shape[0]):
        if a[i] < low or a[i] != a[i]:
            low = a[i]
    return low


@njit(cache=True, error_model="numpy")
def _argmax(a):  # pragma: no cover - compiled
    """``np.argmax`` of a 1-D array: the first largest (the first NaN, if any)."""
    best, index = a[0], 0
    if best != best:
        return 0
    for i in range(1, a.shape[0]):
        if not a[i] <= best:
            best, index = a[i], i
            if best != best:
                break
    return index


@njit(cache=True, error_model="numpy")
def _shape_evidence(joint, weights, top, log_post):  # pragma: no cover - compiled
    """``posterior.shape_evidence``'s log p(c, x) into ``log_post``; ``weights`` (F, C, K) and
    ``top`` (C,) get its ``exp(joint - top)`` and per-class maxima."""
    n_frames, n_classes, n_durations = joint.shape
    for c in range(n_classes):
        top[c] = _max(joint[0, c])
        for f in range(1, n_frames):
            m = _max(joint[f, c])
            if m > top[c] or m != m:
                top[c] = m
        for f in range(n_frames):
            for k in range(n_durations):
                weights[f, c, k] = math.exp(joint[f, c, k] - top[c])
        if n_classes == 1:  # numpy merges the frames and durations into one axis to sum
            total = _pairwise_sum(weights.ravel())
        else:
            total = -0.0
            for f in range(n_frames):
                total += _pairwise_sum(weights[f, c])
        log_post[c] = math.log(total) + top[c]


@njit(cache=True, error_model="numpy")
def _mean_phase(weights, top, phases):  # pragma: no cover - compiled
    """``posterior.shape_evidence``'s posterior mean phase from its ``weights`` and ``top``."""
    n_frames, n_classes, n_durations = weights.shape
    scale = np.empty(n_classes)
    highest = _max(top)
    for c in range(n_classes):
        scale[c] = math.exp(top[c] - highest)
    products = np.empty_like(weights)
    for f in range(n_frames):
        for c in range(n_classes):
            for k in range(n_durations):
                products[f, c, k] = weights[f, c, k] * scale[c]
    mass = np.full(n_durations, -0.0)
    if n_durations == 1:  # numpy merges the frames and classes into one axis to sum
        mass[0] = _pairwise_sum(products.ravel())
    else:
        for f in range(n_frames):
            for c in range(n_classes):
                for k in range(n_durations):
                    mass[k] += products[f, c, k]
    return np.dot(mass, phases) / _pairwise_sum(mass)


@njit(cache=True, error_model="numpy")
def _progress(travelled, distances):  # pragma: no cover - compiled
    """``posterior.spatial_progress``."""
    return travelled / (travelled + _min(distances) + 1e-12)


@njit(cache=True, error_model="numpy")
def _goal_term(log_post, phase, distances, travelled, arrival, rest_distances, fade_in,
               terms):  # pragma: no cover - compiled
    """``posterior.combine``'s goal term, subtracted from ``log_post``."""
    goal_d = distances
    if terms[GOAL_REST] > 0.0:
        goal_d = np.empty_like(distances)
        for c in range(distances.shape[0]):  # np.minimum: NaN if either is
            a, b = distances[c], rest_distances[c]
            goal_d[c] = a if a <= b or a != a else b
        rest = fade_in * arrival
        reach = (_power(_progress(travelled, goal_d), terms[GOAL_POWER])
                 * _power(rest, ARRIVAL_POWER))
    else:
        reach = _power(phase, terms[GOAL_POWER])
    factor = terms[GOAL_WEIGHT] * reach * 0.5
    for c in range(log_post.shape[0]):
        q = goal_d[c] / terms[GOAL_SCALE]
        log_post[c] = log_post[c] - factor * (q * q)


@njit(cache=True, error_model="numpy")
def _add_terms(log_post, phase, distances, travelled, path_distances, arrival, rest_distances,
               terms):  # pragma: no cover - compiled
    """``posterior.combine``'s goal, path and near terms, subtracted from ``log_post``."""
    progress = _progress(travelled, distances)
    fade = travelled / PATH_FADE_IN_M
    fade = fade if not fade > 1.0 else 1.0  # np.minimum(1, fade): NaN if it is
    fade_in = fade * fade
    if terms[GOAL_WEIGHT] > 0.0:
        _goal_term(log_post, phase, distances, travelled, arrival, rest_distances, fade_in,
                   terms)
    if terms[PATH_WEIGHT] > 0.0:
        factor = terms[PATH_WEIGHT] * _power(1.0 - progress, terms[PATH_POWER]) * fade_in
        for c in range(log_post.shape[0]):
            log_post[c] = log_post[c] - factor * path_distances[c]
    if terms[NEAR_WEIGHT] > 0.0:
        factor = terms[NEAR_WEIGHT] * _power(progress, terms[NEAR_POWER]) * 0.5
        for c in range(log_post.shape[0]):
            q = distances[c] / terms[NEAR_SCALE]
            log_post[c] = log_post[c] - factor * (q * q)


@njit(cache=True, error_model="numpy")
def _calibrated(log_post, distances, travelled, terms, proba):  # pragma: no cover - compiled
    """``posterior.calibrated_proba`` at the temperature where the hand is
    (``DefaultMethod.temperature_at``), into ``proba``."""
    start, end = terms[TEMPERATURE], terms[TEMPERATURE_END]
    temperature = start
    if end != start:
        temperature = start * (end / start) ** _progress(travelled, distances)
    z = log_post / temperature
    top = _max(z)
    for c in range(proba.shape[0]):
        proba[c] = math.exp(z[c] - top)
    total = _pairwise_sum(proba)
    for c in range(proba.shape[0]):
        proba[c] = proba[c] / total


@njit(cache=True, error_model="numpy")
def _best_frame_duration(joint, c):  # pragma: no cover - compiled
    """``divmod(np.argmax(joint[:, c]), K)``: the first largest of class ``c``."""
    best_f, best_k = 0, _argmax(joint[0, c])
    best = joint[0, c, best_k]
    for f in range(1, joint.shape[0]):
        if best != best:
            break
        k = _argmax(joint[f, c])
        if not joint[f, c, k] <= best:
            best_f, best_k, best = f, k, joint[f, c, k]
    return best_f, best_k


@njit(cache=True, error_model="numpy")
def _decide(joint, phases, distances, travelled, path_distances, arrival, rest_distances, terms,
            log_post, proba):  # pragma: no cover - compiled
    """``decide``'s loop: ``log_post`` and ``proba`` filled, (c, f, k) returned."""
    weights = np.empty(joint.shape)
    top = np.empty(joint.shape[1])
    _shape_evidence(joint, weights, top, log_post)
    phase = math.nan
    if terms[GOAL_WEIGHT] > 0.0 and terms[GOAL_REST] == 0.0:
        phase = _mean_phase(weights, top, phases)
    _add_terms(log_post, phase, distances, travelled, path_distances, arrival, rest_distances,
               terms)
    _calibrated(log_post, distances, travelled, terms, proba)
    c = _argmax(proba)
    f, k = _best_frame_duration(joint, c)
    return c, f, k


@njit(cache=True, error_model="numpy")
def _predicted_path(weights, phase, origin, out):  # pragma: no cover - compiled
    """``predicted_path`` into ``out`` (m, 3): numpy's ``linspace`` and ``promp.basis``, then
    the matrix product by BLAS."""
    n_points = out.shape[0]
    n_basis = weights.shape[0] // N_DOF
    div = n_points - 1
    delta = 1.0 - phase
    step = delta / div
    width = 1.0 / (n_basis - 1)
    phi = np.empty((n_points, n_basis))
    previous = math.nan
    for i in range(n_points):
        z = (i / div) * delta + phase if step == 0.0 else i * step + phase
        if i == div:
            z = 1.0
        if z == previous:  # a phase repeated (at 1 already): the same row
            for j in range(n_basis):  # element by element, as paths._prefix_class_distances
                phi[i, j] = phi[i - 1, j]
            continue
        previous = z
        for j in range(n_basis):
            q = (z - (1.0 if j == n_basis - 1 else j * width)) / width
            phi[i, j] = math.exp(-0.5 * (q * q))
        total = _pairwise_sum(phi[i])
        for j in range(n_basis):
            phi[i, j] = phi[i, j] / total
    np.dot(phi, weights.reshape(N_DOF, n_basis).T, out)
    for i in range(n_points):
        for d in range(N_DOF):
            out[i, d] = origin[d] + out[i, d]
