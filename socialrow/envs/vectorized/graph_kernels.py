"""highway-env's per-vehicle decisions on any lane graph, as compiled functions of arrays.

The functions read one world's vehicles as arrays of its N slots (``road.vehicles`` order)
and the lanes as :class:`~socialrow.envs.vectorized.lanes.LaneTables`
(:attr:`LaneArrays.tables <socialrow.envs.vectorized.lanes.LaneArrays.tables>`); lanes are lane
codes. They transcribe highway-env 1.12's formulas (the parameters are read from its classes):

* :func:`neighbour_vehicles` — ``Road.neighbour_vehicles(vehicle, lane_index)``: ``s`` the
  querying vehicle's longitudinal coordinate on the queried lane; every other live vehicle, in
  slot order, is tested on the queried lane and, with ``neighbour_vehicles_connected_lanes``
  (``connected``), on its connected lanes (``LaneTables.connected_lanes``) until the first
  it is on (``on_lane(margin=1)`` with its own coordinates there), its ``s_v`` shifted by that
  lane's offset; the front vehicle has the least ``s_v ≥ s`` (ties: the *last* such vehicle in
  slot order, highway-env's ``s_v <= s_front``), the rear one the greatest ``s_v < s`` (ties:
  the *first*); a vehicle at exactly the querying vehicle's ``s`` is in front. The roads
  socialrow builds (``Road``, ``RegulatedRoad``) leave ``neighbour_vehicles_connected_lanes``
  False; both settings are covered. ``road.objects`` (obstacles) are not searched: pass them as
  slots if needed. Cost O(N·K) per query (K searched lanes), as highway-env's scan.
* :func:`idm_acceleration` — ``IDMVehicle.acceleration(ego, front)`` with the deciding
  vehicle's exponent δ: the ego's target speed clipped to ``[0, speed limit of its lane]``;
  the gap ``lane_distance_to`` measured on the *ego's current lane* (whatever lane the front
  vehicle was found on); the closing speed ``(v_ego − v_front) · direction_ego``.
* :func:`idm_command` — the longitudinal half of ``IDMVehicle.act``: IDM behind the front
  vehicle of the current lane, the smaller of it and IDM on the target lane during a lane
  change, clipped to ``±ACC_MAX``.
* :func:`mobil` — ``IDMVehicle.mobil(lane)``: refused if the new follower would brake
  harder than ``LANE_CHANGE_MAX_BRAKING_IMPOSED``; with a route whose head has a lane id,
  refused in the wrong direction (``sign(candidate id − target id) ≠ sign(route id − target
  id)``) or if the vehicle itself would brake that hard; without, MOBIL's incentive
  ``a_self_new − a_self + p·(Δa_new_follower + Δa_old_follower) ≥ LANE_CHANGE_MIN_ACC_GAIN``.
* :func:`steering_control` — ``ControlledVehicle.steering_control(target_lane)`` on any lane:
  the lateral offset on the target lane, its heading at ``s + v · TAU_PURSUIT`` (a curve's
  heading *ahead*), and the cascade of :mod:`.kinematics`; with ``heading_offset`` the
  agents' ``AgentVehicle.offset_steering_control``.
* :func:`follow_road` — ``ControlledVehicle.follow_road``: past ``after_end`` of the target lane
  the target becomes ``RoadNetwork.next_lane`` of the route
  (:func:`~socialrow.envs.vectorized.lanes.next_lane`).

* :func:`change_lane_policy` — ``IDMVehicle.change_lane_policy``: the abort of a lane change
  into a lane another vehicle is entering, the ``LANE_CHANGE_DELAY`` timer, and MOBIL over the
  reachable side lanes.

Not here: ``RegulatedRoad``'s yielding, ``Road.act``'s sequencing (each vehicle acting on the
others' state as updated so far), and the kinematics and collisions of ``Road.step``.

Vehicle arrays (``(N,)``, slot order): ``x``, ``y`` centre [m], ``heading`` [rad], ``speed``
[m/s], ``target_speed`` [m/s], ``lane`` (the lane code highway-env's ``vehicle.lane_index``
holds: the closest lane at the last state update), ``target_lane`` codes, ``delta`` IDM
exponents [-], ``alive`` (absent slots are never neighbours).

Floats: the operations of highway-env in its order, but numba's ``**``, ``asin``, ``atan``,
``tan`` and plain products instead of NumPy's ``power``/``arcsin``/``arctan``/``tan``/``dot``,
which may differ in the last bit: results agree to ~1e-12, not bit for bit (the tests use 1e-9).

Why hand-written loops: numba, because the neighbour search is a scan with highway-env's tie
rules over lanes of three kinds and MOBIL six IDM evaluations per candidate; no maintained
library evaluates highway-env's models on arrays, and per-vehicle NumPy calls cost microseconds.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle
from numba import njit

from socialrow.envs.vectorized.lanes import (
    BOUND_SLACK_M,
    LANE_ID,
    ROAD,
    SPEED_LIMIT,
    VEHICLE_LENGTH_M,
    WIDTH,
    LaneTables,
    after_end,
    box_distance,
    heading_at,
    is_reachable_from,
    local_coordinates,
    next_lane,
    on_lane_at,
    wrap_to_pi,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

ON_LANE_MARGIN_M = 1.0
"""``margin`` of ``on_lane`` inside ``Road.neighbour_vehicles`` [m]."""
NOT_ZERO_EPS = 1e-2
"""``utils.not_zero``'s default ``eps``."""
COMFORT_ACC_MAX = float(IDMVehicle.COMFORT_ACC_MAX)
"""a_c [m/s²]."""
COMFORT_ACC_MIN = float(IDMVehicle.COMFORT_ACC_MIN)
"""−b_c [m/s²]."""
ACC_MAX = float(IDMVehicle.ACC_MAX)
"""Bound of ``IDMVehicle.act``'s acceleration [m/s²]."""
DISTANCE_WANTED = float(IDMVehicle.DISTANCE_WANTED)
"""d0, jam distance [m]."""
TIME_WANTED = float(IDMVehicle.TIME_WANTED)
"""T [s]."""
LANE_CHANGE_DELAY = float(IDMVehicle.LANE_CHANGE_DELAY)
"""Period of the MOBIL decisions [s]."""
POLITENESS = float(IDMVehicle.POLITENESS)
"""p [-]."""
LANE_CHANGE_MIN_ACC_GAIN = float(IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN)
"""[m/s²]."""
LANE_CHANGE_MAX_BRAKING_IMPOSED = float(IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED)
"""[m/s²]."""
KP_LATERAL = float(ControlledVehicle.KP_LATERAL)
"""[1/s]."""
KP_HEADING = float(ControlledVehicle.KP_HEADING)
"""[1/s]."""
TAU_PURSUIT = float(ControlledVehicle.TAU_PURSUIT)
"""Look-ahead time of the lane heading [s]."""
MAX_STEERING_ANGLE = float(ControlledVehicle.MAX_STEERING_ANGLE)
"""[rad]."""
LENGTH_M = float(Vehicle.LENGTH)
"""Vehicle length [m]."""

