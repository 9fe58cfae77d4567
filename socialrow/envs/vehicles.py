"""The controlled vehicle and its hierarchical action (paper §III-B).

An agent's action is ``{"maneuver": m, "control": [steering_offset, acceleration]}``:

* ``maneuver`` ∈ {0 = left lane change, 1 = keep lane, 2 = right lane change} sets the
  *target lane* of highway-env's lateral controller (``ControlledVehicle.steering_control``):
  0 targets the lane left of the lane the vehicle occupies now (lane id − 1), 2 the lane to its
  right (lane id + 1), 1 keeps the current target (a lane change in progress completes, no new
  one starts). A request for a lane that does not exist, or is not reachable, is ignored.
  Holding 0 or 2 is idempotent until the vehicle has entered the new lane; holding it longer
  starts the next change. Lane ids follow highway-env: lane 0 is the leftmost.
* ``control[0]`` ∈ [-0.5, 0.5] rad is a heading offset added to the controller's heading
  reference (the lane's heading plus the lateral-position correction). A constant offset δ
  settles the vehicle ``v·sin δ / KP_LATERAL`` metres beside its target lane's centre (4.3 m at
  15 m/s and 0.5 rad — off the road from an outer lane); small offsets nudge it within the lane.
* ``control[1]`` ∈ [-5, 5] m/s² is the longitudinal acceleration command, applied directly.

The vehicle then moves with highway-env's kinematic bicycle model (``Vehicle.step``).
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

MANEUVER_LEFT, MANEUVER_KEEP, MANEUVER_RIGHT = 0, 1, 2
MANEUVERS: tuple[str, ...] = ("left", "keep", "right")
STEERING_BOUND_RAD = 0.5
"""Bound of the heading offset [rad]."""
ACCELERATION_BOUND_MPS2 = 5.0
"""Bound of the acceleration command [m/s²]."""


class AgentVehicle(ControlledVehicle):
    """A highway-env ``ControlledVehicle`` driven by the hierarchical action."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)
        self.maneuver = MANEUVER_KEEP
        self.steering_offset_rad = 0.0
        self.acceleration_mps2 = 0.0

    def command(self, maneuver: int, steering_offset_rad: float, acceleration_mps2: float) -> None:
        """Store the agent's decision; it takes effect at the next ``act()`` of the road."""
        self.maneuver = int(maneuver)
        self.steering_offset_rad = min(
            max(float(steering_offset_rad), -STEERING_BOUND_RAD), STEERING_BOUND_RAD
        )
        self.acceleration_mps2 = min(
            max(float(acceleration_mps2), -ACCELERATION_BOUND_MPS2), ACCELERATION_BOUND_MPS2
        )

    def act(self, action: dict | str | None = None) -> None:
        """Turn the stored decision into highway-env's low-level ``steering``/``acceleration``."""
        if self.crashed:
            Vehicle.act(self, {"steering": 0.0, "acceleration": 0.0})
            return
        self.follow_road()
        if self.maneuver != MANEUVER_KEEP:
            _from, _to, lane_id = self.lane_index
            target_id = lane_id + (-1 if self.maneuver == MANEUVER_LEFT else 1)
            lanes = self.road.network.graph[_from][_to]
            if 0 <= target_id < len(lanes):
                target = (_from, _to, target_id)
                if self.road.network.get_lane(target).is_reachable_from(self.position):
                    self.target_lane_index = target
        steering = self.offset_steering_control(self.target_lane_index, self.steering_offset_rad)
        Vehicle.act(self, {"steering": steering, "acceleration": self.acceleration_mps2})

    def offset_steering_control(self, target_lane_index: tuple, heading_offset_rad: float) -> float:
        """highway-env's ``ControlledVehicle.steering_control`` with a heading-reference offset.

        The same cascade (lateral position → lateral speed → heading → steering), written out
        because highway-env offers no hook between its heading reference and heading control;
        with a zero offset it returns exactly what ``steering_control`` returns.
        """
        lane = self.road.network.get_lane(target_lane_index)
        long, lat = lane.local_coordinates(self.position)
        future_heading = lane.heading_at(long + self.speed * self.TAU_PURSUIT)
        lateral_speed_command = -self.KP_LATERAL * lat
        heading_command = np.arcsin(
            np.clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1)
        )
        heading_ref = (
            future_heading + np.clip(heading_command, -np.pi / 4, np.pi / 4) + heading_offset_rad
        )
        heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip_angle = np.arcsin(
            np.clip(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1)
        )
        steering_angle = np.arctan(2 * np.tan(slip_angle))
        return float(np.clip(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))

    @property
    def lane_change_in_progress(self) -> bool:
        """Whether the target lane differs from the lane the vehicle occupies."""
        return bool(self.target_lane_index != self.lane_index)


def clip_control(control: np.ndarray) -> np.ndarray:
    """Clip a ``[steering_offset, acceleration]`` pair to the action bounds."""
    low = np.array([-STEERING_BOUND_RAD, -ACCELERATION_BOUND_MPS2])
    return np.clip(np.asarray(control, dtype=np.float64), low, -low)
