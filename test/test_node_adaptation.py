"""The node adapting to the person over DDS (parameter ``adapt``, service ``~/adapt_reset``):
reaches adapt it, returns are refused, a reset goes back to the base model before a second
person."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from std_srvs.srv import Trigger
from test_node import NODE, Client, client, models, start_node  # noqa: F401 (fixtures)

from promp_predictor.core import synth

LABELS = ("BC", "Box", "LB", "LT")


def reach_and_back(seed: int, label: str, person: str) -> np.ndarray:
    """Rest, a reach to ``label`` by ``person``, hold, the way back, rest (100 Hz)."""
    rng = np.random.default_rng(seed)
    out = synth.table_movement(rng, label, person).xyz
    back = synth.table_movement(rng, label, person).xyz[::-1]
    back = back - back[0] + out[-1]  # the way back starts where the reach ended
    return np.concatenate([np.repeat(out[:1], 60, axis=0), out, np.repeat(out[-1:], 60, axis=0),
                           back, np.repeat(back[-1:], 60, axis=0)])


def counts_reach(c: Client, node, what: str, cond) -> dict[str, str]:
    c.spin_until(lambda: bool(c.diagnostics) and cond(c.diagnostics[-1]), 60.0,
                 what, node)
    return c.diagnostics[-1]


def test_the_node_adapts_to_a_person_and_a_reset_starts_the_next(
        client: Client, start_node, models: dict[str, Path],  # noqa: F811
        tmp_path: Path) -> None:
    node = start_node("-p", f"model_path:={models['table']}", "-p", "threshold:=0.0",
                      "-p", "adapt:=true")
    client.wait_ready(node)
    for i, label in enumerate(LABELS):  # at the sensor's pace (a loaded machine drops none)
        client.send(client.stamped(reach_and_back(10 + i, label, "dmitri")), period_s=0.01)
    counts = counts_reach(client, node, "4 movements adapted on, 4 returns refused",
                          lambda d: int(d["adapt_movements"]) == 4
                          and int(d["adapt_refused"]) >= 4)  # the last return is taken last
    assert int(counts["adapt_adapted"]) == 4 and int(counts["adapt_self"]) == 4
    assert int(counts["adapt_return"]) == 4 and int(counts["adapt_refused"]) == 4
    assert counts["adapt"] == "True"
    before = int(counts["predictions"])
    assert before > 0 and int(counts["prediction_errors"]) == 0

    reset = client.node.create_client(Trigger, f"{NODE}/adapt_reset")
    assert reset.wait_for_service(timeout_sec=30.0)
    future = reset.call_async(Trigger.Request())
    client.spin_until(future.done, 30.0, "adapt_reset", node)
    assert future.result().success
    counts = counts_reach(client, node, "the base model back",
                          lambda d: int(d["adapt_movements"]) == 0)
    assert int(counts["adapt_resets"]) == 1

    client.send(client.stamped(reach_and_back(20, "LT", "anna")), period_s=0.01)  # next person
    counts = counts_reach(client, node, "1 movement of the next person",
                          lambda d: int(d["adapt_movements"]) == 1)
    assert int(counts["adapt_adapted"]) == 5
    assert int(counts["predictions"]) > before
    assert "adaptation failed" not in node.stderr()

    missing = tmp_path / "missing.yaml"  # a targets file that does not load is refused
    result = client.set_params(targets_path=str(missing))[0]
    assert not result.successful and "missing.yaml" in result.reason
    assert client.set_params(adapt=False)[0].successful  # off: the base model again
    counts_reach(client, node, "adapt off", lambda d: d["adapt"] == "False"
                 and int(d["adapt_movements"]) == 0)
    assert node.stop() == 0, node.stderr()
