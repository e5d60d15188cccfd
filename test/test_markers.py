"""``~/markers`` message by message (markers.py), the forecast's ellipsoids too; test_node.py and
test_forecast_ros.py have them over DDS."""

from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

from promp_predictor.core import Prediction
from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast, inside_ellipsoid
from promp_predictor.ros.markers import (
    CLASS_NS,
    FORECAST_GOAL_NS,
    FORECAST_PATH_NS,
    FORECAST_STEP_S,
    FORECAST_TEXT_NS,
    GOAL_ALPHA,
    LABEL_SPHERE_M,
    LABEL_TEXT_M,
    PALETTE,
    PATH_NS,
    SPHERE_M,
    TEXT_M,
    TEXT_NS,
    ForecastMarkers,
    Markers,
    delete_all,
    ellipsoid,
    quaternion,
)

TABLE = ("BC", "Box", "LB", "LT")


def split(markers: list[Marker]) -> tuple[list[Marker], list[Marker], list[Marker]]:
    by = {ns: [m for m in markers if m.ns == ns] for ns in (CLASS_NS, TEXT_NS, PATH_NS)}
    assert sum(map(len, by.values())) == len(markers)
    return by[CLASS_NS], by[TEXT_NS], by[PATH_NS]


def test_one_sphere_and_text_per_class_and_the_path() -> None:
    header = Header(frame_id="world")
    header.stamp.sec, header.stamp.nanosec = 1_700_000_000, 123
    rng = np.random.default_rng(0)
    ends = rng.normal(size=(4, 3))
    out = Markers(header)
    first = None
    for n_path, label in [(20, "Box"), (5, None), (12, "LT")]:
        proba = rng.dirichlet(np.ones(4))
        path = rng.normal(size=(n_path, 3))
        array = out.fill(TABLE, ends, Prediction(proba, label, path[-1], path))
        first = first or array.markers[0]
        assert array.markers[0] is first  # refilled, not rebuilt
        spheres, texts, (line,) = split(array.markers)
        assert [m.id for m in spheres] == [m.id for m in texts] == [0, 1, 2, 3]
        for k, (sphere, text) in enumerate(zip(spheres, texts)):
            assert sphere.type == Marker.SPHERE and text.type == Marker.TEXT_VIEW_FACING
            assert sphere.action == text.action == Marker.ADD
            position = sphere.pose.position
            assert [position.x, position.y, position.z] == ends[k].tolist()
            assert text.pose.position.z > position.z
            assert abs(sphere.color.a - proba[k]) < 1e-6  # ColorRGBA is float32
            assert text.text == f"{TABLE[k]} {proba[k]:.2f}"
            chosen = TABLE[k] == label
            assert sphere.scale.x == sphere.scale.y == sphere.scale.z \
                == (LABEL_SPHERE_M if chosen else SPHERE_M)
            assert text.scale.z == (LABEL_TEXT_M if chosen else TEXT_M)
        rgb = {(m.color.r, m.color.g, m.color.b) for m in spheres}
        assert len(rgb) == 4  # a colour per class
        assert [(m.color.r, m.color.g, m.color.b) for m in texts] == \
            [(m.color.r, m.color.g, m.color.b) for m in spheres]
        assert line.type == Marker.LINE_STRIP and line.scale.x > 0
        assert [[p.x, p.y, p.z] for p in line.points] == path.tolist()
        for m in array.markers:
            assert m.header.frame_id == "world"
            assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1_700_000_000, 123)


