"""The ROS test environment: the DDS domains of the tests (``leased_domain``, which conftest's
``domain_id`` fixture gives every test that starts DDS), the environment of a node subprocess
(``promp_predictor.ros.ros_env``, as the replay uses) and stopping it."""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from promp_predictor.ros.ros_env import ros_env, stop_process, with_pythonpath

REPO = Path(__file__).resolve().parents[1]
# 40-99 and 200-232: away from the CI's 31, manual runs' and the replay's default 100-199 and
# DDS's maximum 232 (on Linux, 233 and up would need ports above 65535).
TEST_DOMAINS = (*range(40, 100), *range(200, 233))
LOCK_DIR = Path(tempfile.gettempdir()) / "promp_predictor_test_domains"
_tests = itertools.count()


@contextlib.contextmanager
def leased_domain() -> Iterator[int]:
    """A DDS domain of ``TEST_DOMAINS`` that no other test holds on this machine, this run or
    another (an exclusive lock on LOCK_DIR/<domain>, released on exit). The search starts at an
    offset from the pid and the test's number, so runs that cannot see each other's locks (no
    shared /tmp) still spread over the range."""
    LOCK_DIR.mkdir(exist_ok=True)
    with contextlib.suppress(OSError):
        LOCK_DIR.chmod(0o1777)  # the lock files of every user's runs (sticky: none removed)
    start = os.getpid() * 7 + next(_tests)  # runs started one after the other: 7 apart
    for k in range(len(TEST_DOMAINS)):
        domain = TEST_DOMAINS[(start + k) % len(TEST_DOMAINS)]
        try:  # read-only is enough for flock, so another user's lock file works too
            fd = os.open(LOCK_DIR / str(domain), os.O_RDONLY | os.O_CREAT, 0o644)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        try:
            yield domain
        finally:
            os.close(fd)  # releases the lock
        return
    raise RuntimeError(f"every test DDS domain is held (locks in {LOCK_DIR})")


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


def spin_until(executor, done, timeout: float, what: str, node) -> None:
    """Spin ``executor`` until ``done()``; fail naming ``what``, with the log of ``node`` (a
    test's node process: ``alive()``, ``stderr()``), if the node exits or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while not done():
        assert node.alive(), f"the node exited while waiting for {what}:\n{node.stderr()}"
        assert time.monotonic() < deadline, f"no {what} in {timeout} s:\n{node.stderr()}"
        executor.spin_once(timeout_sec=0.05)
