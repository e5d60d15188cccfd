"""Pictures of an online run: the confusion matrix with its None column, a timeline of the
class probabilities against the ground truth, and the threshold sweep's trade-off curves."""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from promp_predictor.constants import NONE_LABEL as NONE
from promp_predictor.constants import NS
from promp_predictor.core.dataset import atomic_write_bytes
from promp_predictor.online.trace import DEFAULT_MOVEMENTS, OnlineTrace

NONE_COLOUR = "#c8c8c8"
GAP_S = 0.1  # predictions further apart than this are not joined by a line
UNLABELLED_S_PER_MOVEMENT = 5  # timeline window per movement of a bag without ground truth
NO_TRUTH = "no ground truth: score a labelled copy (promp-predictor label)"


def save_png(fig, path: str | Path, dpi: int = 100) -> Path:
    """Write ``fig`` as a PNG atomically and close it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def class_colours(classes: Sequence[str]) -> dict[str, str]:
    """One tab10 colour per class, in the order of ``classes``; None is grey."""
    cycle = plt.get_cmap("tab10").colors
    return {c: matplotlib.colors.to_hex(cycle[i % len(cycle)]) for i, c in enumerate(classes)} \
        | {NONE: NONE_COLOUR}


def plot_confusion(report: dict, path: str | Path, title: str = "") -> Path:
    """Rows: the actual class; columns: the predicted one and None. Colour: the share of the
    row's predictions; text: the count (and the share)."""
    labels = list(report["classes"])
    cols = [*labels, NONE]
    counts = np.array([[report["confusion"][a][c] for c in cols] for a in labels], dtype=float)
    totals = counts.sum(axis=1, keepdims=True)
    shares = np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)
    size = 1.2 + 0.9 * len(cols)
    fig, ax = plt.subplots(figsize=(size + 1.2, 0.9 * len(labels) + 1.6))
    image = ax.imshow(shares, cmap="Blues", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(labels)):
        for j in range(len(cols)):
            colour = "white" if shares[i, j] > 0.6 else "black"
            ax.text(j, i, f"{int(counts[i, j])}\n{100 * shares[i, j]:.0f}%", ha="center",
                    va="center", fontsize=9, color=colour)
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(labels)), [f"{a} ({int(n)})" for a, n in zip(labels, totals[:, 0])])
    ax.set_xlabel("predicted (published label)")
    ax.set_ylabel("actual movement (predictions)")
    first, last = report["first_correct"]["all"], report["last_correct"]["all"]
    summary = (f"{report['movements']} movements; first correct {_pct(first)}, last correct "
               f"{_pct(last)}" if report["movements"] else NO_TRUTH)
    ax.set_title(f"{title}\n{summary}" if title else f"Online confusion matrix\n{summary}",
                 fontsize=10)
    fig.colorbar(image, ax=ax, label="share of the row's predictions", fraction=0.05)
    return save_png(fig, path)


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}%"


def _runs(stamps: np.ndarray, labels: Sequence[str | None]) -> list[tuple[float, float, str]]:
    """(start s, end s, label) of consecutive predictions with the same label, split at gaps."""
    out: list[tuple[float, float, str]] = []
    for i, (t, label) in enumerate(zip(stamps, labels)):
        name = NONE if label is None else label
        nxt = stamps[i + 1] if i + 1 < len(stamps) and stamps[i + 1] - t <= GAP_S else t + 0.01
        if out and out[-1][2] == name and t - out[-1][1] <= GAP_S:
            out[-1] = (out[-1][0], nxt, name)
        else:
            out.append((t, nxt, name))
    return out


def _window(trace: OnlineTrace, movements: int) -> tuple[int, int, list[tuple[int, int, str]]]:
    segments = sorted(trace.segments)[:max(1, movements)]
    if segments:
        return segments[0][0] - NS // 2, segments[-1][1] + NS // 2, segments
    if len(trace.stamps_ns):  # no ground truth: about as long as ``movements`` would take
        lo = int(trace.stamps_ns[0])
        span = UNLABELLED_S_PER_MOVEMENT * max(1, movements) * NS
        return lo, min(int(trace.stamps_ns[-1]), lo + span), []
    return 0, NS, []


