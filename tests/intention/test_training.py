"""Training: the models learn a learnable intention, seeded and repeatable."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import synthetic_windows

from socialrow.intention.train import TrainConfig, build_model, train

QUICK = TrainConfig(max_epochs=10, batch_size=32, patience=4, lr=3e-3)


def accuracy(predictor, windows) -> float:
    return float((predictor.predict(windows) == windows.label).mean())


def test_sta_learns_the_lateral_velocity_cue_within_seconds() -> None:
    train_w = synthetic_windows(80, steps=10, seed=0, episodes=20)
    test_w = synthetic_windows(50, steps=10, seed=1)
    predictor = train("sta", train_w, seed=0, config=QUICK)
    assert accuracy(predictor, test_w) > 0.9
    assert predictor.history.val_windows > 0  # early stopping on held-out episodes
    assert predictor.history.best_epoch >= 1


@pytest.mark.parametrize(
    ("kind", "threshold"), [("lstm-rnn", 0.9), ("bi-lstm", 0.9), ("slowfast", 0.65)]
)
def test_recurrent_baselines_learn_it_too(kind: str, threshold: float) -> None:
    # SlowFast's slow pathway sees 3 of the 10 steps and its fast one is thin: it learns slower
    train_w = synthetic_windows(80, steps=10, seed=0, episodes=20)
    test_w = synthetic_windows(50, steps=10, seed=1)
    predictor = train(kind, train_w, seed=0, config=QUICK)
    assert accuracy(predictor, test_w) > threshold


def test_noise_is_not_learnable() -> None:
    # the same windows without the cue stay near chance: the test above can fail
    train_w = synthetic_windows(80, steps=10, seed=0, episodes=20, signal=0.0)
    test_w = synthetic_windows(50, steps=10, seed=1, signal=0.0)
    predictor = train("lstm-rnn", train_w, seed=0, config=QUICK)
    assert accuracy(predictor, test_w) < 0.6


def test_same_seed_same_weights_other_seed_other_weights() -> None:
    w = synthetic_windows(30, steps=8, seed=2)
    cfg = TrainConfig(max_epochs=2, batch_size=16)
    a = train("lstm-rnn", w, seed=5, config=cfg).model.state_dict()
    b = train("lstm-rnn", w, seed=5, config=cfg).model.state_dict()
    c = train("lstm-rnn", w, seed=6, config=cfg).model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_model_outputs_have_the_right_shape() -> None:
    w = synthetic_windows(2, steps=8)
    from socialrow.intention.train import batch_inputs

    x, mask = batch_inputs(torch.from_numpy(w.regions), torch.from_numpy(w.ego))
    for kind in ("sta", "lstm-rnn", "bi-lstm", "slowfast"):
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(0)
            model = build_model(kind, 8)
        assert model(x, mask).shape == (6, 3), kind
    with pytest.raises(ValueError, match="unknown"):
        build_model("transformer")
    with pytest.raises(ValueError, match="unknown model"):
        train("transformer", w)


def test_subset_option_limits_training_windows() -> None:
    w = synthetic_windows(40, steps=8)
    predictor = train("hmm-bf", w, seed=0, config=TrainConfig(max_train_windows=60), hmm=None)
    assert predictor.history.train_windows == 60
    assert np.isfinite(predictor.predict_proba(w)).all()