_SQRT_AB = math.sqrt(-COMFORT_ACC_MAX * COMFORT_ACC_MIN)


@njit(cache=True)
def _not_zero(v: float) -> float:
    """``utils.not_zero``."""
    if abs(v) > NOT_ZERO_EPS:
        return v
    return NOT_ZERO_EPS if v >= 0 else -NOT_ZERO_EPS


@njit(cache=True)
def _clip(v: float, low: float, high: float) -> float:
    """``np.clip`` of a scalar (``minimum(maximum(v, low), high)``)."""
    return min(max(v, low), high)


@njit(cache=True)
def neighbour_vehicles(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    alive: BoolArray,
    vehicle: int,
    lane: int,
    connected: bool,
) -> tuple[int, int]:
    """``Road.neighbour_vehicles(vehicle, lane)``: ``(front, rear)`` slots, −1 for none.

    Args:
        t: the lane tables.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        alive: ``(N,)`` which slots hold a vehicle on the road.
        vehicle: the querying slot (skipped as a neighbour; it need not be alive).
        lane: the queried lane code.
        connected: the road's ``neighbour_vehicles_connected_lanes``.
    """
    s, _ = local_coordinates(t, lane, x[vehicle], y[vehicle])
    front = rear = -1
    s_front = s_rear = 0.0
    searched = 1
    if connected:
        while searched <= t.connected_lanes.shape[1] and t.connected_lanes[lane, searched - 1] >= 0:
            searched += 1
    for j in range(x.size):  # road.vehicles order: the tie rules depend on it
        if j == vehicle or not alive[j]:
            continue
        for k in range(searched):
            search = lane if k == 0 else t.connected_lanes[lane, k - 1]
            offset = 0.0 if k == 0 else t.connected_offset[lane, k - 1]
            # a vehicle outside the lane's box by more than on_lane's reach is not on it: the
            # test skips most lanes' coordinates at a junction (box_distance)
            reach = t.geometry[search, WIDTH] / 2 + ON_LANE_MARGIN_M + VEHICLE_LENGTH_M
            if box_distance(t, search, x[j], y[j]) > reach + BOUND_SLACK_M:
                continue
            s_v, r_v = local_coordinates(t, search, x[j], y[j])
            if not on_lane_at(t, search, s_v, r_v, ON_LANE_MARGIN_M):
                continue
            s_v = s_v + offset
            if s <= s_v and (front < 0 or s_v <= s_front):
                front, s_front = j, s_v
            if s_v < s and (rear < 0 or s_v > s_rear):
                rear, s_rear = j, s_v
            break  # matched on this lane
    return front, rear


