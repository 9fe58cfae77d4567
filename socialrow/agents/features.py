"""Turning the Table I observation into network inputs, shared by every learned agent.

The observation (see :mod:`socialrow.envs.observation`) is ``(1 + K, 10)``: presence, x, y,
vx, vy, ax, ay and three intention probabilities per row. Networks get it scaled to O(1):
longitudinal positions by 50 m, **lateral positions by the lane width** and lateral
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

**The road.** Inputs are built for a :class:`RoadGeometry` (lane count and width): agents read
it from every ``info`` (``lanes_count``, ``lane_width_m``, see :meth:`RoadGeometry.from_info`).
Lateral positions are divided by the road's lane width and the ego's is taken from the road's
centre line ``(lanes_count − 1) · lane_width / 2``; :func:`lane_features` finds the ego's lane
and its neighbours with the road's width and count. On :data:`TRAINED_ROAD` (4 lanes of 4 m,
``EnvConfig``'s default, on which every shipped network was trained) the inputs are exactly
those the networks were trained on.

A network trained on one road may be given another (:func:`check_road`):

* ``"lanes"`` — everything is in lane units and lane-relative, and the left/right-lane-exists
  flags say where the road ends, so the inputs are built correctly for any lane count and
  width: the agent drives (a network that only saw 4 lanes sees its ego position relative to
  the centre at other values, e.g. −1, 0, 1 lanes on a 3-lane road).
* ``"table1"`` — the only clue to where the road ends is the ego's position relative to the
  centre of the trained road (−1.5 … 1.5 lanes on 4 lanes): any other lane width is fine (the
  inputs are in lanes), another lane count is refused with :class:`RoadMismatchError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from socialrow.agents.registry import AgentLoadError

Features = Literal["table1", "lanes"]
"""Network-input versions: the scaled Table I rows, or those plus :func:`lane_features`."""

POSITION_SCALE_M = 50.0
"""Longitudinal positions are divided by this [m] (lateral ones by the road's lane width)."""
VELOCITY_SCALE_MPS = 20.0
"""Longitudinal velocities are divided by this [m/s]."""
LATERAL_VELOCITY_SCALE_MPS = 5.0
"""Lateral velocities are divided by this [m/s] (≈ the peak of a lane change at 15 m/s)."""
ACCELERATION_SCALE_MPS2 = 5.0
"""Accelerations are divided by this [m/s²]."""

_LATERAL = 2
"""Column of the lateral position y."""
_SCALE = np.array(
    [
        1.0,
        POSITION_SCALE_M,
        np.nan,  # the road's lane width, see _scale_of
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


@dataclass(frozen=True)
class RoadGeometry:
    """The lanes of a straight road, as the inputs need them (lane k's centre at ``k · width``)."""

    lanes_count: int
    """Number of lanes (lane 0 leftmost, the lowest y)."""
    lane_width_m: float
    """Width of every lane [m]."""

    def __post_init__(self) -> None:
        if self.lanes_count < 1 or not 0 < self.lane_width_m < float("inf"):
            raise ValueError(
                f"a road needs at least one lane of positive width, got "
                f"{self.lanes_count} lanes of {self.lane_width_m} m"
            )

    @property
    def centre_m(self) -> float:
        """Lateral position of the road's centre line [m]: ``(lanes_count − 1) · width / 2``."""
        return (self.lanes_count - 1) * self.lane_width_m / 2

    @classmethod
    def from_info(cls, info: Mapping[str, Any]) -> RoadGeometry:
        """The road of an env's ``infos[agent]`` (its ``lanes_count`` and ``lane_width_m``;
        a key that is missing reads as :data:`TRAINED_ROAD`'s)."""
        lanes = info.get("lanes_count")
        width = info.get("lane_width_m")
        if lanes is None and width is None:
            return TRAINED_ROAD
        return cls(
            TRAINED_ROAD.lanes_count if lanes is None else int(lanes),
            TRAINED_ROAD.lane_width_m if width is None else float(width),
        )

    @classmethod
    def from_config(cls, config: Any) -> RoadGeometry:
        """The road of an ``EnvConfig`` (anything with ``lanes_count`` and ``lane_width_m``)."""
        return cls(int(config.lanes_count), float(config.lane_width_m))

    def describe(self) -> str:
        """E.g. ``"3 lanes of 3.5 m"``."""
        return f"{self.lanes_count} lanes of {self.lane_width_m:g} m"


TRAINED_ROAD = RoadGeometry(lanes_count=4, lane_width_m=4.0)
"""The road every shipped network was trained on: 4 lanes of 4 m, ``EnvConfig``'s default
(the training configurations have no road options)."""


class RoadMismatchError(AgentLoadError):
    """A network whose inputs cannot be built for the road it is given (one-line message).

    An :class:`~socialrow.agents.AgentLoadError` (so a ``ValueError``), so that whoever runs
    agents (``socialrow evaluate``) reports it like an agent that cannot be built.
    """


def check_road(
    features: Features, road: RoadGeometry, trained: RoadGeometry = TRAINED_ROAD
) -> None:
    """Whether a network trained on ``trained`` with input version ``features`` can drive ``road``.

    Raises:
        RoadMismatchError: for ``"table1"`` inputs on a road of another lane count (see the
            module docstring); ``"lanes"`` inputs can be built for any road.
    """
    if features == "table1" and road.lanes_count != trained.lanes_count:
        raise RoadMismatchError(
            f"this network (inputs 'table1') was trained on {trained.describe()} and cannot "
            f"drive {road.describe()}: its lateral inputs are positions on the trained road; "
            f"use a network with 'lanes' inputs or one trained on {road.lanes_count} lanes"
        )


def check_scenario(trained_scenario: str, scenario: str) -> None:
    """Whether a network trained on ``trained_scenario`` may drive ``scenario``.

    Raises:
        RoadMismatchError: on another scenario (one line saying why).
    """
    if scenario != trained_scenario:
        raise RoadMismatchError(
            f"this network was trained on the {trained_scenario} scenario and cannot drive "
            f"{scenario!r}: its inputs are positions and motions on the trained road "
            f"(train one with --scenario {scenario})"
        )


def road_from_info(
    info: Mapping[str, Any], features: Features, trained_scenario: str = "highway"
) -> RoadGeometry:
    """The road of ``info`` (:meth:`RoadGeometry.from_info`), once :func:`check_road` has
    accepted it for a network with ``features`` inputs trained on :data:`TRAINED_ROAD`.

    Raises:
        RoadMismatchError: the network cannot drive that road (another lane count for
            ``table1`` inputs, or another scenario than ``trained_scenario``).
    """
    from socialrow.envs.scenarios import SCENARIOS

    check_scenario(trained_scenario, SCENARIOS[int(info.get("scenario_index", 0))])
    road = RoadGeometry.from_info(info)
    check_road(features, road)
    return road


def _scale_of(road: RoadGeometry) -> np.ndarray:
    """The per-column divisors ``(10,)`` float32 of :func:`scale_observation` on ``road``."""
    scale = _SCALE.copy()
    scale[_LATERAL] = road.lane_width_m
    return scale


def scale_observation(
    observation: np.ndarray, road: RoadGeometry = TRAINED_ROAD, use_intention: bool = True
) -> np.ndarray:
    """Scale one observation or a batch ``(..., 1 + K, 10)`` to network inputs.

    Args:
        observation: raw observations.
        road: the road they were observed on: lateral positions are divided by its lane width
            and the ego's is taken from its centre line :attr:`RoadGeometry.centre_m`.
        use_intention: keep the intention slots; False zeroes them (the ``-S`` ablations).

    Returns:
        float32 array of the same shape.
    """
    obs = np.asarray(observation, dtype=np.float32).copy()
    obs[..., 0, 1] = 0.0
    obs[..., 0, _LATERAL] -= road.centre_m
    obs /= _scale_of(road)
    if not use_intention:
        obs[..., 7:10] = 0.0
    return obs


def flatten_observation(
    observation: np.ndarray, road: RoadGeometry = TRAINED_ROAD, use_intention: bool = True
) -> torch.Tensor:
    """:func:`scale_observation`, flattened to ``(..., (1 + K) · 10)`` as a tensor."""
    obs = scale_observation(observation, road, use_intention)
    return torch.from_numpy(obs.reshape(*obs.shape[:-2], -1))


VEHICLE_LENGTH_M = 5.0
"""highway-env's vehicle length, for bumper-to-bumper gaps [m]."""
GAP_CAP_M = 100.0
"""Gap given for a lane with nobody observed ahead (behind) [m] (the observation range)."""
INVERSE_TTC_CAP_PER_S = 2.0
"""Inverse time to collision is clipped here [1/s] (TTC 0.5 s)."""
N_LANE_FEATURES = 17
"""Length of :func:`lane_features`: 3 lanes × 5 values, then 2 lane-exists flags."""


def lane_features(observation: np.ndarray, road: RoadGeometry = TRAINED_ROAD) -> np.ndarray:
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
        road: the road they were observed on; the ego's lane is ``round(y / lane_width_m)``.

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
    lanes_count, lane_width_m = road.lanes_count, road.lane_width_m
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
    road: RoadGeometry = TRAINED_ROAD,
) -> torch.Tensor:
    """Flat network inputs of one observation or a batch: ``(..., D)`` float32 tensor.

    ``"table1"`` is :func:`flatten_observation`; ``"lanes"`` appends :func:`lane_features`
    (D = (1 + K) · 10 + 17). ``road`` is the road the observations were made on (see the
    module docstring; :func:`check_road` says whether a network can use inputs built for it).
    """
    if features not in ("table1", "lanes"):
        raise ValueError(f"unknown network-input version {features!r}; use 'table1' or 'lanes'")
    flat = flatten_observation(observation, road, use_intention)
    if features == "table1":
        return flat
    extra = torch.from_numpy(lane_features(observation, road))
    return torch.cat([flat, extra], dim=-1)


def input_dim(observation_shape: tuple[int, ...], features: Features) -> int:
    """Length D of :func:`network_inputs` for raw observations of ``observation_shape``."""
    flat = int(np.prod(observation_shape))
    return flat + (N_LANE_FEATURES if features == "lanes" else 0)
