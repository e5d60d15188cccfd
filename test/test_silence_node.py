"""The silence over DDS: the shipped demo bag replayed through the node with the shipped demo
model (threshold 0.8), scored on what the node published, and its reasons counted in
/diagnostics."""

from __future__ import annotations

from pathlib import Path

from promp_predictor.ros.replay import replay_bag

DEMO_BAG = Path(__file__).resolve().parents[1] / "bags" / "demo"


def test_the_node_is_silent_between_movements_and_says_why(domain_id: int) -> None:
    report = replay_bag(DEMO_BAG, rate=2.0, domain_id=domain_id)
    replay = report["replay"]
    assert replay["node_returncode"] == 0, replay["node_stderr_tail"]
    alarms = report["false_alarms"]
    assert alarms["gaps"] == report["movements"] + 1 and alarms["predictions"] > 0
    assert alarms["gaps_with_label"] <= 0.05 * alarms["gaps"], alarms["gap_alarm"]
    assert alarms["labelled_share"] <= 0.02
    assert report["last_correct"]["all"] >= 0.9
    counts = report["counts"]  # the node's /diagnostics: each reason its None labels had
    assert int(counts["none_return"]) > 0 and int(counts["none_rest"]) >= report["movements"]
    assert int(counts["none_undecided"]) > 0 and "none_unknown_target" in counts
