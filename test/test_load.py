"""Load held (issues 10 and 24): the node over DDS at 100 Hz input classifies every pose of a
movement, as the deterministic ``stream`` does on the same input; at 500 Hz every pose is
answered or counted as skipped; at 1000 Hz it stays
up and its staleness is reported. Short runs of ``bench --e2e``, the node alone (the bare rclpy
echo beside it, the floor, is run over a recording in ``test_recordings``); the figures of the
full runs are in docs/performance.md. Nothing here asserts on timing: only counts."""

from __future__ import annotations

from promp_predictor.ros.bench_e2e import run_e2e

STREAM_S = 4.0  # a reach, its hold and return, and the next one's start (195 predictions at
# 100 Hz)


def run_node(rate_hz: float, domain_id: int) -> dict:
    r = run_e2e(STREAM_S, rates_hz=(rate_hz,), domain_id=domain_id, with_echo=False)
    node = r["runs"][f"{rate_hz:g}"]["node"]
    assert node["received"] == node["poses"], node  # poses in = poses received
    assert node["stream_predictions"] > 0 and node["returncode"] == 0, node
    return node


def test_every_pose_of_a_movement_is_answered_at_100_hz(domain_id: int) -> None:
    node = run_node(100.0, domain_id)
    assert node["missed"] == 0, node  # every pose the deterministic stream predicts after
    assert node["skipped"] == 0, node


def test_at_500_hz_every_pose_is_answered_or_counted_as_skipped(domain_id: int) -> None:
    """At 500 Hz the node answers every pose on an idle machine of this kind (docs/performance.md);
    on a busy one it may fall behind, and then it answers the newest pose: each one it did not
    answer is a snapshot it counted as skipped (``slot_overwrites``), none is lost unsaid."""
    node = run_node(500.0, domain_id)
    assert node["missed"] <= node["skipped"], node
    assert node["stream_predictions"] - node["missed"] > node["stream_predictions"] // 2, node


def test_1000_hz_stays_up_and_reports_its_staleness(domain_id: int) -> None:
    runs = run_e2e(3.0, rates_hz=(1000.0,), domain_id=domain_id, with_echo=False)["runs"]
    r = runs["1000"]["node"]
    assert 0 < r["received"] <= r["poses"]
    assert 0 < r["stream_predictions"] - r["missed"] <= r["stream_predictions"]
    assert r["returncode"] == 0  # stopped cleanly after the run
    for key in ("p50", "p99", "max"):
        assert r["latency_ms"][key] > 0  # staleness: pose published to label received
