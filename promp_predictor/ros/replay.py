"""Replay a bag through the ROS node over DDS, on loopback, and score what comes back
(``promp-predictor replay``).

``replay_bag`` starts the node as a subprocess in a DDS domain of its own, with discovery limited
to this machine (``ros_env``), waits for its latched ``~/classes``, publishes the bag's poses as
their recorded CDR bytes on ``/promp_predictor/pose`` at the recorded timing (scaled by ``rate``,
on a monotonic-clock schedule; ``replay_client``), collects every label, stops the node with
SIGINT and returns ``report.online_report`` with the end-to-end latency (pose published -> label
received), paired and scored by ``replay_scoring``. ``passes`` N plays the bag N times in a row,
as ``ros2 bag play`` run again or ``--loop`` does: the same stamps again (a time reset for the
node), each pass scored on its own and all pooled.

Sim time: ``clock_hz`` (``replay --clock [HZ]``) publishes ``/clock`` as ``ros2 bag play
--clock`` does (``replay_client.BagClock``: the bag's time from its first pose, advancing at
``rate``, at ``clock_hz``, rosbag2's QoS; each pass from the start again) and starts the node
with ``use_sim_time:=true``: its ROS clock, so its diagnostics timer (1 s of bag time) and
``/diagnostics`` stamp, follow the bag. The clock runs on through the settle time, for the
node's last diagnostics. What the node decides is the same either way: the segmentation's
timing rules (``reset_time``, ``max_gap``, ``max_speed``, the time reset) read the poses'
header stamps, as do the outputs' stamps; only how fast it answers is on the wall clock
(latency, the hand-off slot's staleness bound, ``forecast_period``, the diagnostics' rates).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import promp_predictor
from promp_predictor.constants import NODE_NAME
from promp_predictor.online.param_file import load_params
from promp_predictor.online.replay_scoring import (
    ReplayCapture,
    format_replay_summary,
    record_trace,
    score,
)
from promp_predictor.recordings.bagfile import BagData, labelled_segments, read_bag
from promp_predictor.ros.ros_env import default_domain_id, ros_env, stop_process, with_pythonpath

__all__ = ["ReplayError", "format_replay_summary", "node_command", "replay_bag"]


class ReplayError(RuntimeError):
    """The node did not start, or the replay could not run; the message says why."""


def node_command(node_cmd: Sequence[str] | str | None = None, params_path: str | None = None,
                 model_path: str | None = None, method: str | None = None,
                 sim_time: bool = False) -> list[str]:
    """The node's command line: ``node_cmd`` (default: this Python running the module) plus
    the ROS arguments for the parameter file, the model, the method and ``use_sim_time``."""
    if node_cmd is None:
        cmd = [sys.executable, "-m", "promp_predictor.ros.node"]
    elif isinstance(node_cmd, str | os.PathLike):
        cmd = [os.fspath(node_cmd)]
    else:
        cmd = [os.fspath(c) for c in node_cmd]
    ros = []
    if params_path is not None:
        ros += ["--params-file", str(Path(params_path).resolve())]
    if model_path is not None:
        ros += ["-p", f"model_path:={Path(model_path).expanduser().resolve()}"]
    if method is not None:
        ros += ["-p", f"method:={method}"]
    if sim_time:
        ros += ["-p", "use_sim_time:=true"]
    return [*cmd, "--ros-args", *ros] if ros else cmd


def _tail(path_or_file, limit: int = 4000) -> str:
    try:
        path_or_file.flush()
        path_or_file.seek(0)
        text = path_or_file.read().decode(errors="replace")
    except (OSError, ValueError):
        return ""
    return text[-limit:].strip()


def process_usage(pid: int) -> tuple[float, float]:
    """CPU time (s, user + system) and resident memory (MB) of a process, from /proc."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        rss = int(fields[21]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, IndexError, ValueError):
        return math.nan, math.nan
    return cpu, rss


