"""``~/markers`` message by message (markers.py); test_node.py has them over DDS."""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Header
from visualization_msgs.msg import Marker

from promp_predictor.core import Prediction
from promp_predictor.ros.markers import (
    CLASS_NS,
    LABEL_SPHERE_M,
    LABEL_TEXT_M,
    PATH_NS,
    SPHERE_M,
    TEXT_M,
    TEXT_NS,
    Markers,
    delete_all,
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
