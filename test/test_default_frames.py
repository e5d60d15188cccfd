"""``default``'s optional absolute frame: the absolute ProMP conditioned on the observed start."""

from __future__ import annotations

import numpy as np
import pytest

from promp_predictor.core import DefaultMethod, MovementModel, resample, synth


@pytest.fixture(scope="module")
def model_and_test() -> tuple[MovementModel, list[np.ndarray], list[str]]:
    train = synth.table_set(11, dict.fromkeys(synth.TABLE_LABELS, 12))
    test = synth.table_set(12, dict.fromkeys(synth.TABLE_LABELS, 3))
    model = MovementModel.from_movements(train)
    return model, [resample(m.t, m.xyz, 100.0) for m in test], [m.label for m in test]


def test_both_frames_classify_and_stream_like_batch(model_and_test) -> None:
    model, trajs, labels = model_and_test
    both = DefaultMethod(frames=("relative", "absolute")).use_model(model)
    right = 0
    for x, label in zip(trajs, labels):
        batch = both.predict_one(x)
        stream = both.new_stream()
        for i in range(0, len(x), 7):
            stream.extend(x[i:i + 7])
        online = stream.predict()
        np.testing.assert_allclose(online.proba, batch.proba, rtol=1e-9, atol=1e-12)
        assert batch.proba.sum() == pytest.approx(1.0)
        right += batch.label == label
    assert right == len(labels)


def test_the_absolute_frame_sees_where_the_hand_is(model_and_test) -> None:
    """Moving a whole movement 30 cm away changes nothing for the relative frame (it sees only
    the shape) and the absolute frame's likelihoods (it sees the absolute positions)."""
    model, trajs, _ = model_and_test
    x = trajs[0][: len(trajs[0]) // 2]
    moved = x + np.array([0.3, 0.0, 0.0])
    rel = DefaultMethod(frames=("relative",)).use_model(model)
    ab = DefaultMethod(frames=("absolute",)).use_model(model)
    np.testing.assert_allclose(rel.predict_one(moved).proba, rel.predict_one(x).proba,
                               rtol=1e-7, atol=1e-12)
    joint = ab.prefix_readouts(x, [len(x)])[0][0]
    joint_moved = ab.prefix_readouts(moved, [len(moved)])[0][0]
    assert joint_moved.max() < joint.max() - 10.0
    with pytest.raises(ValueError, match="frames"):
        DefaultMethod(frames=("sideways",))