def played_again(bag: BagData, passes: int) -> BagData:
    """``bag``'s poses ``passes`` times in a row, as ``ros2 bag play`` run again sends them:
    the same header stamps, each pass's bag times one pose interval after the last pass's."""
    if passes == 1:
        return bag
    first, last = bag.poses[0].bag_ns, bag.poses[-1].bag_ns
    span = last - first + (last - first) // max(len(bag.poses) - 1, 1)
    return dataclasses.replace(bag, poses=[dataclasses.replace(p, bag_ns=p.bag_ns + k * span)
                                           for k in range(passes) for p in bag.poses])


def _check_args(bag_path, model_path, params_path, rate: float, domain: int,
                pose_topic: str | None = None, passes: int = 1) -> tuple[BagData, dict]:
    """The bag to replay (``passes`` times in a row) and the parameters, once every argument is
    known to be usable."""
    if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a positive number, got {rate!r}")
    if not (isinstance(passes, int) and passes >= 1):
        raise ValueError(f"passes must be a whole number from 1, got {passes!r}")
    if model_path is not None and not Path(model_path).is_file():
        raise FileNotFoundError(f"{model_path}: no such model file")
    params = load_params(params_path, NODE_NAME, extra_keys=("model_path",))  # fail early
    if not 0 <= domain <= 232:
        raise ValueError(f"domain_id must be in [0, 232], got {domain}")
    bag = read_bag(bag_path, pose_topic)
    if not bag.poses:
        raise ValueError(f"{bag_path}: no poses to replay")
    return played_again(bag, passes), params


def _check_options(passes: int, forecast: bool, clock_hz: float | None) -> None:
    """The options beyond ``_check_args``'s: forecasts of one pass, a positive clock rate."""
    if forecast and passes > 1:
        raise ValueError(f"forecasts are scored over one pass (got {passes} passes): the "
                         "passes' stamps repeat")
    if clock_hz is not None and not (isinstance(clock_hz, int | float) and not isinstance(
            clock_hz, bool) and math.isfinite(clock_hz) and clock_hz > 0):
        raise ValueError(f"clock_hz must be a positive number, got {clock_hz!r}")


