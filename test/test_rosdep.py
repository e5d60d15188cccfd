"""Every key of package.xml resolves as ``rosdep install`` resolves it on a Jazzy machine
(Ubuntu 24.04, noble): a rosdep key of rosdistro's ``rosdep/base.yaml`` or ``rosdep/python.yaml``
(copies in ``shared/rosdistro`` beside the repository) with a rule for ``ubuntu`` that covers
noble (all releases, ``noble`` or ``*``), or a ROS package of the distribution (rclpy and the
message packages, which rosdep finds in rosdistro's distribution file, not in those copies:
checked against the ament index of the ROS this runs with; the launch system, which only the
launch files need and which is not installed here, against ``JAZZY_NOT_HERE``). Without the
copies, the test skips and says so.
"""

from __future__ import annotations

import os
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from test_packaging import launch_keys

REPO = Path(__file__).resolve().parents[1]
# shared/ lies beside the checkout (CI's clone, /work/main) or beside its worktrees' folder.
ROSDISTRO = next((p for p in (REPO.parent / "shared" / "rosdistro",
                              REPO.parents[1] / "shared" / "rosdistro")
                  if (p / "python.yaml").is_file()), None)
OS, RELEASE = "ubuntu", "noble"
INSTALLERS = {"apt", "pip", "source"}
DEPEND_TAGS = ("depend", "build_depend", "buildtool_depend", "exec_depend", "test_depend")
# Keys whose rule must install this very package (with this installer): a pip key can name
# another project than the one imported, as rosdistro's python-fastdtw-pip does.
INSTALLS = {"python3-rosbags-pip": ("pip", "rosbags"), "python3-numba": ("apt", "python3-numba")}
# ROS packages of Jazzy that ROS 2 from PyPI does not install here (it brings rclpy and the
# messages, not the launch system), so no ament index here can vouch for them: rosdistro's
# jazzy/distribution.yaml (at 8468e88, the commit of the copies) lists them, repository ->
# packages. Taken only for keys that only the launch files need (test_packaging.launch_keys).
JAZZY_NOT_HERE = {"ros2/launch": {"launch", "launch_xml", "launch_yaml"},
                  "ros2/launch_ros": {"launch_ros", "ros2launch"}}


def package_keys() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for tag in DEPEND_TAGS for e in root.iter(tag)}


@pytest.fixture(scope="module")
def rules() -> dict:
    if ROSDISTRO is None:
        pytest.skip(f"no copy of rosdistro's rosdep files (python.yaml, base.yaml) in "
                    f"{REPO.parent / 'shared' / 'rosdistro'}")
    out: dict = {}
    for name in ("base.yaml", "python.yaml"):
        out.update(yaml.safe_load((ROSDISTRO / name).read_text()))
    return out


def resolve(rule: dict, os_name: str = OS, release: str = RELEASE) -> tuple[str, list] | None:
    """(installer, packages) that ``rule`` gives on ``os_name`` ``release``, or None."""
    entry = rule.get(os_name)
    if isinstance(entry, dict) and not set(entry) & INSTALLERS:  # by release
        entry = entry.get(release, entry.get("*"))
    if isinstance(entry, list):
        return ("apt", entry) if entry else None
    if isinstance(entry, dict) and len(entry) == 1:
        ((installer, spec),) = entry.items()
        packages = spec.get("packages") if isinstance(spec, dict) else None
        if installer in INSTALLERS and packages:
            return installer, list(packages)
    return None


def ros_packages() -> set[str]:
    """The ROS packages of the ament index (AMENT_PREFIX_PATH, or this venv's prefix, where
    ROS 2 from PyPI puts it)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    found = set()
    for prefix in [*prefixes, sys.prefix]:
        index = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages"
        if index.is_dir():
            found |= {p.name for p in index.iterdir()}
    return found


def test_resolve_reads_rosdep_rules() -> None:
    assert resolve({"ubuntu": ["python3-a"]}) == ("apt", ["python3-a"])
    assert resolve({"ubuntu": {"*": ["python3-a"]}}) == ("apt", ["python3-a"])
    assert resolve({"ubuntu": {"noble": ["python3-a"], "jammy": ["b"]}}) == ("apt", ["python3-a"])
    assert resolve({"ubuntu": {"pip": {"packages": ["a"]}}}) == ("pip", ["a"])
    assert resolve({"ubuntu": {"noble": {"pip": {"packages": ["a"]}}}}) == ("pip", ["a"])
    for nothing in ({"debian": ["a"]}, {"ubuntu": {"bionic": ["a"], "focal": ["a"]}},
                    {"ubuntu": {"noble": None}}, {"ubuntu": []}, {"ubuntu": {"noble": []}}):
        assert resolve(nothing) is None, nothing


def test_every_package_xml_key_resolves_on_noble(rules: dict) -> None:
    keys = package_keys()
    ros = ros_packages()
    assert "rclpy" in ros, "no ament index found (ROS 2 not installed?)"
    elsewhere = set().union(*JAZZY_NOT_HERE.values()) & set(launch_keys())
    unresolved = {}
    for key in sorted(keys):
        if key in rules:
            if resolve(rules[key]) is None:
                unresolved[key] = rules[key].get(OS)
        elif key not in ros and key not in elsewhere:
            unresolved[key] = "neither a rosdep key nor a ROS package"
    assert not unresolved, f"package.xml keys rosdep cannot install on {RELEASE}: {unresolved}"
    for key, wanted in INSTALLS.items():
        if key in keys:
            installer, packages = resolve(rules[key])
            assert (installer, packages) == (wanted[0], [wanted[1]]), key


def test_fastdtw_has_no_key_that_installs_it(rules: dict) -> None:
    """Why fastdtw is a pip line: the only key of its name installs another PyPI project."""
    named = {key: resolve(rule) for key, rule in rules.items() if "fastdtw" in key}
    assert all(got is None or "fastdtw" not in got[1] for got in named.values()), named
    assert named.get("python-fastdtw-pip") == ("pip", ["python-fastdtw"])
    assert not package_keys() & set(named)
