"""The node's self-check, in words a user can act on: is anything publishing on the pose topic,
with the right type and a QoS the subscription accepts, in the frame asked for, at the model's
rate. Pure: the node (``ros.self_check``) and ``promp-predictor doctor`` (from outside, against a
running graph) hand it what they see of the graph and of the poses, and report its findings."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

from promp_predictor.constants import NS
from promp_predictor.core.model import median_rate

POSE_TYPE = "geometry_msgs/msg/PoseStamped"
GRACE_S = 3.0  # seconds after start before a silent pose topic is a finding
RATE_BAND = (0.5, 2.0)  # pose rate / the model's recordings' rate that counts as the same sensor
CHECKS = ("publishers", "type", "qos", "frame", "rate")


@dataclass(frozen=True)
class Endpoint:
    """A publisher or subscription on a topic as the graph shows it."""

    node: str  # fully qualified: /namespace/name
    topic_type: str
    reliable: bool
    transient_local: bool


@dataclass(frozen=True)
class Finding:
    """One check's outcome; ``ok`` False is a problem, and ``message`` says what to do."""

    check: str  # one of CHECKS
    ok: bool
    message: str


def qos_fix(topic: str, subscription: Endpoint, publisher: Endpoint) -> str | None:
    """Why ``publisher`` cannot reach ``subscription`` (reliability, durability) and the fix, or
    None when they match."""
    override = f"qos_overrides.{topic}.subscription"
    if subscription.reliable and not publisher.reliable:
        return (f"{publisher.node} publishes {topic} best effort but the subscription asks "
                f"reliable: nothing arrives; set {override}.reliability:=best_effort (or make "
                "the publisher reliable)")
    if subscription.transient_local and not publisher.transient_local:
        return (f"{publisher.node} publishes {topic} volatile but the subscription asks "
                f"transient local: nothing arrives; set {override}.durability:=volatile")
    return None


def topic_findings(topic: str, subscription: Endpoint, publishers: Sequence[Endpoint],
                   waited_s: float, grace_s: float = GRACE_S) -> list[Finding]:
    """The publishers, type and QoS checks of the pose ``topic`` the node subscribes to with
    ``subscription``, ``waited_s`` after it started listening (no finding about a silent topic
    before ``grace_s``)."""
    others = [p for p in publishers if p.topic_type != subscription.topic_type]
    same = [p for p in publishers if p.topic_type == subscription.topic_type]
    findings = []
    if not same and waited_s >= grace_s:
        findings.append(Finding("publishers", False, (
            f"no {subscription.topic_type} publisher on {topic} after {waited_s:.0f} s: start "
            f"the mocap driver, or remap the pose topic to the one it publishes "
            f"(--ros-args -r '~/pose:=/vrpn_mocap/<rigid body>/pose')")))
    elif same:
        names = ", ".join(sorted({p.node for p in same}))
        findings.append(Finding("publishers", True, f"{len(same)} publisher(s) on {topic}: "
                                                    f"{names}"))
    else:
        findings.append(Finding("publishers", True, f"waiting for a publisher on {topic}"))
    if others:
        found = ", ".join(sorted({f"{p.topic_type} ({p.node})" for p in others}))
        findings.append(Finding("type", False, (
            f"{topic} is published as {found}; this node takes {subscription.topic_type}: "
            "remap the pose topic to a PoseStamped one, or convert (a topic of another type "
            "never reaches the node)")))
    else:
        findings.append(Finding("type", True, f"{topic}: {subscription.topic_type}"))
    fixes = [fix for p in same if (fix := qos_fix(topic, subscription, p))]
    findings.append(Finding("qos", not fixes, "; ".join(fixes) or "QoS compatible"))
    return findings


def frame_finding(expected: str, seen: str, rejected: int) -> Finding:
    """The frame check: ``expected`` (the ``frame_id`` parameter, "" for any), ``seen`` (the frame
    the poses were taken in, or of the newest pose refused), ``rejected`` poses refused for
    their frame."""
    if rejected:
        return Finding("frame", False, (
            f"{rejected} pose(s) refused: their frame {seen!r} is not {expected!r} (the "
            "frame_id parameter); set frame_id to the mocap's frame, or \"\" to follow the "
            "first one seen"))
    return Finding("frame", True, f"frame {seen!r}" if seen else "no frame seen yet")