def bag_clock(bag: BagData, rate: float, clock_hz: float | None, passes: int = 1):
    """The ``replay_client.BagClock`` of replaying ``bag`` (``passes`` plays laid end to end by
    ``played_again``) at ``rate`` with ``/clock`` at ``clock_hz``; None without."""
    if clock_hz is None:
        return None
    from promp_predictor.ros.replay_client import BagClock  # rclpy: only for a replay

    first = bag.poses[0].bag_ns
    pass_ns = bag.poses[len(bag.poses) // passes].bag_ns - first if passes > 1 else 0
    return BagClock(first, float(rate), float(clock_hz), pass_ns, passes)


def _client_type(forecast: bool) -> type | None:
    """The replay's DDS side: ``ForecastClient`` for ``forecast``, else the default."""
    if not forecast:
        return None
    from promp_predictor.ros.replay_client import ForecastClient  # rclpy: only for a replay

    return ForecastClient


def _node_env(domain: int, node_cmd) -> dict:
    """The node's environment: loopback DDS in ``domain``; without ``node_cmd``, this very
    package first on PYTHONPATH (wherever it is imported from)."""
    env = ros_env(domain)
    if node_cmd is None:
        env = with_pythonpath(env, str(Path(promp_predictor.__file__).resolve().parent.parent))
    return env


@contextlib.contextmanager
def _environ(env: dict, keys: Sequence[str]) -> Iterator[None]:
    """``keys`` of ``env`` set in this process (rclpy reads them), restored afterwards."""
    saved = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: env[k] for k in keys})
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@contextlib.contextmanager
def _collection_paused() -> Iterator[None]:
    """No collection pauses in the measurement: what is allocated so far is frozen (see
    node.main), and the collector stays off while the poses go out, or its passes over the
    growing lists of answers would stall the publisher and send poses in bursts."""
    was_enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _drive(proc: subprocess.Popen, err_file, domain: int, bag: BagData, rate: float,
           startup_timeout: float, settle_s: float, probabilities: bool = False,
           advance: Callable[[int], None] | None = None,
           client_type: type | None = None, clock=None) -> tuple[ReplayCapture, dict]:
    """Wait for the node, publish the bag, collect the answers; the capture and the node's
    CPU and memory use while the poses went out. ``advance(k)``: k more poses published;
    ``client_type``: the DDS side (default ``replay_client.ReplayClient``); ``clock``: a
    ``replay_client.BagClock`` to publish on ``/clock`` (then ``usage["clock"]``)."""
    from promp_predictor.ros.replay_client import ReplayClient  # rclpy: only for a replay

    done = [0]

    def published() -> None:
        if advance is not None and len(client.capture.published) > done[0]:
            advance(len(client.capture.published) - done[0])
            done[0] = len(client.capture.published)

    def node_alive() -> None:
        if proc.poll() is not None:
            raise ReplayError(f"the node exited with code {proc.returncode}\n{_tail(err_file)}")
        published()

    client = (client_type or ReplayClient)(domain, probabilities)
    last_diagnostics_s = 3.0 if clock is None else 2.0 + 1.0 / rate  # 1 s of the node's time
    try:
        if clock is not None:
            client.start_clock(clock)
        deadline = time.monotonic() + startup_timeout
        client.spin_while(lambda: not client.connected(), node_alive, until=deadline)
        if not client.connected():
            raise ReplayError(f"the node did not come up within {startup_timeout:g} s (no "
                              f"{NODE_NAME}/classes or no matched topics)\n{_tail(err_file)}")
        with _collection_paused():
            usage_start, wall_start = process_usage(proc.pid), time.monotonic()
            client.publish([(p.bag_ns, p.stamp_ns, p.raw) for p in bag.poses], rate, node_alive)
            published()
            usage_end, wall_end = process_usage(proc.pid), time.monotonic()
        last_pose = time.monotonic()
        client.spin_while(lambda: True, until=last_pose + settle_s)  # stragglers
        diagnostics = client.capture.diagnostics
        client.spin_while(lambda: client.DIAGNOSTICS and not (
            diagnostics and diagnostics[-1][0] > last_pose),
            until=time.monotonic() + last_diagnostics_s)
    finally:
        client.close()
    cpu_s = usage_end[0] - usage_start[0]
    cpu = 100.0 * cpu_s / max(wall_end - wall_start, 1e-9)
    return client.capture, {"node_cpu_percent": cpu, "node_cpu_s": cpu_s,
                            "node_rss_mb_start": usage_start[1],
                            "node_rss_mb_end": usage_end[1],
                            "duration_s": wall_end - wall_start,
                            **({"clock": client.clock_report()} if clock is not None else {})}