def test_other_classes_or_end_points_rebuild_the_markers() -> None:
    out = Markers(Header())
    ends = np.arange(12.0).reshape(4, 3)
    path = np.zeros((3, 3))
    array = out.fill(TABLE, ends, Prediction(np.full(4, 0.25), None, path[-1], path))
    assert len(array.markers) == 9
    five = tuple(f"traj{i}" for i in range(1, 6))
    array = out.fill(five, np.ones((5, 3)), Prediction(np.full(5, 0.2), "traj2", path[-1], path))
    spheres, texts, _ = split(array.markers)
    assert [t.text for t in texts] == [f"{c} 0.20" for c in five]
    moved = ends + 1.0  # the same classes, another model
    array = out.fill(TABLE, moved, Prediction(np.full(4, 0.25), None, path[-1], path))
    spheres, _, _ = split(array.markers)
    assert [[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in spheres] \
        == moved.tolist()


def test_delete_all_is_one_marker() -> None:
    (marker,) = delete_all(Header(frame_id="world")).markers
    assert marker.action == Marker.DELETEALL and marker.header.frame_id == "world"


# ----- the forecast's ellipsoids -----
def rotation(q) -> np.ndarray:
    """The rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def axis_angle(axis, angle: float) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` about the unit vector ``axis``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * cross + (1 - np.cos(angle)) * cross @ cross


def test_quaternion_of_every_kind_of_rotation() -> None:
    """Shepperd's four branches (small angles, and half turns about x, y and z): the quaternion
    gives back the matrix, has unit length and w >= 0."""
    rng = np.random.default_rng(0)
    cases = [np.eye(3), axis_angle([1, 0, 0], np.pi), axis_angle([0, 1, 0], np.pi),
             axis_angle([0, 0, 1], np.pi), axis_angle([1, 1, 0], 0.999 * np.pi)]
    cases += [axis_angle(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(50)]
    for r in cases:
        q = quaternion(r)
        assert abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[3] >= 0.0
        assert np.allclose(rotation(q), r, atol=1e-9)


def test_the_ellipsoid_of_a_known_covariance() -> None:
    """Σ = R diag(a, b, c) Rᵀ: diameters 2 sqrt(χ² λ) (ascending), the marker's axes turned
    onto R's columns (up to sign) by a proper rotation, the marker's surface on the 95%
    boundary."""
    r0 = axis_angle([0.3, -0.5, 0.8], 0.7)
    variances = np.array([1e-6, 4e-4, 2.5e-3])
    cov = r0 @ np.diag(variances) @ r0.T
    diameters, q = ellipsoid(cov)
    assert np.allclose(diameters, 2 * np.sqrt(CHI2_95_3D * variances))
    axes = rotation(q)
    assert abs(np.linalg.det(axes) - 1.0) < 1e-9
    assert np.allclose(np.abs(axes.T @ r0), np.eye(3), atol=1e-9)  # the same axes
    assert np.allclose(axes @ np.diag((diameters / 2) ** 2 / CHI2_95_3D) @ axes.T, cov)
    mean = np.array([0.1, 0.4, 0.0])
    for k in range(3):  # just inside and just outside along each axis
        tip = axes[:, k] * diameters[k] / 2
        assert inside_ellipsoid((mean + 0.999 * tip)[None], mean[None], cov[None])[0]
        assert not inside_ellipsoid((mean + 1.001 * tip)[None], mean[None], cov[None])[0]


def test_the_ellipsoid_of_an_axis_aligned_covariance_is_a_proper_rotation() -> None:
    """diag(4, 1, 9) cm²: eigh sorts y, x, z, a reflection, which the third axis' sign fixes;
    x and y swap their diameters."""
    diameters, q = ellipsoid(np.diag([4e-4, 1e-4, 9e-4]))
    assert np.allclose(diameters, 2 * np.sqrt(CHI2_95_3D * np.array([1e-4, 4e-4, 9e-4])))
    axes = rotation(q)
    assert np.allclose(np.abs(axes), [[0, 1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert abs(np.linalg.det(axes) - 1.0) < 1e-12
    iso, q = ellipsoid(np.eye(3) * 1e-4)  # a sphere: any orientation, a unit quaternion
    assert np.allclose(iso, 2 * np.sqrt(CHI2_95_3D * 1e-4)) and np.isclose(np.linalg.norm(q), 1)
    assert np.all(ellipsoid(np.zeros((3, 3)))[0] == 0.0)  # degenerate: a point, no NaN
    for bad in (np.full((3, 3), np.nan), np.eye(2)):
        with pytest.raises(ValueError, match="finite 3x3 covariance"):
            ellipsoid(bad)


def forecast_of(arrival: float, goal_cov: np.ndarray | None = None) -> Forecast:
    """A straight 1 m/s forecast along x that stops at ``arrival``, covariances growing."""
    times = np.arange(0.0, arrival + 0.05, 0.05)
    means = np.outer(np.minimum(times, arrival), [1.0, 0.0, 0.0])
    covs = np.array([np.eye(3) * 1e-4 * (1 + t) for t in times])
    goal = np.array([arrival, 0.0, 0.0])
    return Forecast(times, means, covs, goal, np.diag([4e-4, 1e-4, 9e-4]) if goal_cov is None
                    else goal_cov, arrival)


def test_forecast_markers_goal_path_ellipsoids_and_the_arrival() -> None:
    header = Header(frame_id="world")
    out = ForecastMarkers(header)
    markers = out.fill(forecast_of(0.8), 2)
    by = {ns: [m for m in markers if m.ns == ns]
          for ns in (FORECAST_GOAL_NS, FORECAST_PATH_NS, FORECAST_TEXT_NS)}
    assert sum(map(len, by.values())) == len(markers)
    (goal,), (text,), path = by[FORECAST_GOAL_NS], by[FORECAST_TEXT_NS], by[FORECAST_PATH_NS]
    assert goal.type == Marker.SPHERE and goal.action == Marker.ADD
    assert [goal.pose.position.x, goal.pose.position.y, goal.pose.position.z] == [0.8, 0, 0]
    assert np.allclose([goal.scale.x, goal.scale.y, goal.scale.z],
                       2 * np.sqrt(CHI2_95_3D * np.array([1e-4, 4e-4, 9e-4])))
    assert np.isclose(goal.color.a, GOAL_ALPHA) and \
        np.allclose([goal.color.r, goal.color.g, goal.color.b], PALETTE[2], atol=1e-6)
    assert text.text == "0.80 s" and text.pose.position.z > goal.scale.z / 2
    # every 0.25 s before the arrival: 0.25, 0.5, 0.75
    assert [m.id for m in path] == [0, 1, 2] and all(m.action == Marker.ADD for m in path)
    assert np.allclose([m.pose.position.x for m in path], [0.25, 0.5, 0.75])
    assert np.allclose([m.scale.x for m in path],
                       [2 * np.sqrt(CHI2_95_3D * 1e-4 * (1 + t)) for t in (0.25, 0.5, 0.75)])
    assert all(m.header is header for m in markers)
    for _ in range(2):  # one ellipsoid left: ids 1 and 2 deleted (every time: the array that
        shorter = out.fill(forecast_of(0.3), 2)  # deleted them may not have gone out)
        path = [(m.id, m.action) for m in shorter if m.ns == FORECAST_PATH_NS]
        assert path == [(0, Marker.ADD), (1, Marker.DELETE), (2, Marker.DELETE)]
    assert out.fill(forecast_of(0.8), 2) is not markers  # made afresh
    assert FORECAST_STEP_S == 0.25  # (the spacing the counts above assume)
