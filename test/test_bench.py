"""The benchmark's building blocks (the numbers themselves belong to `promp-predictor bench`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core.dtw import fastdtw_backend, fastdtw_backends
from promp_predictor.ros import bench
from promp_predictor.ros.bench_e2e import compared, format_e2e, restamped, stream_for


def test_many_class_model_and_timing_tables() -> None:
    model = bench.many_class_model(6, per_class=4)
    assert len(model.classes) == 6 and model.n_basis == bench.N_BASIS
    x = bench.long_trajectory(80)
    default = bench.time_default(model, x, (10, 50), updates=5)
    euclid = bench.time_recompute("euclidean", model, x, (10, 50), repeats=5)
    for table in (default, euclid):
        assert list(table) == ["10", "50"]
        for s in table.values():
            assert s["count"] == 5 and 0 < s["p50"] <= s["p99"] <= s["max"]
    results = {"methods": {"default": {"6": default}, "euclidean": {"6": euclid},
                           "paper": {"6": euclid}},
               "paper_over_default": {"50": 2.0}, "default_growth_300_over_50": 1.0,
               "peak_rss_mb": bench.peak_rss_mb(),
               "fastdtw": {"backend": fastdtw_backend(), "template_len": 80, "observed": 50,
                           "call_ms": bench.time_fastdtw(x, x[:50], repeats=2)}}
    text = bench.format_results(results)
    assert "paper/default" in text and text.count("\n") >= 8
    assert f"fastdtw in use: {fastdtw_backend()}; one 80x50x3 call: pure " in text
    assert set(results["fastdtw"]["call_ms"]) == set(fastdtw_backends())


def test_end_to_end_stream_is_sampled_at_the_asked_rate() -> None:
    stream = stream_for(6.0, 1000.0)
    assert np.allclose(np.diff(stream.t), 0.001) and stream.t[-1] < 6.0
    assert stream.segments and all(end <= stream.t[-1] for _, end, _ in stream.segments)
    lat = {"p50": 1.0, "p99": 2.0, "max": 3.0}
    echo = {"poses": 10, "answered": 10, "latency_ms": lat, "cpu_ms_per_pose": 0.1}
    node = {"poses": 10, "answered": 7, "latency_ms": {"p50": 2.0, "p99": 5.0, "max": 6.0},
            "cpu_ms_per_pose": 0.5, "stream_predictions": 7, "missed": 0, "received": 10,
            "skipped": 0}
    text = format_e2e({"method": "default", "model": "demo", "duration_s": 6.0,
                       "load_before": (1.0, 1.0, 1.0), "load_after": (1.5, 1.0, 1.0),
                       "runs": {"100": {"echo": echo, "node": node, **compared(echo, node)}}})
    assert "2.0x / 2.5x" in text and "7/7" in text and "0.100 / 0.500" in text
    assert "1.00 -> 1.50" in text and "adapted" not in text
    node["adapted"] = 3  # with a parameter file: the reaches the node adapted on
    text = format_e2e({"method": "default", "model": "demo", "duration_s": 6.0,
                       "params": "adapt.yaml", "load_before": (1.0, 1.0, 1.0),
                       "load_after": (1.5, 1.0, 1.0),
                       "runs": {"100": {"echo": echo, "node": node, **compared(echo, node)}}})
    assert "parameters adapt.yaml" in text
    header, _, row = text.splitlines()[1:4]
    assert header.split()[-1] == "adapted" and row.split()[-1] == "3"


def test_restamping_keeps_the_intervals_and_the_bytes_agree(tmp_path) -> None:
    from promp_predictor.recordings import read_bag, write_bag

    write_bag(tmp_path / "bag", stream_for(2.0, 100.0))
    bag = read_bag(tmp_path / "bag")
    moved = restamped(bag, 1_700_000_000_123_456_789)
    assert moved.poses[0].stamp_ns == 1_700_000_000_123_456_789
    assert np.array_equal(np.diff(moved.stamps_ns), np.diff(bag.stamps_ns))
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for p in moved.poses[:5]:
        msg = store.deserialize_cdr(p.raw, "geometry_msgs/msg/PoseStamped")
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == p.stamp_ns
        assert [msg.pose.position.x, msg.pose.position.y, msg.pose.position.z] == list(p.xyz)


def test_per_pose_parts_add_up() -> None:
    from promp_predictor.core import MovementModel, demo_model_path

    r = bench.time_per_pose(MovementModel.load(demo_model_path()), duration_s=6.0)
    assert r["poses"] > 0 and r["at_rest"] > 0 and r["path_term"]
    assert set(r["parts"]) == set(bench.POSE_PARTS)
    assert abs(sum(v["share"] for v in r["parts"].values()) - 1.0) < 1e-9
    assert "path term" in bench.format_per_pose({"demo": r})


def test_the_node_setup_of_an_end_to_end_run(tmp_path, monkeypatch) -> None:
    """``bench --e2e --params F``: the node gets the file, the deterministic stream it is
    checked against predicts with the same parameters (here: adapting after each reach), and a
    ``--model`` or ``--method`` given still wins over the file's; without a file the node's
    command line is as it always was."""
    from promp_predictor.core import demo_model_path
    from promp_predictor.recordings import bag_stream, read_bag, write_bag
    from promp_predictor.ros.bench_e2e import NodeSetup, stream_stamps

    params = tmp_path / "adapt.yaml"
    params.write_text("promp_predictor:\n  ros__parameters:\n    adapt: true\n"
                      "    method: euclidean\n")
    plain, adapting = NodeSetup(), NodeSetup(params_path=params)
    assert plain.params["model_path"] == str(demo_model_path())
    assert plain.params["method"] == "default" and not plain.params["adapt"]
    assert plain.command()[-4:] == ["-p", f"model_path:={demo_model_path()}",
                                    "-p", "method:=default"]
    assert adapting.params["adapt"] and adapting.params["method"] == "euclidean"
    cmd = adapting.command()  # the file's method is the node's to read; no model named: demo
    assert cmd[cmd.index("--params-file") + 1] == str(params.resolve())
    assert f"model_path:={demo_model_path()}" in cmd and not any("method:=" in a for a in cmd)
    assert "method:=default" in NodeSetup(method="default", params_path=params).command()
    # a model named by the file is read by the node from it (a "~" in it is the node's to
    # expand); one given here wins
    named = tmp_path / "named.yaml"
    named.write_text("promp_predictor:\n  ros__parameters:\n    model_path: ~/m.npz\n")
    assert not any("model_path:=" in a for a in NodeSetup(params_path=named).command())
    given = NodeSetup(model_path="~/other.npz", params_path=named).command()
    assert f"model_path:={Path('~/other.npz').expanduser()}" in given
    write_bag(tmp_path / "bag", stream_for(8.0, 100.0))
    bag = read_bag(tmp_path / "bag")
    made = []
    real = bag_stream.online_adaptation
    monkeypatch.setattr(bag_stream, "online_adaptation",
                        lambda p, m: made.append(real(p, m)) or made[-1])
    setup = NodeSetup(params_path=params, method="default")
    assert stream_stamps(bag, setup) == stream_stamps(bag)  # the same poses are answered
    assert made[0] is not None and made[0].counts["adapted"] >= 1  # with the file: adapting
    assert made[1] is None  # without: not


def test_two_wrists_command_lines_and_table(tmp_path, capsys) -> None:
    """``bench --e2e --wrists 2``: each node in its namespace on a pose topic of its own, its
    driver's clients remapped to it; the table's rows and ratios; the options it refuses."""
    from promp_predictor.cli import main
    from promp_predictor.ros.bench_e2e import NodeSetup
    from promp_predictor.ros.bench_wrists import driver_args, format_wrists, wrist_setup

    cmd = wrist_setup(NodeSetup(), "left").command()
    assert cmd[-4:] == ["-r", "__ns:=/left", "-r", "~/pose:=/wrists/left/pose"]
    assert cmd.count("--ros-args") == 1
    params = tmp_path / "wrists.yaml"  # a namespaced node reads the entries for its name
    params.write_text("/**/promp_predictor:\n  ros__parameters:\n    method: euclidean\n"
                      "/right/promp_predictor:\n  ros__parameters:\n    method: paper\n")
    assert [wrist_setup(NodeSetup(params_path=params), w).params["method"]
            for w in ("left", "right")] == ["euclidean", "paper"]
    root_only = tmp_path / "root.yaml"
    root_only.write_text("promp_predictor:\n  ros__parameters:\n    method: euclidean\n")
    with pytest.raises(ValueError, match="no entry for node 'left/promp_predictor'"):
        _ = wrist_setup(NodeSetup(params_path=root_only), "left").params
    remaps = driver_args("right")
    assert remaps[0] == "--ros-args" and driver_args(None) == []
    assert "/promp_predictor/pose:=/wrists/right/pose" in remaps
    assert "/promp_predictor/goal:=/right/promp_predictor/goal" in remaps
    lat = {"p50": 1.0, "p99": 2.0, "max": 3.0}
    echo = {"poses": 10, "answered": 10, "foreign": 0, "latency_ms": lat, "cpu_ms_per_pose": 0.1,
            "driver_cpu_ms_per_pose": 0.2}
    node = {"poses": 10, "answered": 7, "foreign": 0, "latency_ms": lat, "cpu_ms_per_pose": 0.5,
            "driver_cpu_ms_per_pose": 0.3, "stream_predictions": 7, "missed": 0, "received": 10,
            "skipped": 0}
    slow = node | {"latency_ms": {"p50": 3.0, "p99": 8.0, "max": 9.0}, "missed": 1}
    results = {"method": "default", "model": "demo", "duration_s": 6.0, "rate_hz": 100.0,
               "load_before": (1.0, 1.0, 1.0), "load_after": (1.5, 1.0, 1.0), "echo": echo,
               "single": node | {"vs_echo": compared(echo, node)},
               "single_again": node | {"vs_single": compared(node, node),
                                       "vs_echo": compared(echo, node)},
               "side_by_side": {w: r | {"vs_single": compared(node, r),
                                        "vs_echo": compared(echo, r)}
                                for w, r in (("left", node), ("right", slow))}}
    lines = format_wrists(results).splitlines()
    assert "6 s at 100 Hz per stream" in lines[0] and lines[-1].endswith("1.00 -> 1.50")
    assert [line.split()[:3] for line in lines[3:8]] == [
        ["echo", "10", "1.00"], ["left", "alone", "10"], ["left", "beside", "right"],
        ["right", "beside", "left"], ["left", "alone", "again"]]
    assert "10/10" in lines[3] and "7/7" in lines[5] and "6/7" in lines[6]
    assert "0.100 / 0.200" in lines[3] and "0.500 / 0.300" in lines[4]
    assert lines[6].split()[-6:] == ["3.00x", "/", "4.00x", "3.00x", "/", "4.00x"]
    assert lines[7].split()[-6:] == ["1.00x", "/", "1.00x", "1.00x", "/", "1.00x"]
    for argv, message in (
            (["--wrists", "2"], "bench: --wrists only go with --e2e"),
            (["--e2e", "--wrists", "2", "--bag", "b"],
             "bench: --wrists only go with --e2e without --bag"),
            (["--e2e", "--wrists", "2", "--rate-hz", "100,200"], "takes one --rate-hz")):
        assert main(["bench", *argv]) == 1
        assert message in capsys.readouterr().err
