"""The environment of a process that uses ROS here: DDS confined to this machine in a domain of
its own, and stopping such a process. No rclpy; the replay and the tests use it."""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Mapping


def default_domain_id() -> int:
    """A DDS domain for this process (100-199: away from the tests' 40-99 and 200-232 and the
    CI's 31)."""
    return 100 + os.getpid() % 100


def ros_env(domain_id: int, base: Mapping[str, str] | None = None, **extra: str) -> dict:
    """``base`` (default: this process's environment) with DDS confined to loopback in
    ``domain_id``, plus ``extra``."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id),
               ROS_STATIC_PEERS="", **extra)
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def with_pythonpath(env: dict, root: str) -> dict:
    """``env`` with ``root`` first on PYTHONPATH (to run the package of this very tree)."""
    return {**env, "PYTHONPATH": os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)}


def stop_process(proc: subprocess.Popen, timeout: float = 15.0,
                 sig: int = signal.SIGINT) -> tuple[int, bool]:
    """Send ``sig``, wait ``timeout`` s, then kill. The exit code (negative: the signal that
    ended it) and whether it stopped on ``sig`` (False: it had to be killed)."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10.0)
            return proc.returncode, False
    return proc.returncode, True
