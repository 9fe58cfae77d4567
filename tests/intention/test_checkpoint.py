"""Checkpoints: weights-only state_dict + JSON config, clear errors, the shipped S-TA."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import synthetic_windows

from socialrow.intention import default_checkpoint_path
from socialrow.intention.train import (
    CheckpointError,
    build_model,
    load_checkpoint,
    predict_proba,
    save_checkpoint,
)


@pytest.mark.parametrize("kind", ["sta", "lstm-rnn", "bi-lstm", "slowfast"])
def test_round_trip(kind: str, tmp_path: Path) -> None:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(1)
        model = build_model(kind, 8)
    w = synthetic_windows(4, steps=8)
    model.fit_scaler(w.x(), w.mask())
    pt, js = save_checkpoint(
        model, tmp_path / f"{kind}.pt", layout={"lookback_steps": 8}, training={"command": "test"}
    )
    state = torch.load(pt, weights_only=True)  # plain tensors only
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    assert json.loads(js.read_text())["kind"] == kind
    back = load_checkpoint(pt)
    np.testing.assert_allclose(predict_proba(back, w), predict_proba(model, w), atol=1e-6)


def test_bad_checkpoints_raise_clear_errors(tmp_path: Path) -> None:
    with torch.random.fork_rng(devices=[]):
        model = build_model("lstm-rnn", 8)
    pt, js = save_checkpoint(model, tmp_path / "m.pt")
    pt.write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_checkpoint(pt)
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(tmp_path / "other.pt")
    meta = json.loads(js.read_text())
    meta["config"]["hidden"] = 7
    js.write_text(json.dumps(meta))
    save_state = tmp_path / "m2.pt"
    save_checkpoint(model, save_state)
    (tmp_path / "m2.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="do not match"):
        load_checkpoint(save_state)
    (tmp_path / "m2.json").write_text('{"kind": "gpt"}')
    with pytest.raises(CheckpointError, match="'kind'"):
        load_checkpoint(save_state)
    with pytest.raises(ValueError, match=r"\.pt"):
        save_checkpoint(model, tmp_path / "m.pth")


def test_shipped_sta_checkpoint_loads_and_runs() -> None:
    path = Path(default_checkpoint_path())
    model = load_checkpoint(path)
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["kind"] == "sta" and meta["config"]["lookback_steps"] == 40
    assert "socialrow intention train" in meta["training"]["command"]
    w = synthetic_windows(3, steps=40)
    proba = predict_proba(model, w)
    assert proba.shape == (9, 3)
    np.testing.assert_allclose(proba.sum(1), 1.0, atol=1e-6)
