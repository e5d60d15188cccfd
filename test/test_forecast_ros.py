"""The forecast topics of the node (``~/forecast/goal``, ``path``, ``uncertainty``, ``arrival``)
and their rate limit: message by message (``outputs.ForecastOutputs``, ``ForecastClock``), then
over DDS as test_node.py runs the node (a subprocess, DDS on loopback in a leased domain).

Over DDS the waits count what the node says it published (``/diagnostics``), never time; the
forecasts are checked against the library's (``handoff.Predictor.forecast``) on the same poses
when the node received every pose (they are best effort).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from test_node import NODE, Client, start_node  # noqa: F401 (a fixture)
from visualization_msgs.msg import Marker, MarkerArray

from promp_predictor.constants import NS
from promp_predictor.core import synth
from promp_predictor.core.forecast.forecast import Forecast
from promp_predictor.core.model_loading import load_active
from promp_predictor.core.params import DEFAULT_PARAMS
from promp_predictor.online.handoff import ForecastClock, Predictor, Snapshot
from promp_predictor.online.segmenter import Segmenter, segmenter_config
from promp_predictor.ros.markers import CLASS_NS, FORECAST_GOAL_NS, FORECAST_PATH_NS
from promp_predictor.ros.outputs import (
    ARRIVAL_FIELDS,
    UNCERTAINTY_COLUMNS,
    UNKNOWN_ROTATION_VARIANCE,
    ForecastOutputs,
)

RELIABLE = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
UPPER = ([0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2])


def stamp_of(header) -> int:
    return header.stamp.sec * NS + header.stamp.nanosec


def covariance(row: np.ndarray) -> np.ndarray:
    """The 3x3 covariance of an uncertainty row's xx, xy, xz, yy, yz, zz."""
    cov = np.zeros((3, 3))
    cov[UPPER] = row
    return cov + np.triu(cov, 1).T


# ----- message by message -----
def test_forecast_messages_have_the_documented_layout() -> None:
    times = np.arange(0.0, 0.5, 0.1)  # 0 .. 0.4; the arrival at 0.25
    means = np.outer(times, [1.0, 2.0, 0.0])
    covs = np.array([np.diag([1.0, 2.0, 3.0]) * (1 + t) * 1e-4 for t in times])
    goal, goal_cov = np.array([0.3, 0.6, 0.0]), np.array([[4, 1, 0], [1, 3, 0], [0, 0, 2]]) * 1e-4
    stamp = 1_700_000_000 * NS + 123
    out = ForecastOutputs()
    out.fill(stamp, "world", Forecast(times, means, covs, goal, goal_cov, 0.25, (0.2, 0.4)))
    cov6 = np.array(out.goal.pose.covariance).reshape(6, 6)
    assert np.array_equal(cov6[:3, :3], goal_cov) and not cov6[:3, 3:].any()
    assert np.array_equal(cov6[3:, 3:], np.eye(3) * UNKNOWN_ROTATION_VARIANCE)
    p, o = out.goal.pose.pose.position, out.goal.pose.pose.orientation
    assert [p.x, p.y, p.z] == goal.tolist() and (o.x, o.y, o.z, o.w) == (0, 0, 0, 1)
    # the path: the points before the arrival (0, 0.1, 0.2), then the goal at the arrival
    poses = out.path.poses
    assert [stamp_of(q.header) - stamp for q in poses] == [0, 100_000_000, 200_000_000,
                                                           250_000_000]
    assert [[q.pose.position.x, q.pose.position.y, q.pose.position.z] for q in poses] \
        == [*means[:3].tolist(), goal.tolist()]
    assert all(q.header.frame_id == "world" for q in poses)
    assert stamp_of(out.goal.header) == stamp_of(out.path.header) == stamp
    dims = out.uncertainty.layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [("points", 4, 28),
                                                           (UNCERTAINTY_COLUMNS, 7, 7)]
    assert UNCERTAINTY_COLUMNS == "t,xx,xy,xz,yy,yz,zz" and out.uncertainty.layout.data_offset == 0
    rows = np.array(out.uncertainty.data).reshape(4, 7)
    assert np.allclose(rows[:, 0], [0.0, 0.1, 0.2, 0.25])
    for row, cov in zip(rows, [*covs[:3], goal_cov]):
        assert np.array_equal(covariance(row[1:]), cov)
    (dim,) = out.arrival.layout.dim
    assert (dim.label, dim.size, dim.stride) == (ARRIVAL_FIELDS, 3, 3) == ("median,lo95,hi95", 3, 3)
    assert list(out.arrival.data) == [0.25, 0.2, 0.4]
    # without uncertainty (a baseline's forecast): covariance[0] = -1, NaN rows, NaN interval
    out.fill(stamp, "world", Forecast(times, means, None, goal, None, 0.5))
    cov6 = np.array(out.goal.pose.covariance).reshape(6, 6)
    assert cov6[0, 0] == -1.0 and not cov6[:3, :3].ravel()[1:].any()
    assert len(out.path.poses) == 6  # every point (all before 0.5), then the goal
    rows = np.array(out.uncertainty.data).reshape(6, 7)
    assert np.allclose(rows[:, 0], [0, 0.1, 0.2, 0.3, 0.4, 0.5]) and np.isnan(rows[:, 1:]).all()
    assert out.arrival.data[0] == 0.5 and all(math.isnan(v) for v in out.arrival.data[1:])
    with pytest.raises(ValueError, match="arrival"):
        out.fill(stamp, "world", Forecast(times, means, None, goal, None, math.nan))


