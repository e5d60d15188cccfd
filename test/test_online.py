"""Tests of the ROS-free online path (segmenter, handoff, pipeline, param_file)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core import MovementModel, make_method, synth
from promp_predictor.core.params import DEFAULT_PARAMS
from promp_predictor.online import (
    LatestSlot,
    Predictor,
    Snapshot,
    load_params,
    online_report,
    run_stream,
)
from promp_predictor.online.segmenter import (
    REJECTIONS,
    Segmenter,
    SegmenterConfig,
    segmenter_config,
)
from promp_predictor.recordings import bagfile, stream_bag

S0 = bagfile.STAMP0_NS
DT = 10_000_000  # 100 Hz in ns
REST = np.array(synth.START)


def stamps(n: int, start: int = S0) -> list[int]:
    return [start + i * DT for i in range(n)]


def still(rng: np.random.Generator, n: int, at: np.ndarray = REST,
          radius: float = 0.002) -> np.ndarray:
    """A still hand: points uniformly within ``radius`` of ``at``."""
    d = rng.normal(size=(n, 3))
    d *= (radius * rng.random((n, 1)) ** (1 / 3)) / np.linalg.norm(d, axis=1, keepdims=True)
    return at + d


def reach(seed: int = 0, label: str = "BC") -> tuple[np.ndarray, int]:
    """Rest (1 s), one table movement, hold (1 s); and the index of the true onset."""
    rng = np.random.default_rng(seed)
    move = synth.table_movement(rng, label, "anna", noise_m=0.0).xyz
    move = move - move[0] + REST
    before, after = still(rng, 100, REST, 0.001), still(rng, 100, move[-1], 0.001)
    return np.concatenate([before, move, after]), len(before)


def push_all(seg: Segmenter, ts, xs, frame: str = "world") -> list[str | None]:
    return [seg.push(t, frame, x) for t, x in zip(ts, xs)]


def state(seg: Segmenter) -> tuple:
    counts = {k: v for k, v in seg.counts.items() if k not in REJECTIONS}
    return (seg.movement_id, seg.last_stamp_ns, seg.ready, np.array(seg.points()), counts)


def same_state(a: tuple, b: tuple) -> bool:
    return a[:3] == b[:3] and np.array_equal(a[3], b[3]) and a[4] == b[4]


@pytest.fixture(scope="module")
def model() -> MovementModel:
    return MovementModel.from_movements(synth.table_set(0, dict.fromkeys(synth.TABLE_LABELS, 30)))


# ----- segmentation -----
def test_still_hand_resets_and_never_becomes_ready() -> None:
    rng = np.random.default_rng(1)
    seg = Segmenter()
    for i, (t, x) in enumerate(zip(stamps(500), still(rng, 500))):
        assert seg.push(t, "world", x) is None
        assert not seg.ready
        if i >= 30:  # once the window spans reset_time, one or two points are left
            assert len(seg.points()) <= 2
    assert seg.counts["accepted"] == 500
    assert seg.movement_id <= 1  # rest restarts do not make new movements


def test_movement_starts_at_its_onset() -> None:
    xyz, onset = reach()
    end = onset + int(np.argmax(np.linalg.norm(xyz[onset:] - xyz[-1], axis=1) < 1e-2)) + 5
    seg = Segmenter()
    first_ready, ids = None, set()
    for i, (t, x) in enumerate(zip(stamps(len(xyz)), xyz)):
        seg.push(t, "world", x)
        if seg.ready:
            first_ready = i if first_ready is None else first_ready
            ids.add(seg.movement_id)
        if i == end:
            at_end = seg.points()
    # grid points coincide with the 100 Hz poses: the first point is one of the poses
    start = int(np.flatnonzero(np.all(xyz == at_end[0], axis=1))[0])
    left = onset + int(np.argmax(np.linalg.norm(xyz[onset:] - REST, axis=1) > 0.01))
    assert onset <= start <= left + 2  # where the hand left the rest position
    assert np.linalg.norm(at_end[0] - xyz[onset]) <= 0.012
    assert first_ready <= left + 3  # predictions start as soon as the hand has left
    np.testing.assert_array_equal(at_end, xyz[start:end + 1])
    assert len(ids) <= 8  # a few onset corrections at the start, then one movement
    assert not seg.ready  # the hold at the end is rest again


def test_dropped_frames_are_filled_not_reset() -> None:
    xyz, onset = reach()
    ts = stamps(len(xyz))
    drop = range(onset + 40, onset + 50)  # 10 missing samples mid-movement
    keep = [i for i in range(len(xyz)) if i not in drop]
    seg = Segmenter()
    ids = []
    for i in keep:
        seg.push(ts[i], "world", xyz[i])
        if onset + 20 <= i <= onset + 80:
            ids.append(seg.movement_id)
            if i == onset + 80:
                pts = seg.points()
    assert len(set(ids)) == 1
    assert seg.counts["gaps_filled"] == 10
    assert seg.counts["gap_resets"] == 0
    ref = Segmenter()
    for i in range(onset + 81):
        ref.push(ts[i], "world", xyz[i])
    n = len(ref.points())
    assert len(pts) == n  # one sample per 10 ms, the gap included
    a, b = onset + 39, onset + 50
    w = (np.arange(1, 11) / 11)[:, None]
    np.testing.assert_allclose(pts[n - 41:n - 31], xyz[a] + w * (xyz[b] - xyz[a]), atol=1e-12)
    np.testing.assert_array_equal(pts[n - 31:], ref.points()[n - 31:])
    np.testing.assert_array_equal(pts[:n - 41], ref.points()[:n - 41])


def test_the_stamp_rate_is_the_sensors_whatever_the_gaps_and_resets() -> None:
    """The median interval between accepted stamps: 20 Hz poses with a dropped frame, a long
    gap and a time reset (a bag played again) in between still read 20 Hz; too few, unknown."""
    xyz, _ = reach()
    seg = Segmenter()
    ts = stamps(len(xyz))[::5]  # 20 Hz
    push_all(seg, ts[:10], xyz[::5][:10])
    assert seg.frame_rate_hz is None  # 9 intervals: too few to tell
    push_all(seg, ts[11:40], xyz[::5][11:40])  # one frame dropped
    seg.push(ts[39] + 2_000_000_000, "world", xyz[::5][40])  # a gap of 2 s
    push_all(seg, ts[:20], xyz[::5][:20])  # time reset: played again
    assert seg.counts["gap_resets"] == 1 and seg.counts["time_resets"] == 1
    assert seg.frame_rate_hz == pytest.approx(20.0)
    # Gaps and resets are left out however many: a pose every 0.6 s (each a gap) adds nothing.
    for k in range(80):
        seg.push(ts[19] + (k + 1) * 600_000_000, "world", xyz[0])
    assert seg.counts["gap_resets"] == 81 and seg.frame_rate_hz == pytest.approx(20.0)
    # The window is the last 64 intervals: the same hand at 50 Hz reads 50 Hz after them.
    last = ts[19] + 80 * 600_000_000
    push_all(seg, [last + 20_000_000 * (k + 1) for k in range(70)], [xyz[0]] * 70)
    assert seg.frame_rate_hz == pytest.approx(50.0)
    seg.reconfigure(seg.config)
    assert seg.frame_rate_hz is None


def test_long_gap_starts_a_new_movement() -> None:
    xyz, onset = reach()
    ts = stamps(len(xyz))
    seg = Segmenter()
    push_all(seg, ts[:onset + 40], xyz[:onset + 40])
    assert seg.ready
    before = seg.movement_id
    gap = 60  # 0.6 s > max_gap
    assert seg.push(ts[onset + 40 + gap], "world", xyz[onset + 40 + gap]) is None
    assert seg.counts["gap_resets"] == 1
    assert seg.movement_id == before + 1
    assert len(seg.points()) == 1 and not seg.ready


def test_timing_uses_header_stamps_only(monkeypatch: pytest.MonkeyPatch) -> None:
    xyz, _ = reach(3)
    ts = stamps(len(xyz))
    ref = Segmenter()
    ref_states = []
    for t, x in zip(ts, xyz):
        ref.push(t, "world", x)
        ref_states.append(state(ref))
    clock = iter(np.random.default_rng(0).uniform(0, 1e6, 100_000))
    for name in ("time", "monotonic", "perf_counter", "monotonic_ns", "time_ns"):
        monkeypatch.setattr(time, name, lambda: next(clock))
    seg = Segmenter()
    for (t, x), expected in zip(zip(ts, xyz), ref_states):
        seg.push(t, "world", x)
        assert same_state(state(seg), expected)


# ----- validation -----
BAD = {
    "nonfinite": lambda t, x: (t, "world", [np.nan, 0.0, 0.0]),
    "stamp_zero": lambda t, x: (0, "world", x),
    "stamp_duplicate": lambda t, x: (t - DT, "world", x),
    "stamp_backwards": lambda t, x: (t - 5 * DT, "world", x),
    "frame_id": lambda t, x: (t, "camera", x),
    "jump": lambda t, x: (t, "world", x + np.array([0.5, 0.0, 0.0])),
}


@pytest.mark.parametrize("reason", [*BAD, "inf"])
def test_each_rejection_is_counted_and_leaves_state(reason: str) -> None:
    xyz, onset = reach()
    ts = stamps(len(xyz))
    n = onset + 30
    seg, ref = Segmenter(), Segmenter()
    push_all(seg, ts[:n], xyz[:n])
    push_all(ref, ts[:n], xyz[:n])
    before = state(seg)
    if reason == "inf":
        bad, reason = (ts[n], "world", [0.0, np.inf, 0.0]), "nonfinite"
    else:
        bad = BAD[reason](ts[n], xyz[n - 1])
    assert seg.push(*bad) == reason
    assert seg.counts[reason] == 1
    assert sum(seg.counts[r] for r in REJECTIONS) == 1
    assert same_state(state(seg), before)
    push_all(seg, ts[n:n + 20], xyz[n:n + 20])
    push_all(ref, ts[n:n + 20], xyz[n:n + 20])
    assert same_state(state(seg), state(ref))


def test_a_wild_first_pose_holds_the_stream_up_for_max_gap_at_most() -> None:
    xyz, _ = reach()
    ts = stamps(len(xyz))
    seg = Segmenter()  # max_gap 0.5 s, poses every DT
    assert seg.push(ts[0] - DT, "world", [1e12, 0.0, 0.0]) is None  # nothing to check it by
    reasons = [seg.push(t, "world", x) for t, x in zip(ts, xyz)]
    gap = round(seg.config.max_gap * 1e9 / DT)
    assert set(reasons[:gap]) == {"jump"}  # within max_gap of the wild pose
    assert set(reasons[gap:]) == {None} and seg.counts["gap_resets"] == 1
    assert np.abs(seg.points()).max() < 10.0  # the new movement holds good poses only


def test_expected_frame_from_config() -> None:
    seg = Segmenter(SegmenterConfig(frame_id="world"))
    assert seg.push(S0, "other", [0.0, 0.0, 0.0]) == "frame_id"
    assert seg.push(S0, "world", [0.0, 0.0, 0.0]) is None


def test_overlong_movement_is_reset() -> None:
    seg = Segmenter(SegmenterConfig(max_points=50))
    xs = REST + np.outer(np.arange(120), [0.005, 0.0, 0.0])  # steady 0.5 m/s, never still
    push_all(seg, stamps(120), xs)
    assert seg.counts["overlong_resets"] == 2
    assert len(seg.points()) <= 50


# ----- snapshots and hand-off -----
def test_snapshot_views_are_immutable_and_survive_growth() -> None:
    seg = Segmenter(SegmenterConfig(reset_time=60.0))  # no rest resets here
    xs = REST + np.outer(np.arange(1000), [0.001, 0.0005, 0.0])
    ts = stamps(1000)
    push_all(seg, ts[:10], xs[:10])
    early = seg.points()
    copy = early.copy()
    with pytest.raises(ValueError):
        early[0, 0] = 1.0
    push_all(seg, ts[10:], xs[10:])  # the buffer grows several times
    late = seg.points()
    assert len(late) == 1000 and not late.flags.writeable
    np.testing.assert_array_equal(early, copy)
    np.testing.assert_array_equal(late[:10], copy)
    # a restart (long gap) leaves the old views alone too
    seg.push(ts[-1] + 10**9, "world", xs[0])
    np.testing.assert_array_equal(late, xs)
    assert len(seg.points()) == 1


def snap(i: int) -> Snapshot:
    return Snapshot(i, np.zeros((3, 3)), i, None, 0.5)  # type: ignore[arg-type]


def test_latest_slot_keeps_the_newest() -> None:
    slot = LatestSlot()
    assert slot.take(timeout=0.01) is None
    for i in range(3):
        slot.put(snap(i))
    assert slot.take().movement_id == 2
    assert slot.overwritten == 2
    assert slot.take(timeout=0.01) is None
    slot.put(snap(7))
    assert slot.take(timeout=0).movement_id == 7
    assert slot.overwritten == 2


def test_latest_slot_of_depth_two_keeps_the_two_newest_in_order() -> None:
    slot = LatestSlot(depth=2)
    slot.put(snap(0))
    slot.put(snap(1))
    assert [slot.take(timeout=0).movement_id, slot.take(timeout=0).movement_id] == [0, 1]
    assert slot.overwritten == 0 and slot.take(timeout=0.01) is None
    for i in range(5):
        slot.put(snap(i))
    assert [slot.take(timeout=0).movement_id, slot.take(timeout=0).movement_id] == [3, 4]
    assert slot.overwritten == 3
    with pytest.raises(ValueError, match="depth"):
        LatestSlot(depth=0)


def test_latest_slot_close_unblocks_take() -> None:
    slot = LatestSlot()
    got = []
    worker = threading.Thread(target=lambda: got.append(slot.take()))
    worker.start()
    time.sleep(0.05)
    slot.close()
    worker.join(timeout=2.0)
    assert not worker.is_alive() and got == [None]
    slot.put(snap(1))
    assert slot.take(timeout=0.01) is None


def test_a_put_with_handoff_returns_once_the_waiting_worker_has_taken_it() -> None:
    """``handoff_s``: with a worker waiting in ``take``, ``put`` returns only once it has taken
    the snapshot (nothing is left to take); with none waiting, ``put`` does not wait."""
    slot = LatestSlot()
    put = threading.Thread(target=slot.put, args=(snap(1), 600.0))
    put.start()
    put.join(timeout=60.0)
    assert not put.is_alive()  # nobody waiting: no wait
    assert slot.take(timeout=0).movement_id == 1
    got: list = []
    worker = threading.Thread(target=lambda: got.append(slot.take(timeout=600.0)))
    worker.start()
    deadline = time.monotonic() + 60.0
    while not slot.worker_waiting:
        assert time.monotonic() < deadline, "the worker never waited"
        time.sleep(0.001)
    slot.put(snap(2), 600.0)
    assert slot.take(timeout=0) is None  # the worker took it before put returned
    worker.join(timeout=60.0)
    assert [s.movement_id for s in got] == [2] and not slot.worker_waiting


# ----- prediction -----
@pytest.mark.parametrize("name", ["default", "euclidean"])
def test_predictor_matches_predict_one(model: MovementModel, name: str) -> None:
    stream = synth.continuous_stream(5, 1)
    method = make_method(name, model)
    calls = []
    new_stream = method.new_stream
    method.new_stream = lambda: calls.append(1) or new_stream()  # type: ignore[method-assign]
    ref = make_method(name, model, threshold=0.6)
    seg, predictor, ids = Segmenter(), Predictor(), set()
    for t, x in zip(stream.t[:700], stream.xyz[:700]):
        if seg.push(S0 + round(t * 1e9), "world", x) is not None or not seg.ready:
            continue
        s = Snapshot(seg.movement_id, seg.points(), seg.last_stamp_ns, method, 0.6)
        ids.add(s.movement_id)
        got = predictor.predict(s)
        want = ref.predict_one(s.points)
        np.testing.assert_array_equal(got.proba, want.proba)
        assert got.label == want.label
        np.testing.assert_array_equal(got.goal, want.goal)
    assert len(ids) >= 2
    assert len(calls) == len(ids)  # one stream per movement, fed incrementally


def test_run_stream_predicts_every_movement(model: MovementModel) -> None:
    stream = synth.continuous_stream(0, 2)
    poses = [(S0 + round(t * 1e9), "world", x) for t, x in zip(stream.t, stream.xyz)]
    segments = [(S0 + round(a * 1e9), S0 + round(b * 1e9), lab) for a, b, lab in stream.segments]
    method = make_method("default", model)
    predictions, seg = run_stream(poses, method, SegmenterConfig(), 0.8)
    assert seg.counts["accepted"] == len(poses)
    assert seg.counts["gaps_filled"] > 0 and seg.counts["gap_resets"] == 0
    for onset, end, _ in segments:
        assert any(onset <= p.stamp_ns <= end for p in predictions)
    report = online_report(model.classes, segments,
                           [(p.stamp_ns, p.prediction.label) for p in predictions])
    assert report["movements"] == 8
    assert report["last_correct"]["all"] >= 0.75
    again, _ = run_stream(poses, make_method("default", model), SegmenterConfig(), 0.8)
    assert [(p.stamp_ns, p.movement_id, p.prediction.label) for p in again] == \
        [(p.stamp_ns, p.movement_id, p.prediction.label) for p in predictions]


# ----- parameters and bags -----
def test_load_params(tmp_path: Path) -> None:
    path = tmp_path / "params.yaml"
    path.write_text("/**:\n  ros__parameters:\n    threshold: 0.5\n    min_points: 4\n"
                    "promp_predictor:\n  ros__parameters:\n    threshold: 0.7\n"
                    "    model_path: m.npz\n")
    params = load_params(path)
    assert params["threshold"] == 0.7 and params["min_points"] == 4
    assert params["model_path"] == "m.npz" and params["reset_time"] == 0.3
    assert load_params(None) == DEFAULT_PARAMS
    assert load_params(path, "other")["threshold"] == 0.5
    path.write_text("promp_predictor:\n  ros__parameters:\n    use_sim_time: false\n"
                    "    threshold: 0.6\n")  # ROS's own, as the node takes it
    assert load_params(path) == {**DEFAULT_PARAMS, "threshold": 0.6}
    config = segmenter_config(params, 120.0)
    assert config.rate_hz == 120.0 and config.min_points == 4
    # ROS's wildcards reach the node too, and a later entry wins over an earlier one
    path.write_text("promp_predictor:\n  ros__parameters:\n    threshold: 0.7\n"
                    "/**/promp_predictor:\n  ros__parameters:\n    min_points: 7\n"
                    "/*:\n  ros__parameters:\n    threshold: 0.55\n")
    params = load_params(path)
    assert params["threshold"] == 0.55 and params["min_points"] == 7


@pytest.mark.parametrize("text, message", [
    ("promp_predictor: [unclosed", "not valid YAML"),
    ("promp_predictor:\n  ros__parameters:\n    treshold: 0.5\n", "unknown parameter"),
    ("promp_predictor:\n  ros__parameters:\n    min_points: 2.5\n", "min_points"),
    ("promp_predictor:\n  threshold: 0.5\n", "ros__parameters"),
    # what the node would refuse, as ROS reads it: an integer for a double
    ("promp_predictor:\n  ros__parameters:\n    max_gap: 1\n",
     r"max_gap must be written with a decimal point \(1.0\)"),
    # and what ROS would not give the node at all: another node's entry, or a typo
    ("/left/promp_predictor:\n  ros__parameters:\n    threshold: 0.9\n",
     "no entry for node 'promp_predictor' \\(the file has '/left/promp_predictor'\\)"),
    ("promp_predicter:\n  ros__parameters:\n    threshold: 0.9\n", "no entry for node"),
    ("promp_predictor:\n  ros__parameters:\n    threshold: 0.9\n    threshold: 0.5\n",
     "key 'threshold' given twice"),
])
def test_load_params_errors_name_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as err:
        load_params(path)
    assert str(path) in str(err.value)


def test_stream_bag(tmp_path: Path, model: MovementModel) -> None:
    bag = tmp_path / "session"
    bagfile.synth_bag(bag, 2, 1)
    model_path = tmp_path / "model.npz"
    model.save(model_path)
    report = stream_bag(bag, model_path, {"method": "euclidean", "threshold": 0.0})
    assert report["movements"] == 4 and report["predictions"] > 0
    assert report["method"] == "euclidean" and report["counts"]["accepted"] > 0
    assert report["latency_ms"]["p50"] is not None
    json.dumps(report, allow_nan=False)
    with pytest.raises(ValueError, match="unknown parameter"):
        stream_bag(bag, model_path, {"speed": 1})


def test_the_snapshot_threshold_decides_without_writing_the_method(model: MovementModel) -> None:
    method = make_method("default", model, threshold=0.3)
    seg, predictor = Segmenter(), Predictor()
    stream = synth.continuous_stream(5, 1)
    labels: dict[float, list] = {0.0: [], 1.0: []}
    for t, x in zip(stream.t[:400], stream.xyz[:400]):
        if seg.push(S0 + round(t * 1e9), "world", x) is not None or not seg.ready:
            continue
        for threshold, got in labels.items():
            snap = Snapshot(seg.movement_id, seg.points(), seg.last_stamp_ns, method, threshold)
            prediction = predictor.predict(snap)
            got.append(prediction.label)
            assert (prediction.label is None) == (prediction.proba.max() < threshold)
    assert method.threshold == 0.3  # the shared method was never written
    assert labels[0.0] and None not in labels[0.0] and None in labels[1.0]
    with pytest.raises(ValueError, match="threshold"):
        predictor.predict(Snapshot(seg.movement_id, seg.points(), 1, method, 1.5))


def test_reconfigure_in_place_keeps_counts_and_unique_ids() -> None:
    xyz, _ = reach()
    seg = Segmenter()
    ids = set()
    for t, x in zip(stamps(len(xyz)), xyz):
        seg.push(t, "world", x)
        ids.add(seg.movement_id)
    accepted = seg.counts["accepted"]
    seg.reconfigure(SegmenterConfig(reset_time=0.4, min_points=5))
    assert seg.config.min_points == 5 and not seg.ready
    assert seg.counts["accepted"] == accepted  # the counters carry on
    later = set()
    for t, x in zip(stamps(len(xyz), start=S0), xyz):  # any stamp again, as at start-up
        assert seg.push(t, "world", x) is None
        later.add(seg.movement_id)
    assert ids.isdisjoint(later)
