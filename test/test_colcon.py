"""The package as colcon builds it (the ``node`` executable in lib/promp_predictor, the launch
files in share/promp_predictor/launch) and as pip builds it (a wheel without ``node``, which
would shadow Node.js on PATH).

DDS stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a domain of its own).
"""

from __future__ import annotations

import configparser
import json
import os
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import rclpy
from install_helpers import BIN, COLCON, REPO, build_wheel, colcon_build
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from ros_helpers import node_env, stop
from std_msgs.msg import String
from test_launch import read_launch

from promp_predictor.core import MovementModel, synth

PY = f"python{sys.version_info.major}.{sys.version_info.minor}"


def wait_for_classes(domain: int, proc: subprocess.Popen, log: Path,
                     timeout: float = 60.0) -> list[str]:
    """The node's latched ~/classes, received in a context of this test's own."""
    context = Context()
    rclpy.init(context=context, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(f"colcon_test_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        got: list[list[str]] = []
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, "/promp_predictor/classes",
                                 lambda m: got.append(json.loads(m.data)), latched)
        deadline = time.monotonic() + timeout
        while not got:
            assert proc.poll() is None, f"node exited ({proc.returncode}):\n{log.read_text()}"
            assert time.monotonic() < deadline, f"no ~/classes:\n{log.read_text()}"
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        return got[-1]
    finally:
        rclpy.try_shutdown(context=context)


def start_and_stop(cmd: list, env: dict, cwd: Path, log: Path, domain: int) -> tuple[list, str]:
    with log.open("wb") as out:
        proc = subprocess.Popen([str(c) for c in cmd], env=env, cwd=cwd,
                                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT)
    try:
        classes = wait_for_classes(domain, proc, log)
    finally:
        code = stop(proc, log=log.read_text())
    text = log.read_text()
    assert code == 0, f"exit code {code} after SIGINT:\n{text}"
    assert "Traceback" not in text
    return classes, text


@pytest.mark.skipif(not COLCON.exists(), reason=f"no colcon next to {sys.executable}")
def test_colcon_build_installs_a_working_node(tmp_path: Path, domain_id: int) -> None:
    domain = domain_id
    env = node_env(domain, this_tree=False, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    env.pop("PYTHONPATH", None)
    prefix = colcon_build(tmp_path, REPO, env=env)
    node = prefix / "lib" / "promp_predictor" / "node"
    params = prefix / "share" / "promp_predictor" / "config" / "params.yaml"
    assert params.is_file()
    assert_the_launch_files_are_installed(prefix)

    model = tmp_path / "model.npz"
    MovementModel.from_movements(
        synth.table_set(0, dict.fromkeys(synth.TABLE_LABELS, 30))).save(model)
    site = prefix / "lib" / PY / "site-packages"
    run_env = {**env, "PYTHONPATH": str(site), "AMENT_PREFIX_PATH": str(prefix)}
    classes, log = start_and_stop(
        [node, "--ros-args", "--params-file", params, "-p", f"model_path:={model}"],
        run_env, tmp_path, tmp_path / "node.log", domain)
    assert classes == ["BC", "Box", "LB", "LT"]
    assert f"using model {model}" in log

    installed_demo = site / "promp_predictor" / "data" / "demo_model.npz"
    if installed_demo.exists():  # the default model is found inside the install
        _, log = start_and_stop([node], run_env, tmp_path, tmp_path / "demo.log", domain)
        assert str(installed_demo) in log
    assert_the_robot_node_runs(prefix / "lib" / "promp_predictor" / "assist", model, run_env,
                               tmp_path / "assist.log")


def assert_the_launch_files_are_installed(prefix: Path) -> None:
    """share/promp_predictor/launch holds launch/'s files as they are, and every executable and
    parameter file each names (read as test_launch.py reads them, the package's share directory
    the install's) is in the install."""
    share = prefix / "share" / "promp_predictor"
    sources = sorted((REPO / "launch").glob("*.launch.*"))
    installed = sorted((share / "launch").iterdir())
    assert sources and [p.name for p in installed] == [p.name for p in sources]
    for path, source in zip(installed, sources):
        assert path.read_bytes() == source.read_bytes(), path.name
        for node in read_launch(path, shares={"promp_predictor": share}).nodes:
            executable = prefix / "lib" / "promp_predictor" / node.executable
            assert executable.is_file() and os.access(executable, os.X_OK), (path.name, node)
            assert node.param_files, (path.name, node)
            for params in node.param_files:
                assert params.is_file() and share in params.parents, (path.name, params)


def assert_the_robot_node_runs(assist: Path, model: Path, env: dict, log: Path) -> None:
    """``ros2 run promp_predictor assist``: it starts with the model, and SIGINT ends it with
    exit code 0 and its summary on stdout."""
    with log.open("wb") as out:
        proc = subprocess.Popen([str(assist), "--ros-args", "-p", f"model_path:={model}"],
                                env=env, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60.0
        while "policies reactive" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
    finally:
        code = stop(proc, log=log.read_text())
    text = log.read_text()
    assert code == 0 and "Traceback" not in text, text
    assert '"policies"' in text and f"model {model}" in text


def test_wheel_has_no_node_script(tmp_path: Path) -> None:
    wheel = build_wheel(tmp_path)
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        (entry,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
        parser = configparser.ConfigParser()
        parser.read_string(zf.read(entry).decode())
    scripts = dict(parser["console_scripts"])
    assert "node" not in scripts and "assist" not in scripts, scripts
    assert scripts.get("promp-predictor") == "promp_predictor.cli:main"
    assert not [n for n in names if "/scripts/" in n and n.endswith(("/node", "/assist"))]
    assert "promp_predictor/ros/node.py" in names  # the module is there, only the script is not