def test_the_forecast_clock() -> None:
    clock = ForecastClock()
    assert clock.due(0.0, 0.05)  # the first
    clock.mark(0.0)
    assert not clock.due(0.04, 0.05) and clock.due(0.05, 0.05)
    assert clock.due(0.0, 0.0)  # period 0: every prediction


# ----- over DDS -----
class ForecastClient(Client):
    """test_node's client, and the forecast topics (``~/forecast/*`` with ``topics``,
    ``~/markers`` with ``markers``)."""

    def __init__(self, domain: int, topics: bool = True, markers: bool = False) -> None:
        super().__init__(domain)
        self.received: dict[str, list] = {k: [] for k in ("goal", "path", "uncertainty",
                                                          "arrival", "markers")}
        self.subs = {}
        kinds = {"goal": PoseWithCovarianceStamped, "path": PathMsg,
                 "uncertainty": Float64MultiArray, "arrival": Float64MultiArray}
        for name, kind in kinds.items() if topics else ():
            self.subs[name] = self.node.create_subscription(
                kind, f"{NODE}/forecast/{name}", self.received[name].append, RELIABLE)
        if markers:
            self.subs["markers"] = self.node.create_subscription(
                MarkerArray, f"{NODE}/markers", self.received["markers"].append, RELIABLE)

    def wait_for_publishers(self, node) -> None:
        self.spin_until(lambda: all(s.get_publisher_count() for s in self.subs.values()), 30.0,
                        "the forecast publishers", node)

    def forecast_arrays(self) -> list[MarkerArray]:
        """The marker arrays that carry a forecast's markers (a goal ellipsoid)."""
        return [a for a in self.received["markers"]
                if any(m.ns == FORECAST_GOAL_NS for m in a.markers)]

    def prediction_arrays(self) -> list[MarkerArray]:
        """The marker arrays of the predictions (with the classes' spheres: no DELETEALL)."""
        return [a for a in self.received["markers"] if any(m.ns == CLASS_NS for m in a.markers)]

    def quiet(self, node) -> dict[str, str]:
        """Every pose sent counted, two diagnostics alike in predictions and forecasts (the
        node and its forecast thread stopped), ``~/goal`` caught up and every forecast the node
        counts in on each ``~/forecast/*`` topic subscribed; the last diagnostics."""
        keys = ("predictions", "forecasts", "forecast_skipped", "forecast_errors")

        def done() -> bool:
            last = self.diagnostics[-2:]
            if len(last) < 2 or int(last[-1]["received"]) < self.sent:
                return False
            if len({tuple(d[k] for k in keys) for d in last}) != 1:
                return False
            n, predictions = int(last[-1]["forecasts"]), int(last[-1]["predictions"])
            arrays = len(self.prediction_arrays()) if "markers" in self.subs else predictions
            return len(self.goals) == arrays == predictions \
                and all(len(self.received[k]) == n for k in self.subs if k != "markers")

        self.spin_until(done, 60.0, "the node quiet and its forecasts in", node)
        return self.diagnostics[-1]


def reach(seed: int, label: str) -> np.ndarray:
    """Rest, a table reach to ``label``, hold (no return: fewer predictions to wait for)."""
    out = synth.table_movement(np.random.default_rng(seed), label, "anna").xyz
    return np.concatenate([np.repeat(out[:1], 60, axis=0), out, np.repeat(out[-1:], 60, axis=0)])


