"""Synthetic windows and frames for the intention tests (no env, no files)."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import torch

from socialrow.intention.dataset import Windows
from socialrow.intention.features import (
    EGO_DIM,
    EGO_REGION,
    N_REGIONS,
    NEIGHBOUR_REGIONS,
    REGION_DIM,
)


def synthetic_windows(
    n_per_class: int, steps: int = 20, seed: int = 0, episodes: int = 10, signal: float = 2.0
) -> Windows:
    """Windows whose class shows in the sign of the target's lateral velocity before the end.

    Left (0): vy ramps to ``-signal`` m/s over the second half of the window, right (2): to
    ``+signal``, keep (1): stays around zero (noise 0.3 m/s); everything else is noise.
    Neighbour regions are present at random (absent ones all zero, as in real windows).
    """
    rng = np.random.default_rng(seed)
    n = 3 * n_per_class
    label = np.repeat(np.arange(3), n_per_class)
    regions = rng.normal(0.0, 1.0, (n, steps, N_REGIONS, REGION_DIM)).astype(np.float32)
    present = rng.random((n, steps, N_REGIONS)) < 0.5
    present[:, :, EGO_REGION] = True
    regions[..., 0] = present
    regions[:, :, EGO_REGION, 1:] = 0.0
    regions[~present] = 0.0
    ego = rng.normal(0.0, 0.3, (n, steps, EGO_DIM)).astype(np.float32)
    ramp = np.clip((np.arange(steps) + 1 - steps / 2) / (steps / 4), 0.0, 1.0)
    direction = (label - 1).astype(np.float32)  # -1 left, 0 keep, +1 right
    ego[:, :, 1] += signal * direction[:, None] * ramp[None, :]
    ego[:, :, 5] = 1.0
    ego[:, :, 6] = 1.0
    ego[:, :, 7:] = present[:, :, list(NEIGHBOUR_REGIONS)]
    order = rng.permutation(n)
    return Windows(
        regions=regions[order],
        ego=ego[order],
        label=label[order],
        episode=rng.integers(0, episodes, n)[order],
        track=np.arange(n),
        end_step=np.full(n, steps - 1),
        density_veh_km=np.full(n, 100.0),
    )


@pytest.fixture
def windows() -> Windows:
    """300 learnable windows of 20 steps."""
    return synthetic_windows(100)


@pytest.fixture(autouse=True)
def _one_torch_thread_and_no_global_torch_rng() -> Iterator[None]:
    """Small models run fastest on one thread; no test may draw from torch's global generator."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    state = torch.random.get_rng_state()
    yield
    torch.set_num_threads(threads)
    assert torch.equal(torch.random.get_rng_state(), state), "torch's global generator was used"
