"""Seeded training of the intention models, and their checkpoints.

``train(kind, windows, seed=…)`` fits any Table III model on training windows and returns a
:class:`Predictor`. Neural models (``sta``, ``lstm-rnn``, ``bi-lstm``, ``slowfast``) use Adam on
the cross-entropy, mini-batches reshuffled every epoch by a seeded ``torch.Generator``, and early
stopping on the loss of a validation split carved **by episode** from the training windows (the
weights of the best validation epoch are kept). HMMs (``hmm-bf``, ``hmm-aio``) are fitted with
hmmlearn's Baum-Welch. Training never touches the global random generators of numpy, Python or
torch (parameters are initialised inside ``torch.random.fork_rng``).

Checkpoints are two files: ``name.pt``, a weights-only ``state_dict`` (load it with
``torch.load(path, weights_only=True)``), and ``name.json``: the model kind, its config, the
feature layout it expects and how it was trained.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from socialrow.intention.baselines import (
    LSTMRNN,
    BiLSTM,
    HMMClassifier,
    HMMConfig,
    HMMFeatures,
    RecurrentConfig,
    SlowFast,
    SlowFastConfig,
)
from socialrow.intention.dataset import ProgressCallback, Windows, split_by_episode
from socialrow.intention.sta import STA, STAConfig

NEURAL_KINDS: dict[str, tuple[type[nn.Module], type]] = {
    "sta": (STA, STAConfig),
    "lstm-rnn": (LSTMRNN, RecurrentConfig),
    "bi-lstm": (BiLSTM, RecurrentConfig),
    "slowfast": (SlowFast, SlowFastConfig),
}
HMM_KINDS = ("hmm-bf", "hmm-aio")
MODEL_KINDS: tuple[str, ...] = ("hmm-bf", "hmm-aio", "lstm-rnn", "bi-lstm", "slowfast", "sta")
"""Every model of Table III, in its row order."""
MODEL_NAMES: dict[str, str] = {
    "hmm-bf": "HMM-BF",
    "hmm-aio": "HMM-AIO",
    "lstm-rnn": "LSTM-RNN",
    "bi-lstm": "Bi-LSTM",
    "slowfast": "SlowFast",
    "sta": "S-TA",
}
"""Display names (Table III)."""
CHECKPOINT_FORMAT = 1


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded (the message names the file and the reason)."""


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of the neural models."""

    max_epochs: int = 40
    """Upper bound on passes over the training windows."""
    patience: int = 5
    """Stop after this many epochs without a better validation loss."""
    batch_size: int = 256
    """Windows per mini-batch."""
    lr: float = 1e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam weight decay."""
    grad_clip: float = 5.0
    """Gradient-norm clip (0 disables)."""
    val_fraction: float = 0.1
    """Share of the training episodes held out for early stopping."""
    max_train_windows: int = 0
    """Train on a seeded subset of at most this many windows (0 = all)."""

    def __post_init__(self) -> None:
        if self.max_epochs < 1 or self.batch_size < 1 or self.patience < 1:
            raise ValueError("max_epochs, batch_size and patience must be >= 1")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")


@dataclass
class TrainHistory:
    """What happened during training."""

    train_loss: list[float] = dataclasses.field(default_factory=list)
    val_loss: list[float] = dataclasses.field(default_factory=list)
    best_epoch: int = 0
    seconds: float = 0.0
    """Wall time [s]."""
    cpu_seconds: float = 0.0
    """CPU time of the process [s] (all its threads)."""
    train_windows: int = 0
    val_windows: int = 0


def build_model(kind: str, lookback_steps: int = 40, **overrides: Any) -> nn.Module:
    """A fresh neural model of ``kind`` for windows of ``lookback_steps`` steps.

    Raises:
        ValueError: unknown kind.
    """
    if kind not in NEURAL_KINDS:
        raise ValueError(f"unknown neural model {kind!r}; use one of {', '.join(NEURAL_KINDS)}")
    model_cls, config_cls = NEURAL_KINDS[kind]
    return model_cls(config_cls(lookback_steps=lookback_steps, **overrides))


def batch_inputs(regions: Tensor, ego: Tensor) -> tuple[Tensor, Tensor]:
    """``x`` (B, T, L, 20) and the presence ``mask`` (B, T, L) from the stored blocks."""
    x = torch.cat([regions, ego[:, :, None, :].expand(-1, -1, regions.shape[2], -1)], dim=-1)
    return x, regions[..., 0] > 0.5


class Predictor:
    """A trained model of any kind behind one ``predict_proba(windows)``."""

    def __init__(
        self, kind: str, model: nn.Module | HMMClassifier, history: TrainHistory | None = None
    ) -> None:
        self.kind = kind
        self.model = model
        self.history = history or TrainHistory()

    def predict_proba(self, windows: Windows, batch_size: int = 2048) -> np.ndarray:
        """(N, 3) probabilities of (left, keep, right)."""
        if isinstance(self.model, HMMClassifier):
            return self.model.predict_proba(windows.regions, windows.ego)
        return predict_proba(self.model, windows, batch_size)

    def predict(self, windows: Windows) -> np.ndarray:
        """(N,) most probable class."""
        return self.predict_proba(windows).argmax(axis=1)


