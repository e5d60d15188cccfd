"""Two wrists (issue 36): two nodes side by side in one DDS domain, namespaces ``left`` and
``right``, each on a pose topic of its own and fed its own stream at the same time (a driver
process each, as ``bench --e2e --wrists 2`` runs them): each answers every pose the
deterministic ``stream`` answers on its stream, and none of the other's. Only counts: the
latencies are the benchmark's to print."""

from __future__ import annotations

from pathlib import Path

from promp_predictor.ros.bench_e2e import NodeSetup
from promp_predictor.ros.bench_wrists import WRISTS, side_by_side, wrist_jobs, wrist_pose_topic

STREAM_S, RATE_HZ = 4.0, 100.0  # a reach, its hold and return, and the next one's start


def test_two_nodes_side_by_side_each_answer_their_own_poses(tmp_path: Path,
                                                            domain_id: int) -> None:
    jobs = wrist_jobs(STREAM_S, RATE_HZ, domain_id, NodeSetup(), tmp_path)
    left, right = (jobs[w]["expected"] for w in WRISTS)
    assert left and right and left != right  # two streams of their own
    for wrist in WRISTS:  # the user's command line: a namespace and ~/pose remapped
        assert jobs[wrist]["setup"]["namespace"] == wrist
        assert f"~/pose:={wrist_pose_topic(wrist)}" in jobs[wrist]["setup"]["ros_args"]
    rows = side_by_side(jobs, tmp_path, 120.0)
    for wrist, row in rows.items():
        assert row["returncode"] == 0, (wrist, row["stderr_tail"])
        assert row["poses"] == int(STREAM_S * RATE_HZ), (wrist, row)
        assert row["received"] == row["poses"], (wrist, row)  # its own poses, none of the other's
        assert row["stream_predictions"] == len(jobs[wrist]["expected"]), (wrist, row)
        assert row["missed"] == 0 and row["skipped"] == 0, (wrist, row)  # every pose answered
        assert row["answered"] == row["stream_predictions"], (wrist, row)  # and no other own one
        assert row["foreign"] == 0, (wrist, row)  # no answer to a pose it was not sent
