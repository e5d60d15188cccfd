"""Stamps that go back in time (issue 10, "Time"): a bag played twice or looped, a clock set
back. A step back of more than ``max_gap`` is a time reset, not a rejection storm; the same
recording gives the same predictions on every pass."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rosbags.rosbag2 import Writer

from promp_predictor.cli import main
from promp_predictor.constants import NS
from promp_predictor.core import synth
from promp_predictor.core.methods import make_method
from promp_predictor.core.model_loading import load_model
from promp_predictor.online.pipeline import run_stream
from promp_predictor.online.segmenter import REJECTIONS, Segmenter, SegmenterConfig
from promp_predictor.recordings import bagfile

REPO = Path(__file__).resolve().parents[1]
DEMO_BAG = REPO / "bags" / "demo"
S0 = bagfile.STAMP0_NS


def recording(n: int) -> list[tuple[int, str, np.ndarray]]:
    """The first ``n`` poses of a continuous synthetic recording (with dropped frames)."""
    rec = synth.continuous_stream(0, 2)
    return [(S0 + round(t * NS), "world", x) for t, x in zip(rec.t[:n], rec.xyz[:n])]


def comparable(predictions) -> list[tuple]:
    """What a pass published: stamp, points used, label, probabilities and goal."""
    return [(o.stamp_ns, o.n_points, o.prediction.label, o.prediction.proba.tolist(),
             o.prediction.goal.tolist()) for o in predictions]


def test_same_poses_twice_is_one_time_reset_and_the_same_predictions() -> None:
    poses = recording(1000)
    model = load_model(None)[1]
    once, _ = run_stream(poses, make_method("default", model), SegmenterConfig(), 0.8)
    twice, seg = run_stream(poses + poses, make_method("default", model), SegmenterConfig(), 0.8)
    assert sum(seg.counts[r] for r in REJECTIONS) == 0, seg.counts
    assert seg.counts["time_resets"] == 1
    assert seg.counts["accepted"] == 2000 and seg.counts["gap_resets"] == 0
    assert once and comparable(twice[:len(once)]) == comparable(once)
    assert comparable(twice[len(once):]) == comparable(once)
    assert twice[len(once)].movement_id > twice[len(once) - 1].movement_id  # a new movement
    first_ids = {o.movement_id for o in once}
    assert first_ids.isdisjoint({o.movement_id for o in twice[len(once):]})


@pytest.mark.parametrize("step_back_s, reason", [(0.005, "stamp_backwards"),
                                                 (0.5, "stamp_backwards"),
                                                 (0.0, "stamp_duplicate")])
def test_small_steps_back_are_still_rejected(step_back_s: float, reason: str) -> None:
    seg = Segmenter()
    poses = recording(200)
    for stamp, frame, xyz in poses:
        assert seg.push(stamp, frame, xyz) is None
    last = poses[-1][0]
    assert seg.push(last - round(step_back_s * NS), "world", poses[-1][2]) == reason
    assert seg.counts[reason] == 1 and seg.counts["time_resets"] == 0


def test_a_step_back_beyond_max_gap_starts_a_movement_there() -> None:
    seg = Segmenter(SegmenterConfig(max_gap=0.5))
    poses = recording(200)
    for stamp, frame, xyz in poses:
        seg.push(stamp, frame, xyz)
    back = poses[-1][0] - round(0.51 * NS)
    far = poses[-1][2] + np.array([1.0, 0.0, 0.0])  # no jump check across a reset
    assert seg.push(back, "world", far) is None
    assert seg.counts["time_resets"] == 1 and seg.last_stamp_ns == back
    np.testing.assert_array_equal(seg.points(), [far])
    assert not seg.ready  # as after a long gap: reset_time of stream is needed again


def test_a_forward_jump_of_hours_is_a_gap_reset() -> None:
    seg = Segmenter()
    poses = recording(200)
    for stamp, frame, xyz in poses:
        seg.push(stamp, frame, xyz)
    assert seg.push(poses[-1][0] + 3 * 3600 * NS, "world", poses[-1][2]) is None
    assert seg.counts["gap_resets"] == 1 and seg.counts["time_resets"] == 0


def write_looped_bag(src: Path, dst: Path) -> bagfile.BagData:
    """``src``'s poses twice in a row, as ``ros2 bag play`` twice would record them: the same
    header stamps again, later bag (receive) times."""
    bag = bagfile.read_bag(src)
    span = bag.poses[-1].stamp_ns - bag.poses[0].stamp_ns + NS
    with Writer(dst, version=9) as writer:
        conn = writer.add_connection(bagfile.POSE_TOPIC, bagfile.POSE_TYPE,
                                     typestore=bagfile.typestore())
        for lap in range(2):
            for record in bag.poses:
                writer.write(conn, record.stamp_ns + lap * span, record.raw)
    return bag


@pytest.mark.skipif(not DEMO_BAG.exists(), reason="no bags/demo in this tree")
def test_stream_of_the_shipped_bag_looped_gives_the_same_predictions(
        tmp_path: Path) -> None:
    looped = tmp_path / "looped"
    original = write_looped_bag(DEMO_BAG, looped)
    bag = bagfile.read_bag(looped)
    n = len(original.poses)
    assert len(bag.poses) == 2 * n and bag.poses[n].stamp_ns == bag.poses[0].stamp_ns
    assert bag.poses[n].bag_ns > bag.poses[n - 1].bag_ns  # in recorded order, not by stamp
    model = load_model(None)[1]
    poses = [(p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses]
    predictions, seg = run_stream(poses, make_method("default", model), SegmenterConfig(), 0.8)
    assert seg.counts["time_resets"] == 1
    assert sum(seg.counts[r] for r in REJECTIONS) == 0
    stamps = [o.stamp_ns for o in predictions]
    half = next(i for i in range(1, len(stamps)) if stamps[i] < stamps[i - 1])  # 2nd pass
    assert comparable(predictions[:half]) == comparable(predictions[half:])

    out = tmp_path / "looped.json"
    assert main(["stream", str(looped), "--json", str(out)]) == 0
    counts = json.loads(out.read_text())["counts"]
    assert counts["time_resets"] == 1 and counts["accepted"] == 2 * n
    assert all(counts[r] == 0 for r in REJECTIONS)


def stream_json(bag: Path, out: Path) -> dict:
    assert main(["stream", str(bag), "--json", str(out), "--quiet"]) == 0
    return json.loads(out.read_text())


@pytest.mark.skipif(not DEMO_BAG.exists(), reason="no bags/demo in this tree")
def test_label_of_a_looped_recording_is_scored_pass_by_pass(tmp_path: Path) -> None:
    """``label`` of the shipped bag looped, then ``stream`` and ``extract`` of what it wrote:
    each pass's movements on their own, twice what one pass gives. (Before, the second pass's
    ground truth overlapped the first's in stamp time and ``stream`` refused the bag.)"""
    looped = tmp_path / "looped"
    write_looped_bag(DEMO_BAG, looped)
    labelled = {}
    for name, src in (("once", DEMO_BAG), ("looped", looped)):
        labelled[name] = tmp_path / f"{name}_labelled"
        assert main(["label", str(src), "--model", load_model(None)[0],
                     "-o", str(labelled[name]), "--quiet"]) == 0
    once = stream_json(labelled["once"], tmp_path / "once.json")
    twice = stream_json(labelled["looped"], tmp_path / "looped.json")
    assert once["movements"] > 0 and twice["movements"] == 2 * once["movements"]
    assert twice["predictions"] == 2 * once["predictions"]
    assert twice["first_correct"] == once["first_correct"]
    assert twice["last_correct"] == once["last_correct"]
    assert twice["decision_fraction"] == pytest.approx(once["decision_fraction"])
    assert twice["confusion"] == {a: {c: 2 * n for c, n in row.items()}
                                  for a, row in once["confusion"].items()}
    assert twice["counts"]["time_resets"] == 1
    dataset = {}
    for name, bag in labelled.items():
        dataset[name] = tmp_path / f"{name}_dataset"
        assert main(["extract", str(bag), "-o", str(dataset[name]), "--person", "dmitri",
                     "--quiet"]) == 0
    files = {name: sorted(p.relative_to(d) for p in d.rglob("*.csv"))
             for name, d in dataset.items()}
    assert len(files["looped"]) == 2 * len(files["once"]) > 0
    first = {f: (dataset["once"] / f).read_text() for f in files["once"]}
    assert all((dataset["looped"] / f).read_text() == text for f, text in first.items())


