"""The package built and installed as pip and colcon do (test_colcon.py, test_packaging.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
COLCON = BIN / "colcon"
COPY_IGNORE = shutil.ignore_patterns(".git", ".venv", ".venv-*", "build", "install", "log",
                                     "out", "*.egg-info", "__pycache__", ".pytest_cache",
                                     ".hypothesis", ".ruff_cache")


def run(cmd: list, timeout: float, **kwargs) -> subprocess.CompletedProcess:
    """Run ``cmd``; fail the test with the tail of its output unless it exits 0."""
    result = subprocess.run([str(c) for c in cmd], capture_output=True, text=True,
                            timeout=timeout, **kwargs)
    assert result.returncode == 0, (f"{cmd} failed ({result.returncode}):\n{result.stdout[-3000:]}"
                                    f"\n{result.stderr[-3000:]}")
    return result


def clean_env() -> dict:
    """This environment without this venv's PYTHONPATH and VIRTUAL_ENV, pip kept quiet."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def copy_tree(dest: Path) -> Path:
    """This tree copied to ``dest`` without build outputs (builds write into their tree)."""
    shutil.copytree(REPO, dest, ignore=COPY_IGNORE)
    return dest


def build_wheel(tmp_path: Path) -> Path:
    """The package's wheel, built without dependencies or an index from a clean copy."""
    src = copy_tree(tmp_path / "src")
    wheels = tmp_path / "wheels"
    run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
         "-q", "-w", wheels, src], timeout=600, cwd=tempfile.gettempdir(), env=clean_env())
    (wheel,) = wheels.glob("promp_predictor-*.whl")
    return wheel


def colcon_build(tmp_path: Path, base: Path, *flags: str, env: dict) -> Path:
    """``colcon build`` of the package under ``base`` in ``tmp_path``; its install prefix, which
    has the ``node`` executable in lib/promp_predictor (as ``ros2 run`` finds it), not on PATH."""
    run([COLCON, "--log-base", tmp_path / "log", "build", *flags, "--base-paths", base,
         "--build-base", tmp_path / "B", "--install-base", tmp_path / "I"],
        timeout=600, cwd=tmp_path, env=env)
    prefix = tmp_path / "I" / "promp_predictor"
    for name in ("node", "assist"):  # the node and the robot node
        script = prefix / "lib" / "promp_predictor" / name
        assert script.is_file() and os.access(script, os.X_OK), name
        assert not (prefix / "bin" / name).exists()
    return prefix
