"""Table III, the confusion matrix and the look-back sweep on a small synthetic dataset."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest
from conftest import synthetic_windows

from socialrow.intention.dataset import make_dataset
from socialrow.intention.evaluate import (
    intention_table,
    lookback_sweep,
    normalized_confusion,
    plot_confusion,
    scores,
    summarize,
    table_markdown,
    write_sweep,
    write_table,
)
from socialrow.intention.train import TrainConfig

QUICK = TrainConfig(max_epochs=4, batch_size=32, lr=3e-3)


def _dataset(steps: int = 10):
    w = synthetic_windows(60, steps=steps, episodes=10, seed=0)
    meta = {"layout": {"lookback_steps": steps, "dt_s": 0.1}}
    return make_dataset(w, seed=0, metadata=meta)


def test_scores_and_confusion_by_hand() -> None:
    y_true = np.array([0, 0, 1, 1, 2, 2])
    y_pred = np.array([0, 1, 1, 1, 2, 0])
    s = scores(y_true, y_pred)
    assert s.accuracy == pytest.approx(100 * 4 / 6)
    assert s.recall == pytest.approx(100 * (0.5 + 1 + 0.5) / 3)
    assert s.precision == pytest.approx(100 * (0.5 + 2 / 3 + 1) / 3)
    cm = normalized_confusion(y_true, y_pred)
    np.testing.assert_allclose(cm, [[0.5, 0.5, 0], [0, 1, 0], [0.5, 0, 0.5]])
    assert normalized_confusion(np.array([0]), np.array([0]))[2].sum() == 0  # absent class


def test_table_over_models_and_seeds(tmp_path: Path) -> None:
    ds = _dataset()
    results = intention_table(ds, ["hmm-bf", "lstm-rnn"], seeds=[0, 1], train_config=QUICK)
    assert [(r.model, r.seed) for r in results] == [
        ("hmm-bf", 0),
        ("hmm-bf", 1),
        ("lstm-rnn", 0),
        ("lstm-rnn", 1),
    ]
    rows = summarize(results)
    assert [r.n_seeds for r in rows] == [2, 2]
    f1 = [r.scores.f1 for r in results if r.model == "lstm-rnn"]
    assert rows[1].std.f1 == pytest.approx(np.std(f1, ddof=1))
    md = table_markdown(rows)
    assert "| HMM-BF |" in md and "±" in md and "**" in md
    paths = write_table(results, tmp_path)
    with paths["summary"].open() as fh:
        assert [r["model"] for r in csv.DictReader(fh)] == ["hmm-bf", "lstm-rnn"]
    with paths["runs"].open() as fh:
        assert len(list(csv.DictReader(fh))) == 4
    with pytest.raises(ValueError, match="unknown model"):
        intention_table(ds, ["svm"])


def test_confusion_png_has_content(tmp_path: Path) -> None:
    path = plot_confusion(
        np.array([[0.9, 0.1, 0], [0.1, 0.8, 0.1], [0, 0.2, 0.8]]), tmp_path / "cm.png"
    )
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 100 and image[..., :3].std() > 0.05


def test_lookback_sweep_crops_the_same_windows(tmp_path: Path) -> None:
    ds = _dataset(steps=10)
    results = lookback_sweep(ds, [0.5, 1.0], model="lstm-rnn", seeds=[0], train_config=QUICK)
    assert [r.lookback_steps for r in results] == [5, 10]
    paths = write_sweep(results, tmp_path)
    with paths["csv"].open() as fh:
        assert [r["lookback_s"] for r in csv.DictReader(fh)] == ["0.5", "1"]
    assert matplotlib.image.imread(paths["plot"])[..., :3].std() > 0.05
    with pytest.raises(ValueError, match="look-backs"):
        lookback_sweep(ds, [2.0], model="lstm-rnn")
