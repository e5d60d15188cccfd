"""Faults tried on the node over DDS on loopback (issue 10): the node stays up, counts what it
rejected in /diagnostics, logs one clear throttled line, and predicts again once good input
returns. Also: memory after 100 model reloads, and two nodes side by side in one domain.

Like test_node.py, each test runs the node as a subprocess in a DDS domain of its own; timeouts
are generous and nothing asserts on timing (a loaded 2-core machine).
"""

from __future__ import annotations

import math
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import test_node
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from test_node import FIVE, NODE, NS, STEP_NS, TABLE, Client, NodeProcess, movement

from promp_predictor.core import MovementModel, synth
from promp_predictor.core.dataset import atomic_write_bytes
from promp_predictor.online.segmenter import REJECTIONS
from promp_predictor.ros.outputs import ERRORS
from promp_predictor.ros.soak import Driver, vm_rss_mb

start_node = test_node.start_node
REPO = Path(__file__).resolve().parents[1]
LOG_THROTTLE_S = 2.0  # bring_up.LOG_THROTTLE_S: rejected poses


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fault_models")
    paths = {"table": root / "table.npz", "five": root / "five.npz"}
    MovementModel.from_movements(
        synth.table_set(0, dict.fromkeys(synth.TABLE_LABELS, 30))).save(paths["table"])
    MovementModel.from_movements(synth.five_set(0, 10)).save(paths["five"])
    return paths


@pytest.fixture
def client(domain_id: int):
    c = Client(domain_id)
    yield c
    c.close()


@pytest.fixture
def node(client: Client, start_node, models: dict[str, Path]) -> NodeProcess:
    """The node with the table model at threshold 0 (every prediction a label), ready."""
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0")
    client.wait_ready(node)
    return node


def no_errors(counts: dict[str, str]) -> None:
    """No error counted, and every pose received was either accepted or counted as rejected."""
    assert all(int(counts[k]) == 0 for k in ERRORS), counts
    rejected = sum(int(counts[k]) for k in REJECTIONS)
    assert int(counts["accepted"]) + rejected == int(counts["received"]), counts


def settle(client: Client, node: NodeProcess, timeout: float = 60.0) -> dict[str, str]:
    """The node's counters once it has taken everything it will take: every pose sent, or
    (best effort loses some under a burst) the same count in two diagnostics in a row."""
    def done() -> bool:
        d = client.diagnostics
        return len(d) >= 2 and (int(d[-1]["received"]) >= client.sent
                                or d[-1]["received"] == d[-2]["received"])

    n = len(client.diagnostics)
    client.spin_until(lambda: len(client.diagnostics) >= n + 2, timeout, "diagnostics", node)
    client.spin_until(done, timeout, f"diagnostics counting up to {client.sent} poses", node)
    return client.diagnostics[-1]


def lines(node: NodeProcess, text: str) -> int:
    return sum(1 for line in node.stderr().splitlines() if text in line)


def max_throttled(seconds: float, every_s: float) -> int:
    """How many lines a log throttled to one per ``every_s`` may print in ``seconds``."""
    return 1 + math.ceil(seconds / every_s)


def rest(client: Client, n: int = 50) -> None:
    client.feed(np.repeat(movement(1, "Box")[:1], n, axis=0))


def publish(pairs: list[tuple[object, PoseStamped]], client: Client, period_s: float) -> None:
    """Publish (publisher, message) pairs at a steady pace from a thread while ``client`` spins."""
    def run() -> None:
        start = time.monotonic()
        for i, (pub, msg) in enumerate(pairs):
            delay = start + i * period_s - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pub.publish(msg)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    while thread.is_alive():
        client.executor.spin_once(timeout_sec=0.02)
    client.sent += len(pairs)


def good_input_predicts(client: Client, node: NodeProcess, label: str = "LT",
                        seed: int = 20) -> dict[str, str]:
    """A clean movement after the fault gets predictions; the node's last diagnostics."""
    n = len(client.labels)
    client.feed(movement(seed, label))
    counts = settle(client, node, timeout=60.0)
    assert len(client.labels) > n, f"no predictions once good input returned:\n{node.stderr()}"
    assert node.alive()
    return counts


