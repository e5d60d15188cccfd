"""The pieces the node's reliability rests on, without DDS: the slot that absorbs a burst, the
background model builder, the fault log lines, the predictor that lets a swapped-out model go."""

from __future__ import annotations

import gc
import platform
import threading
import time
import weakref

import numpy as np
import pytest

from promp_predictor.core.methods import make_method
from promp_predictor.online.handoff import LatestSlot, Predictor, Snapshot
from promp_predictor.ros.fault_log import FaultLog
from promp_predictor.ros.model_swap import BackgroundBuilder, pin_mmap_threshold


def snap(i: int) -> Snapshot:
    return Snapshot(i, np.zeros((3, 3)), i, None, 0.5)  # type: ignore[arg-type]


class Clock:
    """``time.monotonic`` for the hand-off: it moves only when the test says, so a busy
    machine cannot age a snapshot between two lines."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> Clock:
    from promp_predictor.online import handoff

    fake = Clock()
    monkeypatch.setattr(handoff.time, "monotonic", fake)
    return fake


def test_slot_with_max_wait_keeps_a_fresh_burst_and_drops_stale_snapshots(clock: Clock) -> None:
    slot = LatestSlot(depth=2, max_wait_s=0.05)
    for i in range(10):  # a burst: all fresh, all classified
        slot.put(snap(i))
    assert [slot.take(timeout=0).movement_id for _ in range(10)] == list(range(10))
    assert slot.overwritten == 0
    for i in range(5):
        slot.put(snap(i))
    clock.now += 0.1  # the worker was away: beyond the newest two, stale ones go
    assert [slot.take(timeout=0).movement_id for _ in range(2)] == [3, 4]
    assert slot.overwritten == 3 and slot.take(timeout=0.01) is None
    small = LatestSlot(depth=1, max_wait_s=10.0, capacity=4)  # never more than capacity
    for i in range(6):
        small.put(snap(i))
    assert small.take(timeout=0).movement_id == 2 and small.overwritten == 2
    with pytest.raises(ValueError, match="max_wait_s"):
        LatestSlot(depth=1, max_wait_s=0.0)


def test_slot_turns_latest_wins_when_the_worker_is_saturated(clock: Clock) -> None:
    slot = LatestSlot(depth=2, max_wait_s=10.0, capacity=1000, window_s=0.05)
    assert slot.take(timeout=0) is None  # caught up
    for i in range(100):
        slot.put(snap(i))
    assert slot.take(timeout=0).movement_id == 0 and not slot.saturated
    clock.now += 0.06  # behind for longer than window_s: saturated
    assert slot.saturated
    assert slot.take(timeout=0).movement_id == 98  # the newest two only
    assert slot.overwritten == 97
    assert slot.take(timeout=0).movement_id == 99
    assert slot.take(timeout=0) is None and not slot.saturated  # caught up again


def test_builder_builds_the_newest_request_and_reports_errors() -> None:
    done: list[tuple[object, object, object]] = []
    gate, started = threading.Event(), threading.Event()

    def build(job: int) -> int:
        started.set()
        gate.wait(30.0)
        if job < 0:
            raise ValueError("bad job")
        return job * 10

    builder = BackgroundBuilder(build, lambda j, r, e: done.append((j, r, e)))
    try:
        builder.request(1)
        assert started.wait(30.0)  # 1 is being built; 2 and 3 wait, 3 replaces 2
        builder.request(2)
        builder.request(3)
        gate.set()
        deadline = time.monotonic() + 30.0
        while (len(done) < 2 or not builder.idle) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert [(j, r) for j, r, _ in done] == [(1, 10), (3, 30)]
        builder.request(-1)
        while len(done) < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        job, result, error = done[-1]
        assert job == -1 and result is None and isinstance(error, ValueError)
    finally:
        builder.close()


def test_fault_log_one_line_per_outage_and_throttled_counters() -> None:
    log = FaultLog("/promp_predictor/pose", throttle_s=10.0)
    assert log.update(0.0, {"received": 0}) == []  # not started yet: no outage
    assert log.update(1.0, {"received": 100}) == []
    lines = log.update(2.5, {"received": 100})
    assert len(lines) == 1 and "no pose on /promp_predictor/pose" in lines[0]
    assert log.update(3.5, {"received": 100}) == []  # still out: said once
    lines = log.update(4.5, {"received": 150})
    assert len(lines) == 1 and "again after" in lines[0]
    lines = log.update(5.0, {"received": 250, "slot_overwrites": 7, "overlong_resets": 1})
    assert len(lines) == 2 and "7 pose(s) left unclassified" in lines[0]
    assert "cut at max_points" in lines[1]
    assert log.update(6.0, {"received": 350, "slot_overwrites": 9, "overlong_resets": 1}) == []
    lines = log.update(15.5, {"received": 450, "slot_overwrites": 12, "overlong_resets": 1})
    assert len(lines) == 1 and "5 pose(s)" in lines[0] and "12 so far" in lines[0]
    late = FaultLog("/x")  # a burst before the first diagnostics tick is still logged
    assert "3 pose(s) left unclassified" in late.update(1.0, {"received": 9,
                                                               "slot_overwrites": 3})[0]


def test_predictor_retain_lets_a_swapped_out_model_go(table_model) -> None:
    old, new = make_method("default", table_model), make_method("default", table_model)
    predictor = Predictor(max_methods=1)
    points = np.cumsum(np.full((20, 3), 0.01), axis=0)
    predictor.predict(Snapshot(0, points, 1, old, 0.5))
    gone = weakref.ref(old)
    predictor.retain(new)
    del old
    gc.collect()
    assert gone() is None
    predictor.predict(Snapshot(0, points, 1, new, 0.5))
    predictor.retain(new)  # the active one's stream stays
    assert len(predictor._entries) == 1


def test_pin_mmap_threshold_with_glibc() -> None:
    if platform.libc_ver()[0] != "glibc":
        pytest.skip(f"not glibc ({platform.libc_ver()}): the call is a no-op there")
    assert pin_mmap_threshold() is True

