"""The controlled vehicle and its hierarchical action (paper §III-B).

An agent's action is ``{"maneuver": m, "control": [steering_offset, acceleration]}``:

* ``maneuver`` ∈ {0 = left lane change, 1 = keep lane, 2 = right lane change} is the upper-level
  decision. It sets the *target lane* of highway-env's lateral controller
  (``ControlledVehicle.steering_control``): 0 targets the lane left of the lane the vehicle
  occupies (lane id − 1), 2 the lane to its right (lane id + 1), 1 keeps the current target.
  **A lane change, once started, is committed**: further left/right requests are ignored until
  it is complete, i.e. until the vehicle occupies its target lane (``lane_index ==
  target_lane_index``) *and* has stopped moving toward that lane's centre (its lateral speed
  toward the centre is at most ``LANE_CHANGE_APPROACH_MPS``: it has settled on the centre, or
  beside it where a heading offset holds it, or it has stopped). Every accepted request thus
  moves the vehicle exactly one lane over (≈ 2 s at 15 m/s), and a policy that alternates left
  and right — as ε-greedy exploration over the discrete baselines' actions or noise on TD3's
  maneuver scores does — gets at most one lane change per completed maneuver, instead of
  swinging the target between lane − 1 and lane + 1 at 10 Hz (bang-bang steering, weaving,
  crashes). A request for a lane that does not exist, or is not reachable, is ignored. Lane
  ids follow highway-env: lane 0 is the leftmost.
* ``control[0]`` ∈ [-0.5, 0.5] rad is a heading offset added to the controller's heading
  reference (the lane's heading plus the lateral-position correction). A constant offset δ
  settles the vehicle ``v·sin δ / KP_LATERAL`` metres beside its target lane's centre (4.3 m at
  15 m/s and 0.5 rad — off the road from an outer lane); small offsets nudge it within the lane.
* ``control[1]`` ∈ [-5, 5] m/s² is the longitudinal acceleration command, applied directly,
  except that braking is limited so that the speed never goes below 0: a vehicle on a highway
  stops, it does not reverse (highway-env's ``Vehicle.MIN_SPEED`` is −40 m/s; a reversing car
  also inverts the lateral controller's steering, which spins it). A command of −5 m/s² at
  0.3 m/s therefore brakes at −3 m/s² for one 0.1 s step and then holds the car at rest.

The vehicle then moves with highway-env's kinematic bicycle model (``Vehicle.step``).

Low speed. The lateral controller asks for a lateral speed ``KP_LATERAL · offset`` whatever the
speed, so below ≈ 9.4 m/s its ``arcsin(lateral speed / speed)`` saturates and a lane change
points the car up to the π/4 clip off the lane's heading. That does not make it yaw violently:
the bicycle model's yaw rate is at most ``0.26 · speed`` rad/s at full lock, so a change at 2 m/s
peaks at 0.5 rad/s and one that starts at 0.5 m/s and accelerates at 5 m/s² at 1.0 rad/s — both
below the 2.3 rad/s with which the controller starts an ordinary change at 15 m/s. The violent
yaw came from negative speeds, which invert the controller's steering; they are gone, so the
controller is left as highway-env's (with a zero heading offset it steers exactly like
``ControlledVehicle.steering_control``).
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
LANE_CHANGE_APPROACH_MPS = 0.25
"""A lane change is complete once the vehicle is in its target lane and moves toward the lane's
centre at most this fast [m/s] (with no heading offset: within ≈ 0.15 m of the centre)."""


class AgentVehicle(ControlledVehicle):
    """A highway-env ``ControlledVehicle`` driven by the hierarchical action."""

    speed: float
    MIN_SPEED = 0.0
    """Lowest speed [m/s]: braking stops the vehicle, it never reverses (see :meth:`step`)."""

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
        if self.maneuver != MANEUVER_KEEP and not self.lane_change_in_progress:
            _from, _to, lane_id = self.lane_index
            target_id = lane_id + (-1 if self.maneuver == MANEUVER_LEFT else 1)
            lanes = self.road.network.graph[_from][_to]
            if 0 <= target_id < len(lanes):
                target = (_from, _to, target_id)
                if self.road.network.get_lane(target).is_reachable_from(self.position):
                    self.target_lane_index = target
        steering = self.offset_steering_control(self.target_lane_index, self.steering_offset_rad)
        Vehicle.act(self, {"steering": steering, "acceleration": self.acceleration_mps2})

    def step(self, dt: float) -> None:
        """highway-env's ``Vehicle.step`` with braking limited so that the speed stays ≥ 0.

        Args:
            dt: integration step [s].
        """
        speed_mps = self.speed
        if not self.crashed:  # a crashed vehicle's clip_actions brakes it to rest by itself
            floor_mps2 = -speed_mps / dt  # reaches exactly 0 by the end of this step
            self.action["acceleration"] = max(float(self.action["acceleration"]), floor_mps2)
        super().step(dt)
        if self.speed < 0.0:  # speed + (−speed/dt)·dt may round to −1e-17
            self.speed = 0.0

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
        """Whether a lane change is under way (committed: left/right requests are ignored).

        True while the vehicle does not occupy its target lane, and, once it does, while it
        still moves toward the lane's centre faster than ``LANE_CHANGE_APPROACH_MPS``.
        """
        if self.target_lane_index != self.lane_index:
            return True
        lane = self.road.network.get_lane(self.target_lane_index)
        long, lat = lane.local_coordinates(self.position)
        lateral_speed = self.speed * np.sin(self.heading - lane.heading_at(long))
        approach_mps = -lateral_speed if lat > 0 else lateral_speed
        return bool(approach_mps > LANE_CHANGE_APPROACH_MPS)


def clip_control(control: np.ndarray) -> np.ndarray:
    """Clip a ``[steering_offset, acceleration]`` pair to the action bounds."""
    low = np.array([-STEERING_BOUND_RAD, -ACCELERATION_BOUND_MPS2])
    return np.clip(np.asarray(control, dtype=np.float64), low, -low)