@pytest.mark.skipif(not DEMO_BAG.exists(), reason="no bags/demo in this tree")
def test_label_of_a_looped_recording_with_a_zero_stamp_reads_back_alike(
        tmp_path: Path) -> None:
    """The looped demo bag with one pose of zero stamp in it: ``label`` lays its passes end to
    end by the span that ``stream`` and ``extract`` read them with (``passes.timeline_span``;
    the zero stamp made label's span 1.7e18 ns and half the movements unscored)."""
    import dataclasses

    looped = tmp_path / "looped"
    write_looped_bag(DEMO_BAG, looped)
    bag = bagfile.read_bag(looped)
    poses, p = list(bag.poses), bag.poses[100]
    poses.insert(101, dataclasses.replace(p, stamp_ns=0, raw=bagfile.pose_bytes(0, p.xyz),
                                          bag_ns=p.bag_ns + 1))
    odd = tmp_path / "odd"
    bagfile.write_labelled_bag(odd, dataclasses.replace(bag, poses=poses), [])
    reports = {}
    for name, src in (("looped", looped), ("odd", odd)):
        out = tmp_path / f"{name}_labelled"
        assert main(["label", str(src), "--model", load_model(None)[0], "-o", str(out),
                     "--quiet"]) == 0
        reports[name] = stream_json(out, tmp_path / f"{name}.json")
        assert main(["extract", str(out), "-o", str(tmp_path / f"{name}_set"), "--person", "p",
                     "--quiet"]) == 0
    for key in ("movements", "predictions", "first_correct", "last_correct", "confusion"):
        assert reports["odd"][key] == reports["looped"][key], key
    assert reports["odd"]["movements"] == 24


