"""The offline protocol of adaptation (``evaluate --adapt-per-class N``).

For each test person, in a seeded random order, the first N movements of each class adapt the
model (``adaptation.Adapter``), labelled as the node would label them (the model's own
prediction at the movement's end, taken when it is at least ``min_probability``; with
``labels="true"`` the known label instead, an upper bound), one after the other, each labelled by
the model adapted so far. With ``wrong`` a share of those labels (chosen with the same seed) is
replaced by another class, a fault to survive. The person's other movements are scored at every
fraction, by the adapted model and by the base model (the same movements). The reference methods
(``reference.py``) get the adaptation movements, with the same labels, added to their training
set.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from promp_predictor.core.adaptation import (
    DEFAULT_PRIOR,
    MIN_PROBABILITY,
    AdaptationPrior,
    Adapter,
    labelled,
)
from promp_predictor.core.dataset import Movement, resample
from promp_predictor.core.methods import make_method
from promp_predictor.core.model import MovementModel

LABEL_SOURCES = ("self", "true")


@dataclass(frozen=True)
class AdaptSpec:
    """How a test person's movements adapt the model: ``per_class`` movements of each class,
    labelled by ``labels`` (``LABEL_SOURCES``), a share ``wrong`` of them replaced by another
    class, in the order drawn with ``seed``; ``prior`` weighs the base model against them."""

    per_class: int
    labels: str = "self"
    wrong: float = 0.0
    seed: int = 0
    min_probability: float = MIN_PROBABILITY
    prior: AdaptationPrior = DEFAULT_PRIOR

    def __post_init__(self) -> None:
        if self.labels not in LABEL_SOURCES:
            raise ValueError(f"labels must be one of {LABEL_SOURCES}, got {self.labels!r}")
        if not 0.0 <= self.wrong <= 1.0 or self.per_class < 0:
            raise ValueError("per_class must be >= 0 and wrong in [0, 1]")


def split_person(movements: Sequence[Movement], per_class: int, seed: int
                 ) -> tuple[list[Movement], list[Movement]]:
    """The adaptation movements (the first ``per_class`` of each class in a seeded random
    order, in that order) and the scored ones (the rest)."""
    order = np.random.default_rng(seed).permutation(len(movements))
    seen: dict[str, int] = {}
    adapt, scored = [], []
    for i in order:
        m = movements[int(i)]
        seen[m.label] = seen.get(m.label, 0) + 1
        (adapt if seen[m.label] <= per_class else scored).append(m)
    return adapt, scored


def adapt_model(model: MovementModel, movements: Sequence[Movement], spec: AdaptSpec,
                person: str = "") -> tuple[MovementModel, list[Movement], dict]:
    """``model`` adapted with ``movements`` in order, as ``spec`` says; the movements used (with
    the labels they were used with) and a record of the labels (used, refused and why)."""
    adapter = Adapter(model, person, spec.prior)
    rng = np.random.default_rng([spec.seed, 1])
    n_wrong = round(spec.wrong * len(movements))
    wrong = set(rng.choice(len(movements), n_wrong, replace=False).tolist()) if n_wrong else set()
    used: list[Movement] = []
    reasons: dict[str, int] = {}
    correct = 0
    current = model
    method = make_method("default", current)
    for i, m in enumerate(movements):
        x = resample(m.t, m.xyz, model.rate_hz)
        proba = method.predict_prefixes(x, [len(x)])[0].proba
        given = m.label if spec.labels == "true" else None
        label, why = labelled(proba, model.classes, given, spec.min_probability)
        if i in wrong and label is not None:
            others = [c for c in model.classes if c != label]
            label, why = labelled(proba, model.classes, others[int(rng.integers(len(others)))],
                                  spec.min_probability)
        reasons[why] = reasons.get(why, 0) + 1
        if label is None:
            adapter.refused += 1
            continue
        adapter.add(x, label)
        correct += int(label == m.label)
        used.append(Movement(label=label, person=m.person, t=m.t, xyz=m.xyz, source=m.source))
        current = adapter.model()
        method = make_method("default", current)
    info = {"offered": len(movements), "used": len(used), "correct_labels": correct,
            "wrong_labels_offered": len(wrong), "reasons": reasons}
    return current, used, info


def each_adapted(model: MovementModel, test: Sequence[Movement], spec: AdaptSpec,
                 train: Sequence[Movement] | None = None):
    """For each person of ``test`` in turn: the person, their scored movements (those not
    adapted on, ``split_person``), ``model`` adapted to them (``adapt_model``), the training
    movements with the adaptation ones (None without ``train``) and what was adapted on.
    ValueError for a person left with nothing to score."""
    for person in sorted({m.person for m in test}):
        mine = [m for m in test if m.person == person]
        adapt, scored = split_person(mine, spec.per_class, spec.seed)
        if not scored:
            raise ValueError(f"person {person!r}: no movement left to score after "
                             f"{spec.per_class} per class adapt the model")
        person_model, used, info = adapt_model(model, adapt, spec, person)
        more = list(train) + used if train is not None else None
        yield person, scored, person_model, more, info
