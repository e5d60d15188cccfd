"""``~/markers`` (``visualization_msgs/MarkerArray``): a prediction as RViz and Foxglove draw it.

Per class, in class order (marker id = the class's index): a SPHERE (namespace ``classes``) at
the class's mean end point, in the class's colour with alpha = its probability, and a
TEXT_VIEW_FACING (``probabilities``) above it with its name and probability; and one LINE_STRIP
(``predicted_path``, id 0) of the predicted path. The markers of the published label (not
``None``) are larger. Every marker carries the header of the other outputs of the prediction
(the stamp of the newest pose used, its frame). A new class list (start-up, a model swap) is
preceded by one DELETEALL, so that no marker of the old classes stays.

With each forecast (``ForecastMarkers``, its own MarkerArray after the prediction's): the 95%
ellipsoid of the forecast goal (a SPHERE scaled and turned along the eigenvectors of its
covariance, namespace ``forecast_goal``, id 0), the 95% ellipsoids of the predicted positions
every ``FORECAST_STEP_S`` ahead until the arrival (``forecast_path``, ids 0, 1, ...; the ids a
shorter forecast no longer uses are deleted), in the colour of the class the method recognised,
and the time to the arrival as a text above the goal (``forecast_arrival``, id 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Header as HeaderMsg
from visualization_msgs.msg import Marker, MarkerArray

from promp_predictor.core.forecast.forecast import CHI2_95_3D, Forecast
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
FORECAST_GOAL_NS, FORECAST_PATH_NS, FORECAST_TEXT_NS = (
    "forecast_goal", "forecast_path", "forecast_arrival")
FORECAST_STEP_S = 0.25  # a path ellipsoid every this far ahead (s)
GOAL_ALPHA, PATH_ALPHA = 0.35, 0.2  # see-through: the class spheres and the path show inside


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


def quaternion(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (3, 3) (Shepperd's
    method: the largest of the four terms first, stable for every rotation)."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q = np.array(q) / np.linalg.norm(q)
    return -q if q[3] < 0 else q


def ellipsoid(cov: np.ndarray, level: float = CHI2_95_3D) -> tuple[np.ndarray, np.ndarray]:
    """The region ``(x - m)ᵀ Σ⁻¹ (x - m) <= level`` of the covariance ``cov`` (3, 3) as a SPHERE
    marker draws it: its diameters (3,) along its axes, ``2 sqrt(level λ)`` of the eigenvalues
    λ (m), and the orientation (x, y, z, w) that turns the marker's x, y and z axes onto their
    eigenvectors (a proper rotation: the third axis flipped where they make a reflection)."""
    cov = np.asarray(cov, dtype=float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ValueError(f"an ellipsoid needs a finite 3x3 covariance, got {cov!r}")
    values, vectors = np.linalg.eigh((cov + cov.T) / 2.0)
    if np.linalg.det(vectors) < 0.0:
        vectors[:, 2] = -vectors[:, 2]
    return 2.0 * np.sqrt(level * np.clip(values, 0.0, None)), quaternion(vectors)


def _shape(marker: Marker, centre: np.ndarray, cov: np.ndarray) -> None:
    """Place ``marker`` (a SPHERE) at ``centre`` as the 95% ellipsoid of ``cov``."""
    (sx, sy, sz), (qx, qy, qz, qw) = ellipsoid(cov)
    marker.scale.x, marker.scale.y, marker.scale.z = float(sx), float(sy), float(sz)
    o = marker.pose.orientation
    o.x, o.y, o.z, o.w = float(qx), float(qy), float(qz), float(qw)
    p = marker.pose.position
    p.x, p.y, p.z = (float(v) for v in centre)


class ForecastMarkers:
    """The markers of a forecast (see the module), made afresh for each forecast (on the
    forecast thread: they are handed to the worker, which publishes them with its next
    prediction's); ``header``: the header they carry (the prediction outputs' shared one)."""

    def __init__(self, header: HeaderMsg) -> None:
        self.header = header
        self._most = 0  # the most path ellipsoids drawn yet: the ids to delete when fewer

    def fill(self, forecast: Forecast, k: int) -> list[Marker]:
        """The markers of ``forecast`` in the colour of class ``k``; the ellipsoids only where
        it has covariances (none: deleted)."""
        goal = _marker(self.header, FORECAST_GOAL_NS, 0, Marker.SPHERE)
        text = _marker(self.header, FORECAST_TEXT_NS, 0, Marker.TEXT_VIEW_FACING)
        lift = TEXT_LIFT_M
        if forecast.goal_cov is None:
            goal.action = Marker.DELETE
        else:
            _shape(goal, forecast.goal, forecast.goal_cov)
            goal.color = class_colour(k, GOAL_ALPHA)
            lift += float(np.sqrt(CHI2_95_3D * np.linalg.eigvalsh(forecast.goal_cov)[-1]))
        x, y, z = (float(v) for v in forecast.goal)
        text.pose.position.x, text.pose.position.y, text.pose.position.z = x, y, z + lift
        text.scale.z, text.color = TEXT_M, class_colour(k)
        text.text = f"{forecast.arrival:.2f} s"
        horizons = FORECAST_STEP_S * np.arange(1, int(forecast.arrival / FORECAST_STEP_S) + 2)
        means, covs = forecast.at(horizons[horizons < forecast.arrival])
        path = []
        for i, (mean, cov) in enumerate(zip(means, covs if covs is not None else [])):
            marker = _marker(self.header, FORECAST_PATH_NS, i, Marker.SPHERE)
            _shape(marker, mean, cov)
            marker.color = class_colour(k, PATH_ALPHA)
            path.append(marker)
        gone = [Marker(header=self.header, ns=FORECAST_PATH_NS, id=i, type=Marker.SPHERE,
                       action=Marker.DELETE) for i in range(len(path), self._most)]
        self._most = max(self._most, len(path))
        return [goal, text, *path, *gone]
