"""The paper method as it was before its compiled window scan (commit 067264a), kept as the
reference the fast path must agree with: fastdtw's warp path as a list, ``dtw.jump_rescale``,
and every window's Gram matrix built anew with einsum."""

from __future__ import annotations

import numpy as np

from promp_predictor.core import PaperMethod, Prediction
from promp_predictor.core.dtw import fastdtw_align, jump_rescale
from promp_predictor.core.promp import N_DOF, basis


def factors(method: PaperMethod) -> list[list[tuple[np.ndarray, float]]]:
    """Per class and DOF: U = Φ chol(Σ_w) at the template's phases and the noise σ²."""
    model = method.model_
    phi = basis(np.linspace(0.0, 1.0, model.template_len), model.n_basis)
    out = []
    for p in model.absolute:
        per_dof = []
        for k in range(N_DOF):
            _, cov = p.block(k)
            chol = np.linalg.cholesky(cov + 1e-12 * np.eye(len(cov)))
            per_dof.append((phi @ chol, p.noise_var[k] + method.noise_floor**2))
        out.append(per_dof)
    return out


def window_score(template: np.ndarray, per_dof: list[tuple[np.ndarray, float]],
                 rescaled: np.ndarray) -> tuple[float, int]:
    """Best mean-over-DOF probability of eq. 10 over all window offsets, and that offset."""
    n, length = len(template), min(len(rescaled), len(template))
    r = rescaled[:length]
    offsets = np.arange(n - length + 1)
    fits = np.zeros(len(offsets))
    scores = np.zeros(len(offsets))
    idx = offsets[:, None] + np.arange(length)[None, :]  # (O, L)
    for k, (u_full, noise) in enumerate(per_dof):
        resid = r[None, :, k] - template[idx, k]  # (O, L)
        u = u_full[idx]  # (O, L, B)
        utr = np.einsum("olb,ol->ob", u, resid)
        gram = np.einsum("olb,olc->obc", u, u) + noise * np.eye(u.shape[-1])
        quad = np.einsum("ob,ob->o", utr, np.linalg.solve(gram, utr[..., None])[..., 0])
        d2 = (np.einsum("ol,ol->o", resid, resid) - quad) / noise
        fits += d2 / length / N_DOF
        scores += np.exp(-0.5 * np.maximum(d2 / length - 1.0, 0.0)) / N_DOF
    best = int(np.lexsort((fits, -scores))[0])
    return float(scores[best]), int(offsets[best])


def predict_one(method: PaperMethod, x: np.ndarray,
                per_class: list[list[tuple[np.ndarray, float]]]) -> Prediction:
    """``PaperMethod._predict_one`` as it was."""
    templates = method._templates
    n_classes = len(templates)
    scores, dists, offsets, lengths = (np.zeros(n_classes) for _ in range(4))
    for c in range(n_classes):
        dist, path = fastdtw_align(templates[c], x, method.radius)
        rescaled = jump_rescale(x, path)
        scores[c], offsets[c] = window_score(templates[c], per_class[c], rescaled)
        dists[c], lengths[c] = dist, min(len(rescaled), len(templates[c]))
    best = method.refine(scores, dists)
    total = scores.sum()
    proba = scores / total if total > 0 else np.full(n_classes, 1.0 / n_classes)
    phase_end = int(offsets[best] + lengths[best]) - 1
    label = method.model_.classes[best] if scores[best] >= method.threshold else None
    return Prediction(proba, label, templates[best][-1], templates[best][phase_end:])