# ----- faults -----
def test_publisher_dies_and_comes_back(domain_id: int, start_node,
                                       models: dict[str, Path]) -> None:
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0")
    first = Client(domain_id)
    try:
        first.wait_ready(node)
        rest(first)
        first.feed(movement(2, "Box")[:120])  # dies in the middle of a movement
        settle(first, node)
        assert first.labels, "no predictions before the publisher died"
        stamp, sent = first.stamp_ns, first.sent
    finally:
        first.close()
    second = Client(domain_id)  # the publisher comes back: a new participant
    try:
        second.wait_ready(node)
        second.spin_for(2.5)  # the node notices the silence
        second.stamp_ns, second.sent = stamp + 3 * NS, sent  # ... and 3 s of stamps later
        counts = good_input_predicts(second, node)
        assert int(counts["received"]) <= second.sent
        assert int(counts["gap_resets"]) >= 1, counts  # the 3 s gap starts a new movement
        no_errors(counts)
        log = node.stderr()
        assert lines(node, "again after") == 1, log  # one line per outage, not per second
        assert 0 < log.index("no pose on") < log.index("again after"), log
    finally:
        second.close()
    assert node.stop() == 0, node.stderr()


def test_two_publishers_with_different_frames(client: Client, node: NodeProcess) -> None:
    rest(client)  # "world" is the first frame seen: the one accepted from now on
    other = client.node.create_publisher(
        PoseStamped, f"{NODE}/pose", QoSProfile(depth=1000,
                                                reliability=ReliabilityPolicy.RELIABLE))
    client.spin_until(lambda: other.get_subscription_count() > 0, 30.0, "second publisher")
    pairs = []
    for p in movement(3, "BC"):
        client.stamp_ns += STEP_NS
        pairs.append((client.pose_pub, client.pose(client.stamp_ns, p, "world")))
        pairs.append((other, client.pose(client.stamp_ns + 3_000_000, p + 1.0, "camera")))
    n = len(client.labels)
    started = time.monotonic()
    publish(pairs, client, period_s=0.005)
    counts = settle(client, node)
    elapsed = time.monotonic() - started
    assert len(client.labels) > n and all(lab in TABLE for lab in client.labels)
    if int(counts["received"]) == client.sent:
        assert int(counts["frame_id"]) == len(pairs) // 2, counts
    else:  # pragma: no cover - a best-effort sample lost under load
        assert int(counts["frame_id"]) >= 1, counts
    assert int(counts["jump"]) == 0, counts  # the other frame never reached the movement
    no_errors(counts)
    assert 1 <= lines(node, "(frame_id)") <= max_throttled(elapsed + 2, LOG_THROTTLE_S)
    good_input_predicts(client, node)
    assert node.stop() == 0, node.stderr()


def test_a_burst_of_1000_poses_in_a_tenth_of_a_second(client: Client, node: NodeProcess) -> None:
    rest(client)
    burst = np.concatenate([movement(4, "LB"), movement(5, "Box")])[:1000]
    msgs = client.stamped(burst)
    started = time.monotonic()
    client.send(msgs, period_s=0.1 / len(msgs))  # 10 s of motion in 0.1 s
    client.spin_for(2.0)
    counts = good_input_predicts(client, node)
    elapsed = time.monotonic() - started
    # what the burst cost is counted: poses lost in DDS (received < sent) and snapshots the
    # worker's latest-wins slot replaced before it could classify them
    assert 0 < int(counts["received"]) <= client.sent
    # 10 kHz is beyond one executor round per pose: the callback takes the queued ones itself
    assert int(counts["queued_taken"]) > 0, counts
    no_errors(counts)
    if int(counts["slot_overwrites"]):
        assert 1 <= lines(node, "left unclassified") <= max_throttled(elapsed, 10.0), (
            counts, node.stderr())
    assert "Traceback" not in node.stderr()
    assert node.stop() == 0, node.stderr()


