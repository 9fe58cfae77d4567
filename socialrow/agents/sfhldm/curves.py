"""Training curves like the paper's Fig. 11: average reward per episode of several runs.

Reads each run's ``episodes.csv`` (written by :func:`socialrow.agents.sfhldm.train.train`) and
plots the moving average of the episode return over the TD3 training steps, with a band of
± one moving standard deviation.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def read_episodes(run_dir: Path | str) -> tuple[np.ndarray, np.ndarray]:
    """(step at the episode's end, episode return) of a run's training episodes.

    Episodes that a resumed run superseded (logged after the checkpoint it resumed from) are
    dropped, so the steps never decrease; episodes that ended at the same step (in different
    worlds of one decision) are all kept.
    """
    path = Path(run_dir) / "episodes.csv"
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no episodes")
    kept: list[tuple[float, float]] = []
    for r in rows:  # a resumed run redoes the steps after its last checkpoint: drop the old ones
        step = float(r["step"])
        if kept and step < kept[-1][0]:  # the step went back: a resumed run from here on
            while kept and kept[-1][0] >= step:
                kept.pop()
        kept.append((step, float(r["return"])))
    steps = np.array([k[0] for k in kept])
    returns = np.array([k[1] for k in kept])
    return steps, returns


def moving(values: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Trailing moving mean and standard deviation over ``window`` values (fewer at the start)."""
    mean = np.empty(len(values))
    std = np.empty(len(values))
    for i in range(len(values)):
        chunk = values[max(0, i + 1 - window) : i + 1]
        mean[i], std[i] = chunk.mean(), chunk.std()
    return mean, std


def plot_training_curves(
    runs: Mapping[str, Path | str], out_png: Path | str, window: int = 20, title: str | None = None
) -> Path:
    """Plot the runs' moving-average episode reward against the training step
    (:func:`socialrow.report.plots.figure_training_curves`, the figure ``socialrow reproduce``
    draws, written to one PNG).

    Args:
        runs: label → run directory (holding ``episodes.csv``).
        out_png: image to write.
        window: episodes in the moving average.
        title: figure title.

    Returns:
        ``out_png``.
    """
    from socialrow.report.plots import figure_training_curves

    fig = figure_training_curves(runs, window)
    if title:
        fig.axes[0].set_title(title)
    out = Path(out_png)
    fig.savefig(out, dpi=120)
    fig.clear()
    return out
