"""The tests' DDS domains (ros_helpers.leased_domain, conftest's domain_id): two test runs at
the same time on this machine never share one, and each test's environment stays on loopback."""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import sys

from ros_helpers import LOCK_DIR, REPO, TEST_DOMAINS, leased_domain

HOLD = 10  # domains each side holds at once: far more than a run's one

CHILD = f"""
import contextlib, sys
sys.path.insert(0, {str(REPO / "test")!r})
from ros_helpers import leased_domain
with contextlib.ExitStack() as stack:
    print(*[stack.enter_context(leased_domain()) for _ in range({HOLD})])
"""


def test_another_run_at_the_same_time_gets_other_domains() -> None:
    with contextlib.ExitStack() as stack:
        mine = {stack.enter_context(leased_domain()) for _ in range(HOLD)}
        out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                             timeout=60, check=True).stdout
    theirs = {int(d) for d in out.split()}
    assert len(mine) == len(theirs) == HOLD
    assert mine.isdisjoint(theirs), (mine, theirs)
    assert mine | theirs <= set(TEST_DOMAINS)
    assert not set(TEST_DOMAINS) & {0, 31, *range(100, 200)}  # the default, CI, manual runs


def locked_elsewhere(domain: int) -> bool:
    """Whether a lock is held on ``domain`` (tried from a descriptor of its own)."""
    fd = os.open(LOCK_DIR / str(domain), os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_a_domain_is_held_for_its_test_and_free_after_it() -> None:
    with leased_domain() as first:
        assert locked_elsewhere(first)
        with leased_domain() as second:
            assert second != first
    assert not locked_elsewhere(first) and not locked_elsewhere(second)


def test_the_fixture_confines_dds_to_loopback_in_its_domain(domain_id: int) -> None:
    assert domain_id in TEST_DOMAINS
    assert os.environ["ROS_DOMAIN_ID"] == str(domain_id)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["ROS_STATIC_PEERS"] == "" and "ROS_LOCALHOST_ONLY" not in os.environ
