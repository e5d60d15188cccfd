"""``core.compiled`` fills numba's cache for all the core's compiled loops: after it (run by
``conftest.pytest_sessionstart``), a process that trains and predicts with every method loads
every loop from the cache and compiles none."""

from __future__ import annotations

import os
import subprocess
import sys

WORKLOAD = """
from promp_predictor.core import make_method, resample, synth, train_model
movements = synth.table_set(5, dict.fromkeys(synth.TABLE_LABELS, 4))
model = train_model(movements)
for m in movements[:4]:
    xyz = resample(m.t, m.xyz, model.rate_hz)
    for name in ("default", "paper", "euclidean"):
        stream = make_method(name, model).new_stream()
        for k in range(0, len(xyz), 7):
            stream.extend(xyz[k:k + 7])
            stream.predict()
"""


def test_a_process_after_compile_all_compiles_nothing() -> None:
    env = os.environ | {"NUMBA_DEBUG_CACHE": "1"}
    out = subprocess.run([sys.executable, "-c", WORKLOAD], env=env, capture_output=True,
                         text=True, timeout=300, check=True)
    lines = (out.stdout + out.stderr).splitlines()
    assert any("data loaded from" in line for line in lines), lines[:5]
    saved = [line for line in lines if "saved to" in line]
    assert not saved, saved
