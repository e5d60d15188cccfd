"""The robot in the loop's pictures: ``timeline``, a few reaches end to end, per policy the hand's
and the arm's distance to the target with the commitments, retractions, arrival, handover and
the person's wait; ``lead_vs_wrong``, each policy's lead time against its wrong commitments
across its parameters, with the issue's target region."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, NullLocator

from promp_predictor.core.assist.robot import Scene
from promp_predictor.core.assist.rules import COMMIT, Event
from promp_predictor.core.assist.simulation import ReachResult
from promp_predictor.core.plots import _save, plt

TARGET_LEAD_S, TARGET_WRONG_PER_100 = 0.5, 3.0  # issue 35: lead >= 0.5 s, wrong <= 3 per 100
HAND, ARM, RIGHT, WRONG, RETRACTED, WAIT = ("tab:blue", "tab:purple", "tab:green", "tab:red",
                                            "black", "tab:orange")

# One reach: the hand ((n, 3), or anything with a ``hand`` attribute such as a Trace), its rate
# (Hz), each policy's ReachResult, each policy's events.
Reach = tuple[object, float, Mapping[str, ReachResult], Mapping[str, Sequence[Event]]]


def _legend_handles() -> list:
    return [Line2D([], [], color=HAND, label="hand"),
            Line2D([], [], color=ARM, label="robot"),
            Line2D([], [], color=RIGHT, marker="^", ls="", mec="k", mew=0.5,
                   label="commitment (right target)"),
            Line2D([], [], color=WRONG, marker="^", ls="", mec="k", mew=0.5,
                   label="commitment (wrong target)"),
            Line2D([], [], color=RETRACTED, marker="x", ls="", label="retraction"),
            Line2D([], [], color="0.35", ls="--", lw=0.9, label="hand arrives"),
            Line2D([], [], color="k", marker="*", ls="", ms=10, label="handover"),
            Patch(color=WAIT, alpha=0.3, label="person waits")]


def _reach_row(ax, hand: np.ndarray, rate: float, result: ReachResult,
               events: Sequence[Event], scene: Scene, offset: float) -> None:
    """One policy's reach at ``offset`` s: the hand's and the arm's distance to the target the
    hand stopped at, the events on the hand's curve, the arrival, the handover, the wait."""
    target = scene.targets[result.target]
    th = np.arange(len(hand)) / rate
    dh = np.linalg.norm(hand - target, axis=1)
    if result.handover > th[-1]:  # the hand stays where it stopped until the handover
        th, dh = np.append(th, result.handover), np.append(dh, dh[-1])
    ax.plot(offset + th, dh, color=HAND, lw=1.4)
    robot = np.asarray(result.robot, float)
    if len(robot):
        ax.plot(offset + np.arange(len(robot)) / rate,
                np.linalg.norm(robot - target, axis=1), color=ARM, lw=1.4)
    if result.handover > result.arrival + 1e-9:
        ax.axvspan(offset + result.arrival, offset + result.handover, color=WAIT, alpha=0.3,
                   lw=0)
    ax.axvline(offset + result.arrival, color="0.35", ls="--", lw=0.9)
    ax.plot(offset + result.handover, 0.0, marker="*", color="k", ms=10, zorder=5,
            clip_on=False)
    for e in events:
        y = float(np.interp(e.t, th, dh))
        if e.kind == COMMIT:
            ax.plot(offset + e.t, y, marker="^", ms=8, mec="k", mew=0.5, zorder=6,
                    color=RIGHT if e.target == result.target else WRONG)
        else:
            ax.plot(offset + e.t, y, marker="x", ms=8, mew=2, color=RETRACTED, zorder=6)


