"""Shared fixtures: the seeded synthetic table sets, a model learned from them, and the DDS
domain of a test."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import numpy as np
import pytest
from ros_helpers import leased_domain

from promp_predictor.core import Movement, MovementModel, resample, synth
from promp_predictor.core.compiled import compile_learning
from promp_predictor.ros.ros_env import ros_env

TRAIN_SEED, TEST_SEED = 1, 2
TRAIN_PER_CLASS, TEST_PER_CLASS = 40, 6


@pytest.fixture(scope="session")
def table_train() -> list[Movement]:
    """160 training movements, 40 per table class, persons cycling."""
    return synth.table_set(TRAIN_SEED, dict.fromkeys(synth.TABLE_LABELS, TRAIN_PER_CLASS))


@pytest.fixture(scope="session")
def table_test() -> list[Movement]:
    """24 test movements, 6 per table class, from their own seed."""
    return synth.table_set(TEST_SEED, dict.fromkeys(synth.TABLE_LABELS, TEST_PER_CLASS))


@pytest.fixture(scope="session")
def table_model(table_train: list[Movement]) -> MovementModel:
    return MovementModel.from_movements(table_train, metadata={"dataset": "table_set(1, 40)"})


@pytest.fixture(scope="session")
def holdout_trajs(table_test: list[Movement], table_model: MovementModel) -> list[np.ndarray]:
    """The test movements resampled at the model's rate, as the methods take them."""
    return [resample(m.t, m.xyz, table_model.rate_hz) for m in table_test]


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """The DDS domain of one test, held for it alone on this machine (``leased_domain``), and
    this process's environment confined to it on loopback. Every test that starts DDS takes it:
    a node of another test or test run in the same domain would answer for ours."""
    with leased_domain() as d:
        for key, value in ros_env(d, base={}).items():
            monkeypatch.setenv(key, value)
        monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
        yield d


# The longest tests (seconds on an idle CI machine with 4 workers, from --durations), started
# first: with ``--dist load --maxschedchunk 1`` each worker takes the next longest free test, so
# that no long test starts late and keeps one worker busy after the others have finished.
LONGEST_S = {
    "test_soak.py::test_soak_two_minutes": 134,
    "test_packaging.py::test_wheel_installs_with_its_dependencies_and_runs": 75,
    "test_node_faults.py::test_memory_after_100_reloads": 75,
    "test_readme.py::test_the_readme_walk_through_runs": 67,
    "test_colcon.py::test_colcon_build_installs_a_working_node": 37,
    "test_recordings.py::test_label_and_stream_score_like_the_true_labels": 32,
    "test_node_adaptation.py::test_the_node_adapts_to_a_person_and_a_reset_starts_the_next": 31,
    "test_load.py::test_every_pose_of_a_movement_is_answered_at_100_hz": 29,
    "test_readme.py::test_the_readme_real_data_line_runs": 29,
    "test_silence_node.py::test_the_node_is_silent_between_movements_and_says_why": 27,
    "test_load.py::test_at_500_hz_every_pose_is_answered_or_counted_as_skipped": 26,
    "test_packaging.py::test_editable_install_with_the_setuptools_pip_picks": 24,
    "test_load.py::test_1000_hz_stays_up_and_reports_its_staleness": 23,
    "test_node_faults.py::test_a_30_minute_movement_without_rest": 23,
    "test_recordings.py::test_stream_of_a_user_topic_with_pictures": 23,
    "test_node.py::test_bag_replay_through_the_node": 20,
    "test_assist_ros.py::test_the_node_commits_and_the_robot_acts_on_it": 18,
    "test_recordings.py::test_bench_e2e_over_a_recording": 17,
    "test_adaptation.py::test_stream_adapts_on_each_reach_and_refuses_the_returns": 17,
    "test_node.py::test_a_replay_played_again_is_a_time_reset": 15,
    "test_node.py::test_threshold_and_range_checks": 14,
    "test_node_faults.py::test_model_file_replaced_while_the_node_reloads_it": 13,
}


def pytest_sessionstart(session: pytest.Session) -> None:
    """Before the workers start (xdist's own hook runs last): numba's cache filled once
    (``core.compiled``), so that the nodes and commands the tests start side by side load the
    compiled loops instead of each compiling them (in a fresh clone: about 23 s of CPU and tens
    of MB in every process started before the cache is written). Its two halves side by side,
    one in a subprocess: 14 s of CPU and 8 s, so about 14 s of wall instead of 22."""
    if hasattr(session.config, "workerinput"):
        return
    filters = subprocess.Popen([sys.executable, "-m", "promp_predictor.core.compiled",
                                "--half", "filters"], stdout=subprocess.DEVNULL)
    compile_learning()
    assert filters.wait(timeout=600) == 0, "python -m promp_predictor.core.compiled failed"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The ``LONGEST_S`` tests first, longest first; the others in their order."""
    def expected_s(item: pytest.Item) -> float:
        name = item.nodeid.split("[")[0].removeprefix("test/")
        return LONGEST_S.get(name, 0.0)

    items.sort(key=lambda item: -expected_s(item))  # stable: the rest keep their order
