"""The dataset layout: ``DATASET/<label>/<name>.csv``, one movement per file, header ``t,x,y,z``.

The folder name is the class label; the part of the file name before the first ``_`` names the
person. Loading validates every file and reports the first problem by path and line.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from promp_predictor.constants import NONE_LABEL

HEADER = ("t", "x", "y", "z")
MIN_SAMPLES = 3  # samples a movement needs (to learn from, or to predict)


class DatasetError(ValueError):
    """A dataset file or folder that cannot be read as the layout requires."""


@dataclass(frozen=True)
class Movement:
    """One recorded movement: sample times (s) and positions (m), with its class and person."""

    label: str
    person: str
    t: np.ndarray  # (n,)
    xyz: np.ndarray  # (n, 3)
    source: str = ""

    def __len__(self) -> int:
        return len(self.t)


def check_class_name(name: object, where: str) -> str:
    """``name`` if it can be a class of the dataset layout: a folder name (not empty, no ``/``,
    not hidden, no spaces around it) other than ``None``, the label of no decision. ValueError
    naming ``where`` otherwise (a DatasetError: ``where`` is a path or a field)."""
    if not isinstance(name, str) or not name or name != name.strip() or "/" in name \
            or name.startswith(".") or name == NONE_LABEL:
        raise DatasetError(f"{where}: {name!r} cannot be a class name (a folder name, not "
                           f"{NONE_LABEL!r}: the label of no decision)")
    return name


def person_of(name: str) -> str:
    """The person named by a file name: the part before the first ``_``."""
    stem = Path(name).stem
    return stem.split("_", 1)[0]


def read_movement(path: str | Path, label: str | None = None) -> Movement:
    """Read and validate one movement CSV. Raises DatasetError naming the file and line."""
    path = Path(path)
    label = label if label is not None else path.parent.name
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(f"{path}: cannot read: {exc}") from exc
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise DatasetError(f"{path}:1: empty file, expected header {','.join(HEADER)}")
    header = tuple(cell.strip() for cell in rows[0])
    missing = [col for col in HEADER if col not in header]
    if missing:
        raise DatasetError(
            f"{path}:1: missing column(s) {', '.join(missing)}; header is {','.join(header)!r}, "
            f"expected {','.join(HEADER)}"
        )
    index = [header.index(col) for col in HEADER]
    values = []
    for lineno, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise DatasetError(f"{path}:{lineno}: {len(row)} fields, expected {len(header)}")
        parsed = []
        for col, i in zip(HEADER, index):
            cell = row[i].strip()
            try:
                value = float(cell)
            except ValueError:
                raise DatasetError(
                    f"{path}:{lineno}: column {col}: {cell!r} is not a number"
                ) from None
            if not math.isfinite(value):
                raise DatasetError(f"{path}:{lineno}: column {col}: {cell!r} is not finite")
            parsed.append(value)
        if values and parsed[0] <= values[-1][0]:
            raise DatasetError(
                f"{path}:{lineno}: time {parsed[0]} does not increase "
                f"(previous sample at {values[-1][0]})"
            )
        values.append(parsed)
    if len(values) < MIN_SAMPLES:
        raise DatasetError(f"{path}: {len(values)} sample(s), a movement needs at least "
                           f"{MIN_SAMPLES}")
    data = np.asarray(values, dtype=float)
    return Movement(label=label, person=person_of(path.name), t=data[:, 0], xyz=data[:, 1:4],
                    source=str(path))


def load_dataset(root: str | Path) -> list[Movement]:
    """Load every movement of a dataset folder, sorted by label then file name."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a dataset folder (expected DATASET/<label>/<name>.csv)")
    class_dirs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not class_dirs:
        raise DatasetError(f"{root}: no class folders (expected DATASET/<label>/<name>.csv)")
    movements: list[Movement] = []
    for class_dir in class_dirs:
        check_class_name(class_dir.name, str(class_dir))
        # hidden files (an editor's or a file manager's) are not movements
        files = sorted(f for f in class_dir.glob("*.csv") if not f.name.startswith("."))
        if not files:
            raise DatasetError(f"{class_dir}: empty class folder, no .csv files")
        for f in files:
            if not person_of(f.name):
                raise DatasetError(f"{f}: the file name names no person (the part before the "
                                   "first '_')")
        movements.extend(read_movement(f, class_dir.name) for f in files)
    return movements


def write_movement(path: str | Path, t: np.ndarray, xyz: np.ndarray) -> None:
    """Write one movement CSV atomically."""
    path = Path(path)
    lines = [",".join(HEADER)]
    lines += [f"{ti:.4f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f}" for ti, p in zip(t, xyz)]
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_dataset(root: str | Path, movements: list[Movement]) -> None:
    """Write movements in the dataset layout, ``root/<label>/<person>_<NN>.csv``."""
    root = Path(root)
    counters: dict[tuple[str, str], int] = {}
    for m in movements:
        key = (m.label, m.person)
        k = counters.get(key, 0)
        counters[key] = k + 1
        write_movement(root / m.label / f"{m.person}_{k:03d}.csv", m.t, m.xyz)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write a file through a temporary file in the same folder and an atomic rename: the file
    is the old one or the new one, never a part. A failed write (a full disk, a file-size limit)
    leaves nothing behind and raises OSError naming ``path``."""
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, FileNotFoundError | FileExistsError):
            raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write a UTF-8 text file atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, data: dict) -> None:
    """Write ``data`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def interpolate(t_new: np.ndarray, t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """The samples ``xyz`` (n, d) taken at times ``t``, linearly interpolated at ``t_new``, per
    column: (len(t_new), d)."""
    xyz = np.asarray(xyz, dtype=float)
    return np.column_stack([np.interp(t_new, t, xyz[:, k]) for k in range(xyz.shape[1])])


def resample(t: np.ndarray, xyz: np.ndarray, rate_hz: float) -> np.ndarray:
    """Positions on a uniform grid at ``rate_hz`` from the first sample, by linear interpolation."""
    n = math.floor((t[-1] - t[0]) * rate_hz + 1e-6) + 1
    return interpolate(t[0] + np.arange(n) / rate_hz, t, xyz)
