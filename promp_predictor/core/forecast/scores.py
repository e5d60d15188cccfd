"""How good a forecast is: its errors against the movement's true rest, and how often its 95%
regions hold the truth.

``score_one`` scores one prediction from its ``Forecast``, the true ``future`` (k, 3) (the
samples after the newest observed one, at ``rate_hz``; the true end point is its last, the true
arrival ``k / rate_hz``) and the movement's duration. The true position ``h`` seconds ahead is
``future[round(h * rate_hz) - 1]``, the end point for a horizon past the movement's end. Its row
(raw values, metres and seconds; a horizon's values keyed by ``horizon_key(h)``, e.g. "0.25"):

* ``goal_error_m``: distance of the forecast's goal from the end point (NaN for a NaN goal);
* ``path_error_m``: {horizon: distance of the forecast's position from the true one};
* ``arrival_error_s``: forecast arrival minus the true one (NaN for a NaN arrival);
* ``true_arrival_s``, ``duration_s``: the true arrival and the movement's duration;
* with uncertainty (else None): ``goal_inside`` (the end point in the goal's 95% ellipsoid),
  ``path_inside`` {horizon: the true position in that time's ellipsoid}, ``goal_radius_m`` and
  ``path_radius_m`` {horizon: ...} (the regions' sizes, ``ellipsoid_radius``); with an arrival
  interval (else None): ``arrival_inside`` (the true arrival in it, ends included) and
  ``arrival_width_s``.

``summarise`` pools rows into plain floats (None where a figure has no data; NaN values and
None are no data) under these keys:

* ``count``: the rows (predictions);
* ``goal_error_median_cm``, ``goal_error_p90_cm``: the goal error's median and 90th percentile;
* ``path_error_median_cm``, ``path_error_p90_cm``: {horizon: the same for the path error};
* ``arrival_error_median_s``: the median absolute arrival error; ``arrival_error_median_share``:
  the median of ``|arrival error| / duration``;
* ``goal_coverage``, ``path_coverage`` {horizon}, ``arrival_coverage``: the shares of rows whose
  truth lies in their 95% region;
* ``goal_radius_cm``, ``path_radius_cm`` {horizon}: the regions' mean size (radius), and
  ``arrival_width_s`` the arrival intervals' mean width.

Percentiles are numpy's default (linear between order statistics). ``summarise_by_fraction``
does this per observed fraction.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from promp_predictor.core.forecast.forecast import Forecast, ellipsoid_radius, inside_ellipsoid

DEFAULT_HORIZONS_S = (0.25, 0.5, 1.0)
CM = 100.0


def horizon_key(h: float) -> str:
    """The key of horizon ``h`` (s) in rows and summaries: ``f"{h:g}"``, e.g. "0.25", "1"."""
    return f"{float(h):g}"


def true_positions(future: np.ndarray, rate_hz: float, horizons: Sequence[float]) -> np.ndarray:
    """The true positions (h, 3) ``horizons`` s after the newest observed sample: the future's
    sample ``round(h * rate_hz) - 1``, its last (the end point) past the movement's end."""
    idx = np.rint(np.asarray(horizons, float) * rate_hz).astype(int) - 1
    if np.any(idx < 0):
        raise ValueError(f"horizons must be at least half a sample ahead, got {list(horizons)}")
    return future[np.minimum(idx, len(future) - 1)]


