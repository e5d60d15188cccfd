"""The command lines of README.md and docs/*.md, as a user types them.

- Every ``promp-predictor ...`` line of a code block of README.md and of docs/*.md (indented or
  fenced blocks, and inline code that starts with the command and gives it arguments) is
  parsed by the real argument parser (``promp_predictor.cli.build_parser``); a usage error
  fails the test naming the file and line. bash itself expands each line (quotes, ``for``
  loops, ``${var%...}``), with ``promp-predictor`` standing for a shell function that prints
  its arguments: nothing else on the line runs.
- The README's quick walk-through is executed as written, in-process through
  ``promp_predictor.cli.main(argv)``, each section in a temporary directory of its own: the
  "Using it" block (synth, train, evaluate with --model, plot, synth --bag, extract, label,
  stream, the sweep) and "Your own recordings" (the synth --bag loop, extract, train, label,
  stream, the sweep), and the library example.
- The README's ``evaluate ../shared/data/icub_heights --lopo`` runs too, from the checkout as
  the README has it (it writes nothing); it skips, saying why, where that dataset is absent
  (it is not part of the project).
- Only parsed, never run here (they take minutes, start a node over DDS, or write into the
  package): replay, bench (--quick and --e2e), soak, demo and build-demo-model.
"""

from __future__ import annotations

import contextlib
import io
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from promp_predictor.cli import build_parser, main

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
COMMAND = re.compile(r"(?<![\w/.-])(?:[\w./-]*/)?promp-predictor(?=\s)")
RUN = {"synth", "train", "evaluate", "plot", "extract", "label", "stream"}
RUN_SECTIONS = ("## Using it", "## Your own recordings")


@dataclass(frozen=True)
class Unit:
    """A shell text holding ``promp-predictor`` commands: a line (its continuations joined) or a
    ``for`` loop, at ``line`` of ``path`` in README section ``section``."""

    path: Path
    line: int
    section: str
    text: str

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(REPO)}:{self.line}"


def code_blocks(text: str) -> list[list[tuple[int, str]]]:
    """The shell code blocks of a markdown text, each a list of (line number, line): fenced
    (no language, or bash/sh), or indented 4 spaces after a blank line (not a list's
    continuation)."""
    blocks: list[list[tuple[int, str]]] = []
    fence, indented, blank = None, False, True
    for number, line in enumerate(text.splitlines(), 1):
        if line.lstrip().startswith("```"):
            if fence is None:
                fence = line.strip()[3:].strip()
                blocks.append([])
            else:
                fence = None
        elif fence is not None:
            if fence in ("", "bash", "sh", "console"):
                blocks[-1].append((number, line))
        elif line.startswith("    ") and (indented or blank):
            if not indented:
                blocks.append([])
            indented = True
            blocks[-1].append((number, line))
        else:
            indented = False
        blank = not line.strip()
    return [b for b in blocks if b]


def without_fences(text: str) -> str:
    """``text`` with its fenced blocks blanked (line numbers kept)."""
    lines, fenced = text.splitlines(), False
    for k, line in enumerate(lines):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            lines[k] = ""
        elif fenced:
            lines[k] = ""
    return "\n".join(lines)


def inline_commands(text: str) -> list[tuple[int, str]]:
    """Inline code spans of prose (even across a line break) that start with the command."""
    prose = without_fences(text)
    out = []
    for span in re.finditer(r"`([^`]+)`", prose):
        code = " ".join(span.group(1).split())
        # a command line, not a name (``promp-predictor stream``): options or operands
        if COMMAND.match(code) and len(code.split()) > 2 and "..." not in code:
            out.append((prose.count("\n", 0, span.start()) + 1, code))
    return out