@pytest.mark.skipif(not DEMO_BAG.exists(), reason="no bags/demo in this tree")
def test_ground_truth_overlapping_within_one_pass_is_a_one_line_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = bagfile.read_bag(DEMO_BAG)
    s0 = bag.poses[0].stamp_ns
    overlapping = tmp_path / "overlapping"
    bagfile.write_labelled_bag(overlapping, bag, [(s0 + NS, s0 + 3 * NS, "Box"),
                                                  (s0 + 2 * NS, s0 + 4 * NS, "LT")])
    capsys.readouterr()
    assert main(["stream", str(overlapping), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(overlapping) in err
    assert "label 'LT'" in err and "starts before 'Box'" in err


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-3_000, 1_500), min_size=1, max_size=60))
@example([0, -500])  # exactly max_gap back: a stamp rejected as backwards, not a reset
@example([0, 100, -600])
@example([0, 700, -501])
@example([0, 500, 501])  # forward by exactly max_gap, then by more: a gap, never a reset
def test_the_segmenter_and_the_passes_split_a_recording_alike(steps_ms: list[int]) -> None:
    """Stamps that step forward (also past ``max_gap``) and back by any amount (a still hand,
    so that only time decides): the segmenter's time resets are where ``passes.pass_starts``
    starts a pass."""
    from promp_predictor.online.passes import pass_starts

    stamps = list(S0 + np.cumsum(steps_ms) * 1_000_000)
    segmenter = Segmenter(SegmenterConfig())
    resets = []
    for i, stamp in enumerate(stamps):
        before = segmenter.counts["time_resets"]
        segmenter.push(int(stamp), "world", (0.0, 0.0, 0.0))
        if segmenter.counts["time_resets"] > before:
            resets.append(i)
    assert resets == pass_starts(stamps, round(SegmenterConfig().max_gap * NS))[1:]


BAD_POSES = st.sampled_from(["zero", "nan", "frame"])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(-3_000, 1_500), st.none() | BAD_POSES,
                          st.integers(-10_000, 10_000)), min_size=1, max_size=60))
