"""The simulated collaborator's side of the online path: what it sees of a pose stream and of the
messages it is sent, and each reach simulated once it has ended (``core.assist.simulation``).

It cuts the poses into movements with a ``Segmenter`` of its own (the node's settings, so the
movements are the node's). Each policy's messages (``online.commitment``'s dicts: ``state``,
``target``, ``stamp``) are kept by stamp; a movement's events are those stamped within it, timed
from its start. A movement is simulated ``GRACE_S`` of stamps after it ended (messages stamped
in it may still be on their way) or at ``finish``: a reach when it stops nearer a target than
the start (``Scene.is_reach``), else a return; one whose hand stays within the segmenter's
``reset_distance`` of its first sample is a rest; a reach that stops farther than
``RobotSpec.target_radius`` from every target is one for a target the model does not know. In a
return, a rest or a reach for an unknown target every commitment is a false one. The ROS node
``ros.assist`` and ``stream --assist`` both run this.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from promp_predictor.constants import NS
from promp_predictor.core.assist.robot import RobotSpec, Scene
from promp_predictor.core.assist.rules import Event
from promp_predictor.core.assist.simulation import ReachResult, simulate_reach
from promp_predictor.online.commitment import COMMIT, RETRACT
from promp_predictor.online.segmenter import Segmenter, SegmenterConfig

ONLINE_POLICIES = ("reactive", "first_label", "commitment")  # the robot node's, stream's
GRACE_S = 1.0
KEPT_REACHES = 4  # the first reaches kept for the timeline, and later ones with a wrong
KEPT_WRONG = 2  # commitment until this many of those kept had one


@dataclass
class _Movement:
    start_ns: int
    end_ns: int
    points: np.ndarray


@dataclass
class LoopResults:
    """Per policy its reaches' results and the commitments made in returns and rests; the
    first ``KEPT_REACHES`` reaches and the first with a wrong commitment (``KEPT_WRONG``) as
    ``plots.timeline`` draws them (points, rate, results,
    events per policy)."""

    reaches: dict[str, list[ReachResult]] = field(default_factory=dict)
    false_commitments: dict[str, int] = field(default_factory=dict)
    returns: int = 0
    rests: int = 0
    unknown: int = 0
    kept: list = field(default_factory=list)


class RobotLoop:
    """Poses in (``pose``), each policy's messages in (``message``), reaches out (``results``)."""

    def __init__(self, scene: Scene, spec: RobotSpec, config: SegmenterConfig,
                 policies: Sequence[str]) -> None:
        self.scene, self.spec, self.policies = scene, spec, tuple(policies)
        self._segmenter = Segmenter(config)
        self._rate = config.rate_hz
        self._still = config.reset_distance
        self._messages: dict[str, list[dict]] = {p: [] for p in self.policies}
        self._done: list[_Movement] = []  # ended, not simulated yet
        self._current: tuple[int, int, np.ndarray] | None = None  # id, start, points
        self.results = LoopResults({p: [] for p in self.policies},
                                   {p: 0 for p in self.policies})

    @property
    def movement(self) -> tuple[int, int] | None:
        """(id, start stamp ns) of the movement under way, once it is ready (else None)."""
        return None if self._current is None else self._current[:2]

    def message(self, policy: str, message: dict) -> None:
        """A message of ``policy`` (``state`` commit/retract/release, ``target``, ``stamp``)."""
        if message.get("state") in (COMMIT, RETRACT):
            self._messages[policy].append(message)

    def pose(self, stamp_ns: int, frame_id: str, xyz: Sequence[float]) -> list[dict]:
        """Take a pose; the reaches simulated because of it (``finished``'s rows)."""
        seg = self._segmenter
        if seg.push(stamp_ns, frame_id, xyz) is not None:
            return []
        if self._current is not None and seg.movement_id != self._current[0]:
            self._end_current()
        if seg.ready:
            self._current = (seg.movement_id, seg.start_ns, seg.points())
        return self._simulate(lambda m: m.end_ns + GRACE_S * NS <= stamp_ns)

    def finish(self) -> list[dict]:
        """The stream has ended: the movement under way ends, every movement is simulated."""
        if self._current is not None:
            self._end_current()
        return self._simulate(lambda m: True)

    def _end_current(self) -> None:
        """The movement under way has ended: it waits to be simulated."""
        _, start, points = self._current
        self._done.append(_Movement(start, start + round((len(points) - 1) / self._rate * NS),
                                    points))
        self._current = None

    def _simulate(self, due) -> list[dict]:
        rows = []
        while self._done and due(self._done[0]):
            rows.append(self._one(self._done.pop(0)))
        return rows

    def events(self, policy: str, start_ns: int, end_ns: int) -> list[Event]:
        """``policy``'s events stamped within [start, end], timed from ``start_ns``."""
        index = {c: i for i, c in enumerate(self.scene.classes)}
        out = []
        for m in self._messages[policy]:
            if start_ns <= m["stamp"] <= end_ns and m.get("target") in index:
                out.append(Event(m["state"], (m["stamp"] - start_ns) / NS, index[m["target"]],
                                 float(m.get("probability") or 0.0)))
        return out

    def _one(self, m: _Movement) -> dict:
        rest = float(np.max(np.linalg.norm(m.points - m.points[0], axis=1))) < self._still
        reach = not rest and self.scene.is_reach(m.points[-1])
        unknown = reach and float(np.min(np.linalg.norm(
            self.scene.targets - m.points[-1], axis=1))) > self.spec.target_radius
        reach = reach and not unknown
        row: dict = {"start": m.start_ns, "end": m.end_ns, "reach": reach, "rest": rest,
                     "unknown": unknown}
        if rest:
            self.results.rests += 1
        elif unknown:
            self.results.unknown += 1
        elif not reach:
            self.results.returns += 1
        results, events_of = {}, {}
        for policy in self.policies:
            events = events_of[policy] = self.events(policy, m.start_ns, m.end_ns)
            if not reach:
                made = sum(e.kind == COMMIT for e in events)
                self.results.false_commitments[policy] += made
                row[policy] = {"false_commitments": made}
                continue
            result = simulate_reach(m.points, self._rate, events, self.scene, self.spec)
            self.results.reaches[policy].append(result)
            results[policy] = result
            row[policy] = {"handover": result.handover, "wait": result.wait,
                           "lead": result.lead, "wrong": result.wrong,
                           "target": self.scene.classes[result.target]}
        if reach and self._keep(results):
            self.results.kept.append((m.points, self._rate, results, events_of))
        self._messages = {p: [x for x in v if x["stamp"] > m.end_ns]
                          for p, v in self._messages.items()}
        return row

    def _keep(self, results: dict[str, ReachResult]) -> bool:
        """Whether a reach goes to ``LoopResults.kept``."""
        kept = self.results.kept
        if len(kept) < KEPT_REACHES:
            return True
        wrong = sum(any(r.wrong for r in k[2].values()) for k in kept)
        return any(r.wrong for r in results.values()) and wrong < KEPT_WRONG


def replayed(loop: RobotLoop, poses: Iterable[tuple[int, str, Sequence[float]]]) -> list[dict]:
    """Every pose through ``loop``, then ``finish``: the rows of every movement."""
    rows = []
    for stamp, frame, xyz in poses:
        rows += loop.pose(stamp, frame, xyz)
    return rows + loop.finish()