def library_forecasts(stamps_xyz: list[tuple[int, np.ndarray]]) -> dict[int, Forecast]:
    """The library's forecast of each pose's stamp the node would predict at (the demo model,
    the default parameters), by stamp: the segmenter and the predictor as the node runs them."""
    active = load_active("", "default")
    seg = Segmenter(segmenter_config(DEFAULT_PARAMS, active.model.rate_hz))
    predictor, out = Predictor(max_methods=1), {}
    for stamp, xyz in stamps_xyz:
        if seg.push(stamp, "world", xyz) is None and seg.ready:
            snap = Snapshot(seg.movement_id, seg.points(), stamp, active.method,
                            DEFAULT_PARAMS["threshold"], "world")
            predictor.predict(snap)
            out[stamp] = predictor.forecast(snap)
    return out


def check_forecast(goal, path, uncertainty, arrival) -> None:
    """One forecast's four messages agree with each other and with the layout documented."""
    stamp = stamp_of(goal.header)
    assert stamp_of(path.header) == stamp and goal.header.frame_id == path.header.frame_id
    cov6 = np.array(goal.pose.covariance).reshape(6, 6)
    assert np.allclose(cov6, cov6.T, rtol=0, atol=1e-15)
    assert np.linalg.eigvalsh(cov6[:3, :3]).min() > 0  # positive definite
    assert np.array_equal(cov6[3:, 3:], np.eye(3) * UNKNOWN_ROTATION_VARIANCE)
    assert not cov6[:3, 3:].any()
    o = goal.pose.pose.orientation
    assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, 0.0, 1.0)
    ahead = np.array([stamp_of(p.header) - stamp for p in path.poses])
    assert ahead[0] >= 0 and np.all(np.diff(ahead) > 0), ahead
    g, last = goal.pose.pose.position, path.poses[-1].pose.position
    assert (last.x, last.y, last.z) == (g.x, g.y, g.z)  # the last pose is the goal ...
    median, lo, hi = arrival.data  # ... at the stamp + the arrival (to the ns)
    assert abs(ahead[-1] - median * NS) <= 1 and arrival.layout.dim[0].label == ARRIVAL_FIELDS
    assert (math.isnan(lo) and math.isnan(hi)) or lo <= median <= hi
    n = len(path.poses)
    assert [(d.label, d.size, d.stride) for d in uncertainty.layout.dim] == [
        ("points", n, 7 * n), (UNCERTAINTY_COLUMNS, 7, 7)]
    rows = np.array(uncertainty.data).reshape(n, 7)
    assert np.allclose(rows[:, 0] * NS, ahead, rtol=0, atol=1)  # t: the poses' times ahead
    assert np.array_equal(covariance(rows[-1, 1:]), cov6[:3, :3])  # the goal's, last
    assert all(np.linalg.eigvalsh(covariance(r)).min() > 0 for r in rows[:, 1:])


def test_every_prediction_gets_the_librarys_forecast(domain_id: int,
                                                     start_node) -> None:  # noqa: F811
    """forecast_period 0: every prediction offered a forecast (made, or counted as skipped
    when the forecast thread was busy with the one before), each stamped as a ``~/goal``
    (which comes as before), in order; each forecast's four messages as documented
    (``check_forecast``) and, when the node received every pose, the library's for the same
    poses (goal, covariances, path, arrival)."""
    client = ForecastClient(domain_id)
    try:
        node = start_node("-p", "forecast_period:=0.0")
        client.wait_ready(node)
        client.wait_for_publishers(node)
        msgs = client.stamped(reach(21, "LT"))
        client.send(msgs)
        counts = client.quiet(node)
        r = client.received
        predictions, forecasts = int(counts["predictions"]), int(counts["forecasts"])
        assert int(counts["forecast_errors"]) == 0, counts
        assert 0 < forecasts and forecasts + int(counts["forecast_skipped"]) == predictions
        stamps = [stamp_of(m.header) for m in r["goal"]]
        assert stamps == sorted(stamps) and set(stamps) <= set(client.goals)
        assert all(type(m) is PoseWithCovarianceStamped for m in r["goal"])
        assert all(type(m) is PathMsg for m in r["path"])
        assert all(type(m) is Float64MultiArray for m in r["uncertainty"] + r["arrival"])
        for messages in zip(r["goal"], r["path"], r["uncertainty"], r["arrival"], strict=True):
            check_forecast(*messages)
        if int(counts["received"]) == client.sent:  # nothing lost in DDS: the library's own
            wanted = library_forecasts([(stamp_of(m.header), np.array(
                [m.pose.position.x, m.pose.position.y, m.pose.position.z])) for m in msgs])
            for goal, path, arrival in zip(r["goal"], r["path"], r["arrival"]):
                f = wanted[stamp_of(goal.header)]
                cov6 = np.array(goal.pose.covariance).reshape(6, 6)
                p = goal.pose.pose.position
                assert np.allclose([p.x, p.y, p.z], f.goal, rtol=0, atol=1e-9)
                assert np.allclose(cov6[:3, :3], f.goal_cov, rtol=1e-6, atol=1e-12)
                assert np.isclose(arrival.data[0], f.arrival, rtol=1e-9)
                before = f.means[f.times < f.arrival]
                got = [[q.pose.position.x, q.pose.position.y, q.pose.position.z]
                       for q in path.poses]
                assert np.allclose(got, [*before, f.goal], rtol=0, atol=1e-9)
        assert node.stop() == 0, node.stderr()
    finally:
        client.close()


