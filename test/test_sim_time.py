"""Sim time (issue 36): ``replay --clock`` publishes ``/clock`` as ``ros2 bag play --clock``
does and starts the node with ``use_sim_time:=true``; the node's ROS clock (its diagnostics
timer and ``/diagnostics`` stamp) then follows the bag, and what it decides does not depend
on the replay's speed: its timing rules read the poses' stamps."""

from __future__ import annotations

import dataclasses
import itertools
import statistics
from pathlib import Path

import pytest

from promp_predictor.constants import NS
from promp_predictor.recordings import bagfile

MOVEMENTS = 2  # of the synthetic bag's four: about 6 s of poses


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first two movements of a synthetic recording, and 0.5 s after the second (the
    demo model's classes)."""
    root = tmp_path_factory.mktemp("sim_time")
    bagfile.synth_bag(root / "full", seed=3, movements_per_class=1)
    full = bagfile.read_bag(root / "full")
    segments = bagfile.labelled_segments(full)[:MOVEMENTS]
    until = segments[-1][1] + NS // 2
    short = dataclasses.replace(full, poses=[p for p in full.poses if p.stamp_ns <= until])
    bagfile.write_labelled_bag(root / "short", short, segments)
    return root / "short"


@pytest.fixture(scope="module")
def streamed(short_bag: Path) -> tuple[dict, dict[int, str | None]]:
    """``stream``'s report of ``short_bag`` (the online pipeline without DDS, on the stamps)
    and its label of each pose, by stamp."""
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.recordings.bag_stream import stream_bag

    trace = OnlineTrace()
    report = stream_bag(short_bag, None, trace=trace)
    return report, dict(zip(trace.stamps_ns.tolist(), trace.labels))


def test_the_bag_clock_runs_at_the_rate_and_each_pass_from_the_start() -> None:
    from promp_predictor.ros.replay import bag_clock, played_again
    from promp_predictor.ros.replay_client import CLOCK_QOS, BagClock

    clock = BagClock(10 * NS, rate=2.0)
    assert clock.now_ns(5.0) == 10 * NS  # held at the bag's start until the poses go out
    clock.begun = 100.0
    assert clock.now_ns(99.0) == 10 * NS and clock.now_ns(101.5) == 13 * NS
    looped = BagClock(10 * NS, rate=1.0, pass_ns=4 * NS, passes=2, begun=0.0)
    assert [looped.now_ns(t) / NS for t in (1.0, 3.9, 4.0, 5.0, 9.0)] == [
        11.0, 13.9, 10.0, 11.0, 15.0]  # --loop: back to the start; after the last, on
    bag = bagfile.read_bag(Path(__file__).resolve().parents[1] / "bags" / "demo")
    twice = played_again(bag, 2)
    made = bag_clock(twice, 0.5, 40.0, passes=2)
    assert made.start_ns == bag.poses[0].bag_ns and made.hz == 40.0 and made.rate == 0.5
    assert made.pass_ns == twice.poses[len(bag.poses)].bag_ns - bag.poses[0].bag_ns
    assert bag_clock(bag, 1.0, None) is None
    # rclcpp::ClockQoS, as rosbag2 publishes /clock with: best effort, volatile, depth 1
    assert (CLOCK_QOS.depth, CLOCK_QOS.reliability.name, CLOCK_QOS.durability.name) == (
        1, "BEST_EFFORT", "VOLATILE")


def test_clock_options_are_checked() -> None:
    from promp_predictor.cli import build_parser
    from promp_predictor.ros.replay import node_command

    parse = build_parser().parse_args
    assert parse(["replay", "bag", "--clock"]).clock == 40.0  # ros2 bag play's default
    assert parse(["replay", "bag", "--clock", "100", "--rate", "2"]).clock == 100.0
    assert parse(["replay", "bag"]).clock is None
    for bad in ("0", "-5", "nan"):
        with pytest.raises(SystemExit):
            parse(["replay", "bag", "--clock", bad])
    assert node_command(None, sim_time=True)[-3:] == ["--ros-args", "-p", "use_sim_time:=true"]


def follows_the_clock(report: dict) -> None:
    """The node's /diagnostics: stamped in the bag's time, just behind the clock the replay
    published when they arrived, and (its timer on that clock) one per second of the bag,
    whatever the replay's rate: the median step (a timer late on a starved machine makes one
    step longer and the next shorter, or skips one)."""
    clock, rate = report["replay"]["clock"], report["replay"]["rate"]
    assert clock["messages"] > 0 and clock["first_ns"] == clock["start_ns"]
    lag_ns = (1.0 / clock["hz"] + 1.0) * rate * NS  # a clock period, and DDS on a busy machine
    for _, stamp, now in clock["diagnostics"]:
        assert clock["start_ns"] <= stamp <= min(now, clock["last_ns"]), clock
        assert now - stamp <= lag_ns, (now - stamp) / NS
    stamps = [s for _, s, _ in clock["diagnostics"]]
    steps = [(b - a) / NS for a, b in itertools.pairwise(stamps)]
    assert len(steps) >= 3 and 0.8 <= statistics.median(steps) <= 1.25, (rate, steps)


@pytest.mark.parametrize("rate", [1.0, 2.0, 0.5])
def test_a_replay_on_sim_time_answers_as_at_1x_at_any_rate(
        rate: float, short_bag: Path, streamed: tuple[dict, dict], domain_id: int) -> None:
    """A replay with ``/clock`` at 40 Hz: the node's diagnostics on the bag's clock; each of
    its answers ``stream``'s (the same pipeline without DDS, deterministic) for that pose, so
    the same at 2x and 0.5x as at 1x; and, when it received every pose and skipped none (it
    does unless starved of CPU: the hand-off's staleness bound is wall time), the confusion
    matrix ``stream``'s."""
    from promp_predictor.online.trace import OnlineTrace
    from promp_predictor.ros.replay import replay_bag

    poses, trace = bagfile.read_bag(short_bag).poses, OnlineTrace()
    report = replay_bag(short_bag, rate=rate, domain_id=domain_id, clock_hz=40.0, trace=trace)
    r, counts = report["replay"], report["counts"]
    assert r["node_returncode"] == 0, r["node_stderr_tail"]
    assert "use_sim_time:=true" in r["node_cmd"] and r["clock"]["hz"] == 40.0
    follows_the_clock(report)
    stream_report, stream_labels = streamed
    answers = dict(zip(trace.stamps_ns.tolist(), trace.labels))
    assert report["movements"] == MOVEMENTS and len(answers) >= 0.9 * len(stream_labels)
    assert {s: stream_labels.get(s, "?") for s in answers} == answers
    if int(counts["slot_overwrites"]) == 0 and int(counts["received"]) == len(poses):
        assert report["confusion"] == stream_report["confusion"]
        assert report["predictions"] == stream_report["predictions"]


def test_replay_clock_on_the_command_line(short_bag: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """``replay --clock`` asks ``replay_bag`` for /clock at 40 Hz (``--clock 100``: 100)."""
    from promp_predictor.cli import main
    from promp_predictor.ros import replay

    asked = []

    def fake_replay_bag(*args, **kwargs):
        asked.append(kwargs.get("clock_hz"))
        raise ValueError("not replayed")

    monkeypatch.setattr(replay, "replay_bag", fake_replay_bag)
    for argv, hz in ((["--clock"], 40.0), (["--clock", "100"], 100.0), ([], None)):
        assert main(["replay", str(short_bag), *argv, "--quiet"]) == 1
        assert asked[-1] == hz and "not replayed" in capsys.readouterr().err
