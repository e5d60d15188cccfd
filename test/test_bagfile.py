"""Tests of rosbag2 writing, reading and extraction (promp_predictor.recordings.bagfile)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer

from promp_predictor.constants import NS, STAMP0_NS
from promp_predictor.core import synth
from promp_predictor.core.dataset import load_dataset
from promp_predictor.recordings import bagfile
from promp_predictor.recordings.bagfile import BagData, PoseRecord


@pytest.fixture(scope="module")
def stream() -> synth.Recording:
    return synth.continuous_stream(3, 2, drop_prob=0.02)


@pytest.fixture(scope="module")
def bag_path(tmp_path_factory: pytest.TempPathFactory, stream: synth.Recording) -> Path:
    path = tmp_path_factory.mktemp("bags") / "ben_session"
    bagfile.write_bag(path, stream)
    return path


@pytest.fixture(scope="module")
def bag(bag_path: Path) -> BagData:
    return bagfile.read_bag(bag_path)


def truth_bag(events: list[tuple[int, str]]) -> BagData:
    return BagData(path=Path("fake_bag"), poses=[], ground_truth=events)


def test_round_trip(stream: synth.Recording, bag: BagData, bag_path: Path) -> None:
    assert stream.dropped > 0
    assert len(bag.poses) == len(stream.t)  # every pose written, dropped frames absent
    stamps = bag.stamps_ns
    assert stamps[0] == STAMP0_NS > 0 and np.all(np.diff(stamps) > 0)
    assert np.array_equal(stamps, STAMP0_NS + np.round(stream.t * NS).astype(np.int64))
    assert np.array_equal(bag.xyz, stream.xyz)
    assert {p.frame_id for p in bag.poses} == {"world"}
    assert bag.pose_topic == "/wrist/pose"
    assert "version: 9" in (bag_path / "metadata.yaml").read_text()
    assert (bag_path / f"{bag_path.name}.db3").is_file()


def test_raw_bytes_deserialize_to_the_pose(bag: BagData) -> None:
    ts = bagfile.typestore()
    for record in bag.poses[::50]:
        msg = ts.deserialize_cdr(record.raw, "geometry_msgs/msg/PoseStamped")
        p, q = msg.pose.position, msg.pose.orientation
        assert np.array_equal([p.x, p.y, p.z], record.xyz)
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
        assert msg.header.stamp.sec * NS + msg.header.stamp.nanosec == record.stamp_ns
        assert record.raw == bagfile.pose_bytes(record.stamp_ns, record.xyz, "world")


def test_ground_truth_matches_segments(stream: synth.Recording, bag: BagData) -> None:
    labels = [label for _, label in bag.ground_truth]
    assert labels[1::2] == [""] * len(stream.segments)
    expected = [(STAMP0_NS + round(a * NS), STAMP0_NS + round(b * NS), label)
                for a, b, label in stream.segments]
    assert bagfile.labelled_segments(bag) == expected
    stamps = set(bag.stamps_ns.tolist())
    assert all(a in stamps and b in stamps for a, b, _ in expected)


def test_same_seed_same_bag(tmp_path: Path) -> None:
    a = bagfile.synth_bag(tmp_path / "a" / "bag", 9, 1)
    bagfile.synth_bag(tmp_path / "b" / "bag", 9, 1)
    assert len(bagfile.read_bag(tmp_path / "a" / "bag").poses) == len(a.t)
    for name in ("bag.db3", "metadata.yaml"):
        assert (tmp_path / "a" / "bag" / name).read_bytes() == (
            tmp_path / "b" / "bag" / name).read_bytes()


def test_overwrite_is_refused_unless_forced(tmp_path: Path, stream: synth.Recording) -> None:
    path = tmp_path / "bag"
    bagfile.write_bag(path, stream)
    with pytest.raises(FileExistsError, match=str(path)):
        bagfile.write_bag(path, stream)
    other = synth.continuous_stream(4, 1, drop_prob=0.0)
    bagfile.write_bag(path, other, frame_id="mocap", force=True)
    rewritten = bagfile.read_bag(path)
    assert len(rewritten.poses) == len(other.t)
    assert rewritten.poses[0].frame_id == "mocap"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]  # no temporary leftovers


def test_force_replaces_a_bag_and_nothing_else(tmp_path: Path,
                                               stream: synth.Recording) -> None:
    """``--force`` overwrites a bag, never a folder that is not one (a dataset, a results
    folder: ``label -o DATA --force`` used to delete it) nor a file (a model)."""
    dataset = tmp_path / "dataset"
    (dataset / "BC").mkdir(parents=True)
    (dataset / "BC" / "anna_000.csv").write_text("t,x,y,z\n")
    model = tmp_path / "model.npz"
    model.write_bytes(b"PK\x03\x04 a model")
    bag = tmp_path / "bag"
    bagfile.write_bag(bag, stream)
    (bag / "notes.txt").write_text("mine")  # a bag folder with a file of the user's in it
    for path in (dataset, model, bag):
        with pytest.raises(FileExistsError, match=f"{path}: exists and is not a bag"):
            bagfile.write_bag(path, stream, force=True)
    assert (dataset / "BC" / "anna_000.csv").read_text() == "t,x,y,z\n"
    assert model.read_bytes() == b"PK\x03\x04 a model" and (bag / "notes.txt").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "dataset", "model.npz"]


def test_a_crash_leaves_no_half_bag(tmp_path: Path, stream: synth.Recording,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    calls = []

    def failing(*args: object) -> bytes:
        calls.append(1)
        if len(calls) > 100:
            raise RuntimeError("disk on fire")
        return real(*args)

    real = bagfile.pose_bytes
    monkeypatch.setattr(bagfile, "pose_bytes", failing)
    with pytest.raises(RuntimeError):
        bagfile.write_bag(tmp_path / "bag", stream)
    assert list(tmp_path.iterdir()) == []


def test_mcap_is_readable(tmp_path: Path, stream: synth.Recording) -> None:
    bagfile.write_bag(tmp_path / "m", stream, storage="mcap")
    data = bagfile.read_bag(tmp_path / "m")
    assert np.array_equal(data.xyz, stream.xyz)
    assert len(bagfile.labelled_segments(data)) == len(stream.segments)


def test_missing_or_mistyped_pose_topic(tmp_path: Path, bag_path: Path) -> None:
    with pytest.raises(ValueError, match=r"ben_session.*/hand/pose"):
        bagfile.read_bag(bag_path, pose_topic="/hand/pose")
    path = tmp_path / "wrong"
    ts = bagfile.typestore()
    with Writer(path, version=9) as writer:
        conn = writer.add_connection("/wrist/pose", "std_msgs/msg/String", typestore=ts)
        msg = ts.types["std_msgs/msg/String"](data="x")
        writer.write(conn, STAMP0_NS, ts.serialize_cdr(msg, "std_msgs/msg/String"))
    with pytest.raises(ValueError, match=r"wrong.*/wrist/pose.*std_msgs/msg/String"):
        bagfile.read_bag(path)
    with pytest.raises(FileNotFoundError):
        bagfile.read_bag(tmp_path / "nothing")


def test_unmatched_ground_truth_is_reported() -> None:
    assert bagfile.labelled_segments(truth_bag([(1, "Box"), (5, ""), (7, "LT"), (9, "")])) == [
        (1, 5, "Box"), (7, 9, "LT")]
    with pytest.raises(ValueError, match="bag time 7 ns has no end"):
        bagfile.labelled_segments(truth_bag([(1, "Box"), (5, ""), (7, "LT")]))
    with pytest.raises(ValueError, match="bag time 5 ns without a start"):
        bagfile.labelled_segments(truth_bag([(5, "")]))
    with pytest.raises(ValueError, match="'LT' at bag time 3 ns"):
        bagfile.labelled_segments(truth_bag([(1, "Box"), (3, "LT"), (5, "")]))


def test_extract(tmp_path: Path, bag_path: Path, bag: BagData, stream: synth.Recording) -> None:
    out = tmp_path / "dataset"
    paths = bagfile.extract(bag_path, out)
    assert len(paths) == len(stream.segments)
    assert Counter(p.parent.name for p in paths) == Counter(s[2] for s in stream.segments)
    assert all(p.name.startswith("ben-session_") for p in paths)  # person from the bag stem
    movements = load_dataset(out)
    assert len(movements) == len(paths)
    by_source = {Path(m.source): m for m in movements}
    for path, (onset, end, label) in zip(paths, stream.segments):
        m = by_source[path]
        assert m.label == label and m.person == "ben-session"
        assert m.t[0] == 0.0 and m.t[-1] == pytest.approx(end - onset, abs=1e-9)
        inside = (stream.t >= onset) & (stream.t <= end)
        assert len(m) == inside.sum()
        assert np.allclose(m.xyz, stream.xyz[inside], atol=1e-6)
    with pytest.raises(FileExistsError, match="dataset"):
        bagfile.extract(bag_path, out)
    again = bagfile.extract(bag_path, out, force=True, person="carla")
    assert all(p.name.startswith("carla_") for p in again)


def test_extract_rejects_too_short_movements(tmp_path: Path) -> None:
    record = PoseRecord(STAMP0_NS, "world", np.zeros(3), b"")
    fake = BagData(path=tmp_path / "b", poses=[record],
                   ground_truth=[(STAMP0_NS, "Box"), (STAMP0_NS + 1, "")])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(bagfile, "read_bag", lambda *a, **k: fake)
        with pytest.raises(ValueError, match="at least 3"):
            bagfile.extract(tmp_path / "b", tmp_path / "out")


def test_a_ground_truth_label_that_cannot_be_a_class_is_refused(tmp_path: Path) -> None:
    """'None' (the label of no decision) or a path cannot name a class: one rule for targets,
    datasets and a bag's ground truth (dataset.check_class_name)."""
    bag = bagfile.read_bag(Path(__file__).resolve().parents[1] / "bags" / "demo")
    (onset, end, _), *rest = bagfile.labelled_segments(bag)
    for label in ("None", "a/b"):
        path = tmp_path / f"bag_{len(label)}"
        bagfile.write_labelled_bag(path, bag, [(onset, end, label), *rest])
        with pytest.raises(ValueError, match=f"label at bag time {onset} ns: '{label}' cannot "
                                             "be a class name"):
            bagfile.extract(path, tmp_path / f"out_{len(label)}")