@njit(cache=True)
def neighbour_vehicles_many(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    alive: BoolArray,
    vehicle: IntArray,
    lane: IntArray,
    connected: bool,
) -> tuple[IntArray, IntArray]:
    """:func:`neighbour_vehicles` of each query ``(vehicle[q], lane[q])``: ``(front, rear)``
    ``(Q,)`` slots, −1 for none (O(Q·N·K) for K searched lanes)."""
    front = np.empty(vehicle.size, np.int64)
    rear = np.empty(vehicle.size, np.int64)
    for q in range(vehicle.size):  # hand loop: see the module docstring
        front[q], rear[q] = neighbour_vehicles(t, x, y, alive, vehicle[q], lane[q], connected)
    return front, rear


# inlined into its callers (as follow_road): a compiled call passing the lane tables and six
# arrays costs ~0.3 µs of reference counting, more than the formula
@njit(cache=True, inline="always")
def idm_acceleration(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    ego: int,
    front: int,
    delta: float,
) -> float:
    """``IDMVehicle.acceleration(ego_vehicle=ego, front_vehicle=front)`` [m/s²] (unclipped).

    Args:
        t: the lane tables.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        speed: ``(N,)`` speed [m/s].
        target_speed: ``(N,)`` target speed [m/s].
        lane: ``(N,)`` current lane codes (``vehicle.lane_index``).
        ego: the ego slot, −1 for none (gives 0, as highway-env's ``if not ego_vehicle``).
        front: the front slot, −1 for none (free road).
        delta: the *deciding* vehicle's exponent δ [-].
    """
    if ego < 0:
        return 0.0
    own = lane[ego]
    v0 = _clip(target_speed[ego], 0.0, t.geometry[own, SPEED_LIMIT])
    v = speed[ego]
    acceleration = COMFORT_ACC_MAX * (1 - (max(v, 0.0) / abs(_not_zero(v0))) ** delta)
    if front >= 0:
        s_front, _ = local_coordinates(t, own, x[front], y[front])
        s_ego, _ = local_coordinates(t, own, x[ego], y[ego])
        gap = s_front - s_ego
        d_star = desired_gap(heading, speed, ego, front)
        acceleration -= COMFORT_ACC_MAX * (d_star / _not_zero(gap)) ** 2
    return acceleration


