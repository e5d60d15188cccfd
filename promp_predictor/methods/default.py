"""Our method: a joint posterior over class and speed, updated sample by sample.

For every class ``c`` and every candidate movement duration ``T_k`` (a log-spaced grid), sample
``i`` of the movement lies at phase ``z = min(i / (rate T_k), 1)``. The start-relative position
``y_i = x_i - x_0`` is then a linear-Gaussian observation of the class's ProMP weights,
``y_i = (I ⊗ φ(z)ᵀ) w + ε``. A Kalman filter per (class, duration) in weight space gives the
exact marginal likelihood ``p(y_0..y_n | c, T_k)`` under the full-covariance ProMP, with no T×T
matrix (Maeda et al. 2017, phase estimation by candidate time scalings). The covariance half of
those filters does not depend on the data, so it is computed once per model (``gain_table.py``)
and a stream carries only the means: O(basis) per filter and sample. A model too large for
``max_table_mb`` falls back to full filters (``kalman.py``), O(basis²) per filter and sample.

The class posterior is ``p(c | y) ∝ Σ_k p(T_k | c) p(y | c, T_k)^(1/τ)``: a log-normal duration
prior per class from the demonstrations (widened by ``duration_spread``), and a temperature ``τ``
that accounts for the correlation of real residuals, which the i.i.d. noise model ignores.
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp

from ..promp import N_DOF, basis
from .base import Method, Prediction, Stream
from .gain_table import GainTable, TabledBank
from .kalman import FilterBank


class DefaultMethod(Method):
    """Joint class-and-speed posterior with incremental Kalman filters in ProMP weight space."""

    name = "default"

    def __init__(
        self,
        threshold: float = 0.0,
        n_durations: int = 24,
        duration_range: tuple[float, float] = (0.5, 2.0),
        duration_spread: float = 20.0,
        noise_floor: float = 0.002,
        temperature: float = 10.0,
        path_points: int = 20,
        relative: bool = True,
        max_table_mb: float = 512.0,
    ) -> None:
        super().__init__(threshold)
        self.n_durations = n_durations
        self.duration_range = duration_range
        self.duration_spread = duration_spread
        self.noise_floor = noise_floor
        self.temperature = temperature
        self.path_points = path_points
        self.relative = relative
        self.max_table_mb = max_table_mb

    def _prepare(self) -> None:
        model = self.model_
        all_durations = np.concatenate(model.durations)
        lo = all_durations.min() * self.duration_range[0]
        hi = all_durations.max() * self.duration_range[1]
        self.durations_ = np.geomspace(lo, hi, self.n_durations)  # (K,)
        log_t = np.log(self.durations_)
        priors = []
        for d in model.durations:
            mean, std = np.log(d).mean(), max(np.log(d).std(), 0.1) * self.duration_spread
            lp = -0.5 * ((log_t - mean) / std) ** 2
            priors.append(lp - logsumexp(lp))
        self.log_prior_ = np.array(priors)  # (C, K)
        promps = model.relative if self.relative else model.absolute
        self._mu0 = np.array([p.mu_w for p in promps])  # (C, D*B)
        self._cov0 = np.array([p.cov_w for p in promps])  # (C, D*B, D*B)
        self._noise = np.array([p.noise_var for p in promps]) + self.noise_floor**2
        # The covariance half of every update depends on the sample index only: precompute it
        # once (gain_table.py) unless that table would be larger than max_table_mb.
        n = int(np.ceil(model.rate_hz * self.durations_.max())) + 2
        phases = self.phases(np.arange(n)[:, None])
        size = GainTable.nbytes_for(len(promps), self._mu0.shape[1], phases)
        self.gain_table_ = None
        if size <= self.max_table_mb * 2**20:
            self.gain_table_ = GainTable(self._cov0, self._noise, phases,
                                         lambda z: basis(z, model.n_basis))

    def new_stream(self) -> DefaultStream:
        return DefaultStream(self)

    def _predict_one(self, x: np.ndarray) -> Prediction:
        stream = self.new_stream()
        stream.extend(x)
        return stream.predict()

    def predict_prefixes(self, x: np.ndarray, lengths) -> list[Prediction]:
        """One pass over ``x``, read out after each prefix length (same result as predict_one)."""
        stream, out = self.new_stream(), []
        for n in sorted(lengths):
            stream.extend(x[len(stream):n])
            out.append(stream.predict())
        order = np.argsort(np.argsort(lengths))
        return [out[i] for i in order]

    def phases(self, i: int | np.ndarray) -> np.ndarray:
        """Phase of sample ``i`` under every candidate duration: (K,) (or broadcast with i)."""
        return np.minimum(i / (self.model_.rate_hz * self.durations_), 1.0)


def _logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """log Σ_k exp(a[:, k]), stable; lighter than scipy's for these small arrays."""
    top = a.max(axis=1)
    return top + np.log(np.exp(a - top[:, None]).sum(axis=1))


class DefaultStream(Stream):
    """Incremental state of one movement: O(C K basis) per sample with the gain table (else
    O(C K basis²)), constant in the movement's length."""

    def __init__(self, method: DefaultMethod) -> None:
        self.method = method
        self.n = 0
        self.origin = np.zeros(N_DOF)
        table = method.gain_table_
        self.bank: TabledBank | FilterBank
        if table is not None:
            self.bank = TabledBank(table, method._mu0)
        else:
            self.bank = FilterBank(method._mu0, method._cov0, method._noise,
                                   len(method.durations_))

    def __len__(self) -> int:
        return self.n

    def extend(self, points: np.ndarray) -> None:
        """Fold in samples (k, 3): one compiled call for all of them."""
        m = self.method
        points = np.asarray(points, dtype=float).reshape(-1, N_DOF)
        if len(points) == 0:
            return
        if self.n == 0 and m.relative:
            self.origin = points[0].copy()
        if isinstance(self.bank, TabledBank):
            self.bank.update_many(points - self.origin)
        else:
            z = m.phases(np.arange(self.n, self.n + len(points))[:, None])  # (k, K)
            phis = basis(z.reshape(-1), m.model_.n_basis).reshape(*z.shape, -1)  # (k, K, B)
            self.bank.update_many(phis, points - self.origin)
        self.n += len(points)

    def log_joint(self) -> np.ndarray:
        """log p(c, T_k, y) up to a constant: (C, K)."""
        m = self.method
        return m.log_prior_ + self.bank.loglik / m.temperature

    def predict(self) -> Prediction:
        m = self.method
        if self.n == 0:
            raise ValueError("no samples in the stream")
        joint = self.log_joint()
        log_post = _logsumexp_rows(joint)
        proba = np.exp(log_post - log_post.max())
        proba /= proba.sum()
        c = int(np.argmax(proba))
        k = int(np.argmax(joint[c]))
        z_now = float(m.phases(self.n - 1)[k])
        z = np.linspace(z_now, 1.0, m.path_points)
        b = m.model_.n_basis
        weights = self.bank.mean[c, k].reshape(N_DOF, b)
        path = self.origin + basis(z, b) @ weights.T
        return Prediction(proba, m._decide(proba, c), path[-1], path)
