"""Shared fixtures: the seeded synthetic table sets and a model learned from them."""

from __future__ import annotations

import itertools
import os

import numpy as np
import pytest

from promp_predictor import synth
from promp_predictor.dataset import Movement, resample
from promp_predictor.model import MovementModel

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


_own_domains = itertools.count()


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A DDS domain in 200-232 for one test, for the suites that do not pick their own
    (test_node.py picks 40-99, manual runs 100-199): on a machine shared with other test runs, a
    node of theirs in the same domain would answer for ours."""
    d = 200 + (os.getpid() + next(_own_domains)) % 33
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(d))
    monkeypatch.setenv("ROS_STATIC_PEERS", "")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return d