@njit(cache=True)
def desired_gap(heading: FloatArray, speed: FloatArray, ego: int, front: int) -> float:
    """``IDMVehicle.desired_gap(ego, front)`` [m]: ``d0 + v·T + v·Δv / (2√(a_c·b_c))`` with
    ``Δv = (velocity_ego − velocity_front) · direction_ego`` [m/s]."""
    v = speed[ego]
    cos, sin = math.cos(heading[ego]), math.sin(heading[ego])
    vx = v * cos - speed[front] * math.cos(heading[front])
    vy = v * sin - speed[front] * math.sin(heading[front])
    dv = vx * cos + vy * sin
    return DISTANCE_WANTED + v * TIME_WANTED + v * dv / (2 * _SQRT_AB)


@njit(cache=True)
def idm_accelerations(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    ego: IntArray,
    front: IntArray,
    delta: FloatArray,
) -> FloatArray:
    """:func:`idm_acceleration` of each ``(ego[q], front[q], delta[q])``, ``(Q,)`` [m/s²]."""
    out = np.empty(ego.size)
    for q in range(ego.size):  # hand loop: see the module docstring
        out[q] = idm_acceleration(
            t, x, y, heading, speed, target_speed, lane, ego[q], front[q], delta[q]
        )
    return out


@njit(cache=True)
def idm_command(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    delta: FloatArray,
    alive: BoolArray,
    vehicle: int,
    connected: bool,
) -> float:
    """``IDMVehicle.act``'s acceleration command of ``vehicle`` [m/s²]: IDM behind the front
    vehicle of its lane, during a lane change the smaller of that and IDM behind the front
    vehicle of the target lane, clipped to ``±ACC_MAX`` (``target_lane`` after
    ``follow_road`` and MOBIL)."""
    own = lane[vehicle]
    front, _ = neighbour_vehicles(t, x, y, alive, vehicle, own, connected)
    a = idm_acceleration(
        t, x, y, heading, speed, target_speed, lane, vehicle, front, delta[vehicle]
    )
    goal = target_lane[vehicle]
    if goal != own:
        front, _ = neighbour_vehicles(t, x, y, alive, vehicle, goal, connected)
        other = idm_acceleration(
            t, x, y, heading, speed, target_speed, lane, vehicle, front, delta[vehicle]
        )
        a = min(a, other)
    return _clip(a, -ACC_MAX, ACC_MAX)


@njit(cache=True)
def idm_commands(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    delta: FloatArray,
    alive: BoolArray,
    vehicle: IntArray,
    connected: bool,
) -> FloatArray:
    """:func:`idm_command` of each slot of ``vehicle``, ``(Q,)`` [m/s²]."""
    out = np.empty(vehicle.size)
    for q in range(vehicle.size):  # hand loop: see the module docstring
        out[q] = idm_command(
            t, x, y, heading, speed, target_speed, lane, target_lane, delta, alive, vehicle[q],
            connected,
        )  # fmt: skip
    return out


@njit(cache=True)
def _sign(v: int) -> int:
    """``np.sign`` of an integer."""
    return (v > 0) - (v < 0)


