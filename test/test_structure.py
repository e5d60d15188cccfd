"""The project's layering and size rules, checked on the source: the layers and who may import
whom (import-linter's contracts in .importlinter, as .ci/run checks them), no import circle, the
pure core never imports rclpy, at most 8 modules at the top of the package, no function over
60 lines (argparse's build_parser excepted), no class over 200."""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "promp_predictor"
LAYERS = ("cli", "ros", "recordings", "online", "core")  # highest first
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
MAX_FUNCTION_LINES, MAX_CLASS_LINES, MAX_TOP_MODULES = 60, 200, 8


def modules() -> list[str]:
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


CORE = [m for m in modules() if m.split(".")[1:2] != ["ros"] and m != "promp_predictor"
        and not m.endswith("__main__")]


def test_the_pure_core_never_imports_rclpy() -> None:
    """The modules outside promp_predictor.ros imported one after the other in a fresh
    interpreter: the first one after which rclpy is in sys.modules is the culprit (the ones
    before it were clean). The command line imports the ROS side only inside its commands."""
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


def test_the_package_is_its_layers() -> None:
    """Every module lives in a layer, but for at most 8 at the top; the layers are the
    subpackages the contracts name."""
    top = [p.name for p in PACKAGE.glob("*.py")]
    assert len(top) <= MAX_TOP_MODULES, top
    subpackages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert subpackages == set(LAYERS)
    contracts = (REPO / ".importlinter").read_text()
    assert "\n".join(f"    promp_predictor.{layer}" for layer in LAYERS) in contracts


def lint_imports(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` with the project's contracts on the package found under ``root``."""
    env = {"PYTHONPATH": str(root), "PATH": str(LINT_IMPORTS.parent), "HOME": str(root)}
    return subprocess.run([str(LINT_IMPORTS), "--config", str(REPO / ".importlinter"),
                           "--no-cache"], capture_output=True, text=True, cwd=root, env=env,
                          timeout=300)


def test_the_import_contracts_hold() -> None:
    done = lint_imports(REPO)
    assert done.returncode == 0, done.stdout[-3000:]
    assert "0 broken" in done.stdout


@pytest.mark.parametrize(("module", "line", "broken"), [
    ("core/promp.py", "import rclpy", "promp_predictor.core is not allowed to import rclpy"),
    ("core/model.py", "from promp_predictor.online import segmenter",
     "promp_predictor.core is not allowed to import promp_predictor.online"),
    ("online/report.py", "from promp_predictor.cli import progress",
     "promp_predictor.online is not allowed to import promp_predictor.cli"),
    ("recordings/targets.py", "import geometry_msgs",
     "promp_predictor.recordings is not allowed to import geometry_msgs"),
])
def test_a_forbidden_import_fails_the_contracts(tmp_path: Path, module: str, line: str,
                                                broken: str) -> None:
    """A copy of the package with one forbidden import added: lint-imports names it."""
    shutil.copytree(PACKAGE, tmp_path / "promp_predictor",
                    ignore=shutil.ignore_patterns("__pycache__", "*.npz"))
    target = tmp_path / "promp_predictor" / module
    target.write_text(target.read_text() + f"\n\ndef _forbidden():\n    {line}\n")
    done = lint_imports(tmp_path)
    assert done.returncode == 1, done.stdout[-3000:]
    assert broken in done.stdout


def import_circles() -> list[list[str]]:
    """The strongly connected components of more than one module of the import graph (every
    import, the ones inside functions included): each is an import circle."""
    graph = grimp.build_graph("promp_predictor")
    edges = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for m in sorted(edges):
        if m not in index:
            visit(m)
    return circles


def test_no_import_circle() -> None:
    assert len(grimp.build_graph("promp_predictor").modules) > 40
    assert import_circles() == []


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
            if k == kind and n > limit and name != "commands.py:build_parser"]
    assert not long, f"{kind}s over {limit} lines: {long}"
