"""highway-env's lateral controller and kinematic bicycle model, on arrays.

* :func:`steering_control` — ``ControlledVehicle.steering_control`` (lateral position →
  lateral speed → heading → steering cascade, gains ``KP_LATERAL``, ``KP_HEADING``, pursuit
  time ``TAU_PURSUIT``), with the optional heading-reference offset of socialrow's agents
  (``AgentVehicle.offset_steering_control``);
* :func:`bicycle_step` — ``Vehicle.step`` with ``Vehicle.clip_actions``: slip angle
  ``β = atan(tan(δ)/2)``, ``ẋ = v cos(ψ + β)``, ``ẏ = v sin(ψ + β)``, ``ψ̇ = v sin β / (l/2)``,
  ``v̇ = a``; a crashed vehicle steers 0 and brakes with ``a = −v``; speeds are held inside
  ``[MIN_SPEED, MAX_SPEED]``; a pending collision impact is added to the position and marks
  the vehicle crashed;
* :func:`closest_lane` — ``RoadNetwork.get_closest_lane_index`` (distance plus heading
  difference) and :func:`on_road` — ``lane.on_lane`` of the occupied lane.

The road is highway-env's straight road along +x (lane heading 0), see
:mod:`socialrow.envs.vectorized.state`. Vectorized over any shape.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.vectorized.idm import not_zero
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


def _clip(x: FloatArray, low: float, high: float) -> FloatArray:
    """``np.clip`` without its Python-level dispatch (the same values)."""
    out: FloatArray = np.minimum(np.maximum(x, low), high)
    return out


def wrap_to_pi(angle: FloatArray) -> FloatArray:
    """``highway_env.utils.wrap_to_pi``: angle into [−π, π)."""
    out: FloatArray = ((angle + np.pi) % (2 * np.pi)) - np.pi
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
    lateral = y - target_lane * lane_width_m
    lateral_speed_command = -KP_LATERAL * lateral
    heading_command = np.arcsin(_clip(lateral_speed_command / not_zero(speed), -1, 1))
    heading_ref = LANE_HEADING + _clip(heading_command, -np.pi / 4, np.pi / 4)
    heading_ref = heading_ref + heading_offset_rad
    heading_rate_command = KP_HEADING * wrap_to_pi(heading_ref - heading)
    slip_angle = np.arcsin(_clip(LENGTH_M / 2 / not_zero(speed) * heading_rate_command, -1, 1))
    steering_angle = np.arctan(2 * np.tan(slip_angle))
    out: FloatArray = _clip(steering_angle, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)
    return out


def bicycle_step(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    steering: FloatArray,
    acceleration: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    dt_s: float,
    min_speed_mps: FloatArray | float = MIN_SPEED_MPS,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
    """One ``Vehicle.step(dt)`` of every vehicle.

    Args:
        x, y: centre [m].
        heading: [rad].
        speed: [m/s].
        steering: front-wheel angle command δ [rad].
        acceleration: acceleration command [m/s²].
        crashed: ``crashed`` flags before the step.
        impact: ``(…, 2)`` pending collision displacement [m].
        has_impact: whether it is pending.
        dt_s: step [s].
        min_speed_mps: ``MIN_SPEED`` of each vehicle's class [m/s] (socialrow's agents: 0).

    Returns:
        ``(x, y, heading, speed, crashed)`` after the step.
    """
    # Vehicle.clip_actions
    steering = np.where(crashed, 0.0, steering)
    acceleration = np.where(crashed, -1.0 * speed, acceleration)
    acceleration = np.where(
        speed > MAX_SPEED_MPS,
        np.minimum(acceleration, 1.0 * (MAX_SPEED_MPS - speed)),
        np.where(
            speed < min_speed_mps,
            np.maximum(acceleration, 1.0 * (min_speed_mps - speed)),
            acceleration,
        ),
    )
    beta = np.arctan(1 / 2 * np.tan(steering))
    x_new = x + speed * np.cos(heading + beta) * dt_s
    y_new = y + speed * np.sin(heading + beta) * dt_s
    x_new = np.where(has_impact, x_new + impact[..., 0], x_new)
    y_new = np.where(has_impact, y_new + impact[..., 1], y_new)
    crashed_new: BoolArray = crashed | has_impact
    heading_new = heading + speed * np.sin(beta) / (LENGTH_M / 2) * dt_s
    speed_new = speed + acceleration * dt_s
    return x_new, y_new, heading_new, speed_new, crashed_new


def closest_lane(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    lanes_count: int,
    lane_width_m: float,
    lane_length_m: float,
) -> IntArray:
    """``RoadNetwork.get_closest_lane_index(position, heading)``'s lane id.

    The distance of lane l is ``|lateral| + max(s − length, 0) + max(−s, 0) + |wrap(ψ − 0)|``;
    the first lane with the smallest distance wins (``np.argmin``).
    """
    # the terms shared by all lanes, then lane by lane (a strict '<' keeps the first minimum,
    # as np.argmin; NumPy's argmin over a short trailing axis is slow)
    past_end, before_start = np.maximum(x - lane_length_m, 0), np.maximum(0 - x, 0)
    angle = 1.0 * np.abs(wrap_to_pi(heading - LANE_HEADING))
    best = np.zeros(np.shape(x), dtype=np.int64)
    best_distance = np.abs(y - 0 * lane_width_m) + past_end + before_start + angle
    for lane in range(1, lanes_count):
        distance = np.abs(y - lane * lane_width_m) + past_end + before_start + angle
        closer = distance < best_distance
        best = np.where(closer, lane, best)
        best_distance = np.where(closer, distance, best_distance)
    return best


def on_road(
    x: FloatArray, y: FloatArray, lane: IntArray, lane_width_m: float, lane_length_m: float
) -> BoolArray:
    """``vehicle.on_road``: ``lane.on_lane(position)`` of the occupied lane (no margin)."""
    lateral = y - lane * lane_width_m
    out: BoolArray = (np.abs(lateral) <= lane_width_m / 2) & (
        (-AbstractLane.VEHICLE_LENGTH <= x) & (x < lane_length_m + AbstractLane.VEHICLE_LENGTH)
    )
    return out