def timeline(path: str | Path, reaches: Sequence[Reach], scene: Scene, title: str = "",
             gap_s: float = 0.4) -> Path:
    """A row per policy of ``reaches`` (each ``(hand, rate_hz, {policy: ReachResult},
    {policy: events})``, laid end to end ``gap_s`` apart) against time: the hand's and the
    robot's distance to the target the hand stopped at, the commitments (green: to that
    target, red: to another), retractions, the arrival, the handover and the person's wait
    (shaded); each row's total task and wait time and its wrong commitments in its corner."""
    reaches = list(reaches)
    if not reaches:
        raise ValueError("timeline: no reaches to draw")
    policies = list(dict.fromkeys(p for _, _, results, _ in reaches for p in results))
    fig, axes = plt.subplots(len(policies), 1, sharex=True, squeeze=False,
                             figsize=(min(4.0 + 3.0 * len(reaches), 18.0),
                                      0.9 + 1.8 * len(policies)))
    rows = axes[:, 0]
    totals = {p: [0.0, 0.0, 0] for p in policies}
    offset = 0.0
    for item, rate, results, events in reaches:
        hand = np.asarray(getattr(item, "hand", item), float)
        span = max([len(hand) / rate] + [r.handover for r in results.values()])
        for ax, policy in zip(rows, policies):
            result = results.get(policy)
            if result is None:
                continue
            _reach_row(ax, hand, rate, result, events.get(policy, ()), scene, offset)
            totals[policy][0] += result.handover
            totals[policy][1] += result.wait
            totals[policy][2] += result.wrong
        k = next(iter(results.values())).target if results else None
        if k is not None:
            rows[0].annotate(f"to {scene.classes[k]}", (offset + span / 2, 1.02),
                             xycoords=("data", "axes fraction"), ha="center", va="bottom",
                             fontsize=8)
        offset += span + gap_s
        for ax in rows:
            ax.axvline(offset - gap_s / 2, color="0.8", lw=0.8)
    for ax, policy in zip(rows, policies):
        task, wait, wrong = totals[policy]
        ax.text(0.995, 0.95, f"task {task:.2f} s, wait {wait:.2f} s, wrong {wrong}",
                transform=ax.transAxes, ha="right", va="top", fontsize=8,
                bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        ax.set_ylabel(f"{policy}\ndistance (m)")
        top = ax.get_ylim()[1]
        ax.set_ylim(-0.03 * top, 1.2 * top)  # room for the handover's star and the text
        ax.grid(alpha=0.3)
    rows[-1].set_xlabel("time (s), the reaches end to end")
    rows[-1].set_xlim(0.0, offset - gap_s)
    fig.suptitle(f"{title}: the hand and the robot to the target" if title
                 else "the hand and the robot to the target")
    fig.tight_layout()
    fig.legend(handles=_legend_handles(), loc="upper center", ncol=4, fontsize=8,
               bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)


def _frontier(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The points no other beats (as few wrong commitments, as much lead), by wrong."""
    out: list[tuple[float, float]] = []
    for wrong, lead in sorted(points, key=lambda p: (p[0], -p[1])):
        if not out or lead > out[-1][1]:
            out.append((wrong, lead))
    return out


def _point(summary: Mapping) -> tuple[float, float] | None:
    if "wrong_per_100" not in summary or "lead_median_s" not in summary:
        return None
    return float(summary["wrong_per_100"]), float(summary["lead_median_s"])


def lead_vs_wrong(path: str | Path, curves: Mapping[str, Sequence[Mapping]],
                  tuned: Mapping[str, Mapping] | None = None, title: str = "",
                  target: tuple[float, float] = (TARGET_LEAD_S, TARGET_WRONG_PER_100)
                  ) -> Path:
    """Median lead time (s) against wrong commitments per 100 reaches: per policy of ``curves``
    (``{policy: [summarise dicts, one per parameter set]}``) its points and the line of those
    no other of its points beats; ``tuned`` (``{policy: summarise dict}``) marked with a star;
    the target region (lead >= ``target[0]`` s, wrong <= ``target[1]`` per 100) shaded."""
    lead_min, wrong_max = target
    fig, ax = plt.subplots(figsize=(6.6, 4.8))
    every: list[tuple[float, float]] = []
    for k, (policy, summaries) in enumerate(curves.items()):
        points = [p for p in map(_point, summaries) if p is not None]
        if not points:
            continue
        every += points
        colour = f"C{k % 10}"
        xs, ys = zip(*points)
        ax.scatter(xs, ys, s=12, color=colour, alpha=0.45, lw=0, clip_on=False)
        front = _frontier(points)
        ax.plot(*zip(*front), "o-" if len(front) > 1 else "o", color=colour, ms=4, lw=1.4,
                label=policy, clip_on=False)
        best = _point((tuned or {}).get(policy, {}))
        if best is not None:
            every.append(best)
            ax.plot(*best, marker="*", ms=15, color=colour, mec="k", mew=0.8, ls="",
                    label=f"{policy}, tuned", zorder=5)
    x_top = max([wrong_max * 1.5] + [x for x, _ in every]) * 1.05
    y_top = max([lead_min * 1.5] + [y for _, y in every]) * 1.1
    ax.fill_between([0.0, wrong_max], lead_min, y_top, color="tab:green", alpha=0.12, lw=0,
                    label=f"target: lead ≥ {lead_min:g} s, wrong ≤ {wrong_max:g} per 100")
    ax.set_xlim(-0.02 * x_top, x_top)
    if x_top > 10 * wrong_max:  # aggressive candidates: linear up to the cap's few, then log
        ax.set_xscale("symlog", linthresh=wrong_max, linscale=1.5)
        ax.set_xlim(0.0, x_top)
        ax.set_xticks([x for x in (0, 1, 3, 10, 30, 100, 300) if x <= x_top])
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_ylim(-0.02 * y_top, y_top)
    ax.set_xlabel("wrong commitments per 100 reaches")
    ax.set_ylabel("lead time, median over the reaches (s)")
    ax.set_title(f"{title}: lead against wrong commitments" if title
                 else "lead against wrong commitments")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)
