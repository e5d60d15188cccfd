"""A user's own recordings, end to end: recorded as ``ros2 bag record`` writes them (any pose
topic, no ground truth), extracted by target positions with the node's segmenter, trained on,
labelled for scoring, streamed, pictured, and the threshold tuned."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.cli import main
from promp_predictor.constants import NS, STAMP0_NS
from promp_predictor.core import MovementModel, load_dataset, synth
from promp_predictor.online import OnlineTrace, SegmenterConfig
from promp_predictor.online.sweep import parse_sweep, sweep
from promp_predictor.recordings import Targets, bagfile, load_targets, stream_bag
from promp_predictor.recordings.extraction import Labelling, extract_bags, frame_rate
from promp_predictor.recordings.labelling import Cut, cut_poses, label_cuts

TOPIC = "/vrpn_mocap/wrist/pose"
TRAIN = {"anna": 1, "ben": 2, "carla": 3}  # person: seed
TRAIN_PER_CLASS = 8
TEST_PERSON, TEST_SEED, TEST_PER_CLASS = "dmitri", 4, 10
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def synth_recording(folder: Path, person: str, seed: int, per_class: int,
                    truth: bool = False, name: str | None = None) -> Path:
    """``synth --bag`` as a user's recording (``--no-truth``), with ``targets.yaml`` beside."""
    bag = folder / (name or f"{person}.bag")
    argv = ["synth", "--bag", str(bag), "--seed", str(seed), "--movements-per-class",
            str(per_class), "--person", person, "--topic", TOPIC,
            "--targets-out", str(folder / "targets.yaml"), "--force"]
    assert main(argv + ([] if truth else ["--no-truth"])) == 0
    return bag


def tree_digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(path.rglob("*")):
        if f.is_file():
            h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("recordings")
    for person, seed in TRAIN.items():
        synth_recording(folder, person, seed, TRAIN_PER_CLASS)
    synth_recording(folder, TEST_PERSON, TEST_SEED, TEST_PER_CLASS)
    synth_recording(folder, TEST_PERSON, TEST_SEED, TEST_PER_CLASS, truth=True,
                    name="truth.bag")
    return folder


def test_synth_writes_a_recording_as_a_user_records_it(recordings: Path) -> None:
    bag = bagfile.read_bag(recordings / "anna.bag")
    assert bag.pose_topic == TOPIC and not bag.has_truth and bag.ground_truth == []
    targets = load_targets(recordings / "targets.yaml")
    assert targets.frame_id == "world" and targets.names == synth.TABLE_LABELS
    np.testing.assert_allclose(targets.positions, list(synth.TARGETS.values()))
    truth = bagfile.read_bag(recordings / "truth.bag")
    plain = bagfile.read_bag(recordings / f"{TEST_PERSON}.bag")
    assert [p.raw for p in truth.poses] == [p.raw for p in plain.poses]
    assert len(bagfile.labelled_segments(truth)) == 4 * TEST_PER_CLASS