def score_one(forecast: Forecast, future: np.ndarray, rate_hz: float, duration_s: float,
              horizons: Sequence[float] = DEFAULT_HORIZONS_S) -> dict:
    """The raw scores of one prediction (the module docstring's row)."""
    future = np.asarray(future, dtype=float)
    if future.ndim != 2 or future.shape[1] != 3 or len(future) < 1:
        raise ValueError(f"the true future is (k >= 1, 3) positions, got shape {future.shape}")
    keys = [horizon_key(h) for h in horizons]
    end, true_arrival = future[-1], len(future) / rate_hz
    truth = true_positions(future, rate_hz, horizons)
    means, covs = forecast.at(np.asarray(horizons, float))
    path_error = np.linalg.norm(means - truth, axis=1)
    row = {
        "goal_error_m": float(np.linalg.norm(forecast.goal - end)),
        "path_error_m": dict(zip(keys, map(float, path_error))),
        "arrival_error_s": float(forecast.arrival) - true_arrival,
        "true_arrival_s": true_arrival,
        "duration_s": float(duration_s),
        "goal_inside": None, "path_inside": None, "goal_radius_m": None, "path_radius_m": None,
        "arrival_inside": None, "arrival_width_s": None,
    }
    if forecast.has_uncertainty and covs is not None:
        row["goal_inside"] = bool(inside_ellipsoid(end[None], forecast.goal[None],
                                                   forecast.goal_cov[None])[0])
        row["goal_radius_m"] = float(ellipsoid_radius(forecast.goal_cov[None])[0])
        row["path_inside"] = dict(zip(keys, map(bool, inside_ellipsoid(truth, means, covs))))
        row["path_radius_m"] = dict(zip(keys, map(float, ellipsoid_radius(covs))))
    if forecast.arrival_interval is not None:
        lo, hi = map(float, forecast.arrival_interval)
        row["arrival_inside"] = lo <= true_arrival <= hi
        row["arrival_width_s"] = hi - lo
    return row


def _values(rows: Sequence[dict], key: str, horizon: str | None = None) -> np.ndarray:
    """The rows' finite values of ``key`` (of its ``horizon`` entry), as floats."""
    out = []
    for row in rows:
        value = row.get(key)
        if horizon is not None:
            value = None if value is None else value.get(horizon)
        if value is not None and np.isfinite(float(value)):
            out.append(float(value))
    return np.array(out)


def _stat(values: np.ndarray, kind: str, scale: float = 1.0) -> float | None:
    """The ``kind`` ("median", "p90", "mean") of ``values`` times ``scale``; None for none."""
    if len(values) == 0:
        return None
    stat = {"median": np.median, "mean": np.mean,
            "p90": lambda v: np.percentile(v, 90.0)}[kind](values)
    return float(stat) * scale


def _horizons(rows: Sequence[dict]) -> list[str]:
    """The horizon keys of the rows' path errors, in increasing time."""
    keys = {k for row in rows for k in row.get("path_error_m", {})}
    return sorted(keys, key=float)


def summarise(rows: Iterable[dict]) -> dict:
    """The pooled scores of ``rows`` (``score_one``'s) under the module docstring's keys."""
    rows = list(rows)
    hs = _horizons(rows)
    goal = _values(rows, "goal_error_m")
    err = _values(rows, "arrival_error_s")
    share = np.array([abs(float(r["arrival_error_s"])) / float(r["duration_s"]) for r in rows
                      if np.isfinite(float(r["arrival_error_s"])) and r["duration_s"] > 0])
    path = {h: _values(rows, "path_error_m", h) for h in hs}
    return {
        "count": len(rows),
        "goal_error_median_cm": _stat(goal, "median", CM),
        "goal_error_p90_cm": _stat(goal, "p90", CM),
        "path_error_median_cm": {h: _stat(path[h], "median", CM) for h in hs},
        "path_error_p90_cm": {h: _stat(path[h], "p90", CM) for h in hs},
        "arrival_error_median_s": _stat(np.abs(err), "median"),
        "arrival_error_median_share": _stat(share, "median"),
        "goal_coverage": _stat(_values(rows, "goal_inside"), "mean"),
        "path_coverage": {h: _stat(_values(rows, "path_inside", h), "mean") for h in hs},
        "arrival_coverage": _stat(_values(rows, "arrival_inside"), "mean"),
        "goal_radius_cm": _stat(_values(rows, "goal_radius_m"), "mean", CM),
        "path_radius_cm": {h: _stat(_values(rows, "path_radius_m", h), "mean", CM) for h in hs},
        "arrival_width_s": _stat(_values(rows, "arrival_width_s"), "mean"),
    }


def summarise_by_fraction(rows_with_fraction: Iterable[tuple[float, dict]]) -> dict[str, dict]:
    """``summarise`` of the rows of each observed fraction, from ``(fraction, row)`` pairs:
    ``{str(float(fraction)): summary}`` in increasing fraction."""
    groups: dict[float, list[dict]] = {}
    for fraction, row in rows_with_fraction:
        groups.setdefault(float(fraction), []).append(row)
    return {str(f): summarise(groups[f]) for f in sorted(groups)}