def joined(block: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """A block's logical lines: continuations (``\\``) joined, a ``for ...; do`` loop whole."""
    out, i = [], 0
    while i < len(block):
        start, first = block[i]
        lines = [first]
        loop = re.match(r"\s*for\s.*;\s*do\s*$", first) is not None
        while i + 1 < len(block) and (lines[-1].rstrip().endswith("\\")
                                      or (loop and lines[-1].strip() != "done")):
            i += 1
            lines.append(block[i][1])
        i += 1
        out.append((start, "\n".join(lines)))
    return out


def units(path: Path) -> list[Unit]:
    """The units of ``path`` that run the command, in order."""
    text = path.read_text()
    sections = [(n, line) for n, line in enumerate(text.splitlines(), 1) if line.startswith("## ")]

    def section(line: int) -> str:
        return next((name for n, name in reversed(sections) if n <= line), "")

    found = [Unit(path, start, section(start), unit)
             for block in code_blocks(text) for start, unit in joined(block)
             if COMMAND.search(unit)]
    return found + [Unit(path, n, "", span) for n, span in inline_commands(text)]


def only_the_command(text: str) -> str:
    """``text`` with every other command of an ``a && b`` chain left out and the command's path
    dropped (``.venv/bin/promp-predictor`` -> the shell function)."""
    if not text.strip().startswith("for "):
        parts = [p for p in re.split(r"\s&&\s", text) if COMMAND.search(p)]
        text = " && ".join(p.strip() for p in parts)
    return COMMAND.sub("promp-predictor", text)


def expand(found: list[Unit]) -> list[tuple[Unit, list[str]]]:
    """Each unit's command lines as argv lists, expanded by bash (nothing but the function
    that prints them runs)."""
    script = ["set -f", "promp-predictor() { printf '%s\\037' \"$UNIT\" \"$@\"; printf '\\036'; }"]
    for k, unit in enumerate(found):
        script += [f"UNIT={k}", only_the_command(unit.text)]
    done = subprocess.run(["bash", "-c", "\n".join(script)], capture_output=True, text=True,
                          check=True, timeout=60)
    out = []
    for record in done.stdout.split("\036")[:-1]:
        k, *argv = record.split("\037")[:-1]
        out.append((found[int(k)], argv))
    assert {id(u) for u, _ in out} == {id(u) for u in found}, "a unit gave no command"
    return out


def all_commands() -> list[tuple[Unit, list[str]]]:
    return [c for path in DOCS for c in expand(units(path))]


COMMANDS = all_commands()


def runs(argv: list[str]) -> bool:
    """Whether a command takes seconds and writes only where it is run: executed here."""
    return argv[0] in RUN and "--lopo" not in argv \
        and not any("shared/data" in a for a in argv)


def test_the_docs_have_commands() -> None:
    files = {u.path.name for u, _ in COMMANDS}
    assert {"README.md", "usage.md", "results.md", "performance.md"} <= files
    names = {argv[0] for _, argv in COMMANDS}
    assert RUN | {"replay", "bench", "soak", "demo", "build-demo-model"} <= names


def test_no_shell_line_starts_a_word_with_a_tilde() -> None:
    """bash expands ``-r ~/pose:=...`` to ``-r $HOME/pose:=...``: a remapping that matches no
    topic, and the node listens where nobody publishes."""
    bad = [f"{path.relative_to(REPO)}:{n}: {line.strip()}" for path in DOCS
           for block in code_blocks(path.read_text()) for n, line in block
           if re.search(r"(^|\s)~", line.split(" #")[0])]
    assert not bad, "unquoted ~ in shell lines:\n" + "\n".join(bad)


@pytest.mark.parametrize(("unit", "argv"), COMMANDS,
                         ids=[f"{u.where}:{' '.join(a[:2])}" for u, a in COMMANDS])
def test_every_command_line_parses(unit: Unit, argv: list[str]) -> None:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            build_parser().parse_args(argv)
        except SystemExit as exc:
            pytest.fail(f"{unit.where}: promp-predictor {' '.join(argv)}: usage error "
                        f"(exit {exc.code}): {err.getvalue().strip().splitlines()[-1:]}")


def section_commands(section: str) -> list[tuple[Unit, list[str]]]:
    return [(u, a) for u, a in COMMANDS
            if u.path.name == "README.md" and u.section == section and runs(a)]


@pytest.mark.parametrize("section", RUN_SECTIONS)
def test_the_readme_walk_through_runs(section: str, tmp_path: Path,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    commands = section_commands(section)
    assert len(commands) >= 6, f"{section}: too few commands to run"
    monkeypatch.chdir(tmp_path)
    for unit, argv in commands:
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(argv)
        assert code == 0, (f"{unit.where}: promp-predictor {' '.join(argv)}: exit {code}: "
                           f"{err.getvalue().strip()[-2000:]}")
    if section == "## Your own recordings":
        assert (tmp_path / "pictures" / "threshold.png").is_file()
        assert "threshold:" in (tmp_path / "my_params.yaml").read_text()
    else:
        assert (tmp_path / "acc_reliability.png").is_file()


def test_the_readme_real_data_line_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    commands = [(u, a) for u, a in COMMANDS if u.path.name == "README.md"
                and u.section == "## Using it" and a[0] == "evaluate" and "--lopo" in a]
    assert commands, "README's Using it has no leave-one-person-out line"
    for unit, argv in commands:
        data = REPO / argv[1]
        if not data.is_dir():
            pytest.skip(f"real dataset absent: {data.resolve()} ({unit.where})")
        monkeypatch.chdir(REPO)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()) as out:
            code = main(argv)
        assert code == 0, f"{unit.where}: exit {code}: {err.getvalue().strip()[-2000:]}"
        assert "leave-one-person-out" in out.getvalue()


def test_the_readme_library_example_runs(tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    text = (REPO / "README.md").read_text()
    example = re.search(r"## As a library\n.*?```python\n(.*?)```", text, re.S)
    assert example, "README has no library example"
    assert "from promp_predictor.core import" in example.group(1)
    monkeypatch.chdir(tmp_path)
    with contextlib.redirect_stdout(io.StringIO()):
        exec(compile(example.group(1), "README.md (library example)", "exec"), {})
    assert (tmp_path / "model.npz").is_file()
