"""The worker's outputs of a prediction and the forecast thread: the prediction published first,
then its snapshot handed to a thread of its own that makes the forecast (about 1 ms, several
at the start of a movement: the whole rest of it) and publishes it, so that the worker goes on
predicting meanwhile (numpy releases the GIL in the forecast's heavy parts: docs/ros.md has
the measurements)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.context import Context

from promp_predictor.constants import NODE_NAME
from promp_predictor.core.methods import Method, Prediction
from promp_predictor.online.handoff import LatestSlot, Predictor, Snapshot
from promp_predictor.ros.outputs import ForecastClock, LatchedClasses, Publishers
from promp_predictor.ros.stats import NodeStats

Error = Callable[[str, str, Exception], None]  # (what failed, its counter, the exception)


class Forecaster:
    """The forecast thread: ``offer`` hands it a published prediction's snapshot when a forecast
    is due (``ForecastClock``: ``forecast_period``) and listened to (``Publishers
    .wants_forecast``); it takes the newest (the one it has not taken yet is dropped, counted
    as ``forecast_skipped``), predicts and forecasts it with a ``Predictor`` of its own (the
    worker's is not thread-safe; fed only the samples it has not seen) and publishes the
    forecast (``Publishers.forecast``) unless its model was swapped out meanwhile. Counted as
    ``forecasts``, or ``forecast_errors`` and logged by ``error``: a failing forecast never
    stops the node. When idle it lets go of swapped-out models (``active``: the method now)."""

    def __init__(self, publish: Publishers, latched: LatchedClasses, stats: NodeStats,
                 error: Error, active: Callable[[], Method], context: Context) -> None:
        self._publish, self._latched, self._stats = publish, latched, stats
        self._error, self._active, self._context = error, active, context
        self._clock = ForecastClock()  # the worker's
        self._slot = LatestSlot(depth=1)
        self._predictor = Predictor(max_methods=1)  # this thread's
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{NODE_NAME}_forecast",
                                        daemon=True)
        self._thread.start()

    @property
    def skipped(self) -> int:
        """Snapshots offered but dropped for a newer one before the thread took them."""
        return self._slot.overwritten

    def offer(self, snap: Snapshot, period: float) -> None:
        """After ``snap``'s prediction is out (worker thread): a forecast of it, if due."""
        now = time.monotonic()
        if self._clock.due(now, period) and self._publish.wants_forecast():
            self._clock.mark(now)
            self._slot.put(snap)

    def _run(self) -> None:
        while not self._stop.is_set():
            snap = self._slot.take(timeout=0.5)
            if snap is None:  # idle (or closed): let a swapped-out model go
                self._predictor.retain(self._active())
                continue
            try:
                self._forecast(snap)
            except Exception as exc:  # the prediction is out already; the node goes on
                if self._stop.is_set() or not self._context.ok():
                    return
                self._error("forecast", "forecast_errors", exc)

    def _forecast(self, snap: Snapshot) -> None:
        prediction = self._predictor.predict(snap)  # this thread's stream, to snap's points
        forecast = self._predictor.forecast(snap)
        if self._latched.current(snap.method.model_.classes):
            self._publish.forecast(snap, forecast, prediction)
            self._stats.add("forecasts")

    def close(self) -> None:
        """Stop the thread and join it (idempotent)."""
        self._stop.set()
        self._slot.close()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=10.0)


class WorkerOutputs:
    """What the worker publishes of each prediction: its outputs (``Publishers.prediction``) if
    its classes are still the latched ones (else counted as ``stale_predictions``), counted as
    ``predictions`` with their latency; then its snapshot is offered to the ``Forecaster``."""

    def __init__(self, publish: Publishers, latched: LatchedClasses, stats: NodeStats,
                 error: Error, active: Callable[[], Method], context: Context) -> None:
        self._publish, self._latched, self._stats = publish, latched, stats
        self.forecaster = Forecaster(publish, latched, stats, error, active, context)

    def publish(self, snap: Snapshot, prediction: Prediction, forecast_period: float) -> None:
        """Publish ``prediction`` of ``snap`` and offer it a forecast; raises what publishing
        raises."""
        if not self._latched.publish_if_current(snap.method.model_.classes,
                                                self._publish.prediction, snap, prediction):
            self._stats.add("stale_predictions")  # of a model swapped out since
            return
        self._stats.add("predictions")
        if snap.received_s is not None:
            self._stats.latency((time.monotonic() - snap.received_s) * 1e3)
        self.forecaster.offer(snap, forecast_period)

    def values(self) -> dict:
        """The forecasts' diagnostics values beyond the counters."""
        return {"forecast_skipped": self.forecaster.skipped}

    def close(self) -> None:
        self.forecaster.close()
