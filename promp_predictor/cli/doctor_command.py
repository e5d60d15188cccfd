"""``promp-predictor doctor``: the node's self-check from outside, against the running graph
(``ros.doctor``): one line per check, exit code 1 when one is a problem."""

from __future__ import annotations

import argparse

from promp_predictor.cli.arg_types import number_in
from promp_predictor.constants import NODE_NAME
from promp_predictor.online.self_check import finding_line, problems, summary


def add_doctor(sub) -> None:
    s = sub.add_parser("doctor", help="check a running node from outside: publishers, type, "
                                      "QoS, frame and rate of its pose topic")
    s.add_argument("--node", default=f"/{NODE_NAME}", metavar="NAME",
                   help="the node's fully qualified name (default /promp_predictor; e.g. "
                        "/left/promp_predictor)")
    s.add_argument("--duration", type=number_in(0.0, 3600.0, above_low=True), default=3.0,
                   metavar="S", help="seconds to watch the pose topic (default 3)")
    s.set_defaults(func=cmd_doctor)


def cmd_doctor(args: argparse.Namespace) -> None:
    """Print the findings; a RuntimeError (one line, exit code 1) for problems, or when ROS 2
    is not importable."""
    try:
        from promp_predictor.ros.doctor import doctor
    except ImportError as exc:
        raise RuntimeError(f"ROS 2 is not importable ({exc}): source /opt/ros/jazzy/setup.bash "
                           "(or install rclpy) first") from None
    findings = doctor(args.node, args.duration)
    for finding in findings:
        print(finding_line(finding))
    if problems(findings):
        raise RuntimeError(summary(findings))
    print(summary(findings))
