"""The ROS test environment shared by test_node.py and test_colcon.py: a DDS domain per test
(40-99, distinct within a run, offset by the pid across runs), the environment of a node
subprocess (``promp_predictor.ros_env``, as the replay uses) and stopping it."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
from pathlib import Path

from promp_predictor.ros_env import ros_env, stop_process, with_pythonpath

REPO = Path(__file__).resolve().parents[1]
_domains = itertools.count()


def next_domain_id() -> int:
    """A DDS domain in 40-99 for one test: distinct within a run, offset by the pid across runs."""
    return 40 + (os.getpid() + next(_domains)) % 60


def node_env(domain: int, this_tree: bool = True, **extra: str) -> dict:
    """The environment of a node subprocess: DDS on loopback in ``domain``, unbuffered output,
    and (``this_tree``) this source tree first on PYTHONPATH."""
    env = ros_env(domain, PYTHONUNBUFFERED="1", **extra)
    return with_pythonpath(env, str(REPO)) if this_tree else env


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 30.0,
         log: str = "") -> int:
    """Stop ``proc`` with ``sig``; its exit code. Fails the test if it had to be killed."""
    code, stopped = stop_process(proc, timeout, sig)
    assert stopped, f"the process did not stop on {sig!r}:\n{log}"
    return code
