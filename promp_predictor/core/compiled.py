"""Every compiled loop of the core run once, so that numba's on-disk cache holds them all.

numba compiles a ``cache=True`` function in the first process that calls it, and every process
that calls it before that cache is written compiles it too (about 23 s of CPU for them all,
and tens of MB of LLVM memory in that process). Run this once after installing or changing the code,
before starting many processes side by side (the test suite does, ``test/conftest.py``)::

    python -m promp_predictor.core.compiled

The loops come in two halves that share none (``HALVES``): two processes can fill the cache
side by side, one half each (``--half learning`` and ``--half filters``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def compile_learning() -> None:
    """Training (the path index, the silence's prefix distances, the calibration: the gain
    table and the decision) and a stream of ``default``."""
    from promp_predictor.core import make_method, resample, synth, train_model

    movements = synth.table_set(1, dict.fromkeys(synth.TABLE_LABELS, 3))
    model = train_model(movements)
    xyz = resample(movements[0].t, movements[0].xyz, model.rate_hz)[:40]
    stream = make_method("default", model).new_stream()
    stream.extend(xyz)
    stream.predict()


def compile_filters() -> None:
    """``paper``'s window distances and the filter bank without a gain table (serial and
    parallel), on a model without calibration: no loop of ``compile_learning``."""
    from promp_predictor.core import MovementModel, make_method, resample, synth
    from promp_predictor.core.methods.kalman import PARALLEL_FILTERS, FilterBank

    movements = synth.table_set(1, dict.fromkeys(synth.TABLE_LABELS, 3))
    model = MovementModel.from_movements(movements)
    xyz = resample(movements[0].t, movements[0].xyz, model.rate_hz)[:40]
    for name in ("paper", "euclidean"):
        stream = make_method(name, model).new_stream()
        stream.extend(xyz)
        stream.predict()
    d = 3 * model.n_basis
    for n_filters in (1, PARALLEL_FILTERS):  # the bank without a gain table, serial and parallel
        bank = FilterBank(np.zeros((1, d)), np.eye(d)[None], np.ones((1, 3)), n_filters)
        bank.update_many(np.full((2, n_filters, model.n_basis), 0.1), np.zeros((2, 3)))


HALVES = {"learning": compile_learning, "filters": compile_filters}


def compile_all() -> None:
    """Both halves, one after the other."""
    for half in HALVES.values():
        half()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m promp_predictor.core.compiled",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--half", choices=sorted(HALVES), help="only this half")
    args = parser.parse_args(argv)
    start = time.process_time()
    (HALVES[args.half] if args.half else compile_all)()
    print(f"compiled loops ready ({time.process_time() - start:.1f} s CPU; small once the cache "
          "is written)")


if __name__ == "__main__":
    main()
