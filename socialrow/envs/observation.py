"""The Table I observation, built with NumPy from one snapshot of all vehicles per step.

Each agent observes an array of shape ``(1 + K, 10)`` (``K = observed_vehicles``), float32:

======  =========================================================================
column  meaning
======  =========================================================================
0       presence (1 for a real row, 0 for padding)
1, 2    x, y [m]: ego row — distance travelled since reset and lateral position
        across the road (lane k's centre is at ``k · lane_width``); other rows —
        position relative to the ego
3, 4    vx, vy [m/s], absolute, road frame
5, 6    ax, ay [m/s²], absolute, finite difference over the last step
7–9     intention slot SI_i: probabilities of (left lane change, keep, right lane
        change) from the attached intention model; zeros without one and on the
        ego row
======  =========================================================================

Rows 1…K are the nearest vehicles within ``observation_range_m``, nearest first; absent rows are
all zeros. The road frame of the ``highway`` scenario is the world frame (lanes along +x).
"""

from __future__ import annotations

import numpy as np

FEATURES: tuple[str, ...] = (
    "presence",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
    "si_left",
    "si_keep",
    "si_right",
)
N_FEATURES = len(FEATURES)


def build_observations(
    ego_rows: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    progress_m: np.ndarray,
    intention: np.ndarray | None,
    k_neighbours: int,
    range_m: float,
) -> np.ndarray:
    """Observations of several egos at once.

    Args:
        ego_rows: (A,) indices of the egos in the vehicle arrays.
        position: (N, 2) positions of all vehicles [m].
        velocity: (N, 2) velocities [m/s].
        acceleration: (N, 2) accelerations [m/s²].
        progress_m: (A,) distance travelled by each ego since reset [m].
        intention: (N, 3) intention probabilities per vehicle, or None.
        k_neighbours: K, the number of surrounding-vehicle rows.
        range_m: observation range [m].

    Returns:
        (A, 1 + K, 10) float32 observations.
    """
    n_egos = len(ego_rows)
    out = np.zeros((n_egos, 1 + k_neighbours, N_FEATURES), dtype=np.float32)
    if n_egos == 0:
        return out
    ego_pos = position[ego_rows]
    out[:, 0, 0] = 1.0
    out[:, 0, 1] = progress_m
    out[:, 0, 2] = ego_pos[:, 1]
    out[:, 0, 3:5] = velocity[ego_rows]
    out[:, 0, 5:7] = acceleration[ego_rows]
    if k_neighbours == 0 or len(position) < 2:
        return out
    rel = position[None, :, :] - ego_pos[:, None, :]  # (A, N, 2)
    dist = np.hypot(rel[..., 0], rel[..., 1])
    dist[np.arange(n_egos), ego_rows] = np.inf
    dist[dist > range_m] = np.inf
    k = min(k_neighbours, len(position) - 1)
    nearest = np.argsort(dist, axis=1, kind="stable")[:, :k]  # (A, k)
    present = np.isfinite(np.take_along_axis(dist, nearest, axis=1))
    rows = out[:, 1 : 1 + k]
    rows[..., 0] = present
    rows[..., 1:3] = np.take_along_axis(rel, nearest[..., None], axis=1)
    rows[..., 3:5] = velocity[nearest]
    rows[..., 5:7] = acceleration[nearest]
    if intention is not None:
        rows[..., 7:10] = intention[nearest]
    rows[~present] = 0.0
    return out