@njit(cache=True)
def mobil(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    route_lane_id: IntArray,
    delta: FloatArray,
    alive: BoolArray,
    vehicle: int,
    candidate: int,
    connected: bool,
) -> bool:
    """``IDMVehicle.mobil(candidate)`` of ``vehicle``: whether it changes to lane ``candidate``.

    Args:
        t: the lane tables.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        speed: ``(N,)`` speed [m/s].
        target_speed: ``(N,)`` target speed [m/s].
        lane: ``(N,)`` current lane codes.
        target_lane: ``(N,)`` target lane codes.
        route_lane_id: ``(N,)`` lane id of the head of each vehicle's route (``route[0][2]``),
            −1 for no route or a ``None`` id (MOBIL's incentive branch).
        delta: ``(N,)`` IDM exponents (the deciding vehicle's serves all six evaluations).
        alive: ``(N,)`` which slots hold a vehicle.
        vehicle: the deciding slot.
        candidate: the candidate lane code.
        connected: the road's ``neighbour_vehicles_connected_lanes``.
    """
    target_id = t.lane_graph[target_lane[vehicle], LANE_ID]
    return _mobil(
        t, x, y, heading, speed, target_speed, lane, route_lane_id, delta, alive, vehicle,
        candidate, target_id, connected,
    )  # fmt: skip


@njit(cache=True)
def _mobil(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    route_lane_id: IntArray,
    delta: FloatArray,
    alive: BoolArray,
    vehicle: int,
    candidate: int,
    target_id: int,
    connected: bool,
) -> bool:
    """:func:`mobil` with the lane id of the vehicle's target lane given (``target_id``)."""
    d = delta[vehicle]
    new_front, new_rear = neighbour_vehicles(t, x, y, alive, vehicle, candidate, connected)
    new_rear_a = idm_acceleration(
        t, x, y, heading, speed, target_speed, lane, new_rear, new_front, d
    )
    new_rear_pred_a = idm_acceleration(
        t, x, y, heading, speed, target_speed, lane, new_rear, vehicle, d
    )
    if new_rear_pred_a < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
        return False
    old_front, old_rear = neighbour_vehicles(t, x, y, alive, vehicle, lane[vehicle], connected)
    self_pred_a = idm_acceleration(
        t, x, y, heading, speed, target_speed, lane, vehicle, new_front, d
    )
    route_id = route_lane_id[vehicle]
    if route_id >= 0:
        if _sign(t.lane_graph[candidate, LANE_ID] - target_id) != _sign(route_id - target_id):
            return False  # wrong direction
        if self_pred_a < -LANE_CHANGE_MAX_BRAKING_IMPOSED:
            return False
        return True
    self_a = idm_acceleration(t, x, y, heading, speed, target_speed, lane, vehicle, old_front, d)
    old_rear_a = idm_acceleration(t, x, y, heading, speed, target_speed, lane, old_rear, vehicle, d)
    old_rear_pred_a = idm_acceleration(
        t, x, y, heading, speed, target_speed, lane, old_rear, old_front, d
    )
    jerk = (
        self_pred_a
        - self_a
        + POLITENESS * (new_rear_pred_a - new_rear_a + old_rear_pred_a - old_rear_a)
    )
    return not (jerk < LANE_CHANGE_MIN_ACC_GAIN)


@njit(cache=True)
def mobil_many(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    route_lane_id: IntArray,
    delta: FloatArray,
    alive: BoolArray,
    vehicle: IntArray,
    candidate: IntArray,
    connected: bool,
) -> BoolArray:
    """:func:`mobil` of each ``(vehicle[q], candidate[q])``, ``(Q,)`` bool."""
    out = np.empty(vehicle.size, np.bool_)
    for q in range(vehicle.size):  # hand loop: see the module docstring
        out[q] = mobil(
            t, x, y, heading, speed, target_speed, lane, target_lane, route_lane_id, delta,
            alive, vehicle[q], candidate[q], connected,
        )  # fmt: skip
    return out


