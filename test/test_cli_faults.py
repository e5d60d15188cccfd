"""Broken input and a full disk on the command line (issue 10): one line naming the file, exit
code 1, and nothing half-written left behind (an existing model stays as it was)."""

from __future__ import annotations

import contextlib
import io
import os
import resource
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from rosbags.rosbag2 import Writer

from promp_predictor.cli import main
from promp_predictor.core import MovementModel, synth, write_dataset
from promp_predictor.recordings import bagfile

REPO = Path(__file__).resolve().parents[1]


def run(argv: list[str]) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, err.getvalue()


def one_error_line(err: str, name: str) -> str:
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert name in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def good_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    stream = synth.continuous_stream(5, 1)
    out = {}
    for storage in ("sqlite3", "mcap"):
        out[storage] = root / storage
        bagfile.write_bag(out[storage], stream, storage=storage)
    return out


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def broken_bag(kind: str, good: dict[str, Path], tmp: Path) -> Path:
    """A bag broken in one way: its storage file truncated, its metadata missing or garbage, or
    no PoseStamped topic in it."""
    if kind == "no_pose_topic":
        path = tmp / "chatter"
        with Writer(path, version=9) as writer:
            conn = writer.add_connection("/chatter", bagfile.STRING_TYPE,
                                         typestore=bagfile.typestore())
            writer.write(conn, 1, bagfile._string_bytes("hello"))
        return path
    storage = "mcap" if kind == "truncated_mcap" else "sqlite3"
    path = _copy(good[storage], tmp / kind)
    meta = path / "metadata.yaml"
    if kind.startswith("truncated"):
        (data,) = [f for f in path.iterdir() if f.suffix in (".db3", ".mcap")]
        data.write_bytes(data.read_bytes()[: data.stat().st_size * 2 // 3])
    elif kind == "no_metadata":
        meta.unlink()
    elif kind == "garbage_yaml":
        meta.write_text("rosbag2_bagfile_information: {version: [9\n")
    elif kind == "garbage_bytes":
        meta.write_bytes(os.urandom(300).replace(b"\n", b"x"))
    elif kind == "wrong_yaml":
        meta.write_text("hello: 3\n")
    return path


BROKEN = ("truncated_db3", "truncated_mcap", "no_metadata", "garbage_yaml", "garbage_bytes",
          "wrong_yaml", "no_pose_topic")


@pytest.mark.parametrize("kind", BROKEN)
@pytest.mark.parametrize("command", ["stream", "extract"])
def test_broken_bag_is_one_line_and_exit_1(kind: str, command: str, good_bags: dict[str, Path],
                                           tmp_path: Path) -> None:
    bag = broken_bag(kind, good_bags, tmp_path)
    argv = [command, str(bag)] + (["-o", str(tmp_path / "out")] if command == "extract" else [])
    code, err = run(argv)
    assert code == 1, err
    line = one_error_line(err, str(bag))
    if kind == "no_pose_topic":
        assert "PoseStamped" in line and "/chatter" in line
    if kind == "no_metadata":
        assert "metadata.yaml" in line
    assert not (tmp_path / "out").exists()  # nothing half-extracted


def test_good_bags_still_read(good_bags: dict[str, Path]) -> None:
    for bag in good_bags.values():
        assert len(bagfile.read_bag(bag).poses) > 100


# ----- a full disk -----
@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("dataset")
    write_dataset(root, synth.table_set(3, dict.fromkeys(synth.TABLE_LABELS, 8)))
    return root


def fill(folder: Path) -> None:
    """Fill the file system of ``folder`` (a file ``filler``) until a write fails."""
    with open(folder / "filler", "wb", buffering=0) as f, contextlib.suppress(OSError):
        while True:
            f.write(b"\0" * 4096)


@pytest.fixture
def full_disk(tmp_path: Path):
    """A tmpfs of 64 KiB, filled up; skipped where mounting is not allowed (not root, no
    mount namespace), where the file-size-limit test below covers the same paths."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root here; test_output_over_a_file_size_limit "
                    "covers the same write paths")
    mount = tmp_path / f"full_{uuid.uuid4().hex[:6]}"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {done.stderr.strip()}")
    try:
        fill(mount)
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _outputs(dataset: Path, model: Path, out_dir: Path) -> dict[str, list[str]]:
    return {
        "model": ["train", str(dataset), "-o", str(out_dir / "model.npz")],
        "model_force": ["train", str(dataset), "-o", str(out_dir / "old.npz"), "--force"],
        "json": ["evaluate", str(dataset), "--model", str(model), "--methods", "euclidean",
                 "--fractions", "1.0", "--jobs", "1", "--json", str(out_dir / "results.json")],
    }


@pytest.fixture(scope="module")
def model(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("model") / "model.npz"
    MovementModel.from_movements(synth.table_set(3, dict.fromkeys(synth.TABLE_LABELS, 8))
                                 ).save(path)
    return path


@pytest.mark.parametrize("output", ["model", "model_force", "json"])
def test_output_on_a_full_disk(output: str, full_disk: Path, dataset: Path, model: Path) -> None:
    old = full_disk / "old.npz"
    if output == "model_force":  # an existing model, to be replaced: it must survive intact
        os.unlink(full_disk / "filler")
        old.write_bytes(b"old model")
        fill(full_disk)
    argv = _outputs(dataset, model, full_disk)[output]
    code, err = run(argv)
    assert code == 1, err
    line = one_error_line(err, argv[argv.index("-o" if "-o" in argv else "--json") + 1])
    assert "No space left" in line
    left = sorted(p.name for p in full_disk.iterdir())
    assert left == sorted(["filler", *(["old.npz"] if output == "model_force" else [])]), left
    if output == "model_force":
        assert old.read_bytes() == b"old model"


@pytest.fixture(scope="module")
def warm_env(dataset: Path, model: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """An environment whose numba cache (the package's own, shared with every other test) is
    already written, by one unlimited run of each command, so that under the file-size limit
    only the output itself is written."""
    root = tmp_path_factory.mktemp("warm")
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    outputs = _outputs(dataset, model, root)
    for argv in (outputs["model"], outputs["json"]):  # "model_force" trains as "model" does
        done = subprocess.run([sys.executable, "-m", "promp_predictor.cli", *argv], cwd=REPO,
                              env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    return env


@pytest.mark.parametrize("output", ["model", "model_force", "json"])
def test_output_over_a_file_size_limit(output: str, dataset: Path, model: Path,
                                       tmp_path: Path, warm_env: dict) -> None:
    """The same failure where a tmpfs cannot be mounted: RLIMIT_FSIZE in a subprocess makes
    every write past 512 bytes fail (EFBIG; Python ignores SIGXFSZ)."""
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    old = out_dir / "old.npz"
    if output == "model_force":
        old.write_bytes(b"old model")
    argv = _outputs(dataset, model, out_dir)[output]

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (512, 512))

    done = subprocess.run([sys.executable, "-m", "promp_predictor.cli", *argv], cwd=REPO,
                          env=warm_env, capture_output=True, text=True, preexec_fn=limit,
                          timeout=300)
    assert done.returncode == 1, done.stderr
    target = argv[argv.index("-o" if "-o" in argv else "--json") + 1]
    line = one_error_line(done.stderr, target)
    assert "File too large" in line, line
    left = sorted(p.name for p in out_dir.iterdir())
    assert left == (["old.npz"] if output == "model_force" else []), left
    if output == "model_force":
        assert old.read_bytes() == b"old model"
