"""The paper's rolling window (§3.2.4), computed for all offsets at once.

For a rescaled movement ``r`` of length ``L`` and a window at offset ``o`` of a class's template,
DOF ``k`` scores the squared Mahalanobis distance under ``N(m[o:o+L], σ²I + U_o U_oᵀ)``, with
``U_o = U[o:o+L]`` the window's rows of ``Φ chol(Σ_w)``. By Woodbury,

    d² = (‖e‖² - (U_oᵀe)ᵀ (σ²I + U_oᵀU_o)⁻¹ (U_oᵀe)) / σ²,   e = r - m[o:o+L].

The Gram matrix ``U_oᵀU_o`` is the template's alone: a difference of prefix sums computed once per
model (``WindowTables.build``). A prediction then costs, per DOF and offset, one pass over the
window for ``e`` and ``U_oᵀe`` and one B×B Cholesky solve, in one compiled loop
(``window_distances``): O(offsets · L · B + offsets · B³) instead of the O(offsets · L · B²) of
building every window's Gram matrix anew.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """Prefix sums along the first axis with a leading zero: ``out[j] = a[:j].sum(0)``."""
    out = np.zeros((len(a) + 1, *a.shape[1:]))
    np.cumsum(a, axis=0, out=out[1:])
    return out


@dataclass(frozen=True)
class WindowTables:
    """One class's template and the prefix sums of its window Gram matrices, per DOF."""

    template: np.ndarray  # (n, D) mean trajectory
    factors: np.ndarray  # (D, n, B) rows of Φ chol(Σ_w) per DOF
    noise: np.ndarray  # (D,) σ² per DOF
    gram_sums: np.ndarray  # (D, n+1, B, B) prefix sums of u_t u_tᵀ

    @classmethod
    def build(cls, template: np.ndarray, factors: np.ndarray, noise: np.ndarray) -> WindowTables:
        factors = np.ascontiguousarray(factors, float)
        return cls(
            template=np.ascontiguousarray(template, float),
            factors=factors,
            noise=np.ascontiguousarray(noise, float),
            gram_sums=np.stack([prefix_sums(u[:, :, None] * u[:, None, :]) for u in factors]),
        )

    def __len__(self) -> int:
        return len(self.template)


@njit(cache=True, nogil=True, inline="always")
def _solve_quadratic(a: np.ndarray, rhs: np.ndarray, y: np.ndarray) -> float:
    """``rhsᵀ a⁻¹ rhs`` for a symmetric positive definite ``a`` whose lower triangle is filled;
    Cholesky (Banachiewicz) in place, then ``‖L⁻¹ rhs‖²``."""
    b = len(rhs)
    for j in range(b):
        s = a[j, j]
        for k in range(j):
            s -= a[j, k] * a[j, k]
        d = np.sqrt(s)
        a[j, j] = d
        for i in range(j + 1, b):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    quad = 0.0
    for i in range(b):
        s = rhs[i]
        for k in range(i):
            s -= a[i, k] * y[k]
        y[i] = s / a[i, i]
        quad += y[i] * y[i]
    return quad


@njit(cache=True, nogil=True)
def _window_distances(template: np.ndarray, factors: np.ndarray, gram_sums: np.ndarray,
                      noise: np.ndarray, r: np.ndarray) -> np.ndarray:
    n_dof, n, b = factors.shape
    length = len(r)
    n_offsets = n - length + 1
    out = np.empty((n_dof, n_offsets))
    a = np.empty((b, b))
    rhs = np.empty(b)
    y = np.empty(b)
    for k in range(n_dof):
        u = factors[k]
        for o in range(n_offsets):
            sq = 0.0
            rhs[:] = 0.0
            for t in range(length):
                e = r[t, k] - template[o + t, k]
                sq += e * e
                for i in range(b):
                    rhs[i] += u[o + t, i] * e
            for i in range(b):
                for j in range(i + 1):
                    a[i, j] = gram_sums[k, o + length, i, j] - gram_sums[k, o, i, j]
                a[i, i] += noise[k]
            out[k, o] = (sq - _solve_quadratic(a, rhs, y)) / noise[k]
    return out


def window_distances(tables: WindowTables, rescaled: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance ``d²`` of every DOF at every offset: (D, O).

    ``rescaled`` (L', D) is cut to the template's length; offsets run over ``0..n-L``.
    """
    r = np.ascontiguousarray(rescaled[: len(tables)], float)
    return _window_distances(tables.template, tables.factors, tables.gram_sums, tables.noise, r)


def best_window(tables: WindowTables, rescaled: np.ndarray) -> tuple[float, int]:
    """Best mean-over-DOF probability of eq. 10 over all offsets, and that offset.

    Per DOF ``exp(-½ max(0, d²/L - 1))``; the highest mean wins, ties go to the closest fit
    (lowest mean ``d²/L``), then to the first offset.
    """
    length = min(len(rescaled), len(tables))
    d2 = window_distances(tables, rescaled)
    n_dof = len(d2)
    fits = np.zeros(d2.shape[1])  # summed DOF by DOF, in the reference's order
    scores = np.zeros(d2.shape[1])
    for d2k in d2:
        fits += d2k / length / n_dof
        scores += np.exp(-0.5 * np.maximum(d2k / length - 1.0, 0.0)) / n_dof
    best = int(np.lexsort((fits, -scores))[0])
    return float(scores[best]), best


@njit(cache=True, nogil=True)
def jump_indices(path: np.ndarray) -> np.ndarray:
    """The observed indices ``dtw.jump_rescale`` keeps from a (P, 2) warp path of (j, i) pairs:
    the first pair, then each pair whose two indices both differ from the last one kept."""
    out = np.empty(len(path), dtype=np.int64)
    j0, i0 = path[0, 0], path[0, 1]
    out[0] = i0
    count = 1
    for p in range(1, len(path)):
        j, i = path[p, 0], path[p, 1]
        if j != j0 and i != i0:
            out[count] = i
            count += 1
            j0, i0 = j, i
    return out[:count]