@torch.no_grad()
def predict_proba(model: nn.Module, windows: Windows, batch_size: int = 2048) -> np.ndarray:
    """(N, 3) softmax outputs of a neural model over windows, in batches."""
    model.eval()
    out = []
    regions, ego = torch.from_numpy(windows.regions), torch.from_numpy(windows.ego)
    for start in range(0, len(windows), batch_size):
        x, mask = batch_inputs(regions[start : start + batch_size], ego[start : start + batch_size])
        out.append(torch.softmax(model(x, mask), dim=-1))
    if not out:
        return np.zeros((0, 3))
    return torch.cat(out).numpy().astype(np.float64)


def _loss(model: nn.Module, regions: Tensor, ego: Tensor, label: Tensor, batch_size: int) -> float:
    model.eval()
    total = 0.0
    with torch.no_grad():
        for start in range(0, len(label), batch_size):
            x, mask = batch_inputs(
                regions[start : start + batch_size], ego[start : start + batch_size]
            )
            logits = model(x, mask)
            total += float(
                nn.functional.cross_entropy(
                    logits, label[start : start + batch_size], reduction="sum"
                )
            )
    return total / max(len(label), 1)


def fit_network(
    model: nn.Module,
    train: Windows,
    val: Windows | None,
    config: TrainConfig,
    seed: int,
    progress: ProgressCallback | None = None,
) -> TrainHistory:
    """Train ``model`` in place with Adam and early stopping on ``val`` (module docstring).

    Without validation windows the training loss decides and all ``max_epochs`` run.
    """
    history = TrainHistory(train_windows=len(train), val_windows=len(val) if val else 0)
    start, cpu_start = time.perf_counter(), time.process_time()
    model.fit_scaler(train.x(), train.mask())  # type: ignore[operator]
    regions, ego = torch.from_numpy(train.regions), torch.from_numpy(train.ego)
    label = torch.from_numpy(train.label)
    if val is not None and len(val):
        v_regions, v_ego = torch.from_numpy(val.regions), torch.from_numpy(val.ego)
        v_label = torch.from_numpy(val.label)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    generator = torch.Generator().manual_seed(seed)
    best, best_state, stale = math.inf, copy.deepcopy(model.state_dict()), 0
    for epoch in range(1, config.max_epochs + 1):
        model.train()
        order = torch.randperm(len(label), generator=generator)
        running, seen = 0.0, 0
        for k in range(0, len(order), config.batch_size):
            idx = order[k : k + config.batch_size]
            x, mask = batch_inputs(regions[idx], ego[idx])
            loss = nn.functional.cross_entropy(model(x, mask), label[idx])
            optimizer.zero_grad()
            loss.backward()
            if config.grad_clip > 0:
                nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimizer.step()
            running += float(loss.detach()) * len(idx)
            seen += len(idx)
        history.train_loss.append(running / max(seen, 1))
        if val is not None and len(val):
            score = _loss(model, v_regions, v_ego, v_label, 4 * config.batch_size)
            history.val_loss.append(score)
        else:
            score = history.train_loss[-1]
        if score < best - 1e-5:
            best, best_state, stale, history.best_epoch = (
                score,
                copy.deepcopy(model.state_dict()),
                0,
                epoch,
            )
        else:
            stale += 1
        if progress is not None:
            progress("epochs", epoch, config.max_epochs)
        if stale >= config.patience and val is not None and len(val):
            break
    model.load_state_dict(best_state)
    model.eval()
    history.seconds = time.perf_counter() - start
    history.cpu_seconds = time.process_time() - cpu_start
    return history


