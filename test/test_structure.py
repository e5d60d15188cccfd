"""The project's layering and size rules, checked on the source: the pure core never imports
rclpy, no function is over 60 lines (argparse's build_parser excepted), no class over 200."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "promp_predictor"
# The thin ROS shell: the only modules that may import rclpy (directly or through each other).
ROS_SHELL = {"node", "node_outputs", "node_params", "replay", "replay_client", "bench_e2e",
             "soak"}
MAX_FUNCTION_LINES, MAX_CLASS_LINES = 60, 200


def modules() -> list[str]:
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


CORE = [m for m in modules() if m.split(".")[-1] not in ROS_SHELL and m != "promp_predictor"]


def test_the_pure_core_never_imports_rclpy() -> None:
    """The core modules imported one after the other in a fresh interpreter: the first one
    after which rclpy is in sys.modules is the culprit (the ones before it were clean)."""
    code = ("import importlib, json, sys\n"
            f"for name in {CORE!r}:\n"
            "    importlib.import_module(name)\n"
            "    if any(m.split('.')[0] in ('rclpy', 'rcl_interfaces') for m in sys.modules):\n"
            "        print(json.dumps(name)); break\n"
            "else:\n"
            "    print(json.dumps(None))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=PACKAGE.parent)
    assert out.returncode == 0, out.stderr[-2000:]
    culprit = json.loads(out.stdout.splitlines()[-1])
    assert culprit is None, f"{culprit} imports rclpy (directly or through its imports)"


def test_the_shell_is_what_imports_rclpy() -> None:
    assert len(CORE) > 20 and "promp_predictor.online.segmenter" in CORE
    assert all(f"promp_predictor.{m}" in modules() for m in ROS_SHELL)


def _sizes() -> list[tuple[str, str, int]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                kind = "class" if isinstance(node, ast.ClassDef) else "function"
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                out.append((kind, f"{path.name}:{node.name}", node.end_lineno - start + 1))
    return out


@pytest.mark.parametrize("kind, limit", [("function", MAX_FUNCTION_LINES),
                                         ("class", MAX_CLASS_LINES)])
def test_no_function_or_class_is_too_long(kind: str, limit: int) -> None:
    long = [(name, n) for k, name, n in _sizes()
            if k == kind and n > limit and name != "cli.py:build_parser"]
    assert not long, f"{kind}s over {limit} lines: {long}"
