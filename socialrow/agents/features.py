"""Turning the Table I observation into network inputs, shared by every learned agent.

The observation (see :mod:`socialrow.envs.observation`) is ``(1 + K, 10)``: presence, x, y,
vx, vy, ax, ay and three intention probabilities per row. Networks get it scaled to O(1):
longitudinal positions by 50 m, **lateral positions by the 4 m lane width** and lateral
velocities by 5 m/s, so that "one lane to the left" is −1. (Divided by 50 m, the inputs that
tell a free adjacent lane from an occupied one differed by 0.08, and DDQN mostly crashed by
changing lanes into a car beside it: 9 of 10 greedy episodes after 30,000 steps, against 7 of
10 after 20,000 steps with lateral positions in lanes.) Longitudinal velocities are divided
by 20 m/s, accelerations by 5 m/s²; the ego's progress column is dropped (it grows without bound
and says nothing about the traffic) and its lateral position is given relative to the road's
centre line.
"""

from __future__ import annotations

import numpy as np
import torch

POSITION_SCALE_M = 50.0
"""Longitudinal positions are divided by this [m]."""
LATERAL_SCALE_M = 4.0
"""Lateral positions are divided by this [m] (highway-env's lane width)."""
VELOCITY_SCALE_MPS = 20.0
"""Longitudinal velocities are divided by this [m/s]."""
LATERAL_VELOCITY_SCALE_MPS = 5.0
"""Lateral velocities are divided by this [m/s] (≈ the peak of a lane change at 15 m/s)."""
ACCELERATION_SCALE_MPS2 = 5.0
"""Accelerations are divided by this [m/s²]."""

_SCALE = np.array(
    [
        1.0,
        POSITION_SCALE_M,
        LATERAL_SCALE_M,
        VELOCITY_SCALE_MPS,
        LATERAL_VELOCITY_SCALE_MPS,
        ACCELERATION_SCALE_MPS2,
        ACCELERATION_SCALE_MPS2,
        1.0,
        1.0,
        1.0,
    ],
    dtype=np.float32,
)


def scale_observation(
    observation: np.ndarray, road_centre_m: float = 6.0, use_intention: bool = True
) -> np.ndarray:
    """Scale one observation or a batch ``(..., 1 + K, 10)`` to network inputs.

    Args:
        observation: raw observations.
        road_centre_m: lateral position of the road's centre line [m] (6 m for 4 lanes of 4 m).
        use_intention: keep the intention slots; False zeroes them (the ``-S`` ablations).

    Returns:
        float32 array of the same shape.
    """
    obs = np.asarray(observation, dtype=np.float32).copy()
    obs[..., 0, 1] = 0.0
    obs[..., 0, 2] -= road_centre_m
    obs /= _SCALE
    if not use_intention:
        obs[..., 7:10] = 0.0
    return obs


def flatten_observation(observation: np.ndarray, **kwargs: object) -> torch.Tensor:
    """:func:`scale_observation`, flattened to ``(..., (1 + K) · 10)`` as a tensor."""
    obs = scale_observation(observation, **kwargs)  # type: ignore[arg-type]
    return torch.from_numpy(obs.reshape(*obs.shape[:-2], -1))