def test_cut_and_label_find_every_forward_reach_and_no_return(recordings: Path) -> None:
    """>= 98% of the forward reaches found with their true label; no return kept."""
    targets = load_targets(recordings / "targets.yaml")
    found = total = 0
    for person, seed in TRAIN.items():
        stream = synth.continuous_stream(seed, TRAIN_PER_CLASS, person=person)
        bag = bagfile.read_bag(recordings / f"{person}.bag")
        cuts = cut_poses([(p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses], SegmenterConfig())
        kept, dropped = label_cuts(cuts, "world", 0.08, targets=targets)
        truth = [(STAMP0_NS + round(a * NS), STAMP0_NS + round(b * NS), label)
                 for a, b, label in stream.segments]
        for cut, _ in kept:  # each kept movement overlaps exactly one forward reach
            overlapping = [s for s in truth if cut.onset_ns < s[1] and cut.end_ns > s[0]]
            assert len(overlapping) == 1, "a kept movement is not a forward reach"
        for a, b, label in truth:
            match = [lab for c, lab in kept if c.onset_ns < b and c.end_ns > a]
            found += match == [label]
            total += 1
        assert dropped["return"] >= len(truth) - 1
    assert found / total >= 0.98, f"{found}/{total}"


def test_extract_keeps_a_slower_sensors_own_rate(recordings: Path, tmp_path: Path) -> None:
    """A 20 Hz sensor's reaches are written at 20 Hz, not on the segmenter's 100 Hz grid (which
    interpolates between its frames), so that a model learned from them knows its rate."""
    bag = bagfile.read_bag(recordings / "anna.bag")
    slow = dataclasses.replace(bag, poses=bag.poses[::5])
    assert frame_rate(bag, "world") == pytest.approx(100.0)
    assert frame_rate(slow, "world") == pytest.approx(20.0)
    # A second frame's poses between (another tracker) do not move it.
    other = [dataclasses.replace(p, stamp_ns=p.stamp_ns + 1_000_000, frame_id="left")
             for p in slow.poses]
    mixed = dataclasses.replace(slow, poses=[q for pair in zip(slow.poses, other) for q in pair])
    assert frame_rate(mixed, "world") == pytest.approx(20.0)
    assert frame_rate(mixed, "nowhere") is None
    how = Labelling(targets=load_targets(recordings / "targets.yaml"))
    extract_bags([slow], tmp_path / "cam", SegmenterConfig(), how)
    movements = load_dataset(tmp_path / "cam")
    assert len(movements) >= 4 * TRAIN_PER_CLASS - 2
    for m in movements:  # 50 ms apart up to the end, which is less than a frame after
        np.testing.assert_allclose(np.diff(m.t)[:-1], 0.05, atol=1e-4)
        assert 0.005 <= np.diff(m.t)[-1] <= 0.05 + 1e-4
    model = MovementModel.from_movements(movements)
    assert model.samples_per_frame == pytest.approx(5.0)


def test_a_cut_at_a_slow_sensors_rate_keeps_its_end_and_enough_samples() -> None:
    points = np.cumsum(np.full((23, 3), 0.001), axis=0)  # 0.22 s at 100 Hz
    cut = Cut("world", STAMP0_NS, points, 100.0)
    t, xyz = cut.at_sensor_rate(20.0)
    np.testing.assert_allclose(t, [0.0, 0.05, 0.10, 0.15, 0.20, 0.22])
    np.testing.assert_allclose(xyz[[0, -1]], points[[0, -1]])
    for hz in (4.0, None, 100.0, 250.0):  # too few frames, unknown, at or above the grid
        t, xyz = cut.at_sensor_rate(hz)
        assert len(t) == len(points) and xyz is points


@pytest.fixture(scope="module")
def dataset(recordings: Path) -> tuple[Path, str]:
    out = recordings / "dataset"
    bags = [str(recordings / f"{p}.bag") for p in TRAIN]
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(io.StringIO()):
        assert main(["extract", *bags, "--targets", str(recordings / "targets.yaml"),
                     "-o", str(out)]) == 0
    return out, buffer.getvalue()


def test_extract_by_targets(dataset: tuple[Path, str]) -> None:
    out, stdout = dataset
    movements = load_dataset(out)
    expected = Counter({label: TRAIN_PER_CLASS * len(TRAIN) for label in synth.TABLE_LABELS})
    assert Counter(m.label for m in movements) == expected
    assert Counter(m.person for m in movements) == dict.fromkeys(TRAIN, 4 * TRAIN_PER_CLASS)
    lines = [line for line in stdout.splitlines() if "other frame" in line]
    assert len(lines) == len(TRAIN)  # one line of counts per bag
    assert all(f"{8 * TRAIN_PER_CLASS} movements, kept {4 * TRAIN_PER_CLASS} " in line
               and f"dropped {4 * TRAIN_PER_CLASS} return, 0 no target, 0 too short, 0 other "
               "frame (and " in line for line in lines), lines
    for m in movements:  # starts at rest, ends at its own target
        assert np.linalg.norm(m.xyz[-1] - synth.TARGETS[m.label]) < 0.03
        assert 0.5 < m.t[-1] < 2.5


def test_label_and_stream_score_like_the_true_labels(
        recordings: Path, dataset: tuple[Path, str], capsys: pytest.CaptureFixture[str]) -> None:
    """Train on three persons, label the fourth's recording by the targets and by the model,
    stream it: first and last correct within 3 points of the same recording scored with its
    true labels, at every threshold (one pass at threshold 0 each, the sweep's rows; the
    model's labelling through the ``stream`` command at its default threshold)."""
    model = recordings / "model.npz"
    assert run(["train", str(dataset[0]), "-o", str(model)], capsys)[0] == 0
    plain = recordings / f"{TEST_PERSON}.bag"
    before = tree_digest(plain)
    for how in (["--targets", str(recordings / "targets.yaml")], ["--model", str(model)]):
        labelled = recordings / f"labelled_{how[0][2:]}.bag"
        rc, out, err = run(["label", str(plain), *how, "-o", str(labelled)], capsys)
        assert rc == 0, err
        assert f"kept {4 * TEST_PER_CLASS} " in out
    assert tree_digest(plain) == before  # the input is never changed
    thresholds = parse_sweep("0.5:0.95:0.05")
    rows = {}
    for name in ("truth.bag", "labelled_targets.bag"):
        trace = OnlineTrace()
        report = stream_bag(recordings / name, model, {"threshold": 0.0}, trace=trace)
        assert report["movements"] == 4 * TEST_PER_CLASS, (name, report["movements"])
        rows[name] = sweep(trace, thresholds)
    # at every threshold, where the first correct ranges from about 50% to 100%
    for truth_row, row in zip(rows["truth.bag"], rows["labelled_targets.bag"], strict=True):
        for key in ("first_correct", "last_correct"):
            assert abs(row[key] - truth_row[key]) <= 0.03, (row, truth_row)
    rc, _, err = run(["stream", str(recordings / "labelled_model.bag"), "--model", str(model),
                      "--json", str(recordings / "model.json")], capsys)
    assert rc == 0, err
    report = json.loads((recordings / "model.json").read_text())
    (truth,) = [r for r in rows["truth.bag"] if np.isclose(r["threshold"], report["threshold"])]
    assert report["movements"] == 4 * TEST_PER_CLASS
    for key in ("first_correct", "last_correct"):
        assert abs(report[key]["all"] - truth[key]) <= 0.03, (key, report[key], truth)
    assert truth["last_correct"] >= 0.9


def test_label_writes_a_copy_with_ground_truth(recordings: Path, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    source = recordings / f"{TEST_PERSON}.bag"
    mcap = tmp_path / "mcap_in"
    bag = bagfile.read_bag(source)
    bagfile.write_labelled_bag(mcap, bag, [], storage="mcap")  # a recording in mcap
    out = tmp_path / "labelled"
    targets = str(recordings / "targets.yaml")
    rc, _, err = run(["label", str(mcap), "--targets", targets, "-o", str(out)], capsys)
    assert rc == 0, err
    assert any(out.glob("*.mcap"))  # the input's storage
    labelled = bagfile.read_bag(out)
    assert labelled.pose_topic == TOPIC and labelled.has_truth
    assert [p.raw for p in labelled.poses] == [p.raw for p in bag.poses]
    assert len(bagfile.labelled_segments(labelled)) == 4 * TEST_PER_CLASS
    rc, _, err = run(["label", str(mcap), "--targets", targets, "-o", str(out)], capsys)
    assert rc == 1 and "--force" in err and len(err.strip().splitlines()) == 1
    rc, _, err = run(["label", str(mcap), "--targets", targets, "-o", str(out), "--force",
                      "--storage", "sqlite3"], capsys)
    assert rc == 0 and any(out.glob("*.db3")) and not any(out.glob("*.mcap"))


def test_extract_one_label_per_bag_drops_the_returns(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """One class per bag: forward and return movements are as many; the returns are the ones
    that end where the recording's movements start."""
    stream = synth.continuous_stream(5, 6, person="ben", classes=("LT",))
    bagfile.write_bag(tmp_path / "lt", stream, pose_topic=TOPIC, truth=False, storage="mcap")
    rc, out, err = run(["extract", str(tmp_path / "lt"), "--label", "left_top", "-o",
                        str(tmp_path / "ds"), "--person", "ben"], capsys)
    assert rc == 0, err
    movements = load_dataset(tmp_path / "ds")
    assert len(movements) == 6 and {m.label for m in movements} == {"left_top"}
    assert {m.person for m in movements} == {"ben"}
    assert "6 return" in out
    for m in movements:
        assert np.linalg.norm(m.xyz[-1] - synth.TARGETS["LT"]) < 0.03


def test_extract_of_a_ground_truth_bag_works_as_before(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    bagfile.synth_bag(tmp_path / "g", 3, 2)
    rc, out, err = run(["extract", str(tmp_path / "g"), "-o", str(tmp_path / "ds")], capsys)
    assert rc == 0, err
    assert len(load_dataset(tmp_path / "ds")) == 8 and "8 labelled movements" in out
    bagfile.synth_bag(tmp_path / "plain", 3, 1, truth=False)
    rc, _, err = run(["extract", str(tmp_path / "plain"), "-o", str(tmp_path / "ds2")], capsys)
    assert rc == 1 and "--targets" in err and not (tmp_path / "ds2").exists()


def _targets(tmp_path: Path, text: str) -> str:
    path = tmp_path / "targets.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("text, message", [
    ("frame_id: world\ntargets: {box: [0.1, 0.2\n", r"targets.yaml:\d+: not valid YAML"),
    ("frame_id: world\ntargets:\n  box: [0.1, abc, 0.0]\n", r"targets.box: coordinate y"),
    ("frame_id: world\ntargets:\n  box: [0.1, 0.2]\n", "three coordinates"),
    ("frame_id: world\ntargets:\n  a: [0.0, 0.0, 0.0]\n  b: [0.1, 0.0, 0.0]\n",
     "a and b are 0.100 m apart, closer than 2 x radius"),
    ("frame_id: map\ntargets:\n  a: [0.0, 0.0, 0.0]\n", "frame_id 'map' differs .*'world'"),
    ("targets:\n  a: [0.0, 0.0, 0.0]\n", "frame_id must be"),
    ("frame_id: world\ntargets:\n  a: [0.0, 0.0, 0.0]\n  b: [0.5, 0.0, 0.0]\n"
     "  a: [0.0, 0.5, 0.0]\n", r"targets.yaml:5: not valid YAML: key 'a' given twice"),
])
def test_bad_targets_are_one_line_and_write_nothing(
        recordings: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str,
        message: str) -> None:
    targets = _targets(tmp_path, text)
    bag = str(recordings / "anna.bag")
    for argv in (["extract", bag, "-o", str(tmp_path / "ds")],
                 ["label", bag, "-o", str(tmp_path / "out.bag")]):
        rc, _, err = run([*argv, "--targets", targets], capsys)
        assert rc == 1
        assert len(err.strip().splitlines()) == 1, err
        assert re.search(message, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["targets.yaml"]


def _two_topic_bag(path: Path) -> Path:
    from rosbags.rosbag2 import Writer

    ts = bagfile.typestore()
    with Writer(path, version=9) as writer:
        for topic in ("/a/pose", "/b/pose"):
            conn = writer.add_connection(topic, bagfile.POSE_TYPE, typestore=ts)
            writer.write(conn, STAMP0_NS, bagfile.pose_bytes(STAMP0_NS, np.zeros(3)))
        conn = writer.add_connection("/note", bagfile.STRING_TYPE, typestore=ts)
        writer.write(conn, STAMP0_NS, bagfile._string_bytes("x"))
    return path


@pytest.mark.parametrize("command", ["extract", "label", "stream", "replay"])
def test_pose_topic_errors(tmp_path: Path, recordings: Path, capsys: pytest.CaptureFixture[str],
                           command: str) -> None:
    two = str(_two_topic_bag(tmp_path / "two"))
    extra = {"extract": ["-o", str(tmp_path / "ds"), "--label", "x"],
             "label": ["-o", str(tmp_path / "o"), "--targets", str(recordings / "targets.yaml")],
             "stream": [], "replay": []}[command]
    cases = [([two], r"several geometry_msgs/msg/PoseStamped topics \(/a/pose, /b/pose\); "
                     "choose one with --topic"),
             ([two, "--topic", "/note"], "topic /note has type std_msgs/msg/String"),
             ([two, "--topic", "/c/pose"], "no topic /c/pose"),
             ([str(recordings / "anna.bag"), "--topic", "/wrist/pose"], "no topic /wrist/pose")]
    for args, message in cases:
        rc, _, err = run([command, *args, *extra], capsys)
        assert rc == 1 and len(err.strip().splitlines()) == 1, err
        assert re.search(message, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two"]


def test_a_bag_without_pose_topic(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer

    ts = bagfile.typestore()
    with Writer(tmp_path / "none", version=9) as writer:
        conn = writer.add_connection("/note", bagfile.STRING_TYPE, typestore=ts)
        writer.write(conn, STAMP0_NS, bagfile._string_bytes("x"))
    with pytest.raises(ValueError, match=r"none: no geometry_msgs/msg/PoseStamped topic "
                                         r"\(topics: /note \(std_msgs/msg/String\)\)"):
        bagfile.read_bag(tmp_path / "none")


def test_stream_of_a_user_topic_with_pictures(recordings: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(["stream", str(recordings / "truth.bag"), "--plot", str(tmp_path),
                        "--plot-movements", "3", "--quiet"], capsys)
    assert rc == 0, err
    assert f"{4 * TEST_PER_CLASS} labelled movements" in out
    assert err == ""  # --quiet
    for name in ("confusion.png", "timeline.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_MAGIC) and 10_000 < len(data) < 400_000
    rc, out, err = run(["stream", str(recordings / f"{TEST_PERSON}.bag"), "--plot",
                        str(tmp_path / "unlabelled"), "--quiet"], capsys)  # no ground truth
    assert rc == 0 and "0 labelled movements" in out, err
    for name in ("confusion.png", "timeline.png"):
        assert (tmp_path / "unlabelled" / name).read_bytes().startswith(PNG_MAGIC)


def test_replay_of_a_user_topic_with_pictures(tmp_path: Path, domain_id: int,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """The node gets the poses of any topic; the timeline shows the probabilities it sent."""
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=4, movements_per_class=1, pose_topic=TOPIC)
    rc, _, err = run(["replay", str(bag), "--rate", "4", "--plot", str(tmp_path / "p"),
                        "--json", str(tmp_path / "r.json"), "--domain-id", str(domain_id)],
                       capsys)
    assert rc == 0, err
    assert json.loads((tmp_path / "r.json").read_text())["movements"] == 4
    for name in ("confusion.png", "timeline.png"):
        assert (tmp_path / "p" / name).read_bytes().startswith(PNG_MAGIC)


def test_replay_trace_holds_the_published_probabilities(tmp_path: Path, domain_id: int) -> None:
    from promp_predictor.ros.replay import replay_bag

    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=5, movements_per_class=1, pose_topic=TOPIC, storage="mcap")
    trace, done = OnlineTrace(), []
    report = replay_bag(bag, rate=4.0, trace=trace, advance=done.append, domain_id=domain_id)
    assert sum(done) == report["replay"]["poses_published"] == len(bagfile.read_bag(bag).poses)
    assert trace.classes == report["classes"][:len(trace.classes)]
    assert len(trace.labels) == report["replay"]["labels_received"] > 0
    assert trace.threshold == report["threshold"]
    rows = trace.proba[~np.isnan(trace.proba).any(axis=1)]
    assert len(rows) >= 0.95 * len(trace.labels)
    np.testing.assert_allclose(rows.sum(axis=1), 1.0, atol=1e-9)
    assert trace.report()["confusion"] == report["confusion"]


def test_movements_in_another_frame_are_dropped() -> None:
    from promp_predictor.recordings import BagData, Labelling, PoseRecord, label_recording

    world = synth.continuous_stream(6, 3, person="anna")
    other = synth.continuous_stream(7, 1, person="anna")
    offset = world.t[-1] + 2.0
    poses = [PoseRecord(STAMP0_NS + round(t * NS), "world", x, b"") for t, x in
             zip(world.t, world.xyz)]
    poses += [PoseRecord(STAMP0_NS + round((offset + t) * NS), "map", x, b"") for t, x in
              zip(other.t, other.xyz)]
    targets = Targets("world", tuple(synth.TARGETS), np.array(list(synth.TARGETS.values())))
    how = Labelling(targets=targets)
    kept, dropped = label_recording(BagData(Path("b"), poses), SegmenterConfig(), how)
    assert Counter(label for _, label in kept) == dict.fromkeys(synth.TABLE_LABELS, 3)
    assert dropped["other_frame"] >= 8  # the other frame's 4 reaches and 4 returns at least
    assert dropped["return"] == 12
    with pytest.raises(ValueError, match="frame_id 'map' differs from the frame of b"):
        label_recording(BagData(Path("b"), poses), SegmenterConfig(),
                        Labelling(targets=Targets("map", targets.names, targets.positions, "t")))


def test_extract_takes_the_node_parameters(recordings: Path, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("promp_predictor:\n  ros__parameters:\n    reset_time: 0.25\n")
    bag, targets = str(recordings / "anna.bag"), str(recordings / "targets.yaml")
    rc, out, err = run(["extract", bag, "--targets", targets, "--params", str(params), "-o",
                        str(tmp_path / "ds"), "-q"], capsys)
    assert rc == 0 and err == ""
    assert f"kept {4 * TRAIN_PER_CLASS} " in out
    params.write_text("promp_predictor:\n  ros__parameters:\n    reset_tim: 0.25\n")
    rc, _, err = run(["extract", bag, "--targets", targets, "--params", str(params), "-o",
                      str(tmp_path / "ds2")], capsys)
    assert rc == 1 and "unknown parameter(s) reset_tim" in err and not (tmp_path / "ds2").exists()


def test_bench_e2e_over_a_recording(tmp_path: Path, domain_id: int,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    full = synth.continuous_stream(8, 1, drop_prob=0.0)
    keep = full.t < 3.0
    short = synth.Recording(t=full.t[keep], xyz=full.xyz[keep],
                         segments=[s for s in full.segments if s[1] < 3.0])
    bagfile.write_bag(tmp_path / "rec", short, pose_topic=TOPIC, truth=False)
    rc, out, err = run(["bench", "--e2e", "--bag", str(tmp_path / "rec"), "--json",
                        str(tmp_path / "e2e.json"), "--domain-id", str(domain_id)], capsys)
    assert rc == 0, err
    result = json.loads((tmp_path / "e2e.json").read_text())
    assert result["bag"] == str(tmp_path / "rec") and list(result["runs"]) == ["100"]
    rows = result["runs"]["100"]
    assert rows["node"]["poses"] == rows["echo"]["poses"] == int(keep.sum())  # the floor beside
    echo = rows["echo"]
    assert echo["returncode"] == 0 and 0 < echo["answered"] <= echo["poses"], echo
    assert rows["p50_ratio"] > 0 and rows["p99_ratio"] > 0, rows
    assert "end to end over DDS, default, " in out


def test_a_recording_played_twice_gives_its_movements_twice() -> None:
    """Stamps that go back in time (a bag of a replay played twice) start over, as in the node."""
    stream = synth.continuous_stream(9, 2, person="ben")
    once = [(STAMP0_NS + round(t * NS), "world", x) for t, x in zip(stream.t, stream.xyz)]
    targets = Targets("world", tuple(synth.TARGETS), np.array(list(synth.TARGETS.values())))
    single, _ = label_cuts(cut_poses(once, SegmenterConfig()), "world", 0.08, targets=targets)
    twice, _ = label_cuts(cut_poses(once + once, SegmenterConfig()), "world", 0.08,
                          targets=targets)
    assert len(single) == 8
    assert Counter(lab for _, lab in twice) == Counter(2 * [lab for _, lab in single])
