"""``promp-predictor soak --minutes 2``: the node over DDS for two minutes at 100 Hz, the model
reloaded every 10 s and the threshold changed every 7 s (issue 10).

Every criterion of the soak is asserted except the latency one (p99 of the first and the last
tenth within 25%): timing is not asserted in tests on this shared machine; the command checks
it and the README reports it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from promp_predictor.cli import main

TIMING = {"p99_within_25pct"}


def test_soak_two_minutes(tmp_path: Path, domain_id: int,
                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "soak.json"
    code = main(["soak", "--minutes", "2", "--domain-id", str(domain_id), "--json", str(out)])
    printed = capsys.readouterr()
    r = json.loads(out.read_text())
    print(printed.out)
    failed = [k for k, ok in r["checks"].items() if not ok and k not in TIMING]
    assert not failed, (failed, printed.out, printed.err)
    assert code == (0 if r["checks"]["p99_within_25pct"] else 1)
    assert r["poses_sent"] == r["poses_received"] == 12000
    assert r["poses_classified"] == r["poses_expected"] > 0 and r["never_classified"] == 0
    assert r["reloads"] >= 10 and r["threshold_changes"] >= 15
    assert r["missed_around_swaps"] == 0
    assert r["rss_growth"] <= 0.02
    assert sum(r["diagnostics_errors"].values()) == 0
    assert sum(r["diagnostics_rejections"].values()) == 0
    assert r["latency_ms"]["first_tenth"]["count"] > 0
    assert r["latency_ms"]["last_tenth"]["count"] > 0
