"""Tests of the false alarms of an online run (promp_predictor.online.false_alarms) and of the
scores of what is published (report.online_report)."""

from __future__ import annotations

import json

import pytest

from promp_predictor.online import format_online_report, online_report
from promp_predictor.online.false_alarms import TAIL_S, false_alarms, gaps_of

S = 1_000_000_000  # ns
SEGMENTS = [(1 * S, 2 * S, "a"), (4 * S, 5 * S, "b"), (7 * S, 8 * S, "a")]


def test_gaps_around_the_movements() -> None:
    gaps = gaps_of(SEGMENTS)
    assert len(gaps) == len(SEGMENTS) + 1  # before the first, between, after the last
    assert gaps[0][2] is None and [g[2] for g in gaps[1:]] == ["a", "b", "a"]
    assert gaps[1][:2] == (2 * S, 4 * S)


def test_tail_is_not_a_false_alarm_but_a_return_is() -> None:
    preds = [(int(2.1 * S), "a"), (int(2.3 * S), "a"),  # the tail: own label, within TAIL_S
             (int(2.4 * S), None), (int(2.45 * S), "a"),  # after a None: no tail any more
             (int(5.1 * S), "a"),  # another class right after b: a false alarm
             (int(8.2 * S), "a"), (int(8.0 * S + TAIL_S * S + 1), "a"),  # tail, then too late
             (int(1.5 * S), "a"), (int(0.5 * S), None)]  # inside a movement; a None at rest
    fa = false_alarms(SEGMENTS, preds, ["a", "b"])
    assert fa["tail_predictions"] == 3
    assert fa["gap_alarm"] == [False, True, True, True]
    assert fa["gaps_with_label"] == 3 and fa["gap_share"] == pytest.approx(0.75)
    assert fa["predictions"] == 5  # outside, tails left out
    assert fa["labelled"] == 3 and fa["labelled_share"] == pytest.approx(0.6)
    assert fa["no_reach"] == {"a": 3, "b": 0, "None": 2}
    assert fa["labelled_seconds"] > 0


def test_silent_run_has_no_false_alarm_and_published_precision_counts_outside() -> None:
    inside = [(int(1.5 * S), "a"), (int(4.5 * S), "b"), (int(7.5 * S), "a")]
    silent = online_report(["a", "b"], SEGMENTS, [*inside, (int(3 * S), None)])
    assert silent["false_alarms"]["gaps_with_label"] == 0
    assert silent["false_alarms"]["labelled_share"] == 0.0
    assert silent["precision_published"] == {"a": 1.0, "b": 1.0}
    loud = online_report(["a", "b"], SEGMENTS, [*inside, (int(3 * S), "b"), (int(6 * S), "b")])
    assert loud["precision"] == {"a": 1.0, "b": 1.0}  # inside the movements: all right
    assert loud["precision_published"] == {"a": 1.0, "b": pytest.approx(1 / 3)}
    assert loud["false_alarms"]["gaps_with_label"] == 2
    json.dumps(loud, allow_nan=False)
    text = format_online_report(loud)
    assert "no reach" in text and "false alarms: a class label in 2 of 4 gaps" in text
    assert "precision published" in text
