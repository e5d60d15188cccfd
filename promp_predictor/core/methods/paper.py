"""The paper's method, reproduced: fastdtw rescaling, a rolling window for the phase, per-DOF MVND
probabilities averaged over the DOFs, and the DTW-distance refinement of Algorithm 3.

Where the paper is ambiguous we read it as follows.

- Template: each class's learned mean trajectory on absolute positions, sampled at
  ``template_len`` points (the median training length), the "learned time scale" of §3.1/§4.1.
- Rescaling (§3.2.2): ``fastdtw(template, observed)`` with Euclidean distance, then the "jump"
  construction of ``dtw.jump_rescale``. The DTW distance is kept for Algorithm 3.
- Rolling window (§3.2.4): the rescaled movement (length L, at most the template's) slides over
  the template; at each offset the per-DOF probability of eq. 10 uses the ProMP's trajectory
  distribution over that window, mean ``Φμ_k`` and covariance ``ΦΣ_kΦᵀ + σ_k²I``. We take the best
  offset (highest mean probability over the DOFs).
- Eq. 10 read per sample and against what the class itself scores:
  ``P = exp(-½ max(0, d²/L - 1))``. ``d²/L`` is the mean squared Mahalanobis distance per sample,
  whose expected value is 1 for a trajectory drawn from the class's own distribution. Read
  literally, ``exp(-½ d²)`` vanishes for any window of more than a few samples, and even
  ``exp(-½ d²/L)`` is about 0.6 for the class's own demonstrations: no threshold of 0.8 could ever
  be met, while the paper labels every complete test movement (its Table 2, 100%).
- The trajectory covariance includes mocap-level noise, ``σ² = fit residual + noise_floor²``
  (5 mm), since the rescaled movement is only as exact as DTW's alignment.
- Threshold: "the MVND had to return a probability of more than 80%" (§4.6), so the threshold
  (default 0.8) applies to the chosen class's own mean-over-DOF probability, not normalised.
- ``predict_proba``: the per-class probabilities normalised to sum to 1 over the classes.
- Algorithm 3: starting from the highest-scoring class, every other class b, in decreasing score,
  replaces the best when ``P_b >= P_best - (dist_best - dist_b) / dist_best``.

All of this is computed as written, only fast: the window scan over every offset is one compiled
loop with per-model prefix sums (``paper_window``), the jump construction a compiled walk of
fastdtw's path, and fastdtw itself should be its C++ extension (a warning says when it is not).
"""

from __future__ import annotations

import warnings

import numpy as np

from promp_predictor.core.dtw import fastdtw_backend, fastdtw_path
from promp_predictor.core.library_warnings import LibraryWarning
from promp_predictor.core.methods.base import Method, Prediction, checked_number
from promp_predictor.core.methods.paper_window import WindowTables, best_window, jump_indices
from promp_predictor.core.promp import N_DOF, basis

PURE_FASTDTW_WARNING = (
    "fastdtw runs in pure Python (its C++ extension was not built), so the paper method is "
    "tens of times slower (`promp-predictor bench` times both); rebuild it with `bash .ci/setup` "
    "or, with cython and numpy installed, "
    "`CYTHON_FORCE_REGEN=1 pip install --no-build-isolation --no-cache-dir --force-reinstall "
    "fastdtw==0.3.4`"
)
_warned_pure_fastdtw = False


class PureFastdtwWarning(LibraryWarning, RuntimeWarning):
    """fastdtw runs without its compiled extension (tens of times slower)."""


def warn_if_pure_fastdtw() -> None:
    """Warn once per process when fastdtw is the pure-Python fallback."""
    global _warned_pure_fastdtw
    if not _warned_pure_fastdtw and fastdtw_backend() == "pure":
        _warned_pure_fastdtw = True
        warnings.warn(PURE_FASTDTW_WARNING, PureFastdtwWarning, stacklevel=3)


class PaperMethod(Method):
    """ProMP + DTW classification as in the paper."""

    name = "paper"

    def __init__(self, threshold: float = 0.8, radius: int = 1,
                 noise_floor: float = 0.005) -> None:
        super().__init__(threshold)
        self.radius = checked_number("radius (fastdtw)", radius, low=1, high=1000,
                                     integer=True)
        self.noise_floor = checked_number("noise_floor", noise_floor, positive=True, high=1.0)

    def _prepare(self) -> None:
        warn_if_pure_fastdtw()
        model = self.model_
        n = model.template_len
        self._z = np.linspace(0.0, 1.0, n)
        phi = basis(self._z, model.n_basis)
        self._templates = [p.mean(self._z) for p in model.absolute]  # (n, 3) each
        # Σ = σ²I + U Uᵀ with U = Φ chol(Σ_w) per DOF; the window sums of U's statistics are
        # prefix sums, computed here once (paper_window.WindowTables).
        self._tables = []
        for p, template in zip(model.absolute, self._templates):
            factors, noise = [], []
            for k in range(N_DOF):
                _, cov = p.block(k)
                chol = np.linalg.cholesky(cov + 1e-12 * np.eye(len(cov)))
                factors.append(phi @ chol)
                noise.append(p.noise_var[k] + self.noise_floor**2)
            self._tables.append(WindowTables.build(template, np.stack(factors), np.array(noise)))

    def window_score(self, c: int, rescaled: np.ndarray) -> tuple[float, int]:
        """Best mean-over-DOF probability of eq. 10 over all window offsets, and that offset."""
        return best_window(self._tables[c], np.asarray(rescaled, float))

    def _predict_one(self, x: np.ndarray) -> Prediction:
        n_classes = len(self.model_.classes)
        scores, dists, offsets, lengths = (np.zeros(n_classes) for _ in range(4))
        for c in range(n_classes):
            dist, path = fastdtw_path(self._templates[c], x, self.radius)
            rescaled = x[jump_indices(path)]  # dtw.jump_rescale, compiled
            scores[c], offsets[c] = self.window_score(c, rescaled)
            dists[c], lengths[c] = dist, min(len(rescaled), len(self._templates[c]))
        best = self.refine(scores, dists)
        total = scores.sum()
        proba = scores / total if total > 0 else np.full(n_classes, 1.0 / n_classes)
        template = self._templates[best]
        phase_end = int(offsets[best] + lengths[best]) - 1
        label = self.model_.classes[best] if scores[best] >= self.threshold else None
        return Prediction(proba, label, template[-1], template[phase_end:], choice=best,
                          phase=phase_end / max(len(template) - 1, 1))

    @staticmethod
    def refine(scores: np.ndarray, dists: np.ndarray) -> int:
        """Algorithm 3: the DTW distance may overrule the best MVND probability."""
        order = np.argsort(-scores, kind="stable")
        best = int(order[0])
        for b in order[1:]:
            tolerance = (dists[best] - dists[b]) / dists[best] if dists[best] > 0 else 0.0
            if scores[b] >= scores[best] - tolerance:
                best = int(b)
        return best