@example([(0, None, 0), (100, "zero", 0), (100, None, 0)])
@example([(0, None, 0), (100, "nan", 9_000), (100, None, 0)])  # a garbage stamp ahead
@example([(0, None, 0), (100, "frame", -5_000), (100, None, 0)])  # another clock, behind
def test_poses_the_segmenter_rejects_never_start_a_pass(steps: list) -> None:
    """Among them, poses the segmenter rejects for what they are (a zero stamp, a NaN position
    or another frame, with a stamp anywhere): its time resets are still where ``pass_starts``
    starts a pass of the poses ``passes.counted`` keeps. (A zero stamp, or a pose of another
    sensor's clock, used to start a second pass that the node never saw.)"""
    from promp_predictor.online.passes import counted, pass_starts

    poses, t = [], S0
    for step_ms, bad, offset_ms in steps:
        t += step_ms * 1_000_000
        stamp, frame, xyz = t, "world", (0.0, 0.0, 0.0)
        if bad == "zero":
            stamp = 0
        elif bad is not None:
            stamp = max(1, t + offset_ms * 1_000_000)
            frame, xyz = ("world", (np.nan, 0.0, 0.0)) if bad == "nan" else ("cam", xyz)
        poses.append((int(stamp), frame, xyz))
    segmenter = Segmenter(SegmenterConfig())
    resets = []
    for i, (stamp, frame, xyz) in enumerate(poses):
        before = segmenter.counts["time_resets"]
        segmenter.push(stamp, frame, xyz)
        if segmenter.counts["time_resets"] > before:
            resets.append(i)
    stamps = [p[0] for p in poses]
    assert resets == pass_starts(stamps, round(SegmenterConfig().max_gap * NS),
                                 counted(poses))[1:]


@pytest.mark.skipif(not DEMO_BAG.exists(), reason="no bags/demo in this tree")
def test_a_zero_stamp_or_another_frame_in_a_bag_changes_nothing(tmp_path: Path) -> None:
    """The shipped bag with a pose of zero stamp and one of another frame stamped 5 s back
    (the node rejects both) streams and extracts as the bag itself."""
    import dataclasses

    bag = bagfile.read_bag(DEMO_BAG)
    poses, i = list(bag.poses), len(bag.poses) // 4
    p = poses[i]
    zero = dataclasses.replace(p, stamp_ns=0, raw=bagfile.pose_bytes(0, p.xyz), bag_ns=p.bag_ns + 1)
    back = p.stamp_ns - 5 * NS
    other = dataclasses.replace(p, stamp_ns=back, frame_id="cam", bag_ns=p.bag_ns + 2,
                                raw=bagfile.pose_bytes(back, p.xyz, "cam"))
    poses[i + 1:i + 1] = [zero, other]
    odd = tmp_path / "odd"
    bagfile.write_labelled_bag(odd, dataclasses.replace(bag, poses=poses),
                               bagfile.labelled_segments(bag))
    clean, with_odd = (stream_json(b, tmp_path / f"{n}.json")
                       for n, b in (("clean", DEMO_BAG), ("odd", odd)))
    assert with_odd["counts"]["stamp_zero"] == 1 and with_odd["counts"]["frame_id"] == 1
    assert with_odd["counts"]["time_resets"] == 0
    for key in ("movements", "predictions", "accuracy", "first_correct", "decision_fraction",
                "confusion"):
        assert with_odd[key] == clean[key], key
    for name, src in (("clean", DEMO_BAG), ("odd", odd)):
        assert main(["extract", str(src), "-o", str(tmp_path / f"{name}_set"), "--person", "p",
                     "--quiet"]) == 0
    files = sorted(f.relative_to(tmp_path / "clean_set")
                   for f in (tmp_path / "clean_set").rglob("*.csv"))
    assert files and all((tmp_path / "odd_set" / f).read_text()
                         == (tmp_path / "clean_set" / f).read_text() for f in files)


def test_a_time_reset_is_a_step_back_of_more_than_max_gap() -> None:
    from promp_predictor.online.passes import is_time_reset

    gap = round(SegmenterConfig().max_gap * NS)
    assert not is_time_reset(S0 - gap, S0, gap)  # exactly max_gap back: backwards, rejected
    assert is_time_reset(S0 - gap - 1, S0, gap)
    assert not is_time_reset(S0 + 10 * gap, S0, gap)  # forward: a gap, not a reset
    segmenter = Segmenter(SegmenterConfig())
    segmenter.push(S0, "world", (0.0, 0.0, 0.0))
    assert segmenter.push(S0 - gap, "world", (0.0, 0.0, 0.0)) == "stamp_backwards"
    assert segmenter.push(S0 - gap - 1, "world", (0.0, 0.0, 0.0)) is None
    assert segmenter.counts["time_resets"] == 1


def test_a_gap_is_a_step_forward_of_more_than_max_gap() -> None:
    gap = round(SegmenterConfig().max_gap * NS)
    segmenter = Segmenter(SegmenterConfig())
    for stamp in (S0, S0 + gap, S0 + 2 * gap + 1):
        assert segmenter.push(stamp, "world", (0.0, 0.0, 0.0)) is None
    assert segmenter.counts["gap_resets"] == 1 and segmenter.counts["time_resets"] == 0
