"""The ``node`` and ``lifecycle_node`` commands (``ros2 run promp_predictor node``): the node's
imports (rclpy, numba, the model code: most of a second) under the same SIGINT handling as the
node itself, so that Ctrl-C while it starts up stops it quietly instead of with a traceback from
an import."""

from __future__ import annotations

import importlib
import signal
import sys

INTERRUPTED = 130  # the shell's code for a command stopped by SIGINT


def main(args: list[str] | None = None, module: str = "promp_predictor.ros.node") -> int:
    """Import and run ``module``'s ``main`` (the node's); ``INTERRUPTED`` if SIGINT comes before
    rclpy takes it over. SIGINT is held back while the imports run (where the signal mask
    exists, as on Linux) and then only noted, not raised, until ``rclpy.init`` installs
    rclpy's handler: raised as a KeyboardInterrupt it could land inside an import's own
    machinery, where the interpreter prints "Exception ignored ... KeyboardInterrupt" and drops
    it (the node then ran on)."""
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, _frame: interrupted.append(signum))
    hold = hasattr(signal, "pthread_sigmask")
    if hold:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        run_node = importlib.import_module(module).main
    finally:
        if hold:  # a SIGINT that came meanwhile is noted here
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    if interrupted:
        return INTERRUPTED
    try:
        return run_node(args, interrupted)
    finally:
        signal.signal(signal.SIGINT, previous)


def main_managed(args: list[str] | None = None) -> int:
    """The ``lifecycle_node`` command (``ros2 run promp_predictor lifecycle_node``): the managed
    node (``managed_node``), started as ``main`` starts the plain one."""
    return main(args, "promp_predictor.ros.managed_node")


if __name__ == "__main__":
    sys.exit(main())
