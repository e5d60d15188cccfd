"""PNG figures: the learned ProMPs (paper Fig. 1), a DTW rescaling (Fig. 4), accuracy vs observed
fraction (Figs. 7 and 8)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from promp_predictor.core.dataset import atomic_write_bytes, interpolate
from promp_predictor.core.dtw import fastdtw_align, jump_rescale
from promp_predictor.core.model import MovementModel

DOF_NAMES = ("x", "y", "z")


def _save(fig, path: str | Path) -> Path:
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def plot_promps(model: MovementModel, path: str | Path) -> Path:
    """Mean ± one standard deviation of every class's ProMP, one panel per DOF (Fig. 1)."""
    z = np.linspace(0.0, 1.0, 200)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for label, promp in zip(model.classes, model.absolute):
        mean, std = promp.mean(z), promp.std(z)
        for k, ax in enumerate(axes):
            (line,) = ax.plot(z, mean[:, k], label=label)
            ax.fill_between(z, mean[:, k] - std[:, k], mean[:, k] + std[:, k],
                            color=line.get_color(), alpha=0.2)
    for k, ax in enumerate(axes):
        ax.set_xlabel("phase")
        ax.set_ylabel(f"{DOF_NAMES[k]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Learned ProMPs: mean ± std per DOF")
    return _save(fig, path)


def plot_dtw_rescaling(model: MovementModel, path: str | Path, label: str | None = None,
                       fraction: float = 0.6) -> Path:
    """A learned trajectory, a partial copy at half speed, and its DTW rescaling (Fig. 4)."""
    c = model.index(label) if label else 0
    n = model.template_len
    template = model.absolute[c].mean(np.linspace(0.0, 1.0, n))
    part = template[: int(fraction * n)]
    slow_t = np.linspace(0.0, len(part) - 1, 2 * len(part))
    slow = interpolate(slow_t, np.arange(len(part)), part)
    _, warp = fastdtw_align(template, slow)
    rescaled = jump_rescale(slow, warp)
    k = int(np.argmax(np.ptp(template, axis=0)))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(np.arange(n), template[:, k], "r", label="learned")
    ax.plot(np.arange(len(slow)), slow[:, k], "b", label=f"{fraction:.0%} at half speed")
    ax.plot(np.arange(len(rescaled)), rescaled[:, k], "g--", label="rescaled by DTW")
    ax.set_xlabel("sample")
    ax.set_ylabel(f"{DOF_NAMES[k]} (m)")
    ax.set_title(f"DTW rescaling, class {model.classes[c]}")
    ax.legend()
    ax.grid(alpha=0.3)
    return _save(fig, path)


def plot_accuracy(curves: dict[str, dict], path: str | Path, title: str) -> Path:
    """Total accuracy vs observed fraction, one line per curve (Figs. 7 and 8)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, per_fraction in curves.items():
        fractions = [float(f) for f in per_fraction]
        ax.plot([100 * f for f in fractions], [100 * v["accuracy"] for v in per_fraction.values()],
                "o-", label=name)
    ax.set_xlabel("observed part of the movement (%)")
    ax.set_ylabel("accuracy (%)")
    ax.set_ylim(0, 105)
    ax.invert_xaxis()
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def reliability_path(accuracy_png: str | Path) -> Path:
    """Where ``--plot acc.png`` puts its reliability diagram: ``acc_reliability.png``."""
    path = Path(accuracy_png)
    return path.with_name(f"{path.stem}_reliability{path.suffix or '.png'}")


def plot_reliability(results: dict[str, dict], path: str | Path, title: str = "",
                     bins: int = 10) -> Path:
    """Reliability diagram: accuracy of the top class against its probability, in ``bins`` bins,
    pooled over the observed fractions 30% to 90%, one line per method (ECE in the legend)."""
    from promp_predictor.core.evaluate import pooled_calibration, pooled_keys

    fig, ax = plt.subplots(figsize=(5.2, 5.0))
    ax.plot([0, 1], [0, 1], color="0.6", linestyle=":", label="perfect calibration")
    edges = np.linspace(0.0, 1.0, bins + 1)
    for name, per_fraction in results.items():
        keys = pooled_keys(per_fraction)
        if not keys:
            continue
        top = np.concatenate([per_fraction[k]["top_proba"] for k in keys])
        correct = np.concatenate([per_fraction[k]["top_correct"] for k in keys])
        idx = np.minimum((top * bins).astype(int), bins - 1)
        used = [b for b in range(bins) if np.any(idx == b)]
        conf = [top[idx == b].mean() for b in used]
        acc = [correct[idx == b].mean() for b in used]
        ece = pooled_calibration(per_fraction)["ece"]
        ax.plot(conf, acc, marker="o", label=f"{name} (ECE {ece:.3f}, n={len(top)})")
    ax.set_xticks(edges[::2])
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel("top probability (bin mean)")
    ax.set_ylabel("accuracy of the top class")
    ax.set_title(f"{title}\nreliability, observed 30% to 90%" if title else "reliability")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    return _save(fig, path)
