"""Shared fixtures: the seeded synthetic table sets, a model learned from them, and the DDS
domain of a test."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from ros_helpers import leased_domain

from promp_predictor.core import Movement, MovementModel, resample, synth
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
