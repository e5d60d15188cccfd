"""The real icub_heights recordings (shared/data, beside the repository), leave-one-person-out.

They are not part of the project: the test skips, saying why, where they are absent."""

from __future__ import annotations

from pathlib import Path

import pytest

from promp_predictor.core import leave_one_person_out, load_dataset

ICUB = Path(__file__).resolve().parents[2] / "shared" / "data" / "icub_heights"
FRACTIONS = (0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)

pytestmark = pytest.mark.skipif(not ICUB.is_dir(), reason=f"real dataset absent: {ICUB}")


def test_default_beats_euclidean_on_new_persons() -> None:
    movements = load_dataset(ICUB)
    assert len(movements) == 122 and len({m.person for m in movements}) == 4
    results = leave_one_person_out(movements, ["default", "euclidean"], FRACTIONS)
    default = [results["default"][str(f)]["accuracy"] for f in FRACTIONS]
    euclidean = [results["euclidean"][str(f)]["accuracy"] for f in FRACTIONS]
    # Measured: default 1.000 0.975 0.943 0.934 0.885 0.762 0.607,
    #           euclidean 1.000 0.967 0.918 0.820 0.582 0.434 0.336.
    assert all(d >= e for d, e in zip(default, euclidean))
    assert sum(default) / len(default) > sum(euclidean) / len(euclidean) + 0.1
