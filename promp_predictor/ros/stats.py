"""The node's event counters and latencies, shared by its two threads. Pure core: no rclpy."""

from __future__ import annotations

import threading
from collections import Counter, deque
from dataclasses import dataclass


@dataclass(frozen=True)
class StatsWindow:
    """What happened since start (``totals``) and since the last window (``window``,
    ``latencies_ms``)."""

    totals: dict[str, int]
    window: dict[str, int]
    latencies_ms: list[float]


class NodeStats:
    """Thread-safe named counters, each kept since start and per diagnostics window, and the
    window's end-to-end latencies (the newest ``max_latencies``)."""

    def __init__(self, max_latencies: int = 10_000) -> None:
        self._lock = threading.Lock()
        self._totals: Counter[str] = Counter()
        self._window: Counter[str] = Counter()
        self._latencies: deque[float] = deque(maxlen=max_latencies)

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._totals[name] += n
            self._window[name] += n

    def latency(self, ms: float) -> None:
        with self._lock:
            self._latencies.append(ms)

    def total(self, name: str) -> int:
        with self._lock:
            return self._totals[name]

    def take_window(self) -> StatsWindow:
        """The counts so far and of the window, which starts afresh."""
        with self._lock:
            out = StatsWindow(dict(self._totals), dict(self._window), list(self._latencies))
            self._window.clear()
            self._latencies.clear()
        return out
