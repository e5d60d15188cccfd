"""The package's declared dependencies match what its code and its launch files import:
package.xml (rosdep), the README's pip line for what rosdep cannot install, setup.py's
install_requires; and the wheel, installed with its dependencies into a fresh venv, runs the
offline commands.

The two tests that install into a fresh venv need a package index (the network one or the
machine's local one); without one they skip and say so.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from install_helpers import COLCON, REPO, build_wheel, clean_env, colcon_build, copy_tree, run
from packaging.requirements import Requirement

PACKAGE = REPO / "promp_predictor"
LAUNCH = REPO / "launch"

# Import name -> rosdep key (apt-backed on Ubuntu 24.04, or a ROS package).
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "ruamel": "python3-ruamel.yaml",
    "rclpy": "rclpy",
    "rcl_interfaces": "rcl_interfaces",
    "ament_index_python": "ament_index_python",
    "std_msgs": "std_msgs",
    "geometry_msgs": "geometry_msgs",
    "nav_msgs": "nav_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "std_srvs": "std_srvs",
    "visualization_msgs": "visualization_msgs",
    "lifecycle_msgs": "lifecycle_msgs",
    "rosgraph_msgs": "rosgraph_msgs",
    "launch": "launch",  # the launch files' (launch/*.launch.py)
    "launch_ros": "launch_ros",
    "numba": "python3-numba",
    "rosbags": "python3-rosbags-pip",  # rosdep installs it with pip
}
# Import name -> PyPI distribution, for imports with no rosdep key that installs them on Ubuntu
# 24.04 (rosdistro's python-fastdtw-pip installs another package, python-fastdtw; and fastdtw's
# C++ extension needs Cython and numpy at hand): the README's ROS section installs them with pip.
# test_rosdep.py checks the keys against rosdistro's rosdep files.
PIP_ONLY = {"fastdtw": "fastdtw"}
# Import name -> PyPI distribution of everything the pure core needs (setup.py install_requires).
DISTRIBUTIONS = {"numpy": "numpy", "scipy": "scipy", "yaml": "PyYAML",
                 "matplotlib": "matplotlib", "tqdm": "tqdm", "ruamel": "ruamel.yaml",
                 "numba": "numba", "rosbags": "rosbags", **PIP_ONLY}
ROS = {name for name, key in ROSDEP_KEYS.items() if not key.startswith("python3-")}
# Optional imports (inside a function), pinned in their own requirements file instead, with
# their distributions: aeon for the benchmark's reference methods (a one-line error when
# missing), scikit-learn for the methods' __sklearn_tags__ (only scikit-learn calls it).
OPTIONAL = {"aeon": ("requirements-bench.txt", "aeon"),
            "sklearn": ("requirements-bench.txt", "scikit-learn")}
# What a launch file needs besides its imports, by format: ``ros2 launch`` (ros2launch) runs
# it; launch_xml reads launch XML, whose <node> and $(find-pkg-share) are launch_ros's.
LAUNCH_NEEDS = {".py": {"ros2launch"}, ".xml": {"ros2launch", "launch", "launch_xml",
                                                "launch_ros"}}


def imports_of(paths: list[Path]) -> dict[str, set[str]]:
    """Top-level module -> the files of ``paths`` that import it (at any depth)."""
    found: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "promp_predictor":
                    found.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return found


def all_imports() -> dict[str, set[str]]:
    """Top-level module -> the files of promp_predictor/ that import it."""
    return imports_of(sorted(PACKAGE.rglob("*.py")))


def launch_files() -> list[Path]:
    """launch/*.launch.*, as setup.py installs them."""
    return sorted(LAUNCH.glob("*.launch.*"))


def launch_keys() -> dict[str, set[str]]:
    """rosdep key -> the launch files that need it: their imports' keys and ``LAUNCH_NEEDS``."""
    keys: dict[str, set[str]] = {}
    imports = imports_of([p for p in launch_files() if p.suffix == ".py"])
    for name, files in imports.items():
        assert name in ROSDEP_KEYS, f"{files} import {name}, which has no rosdep key here"
        keys.setdefault(ROSDEP_KEYS[name], set()).update(files)
    for path in launch_files():
        assert path.suffix in LAUNCH_NEEDS, f"{path.name}: a launch format unknown to this test"
        for key in LAUNCH_NEEDS[path.suffix]:
            keys.setdefault(key, set()).add(str(path.relative_to(REPO)))
    return keys


def module_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    names = {a.name.split(".")[0] for n in tree.body if isinstance(n, ast.Import) for a in n.names}
    return names | {n.module.split(".")[0] for n in tree.body
                    if isinstance(n, ast.ImportFrom) and n.level == 0 and n.module}


def third_party_imports() -> dict[str, set[str]]:
    """``all_imports`` without the optional ones."""
    return {name: files for name, files in all_imports().items() if name not in OPTIONAL}


def exec_depends() -> set[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)}


def pins() -> dict[str, str]:
    """Distribution (lower case) -> pinned version in requirements.txt."""
    out = {}
    for line in (REPO / "requirements.txt").read_text().splitlines():
        if "==" in line and not line.startswith("#"):
            name, version = line.split("#")[0].strip().split("==")
            out[name.lower()] = version
    return out


def install_requires() -> list[Requirement]:
    """setup.py's INSTALL_REQUIRES, read without running setup()."""
    for node in ast.parse((REPO / "setup.py").read_text()).body:
        if isinstance(node, ast.Assign) and node.targets[0].id == "INSTALL_REQUIRES":
            return [Requirement(r) for r in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no INSTALL_REQUIRES")


def readme_ros_pip_lines() -> list[str]:
    """The ``pip install`` commands of the README's section on the ROS 2 node."""
    text = (REPO / "README.md").read_text()
    section = text.split("\n## The ROS 2 node", 1)[1].split("\n## ", 1)[0]
    return [line.strip() for line in section.splitlines() if " pip install " in line]


def test_imports_are_known_to_this_test() -> None:
    imports = third_party_imports()
    assert {"numpy", "rclpy", "fastdtw", "numba", "rosbags"} <= set(imports)  # the scan works
    assert {"launch", "launch_ros"} <= set(launch_keys())  # that of the launch files too
    unknown = {name: files for name, files in imports.items()
               if name not in ROSDEP_KEYS and name not in PIP_ONLY}
    assert not unknown, f"third-party imports with no declared dependency: {unknown}"


def test_optional_imports_are_lazy_and_pinned() -> None:
    for name, files in all_imports().items():
        if name in OPTIONAL:
            for file in files:
                assert name not in module_level_imports(REPO / file), f"{file} imports {name}"
            requirements, distribution = OPTIONAL[name]
            pinned = (REPO / requirements).read_text()
            assert re.search(rf"^{distribution}==", pinned, re.M), \
                f"{requirements} lacks a {distribution} pin"


def needed_keys() -> dict[str, set[str]]:
    """rosdep key -> the files that need it: the package's imports and the launch files."""
    needed = launch_keys()
    for name, files in third_party_imports().items():
        if name in ROSDEP_KEYS:
            needed.setdefault(ROSDEP_KEYS[name], set()).update(files)
    return needed


def test_package_xml_declares_every_rosdep_key() -> None:
    declared = exec_depends()
    needed = needed_keys()
    missing = {key: files for key, files in needed.items() if key not in declared}
    assert not missing, f"package.xml lacks <exec_depend> for {missing}"
    unused = declared - set(needed) - {"rmw_implementation"}
    assert not unused, f"package.xml declares what neither the code nor the launch files " \
        f"need: {unused}"


def test_readme_pip_line_installs_what_rosdep_cannot() -> None:
    lines = readme_ros_pip_lines()
    assert lines, "README's ROS section has no pip install line"
    words = {w.strip("'\"") for line in lines for w in line.split()}
    pinned = pins()
    for name in third_party_imports():
        if name in PIP_ONLY:
            wanted = f"{PIP_ONLY[name]}=={pinned[PIP_ONLY[name]]}"
            assert wanted in words, f"README's pip lines lack {wanted}"
    fastdtw_line = next(line for line in lines if "fastdtw==" in line)
    assert "--no-build-isolation" in fastdtw_line and "CYTHON_FORCE_REGEN=1" in fastdtw_line


def test_docs_give_the_rosdep_line_and_pip_only_for_fastdtw() -> None:
    """docs/ros.md's lines for the README: the rosdep install that does the work, and pip lines
    for fastdtw (and Cython, to build it) only, at the pinned versions."""
    text = (REPO / "docs" / "ros.md").read_text()
    section = text.split("\n## For the README", 1)[1].split("\n## ", 1)[0]
    assert "rosdep install --from-paths src --ignore-src -y" in section
    lines = [line.strip() for line in section.splitlines() if " pip install " in line]
    words = {w for line in lines for w in line.split() if "==" in w}
    pinned = {**pins(), "cython": next(
        line.split("==")[1] for line in (REPO / "requirements-dev.txt").read_text().splitlines()
        if line.startswith("cython=="))}
    assert words == {f"fastdtw=={pinned['fastdtw']}", f"cython=={pinned['cython']}"}, words
    fastdtw_line = next(line for line in lines if "fastdtw==" in line)
    assert "--no-build-isolation" in fastdtw_line and "CYTHON_FORCE_REGEN=1" in fastdtw_line


def test_install_requires_covers_the_imports_with_ranges_holding_the_pins() -> None:
    requires = {r.name.lower(): r for r in install_requires()}
    pinned = pins()
    for name in third_party_imports():
        if name in ROS:
            continue  # from the ROS install, or PyPI with the `ros` extra
        dist = DISTRIBUTIONS[name].lower()
        assert dist in requires, f"install_requires lacks {dist} (imported as {name})"
    for dist, req in requires.items():
        assert str(req.specifier), f"{dist} has no version range"
        assert req.specifier.contains(pinned[dist]), f"{req} excludes the pin {pinned[dist]}"
        assert "==" not in str(req.specifier), f"{req}: pins belong in requirements.txt"


def test_the_lower_bounds_are_the_oldest_tested_versions() -> None:
    """requirements-oldest.txt (.ci/oldest's venv) pins each install_requires distribution at
    its lower bound, and .ci/run runs .ci/oldest."""
    oldest = {}
    for line in (REPO / "requirements-oldest.txt").read_text().splitlines():
        name, _, version = line.split("#")[0].strip().partition("==")
        if version:
            oldest[name.lower()] = version
    for req in install_requires():
        (low,) = [s.version for s in req.specifier if s.operator == ">="]
        assert oldest.get(req.name.lower()) == low, f"{req}: requirements-oldest.txt pins " \
            f"{oldest.get(req.name.lower())}"
    ros = [r for r in pins() if r.startswith("ros-jazzy-")]
    assert ros and all(oldest[r] == pins()[r] for r in ros)  # the same ROS 2 from PyPI
    assert "bash .ci/oldest" in (REPO / ".ci" / "run").read_text()


# ----- installing into a fresh venv


@pytest.fixture(scope="module")
def package_index(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Skip unless pip can fetch from an index: fastdtw's sdist is on no local wheel path."""
    probe = subprocess.run(
        [sys.executable, "-m", "pip", "download", "--no-deps", "-q",
         "-d", str(tmp_path_factory.mktemp("probe")), f"fastdtw=={pins()['fastdtw']}"],
        capture_output=True, text=True, timeout=300, env=clean_env())
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no output"])[-1]
        pytest.skip(f"no package index reachable (pip download fastdtw failed: {last})")


def fresh_venv(path: Path, own_pip: bool = True) -> Path:
    """A new venv; without ``own_pip`` (ensurepip takes 4 s of CPU), ``pip`` installs into
    it."""
    run([sys.executable, "-m", "venv", *([] if own_pip else ["--without-pip"]), path],
        timeout=300)
    return path / "bin" / "python"


def pip(python: Path, *args) -> list:
    """A pip command acting on the venv of ``python``, which has no pip of its own: this venv's
    pip, the version that ensurepip would have put there (pip's ``--python``)."""
    return [sys.executable, "-m", "pip", "--python", python, *args]


def test_wheel_installs_with_its_dependencies_and_runs(package_index: None,
                                                        tmp_path: Path) -> None:
    wheel = build_wheel(tmp_path)
    python = fresh_venv(tmp_path / "venv", own_pip=False)
    # The dependencies come from install_requires; requirements.txt only picks the tested versions.
    # (--no-compile: no bytecode for the thousands of files of scipy and numba that nothing
    # here imports; what is imported compiles as it is.)
    run(pip(python, "install", "-q", "--no-compile", "-c", REPO / "requirements.txt", wheel),
        timeout=1200, env=clean_env())
    run(pip(python, "check"), timeout=120, env=clean_env())
    work = tmp_path / "work"
    work.mkdir()
    cli = python.parent / "promp-predictor"
    where = run([python, "-c", "import promp_predictor; print(promp_predictor.__file__)"],
                timeout=60, cwd=work, env=clean_env()).stdout
    assert str(tmp_path / "venv") in where  # the installed copy, not the source tree
    env = clean_env()
    # A user's recording the way through: the shipped bag's movements as a dataset, a model
    # of them, its offline table and the bag streamed through it.
    bag = tmp_path / "venv" / "share" / "promp_predictor" / "bags" / "demo"  # shipped in the wheel
    assert (bag / "metadata.yaml").is_file()
    run([cli, "extract", bag, "-o", "data"], timeout=600, cwd=work, env=env)
    run([cli, "train", "data", "-o", "model.npz"], timeout=600, cwd=work, env=env)
    run([cli, "evaluate", "data", "--model", "model.npz", "--methods", "default",
         "--fractions", "1.0,0.6", "--json", "results.json"], timeout=600, cwd=work, env=env)
    out = run([cli, "stream", bag, "--model", "model.npz", "--json", "stream.json"],
              timeout=600, cwd=work, env=env).stdout
    assert "last prediction" in out
    for name in ("model.npz", "results.json", "stream.json"):
        assert (work / name).stat().st_size > 0


@pytest.mark.parametrize("mode", ["isolated", "setup.py develop"])
def test_editable_install_with_the_setuptools_pip_picks(package_index: None, tmp_path: Path,
                                                        mode: str) -> None:
    # The newest setuptools (what pip picks by default) has a develop command without
    # script_dir: setup.cfg must not set it. "isolated" is the default PEP 660 path;
    # "setup.py develop" the legacy path (no build isolation), where the old setup.cfg failed
    # with "command 'develop' has no such option 'script_dir'".
    src = copy_tree(tmp_path / "src")
    python = fresh_venv(tmp_path / "venv")  # setuptools' develop runs the venv's own pip
    run([python, "-m", "pip", "install", "-q", "--no-compile", "setuptools", "wheel"], timeout=600,
        env=clean_env())
    version = run([python, "-c", "import setuptools; print(setuptools.__version__)"],
                  timeout=60, env=clean_env()).stdout.strip()
    assert int(version.split(".")[0]) >= 80, f"pip picked setuptools {version}"
    flags = [] if mode == "isolated" else ["--no-use-pep517", "--no-build-isolation"]
    run([python, "-m", "pip", "install", "-q", *flags, "--no-deps", "-e", src], timeout=900,
        env=clean_env())
    where = run([python, "-c", "import importlib.util as u; "
                 "print(u.find_spec('promp_predictor').submodule_search_locations[0])"],
                timeout=60, cwd=tmp_path, env=clean_env()).stdout.strip()
    assert Path(where) == src / "promp_predictor"
    scripts = {p.name for p in (tmp_path / "venv" / "bin").iterdir()}
    assert "promp-predictor" in scripts and not {"node", "assist"} & scripts


@pytest.mark.skipif(not COLCON.exists(), reason=f"no colcon next to {sys.executable}")
def test_colcon_symlink_install_puts_node_in_lib(tmp_path: Path) -> None:
    # `setup.py develop` with script_dir from setup.py (setuptools < 80, as colcon-core needs);
    # test_colcon.py covers the plain `colcon build`.
    copy_tree(tmp_path / "src" / "promp_predictor")
    colcon_build(tmp_path, tmp_path / "src", "--symlink-install", env=clean_env())
