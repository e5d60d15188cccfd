"""Tests of the seeded synthetic generator (promp_predictor.core.synth)."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core import Movement, load_dataset, synth, write_dataset

PHASE = np.linspace(0.0, 1.0, 101)


def on_phase(m: Movement) -> np.ndarray:
    """A movement resampled on PHASE (normalised time), (101, 3)."""
    phase = m.t / m.t[-1]
    return np.column_stack([np.interp(PHASE, phase, m.xyz[:, k]) for k in range(3)])


def class_mean(movements: list[Movement], label: str) -> np.ndarray:
    return np.mean([on_phase(m) for m in movements if m.label == label], axis=0)


@pytest.fixture(scope="module")
def paper() -> dict[str, list[Movement]]:
    return synth.paper_sets(0)


@pytest.fixture(scope="module")
def five() -> dict[str, list[Movement]]:
    return synth.five_sets(0)


def test_table_set_is_deterministic_by_seed(tmp_path: Path) -> None:
    counts = {"Box": 3, "LB": 2}
    a, b, c = synth.table_set(7, counts), synth.table_set(7, counts), synth.table_set(8, counts)
    assert [m.label for m in a] == ["Box"] * 3 + ["LB"] * 2
    for ma, mb in zip(a, b):
        assert np.array_equal(ma.t, mb.t) and np.array_equal(ma.xyz, mb.xyz)
    assert not np.array_equal(a[0].xyz, c[0].xyz)
    write_dataset(tmp_path / "a", a)
    write_dataset(tmp_path / "b", b)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.csv"))
    assert len(files) == 5
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()


def test_paper_set_sizes(paper: dict[str, list[Movement]]) -> None:
    sizes = {name: Counter(m.label for m in ms) for name, ms in paper.items()}
    assert sizes == {
        "train800": dict.fromkeys(synth.TABLE_LABELS, 200),
        "train200": dict.fromkeys(synth.TABLE_LABELS, 50),
        "test116": {"Box": 27, "BC": 30, "LT": 29, "LB": 30},
    }
    assert sum(len(ms) for ms in paper.values()) == 800 + 200 + 116


def test_train_and_test_are_disjoint_draws(paper: dict[str, list[Movement]]) -> None:
    def key(m: Movement) -> bytes:
        return m.xyz[:5].tobytes()

    train = {key(m) for m in paper["train800"]} | {key(m) for m in paper["train200"]}
    assert not train & {key(m) for m in paper["test116"]}


def test_persons_cycle_evenly(paper: dict[str, list[Movement]]) -> None:
    per = Counter((m.label, m.person) for m in paper["train800"])
    assert set(per.values()) == {50}
    assert {p for _, p in per} == set(synth.PERSON_NAMES)
    assert all("_" not in name for name in synth.PERSON_NAMES)


def test_persons_have_their_own_timing(paper: dict[str, list[Movement]]) -> None:
    durations = {p: np.mean([m.t[-1] for m in paper["train800"] if m.person == p])
                 for p in synth.PERSON_NAMES}
    ordered = [durations[p] for p in synth.PERSON_NAMES]
    assert ordered == sorted(ordered)
    assert ordered[0] == pytest.approx(0.9, abs=0.05)
    assert ordered[-1] == pytest.approx(1.7, abs=0.08)


@pytest.mark.parametrize(("a", "b"), [("Box", "BC"), ("LT", "LB")])
def test_shared_prefix_is_shared(paper: dict[str, list[Movement]], a: str, b: str) -> None:
    train = paper["train800"]
    dist = np.linalg.norm(class_mean(train, a) - class_mean(train, b), axis=1)
    assert dist[:31].mean() < 0.05 * dist[-1]
    # The class means agree within 4 cm over the first 30% (the lift-off anticipates the goal a
    # little, as people do), against 30 cm and more at the end.
    assert dist[:31].max() < 0.04
    assert dist[70] > 0.1  # and are well apart by 70 % of the movement


def test_other_pairs_separate_early(paper: dict[str, list[Movement]]) -> None:
    train = paper["train800"]
    dist = np.linalg.norm(class_mean(train, "Box") - class_mean(train, "LT"), axis=1)
    assert dist[30] > 0.05


def test_movements_start_and_end_at_rest() -> None:
    rng = np.random.default_rng(3)
    for label in synth.TABLE_LABELS:
        for person in synth.PERSON_NAMES:
            m = synth.table_movement(rng, label, person, noise_m=0.0)
            speed = np.linalg.norm(np.diff(m.xyz, axis=0), axis=1) * 100.0
            assert np.allclose(np.diff(m.t), 0.01) and m.t[0] == 0.0
            assert speed[0] < 0.02 * speed.max() and speed[-1] < 0.02 * speed.max()
            peak = np.argmax(speed) / len(speed)
            assert 0.3 < peak < 0.7  # bell-shaped speed profile
            assert np.linalg.norm(m.xyz[0] - synth.START) < 0.025
            assert np.linalg.norm(m.xyz[-1] - synth.TARGETS[label]) < 0.02
            path = np.linalg.norm(np.diff(m.xyz, axis=0), axis=1).sum()
            assert path > 1.05 * np.linalg.norm(m.xyz[-1] - m.xyz[0])  # curved, not direct


def test_noisy_movements_start_and_end_near_rest(paper: dict[str, list[Movement]]) -> None:
    for m in paper["test116"]:
        assert np.linalg.norm(m.xyz[:3].mean(axis=0) - synth.START) < 0.03
        assert np.linalg.norm(m.xyz[-3:].mean(axis=0) - synth.TARGETS[m.label]) < 0.03
        # barely moving over the first and last 60 ms (mocap noise is 1 mm)
        assert np.linalg.norm(m.xyz[3:6].mean(axis=0) - m.xyz[:3].mean(axis=0)) < 0.005
        assert np.linalg.norm(m.xyz[-6:-3].mean(axis=0) - m.xyz[-3:].mean(axis=0)) < 0.005


def test_noise_level_is_a_parameter() -> None:
    quiet = synth.table_movement(np.random.default_rng(1), "LT", "ben", noise_m=0.0)
    noisy = synth.table_movement(np.random.default_rng(1), "LT", "ben", noise_m=0.003)
    assert np.std(noisy.xyz - quiet.xyz) == pytest.approx(0.003, rel=0.2)


def test_unknown_label_and_person_are_rejected() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="Table"):
        synth.table_movement(rng, "Table", "anna")
    with pytest.raises(ValueError, match="zoe"):
        synth.table_movement(rng, "Box", "zoe")


def test_five_sets(five: dict[str, list[Movement]]) -> None:
    assert {k: Counter(m.label for m in v) for k, v in five.items()} == {
        "five_train": dict.fromkeys(synth.FIVE_LABELS, 200),
        "five_test": dict.fromkeys(synth.FIVE_LABELS, 40),
    }
    train, test = five["five_train"], five["five_test"]
    assert all(0.8 < m.t[-1] < 1.2 for m in train + test)
    means = {label: class_mean(train, label) for label in synth.FIVE_LABELS}
    shared = np.linalg.norm(means["traj1"] - means["traj2"], axis=1)
    assert shared[:31].max() < 0.01
    assert shared[-1] > 0.1
    ends = np.array([means[label][-1] for label in synth.FIVE_LABELS])
    gaps = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    assert gaps[~np.eye(5, dtype=bool)].min() > 0.1

    def spread(ms: list[Movement]) -> float:
        return float(np.mean([np.linalg.norm(on_phase(m)[50] - means[m.label][50]) for m in ms]))

    assert spread(test) > 2.0 * spread(train)


def test_write_sets_loads_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               paper: dict[str, list[Movement]]) -> None:
    monkeypatch.setattr(os, "fsync", lambda fd: None)  # 2316 files; durability is not tested
    folders = synth.write_sets(tmp_path / "data", seed=0)
    assert set(folders) == {"train800", "train200", "test116", "five_train", "five_test"}
    loaded = {name: load_dataset(folder) for name, folder in folders.items()}
    assert {k: len(v) for k, v in loaded.items()} == {
        "train800": 800, "train200": 200, "test116": 116, "five_train": 1000, "five_test": 200}
    m = loaded["test116"][0]
    assert m.person in synth.PERSON_NAMES and m.label in synth.TABLE_LABELS
    assert Path(m.source).parent.name == m.label
    same = next(o for o in paper["test116"] if o.label == m.label and o.person == m.person)
    assert np.allclose(m.xyz, same.xyz, atol=1e-6)
    with pytest.raises(FileExistsError, match="train800"):
        synth.write_sets(tmp_path / "data", seed=0)


def test_continuous_stream() -> None:
    s = synth.continuous_stream(11, 3, drop_prob=0.02)
    assert len(s.segments) == 12
    assert Counter(label for _, _, label in s.segments) == dict.fromkeys(synth.TABLE_LABELS, 3)
    assert [label for *_, label in s.segments] != list(synth.TABLE_LABELS) * 3  # shuffled
    assert s.t[0] == 0.0 and np.all(np.diff(s.t) > 0)
    steps = np.round(np.diff(s.t) * 100).astype(int)
    assert 0 < steps.sum() + 1 - len(s.t) <= s.dropped
    assert steps.max() >= 2
    starts = [a for a, _, _ in s.segments]
    assert all(b > a for a, b, _ in s.segments) and starts == sorted(starts)
    for onset, end, label in s.segments:
        i, j = np.searchsorted(s.t, onset), np.searchsorted(s.t, end)
        assert s.t[i] == onset and s.t[j] == end  # onset and end samples are present
        assert np.linalg.norm(s.xyz[i] - synth.START) < 0.03
        assert np.linalg.norm(s.xyz[j] - synth.TARGETS[label]) < 0.03
        before = s.xyz[max(0, i - 40):i]
        assert np.ptp(before, axis=0).max() < 0.02  # resting with a small tremor
    gaps = [b2 - b1 for (_, b1, _), (b2, _, _) in zip(s.segments, s.segments[1:])]
    assert min(gaps) > 1.5  # hold + return + rest between outbound movements
    again = synth.continuous_stream(11, 3, drop_prob=0.02)
    assert np.array_equal(again.xyz, s.xyz) and again.segments == s.segments
