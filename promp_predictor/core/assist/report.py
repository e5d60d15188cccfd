"""The robot's scores as text: one row per policy (``scores.summarise`` and ``compared``)."""

from __future__ import annotations

from promp_predictor.core.tables import format_rows


def _change(s: dict, key: str) -> str:
    v = s.get(key)
    return "" if v is None else f" ({100.0 * v:+.0f}%)"


def format_assist(report: dict, title: str = "") -> str:
    """The policies side by side: reaches, task, idle, wait and safety time (s, the changes
    against the reactive robot), lead time (median over every reach, and over those with a
    correct commitment), wrong commitments per 100 reaches, and the rules each fold chose."""
    rows = [["policy", "reaches", "task s", "robot idle s", "person waits s", "in safety s",
             "lead s (committed)", "wrong /100", "false"]]
    for name, s in report["policies"].items():
        if not s.get("reaches"):
            rows.append([name, "0", *[""] * 7])
            continue
        rows.append([name, str(s["reaches"]), f"{s['task_s']:.1f}{_change(s, 'task_change')}",
                     f"{s['idle_s']:.1f}{_change(s, 'idle_change')}", f"{s['wait_s']:.1f}",
                     f"{s['safety_s']:.1f}",
                     f"{s['lead_median_s']:.2f} ({s['lead_median_committed_s']:.2f})",
                     f"{s['wrong_per_100']:.1f}", _false(report, name, s)])
    robot = report.get("robot", {})
    cap = report.get("max_wrong_per_100")
    head = (f"{title}\n" if title else "") + (
        f"robot: {robot.get('arm', '?')}, {robot.get('max_speed', '?')} m/s, "
        f"{robot.get('max_accel', '?')} m/s², {robot.get('reduced_speed', '?')} m/s within "
        f"{robot.get('safety_distance', '?')} m of the hand"
        + (f"; rules tuned for at most {cap:g} wrong commitments per 100 reaches"
           if cap is not None else "") + "\n")
    lines = [head + format_rows(rows)]
    for person, rules in (report.get("rules") or {}).items():
        if isinstance(rules, dict) and "rule" not in rules:
            chosen = ", ".join(f"{p}: {_params(r)}" for p, r in rules.items())
            lines.append(f"  fold {person}: {chosen}")
        elif isinstance(rules, dict):
            lines.append(f"  {person}: {_params(rules)}")
    return "\n".join(lines)


def _false(report: dict, name: str, s: dict) -> str:
    """The commitments made in returns and rests (not measured offline: "-")."""
    false = s.get("false_commitments", (report.get("false_commitments") or {}).get(name))
    return "-" if false is None else str(false)


def _params(rule: dict) -> str:
    values = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                       for k, v in rule.items() if k != "rule")
    return f"{rule.get('rule')}({values})"