def rate_finding(pose_rate_hz: float | None, rates: tuple[float, float] | None) -> Finding:
    """The rate check: poses at ``pose_rate_hz`` (by their stamps; None: not known yet) against
    the model's (``rates``: its recordings' rate, its own grid rate; None: the model does not
    say)."""
    if pose_rate_hz is None or rates is None:
        return Finding("rate", True, "rate not known yet" if rates else
                       "the model does not say its recordings' rate")
    recorded_hz, grid_hz = rates
    ratio = min(pose_rate_hz, grid_hz) / recorded_hz  # the grid takes at most grid_hz
    if RATE_BAND[0] <= ratio <= RATE_BAND[1]:
        return Finding("rate", True, f"poses at {pose_rate_hz:.0f} Hz; the model's recordings "
                                     f"at {recorded_hz:.0f} Hz")
    slower = "slower" if pose_rate_hz < recorded_hz else "faster"
    return Finding("rate", False, (
        f"poses at {pose_rate_hz:.0f} Hz, {slower} than the {recorded_hz:.0f} Hz of the "
        "recordings the model was learned from; its probabilities are calibrated for that "
        "rate: train it on this sensor's recordings"))


def problems(findings: Sequence[Finding]) -> list[Finding]:
    """The findings that are problems, in check order (the doctor's ``NODE_CHECK`` first)."""
    return sorted((f for f in findings if not f.ok),
                  key=lambda f: CHECKS.index(f.check) if f.check in CHECKS else -1)


# ----- the doctor's (``promp-predictor doctor``, from outside the node) -----
NODE_CHECK = "node"  # the doctor's finding about the node itself: found, and listening
NODE_SAYS = "the node says: "  # the start of the message of a check the node reported itself
MIN_RATE_STEPS = 5  # stamp intervals the doctor wants before it names the poses' rate


def node_findings(values: Mapping[str, str]) -> list[Finding]:
    """The node's own findings from its ``/diagnostics`` ``values`` (``check_<name>``: ``ok:
    ...`` or ``problem: ...``), in check order, their messages marked ``NODE_SAYS``; the
    checks it does not report are left out."""
    found = []
    for check in CHECKS:
        verdict, _, message = values.get(f"check_{check}", "").partition(": ")
        if verdict in ("ok", "problem"):
            found.append(Finding(check, verdict == "ok", NODE_SAYS + message))
    return found


def diagnostic_rates(values: Mapping[str, str]) -> tuple[float, float] | None:
    """The model's rates (its recordings', its own grid's: as ``rate_finding`` takes them)
    from the node's ``/diagnostics`` ``values``: ``model_frame_rate_hz`` (0: the model does
    not say; None then) and ``model_rate_hz`` (where not reported, the recordings' rate)."""
    try:
        recorded = float(values.get("model_frame_rate_hz", 0.0))
        grid = float(values.get("model_rate_hz", recorded))
    except ValueError:
        return None
    return (recorded, max(grid, recorded)) if recorded > 0.0 else None


def stamp_rate_hz(stamps_ns: Sequence[int]) -> float | None:
    """The poses' rate by their header stamps ``stamps_ns`` (in arrival order): one over the
    median positive interval, as the node's segmenter measures it; None with fewer than
    ``MIN_RATE_STEPS`` such intervals."""
    steps = [(b - a) / NS for a, b in pairwise(stamps_ns) if b > a]
    return median_rate(steps) if len(steps) >= MIN_RATE_STEPS else None


def frames_seen(frames: Sequence[str], expected: str) -> tuple[str, int]:
    """What ``frame_finding`` takes of the frames of the poses seen: the frame (the newest not
    ``expected`` if any, else the newest) and how many the node refuses for their frame (none
    when ``expected`` is "": it follows the first one)."""
    refused = [f for f in frames if expected and f != expected]
    return (refused or list(frames) or [""])[-1], len(refused)


def lookalikes(nodes: Sequence[str], wanted: str) -> list[str]:
    """The nodes (fully qualified) that may be the one ``wanted`` under another name or
    namespace: those whose name has ``promp`` in it, or is ``wanted``'s."""
    base = wanted.rsplit("/", 1)[-1]
    return sorted(n for n in set(nodes)
                  if "promp" in n.rsplit("/", 1)[-1] or n.rsplit("/", 1)[-1] == base)


def finding_line(finding: Finding) -> str:
    """``OK       rate: poses at 100 Hz; ...`` or ``PROBLEM  type: ...``."""
    return f"{'OK' if finding.ok else 'PROBLEM':<8} {finding.check}: {finding.message}"


def summary(findings: Sequence[Finding]) -> str:
    """``no problem found``, or ``2 problem(s): type, rate`` (each check once, in order)."""
    found = list(dict.fromkeys(f.check for f in problems(findings)))
    return f"{len(found)} problem(s): {', '.join(found)}" if found else "no problem found"


def format_findings(findings: Sequence[Finding]) -> str:
    """One line per finding (``finding_line``), then the ``summary``."""
    return "\n".join([*map(finding_line, findings), summary(findings)])