def test_nan_and_inf_in_the_middle_of_a_movement(client: Client, node: NodeProcess) -> None:
    rest(client)
    path = movement(6, "LT")
    half = 60 + 40  # rest, then well into the outbound movement
    client.feed(path[:half])
    before = settle(client, node)
    n = len(client.labels)
    assert n > 0
    values = [math.nan if k % 2 else math.inf for k in range(10)]  # 100 ms, within max_gap
    bad = client.stamped([(v, path[half][1], -v) for v in values])
    client.send(bad, period_s=0.01)
    client.feed(path[half:])
    counts = settle(client, node)
    assert len(client.labels) > n
    if int(counts["received"]) == client.sent:
        assert int(counts["nonfinite"]) == len(bad), counts
        # the movement carries on across the broken samples: filled in, not restarted
        assert int(counts["gaps_filled"]) >= len(bad) - 1, counts
        assert counts["movement_id"] == before["movement_id"] or int(counts["resets"]) >= 1
    else:  # pragma: no cover - a best-effort sample lost under load
        assert int(counts["nonfinite"]) >= 1, counts
    no_errors(counts)
    assert 1 <= lines(node, "(nonfinite)") <= 2
    assert node.stop() == 0, node.stderr()


def test_zero_stamps(client: Client, node: NodeProcess) -> None:
    start = movement(7, "BC")
    zeros = [client.pose(0, p) for p in start[:300]]  # a driver that never set the stamp
    started = time.monotonic()
    client.send(zeros, period_s=0.01)
    counts = settle(client, node)
    elapsed = time.monotonic() - started
    assert not client.labels
    if int(counts["received"]) == client.sent:
        assert int(counts["stamp_zero"]) == len(zeros), counts
    assert int(counts["stamp_zero"]) >= 1, counts
    assert 1 <= lines(node, "(stamp_zero)") <= max_throttled(elapsed, LOG_THROTTLE_S)
    counts = good_input_predicts(client, node, "BC")
    no_errors(counts)
    assert node.stop() == 0, node.stderr()


def circling(n: int, step_s: float) -> np.ndarray:
    """A hand that never rests: a circle of 0.3 m radius every 5 s (0.38 m/s)."""
    t = np.arange(n) * step_s
    w = 2 * math.pi / 5.0
    return np.column_stack([0.3 * np.cos(w * t), 0.3 * np.sin(w * t), 0.9 + 0.0 * t])


def test_a_30_minute_movement_without_rest(client: Client, node: NodeProcess) -> None:
    """30 minutes of stamps at 5 Hz, published in about 20 s: the movement is cut at
    max_points (3000 samples, 30 s at the model's 100 Hz) again and again, memory stays flat."""
    step_ns = 200_000_000  # 5 Hz stamps: within max_gap, each pose 20 grid samples
    poses = circling(30 * 60 * 5, step_ns / NS)
    msgs = client.stamped(poses, step_ns=step_ns)
    rss_start = vm_rss_mb(node.proc.pid)
    started = time.monotonic()
    client.send(msgs, period_s=0.002)
    counts = settle(client, node, timeout=120.0)
    elapsed = time.monotonic() - started
    rss_end = vm_rss_mb(node.proc.pid)
    assert client.labels, "no predictions during the long movement"
    received = int(counts["received"])
    # one cut per 3000 samples (150 poses) of an unbroken movement; a pose lost in DDS can
    # add a gap reset instead (3 lost in a row pass max_gap)
    cuts = int(counts["overlong_resets"]) + int(counts["gap_resets"])
    assert cuts >= 0.9 * received / 150, counts
    assert int(counts["overlong_resets"]) >= 1, counts
    no_errors(counts)
    assert rss_end < rss_start + 50, (rss_start, rss_end)  # no buffer grows with the movement
    assert 1 <= lines(node, "cut at max_points") <= max_throttled(elapsed + 2, 10.0)
    good_input_predicts(client, node)
    assert node.stop() == 0, node.stderr()


