"""The package's own warnings and where they go: the command line prints them as its other
warnings read, one line; the node logs them. Imports nothing."""

from __future__ import annotations

from collections.abc import Callable


class LibraryWarning(UserWarning):
    """The base of the package's own warnings (a calibration used with other parameters than
    it was learned for, fastdtw without its compiled extension...)."""


def library_warnings_to(say: Callable[[str], None], show: Callable) -> Callable:
    """A ``warnings.showwarning`` that gives ``say`` the text of each ``LibraryWarning``
    (from any thread) and leaves every other warning to ``show``, the one it replaces."""
    def showwarning(message, category, filename, lineno, file=None, line=None) -> None:
        if issubclass(category, LibraryWarning):
            say(str(message))
        else:
            show(message, category, filename, lineno, file, line)

    return showwarning
