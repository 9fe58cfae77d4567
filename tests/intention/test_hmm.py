"""HMM-BF and HMM-AIO on sequences they should (and should not) separate."""

from __future__ import annotations

import numpy as np
from conftest import synthetic_windows

from socialrow.intention.baselines import HMMClassifier, HMMConfig, hmm_sequences
from socialrow.intention.features import LEFT


def _fit(features: str, windows) -> HMMClassifier:
    cfg = HMMConfig(features=features, n_states=2, n_iter=10)
    return HMMClassifier(cfg).fit(windows.regions, windows.ego, windows.label, seed=0)


def _accuracy(clf: HMMClassifier, windows) -> float:
    return float(
        (clf.predict_proba(windows.regions, windows.ego).argmax(1) == windows.label).mean()
    )


def test_hmm_bf_separates_separable_sequences() -> None:
    train_w = synthetic_windows(40, steps=12, seed=0, signal=2.0)
    test_w = synthetic_windows(30, steps=12, seed=1, signal=2.0)
    assert _accuracy(_fit("bf", train_w), test_w) > 0.9


def _context_windows(n: int, seed: int):
    """The class shows only in the speed difference to the own-lane leader (region 5)."""
    w = synthetic_windows(n, steps=12, seed=seed, signal=0.0)
    w.regions[:, :, 5, 0] = 1.0
    w.regions[:, :, 5, 1] = 20.0
    w.regions[:, :, 5, 3] = 3.0 * (w.label[:, None] - 1) + 0.3 * w.regions[:, :, 5, 3]
    return w


def test_hmm_aio_uses_the_traffic_context_hmm_bf_cannot() -> None:
    train_w, test_w = _context_windows(40, 0), _context_windows(30, 1)
    assert _accuracy(_fit("aio", train_w), test_w) > 0.9
    assert _accuracy(_fit("bf", train_w), test_w) < 0.6


def test_no_left_prediction_without_a_left_lane() -> None:
    train_w = synthetic_windows(40, steps=12, seed=0, signal=2.0)
    test_w = synthetic_windows(30, steps=12, seed=1, signal=2.0)
    test_w.ego[:, :, 5] = 0.0  # no lane on the left
    proba = _fit("bf", train_w).predict_proba(test_w.regions, test_w.ego)
    assert (proba[:, LEFT] == 0).all()
    np.testing.assert_allclose(proba.sum(1), 1.0)


def test_observation_widths() -> None:
    w = synthetic_windows(2, steps=4)
    assert hmm_sequences(w.regions, w.ego, "bf").shape == (6, 4, 5)
    aio = hmm_sequences(w.regions, w.ego, "aio")
    assert aio.shape == (6, 4, 21)
    absent = w.regions[:, :, 0, 0] < 0.5  # left_behind empty → clearance at the reach
    assert (aio[:, :, 5][absent] == 60.0).all()
