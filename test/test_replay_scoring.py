"""The replay's pairing and scoring (promp_predictor.replay_scoring), without DDS."""

from __future__ import annotations

import pytest

from promp_predictor.replay_scoring import ReplayCapture, format_replay_summary, pair, score

MS = 1_000_000  # ns


def test_equal_counts_pair_by_index() -> None:
    goals = [(10, 1.0), (20, 2.0), (30, 3.0)]
    labels = [("A", 1.5), ("None", 2.5), ("B", 3.5)]
    assert pair(goals, labels) == ([(10, "A", 1.5), (20, "None", 2.5), (30, "B", 3.5)], "index")


def test_a_lost_goal_pairs_each_label_with_the_newest_goal_before_it() -> None:
    goals = [(10, 1.0), (30, 3.0)]  # the goal of stamp 20 was lost
    labels = [("A", 1.1), ("B", 2.1), ("C", 3.1), ("D", 0.5)]  # D came before any goal
    pairs, how = pair(goals, labels)
    assert how == "receive_time"
    assert pairs == [(10, "A", 1.1), (10, "B", 2.1), (30, "C", 3.1)]


def capture() -> ReplayCapture:
    """Poses at 0..90 ms; movement BC over 20-40 ms (answered), LT over 60-80 ms (not)."""
    c = ReplayCapture(classes=[["BC", "LT"]])
    c.published = {i * 10 * MS: 100.0 + i * 0.01 for i in range(10)}
    c.goals = [(20 * MS, 100.025), (30 * MS, 100.035), (40 * MS, 100.046)]
    c.labels = [("None", 100.026), ("BC", 100.036), ("BC", 100.047)]
    c.diagnostics = [(101.0, {"received": 10, "slot_overwrites": 0})]
    return c


def test_score_reports_accuracy_latency_and_what_was_left_unanswered() -> None:
    segments = [(20 * MS, 40 * MS, "BC"), (60 * MS, 80 * MS, "LT")]
    stamps = sorted(capture().published)
    report, figures = score(capture(), stamps, segments)
    assert report["movements"] == 2 and report["predictions"] == 3
    assert report["confusion"]["BC"] == {"BC": 2, "LT": 0, "None": 1}
    assert report["last_correct"]["BC"] == 1.0 and report["last_correct"]["LT"] == 0.0
    assert report["latency_ms"]["p50"] == pytest.approx(6.0)
    assert report["latency_ms"]["max"] == pytest.approx(7.0)
    assert figures == {"poses_published": 10, "labels_received": 3, "goals_received": 3,
                       "pairing": "index", "answered_poses": 3, "unanswered_poses": 7,
                       "unanswered_in_movements": 3, "movements_without_predictions": 1}
    line = format_replay_summary({"replay": figures, "counts": capture().diagnostics[-1][1]})
    assert line.startswith("10 poses published, 10 received by the node, 3 labels, 7 poses")
