"""Load held (issue 10): the node over DDS at 100 Hz and 360 Hz input classifies every pose of a
movement, as the deterministic ``stream`` does on the same input; at 1000 Hz it stays up and its
staleness is reported. Short runs of ``bench --e2e``; the figures of the full runs are in the
README. Nothing here asserts on timing."""

from __future__ import annotations

import pytest

from promp_predictor.ros.bench_e2e import run_e2e


@pytest.mark.parametrize("rate_hz", [100.0, 360.0])
def test_every_pose_is_classified(rate_hz: float, domain_id: int) -> None:
    r = run_e2e(12.0, rates_hz=(rate_hz,), domain_id=domain_id)["runs"][str(int(rate_hz))]
    assert r["received"] == r["poses"], r  # poses in = poses received
    assert r["stream_predictions"] > 0
    assert r["answered_poses"] == r["stream_predictions"], r  # = the deterministic stream
    assert r["never_classified"] == 0, r
    assert r["node_returncode"] == 0


def test_1000_hz_stays_up_and_reports_its_staleness(domain_id: int) -> None:
    r = run_e2e(6.0, rates_hz=(1000.0,), domain_id=domain_id)["runs"]["1000"]
    assert 0 < r["received"] <= r["poses"]
    assert 0 < r["answered_poses"] <= r["stream_predictions"]
    assert r["node_returncode"] == 0  # stopped cleanly after the run
    for key in ("p50", "p99", "max"):
        assert r["latency_ms"][key] > 0  # staleness: pose published to label received
