"""Tests of the online report (promp_predictor.online.report)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from promp_predictor.online import format_online_report, online_report

SEGMENTS = [(0, 100, "a"), (200, 300, "b"), (400, 500, "a"), (600, 700, "b")]
PREDICTIONS = [
    (10, None), (20, "b"), (50, "a"), (80, "a"),  # first decided wrong, ends right from 50%
    (150, "a"),  # between movements: the tail of the first (its own label)
    (210, "b"), (250, "a"), (290, "b"), (300, "b"),  # first right, ends right from 90%
    (410, "a"), (450, None),  # first right, ends undecided
    (550, "b"),  # a false alarm; the last movement gets no prediction at all
]
KEYS = {"classes", "movements", "predictions", "confusion", "first_correct", "last_correct",
        "accuracy", "precision", "decision_fraction", "latency_ms", "unknown_classes",
        "false_alarms", "precision_published"}


@pytest.fixture
def report() -> dict:
    return online_report(["a", "b", "c"], SEGMENTS, PREDICTIONS, [1.0, 2.0, 3.0, 4.0, 100.0])


def test_keys(report: dict) -> None:
    assert set(report) == KEYS
    assert set(report["latency_ms"]) == {"p50", "p99", "max"}
    assert set(report["first_correct"]) == set(report["last_correct"]) == {"a", "b", "c", "all"}
    assert set(report["precision"]) == {"a", "b", "c"}
    assert report["unknown_classes"] == []
    assert online_report(["a"], SEGMENTS, PREDICTIONS)["unknown_classes"] == sorted(
        {s[2] for s in SEGMENTS} - {"a"})  # what the model cannot name
    json.dumps(report, allow_nan=False)


def test_values(report: dict) -> None:
    assert report["classes"] == ["a", "b", "c"]
    assert report["movements"] == 4 and report["predictions"] == 10
    assert report["confusion"] == {
        "a": {"a": 3, "b": 1, "c": 0, "None": 2},
        "b": {"a": 1, "b": 3, "c": 0, "None": 0},
        "c": {"a": 0, "b": 0, "c": 0, "None": 0},
    }
    assert report["first_correct"] == {"a": 0.5, "b": 0.5, "c": None, "all": 0.5}
    assert report["last_correct"] == {"a": 0.5, "b": 0.5, "c": None, "all": 0.5}
    assert report["accuracy"] == pytest.approx(0.6)
    assert report["precision"] == {"a": 0.75, "b": 0.75, "c": 0.0}
    assert report["decision_fraction"] == pytest.approx(0.7)
    lat = report["latency_ms"]
    assert lat["p50"] == 3.0 and lat["max"] == 100.0
    assert lat["p99"] == pytest.approx(np.percentile([1, 2, 3, 4, 100], 99))


def test_without_latencies_or_predictions() -> None:
    r = online_report(["a", "b"], SEGMENTS, [])
    assert r["latency_ms"] == {"p50": None, "p99": None, "max": None}
    assert r["first_correct"]["all"] == 0.0 and r["last_correct"]["all"] == 0.0
    assert r["accuracy"] is None and r["decision_fraction"] is None
    assert r["precision"] == {"a": 0.0, "b": 0.0}
    json.dumps(r, allow_nan=False)
    assert online_report(["a"], [], [], [])["latency_ms"]["p50"] is None


def test_unknown_labels_are_added() -> None:
    r = online_report(["a"], [(0, 10, "z")], [(5, "q")])
    assert r["classes"] == ["a", "q", "z"]
    assert r["confusion"]["z"]["q"] == 1


def test_format(report: dict) -> None:
    text = format_online_report(report)
    for part in ("Table 5", "Table 6", "None", "All", "precision", "decision fraction",
                 "p99", "60.0%", "70.0%"):
        assert part in text
    assert "latency" not in format_online_report(online_report(["a", "b"], SEGMENTS, []))
    assert not math.isnan(report["accuracy"])
