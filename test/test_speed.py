"""The pieces of the node's speed (issue 24), without DDS: the predictor that answers a pose
bringing no new sample with the last prediction, the slot as the node sets it up (the newest pose
when behind), the throttle decided before a log line is made, the incremental path term."""

from __future__ import annotations

import time

import numpy as np
import pytest

from promp_predictor.core import MovementModel, demo_model_path, make_method, synth
from promp_predictor.core.paths import PathRecorder
from promp_predictor.online import LatestSlot, Predictor, Snapshot
from promp_predictor.ros.fault_log import Throttle


@pytest.fixture(scope="module")
def demo() -> MovementModel:
    return MovementModel.load(demo_model_path())


def test_a_snapshot_without_new_samples_gets_the_last_prediction(demo: MovementModel) -> None:
    method = make_method("default", demo)
    x = synth.table_movement(np.random.default_rng(0), "Box", "anna").xyz
    predictor = Predictor()
    first = predictor.predict(Snapshot(1, x[:30], 1, method, 0.5))
    assert predictor.predict(Snapshot(1, x[:30], 2, method, 0.5)) is first  # no new sample
    other = predictor.predict(Snapshot(1, x[:30], 3, method, 0.99))  # another threshold
    assert other is not first and np.array_equal(other.proba, first.proba)
    grown = predictor.predict(Snapshot(1, x[:31], 4, method, 0.99))
    fresh = Predictor().predict(Snapshot(1, x[:31], 4, method, 0.99))
    assert grown is not other and np.array_equal(grown.proba, fresh.proba)
    assert np.array_equal(grown.path, fresh.path) and grown.label == fresh.label


def test_the_node_slot_answers_the_newest_when_behind() -> None:
    from promp_predictor.ros.bring_up import (
        PENDING_SNAPSHOTS,
        SNAPSHOT_CAPACITY,
        SNAPSHOT_MAX_WAIT_S,
    )

    slot = LatestSlot(PENDING_SNAPSHOTS, SNAPSHOT_MAX_WAIT_S, SNAPSHOT_CAPACITY)
    snaps = [Snapshot(i, np.zeros((3, 3)), i, None, 0.5) for i in range(20)]  # type: ignore
    for s in snaps[:5]:  # fresh: each is answered
        slot.put(s)
    assert [slot.take(timeout=0).stamp_ns for _ in range(5)] == [0, 1, 2, 3, 4]
    for s in snaps[5:]:
        slot.put(s)
    time.sleep(3 * SNAPSHOT_MAX_WAIT_S)  # the worker was away: only the newest are worth it
    assert [slot.take(timeout=0).stamp_ns for _ in range(PENDING_SNAPSHOTS)] == [18, 19][
        -PENDING_SNAPSHOTS:]
    assert slot.overwritten == 15 - PENDING_SNAPSHOTS and slot.take(timeout=0) is None


def test_throttle_decides_before_the_line_is_made() -> None:
    throttle = Throttle(2.0)
    assert throttle.due("rejected", 10.0) and not throttle.due("rejected", 11.9)
    assert throttle.due("time_reset", 11.9)  # each kind on its own
    assert throttle.due("rejected", 12.0) and not throttle.due("rejected", 13.0)


def test_path_distances_are_incremental_and_the_same(demo: MovementModel) -> None:
    x = synth.table_movement(np.random.default_rng(1), "LT", "ben").xyz
    index, live = demo.paths, PathRecorder(demo.rate_hz)
    for i in range(len(x)):
        live.extend(x[i:i + 1])
        got = index.distances(live)
        if live.size > 1:
            assert index.distances(live) is got  # the record has not grown: the same result
            live.distances_cache = None  # computed again from the record
            again = index.distances(live)
            assert np.array_equal(got, again) and not got.flags.writeable
