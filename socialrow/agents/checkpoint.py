"""Writing weights-only agent checkpoints that :func:`socialrow.agents.load` reads back.

A checkpoint is a ``torch.save``'d dict of tensors and plain values only (no pickled code):
``{"agent": <registered name or module:Class>, "state_dict": {...}, "config": {...}, ...}``.
It loads with ``torch.load(..., weights_only=True)``; the agent class named by ``"agent"``
rebuilds itself in ``from_checkpoint(checkpoint)``.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch


def save_checkpoint(
    path: Path | str,
    agent: str,
    state_dict: Mapping[str, Any],
    config: Mapping[str, Any],
    **extra: Any,
) -> Path:
    """Atomically write a checkpoint (temp file + rename: a crash never leaves half a file).

    Args:
        path: destination (``.pt``).
        agent: registered agent name or ``module:Class`` that ``from_checkpoint`` restores.
        state_dict: network weights (nested dicts of tensors are fine).
        config: the configuration that built the networks (plain JSON-like values).
        **extra: further plain entries (training step, optimizer state, RNG state, …).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"agent": agent, "state_dict": dict(state_dict), "config": dict(config), **extra}
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def read_checkpoint(path: Path | str) -> dict[str, Any]:
    """Read a checkpoint with ``weights_only=True`` (raises on pickled code or a corrupt file)."""
    checkpoint = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(checkpoint, dict) or "state_dict" not in checkpoint:
        raise ValueError(f"{path}: not a socialrow checkpoint (no state_dict)")
    return checkpoint
