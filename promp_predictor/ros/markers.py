"""``~/markers`` (``visualization_msgs/MarkerArray``): a prediction as RViz and Foxglove draw it.

Per class, in class order (marker id = the class's index): a SPHERE (namespace ``classes``) at
the class's mean end point, in the class's colour with alpha = its probability, and a
TEXT_VIEW_FACING (``probabilities``) above it with its name and probability; and one LINE_STRIP
(``predicted_path``, id 0) of the predicted path. The markers of the published label (not
``None``) are larger. Every marker carries the header of the other outputs of the prediction
(the stamp of the newest pose used, its frame). A new class list (start-up, a model swap) is
preceded by one DELETEALL, so that no marker of the old classes stays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Header as HeaderMsg
from visualization_msgs.msg import Marker, MarkerArray

from promp_predictor.core.methods import Prediction

CLASS_NS, TEXT_NS, PATH_NS = "classes", "probabilities", "predicted_path"
SPHERE_M, LABEL_SPHERE_M = 0.05, 0.09  # diameter; the published label's stands out
TEXT_M, LABEL_TEXT_M = 0.03, 0.05  # height of a capital letter
TEXT_LIFT_M = 0.06  # the text this far above its sphere
PATH_WIDTH_M = 0.01
# matplotlib's tab10, the colours of the project's pictures, class by class (then again).
PALETTE = ((0.122, 0.467, 0.706), (1.0, 0.498, 0.055), (0.173, 0.627, 0.173),
           (0.839, 0.153, 0.157), (0.580, 0.404, 0.741), (0.549, 0.337, 0.294),
           (0.890, 0.467, 0.761), (0.498, 0.498, 0.498), (0.737, 0.741, 0.133),
           (0.090, 0.745, 0.812))
PATH_RGB = (0.1, 0.1, 0.1)


def class_colour(k: int, alpha: float = 1.0) -> ColorRGBA:
    r, g, b = PALETTE[k % len(PALETTE)]
    return ColorRGBA(r=r, g=g, b=b, a=float(alpha))


def delete_all(header: HeaderMsg) -> MarkerArray:
    """One DELETEALL: every marker of this topic goes."""
    return MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL)])


def _marker(header: HeaderMsg, ns: str, k: int, kind: int) -> Marker:
    marker = Marker(header=header, ns=ns, id=k, type=kind, action=Marker.ADD)
    marker.pose.orientation.w = 1.0
    return marker


class Markers:
    """The markers of the worker's predictions, built once per class list and refilled (as
    ``outputs.Outputs``: no message objects are made in the hot path). ``header`` is the header
    the other outputs share."""

    def __init__(self, header: HeaderMsg) -> None:
        self.header = header
        self.array = MarkerArray()
        self._classes: tuple[str, ...] = ()
        self._ends = np.zeros((0, 3))
        self._spheres: list[Marker] = []
        self._texts: list[Marker] = []
        self._path = _marker(header, PATH_NS, 0, Marker.LINE_STRIP)
        self._path.scale.x = PATH_WIDTH_M
        self._path.color = ColorRGBA(r=PATH_RGB[0], g=PATH_RGB[1], b=PATH_RGB[2], a=1.0)
        self._points: list[Point] = []

    def _build(self, classes: Sequence[str], ends: np.ndarray) -> None:
        self._classes, self._ends = tuple(classes), np.array(ends, dtype=float)
        self._spheres, self._texts = [], []
        for k, (x, y, z) in enumerate(self._ends.tolist()):
            sphere = _marker(self.header, CLASS_NS, k, Marker.SPHERE)
            sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = x, y, z
            text = _marker(self.header, TEXT_NS, k, Marker.TEXT_VIEW_FACING)
            text.pose.position.x, text.pose.position.y = x, y
            text.pose.position.z = z + TEXT_LIFT_M
            sphere.color, text.color = class_colour(k), class_colour(k)
            self._spheres.append(sphere)
            self._texts.append(text)
        self.array.markers = [*self._spheres, *self._texts, self._path]

    def fill(self, classes: Sequence[str], end_points: np.ndarray,
             prediction: Prediction) -> MarkerArray:
        """The markers of ``prediction`` over ``classes`` with their mean ``end_points``
        (C, 3); the header is filled by the caller."""
        if tuple(classes) != self._classes or not np.array_equal(end_points, self._ends):
            self._build(classes, end_points)
        label = prediction.label
        for k, (name, p) in enumerate(zip(self._classes, np.asarray(prediction.proba).tolist())):
            chosen = name == label
            size, height = (LABEL_SPHERE_M, LABEL_TEXT_M) if chosen else (SPHERE_M, TEXT_M)
            sphere, text = self._spheres[k], self._texts[k]
            sphere.scale.x = sphere.scale.y = sphere.scale.z = size
            sphere.color.a = min(max(p, 0.0), 1.0)
            text.scale.z = height
            text.text = f"{name} {p:.2f}"
        path = np.asarray(prediction.path, dtype=float).tolist()
        while len(self._points) < len(path):
            self._points.append(Point())
        for point, (x, y, z) in zip(self._points, path):
            point.x, point.y, point.z = x, y, z
        self._path.points = self._points[: len(path)]
        return self.array
