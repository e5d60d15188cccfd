"""The dataset layout and its loader (promp_predictor.core.dataset): every error names file
and line."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from promp_predictor.core import synth
from promp_predictor.core.dataset import (
    DatasetError,
    Movement,
    load_dataset,
    person_of,
    read_movement,
    resample,
    write_dataset,
    write_movement,
)

GOOD = "t,x,y,z\n0.00,0.1,0.2,0.3\n0.01,0.11,0.21,0.31\n0.02,0.12,0.22,0.32\n"


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def at(path: Path, line: int | None = None) -> str:
    """The regex of a message's start: ``PATH:LINE:`` or ``PATH:``."""
    return re.escape(f"{path}:{line}:" if line is not None else f"{path}:")


def test_read_movement(tmp_path: Path) -> None:
    path = write(tmp_path / "Box" / "anna_003.csv", GOOD)
    m = read_movement(path)
    assert (m.label, m.person, m.source) == ("Box", "anna", str(path))
    np.testing.assert_array_equal(m.t, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(m.xyz[1], [0.11, 0.21, 0.31])
    assert m.xyz.shape == (3, 3) and len(m) == 3
    assert read_movement(path, label="Other").label == "Other"


def test_columns_in_any_order_with_extra_columns_and_spaces(tmp_path: Path) -> None:
    text = "z, t ,quality,y,x\n3, 0.0 ,9,2,1\n\n6,0.5,9,5,4\n9,1.0,9,8,7\n"
    m = read_movement(write(tmp_path / "LT" / "ben.csv", text))
    np.testing.assert_array_equal(m.t, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(m.xyz, [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert m.person == "ben"


@pytest.mark.parametrize(("name", "person"), [
    ("anna_003.csv", "anna"), ("bob.csv", "bob"), ("carla_x_1.csv", "carla"),
    ("dir/dmitri_7.csv", "dmitri"),
])
def test_person_of(name: str, person: str) -> None:
    assert person_of(name) == person


@pytest.mark.parametrize(("text", "line", "message"), [
    ("t,x,y\n0,1,2\n", 1, "missing column(s) z"),
    ("time,x,y,z\n0,1,2,3\n", 1, "missing column(s) t"),
    ("a,b\n", 1, "missing column(s) t, x, y, z"),
    ("", 1, "empty file"),
    ("t,x,y,z\n0,0,0,0\n0.01,abc,0,0\n0.02,0,0,0\n", 3, "column x: 'abc' is not a number"),
    ("t,x,y,z\n0,0,0,0\n0.01,0,,0\n0.02,0,0,0\n", 3, "column y: '' is not a number"),
    ("t,x,y,z\n0,0,0,0\n0.01,0,0,0\n0.02,0,0,nan\n", 4, "column z: 'nan' is not finite"),
    ("t,x,y,z\n0,0,0,0\n0.01,NaN,0,0\n0.02,0,0,0\n", 3, "column x: 'NaN' is not finite"),
    ("t,x,y,z\n0,0,0,0\n0.01,0,inf,0\n0.02,0,0,0\n", 3, "column y: 'inf' is not finite"),
    ("t,x,y,z\n0,0,0,0\n0.01,0,0,-inf\n0.02,0,0,0\n", 3, "column z: '-inf' is not finite"),
    ("t,x,y,z\ninf,0,0,0\n0.01,0,0,0\n0.02,0,0,0\n", 2, "column t: 'inf' is not finite"),
    ("t,x,y,z\n0,0,0,0\n0.02,0,0,0\n0.01,0,0,0\n", 4,
     "time 0.01 does not increase (previous sample at 0.02)"),
    ("t,x,y,z\n0,0,0,0\n0.01,0,0,0\n0.01,1,1,1\n", 4,
     "time 0.01 does not increase (previous sample at 0.01)"),
    ("t,x,y,z\n0,0,0,0\n0.01,1,2\n0.02,0,0,0\n", 3, "3 fields, expected 4"),
    ("t,x,y,z,q\n0,0,0,0,0\n0.01,1,2,3\n0.02,0,0,0,0\n", 3, "4 fields, expected 5"),
    # Blank lines are skipped but still counted: the error is reported on the file's line 5.
    ("t,x,y,z\n0,0,0,0\n\n0.01,0,0,0\n0.02,0,x,0\n", 5, "column y: 'x' is not a number"),
])
def test_line_errors_name_path_and_line(tmp_path: Path, text: str, line: int,
                                        message: str) -> None:
    path = write(tmp_path / "Box" / "anna_000.csv", text)
    with pytest.raises(DatasetError, match=at(path, line) + " " + re.escape(message)):
        read_movement(path)


@pytest.mark.parametrize(("text", "count"), [
    ("t,x,y,z\n", 0),
    ("t,x,y,z\n0,0,0,0\n", 1),
    ("t,x,y,z\n0,0,0,0\n\n0.01,0,0,0\n\n", 2),
])
def test_fewer_than_three_samples(tmp_path: Path, text: str, count: int) -> None:
    path = write(tmp_path / "BC" / "anna_000.csv", text)
    with pytest.raises(DatasetError, match=at(path) + re.escape(
            f" {count} sample(s), a movement needs at least 3")):
        read_movement(path)


def test_unreadable_file(tmp_path: Path) -> None:
    path = tmp_path / "BC" / "anna_000.csv"
    path.parent.mkdir()
    path.write_bytes(b"t,x,y,z\n\xff\xfe,0,0,0\n")
    with pytest.raises(DatasetError, match=at(path) + " cannot read"):
        read_movement(path)


def test_row_with_too_many_fields_is_rejected(tmp_path: Path) -> None:
    path = write(tmp_path / "Box" / "anna_000.csv",
                 "t,x,y,z\n0,0,0,0\n0.01,1,2,3,4\n0.02,0,0,0\n")
    with pytest.raises(DatasetError, match=at(path, 3) + " 5 fields, expected 4"):
        read_movement(path)


def test_load_dataset_errors(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere"
    with pytest.raises(DatasetError, match=at(missing) + " not a dataset folder"):
        load_dataset(missing)
    a_file = write(tmp_path / "file.csv", GOOD)
    with pytest.raises(DatasetError, match=at(a_file) + " not a dataset folder"):
        load_dataset(a_file)

    root = tmp_path / "flat"
    write(root / "anna_000.csv", GOOD)  # files but no class folders
    (root / ".hidden").mkdir()  # hidden folders are not classes
    with pytest.raises(DatasetError, match=at(root) + " no class folders"):
        load_dataset(root)

    root = tmp_path / "empty_class"
    write(root / "Box" / "anna_000.csv", GOOD)
    write(root / "LT" / "notes.txt", "not a movement")
    with pytest.raises(DatasetError, match=at(root / "LT") + " empty class folder"):
        load_dataset(root)

    # "None" is the label of no decision, not a class; a file name must name a person.
    root = tmp_path / "none_class"
    write(root / "Box" / "anna_000.csv", GOOD)
    write(root / "None" / "anna_000.csv", GOOD)
    with pytest.raises(DatasetError, match=at(root / "None") + " 'None' cannot be a class"):
        load_dataset(root)
    root = tmp_path / "no_person"
    write(root / "Box" / "_000.csv", GOOD)
    with pytest.raises(DatasetError, match=at(root / "Box" / "_000.csv") + " the file name "
                                           "names no person"):
        load_dataset(root)

    # A bad file deep in a dataset is reported by its own path and line.
    root = tmp_path / "bad_file"
    write(root / "Box" / "anna_000.csv", GOOD)
    bad = write(root / "LB" / "ben_001.csv", GOOD.replace("0.21", "0.2.1"))
    with pytest.raises(DatasetError, match=at(bad, 3) + " column y: '0.2.1' is not a number"):
        load_dataset(root)


def test_load_dataset_labels_persons_and_order(tmp_path: Path) -> None:
    root = tmp_path / "data"
    for rel in ("LT/ben_001.csv", "Box/carla_000.csv", "BC/anna_003.csv", "BC/anna_001.csv",
                "Box/anna_002.csv", "BC/ben_000.csv"):
        write(root / rel, GOOD)
    write(root / "Box" / "README.txt", "ignored")
    write(root / "Box" / ".anna_002.csv", GOOD)  # hidden: an editor's copy, not a movement
    (root / ".cache").mkdir()
    movements = load_dataset(root)
    got = [(m.label, m.person, Path(m.source).name) for m in movements]
    assert got == [  # by label (as sorted strings), then file name
        ("BC", "anna", "anna_001.csv"), ("BC", "anna", "anna_003.csv"),
        ("BC", "ben", "ben_000.csv"), ("Box", "anna", "anna_002.csv"),
        ("Box", "carla", "carla_000.csv"), ("LT", "ben", "ben_001.csv"),
    ]
    assert all(Path(m.source).parent.name == m.label for m in movements)


def test_write_and_load_round_trip(tmp_path: Path) -> None:
    movements = synth.table_set(5, {"Box": 3, "LB": 2})
    movements.append(Movement("LB", "zoe", np.array([0.0, 0.5, 1.25]),
                              np.array([[1.0, 2.0, 3.0], [-1.0, 0.0, 1e-6], [0.5, 0.25, 0.125]])))
    write_dataset(tmp_path / "data", movements)
    names = sorted(str(p.relative_to(tmp_path / "data")) for p in (tmp_path / "data").rglob("*"))
    assert names == ["Box", "Box/anna_000.csv", "Box/ben_000.csv", "Box/carla_000.csv",
                     "LB", "LB/anna_000.csv", "LB/ben_000.csv", "LB/zoe_000.csv"]
    loaded = load_dataset(tmp_path / "data")
    key = {(m.label, m.person): m for m in movements}
    assert len(loaded) == len(movements) and len(key) == len(movements)
    for m in loaded:
        original = key[(m.label, m.person)]
        np.testing.assert_allclose(m.t, original.t, rtol=0, atol=5e-5)  # written to 4 decimals
        np.testing.assert_allclose(m.xyz, original.xyz, rtol=0, atol=5e-7)  # 6 decimals
    assert not list((tmp_path / "data").rglob(".*.tmp"))  # no temporary file left behind


def test_write_dataset_numbers_a_persons_movements(tmp_path: Path) -> None:
    t, xyz = np.arange(3) / 100.0, np.zeros((3, 3))
    write_dataset(tmp_path, [Movement("BC", "anna", t, xyz) for _ in range(3)])
    assert sorted(p.name for p in (tmp_path / "BC").iterdir()) == [
        "anna_000.csv", "anna_001.csv", "anna_002.csv"]
    assert (tmp_path / "BC" / "anna_000.csv").read_text().splitlines()[:2] == [
        "t,x,y,z", "0.0000,0.000000,0.000000,0.000000"]


def test_write_movement_replaces_a_file(tmp_path: Path) -> None:
    path = write(tmp_path / "Box" / "anna_000.csv", "old")
    write_movement(path, np.array([0.0, 0.1, 0.2]), np.ones((3, 3)))
    assert read_movement(path).xyz.sum() == 9.0


def test_resample_to_a_uniform_grid() -> None:
    t = np.array([0.0, 0.013, 0.031, 0.05, 0.1])
    xyz = np.column_stack([t, 2 * t, -t]) + np.array([1.0, 0.0, 0.5])
    out = resample(t, xyz, 100.0)
    assert out.shape == (11, 3)  # 0.00, 0.01, ..., 0.10
    grid = np.arange(11) / 100.0
    expected = np.column_stack([grid + 1.0, 2 * grid, 0.5 - grid])
    np.testing.assert_allclose(out, expected, atol=1e-12)
    # Times need not start at 0: the grid starts at the first sample.
    np.testing.assert_allclose(resample(t + 7.0, xyz, 100.0), out, atol=1e-9)
