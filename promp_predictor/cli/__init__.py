"""The command line, ``promp-predictor``: argparse and one function per command, which call the
layers below."""

from __future__ import annotations

from promp_predictor.cli.commands import build_parser, main

__all__ = [
    "build_parser",
    "main",
]
