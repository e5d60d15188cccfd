"""The node's self-check over the graph (``online.self_check`` has the checks and their words):
what publishes on the pose topic, with which type and QoS, and what the poses showed; reported in
``/diagnostics`` (``check_<name>``: ``ok: ...`` or ``problem: ...``) and logged when a check turns
into a problem or back. ``promp-predictor doctor`` runs the same checks from outside."""

from __future__ import annotations

import time
from collections.abc import Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSPolicyKind, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription

from promp_predictor.online.self_check import (
    Endpoint,
    Finding,
    frame_finding,
    qos_fix,
    rate_finding,
    topic_findings,
)
from promp_predictor.ros.fault_log import Throttle

LOG_EVERY_S = 30.0
UNKNOWN_NODE = "a publisher (its node not known yet)"  # the graph knows its endpoint only
REFUSED_S = 5.0  # poses refused for their frame this recently are a finding


def endpoint(node: str, topic_type: str, qos: QoSProfile) -> Endpoint:
    """The graph's view of one publisher or subscription."""
    return Endpoint(node, topic_type, qos.reliability == ReliabilityPolicy.RELIABLE,
                    qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)


def publishers_on(node: Node, topic: str) -> list[Endpoint]:
    """Every publisher on ``topic`` the graph shows ``node``, of any type."""
    return [endpoint(node_of(info.node_namespace, info.node_name), info.topic_type,
                     info.qos_profile) for info in node.get_publishers_info_by_topic(topic)]


def node_of(namespace: str, name: str) -> str:
    """A node's fully qualified name, or "a publisher" while DDS does not yet know it (rclpy's
    ``_NODE_NAME_UNKNOWN_``)."""
    if name.startswith("_NODE_NAME_UNKNOWN_"):
        return UNKNOWN_NODE
    return f"{namespace.rstrip('/')}/{name}"


def check_values(findings: Sequence[Finding]) -> dict[str, str]:
    """The findings as ``/diagnostics`` values."""
    return {f"check_{f.check}": f"{'ok' if f.ok else 'problem'}: {f.message}" for f in findings}


class SelfCheck:
    """The checks of ``node``'s pose subscription ``sub``, since it was made."""

    def __init__(self, node: Node, sub: Subscription, pose_type: str) -> None:
        self._node, self._sub = node, sub
        self.subscription = endpoint(node.get_fully_qualified_name(), pose_type, sub.qos_profile)
        self._since = time.monotonic()
        self._problems: set[str] = set()  # the checks logged as problems, until they clear
        self._throttle = Throttle(LOG_EVERY_S)
        self._qos_logged = False
        self.refused_frame = ""  # the frame of the newest pose refused for its frame
        self._refused: list[tuple[float, int]] = []  # (when, total refused for their frame)

    def findings(self, values: dict, rates: tuple[float, float] | None) -> list[Finding]:
        """Every check now; ``values``: the node's diagnostics values (parameters and counts);
        ``rates``: the model's (``outputs.model_rates``)."""
        topic = self._sub.topic_name
        found = topic_findings(topic, self.subscription, publishers_on(self._node, topic),
                               time.monotonic() - self._since)
        refused = self._recently_refused(int(values.get("frame_id", 0)))
        found.append(frame_finding(values["expected_frame"] or values["followed_frame"],
                                   self.refused_frame if refused else values["followed_frame"],
                                   refused))
        found.append(rate_finding(values["pose_rate_hz"] or None, rates))
        return found

    def _recently_refused(self, total: int) -> int:
        """The poses refused for their frame in the last ``REFUSED_S`` (0 once they stop)."""
        now = time.monotonic()
        self._refused = self._refused or [(now, total)]  # the count as the check starts
        if total != self._refused[-1][1]:
            self._refused.append((now, total))
        while len(self._refused) > 1 and now - self._refused[1][0] > REFUSED_S:
            self._refused.pop(0)
        return total - self._refused[0][1] if now - self._refused[-1][0] <= REFUSED_S else 0

    def changes(self, findings: Sequence[Finding], now_s: float) -> list[tuple[bool, str]]:
        """The lines to log (is it a problem, the line): a check that became a problem, or was
        one and is not any more; a check that comes and goes at most once per ``LOG_EVERY_S``
        (the rate, while a stream starts)."""
        lines = []
        for f in findings:
            changed = (f.check in self._problems) == f.ok
            if not changed or not self._throttle.due(f.check, now_s):
                continue
            if f.ok:
                self._problems.discard(f.check)
                lines.append((False, f"self-check: {f.check} fine now: {f.message}"))
            else:
                self._problems.add(f.check)
                lines.append((True, f"self-check: {f.message}"))
        return lines

    def incompatible(self, policy) -> str | None:
        """The line to log, the first time, for a publisher whose QoS the subscription cannot
        take (``policy``: the policy rclpy names), with the fix; None after that."""
        if self._qos_logged:
            return None
        self._qos_logged = True
        topic = self._sub.topic_name
        fixes = [fix for p in publishers_on(self._node, topic)
                 if p.topic_type == self.subscription.topic_type
                 and (fix := qos_fix(topic, self.subscription, p))]
        name = policy_name(policy)
        return ("incompatible QoS on " + topic + ": " + ("; ".join(fixes) or (
            f"a publisher's {name} does not match the subscription's; set "
            f"qos_overrides.{topic}.subscription.{name} to the publisher's")))


def policy_name(policy) -> str:
    """The QoS policy an incompatible-QoS event names (rclpy hands its C enum), as the override
    parameters spell it: ``reliability``, ``durability``, ..."""
    try:
        return QoSPolicyKind(int(policy)).name.lower()
    except (TypeError, ValueError):
        return str(policy).lower()
