"""Every compiled loop of the core run once, so that numba's on-disk cache holds them all.

numba compiles a ``cache=True`` function in the first process that calls it, and every process
that calls it before that cache is written compiles it too (12 to 17 s of CPU for them all,
and tens of MB of LLVM memory in that process). Run this once after installing or changing the code,
before starting many processes side by side (the test suite does, ``test/conftest.py``)::

    python -m promp_predictor.core.compiled
"""

from __future__ import annotations

import time

import numpy as np


def compile_all() -> float:
    """Call each compiled loop on a small model (training, the three methods, both filter
    banks); return the CPU seconds it took (small once the cache is written)."""
    from promp_predictor.core import make_method, resample, synth, train_model
    from promp_predictor.core.methods.kalman import PARALLEL_FILTERS, FilterBank

    start = time.process_time()
    movements = synth.table_set(1, dict.fromkeys(synth.TABLE_LABELS, 3))
    model = train_model(movements)  # the path index and the silence's prefix distances
    xyz = resample(movements[0].t, movements[0].xyz, model.rate_hz)[:40]
    for name in ("default", "paper", "euclidean"):
        stream = make_method(name, model).new_stream()
        stream.extend(xyz)
        stream.predict()
    d = 3 * model.n_basis
    for n_filters in (1, PARALLEL_FILTERS):  # the bank without a gain table, serial and parallel
        bank = FilterBank(np.zeros((1, d)), np.eye(d)[None], np.ones((1, 3)), n_filters)
        bank.update_many(np.full((2, n_filters, model.n_basis), 0.1), np.zeros((2, 3)))
    return time.process_time() - start


if __name__ == "__main__":
    print(f"compiled loops ready ({compile_all():.1f} s CPU)")