def test_forecasts_are_rate_limited_and_only_for_listeners(
        domain_id: int, start_node) -> None:  # noqa: F811
    """The default forecast_period (0.05 s): fewer forecasts than predictions, at least one per
    movement, no more than the time allows; their ellipsoids on ~/markers, for RViz alone.
    forecast_period 0 at run time: one per prediction. Nobody listening (and the commitment
    rule off, which forecasts for itself: test_assist_ros.py): none, while ~/goal goes on as
    before. Out-of-range periods are refused."""
    client = ForecastClient(domain_id, topics=False, markers=True)
    try:
        node = start_node("-p", "commitment_rule:=none")
        client.wait_ready(node)
        client.wait_for_publishers(node)
        assert client.get_param("forecast_period") == 0.05
        start = time.monotonic()
        client.feed(reach(22, "Box"))
        counts = client.quiet(node)
        elapsed = time.monotonic() - start
        predictions, forecasts = int(counts["predictions"]), int(counts["forecasts"])
        assert 1 <= forecasts < predictions, counts
        assert forecasts <= elapsed / 0.05 + 2, (forecasts, elapsed)  # a bound, never tight
        # a forecast's markers go out with the next prediction's (the last one's may not)
        ellipsoids = client.forecast_arrays()
        assert 1 <= len(ellipsoids) <= forecasts
        assert len(client.prediction_arrays()) == predictions  # still one array a prediction
        for a in ellipsoids:
            (goal,) = [m for m in a.markers if m.ns == FORECAST_GOAL_NS]
            o = goal.pose.orientation
            assert goal.type == Marker.SPHERE and goal.action == Marker.ADD
            assert abs(o.x ** 2 + o.y ** 2 + o.z ** 2 + o.w ** 2 - 1) < 1e-9
            assert min(goal.scale.x, goal.scale.y, goal.scale.z) > 0
            assert stamp_of(goal.header) in client.goals
            assert all(m.type == Marker.SPHERE for m in a.markers if m.ns == FORECAST_PATH_NS)

        for bad in (-0.1, 1.5):
            (result,) = client.set_params(forecast_period=bad)
            assert not result.successful and "forecast_period" in result.reason
        (result,) = client.set_params(forecast_period=0.0)
        assert result.successful, result.reason
        client.feed(reach(23, "BC"))
        again = client.quiet(node)
        offered = int(again["forecasts"]) + int(again["forecast_skipped"]) - forecasts \
            - int(counts["forecast_skipped"])
        assert offered == int(again["predictions"]) - predictions > 0  # every one

        client.node.destroy_subscription(client.subs.pop("markers"))
        client.spin_until(lambda: client.node.count_subscribers(f"{NODE}/markers") == 0, 30.0,
                          "the markers unsubscribed", node)
        goals = len(client.goals)
        client.feed(reach(24, "LB"))
        last = client.quiet(node)
        assert int(last["predictions"]) > int(again["predictions"]) and \
            len(client.goals) - goals == int(last["predictions"]) - int(again["predictions"])
        assert last["forecasts"] == again["forecasts"]  # nobody listens: none computed
        assert int(last["forecast_errors"]) == 0
        assert node.stop() == 0, node.stderr()
    finally:
        client.close()
