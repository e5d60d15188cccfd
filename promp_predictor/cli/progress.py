"""Progress bars for the long commands (replay, stream, extract, evaluate), with tqdm.

On a terminal a bar on stderr shows done/total, the elapsed time and the ETA, redrawn at most
once a second; off a terminal (a pipe, a log file, CI) and with ``--quiet`` it shows nothing.
The core takes a plain ``advance(k)`` callback, so it never depends on how progress is shown.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

BAR_FORMAT = ("{desc}: {n_fmt}/{total_fmt} {unit} ({percentage:.0f}%) [{elapsed} elapsed, "
              "ETA {remaining}]")
MIN_INTERVAL_S = 1.0


def enabled(quiet: bool = False, stream=None) -> bool:
    """Whether to draw: not ``quiet`` and ``stream`` (default stderr) is a terminal."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return not quiet and bool(isatty and isatty())


_active: list = []  # the bars being drawn, so that messages go above them


def message(text: str) -> None:
    """Print ``text`` on stderr, above the bar being drawn if there is one."""
    if _active:
        _active[-1].write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr, flush=True)


def say(text: str) -> None:
    """``message`` with the time of day: the commands' progress lines."""
    message(f"[{time.strftime('%H:%M:%S')}] {text}")


@contextmanager
def bar(total: int, desc: str, unit: str = "poses", quiet: bool = False,
        stream=None) -> Iterator[Callable[[int], None]]:
    """A context giving ``advance(k)``: k more of ``total`` done. Draws nothing unless
    ``enabled(quiet, stream)``. The clock starts at the first ``advance`` (a replay's node
    takes seconds to come up; that is not what the ETA should extrapolate)."""
    if not enabled(quiet, stream):
        yield lambda _k: None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit=unit, file=sys.stderr if stream is None else stream,
              mininterval=MIN_INTERVAL_S, maxinterval=MIN_INTERVAL_S, bar_format=BAR_FORMAT,
              leave=False) as t:
        started = False

        def advance(k: int) -> None:
            nonlocal started
            if not started:
                t.reset(total=total)
                started = True
            t.update(k)

        _active.append(t)
        try:
            yield advance
        finally:
            _active.remove(t)
