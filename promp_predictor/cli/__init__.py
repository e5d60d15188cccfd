"""The command line, ``promp-predictor``: argparse and one function per command, which call the
layers below."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_EXPORTS = {
    "main": "commands",
    "build_parser": "commands",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