@njit(cache=True)
def change_lane_policy(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    route_lane_id: IntArray,
    delta: FloatArray,
    timer: FloatArray,
    alive: BoolArray,
    vehicle: int,
    connected: bool,
) -> tuple[int, float]:
    """``IDMVehicle.change_lane_policy`` of ``vehicle``: ``(target lane, timer [s])`` after it.

    During a lane change within one road: back to the current lane if a vehicle not on the
    target lane but heading for it is ahead (``lane_distance_to`` on the own lane) closer than
    the :func:`desired_gap`, else unchanged. Otherwise, once the timer exceeds
    ``LANE_CHANGE_DELAY`` (reset to 0 then): each side lane (``side_lanes`` order) that is
    reachable, at ``|v| ≥ 1`` m/s, that :func:`mobil` accepts becomes the target (the right one
    wins when both do; the second MOBIL test sees the first's new target, as highway-env's).

    Args:
        t: the lane tables.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        speed: ``(N,)`` speed [m/s].
        target_speed: ``(N,)`` target speed [m/s].
        lane: ``(N,)`` current lane codes.
        target_lane: ``(N,)`` target lane codes (of every vehicle: the abort rule reads the
            others'; highway-env's vehicles act in list order, so a caller replaying
            ``Road.act`` passes the earlier vehicles' updated targets).
        route_lane_id: ``(N,)`` lane id of each route's head, −1 for none (see :func:`mobil`).
        delta: ``(N,)`` IDM exponents [-].
        timer: ``(N,)`` MOBIL timers [s].
        alive: ``(N,)`` which slots hold a vehicle.
        vehicle: the deciding slot (an ``IDMVehicle`` with lane changes enabled).
        connected: the road's ``neighbour_vehicles_connected_lanes``.
    """
    own, goal = lane[vehicle], target_lane[vehicle]
    if own != goal:
        if t.lane_graph[own, ROAD] == t.lane_graph[goal, ROAD]:
            s_self, _ = local_coordinates(t, own, x[vehicle], y[vehicle])
            for j in range(x.size):  # road.vehicles order: the first such vehicle aborts
                if j == vehicle or not alive[j] or lane[j] == goal or target_lane[j] != goal:
                    continue
                s_other, _ = local_coordinates(t, own, x[j], y[j])
                gap = s_other - s_self
                if 0 < gap and gap < desired_gap(heading, speed, vehicle, j):
                    return own, timer[vehicle]
        return goal, timer[vehicle]
    if not (LANE_CHANGE_DELAY < timer[vehicle]):
        return goal, timer[vehicle]
    for side in range(2):
        candidate = t.side_lanes[own, side]
        if candidate < 0 or not is_reachable_from(t, candidate, x[vehicle], y[vehicle]):
            continue
        if abs(speed[vehicle]) < 1:
            continue
        target_id = t.lane_graph[goal, LANE_ID]
        if _mobil(
            t, x, y, heading, speed, target_speed, lane, route_lane_id, delta, alive, vehicle,
            candidate, target_id, connected,
        ):  # fmt: skip
            goal = candidate
    return goal, 0.0


@njit(cache=True)
def change_lane_policies(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    route_lane_id: IntArray,
    delta: FloatArray,
    timer: FloatArray,
    alive: BoolArray,
    vehicle: IntArray,
    connected: bool,
) -> tuple[IntArray, FloatArray]:
    """:func:`change_lane_policy` of each slot of ``vehicle``, all on the given arrays (no
    vehicle sees another's new target): ``(target lanes, timers)`` ``(Q,)``."""
    out = np.empty(vehicle.size, np.int64)
    new_timer = np.empty(vehicle.size)
    for q in range(vehicle.size):  # hand loop: see the module docstring
        out[q], new_timer[q] = change_lane_policy(
            t, x, y, heading, speed, target_speed, lane, target_lane, route_lane_id, delta,
            timer, alive, vehicle[q], connected,
        )  # fmt: skip
    return out, new_timer


