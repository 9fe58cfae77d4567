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

Version ``"lanes"`` (the default of networks trained since the lane-structured inputs; old
checkpoints read ``"table1"``) appends :func:`lane_features`: for the lane on the left, the
ego's lane and the lane on the right, the gap to the nearest vehicle ahead and behind, their
closing speeds and the inverse time to collision with the one ahead, plus whether the left and
right lanes exist. The same facts are in the rows, but a row's meaning there depends on how
many vehicles are nearer; DDQN with the rows alone still rear-ended slower leaders at 7 m/s
closing speed and changed lanes into cars beside it in 8 of 8 diagnostic episodes.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch

Features = Literal["table1", "lanes"]
"""Network-input versions: the scaled Table I rows, or those plus :func:`lane_features`."""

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


LANE_WIDTH_M = 4.0
"""Lane width of the roads the shipped networks drive [m] (``EnvConfig.lane_width_m``)."""
LANES_COUNT = 4
"""Lanes of the roads the shipped networks drive (``EnvConfig.lanes_count``)."""
VEHICLE_LENGTH_M = 5.0
"""highway-env's vehicle length, for bumper-to-bumper gaps [m]."""
GAP_CAP_M = 100.0
"""Gap given for a lane with nobody observed ahead (behind) [m] (the observation range)."""
INVERSE_TTC_CAP_PER_S = 2.0
"""Inverse time to collision is clipped here [1/s] (TTC 0.5 s)."""
N_LANE_FEATURES = 17
"""Length of :func:`lane_features`: 3 lanes × 5 values, then 2 lane-exists flags."""


def lane_features(
    observation: np.ndarray,
    lanes_count: int = LANES_COUNT,
    lane_width_m: float = LANE_WIDTH_M,
) -> np.ndarray:
    """Lane-structured summary of one observation or a batch ``(..., 1 + K, 10)``.

    For the lanes at offsets −1 (left, lower lane index), 0 and +1 from the ego's: the
    centre-to-centre gap to the nearest observed vehicle ahead / 50 m, its closing speed
    (ego minus its vx) / 20 m/s, the inverse TTC to it (closing speed over the bumper gap,
    in [0, 2] 1/s), the gap to the nearest vehicle behind / 50 m and its closing speed (its vx
    minus the ego's) / 20 m/s; then 1.0 where the left and the right lane exist. A vehicle
    counts in a lane when its lateral offset lies within 0.75 lane widths of that lane's
    centre, so one that is changing lanes counts in both. An empty lane reads gap 2.0 (100 m),
    closing speed 0; a lane that does not exist reads gaps 0.

    Args:
        observation: raw observations (rows after the first: positions relative to the ego).
        lanes_count: lanes of the road.
        lane_width_m: lane width [m]; the ego's lane is ``round(y / lane_width_m)``.

    Returns:
        float32 array ``(..., 17)``.
    """
    obs = np.asarray(observation, dtype=np.float32)
    ego = obs[..., 0, :]
    others = obs[..., 1:, :]
    present = others[..., 0] > 0.5
    dx = others[..., 1]
    dy = others[..., 2]
    dv = others[..., 3] - ego[..., 3, None]  # their vx minus the ego's [m/s]
    lane = np.rint(ego[..., 2] / lane_width_m)
    exists = {-1: lane > 0, 0: np.ones_like(lane, dtype=bool), 1: lane < lanes_count - 1}
    columns: list[np.ndarray] = []
    for offset in (-1, 0, 1):
        in_lane = present & (np.abs(dy - offset * lane_width_m) < 0.75 * lane_width_m)
        for ahead in (True, False):
            side = in_lane & ((dx > 0) if ahead else (dx <= 0))
            distance = np.where(side, np.abs(dx), np.inf)
            nearest = np.argmin(distance, axis=-1)[..., None]
            gap = np.take_along_axis(distance, nearest, -1)[..., 0]
            seen = np.isfinite(gap)
            closing = np.take_along_axis(dv, nearest, -1)[..., 0] * (-1.0 if ahead else 1.0)
            closing = np.where(seen, closing, 0.0)
            gap = np.where(seen, gap, GAP_CAP_M)
            gap = np.where(exists[offset], gap, 0.0)
            columns.append(np.asarray(gap / POSITION_SCALE_M))
            columns.append(np.asarray(closing / VELOCITY_SCALE_MPS))
            if ahead:
                bumper = np.maximum(gap - VEHICLE_LENGTH_M, 0.1)
                inverse_ttc = np.clip(closing / bumper, 0.0, INVERSE_TTC_CAP_PER_S)
                columns.append(np.where(seen & exists[offset], inverse_ttc, 0.0))
    columns.append(exists[-1].astype(np.float32))
    columns.append(exists[1].astype(np.float32))
    return np.stack(columns, axis=-1).astype(np.float32)


def network_inputs(
    observation: np.ndarray,
    features: Features = "lanes",
    use_intention: bool = True,
) -> torch.Tensor:
    """Flat network inputs of one observation or a batch: ``(..., D)`` float32 tensor.

    ``"table1"`` is :func:`flatten_observation`; ``"lanes"`` appends :func:`lane_features`
    (D = (1 + K) · 10 + 17).
    """
    flat = flatten_observation(observation, use_intention=use_intention)
    if features == "table1":
        return flat
    if features != "lanes":
        raise ValueError(f"unknown network-input version {features!r}; use 'table1' or 'lanes'")
    extra = torch.from_numpy(lane_features(observation))
    return torch.cat([flat, extra], dim=-1)


def input_dim(observation_shape: tuple[int, ...], features: Features) -> int:
    """Length D of :func:`network_inputs` for raw observations of ``observation_shape``."""
    flat = int(np.prod(observation_shape))
    return flat + (N_LANE_FEATURES if features == "lanes" else 0)
