"""The ``node`` command (``ros2 run promp_predictor node``): the node's imports (rclpy, numba,
the model code: most of a second) under the same SIGINT handling as the node itself, so that
Ctrl-C while it starts up stops it quietly instead of with a traceback from an import."""

from __future__ import annotations

import signal
import sys

INTERRUPTED = 130  # the shell's code for a command stopped by SIGINT


def main(args: list[str] | None = None) -> int:
    """Import and run ``node.main``; ``INTERRUPTED`` if SIGINT comes during the imports. SIGINT
    is held back while they run and delivered right after (where the signal mask exists, as on
    Linux), so that it never lands inside an import's own machinery (an interpreter message
    "Exception ignored ... KeyboardInterrupt" from a module lock)."""
    hold = hasattr(signal, "pthread_sigmask")
    try:
        if hold:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            from promp_predictor.ros.node import main as run_node
        finally:
            if hold:  # a SIGINT that came meanwhile is raised here, as KeyboardInterrupt
                signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    except KeyboardInterrupt:
        return INTERRUPTED
    return run_node(args)


if __name__ == "__main__":
    sys.exit(main())
