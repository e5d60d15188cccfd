"""One clear, throttled log line per kind of trouble the node's counters show (no rclpy here).

The node's diagnostics timer passes its counters once a second; ``FaultLog.update`` returns the
lines to log: when the input stops (a publisher died) and when it comes back, when snapshots were
left unclassified (input faster than the worker), when a movement was cut at ``max_points``, when
a long gap restarted the movement. Rejected poses are logged by the pose callback itself. Each
kind is logged at most once per ``throttle_s``, with the running total, so a fault that lasts
gives a line now and then, not a storm.
"""

from __future__ import annotations

from collections.abc import Mapping

THROTTLE_S = 10.0
OUTAGE_S = 1.0  # no pose for this long after poses were flowing: the input is gone

_MESSAGES = {
    "slot_overwrites": "{new} pose(s) left unclassified in the last {window:.0f} s ({total} so "
                       "far): poses arrive faster than the worker predicts; the newest win",
    "overlong_resets": "{new} movement(s) cut at max_points in the last {window:.0f} s ({total} "
                       "so far): the hand has not rested for max_points samples",
    "gap_resets": "{new} movement(s) restarted after a gap longer than max_gap in the last "
                  "{window:.0f} s ({total} so far)",
}


class FaultLog:
    """Turns counter increases into throttled log lines (see the module docstring)."""

    def __init__(self, topic: str, throttle_s: float = THROTTLE_S) -> None:
        self.topic = topic
        self.throttle_s = throttle_s
        self._logged: dict[str, int] = {}
        self._last_log: dict[str, float] = {}
        self._received = 0
        self._last_pose_s: float | None = None
        self._outage = False

    def update(self, now_s: float, counts: Mapping[str, int]) -> list[str]:
        """Lines to log for the counters ``counts`` (totals since start) at time ``now_s``."""
        lines = self._input(now_s, int(counts.get("received", 0)))
        for key, text in _MESSAGES.items():
            total = int(counts.get(key, 0))
            self._logged.setdefault(key, 0)  # totals since start
            if total == self._logged[key]:
                continue
            last = self._last_log.get(key)
            if last is not None and now_s - last < self.throttle_s:
                continue
            window = now_s - last if last is not None else 1.0
            lines.append(text.format(new=total - self._logged[key], total=total,
                                     window=max(window, 1.0)))
            self._logged[key] = total
            self._last_log[key] = now_s
        return lines

    def _input(self, now_s: float, received: int) -> list[str]:
        if received > self._received:
            self._received = received
            back = self._outage
            since = now_s - self._last_pose_s if self._last_pose_s is not None else 0.0
            self._last_pose_s, self._outage = now_s, False
            return [f"poses on {self.topic} again after {since:.0f} s"] if back else []
        if (self._last_pose_s is not None and not self._outage
                and now_s - self._last_pose_s >= OUTAGE_S):
            self._outage = True
            return [f"no pose on {self.topic} for {now_s - self._last_pose_s:.0f} s (publisher "
                    f"stopped or gone?); waiting"]
        return []


class Throttle:
    """At most one line per kind per ``period_s``, decided before the line is made: the pose
    callback's rejections cost a clock read, not a formatted line and a logger call (rclpy's
    own throttle looks up its caller first), when a fault repeats at the input rate."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}

    def due(self, kind: str, now_s: float) -> bool:
        """Whether a line of ``kind`` may go out at ``now_s`` (then it counts as gone out)."""
        last = self._last.get(kind)
        if last is not None and now_s - last < self.period_s:
            return False
        self._last[kind] = now_s
        return True
