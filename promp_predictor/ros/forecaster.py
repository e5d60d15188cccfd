"""The worker's outputs of a prediction and the forecast thread: the prediction published first,
then its snapshot handed to a thread of its own that makes the forecast (about 1 ms, several
at the start of a movement: the whole rest of it) and publishes it, so that the worker goes on
predicting meanwhile (numpy releases the GIL in the forecast's heavy parts: docs/ros.md has
the measurements). The same thread decides the commitment a robot acts on (``~/commitment``:
``online.commitment``) from each forecast."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rclpy.context import Context

from promp_predictor.constants import NODE_NAME
from promp_predictor.core.assist.rules import describe
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.methods import Method, Prediction
from promp_predictor.online.commitment import (
    COMMIT,
    NO_RULE,
    RELEASE,
    RETRACT,
    OnlineCommitment,
    commitment_rule,
    encode,
)
from promp_predictor.online.handoff import ForecastClock, Predictor, Snapshot
from promp_predictor.ros.outputs import LatchedClasses, Publishers
from promp_predictor.ros.stats import NodeStats

Error = Callable[[str, str, Exception], None]  # (what failed, its counter, the exception)
COUNTERS = {COMMIT: "commitments", RETRACT: "retractions", RELEASE: "releases"}


class Inbox:
    """The forecast thread's input from the other threads: the newest snapshot offered (latest
    wins: one not taken yet is dropped, counted in ``overwritten``) and, in order, the ends of
    movements (an id: that movement ended; None: a model swap ended the one under way)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._snap: Snapshot | None = None
        self._ends: list[int | None] = []
        self._closed = False
        self.overwritten = 0
        self.ends_in = 0

    def put(self, snap: Snapshot) -> None:
        with self._cond:
            if self._snap is not None:
                self.overwritten += 1
            self._snap = snap
            self._cond.notify()

    def end(self, movement_id: int | None) -> int:
        """Hand in the end of a movement; the number of ends handed in so far, this one
        included (they are taken in that order)."""
        with self._cond:
            self._ends.append(movement_id)
            self.ends_in += 1
            self._cond.notify()
            return self.ends_in

    def take(self, timeout: float) -> tuple[list[int | None], Snapshot | None]:
        """The ends and the snapshot handed in since the last take (waiting up to ``timeout``
        s for one); nothing once closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._snap is not None or self._ends or self._closed,
                                timeout)
            if self._closed:
                return [], None
            ends, snap, self._ends, self._snap = self._ends, self._snap, [], None
            return ends, snap

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._snap, self._ends = None, []
            self._cond.notify_all()


class Forecaster:
    """The forecast thread: ``offer`` hands it a published prediction's snapshot when a forecast
    is due (``ForecastClock``: ``forecast_period``) and listened to (``Publishers
    .wants_forecast``) or a commitment rule is on; it takes the newest (the one it has not
    taken yet is dropped, counted as ``forecast_skipped``), predicts and forecasts it with a
    ``Predictor`` of its own (the worker's is not thread-safe; fed only the samples it has not
    seen), feeds the commitment (``OnlineCommitment``, this thread's alone) and publishes its
    messages, then the forecast (``Publishers.forecast``) for its listeners, unless its model
    was swapped out meanwhile. Counted as ``forecasts``, or ``forecast_errors`` and logged by
    ``error``: a failing forecast never stops the node. The end of a movement (``~/reason``
    rest: ``Publishers.on_rest``) and a model swap (``LatchedClasses.on_latch``) come from the
    executor thread through the ``Inbox`` and release the commitment. When idle it lets go of
    swapped-out models (``active``: the method now)."""

    def __init__(self, publish: Publishers, latched: LatchedClasses, stats: NodeStats,
                 error: Error, active: Callable[[], Method], context: Context,
                 values: dict) -> None:
        self._publish, self._latched, self._stats = publish, latched, stats
        self._error, self._active, self._context = error, active, context
        self._clock = ForecastClock()  # the worker's
        self._slot = Inbox()
        self._predictor = Predictor(max_methods=1)  # this thread's
        self._rule = commitment_rule(values)  # for the next movement (set by the executor)
        self._commitment = OnlineCommitment(self._rule)  # this thread's
        publish.on_rest, latched.on_latch = self._slot.end, lambda: self._slot.end(None)
        self._ends_sent = 0  # ends taken and handled (released if need be), in order
        self._sent = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"{NODE_NAME}_forecast",
                                        daemon=True)
        self._thread.start()

    @property
    def skipped(self) -> int:
        """Snapshots offered but dropped for a newer one before the thread took them."""
        return self._slot.overwritten

    @property
    def rule(self) -> str:
        """The commitment rule of the next movement (its name, or "none")."""
        return NO_RULE if self._rule is None else describe(self._rule)["rule"]

    def configure(self, values: dict) -> None:
        """The node's parameters changed (executor thread): the commitment rule of the next
        movement."""
        self._rule = commitment_rule(values)

    def offer(self, snap: Snapshot, period: float) -> None:
        """After ``snap``'s prediction is out (worker thread): a forecast of it, if due."""
        now = time.monotonic()
        if self._clock.due(now, period) and (self._rule is not None or self._commitment.active
                                             or self._publish.wants_forecast()):
            self._clock.mark(now)
            self._slot.put(snap)

    def _run(self) -> None:
        while not self._stop.is_set():
            ends, snap = self._slot.take(timeout=0.5)
            try:
                try:
                    for movement in ends:  # a movement ended, a model swapped in: released
                        self._send(self._commitment.end(movement))
                finally:  # counted even when a release failed, so that ``release`` returns
                    with self._sent:
                        self._ends_sent += len(ends)
                        self._sent.notify_all()
                if snap is None:  # idle (or closed): let a swapped-out model go
                    self._predictor.retain(self._active())
                    continue
                self._forecast(snap)
            except Exception as exc:  # the prediction is out already; the node goes on
                if self._stop.is_set() or not self._context.ok():
                    return
                self._error("forecast", "forecast_errors", exc)

    def release(self, movement_id: int | None, timeout: float = 1.0) -> bool:
        """End ``movement_id`` (the movement under way: its later forecasts are left out) and
        wait until its commitment, if one stands, is released on ``~/commitment`` (a lifecycle
        node deactivating); False if that took over ``timeout`` s."""
        wanted = self._slot.end(movement_id)
        with self._sent:
            return self._sent.wait_for(lambda: self._ends_sent >= wanted or self._stop.is_set(),
                                       timeout)

    def _forecast(self, snap: Snapshot) -> None:
        prediction = self._predictor.predict(snap)  # this thread's stream, to snap's points
        forecast = self._predictor.forecast(snap)
        if self._latched.current(snap.method.model_.classes):
            self._decide(snap, prediction, forecast)
            if self._publish.wants_forecast():
                self._publish.forecast(snap, forecast, prediction)
            self._stats.add("forecasts")

    def _decide(self, snap: Snapshot, prediction: Prediction, forecast: Forecast) -> None:
        """The commitment's messages of ``snap``'s prediction and its forecast, published."""
        self._commitment.rule = self._rule  # from the next movement on
        model = snap.method.model_
        self._send(self._commitment.update(snap.movement_id, snap.stamp_ns, len(snap.points),
                                           model.rate_hz, model.classes, prediction,
                                           float(forecast.arrival)))

    def _send(self, messages: list[dict]) -> None:
        for message in messages:
            self._publish.commitment(encode(message))
            self._stats.add(COUNTERS[message["state"]])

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
                 error: Error, active: Callable[[], Method], context: Context,
                 values: dict) -> None:
        self._publish, self._latched, self._stats = publish, latched, stats
        self.forecaster = Forecaster(publish, latched, stats, error, active, context, values)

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

    def configure(self, values: dict) -> None:
        """The node's parameters changed (executor thread)."""
        self.forecaster.configure(values)

    def values(self) -> dict:
        """The forecasts' diagnostics values beyond the counters."""
        return {"forecast_skipped": self.forecaster.skipped,
                "commitment_rule": self.forecaster.rule}

    def close(self) -> None:
        self.forecaster.close()
