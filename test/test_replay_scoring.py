"""The replay's pairing and scoring (promp_predictor.online.replay_scoring), without DDS: one pass,
and a bag's stream sent twice in a row (``ros2 bag play`` twice or ``--loop``: the same stamps
again), scored per pass and pooled."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from promp_predictor.constants import NONE_LABEL
from promp_predictor.core import load_model, make_method
from promp_predictor.online import OnlineTrace, SegmenterConfig, online_report, run_stream
from promp_predictor.online.passes import pass_span
from promp_predictor.online.replay_scoring import (
    ReplayCapture,
    format_replay_summary,
    pair,
    pass_starts,
    score,
    split_passes,
    traced,
    unrolled_segments,
)
from promp_predictor.recordings import bagfile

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
    c.published = [(i * 10 * MS, 100.0 + i * 0.01) for i in range(10)]
    c.goals = [(20 * MS, 100.025), (30 * MS, 100.035), (40 * MS, 100.046)]
    c.labels = [("None", 100.026), ("BC", 100.036), ("BC", 100.047)]
    c.diagnostics = [(101.0, {"received": 10, "slot_overwrites": 0})]
    return c


def test_a_pose_the_node_rejects_is_no_new_pass() -> None:
    """A pose the node rejects among those published (say a driver's stamp of 1 ns; which
    ones: ``passes.counted``) is scored as one pass, as the node saw it, not as a replay
    started again."""
    segments = [(20 * MS, 40 * MS, "BC"), (60 * MS, 80 * MS, "LT")]
    odd = capture()
    odd.published.insert(6, (1, 100.055))  # a stamp of 1 ns after the one of 50 ms
    stamps = [stamp for stamp, _ in odd.published]
    counts = [i != 6 for i in range(len(stamps))]
    gap = 0.015  # s: the poses are 10 ms apart
    report, figures = score(odd, stamps, segments, gap, counts)
    assert "passes" not in figures and figures["poses_published"] == 11
    clean, _ = score(capture(), [stamp for stamp, _ in capture().published], segments, gap)
    assert report == clean
    _, uncounted = score(odd, stamps, segments, gap)
    assert uncounted["passes"] == 2  # what every stamp counted made of it


def test_score_reports_accuracy_latency_and_what_was_left_unanswered() -> None:
    segments = [(20 * MS, 40 * MS, "BC"), (60 * MS, 80 * MS, "LT")]
    stamps = [stamp for stamp, _ in capture().published]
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


# ----- a bag's stream sent again: the same stamps, later -----
DEMO_BAG = Path(__file__).resolve().parents[1] / "bags" / "demo"
STEP_S, LATENCY_S = 0.01, 0.002  # a pose every 10 ms; each answer 2 ms after its pose


@pytest.fixture(scope="module")
def demo() -> dict:
    """The shipped bag's poses, movements and the node's answers to two passes of it (the
    online path without DDS: the node's own segmenter and predictor, time reset included)."""
    if not DEMO_BAG.exists():
        pytest.skip("no bags/demo in this tree")
    bag = bagfile.read_bag(DEMO_BAG)
    poses = [(p.stamp_ns, p.frame_id, p.xyz) for p in bag.poses]
    model = load_model(None)[1]
    out, seg = run_stream(poses + poses, make_method("default", model), SegmenterConfig(), 0.8)
    assert seg.counts["time_resets"] == 1
    half = next(i for i in range(1, len(out)) if out[i].stamp_ns < out[i - 1].stamp_ns)
    return {"stamps": [p.stamp_ns for p in bag.poses], "segments": bagfile.labelled_segments(bag),
            "classes": list(model.classes), "answers": [out[:half], out[half:]]}


def sent_in_passes(demo: dict, passes: int, relabel=None) -> ReplayCapture:
    """What the replay client records when the bag goes out ``passes`` times, one pass after the
    other (a second apart), and the node answers as ``run_stream`` did; ``relabel(pass, label)``
    changes the labels of a pass."""
    stamps = demo["stamps"]
    index = {s: i for i, s in enumerate(stamps)}
    span = len(stamps) * STEP_S + 1.0
    c = ReplayCapture(classes=[demo["classes"]])
    c.published = [(s, 100.0 + k * span + i * STEP_S) for k in range(passes)
                   for i, s in enumerate(stamps)]
    for k in range(passes):
        for o in demo["answers"][min(k, 1)]:
            t = 100.0 + k * span + index[o.stamp_ns] * STEP_S + LATENCY_S
            label = o.prediction.label or NONE_LABEL
            c.goals.append((o.stamp_ns, t))
            c.labels.append((relabel(k, label) if relabel else label, t + 1e-4))
    return c


def test_one_pass_is_scored_as_the_online_path_scores_it(demo: dict) -> None:
    """One pass of the shipped bag: the report of the node's answers, nothing about passes."""
    report, figures = score(sent_in_passes(demo, 1), demo["stamps"], demo["segments"])
    answers = demo["answers"][0]
    expected = online_report(demo["classes"], demo["segments"],
                             [(o.stamp_ns, o.prediction.label) for o in answers])
    assert report["latency_ms"]["p50"] == pytest.approx(1e3 * (LATENCY_S + 1e-4))
    assert {**report, "latency_ms": None} == {**expected, "latency_ms": None}
    assert report["movements"] == len(demo["segments"]) > 0 and "passes" not in figures
    answered = {o.stamp_ns for o in answers}
    assert figures["poses_published"] == len(demo["stamps"])
    assert figures["labels_received"] == figures["goals_received"] == len(answers)
    assert figures["answered_poses"] == len(answered) > 0 and figures["pairing"] == "index"
    assert figures["answered_poses"] + figures["unanswered_poses"] == len(demo["stamps"])


def test_the_stream_twice_is_two_passes_each_scored_as_one(demo: dict) -> None:
    """Before passes, the second pass's answers fell into the first pass's movements (12
    movements, not 24), its latencies were measured from the first pass's poses (p50 21.8 s
    with the demo model of then) and half the poses went uncounted (4266 of 8532 published)."""
    once, once_figures = score(sent_in_passes(demo, 1), demo["stamps"], demo["segments"])
    twice, figures = score(sent_in_passes(demo, 2), demo["stamps"] * 2, demo["segments"])
    for each in twice["passes"]:  # the same figures (the latencies up to float rounding)
        assert each["latency_ms"] == pytest.approx(once["latency_ms"])
        assert {**each, "latency_ms": None} == {**once, "latency_ms": None}
    assert twice["movements"] == 24 and twice["predictions"] == 2 * once["predictions"]
    for actual, row in once["confusion"].items():
        assert twice["confusion"][actual] == {k: 2 * v for k, v in row.items()}
    for key in ("first_correct", "last_correct", "precision"):
        assert twice[key] == once[key]
    assert twice["accuracy"] == pytest.approx(once["accuracy"])
    assert twice["decision_fraction"] == pytest.approx(once["decision_fraction"])
    assert twice["latency_ms"] == pytest.approx(once["latency_ms"])
    doubled = {k: 2 * v for k, v in once_figures.items() if k != "pairing"}
    assert figures == {**doubled, "pairing": "index", "passes": 2}
    json.dumps(twice)  # still valid JSON


def test_passes_that_answer_differently_are_not_mixed(demo: dict) -> None:
    """The second pass answers None throughout (say, the threshold was raised): its movements
    end wrong, the first pass's stay right; pooled, half of them end right."""
    c = sent_in_passes(demo, 2, relabel=lambda k, label: NONE_LABEL if k else label)
    report, _ = score(c, demo["stamps"] * 2, demo["segments"])
    first, second = report["passes"]
    once, _ = score(sent_in_passes(demo, 1), demo["stamps"], demo["segments"])
    assert first["last_correct"] == once["last_correct"] and once["last_correct"]["all"] > 0.5
    assert second["last_correct"]["all"] == 0.0 and second["first_correct"]["all"] == 0.0
    assert report["last_correct"]["all"] == pytest.approx(once["last_correct"]["all"] / 2)
    assert report["first_correct"]["all"] == pytest.approx(once["first_correct"]["all"] / 2)
    trace = OnlineTrace()
    passes = split_passes(c, demo["stamps"] * 2, demo["segments"], 500_000_000)
    trace.record(demo["classes"], unrolled_segments(passes), traced(c, passes), 0.8)
    assert trace.report()["confusion"] == report["confusion"]  # the pictures agree


def test_a_lost_message_is_paired_within_its_pass(demo: dict) -> None:
    c = sent_in_passes(demo, 2)
    n = len(c.goals) // 2
    del c.goals[10]  # the first pass lost a goal, the second a label: equal counts overall
    del c.labels[n + 10]
    report, figures = score(c, demo["stamps"] * 2, demo["segments"])
    assert figures["pairing"] == "receive_time" and figures["goals_received"] == 2 * n - 1
    once, _ = score(sent_in_passes(demo, 1), demo["stamps"], demo["segments"])
    assert [p["predictions"] for p in report["passes"]] == [once["predictions"],
                                                            once["predictions"] - 1]
    # the label of the lost goal answers the goal before it, not one of the other pass (~43 s)
    assert report["latency_ms"]["max"] == pytest.approx(1e3 * (STEP_S + LATENCY_S + 1e-4))


def test_a_small_step_back_is_no_new_pass() -> None:
    # a late pose, the replay again from the start, then a step back of 0.52 s
    ms = [0, 1000, 2000, 1950, 3000, 4000, 0, 1000, 1620, 1100]
    assert pass_starts([s * MS for s in ms], 500 * MS) == [0, 6, 9]
    assert pass_starts([], 500 * MS) == [0]


@pytest.mark.parametrize("passes", [2, 4])
def test_truth_laid_end_to_end_goes_to_the_passes_played_from_its_own_pass(
        demo: dict, passes: int) -> None:
    """A looped recording labelled by ``label`` (its two passes' ground truth end to end,
    ``passes``) replayed once or twice (2 or 4 passes sent): each pass sent is scored against
    its own pass's movements, as with one pass's ground truth and the stamps sent again."""
    span = pass_span(demo["stamps"])
    laid = demo["segments"] + [(a + span, b + span, lab) for a, b, lab in demo["segments"]]
    capture = sent_in_passes(demo, passes)
    expected, expected_figures = score(capture, demo["stamps"] * passes, demo["segments"])
    report, figures = score(capture, demo["stamps"] * passes, laid)
    assert report["movements"] == passes * len(demo["segments"])
    assert {**report, "latency_ms": None} == {**expected, "latency_ms": None}
    assert figures == expected_figures