def train(
    kind: str,
    windows: Windows,
    *,
    seed: int = 0,
    config: TrainConfig | None = None,
    hmm: HMMConfig | None = None,
    progress: ProgressCallback | None = None,
    **model_options: Any,
) -> Predictor:
    """Fit a Table III model on training windows.

    Args:
        kind: one of :data:`MODEL_KINDS`.
        windows: training windows (a validation split is carved from them by episode).
        seed: drives initialisation, shuffling, the validation split and subsets.
        config: optimisation settings (neural models).
        hmm: HMM settings (``features`` is set from ``kind``).
        progress: ``("epochs", done, max_epochs)`` per epoch.
        **model_options: overrides of the model config (e.g. ``hidden=32``).

    Returns:
        The trained model behind :class:`Predictor`.
    """
    cfg = config or TrainConfig()
    rng = np.random.default_rng(seed)
    if cfg.max_train_windows and len(windows) > cfg.max_train_windows:
        windows = windows.subset(
            np.sort(rng.choice(len(windows), cfg.max_train_windows, replace=False))
        )
    if kind in HMM_KINDS:
        start, cpu_start = time.perf_counter(), time.process_time()
        features: HMMFeatures = "bf" if kind == "hmm-bf" else "aio"
        hmm_cfg = dataclasses.replace(hmm or HMMConfig(), features=features)
        clf = HMMClassifier(hmm_cfg).fit(windows.regions, windows.ego, windows.label, seed)
        history = TrainHistory(
            seconds=time.perf_counter() - start,
            cpu_seconds=time.process_time() - cpu_start,
            train_windows=len(windows),
        )
        if progress is not None:
            progress("epochs", 1, 1)
        return Predictor(kind, clf, history)
    if kind not in NEURAL_KINDS:
        raise ValueError(f"unknown model {kind!r}; use one of {', '.join(MODEL_KINDS)}")
    if cfg.val_fraction > 0 and len(np.unique(windows.episode)) > 1:
        fit_part, val = split_by_episode(windows, cfg.val_fraction, rng)
    elif cfg.val_fraction > 0 and len(windows) > 10:  # one episode: hold out windows instead
        is_val = rng.random(len(windows)) < cfg.val_fraction
        fit_part, val = windows.subset(~is_val), windows.subset(is_val)
    else:
        fit_part, val = windows, None
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = build_model(kind, windows.lookback_steps, **model_options)
    history = fit_network(model, fit_part, val, cfg, seed, progress)
    return Predictor(kind, model, history)


# ---------------------------------------------------------------------------- checkpoints
def _json_path(path: Path) -> Path:
    return path.with_suffix(".json")


def save_checkpoint(
    model: nn.Module,
    path: str | Path,
    *,
    layout: dict[str, Any] | None = None,
    training: dict[str, Any] | None = None,
) -> tuple[Path, Path]:
    """Write ``path`` (.pt, weights-only ``state_dict``) and its ``.json`` config beside it.

    Args:
        model: a neural intention model (has ``kind`` and a dataclass ``config``).
        path: the ``.pt`` file.
        layout: the feature layout the model was trained on (dataset metadata ``layout``).
        training: free-form JSON-ready description (data, seed, command, time).

    Returns:
        The two paths written.
    """
    path = Path(path)
    if path.suffix != ".pt":
        raise ValueError(f"checkpoint path must end in .pt, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "format_version": CHECKPOINT_FORMAT,
        "kind": model.kind,
        "config": dataclasses.asdict(model.config),  # type: ignore[call-overload]
        "layout": layout or {},
        "training": training or {},
        "torch_version": torch.__version__,
    }
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save(state, path)
    json_path = _json_path(path)
    json_path.write_text(json.dumps(meta, indent=2) + "\n")
    return path, json_path


def read_checkpoint_config(path: str | Path) -> dict[str, Any]:
    """The ``.json`` description beside checkpoint ``path``.

    Raises:
        CheckpointError: missing or malformed.
    """
    json_path = _json_path(Path(path))
    try:
        meta = json.loads(json_path.read_text())
    except FileNotFoundError as exc:
        raise CheckpointError(
            f"{json_path}: missing (a checkpoint needs its .json config)"
        ) from exc
    except (OSError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{json_path}: unreadable config ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("kind") not in NEURAL_KINDS:
        raise CheckpointError(f"{json_path}: 'kind' must be one of {', '.join(NEURAL_KINDS)}")
    if meta.get("format_version") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{json_path}: format_version {meta.get('format_version')}, "
            f"expected {CHECKPOINT_FORMAT}"
        )
    return meta


def load_checkpoint(path: str | Path) -> nn.Module:
    """A model from ``path`` (.pt) and its ``.json``, in eval mode.

    Raises:
        CheckpointError: missing/corrupt files, or weights that do not fit the config.
    """
    path = Path(path)
    meta = read_checkpoint_config(path)
    model_cls, config_cls = NEURAL_KINDS[meta["kind"]]
    try:
        config = config_cls(**meta["config"])
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{_json_path(path)}: bad model config ({exc})") from exc
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError as exc:
        raise CheckpointError(f"{path}: no such checkpoint") from exc
    except Exception as exc:  # torch raises several types on corrupt files
        raise CheckpointError(f"{path}: not a readable weights-only checkpoint ({exc})") from exc
    with torch.random.fork_rng(devices=[]):  # the initial weights are overwritten anyway
        model = model_cls(config)
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not match the config ({exc})") from exc
    model.eval()
    model.checkpoint_meta = meta  # type: ignore[assignment]
    return model


__all__ = [
    "CHECKPOINT_FORMAT",
    "HMM_KINDS",
    "MODEL_KINDS",
    "MODEL_NAMES",
    "NEURAL_KINDS",
    "CheckpointError",
    "Predictor",
    "TrainConfig",
    "TrainHistory",
    "batch_inputs",
    "build_model",
    "fit_network",
    "load_checkpoint",
    "predict_proba",
    "read_checkpoint_config",
    "save_checkpoint",
    "train",
]
