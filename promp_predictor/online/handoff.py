"""The hand-off from the pose callback to the prediction worker: the snapshot of a movement, the
latest-wins slot that carries it across threads, and the worker's incremental predictor.
Pure core: no rclpy.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.methods import Method, Prediction, Stream
from promp_predictor.core.methods.base import check_same_model


@dataclass(frozen=True)
class Snapshot:
    """One movement so far and everything its prediction and outputs need: how to classify it
    (``method``, ``threshold``) and what to stamp the outputs with (``stamp_ns``, ``frame_id``,
    ``received_s``). Immutable: the worker writes nothing back."""

    movement_id: int
    points: np.ndarray
    stamp_ns: int  # header stamp of the newest pose in points
    method: Method
    threshold: float
    frame_id: str = ""  # frame of the newest pose
    received_s: float | None = None  # time.monotonic() when the newest pose arrived


@dataclass
class _Entry:
    movement_id: int
    stream: Stream
    first: np.ndarray
    last: Prediction | None = None  # of the stream as it is now
    forecast: tuple[int, Forecast] | None = None  # (the stream's length, its forecast)


class Predictor:
    """Worker side: one method stream per (movement, method), fed only the samples it has not
    seen, so the default method costs O(new samples) per prediction, and none for a snapshot
    that brings no new sample (its prediction is the last one, the same state's). Streams of
    older movements are dropped; at most ``max_methods`` methods are kept. Not thread-safe: one
    worker.

    The snapshot's threshold decides through a copy of its method that only this predictor's
    stream holds (``Method.with_threshold``): the shared method object is never written."""

    def __init__(self, max_methods: int = 4) -> None:
        self._entries: OrderedDict[Method, _Entry] = OrderedDict()
        self._max_methods = max_methods

    def retain(self, method: Method) -> None:
        """Drop the streams of every method but ``method`` (e.g. after a model swap), so that
        nothing keeps a swapped-out model alive."""
        for other in [m for m in self._entries if m is not method]:
            del self._entries[other]

    def predict(self, snap: Snapshot) -> Prediction:
        """The prediction for ``snap.points`` with ``snap.method`` at ``snap.threshold``. A
        snapshot whose points do not extend what its movement's stream has seen (shorter, or
        another first point) gets a fresh stream."""
        points = snap.points
        if len(points) == 0:
            raise ValueError("a snapshot needs at least one point")
        entry = self._entry(snap)
        if len(points) > len(entry.stream):
            entry.stream.extend(points[len(entry.stream):])
            entry.last = None
        if entry.stream.method.threshold != snap.threshold:
            entry.stream.method = snap.method.with_threshold(snap.threshold)
            entry.last = None
        # A pose that brought no new grid sample (poses faster than the model's rate, e.g.
        # 500 Hz on a 100 Hz model) leaves the stream as it was: its prediction is the last one.
        if entry.last is None:
            entry.last = entry.stream.predict()
        else:
            check_same_model(entry.stream)  # as predict would: the method prepared since?
        return entry.last

    def forecast(self, snap: Snapshot) -> Forecast:
        """The forecast (``core.forecast``) of the stream ``predict`` fed ``snap`` to, as it
        is now: call it after ``predict(snap)``. One per stream state: a snapshot that brought
        no new sample gets the last one again."""
        entry = self._entries.get(snap.method)
        if entry is None or entry.movement_id != snap.movement_id or entry.last is None:
            raise ValueError("forecast: no prediction of this snapshot (call predict first)")
        if entry.forecast is None or entry.forecast[0] != len(entry.stream):
            entry.forecast = (len(entry.stream), entry.stream.forecast(entry.last))
        return entry.forecast[1]

    def _entry(self, snap: Snapshot) -> _Entry:
        method, points = snap.method, snap.points
        entry = self._entries.get(method)
        if (entry is None or entry.movement_id != snap.movement_id
                or len(points) < len(entry.stream) or not np.array_equal(points[0], entry.first)):
            stream = method.with_threshold(snap.threshold).new_stream()
            entry = _Entry(snap.movement_id, stream, np.array(points[0]))
            self._entries[method] = entry
        self._entries.move_to_end(method)
        while len(self._entries) > self._max_methods:
            self._entries.popitem(last=False)
        return entry


class ForecastClock:
    """When the next forecast is due: ``period`` after the last one (0: at every prediction),
    in the unit of ``now``: the node's worker reads ``time.monotonic`` s, ``stream --assist``
    the poses' stamps in ns. Not at once for a new movement: its first forecasts are the
    costliest (the longest horizon: docs/ros.md)."""

    def __init__(self) -> None:
        self._last: float | None = None  # the time of the last forecast

    def due(self, now: float, period: float) -> bool:
        return period <= 0.0 or self._last is None or now - self._last >= period

    def mark(self, now: float) -> None:
        """A forecast was made (or tried) at ``now``."""
        self._last = now


class RestWatch:
    """Tells when a movement that was predicted has ended and the hand is at rest (the
    segmenter restarted it and the new one is not ready): once per movement."""

    def __init__(self) -> None:
        self._ready_id: int | None = None

    def update(self, movement_id: int, ready: bool) -> bool:
        """After each accepted pose: whether the movement predicted last has just ended."""
        if ready:
            self._ready_id = movement_id
            return False
        if self._ready_id is not None and movement_id != self._ready_id:
            self._ready_id = None
            return True
        return False


class LatestSlot:
    """Latest-wins, thread-safe hand-off of snapshots from the pose callback to the worker.

    It holds the newest ``depth`` untaken snapshots and drops the oldest beyond them, so the
    worker is never more than ``depth`` snapshots behind and nothing queues without bound. With
    ``depth`` 2 a burst of two poses (a late packet, then its successor) still gets a prediction
    each; with 1 the worker always takes the very newest.

    With ``max_wait_s``, a burst is kept whole (up to ``capacity`` snapshots younger than
    ``max_wait_s``) unless the worker is saturated: a stall of the process on a busy machine
    queues poses in DDS and they arrive at once, and each still gets its prediction. Saturated
    means that the worker has not caught up (found the slot empty) for ``window_s``: an input
    rate or a method it cannot keep up with for good (1000 Hz, the ``paper`` method). Then it is
    latest-wins again, ``depth`` deep, until it catches up, and staleness stays bounded.
    """

    def __init__(self, depth: int = 1, max_wait_s: float | None = None,
                 capacity: int = 256, window_s: float = 1.0) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        if max_wait_s is not None and not max_wait_s > 0:
            raise ValueError(f"max_wait_s must be > 0, got {max_wait_s}")
        self._cond = threading.Condition()
        self._pending: deque[tuple[float, Snapshot]] = deque()
        self._depth = depth
        self._max_wait = max_wait_s
        self._capacity = depth if max_wait_s is None else max(depth, capacity)
        self._window = window_s
        self._caught_up = time.monotonic()  # the worker last found the slot empty
        self._closed = False
        self._waiting = 0  # workers waiting in ``take``
        self.overwritten = 0

    def put(self, snap: Snapshot, handoff_s: float = 0.0) -> None:
        """Offer ``snap``; beyond ``depth`` untaken ones (``capacity`` with ``max_wait_s``) the
        oldest is dropped (counted in ``overwritten``). With ``handoff_s``, when the worker is
        waiting, wait (the GIL released) up to that long for it to take the snapshot: otherwise
        the woken worker waits for the GIL until this thread next blocks (in rclpy, its
        executor's bookkeeping after the callback: 0.8 ms p50 at 100 Hz, measured)."""
        with self._cond:
            self._pending.append((time.monotonic(), snap))
            if len(self._pending) > self._capacity:
                self._pending.popleft()
                self.overwritten += 1
            self._cond.notify()
            if handoff_s > 0 and self._waiting:
                self._cond.wait_for(lambda: not self._pending or self._closed, handoff_s)

    @property
    def worker_waiting(self) -> bool:
        """A worker is waiting in ``take``."""
        with self._cond:
            return self._waiting > 0

    @property
    def saturated(self) -> bool:
        """The worker has been behind for longer than ``window_s`` (with ``max_wait_s``)."""
        return time.monotonic() - self._caught_up > self._window

    def take(self, timeout: float | None = None) -> Snapshot | None:
        """The oldest untaken snapshot still worth taking, waiting up to ``timeout`` s; None on
        timeout or once closed."""
        with self._cond:
            if not self._pending:
                self._caught_up = time.monotonic()
            self._waiting += 1
            try:
                self._cond.wait_for(lambda: self._pending or self._closed, timeout)
            finally:
                self._waiting -= 1
            if self._closed or not self._pending:
                return None
            self._cond.notify_all()  # a put waiting for the hand-off (``handoff_s``) goes on
            if self._max_wait is not None:
                now = time.monotonic()
                latest_wins = now - self._caught_up > self._window
                stale = now - self._max_wait
                while len(self._pending) > self._depth and (
                        latest_wins or self._pending[0][0] < stale):
                    self._pending.popleft()
                    self.overwritten += 1
            return self._pending.popleft()[1]

    def clear(self) -> None:
        """Drop the snapshots not taken yet (a node deactivated: their movement is over)."""
        with self._cond:
            self._pending.clear()

    def close(self) -> None:
        """Wake every waiting ``take``; from now on it returns None."""
        with self._cond:
            self._closed = True
            self._pending.clear()
            self._cond.notify_all()
