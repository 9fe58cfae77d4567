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

The formulas run as compiled loops in :mod:`socialrow.envs.vectorized.kernels` (no library
computes highway-env's IDM/MOBIL on arrays); this module holds the parameters.
"""

from __future__ import annotations

from highway_env.vehicle.behavior import IDMVehicle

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