@njit(cache=True)
def steering_control(
    t: LaneTables,
    x: float,
    y: float,
    heading: float,
    speed: float,
    target_lane: int,
    heading_offset: float,
) -> float:
    """``ControlledVehicle.steering_control(target_lane)`` [rad], clipped to
    ``±MAX_STEERING_ANGLE``; ``heading_offset`` [rad] is added to the heading reference
    (``AgentVehicle.offset_steering_control``; 0 for highway-env's controller).

    Lateral offset ``r`` on the target lane → lateral speed ``−KP_LATERAL · r`` → heading
    reference ``heading_at(s + v · TAU_PURSUIT) + clip(asin(clip(−KP_LATERAL·r / v, ±1)), ±π/4)``
    → heading rate ``KP_HEADING · wrap_to_pi(reference − ψ)`` → slip ``asin(clip(l/2 / v ·
    rate, ±1))`` → steering ``atan(2 tan(slip))`` (``v`` through ``not_zero``).
    """
    s, r = local_coordinates(t, target_lane, x, y)
    future_heading = heading_at(t, target_lane, s + speed * TAU_PURSUIT)
    lateral_speed_command = -KP_LATERAL * r
    heading_command = math.asin(_clip(lateral_speed_command / _not_zero(speed), -1.0, 1.0))
    quarter = np.pi / 4
    reference = future_heading + _clip(heading_command, -quarter, quarter) + heading_offset
    heading_rate_command = KP_HEADING * wrap_to_pi(reference - heading)
    slip_angle = math.asin(_clip(LENGTH_M / 2 / _not_zero(speed) * heading_rate_command, -1.0, 1.0))
    steering_angle = math.atan(2 * math.tan(slip_angle))
    return _clip(steering_angle, -MAX_STEERING_ANGLE, MAX_STEERING_ANGLE)


@njit(cache=True)
def steering_control_many(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    target_lane: IntArray,
    heading_offset: FloatArray,
) -> FloatArray:
    """:func:`steering_control` of each vehicle ``(P,)`` [rad]."""
    out = np.empty(x.size)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = steering_control(
            t, x[i], y[i], heading[i], speed[i], target_lane[i], heading_offset[i]
        )
    return out


@njit(cache=True, inline="always")
def follow_road(
    t: LaneTables,
    x: float,
    y: float,
    target_lane: int,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: int,
    head: int,
) -> tuple[int, int]:
    """``ControlledVehicle.follow_road``: ``(target lane, route head)`` after it — past the
    target lane's ``after_end`` the :func:`~socialrow.envs.vectorized.lanes.next_lane` of the
    route (``route_roads[head:route_length]``, ids −1 for ``None``), else unchanged.

    Args:
        t: the lane tables.
        x: vehicle x [m].
        y: vehicle y [m].
        target_lane: target lane code.
        route_roads: road codes of the route.
        route_ids: lane ids of the route, −1 for ``None``.
        route_length: number of valid route entries.
        head: index of the route's first entry not yet consumed.
    """
    if after_end(t, target_lane, x, y):
        return next_lane(t, target_lane, route_roads, route_ids, route_length, head, x, y)
    return target_lane, head


@njit(cache=True)
def follow_road_many(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    target_lane: IntArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    head: IntArray,
) -> tuple[IntArray, IntArray]:
    """:func:`follow_road` of each vehicle ``i`` (route row ``i`` of the ``(P, R)``
    ``route_roads``/``route_ids``): ``(target lanes, heads)`` ``(P,)``."""
    out = np.empty(x.size, np.int64)
    new_head = np.empty(x.size, np.int64)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i], new_head[i] = follow_road(
            t, x[i], y[i], target_lane[i], route_roads[i], route_ids[i], route_length[i], head[i]
        )
    return out, new_head


__all__ = [
    "change_lane_policies",
    "change_lane_policy",
    "desired_gap",
    "follow_road",
    "follow_road_many",
    "idm_acceleration",
    "idm_accelerations",
    "idm_command",
    "idm_commands",
    "mobil",
    "mobil_many",
    "neighbour_vehicles",
    "neighbour_vehicles_many",
    "steering_control",
    "steering_control_many",
]
