"""IDM car following and MOBIL lane changes of highway-env's ``IDMVehicle``, on arrays.

The formulas and parameters are those of ``highway_env.vehicle.behavior.IDMVehicle``
(highway-env 1.12.1); the parameters are read from that class, not copied:

* IDM (``IDMVehicle.acceleration``)::

      a = a_c · (1 − (max(v, 0) / |not_zero(v0)|)^δ) − a_c · (d* / not_zero(d))²   (with a leader)
      d* = d0 + v·T + v·Δv / (2·√(a_c·b_c))                       (``desired_gap``, projected Δv)

  with a_c = ``COMFORT_ACC_MAX``, b_c = −``COMFORT_ACC_MIN``, d0 = ``DISTANCE_WANTED``,
  T = ``TIME_WANTED``, δ the deciding vehicle's ``DELTA``, v0 the ego's target speed clipped to
  ``[0, speed limit]``, d the lane distance to the leader (x difference on the straight road)
  and Δv = (v_ego − v_front) · direction_ego. An absent ego gives 0 (highway-env's ``if not
  ego_vehicle: return 0``). The exponent δ is always the *deciding* vehicle's, also when it
  evaluates another vehicle's acceleration in MOBIL, as in highway-env.
* MOBIL (``IDMVehicle.mobil``): refuse if the new follower would brake harder than
  ``LANE_CHANGE_MAX_BRAKING_IMPOSED``; else change if
  ``a_self_new − a_self + p·(a_nf_new − a_nf + a_of_new − a_of) ≥ LANE_CHANGE_MIN_ACC_GAIN``
  (p = ``POLITENESS``).

Vectorized over any array shape; no library computes highway-env's IDM/MOBIL on arrays.
"""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.vectorized.state import BoolArray, FloatArray

COMFORT_ACC_MAX = float(IDMVehicle.COMFORT_ACC_MAX)
"""a_c [m/s²]."""
COMFORT_ACC_MIN = float(IDMVehicle.COMFORT_ACC_MIN)
"""−b_c [m/s²]."""
ACC_MAX = float(IDMVehicle.ACC_MAX)
"""Bound of the IDM acceleration command [m/s²]."""
DISTANCE_WANTED = float(IDMVehicle.DISTANCE_WANTED)
"""d0, centre-to-centre jam distance [m]."""
TIME_WANTED = float(IDMVehicle.TIME_WANTED)
"""T [s]."""
DELTA = float(IDMVehicle.DELTA)
"""Default δ [-] (NPCs draw theirs from ``DELTA_RANGE``)."""
POLITENESS = float(IDMVehicle.POLITENESS)
"""p [-]."""
LANE_CHANGE_MIN_ACC_GAIN = float(IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN)
"""[m/s²]."""
LANE_CHANGE_MAX_BRAKING_IMPOSED = float(IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED)
"""[m/s²]."""
LANE_CHANGE_DELAY = float(IDMVehicle.LANE_CHANGE_DELAY)
"""Period of the MOBIL decisions [s]."""
NOT_ZERO_EPS = 1e-2
"""``highway_env.utils.not_zero``'s default ``eps``."""


def not_zero(x: FloatArray, eps: float = NOT_ZERO_EPS) -> FloatArray:
    """``highway_env.utils.not_zero`` elementwise: values within ±eps are pushed to ±eps."""
    small = ~(np.abs(x) > eps)
    if not small.any():  # the common case: nothing to push
        return x
    out: FloatArray = np.where(small, np.where(x >= 0, eps, -eps), x)
    return out


def desired_gap(
    speed: FloatArray, heading: FloatArray, front_speed: FloatArray, front_heading: FloatArray
) -> FloatArray:
    """IDM's desired distance d* to the leader (``IDMVehicle.desired_gap``, projected) [m].

    Args:
        speed: ego speed [m/s].
        heading: ego heading [rad].
        front_speed: leader speed [m/s].
        front_heading: leader heading [rad].
    """
    ab = -COMFORT_ACC_MAX * COMFORT_ACC_MIN
    cos, sin = np.cos(heading), np.sin(heading)
    dvx = speed * cos - front_speed * np.cos(front_heading)
    dvy = speed * sin - front_speed * np.sin(front_heading)
    dv = dvx * cos + dvy * sin
    d_star: FloatArray = DISTANCE_WANTED + speed * TIME_WANTED + speed * dv / (2 * np.sqrt(ab))
    return d_star


def idm_acceleration(
    speed: FloatArray,
    target_speed: FloatArray,
    heading: FloatArray,
    delta: FloatArray,
    speed_limit_mps: float,
    *,
    ego_present: BoolArray | bool = True,
    front_present: BoolArray | bool = False,
    front_gap_m: FloatArray | float = 1.0,
    front_speed: FloatArray | float = 0.0,
    front_heading: FloatArray | float = 0.0,
) -> FloatArray:
    """``IDMVehicle.acceleration(ego, front)`` elementwise [m/s²] (unclipped).

    Args:
        speed: ego speed [m/s].
        target_speed: ego target speed [m/s] (clipped to ``[0, speed_limit_mps]``).
        heading: ego heading [rad].
        delta: δ of the deciding vehicle [-].
        speed_limit_mps: speed limit of the ego's lane [m/s].
        ego_present: False where there is no ego (the result is 0).
        front_present: whether there is a leader.
        front_gap_m: lane distance ego → leader, centre to centre [m].
        front_speed: leader speed [m/s].
        front_heading: leader heading [rad].
    """
    v0 = np.clip(target_speed, 0, speed_limit_mps)
    free = COMFORT_ACC_MAX * (1 - np.power(np.maximum(speed, 0) / np.abs(not_zero(v0)), delta))
    gap = np.asarray(front_gap_m, dtype=np.float64)
    d_star = desired_gap(speed, heading, np.asarray(front_speed), np.asarray(front_heading))
    interaction = COMFORT_ACC_MAX * np.power(d_star / not_zero(gap), 2)
    accel = np.where(front_present, free - interaction, free)
    out: FloatArray = np.where(ego_present, accel, 0.0)
    return out


def mobil_accepts(
    self_new: FloatArray,
    self_old: FloatArray,
    new_follower_old: FloatArray,
    new_follower_new: FloatArray,
    old_follower_old: FloatArray,
    old_follower_new: FloatArray,
) -> BoolArray:
    """MOBIL's verdict (``IDMVehicle.mobil`` without a route) from the six IDM accelerations.

    Args:
        self_new: ego behind its new leader [m/s²].
        self_old: ego behind its current leader.
        new_follower_old: new follower behind the new leader (before the change).
        new_follower_new: new follower behind the ego (after the change).
        old_follower_old: old follower behind the ego (before).
        old_follower_new: old follower behind the ego's current leader (after).

    Returns:
        True where the lane change is safe and gains at least the threshold.
    """
    safe = ~(new_follower_new < -LANE_CHANGE_MAX_BRAKING_IMPOSED)
    jerk = (
        self_new
        - self_old
        + POLITENESS * (new_follower_new - new_follower_old + old_follower_new - old_follower_old)
    )
    out: BoolArray = safe & ~(jerk < LANE_CHANGE_MIN_ACC_GAIN)
    return out
