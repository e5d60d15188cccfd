"""fastdtw's two backends, its compiled C++ extension and its pure-Python fallback, so that tests
that compare against fastdtw run on each one installed."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import pytest

from promp_predictor.core import dtw

BACKENDS: dict[str, Callable] = dtw.fastdtw_backends()  # "pure", and "compiled" if built

COMPILED = pytest.mark.skipif("compiled" not in BACKENDS,
                              reason="fastdtw's C++ extension is not built (bash .ci/setup)")


@contextmanager
def use_fastdtw(name: str) -> Iterator[None]:
    """promp_predictor.core.dtw (and so the paper method) on backend ``name`` inside the block."""
    saved = dtw.fastdtw
    dtw.fastdtw = BACKENDS[name]
    try:
        yield
    finally:
        dtw.fastdtw = saved
