"""highway-env's lateral controller and vehicle constants, on arrays.

* :func:`steering_control` — ``ControlledVehicle.steering_control`` (lateral position →
  lateral speed → heading → steering cascade, gains ``KP_LATERAL``, ``KP_HEADING``, pursuit
  time ``TAU_PURSUIT``), with the optional heading-reference offset of socialrow's agents
  (``AgentVehicle.offset_steering_control``): its arithmetic in compiled loops, its
  ``arcsin``/``arctan``/``tan`` NumPy's (see :mod:`.kernels` for why);
* :func:`on_road` — ``lane.on_lane`` of the occupied lane;
* the scalar helpers the kernels share (``not_zero``, NumPy's ``minimum``/``maximum``).

The kinematic bicycle model (``Vehicle.step`` with ``Vehicle.clip_actions``: slip angle
``β = atan(tan(δ)/2)``, ``ẋ = v cos(ψ + β)``, ``ẏ = v sin(ψ + β)``, ``ψ̇ = v sin β / (l/2)``,
``v̇ = a``; a crashed vehicle steers 0 and brakes with ``a = −v``; speeds held inside
``[MIN_SPEED, MAX_SPEED]``; a pending impact added to the position marks the vehicle crashed)
and the closest lane (``RoadNetwork.get_closest_lane_index``: distance plus heading
difference, first minimum) are :func:`.kernels.advance`.

The road is highway-env's straight road along +x (lane heading 0), see
:mod:`socialrow.envs.vectorized.state`.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from numba import njit

from socialrow.envs.vectorized.idm import NOT_ZERO_EPS
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

LENGTH_M = float(Vehicle.LENGTH)
"""Vehicle length [m] (every vehicle, agents included)."""
WIDTH_M = float(Vehicle.WIDTH)
"""Vehicle width [m]."""
MAX_SPEED_MPS = float(Vehicle.MAX_SPEED)
MIN_SPEED_MPS = float(Vehicle.MIN_SPEED)
KP_LATERAL = float(ControlledVehicle.KP_LATERAL)
"""[1/s]."""
KP_HEADING = float(ControlledVehicle.KP_HEADING)
"""[1/s]."""
TAU_PURSUIT = float(ControlledVehicle.TAU_PURSUIT)
"""[s]."""
MAX_STEERING_ANGLE = float(ControlledVehicle.MAX_STEERING_ANGLE)
"""[rad]."""
LANE_HEADING = 0.0
"""Heading of every lane of the straight road [rad]."""


@njit(cache=True)
def _not_zero(v: float) -> float:
    if abs(v) > NOT_ZERO_EPS:
        return v
    return NOT_ZERO_EPS if v >= 0 else -NOT_ZERO_EPS


@njit(cache=True)
def _minimum(a: float, b: float) -> float:
    """``np.minimum`` (NaN propagates)."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@njit(cache=True)
def _maximum(a: float, b: float) -> float:
    """``np.maximum`` (NaN propagates)."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@njit(cache=True)
def _steering_lateral(
    y: FloatArray,
    speed: FloatArray,
    target_lane: IntArray,
    lane_width: float,
) -> FloatArray:
    """``steering_control``'s first ``arcsin`` argument: the lateral speed command
    ``−KP_LATERAL · lateral`` over ``not_zero(v)``, clipped to [−1, 1]."""
    out = np.empty(y.size)
    for i in range(y.size):
        lateral = y[i] - target_lane[i] * lane_width
        command = -KP_LATERAL * lateral
        out[i] = _minimum(_maximum(command / _not_zero(speed[i]), -1.0), 1.0)
    return out


@njit(cache=True)
def _steering_heading(
    heading_command: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    offset: FloatArray,
) -> FloatArray:
    """``steering_control``'s second ``arcsin`` argument from the first one's result: the
    heading reference (clipped to ±π/4, plus the agents' offset), the heading-rate command,
    and ``(l/2)/not_zero(v) · rate`` clipped to [−1, 1]."""
    out = np.empty(heading.size)
    quarter = np.pi / 4
    for i in range(heading.size):
        reference = 0.0 + _minimum(_maximum(heading_command[i], -quarter), quarter)
        reference = reference + offset[i]
        error = reference - heading[i]
        rate = KP_HEADING * (((error + np.pi) % (2 * np.pi)) - np.pi)
        out[i] = _minimum(_maximum((LENGTH_M / 2) / _not_zero(speed[i]) * rate, -1.0), 1.0)
    return out


def steering_control(
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_lane: IntArray,
    lane_width_m: float,
    heading_offset_rad: FloatArray | float = 0.0,
) -> FloatArray:
    """Steering angle that brings each vehicle onto its target lane's centre line [rad].

    Args:
        y: ``(…)`` centre y [m].
        heading: heading [rad].
        speed: speed [m/s].
        target_lane: target lane index (centre at ``lane · lane_width_m``).
        lane_width_m: lane width [m].
        heading_offset_rad: added to the heading reference (agents); 0 gives exactly
            ``ControlledVehicle.steering_control``.

    Returns:
        Steering angle [rad], clipped to ±``MAX_STEERING_ANGLE``.
    """
    # the arithmetic in compiled loops, the trigonometry NumPy's (see .kernels)
    shape = np.shape(y)
    flat_y, flat_heading, flat_speed = (
        np.ravel(np.asarray(a, np.float64)) for a in (y, heading, speed)
    )
    if isinstance(heading_offset_rad, np.ndarray) and heading_offset_rad.shape == flat_y.shape:
        offset = heading_offset_rad  # the engine's flat per-vehicle offsets: no broadcast
    else:
        offset = np.broadcast_to(np.asarray(heading_offset_rad, np.float64), shape).ravel()
    target = np.ravel(np.asarray(target_lane, np.int64))
    steering_angle = steering_angles(flat_y, flat_heading, flat_speed, target, lane_width_m, offset)
    out: FloatArray = np.minimum(
        np.maximum(steering_angle, -MAX_STEERING_ANGLE), MAX_STEERING_ANGLE
    ).reshape(shape)
    return out


def steering_angles(
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_lane: IntArray,
    lane_width_m: float,
    heading_offset_rad: FloatArray,
) -> FloatArray:
    """:func:`steering_control` before its clip to ±``MAX_STEERING_ANGLE``, on flat float64
    arrays of one shape (``target_lane`` int64) without its conversions: the engine's step
    calls it every step on its own arrays [m, rad, m/s; rad]."""
    heading_command = np.arcsin(_steering_lateral(y, speed, target_lane, lane_width_m))
    slip_angle = np.arcsin(_steering_heading(heading_command, heading, speed, heading_offset_rad))
    out: FloatArray = np.arctan(2 * np.tan(slip_angle))
    return out


def on_road(
    x: FloatArray, y: FloatArray, lane: IntArray, lane_width_m: float, lane_length_m: float
) -> BoolArray:
    """``vehicle.on_road``: ``lane.on_lane(position)`` of the occupied lane (no margin)."""
    lateral = y - lane * lane_width_m
    out: BoolArray = (np.abs(lateral) <= lane_width_m / 2) & (
        (-AbstractLane.VEHICLE_LENGTH <= x) & (x < lane_length_m + AbstractLane.VEHICLE_LENGTH)
    )
    return out
