"""``evaluate --assist`` and ``stream --assist``: the robot in the loop from the command line, on
small synthetic sets (two classes, persons anna, ben and carla; dmitri's movements to test on)
and a small synthetic recording, called in-process."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_cli import PNG_MAGIC
from test_forecast_cli import make_sets, run

from promp_predictor.core import synth
from promp_predictor.core.assist.policies import POLICIES
from promp_predictor.recordings import bagfile

SCORES = {"reaches", "task_s", "idle_s", "wait_s", "safety_s", "lead_median_s",
          "lead_median_committed_s", "committed_share", "commitments_per_100", "wrong_per_100"}


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return make_sets(tmp_path_factory.mktemp("assist_cli"))


def test_evaluate_assist_lopo_scores_every_policy_with_rules_tuned_per_fold(
        sets: dict[Path, str]) -> None:
    """LOPO over three persons: every policy scored on all 18 movements, the reactive robot
    never commits and waits a travel time at least, the tuned rules are recorded per fold,
    the curves of the tuned policies are there, and ``--plot`` draws the lead picture."""
    out, plot = sets["root"] / "lopo.json", sets["root"] / "lopo.png"
    rc, stdout, stderr = run(["evaluate", str(sets["persons"]), "--lopo", "--assist",
                              "--methods", "euclidean", "--fractions", "0.5", "--jobs", "1",
                              "--json", str(out), "--plot", str(plot), "--quiet"])
    assert rc == 0, stderr
    report = json.loads(out.read_text())["assist"]
    assert set(report["policies"]) == set(POLICIES)
    for name, s in report["policies"].items():
        assert SCORES <= set(s) and s["reaches"] == 18, (name, s)
    reactive = report["policies"]["reactive"]
    assert reactive["commitments_per_100"] == 0 and reactive["lead_median_s"] == 0
    assert reactive["wait_s"] >= 18 * 0.1  # it learns where the hand stopped, then travels
    assert set(report["rules"]) == {"anna", "ben", "carla"}
    assert report["rules"]["anna"]["commitment"]["rule"] == "expected_gain"
    assert {"threshold", "commitment"} <= set(report["curves"])
    assert "the robot in the loop" in stdout and "commitment" in stdout
    picture = plot.with_name("lopo_assist_lead.png")
    assert picture.read_bytes()[:8] == PNG_MAGIC


def test_evaluate_assist_without_training_data_uses_the_default_rules(
        sets: dict[Path, str]) -> None:
    """``--model`` without ``--train``: nothing to tune on; the paper's rule and the default
    expected-gain rule, said so."""
    out = sets["root"] / "model.json"
    rc, _, stderr = run(["evaluate", str(sets["test"]), "--model", str(sets["model"]),
                         "--assist", "--methods", "euclidean", "--fractions", "0.5",
                         "--json", str(out)])
    assert rc == 0, stderr
    report = json.loads(out.read_text())["assist"]
    assert report["rules"]["test"]["commitment"]["price"] == 4.0
    assert report["policies"]["commitment"]["reaches"] == 6
    assert "no --train to tune the rules on" in stderr


def test_stream_assist_tunes_and_writes_the_rule(tmp_path: Path) -> None:
    """``stream --assist --tune`` on a synthetic recording: the three policies over its
    reaches (its returns counted apart), the candidates ranked, the proposed rule written as
    the node's parameters, keeping what the file held; ``--plot`` draws the timeline."""
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=5, movements_per_class=1)
    params = tmp_path / "params.yaml"
    params.write_text("promp_predictor:\n  ros__parameters:\n    threshold: 0.7  # mine\n")
    out = tmp_path / "assist.json"
    rc, stdout, stderr = run(["stream", str(bag), "--assist", "--tune", "--json", str(out),
                              "--write-params", str(params), "--plot", str(tmp_path / "pics"),
                              "--quiet"])
    assert rc == 0, stderr
    report = json.loads(out.read_text())
    assert set(report["policies"]) == {"reactive", "first_label", "commitment"}
    assert report["policies"]["reactive"]["reaches"] == 4 and report["returns"] == 4
    tuning = report["tuning"]
    assert len(tuning) == 56 and report["proposed"]["rule"] == "expected_gain"
    assert tuning[0]["task_s"] == min(r["task_s"] for r in tuning
                                      if r["wrong_per_100"] <= tuning[0]["wrong_per_100"])
    written = params.read_text()
    assert "threshold: 0.7  # mine" in written and "commitment_rule: expected_gain" in written
    assert f"commitment_price: {report['proposed']['price']}" in written
    for name in ("assist_timeline.png", "assist_lead.png"):
        assert (tmp_path / "pics" / name).read_bytes()[:8] == PNG_MAGIC
    assert "proposed: the first" in stdout


def test_stream_sweep_assist_proposes_a_threshold_by_the_task(tmp_path: Path) -> None:
    """``stream --sweep --assist``: beside the precision table, the same thresholds by the
    robot's task, one of them proposed."""
    bag = tmp_path / "bag"
    bagfile.synth_bag(bag, seed=5, movements_per_class=1)
    rc, stdout, stderr = run(["stream", str(bag), "--sweep", "0.6:0.9:0.1", "--assist",
                              "--quiet"])
    assert rc == 0, stderr
    assert "by the robot's task" in stdout
    assert "proposed by the task: commitment_rule threshold, commitment_threshold" in stdout


@pytest.mark.parametrize("argv, message", [
    (["evaluate", "D", "--lopo", "--robot", "r.yaml"], "--robot"),
    (["stream", "B", "--tune"], "--tune"),
    (["stream", "B", "--assist", "--forecast"], "does not go with --forecast"),
    (["stream", "B", "--assist", "--sweep", "0.5:0.9:0.1", "--tune"], "one or the other"),
])
def test_assist_options_without_their_mode_are_refused(argv: list[str], message: str) -> None:
    """Refused before anything is read: one line naming the option."""
    rc, _, stderr = run(argv)
    assert rc == 1 and message in stderr, stderr


def test_a_bad_robot_file_names_itself(sets: dict[str, Path], tmp_path: Path) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text("robot:\n  max_speed: -1.0\n")
    rc, _, stderr = run(["evaluate", str(sets["test"]), "--model", str(sets["model"]),
                         "--assist", "--robot", str(robot), "--methods", "euclidean",
                         "--fractions", "0.5"])
    assert rc != 0 and str(robot) in stderr and "max_speed" in stderr


def test_stream_assist_refuses_a_recording_played_twice(tmp_path: Path) -> None:
    """Stamps that go back (a bag of a replay played twice): one pass only, said so."""
    from promp_predictor.constants import NS, POSE_TOPIC, STAMP0_NS

    stream = synth.continuous_stream(9, 1, person="ben")
    stamps = [STAMP0_NS + round(t * NS) for t in stream.t]
    span = stamps[-1] - stamps[0] + NS
    poses = [(bag + k * span, bagfile.pose_bytes(s, x)) for k in range(2)
             for bag, s, x in zip(stamps, stamps, stream.xyz)]
    bag = tmp_path / "twice"
    bagfile._write_atomic(bag, False, "sqlite3", POSE_TOPIC, poses, None)
    rc, _, stderr = run(["stream", str(bag), "--assist"])
    assert rc == 1 and "played more than once" in stderr, stderr