def plot_timeline(trace: OnlineTrace, path: str | Path, movements: int = DEFAULT_MOVEMENTS,
                  title: str = "") -> Path:
    """The class probabilities over time for the first ``movements`` labelled movements, the
    movements shaded in their class colour, the threshold, and below them the ground truth and
    the published label."""
    lo, hi, segments = _window(trace, movements)
    colours = class_colours(trace.classes)
    inside = (trace.stamps_ns >= lo) & (trace.stamps_ns <= hi)
    t = (trace.stamps_ns[inside] - lo) / NS
    proba = trace.proba[inside]
    labels = [lab for lab, k in zip(trace.labels, inside) if k]
    fig, (ax, strip) = plt.subplots(2, 1, figsize=(12, 5.2), sharex=True,
                                    gridspec_kw={"height_ratios": [4, 1.1], "hspace": 0.08})
    for a, b, label in segments:
        ax.axvspan((a - lo) / NS, (b - lo) / NS, color=colours.get(label, NONE_COLOUR),
                   alpha=0.15, lw=0)
    breaks = np.flatnonzero(np.diff(t) > GAP_S) + 1
    for k, name in enumerate(trace.classes):
        ys = np.insert(proba[:, k], breaks, np.nan) if len(t) else proba[:, k]
        xs = np.insert(t, breaks, np.nan) if len(t) else t
        ax.plot(xs, ys, color=colours[name], lw=1.4, label=name)
    ax.axhline(trace.threshold, color="black", ls="--", lw=1, label=f"threshold "
               f"{trace.threshold:g}")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("class probability")
    ax.grid(alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(color="black", alpha=0.15, lw=0, label="shaded: labelled\nmovement"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8,
              frameon=False)
    for a, b, label in segments:
        strip.broken_barh([((a - lo) / NS, (b - a) / NS)], (1.1, 0.8),
                          color=colours.get(label, NONE_COLOUR))
    for start, end, name in _runs(t, labels):
        strip.broken_barh([(start, end - start)], (0.1, 0.8), color=colours.get(name,
                                                                               NONE_COLOUR))
    strip.set_yticks([0.5, 1.5], ["published", "ground truth"])
    strip.set_ylim(0, 2)
    strip.set_xlim(0, (hi - lo) / NS)
    strip.set_xlabel("time (s)")
    strip.legend(handles=[Patch(color=NONE_COLOUR, label="None")], loc="upper left",
                 bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    shown = (f"{len(segments)} of {len(trace.segments)} labelled movements" if segments
             else f"the first {(hi - lo) / NS:.0f} s, {NO_TRUTH}")
    ax.set_title(f"{title}: {shown}" if title else shown, fontsize=10)
    return save_png(fig, path)


def plot_threshold(rows: Sequence[dict], path: str | Path, chosen: dict | None = None,
                   min_precision: float | None = None, title: str = "") -> Path:
    """First/last correct, precision, decision fraction and the None share against the
    threshold, with the chosen threshold marked."""
    x = [r["threshold"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    curves = (("precision", "precision", "tab:red"), ("first_correct", "first correct",
                                                      "tab:blue"),
              ("last_correct", "last correct", "tab:green"),
              ("decision_fraction", "decision fraction", "tab:purple"),
              ("none_share", "share of None", "tab:gray"))
    for key, name, colour in curves:
        ys = [np.nan if r[key] is None else 100 * r[key] for r in rows]
        ax.plot(x, ys, "o-", ms=3, color=colour, label=name)
    if min_precision is not None:
        ax.axhline(100 * min_precision, color="tab:red", ls=":", lw=1,
                   label=f"min precision {100 * min_precision:g}%")
    if chosen is not None:
        ax.axvline(chosen["threshold"], color="black", ls="--", lw=1,
                   label=f"proposed {chosen['threshold']:g}")
        ax.plot([chosen["threshold"]], [100 * chosen["precision"]], "*", color="black", ms=12,
                zorder=5)
    ax.set_xlabel("threshold")
    ax.set_ylabel("%")
    ax.set_ylim(0, 103)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    ax.set_title(title or "Threshold sweep (one pass over the recording)", fontsize=10)
    return save_png(fig, path)


def plot_online(report: dict, trace: OnlineTrace, out_dir: str | Path,
                movements: int = DEFAULT_MOVEMENTS, title: str = "") -> list[Path]:
    """``confusion.png`` and ``timeline.png`` in ``out_dir``."""
    out_dir = Path(out_dir)
    return [plot_confusion(report, out_dir / "confusion.png", title),
            plot_timeline(trace, out_dir / "timeline.png", movements, title)]