def drive_process(cmd: list[str], env: dict, domain: int, bag: BagData, rate: float,
                  startup_timeout: float = 60.0, settle_s: float = 1.0,
                  probabilities: bool = False, advance: Callable[[int], None] | None = None,
                  client_type: type | None = None,
                  clock=None) -> tuple[ReplayCapture, dict, int, str]:
    """Start ``cmd`` (a node) in ``env``, publish ``bag``'s poses to it at ``rate`` (``_drive``,
    and ``clock`` on ``/clock``) and stop it with SIGINT: the capture, the usage, its exit code
    and its stderr's tail."""
    with (tempfile.TemporaryFile() as out_file, tempfile.TemporaryFile() as err_file,
          _environ(env, ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID"))):
        proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=out_file,
                                stderr=err_file)
        try:
            capture, usage = _drive(proc, err_file, domain, bag, rate, startup_timeout, settle_s,
                                    probabilities, advance, client_type, clock)
        except ReplayError as exc:
            raise ReplayError(f"{exc} [{' '.join(cmd)}]") from None
        except RuntimeError as exc:  # the publisher thread failed
            raise ReplayError(str(exc)) from None
        finally:
            returncode, _ = stop_process(proc)
        return capture, usage, returncode, _tail(err_file)


def replay_forecasts(capture: ReplayCapture, bag: BagData, params: dict, segments,
                     model_path) -> dict:
    """The scores of the forecasts a replay captured, against the recording's own future
    (``forecast_scoring``; its truth as ``stream --forecast`` reads it), at the model's rate."""
    from promp_predictor.core.model_loading import load_model
    from promp_predictor.online.forecast_scoring import captured_forecasts, forecast_scores
    from promp_predictor.recordings.bag_stream import forecast_plan

    _, model = load_model(model_path or params.get("model_path") or None)
    track, wanted = forecast_plan(bag, params, segments)
    made = captured_forecasts(capture.forecast_paths, capture.forecast_rows,
                              capture.forecast_arrivals)
    return forecast_scores([(s, f) for s, f in made if wanted(s)], segments, track,
                           model.rate_hz, method=params.get("method", "default"))


def replay_bag(
    bag_path: str | Path,
    model_path: str | Path | None = None,
    params_path: str | Path | None = None,
    rate: float = 1.0,
    method: str | None = None,
    domain_id: int | None = None,
    node_cmd: Sequence[str] | str | None = None,
    startup_timeout: float = 60.0,
    settle_s: float = 1.0,
    pose_topic: str | None = None,
    trace=None,
    advance: Callable[[int], None] | None = None,
    passes: int = 1,
    forecast: bool = False,
    clock_hz: float | None = None,
) -> dict:
    """Replay ``bag_path`` through the node and score it (see the module docstring).

    ``model_path`` None lets the node use its default (the demo model); ``params_path`` is a
    ``ros__parameters`` YAML passed with ``--params-file``; ``method`` overrides its method.
    The result is ``report.online_report`` plus ``bag``, ``method``, ``threshold``, ``counts``
    (the node's last diagnostics) and ``replay`` (poses published, labels received, poses never
    answered, pairing, node exit code and command). ``pose_topic`` None: the bag's only one;
    ``trace`` (an ``OnlineTrace``) records every prediction with the probabilities the node
    published; ``advance(k)``: k more poses published; ``passes``: plays in a row.
    ``forecast``: the forecasts the node published (``~/forecast/*``) are captured and scored
    against the recording's own future (``"forecast"``, as ``stream --forecast``'s).
    ``clock_hz``: sim time (the module docstring), ``/clock`` published at that rate (``ros2
    bag play --clock``'s default: 40) and the node started with ``use_sim_time:=true``;
    ``replay["clock"]`` then holds ``ReplayClient.clock_report``."""
    domain = default_domain_id() if domain_id is None else int(domain_id)
    bag, params = _check_args(bag_path, model_path, params_path, rate, domain, pose_topic, passes)
    _check_options(passes, forecast, clock_hz)
    segments = labelled_segments(bag)
    cmd = node_command(node_cmd, params_path, model_path, method, sim_time=clock_hz is not None)
    capture, usage, returncode, stderr_tail = drive_process(
        cmd, _node_env(domain, node_cmd), domain, bag, rate, startup_timeout, settle_s,
        trace is not None, advance, _client_type(forecast), bag_clock(bag, rate, clock_hz, passes))
    stamps = [p.stamp_ns for p in bag.poses]
    timeline = bag.counted(params["frame_id"])
    report, figures = score(capture, stamps, segments, params["max_gap"], timeline)
    counts = capture.diagnostics[-1][1] if capture.diagnostics else {}
    if trace is not None:
        record_trace(trace, capture, stamps, segments, params["max_gap"],
                     float(counts.get("threshold", math.nan)), timeline)
    if forecast:
        report["forecast"] = replay_forecasts(capture, bag, params, segments, model_path)
    return {
        **report,
        "bag": str(bag_path),
        "model": counts.get("model_path", None if model_path is None else str(model_path)),
        "method": counts.get("method", method),
        "threshold": float(counts["threshold"]) if "threshold" in counts else None,
        "counts": counts,
        "replay": {"rate": float(rate), "domain_id": domain, **figures, "node_cmd": cmd,
                   "node_returncode": returncode, **usage,
                   "node_stderr_tail": stderr_tail[-2000:]},
    }