def _stream_in_background(client: Client, stop: threading.Event, label: str = "Box",
                          period_s: float = 0.01) -> threading.Thread:
    """Publish movements stamped at 100 Hz, one every ``period_s``, from a thread until
    ``stop``; the main thread spins. Rests and holds of 0.35 s of stamps: just over the 0.3 s
    that ends a movement, so that the node is rarely without one to predict."""
    moves = [movement(30 + k, label, rest=35) for k in range(4)]

    def run() -> None:
        k = 0
        next_t = time.monotonic()
        while not stop.is_set():
            for p in moves[k % len(moves)]:
                if stop.is_set():
                    return
                client.stamp_ns += STEP_NS
                client.pose_pub.publish(client.pose(client.stamp_ns, p))
                client.sent += 1
                next_t += period_s
                time.sleep(max(0.0, next_t - time.monotonic()))
            k += 1

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_model_file_replaced_while_the_node_reloads_it(client: Client, start_node, tmp_path: Path,
                                                       models: dict[str, Path]) -> None:
    """Atomic writes (rename over the file) while reloading: the node gets the old or the new
    model, never a mix. A writer that overwrites in place, caught half-way, is refused and the
    old model keeps running."""
    path = tmp_path / "live.npz"
    table, five = models["table"].read_bytes(), models["five"].read_bytes()
    path.write_bytes(table)
    node = start_node("-p", f"model_path:={path}", "-p", "threshold:=0.0")
    client.wait_ready(node)
    stop_writer, stop_poses = threading.Event(), threading.Event()

    def write() -> None:
        k = 0
        while not stop_writer.is_set():
            atomic_write_bytes(path, five if k % 2 else table)
            k += 1
            time.sleep(0.003)

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    poses = _stream_in_background(client, stop_poses)
    try:
        for _ in range(20):
            (result,) = client.set_params(model_path=str(path))
            assert result.successful, result.reason
            client.spin_for(0.2)
    finally:
        stop_writer.set()
        writer.join(10)
    assert client.classes and all(c in (TABLE, FIVE) for c in client.classes), client.classes
    n = len(client.labels)
    client.spin_for(1.0)
    assert len(client.labels) > n, "no predictions while the model was being replaced"

    half = five[: len(five) // 2]  # an in-place writer, caught half-way
    path.write_bytes(half)
    (result,) = client.set_params(model_path=str(path))
    assert not result.successful and str(path) in result.reason, result.reason
    path.write_bytes(five)  # the writer finishes: the reload works
    (result,) = client.set_params(model_path=str(path))
    assert result.successful, result.reason
    client.spin_until(lambda: client.classes[-1] == FIVE, 30.0, "the complete new model", node)
    n = len(client.labels)
    client.spin_for(2.0)
    stop_poses.set()
    poses.join(10)
    assert len(client.labels) > n
    assert all(len(p) == 5 for p, _ in client.probas[-5:])
    counts = settle(client, node)
    no_errors(counts)
    assert lines(node, "parameter change refused") == 1, node.stderr()
    assert node.stop() == 0, node.stderr()


# ----- memory after reloads -----
@pytest.fixture(scope="module")
def model_64(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 64-class model with 8 basis functions: a 143 MB gain table, built at every reload (with
    bench's 16, 273 MB and 2.5 times the CPU per build; a table left alive after a swap shows
    as plainly at either size)."""
    from promp_predictor.ros.bench import many_class_model

    path = tmp_path_factory.mktemp("model64") / "model64.npz"
    many_class_model(64, n_basis=8).save(path)
    return path


WARM_RELOADS = 3


@pytest.mark.parametrize("which", ["demo", "64_classes"])
def test_memory_after_100_reloads(which: str, client: Client, start_node, tmp_path: Path,
                                  request: pytest.FixtureRequest) -> None:
    """100 reloads of the model file while poses flow, so that every model predicts (50 a
    second: 100 took 52.6 s of CPU for 64 classes, against 33.9): node RSS afterwards within
    5% of RSS before them (only the active model stays in memory). Before is
    measured after ``WARM_RELOADS`` reloads: what the first ones allocate once (the builder
    thread's first model) is no leak; a leak grows with every reload. RSS before the first
    reload and 50 reloads in are printed too."""
    path = tmp_path / "model.npz"
    if which == "demo":
        shutil.copyfile(REPO / "promp_predictor" / "data" / "demo_model.npz", path)
    else:
        shutil.copyfile(request.getfixturevalue("model_64"), path)
    node = start_node("-p", f"model_path:={path}")
    client.wait_ready(node, timeout=120.0)
    stop = threading.Event()
    poses = _stream_in_background(client, stop, period_s=0.02)
    try:
        client.spin_for(3.0)  # first predictions: every lazy allocation done
        assert client.labels, node.stderr()
        rss = []
        for i in range(WARM_RELOADS + 100):
            if i in (0, WARM_RELOADS, WARM_RELOADS + 50):
                rss.append(vm_rss_mb(node.proc.pid))
            swaps = len(client.classes)
            (result,) = client.set_params(model_path=str(path))
            assert result.successful, result.reason
            client.spin_until(lambda s=swaps: len(client.classes) > s, 60.0,
                              f"swap {i + 1}", node)
            n = len(client.labels)
            client.spin_until(lambda m=n: len(client.labels) > m, 30.0,
                              f"a prediction with model {i + 1}", node)
        client.spin_for(2.0)
    finally:
        stop.set()
        poses.join(10)
    counts = settle(client, node)
    after = vm_rss_mb(node.proc.pid)
    first, before, half = rss
    print(f"node RSS, {which}: {first:.1f} MB before the first reload, {before:.1f} MB after "
          f"{WARM_RELOADS}, {half:.1f} MB 50 later, {after:.1f} MB 100 later "
          f"({100 * (after / before - 1):+.1f}%)")
    assert int(counts["model_swaps"]) == WARM_RELOADS + 100, counts
    no_errors(counts)
    assert after <= 1.05 * before, (before, after)
    assert node.stop() == 0, node.stderr()


# ----- two nodes -----
def test_two_nodes_side_by_side_without_cross_talk(domain_id: int, start_node,
                                                   models: dict[str, Path]) -> None:
    """A left and a right wrist node (``__ns:=/left`` and ``/right``), each with its own model:
    each gets only its own poses, predicts with its own classes and reports its own
    diagnostics."""
    left = start_node("-r", "__ns:=/left", "-p", f"model_path:={models['table']}",
                      "-p", "threshold:=0.0")
    right = start_node("-r", "__ns:=/right", "-p", f"model_path:={models['five']}",
                       "-p", "threshold:=0.0")
    drivers = {"left": Driver(domain_id, "left/promp_predictor"),
               "right": Driver(domain_id, "right/promp_predictor")}
    try:
        for name, proc in (("left", left), ("right", right)):
            drivers[name].wait_ready(proc.proc, timeout=60.0)
        assert drivers["left"].classes == TABLE and drivers["right"].classes == FIVE
        table = movement(8, "LB")
        five = synth.five_set(1, 1)[0].xyz
        five = np.concatenate([np.repeat(five[:1], 60, axis=0), five,
                               np.repeat(five[-1:], 60, axis=0)])
        sent = {"left": len(table), "right": len(five)}
        threads = [threading.Thread(target=_publish_series, args=(drivers[n], xyz), daemon=True)
                   for n, xyz in (("left", table), ("right", five))]
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            for d in drivers.values():
                d.executor.spin_once(timeout_sec=0.01)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not all(
                d.record.diagnostics and int(d.record.diagnostics[-1]["received"]) >= sent[n]
                for n, d in drivers.items()):
            for d in drivers.values():
                d.executor.spin_once(timeout_sec=0.01)
        for name, own in (("left", TABLE), ("right", FIVE)):
            rec = drivers[name].record
            last = rec.diagnostics[-1]
            assert int(last["received"]) == sent[name], (name, last)  # none of the other's
            assert last["classes"] == ",".join(own)
            assert rec.labels and all(lab in own for lab, _ in rec.labels), (name, rec.labels)
            assert int(last["frame_id"]) == 0 and int(last["jump"]) == 0
        assert drivers["left"].record.diagnostics[-1]["model_path"] == str(models["table"])
        assert drivers["right"].record.diagnostics[-1]["model_path"] == str(models["five"])
        # a parameter set on one node leaves the other alone
        from rclpy.parameter import Parameter

        future = drivers["left"].params.set_parameters([Parameter("threshold", value=0.5)])
        while not future.done():
            drivers["left"].executor.spin_once(timeout_sec=0.05)
        assert future.result().results[0].successful
        for name, value in (("left", 0.5), ("right", 0.0)):
            d = drivers[name]
            n = len(d.record.diagnostics)
            while len(d.record.diagnostics) < n + 2:
                d.executor.spin_once(timeout_sec=0.05)
            assert float(d.record.diagnostics[-1]["threshold"]) == value, name
    finally:
        for d in drivers.values():
            d.close()
    assert left.stop() == 0, left.stderr()
    assert right.stop() == 0, right.stderr()


def _publish_series(driver: Driver, xyz: np.ndarray) -> None:
    stamp = 1_700_000_000 * NS
    start = time.monotonic()
    for i, p in enumerate(xyz):
        time.sleep(max(0.0, start + i * 0.005 - time.monotonic()))
        stamp += STEP_NS
        driver.pose_pub.publish(driver.pose(stamp, p))
