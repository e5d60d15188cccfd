"""Adaptation to the person on the online path (parameter ``adapt``; no rclpy here).

After each movement ends (the segmenter starts the next one), ``OnlineAdaptation.finished``
labels it: by the nearest target within the labelling radius when there are targets (a targets
file, as ``extract`` labels), otherwise by the model's own prediction at its end when that is at
least ``adapt_min_probability``. Returns (movements that end where movements start), movements
too short, far from every target, or whose label the model finds implausible at the end
(``adaptation.labelled``) are refused, by reason. A labelled movement adapts the model
(``adaptation.Adapter``) and a method is built from the adapted model for the next movement.
``stream`` calls it in line (deterministic); the node runs it on ``AdaptationWorker``'s thread,
off the executor, and swaps the result in as a model reload is swapped in. ``reset`` goes back to
the base model (a new person).
"""

from __future__ import annotations

import queue
import threading
from collections import Counter, deque
from collections.abc import Callable

import numpy as np

from promp_predictor.core.adaptation import MIN_PROBABILITY, Adapter, labelled
from promp_predictor.core.methods import Method, make_method
from promp_predictor.core.model import MovementModel

RADIUS_M = 0.08  # the labelling radius, as ``extract``'s default (recordings.targets)
MIN_SAMPLES = 10
STARTS_KEPT = 10  # the starts of the last movements, where the rest position is found


def trimmed(points: np.ndarray, still_m: float) -> np.ndarray:
    """``points`` up to the last sample farther than ``still_m`` from the final one (the hold
    before the segmenter's reset cut off), one more kept."""
    far = np.flatnonzero(np.linalg.norm(points - points[-1], axis=1) > still_m)
    return points[: int(far[-1]) + 2] if len(far) else points


class OnlineAdaptation:
    """The person's adapted model, movement by movement. Not thread-safe: one caller."""

    def __init__(self, base: MovementModel, method_name: str,
                 min_probability: float = MIN_PROBABILITY, targets=None,
                 still_m: float = 0.005, radius: float = RADIUS_M) -> None:
        self.base, self.method_name = base, method_name
        self.min_probability, self.targets = float(min_probability), targets
        self.still_m, self.radius = max(float(still_m), 1e-3), float(radius)
        self.counts: Counter = Counter(adapted=0, refused=0, resets=0)
        self.reset(count=False)

    def reset(self, count: bool = True) -> None:
        """Back to the base model: a new person."""
        self.adapter = Adapter(self.base)
        self._starts: deque = deque(maxlen=STARTS_KEPT)
        if count:
            self.counts["resets"] += 1

    def finished(self, points: np.ndarray, method: Method) -> Method | None:
        """Label the finished movement ``points`` (predicted by ``method``); the method of the
        model adapted with it, or None when it is refused (counted by reason)."""
        x = trimmed(np.asarray(points, dtype=float), self.still_m)
        label, why = self._label(x, method)
        self.counts[why] += 1
        if label is None:  # a rest "movement" (too short) is not a refusal
            self.counts["refused"] += why != "too short"
            return None
        self.adapter.add(x, label)
        self.counts["adapted"] += 1
        return make_method(self.method_name, self.adapter.model())

    def _label(self, x: np.ndarray, method: Method) -> tuple[str | None, str]:
        if len(x) < MIN_SAMPLES or np.linalg.norm(x[-1] - x[0]) < self.radius:
            return None, "too short"
        self._starts.append(x[0])
        starts = np.array(self._starts)
        near = np.linalg.norm(starts[:, None] - starts[None], axis=2) <= self.radius
        rest = starts[near[int(np.argmax(near.sum(axis=1)))]].mean(axis=0)
        if len(starts) > 1 and np.linalg.norm(x[-1] - rest) <= self.radius:
            return None, "return"
        given = None
        if self.targets is not None:
            given, dist = self.targets.nearest(x[-1])
            if dist > self.radius:
                return None, "no target"
        classes = self.base.classes
        proba = np.asarray(method.predict_one(x).proba)
        label, why = labelled(proba, classes, given, self.min_probability)
        if why == "self":  # the hand went to that class's end point
            end = self.base.end_points[classes.index(label)]
            if np.linalg.norm(x[-1] - end) >= np.linalg.norm(x[0] - end):
                return None, "not reached"
        return label, why


class AdaptationWorker:
    """``OnlineAdaptation`` on a thread of its own: ``finished`` and ``reset`` queue work (up to
    ``capacity`` movements; beyond, the oldest is dropped and counted), ``on_built(tag,
    method)`` gets each adapted method (``tag``: the one given with the movement, e.g. the model
    it was predicted with). ``set_base`` starts over from another base model."""

    def __init__(self, on_built: Callable[[object, Method | None], None],
                 capacity: int = 16) -> None:
        self._on_built = on_built
        self._queue: queue.Queue = queue.Queue()
        self._capacity = capacity
        self._lock = threading.Lock()
        self.adaptation: OnlineAdaptation | None = None
        self.dropped = 0
        self._thread = threading.Thread(target=self._run, name="adaptation", daemon=True)
        self._thread.start()

    def set_base(self, adaptation: OnlineAdaptation | None) -> None:
        self._queue.put(("base", adaptation, None, None))

    def finished(self, points: np.ndarray, method: Method, tag: object) -> None:
        if self._queue.qsize() >= self._capacity:
            with self._lock:
                self.dropped += 1
            return
        self._queue.put(("movement", points, method, tag))

    def reset(self, tag: object) -> None:
        self._queue.put(("reset", None, None, tag))

    def counts(self) -> dict[str, int]:
        """What the adaptation did so far (a copy; readable from any thread)."""
        with self._lock:
            a = self.adaptation
            return {**(dict(a.counts) if a is not None else {}), "dropped": self.dropped}

    def _run(self) -> None:
        while True:
            kind, item, method, tag = self._queue.get()
            if kind == "stop":
                return
            try:
                self._step(kind, item, method, tag)
            except Exception as exc:  # reported as a refusal; the node keeps its model
                with self._lock:
                    if self.adaptation is not None:
                        self.adaptation.counts["errors"] += 1
                self._on_built(tag, exc)

    def _step(self, kind: str, item, method, tag) -> None:
        if kind == "base":
            with self._lock:
                self.adaptation = item
            return
        a = self.adaptation
        if a is None:
            return
        if kind == "reset":
            with self._lock:
                a.reset()
            self._on_built(tag, None)
            return
        with self._lock:
            built = a.finished(item, method)
        if built is not None:
            from promp_predictor.core.model_loading import warm_up

            self._on_built(tag, warm_up(built))

    def close(self, timeout: float = 10.0) -> None:
        self._queue.put(("stop", None, None, None))
        self._thread.join(timeout)
