"""Compiled (numba) loops of :class:`~socialrow.envs.vectorized.world.BatchedWorld`'s step.

Why hand-written loops: a world step is a few hundred small decisions per vehicle (neighbour
search, MOBIL's six IDM evaluations, the abort rule, the separating-axis collision test) on
arrays of a few dozen vehicles. Written as whole-array NumPy, one world step cost ~300 NumPy
calls — 0.5-0.7 ms whatever the vehicle count, the floor of the engine at B = 1. The same
logic as numba loops costs microseconds. No maintained library offers highway-env's models on
batched arrays (see :mod:`.idm`, :mod:`.neighbours` and :mod:`.kinematics` for the semantics
replicated).

Bit-for-bit: the loops perform the very operations of the NumPy formulation, in the same
order (no fastmath, so no reassociation). ``cos``, ``sin``, ``sqrt`` and the float ``%`` of
libm/LLVM give NumPy's results to the bit on float64; NumPy's ``power``, ``arcsin``,
``arctan`` and ``tan`` do not (its own SIMD implementations differ from libm in the last
bit for a few percent of inputs). Those four stay NumPy calls between the kernels, so the
engine keeps driving exactly highway-env's trajectories:

1. :func:`plan` — neighbour tables, the agents' lane decisions, the MOBIL candidates, and the
   bases/exponents of every ``power`` MOBIL and IDM will need;
2. (NumPy) ``np.power`` of those;
3. :func:`decide` — MOBIL verdicts, the abort rule, IDM accelerations (all NPCs, in place);
4. (NumPy) ``steering_control``'s trigonometry of every vehicle
   (:func:`.kinematics.steering_angles`), then its clip and the choice by steering mode
   (:func:`apply_steering`), and the slip angle ``atan(tan(δ)/2)``;
5. :func:`advance` — ``Vehicle.step`` of every vehicle, the closest lane, and the collision
   test over all pairs in list order (in place);
6. :func:`recycle` — NPCs leaving the stretch re-enter at its other end.

:func:`world_frame` gathers one world's frame for the episode layer after the step.

Collisions are highway-env's ``RoadObject.handle_collisions`` for every pair ``(i, j)``, ``i``
before ``j`` in ``road.vehicles``: a circle pre-check (no collision if ``|p_j − p_i| >
diag + v_i·dt``), then the separating-axis test of ``utils.are_polygons_intersecting`` on the
two oriented rectangles, also swept by their displacements ``v·dt``: ``intersecting`` (the
boxes overlap now), ``will_intersect`` (they overlap once displaced) and the minimum
translation. A ``will_intersect`` pair gets impacts ``±translation/2`` (applied at the next
step, which marks both crashed; a later pair overwrites an earlier impact of the same
vehicle); an ``intersecting`` pair is crashed at once. socialrow's metrics overlap code answers
a different question (intersection areas), hence this SAT.

All arrays are flat ``(B·N,)`` views of the ``(B, N)`` state (flat index ``b·N + slot``);
neighbour tables are ``(L, B·N)`` flat indices, -1 for none.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane
from numba import njit
from numpy.typing import NDArray

from socialrow.envs.vectorized import idm
from socialrow.envs.vectorized.kinematics import (
    LENGTH_M,
    MAX_SPEED_MPS,
    WIDTH_M,
    _maximum,
    _minimum,
    _not_zero,
)
from socialrow.envs.vectorized.neighbours import ON_LANE_MARGIN_M
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray
from socialrow.envs.vehicles import LANE_CHANGE_APPROACH_MPS, MANEUVER_KEEP, MANEUVER_LEFT

_VEHICLE_LENGTH = float(AbstractLane.VEHICLE_LENGTH)
_A_MAX = idm.COMFORT_ACC_MAX
_ACC_MAX = idm.ACC_MAX
_D0 = idm.DISTANCE_WANTED
_T = idm.TIME_WANTED
_TWO_SQRT_AB = 2 * np.sqrt(-idm.COMFORT_ACC_MAX * idm.COMFORT_ACC_MIN)
_POLITENESS = idm.POLITENESS
_MIN_GAIN = idm.LANE_CHANGE_MIN_ACC_GAIN
_MAX_BRAKING = idm.LANE_CHANGE_MAX_BRAKING_IMPOSED
_DELAY = idm.LANE_CHANGE_DELAY
_APPROACH = LANE_CHANGE_APPROACH_MPS
_KEEP = MANEUVER_KEEP
_LEFT = MANEUVER_LEFT
_MAX_SPEED = MAX_SPEED_MPS
_HALF_LENGTH = LENGTH_M / 2
_HALF_WIDTH = WIDTH_M / 2

MODE_KEEP = 0
"""Steering mode of a slot whose command stays (dead, crashed NPC)."""
MODE_CONTROL = 1
"""Steering mode: ``steering_control`` to the target lane (NPCs, and live agents)."""
MODE_ZERO = 2
"""Steering mode: 0 (a crashed agent)."""


@njit(cache=True)
def _reachable(x: float, y: float, lane: int, lane_width: float, lane_length: float) -> bool:
    lateral = y - lane * lane_width
    return abs(lateral) <= 2 * lane_width and 0 <= x and x < lane_length + _VEHICLE_LENGTH


@njit(cache=True)
def _accel(
    e: int,
    f: int,
    power: float,
    x: FloatArray,
    speed: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
) -> float:
    """``IDMVehicle.acceleration(e, f)`` with ``power = (v/v0)^δ`` precomputed (-1: none)."""
    if e < 0:
        return 0.0
    free = _A_MAX * (1 - power)
    if f < 0:
        return free
    v = speed[e]
    dv = (vx[e] - vx[f]) * cos[e] + (vy[e] - vy[f]) * sin[e]
    d_star = _D0 + v * _T + v * dv / _TWO_SQRT_AB
    gap = x[f] - x[e]
    ratio = d_star / _not_zero(gap)
    return free - _A_MAX * (ratio * ratio)


@njit(cache=True)
def neighbour_tables(
    x: FloatArray,
    y: FloatArray,
    alive: BoolArray,
    n_worlds: int,
    lanes: int,
    lane_width: float,
    lane_length: float,
) -> tuple[IntArray, IntArray]:
    """``(front, rear)`` ``(L, B·N)``: :func:`.neighbours.flat_neighbour_table` of
    :func:`.neighbours.lane_members`, by one stable sort by x per world."""
    total = x.size
    n = total // n_worlds
    front = np.full((lanes, total), -1, dtype=np.int64)
    rear = np.full((lanes, total), -1, dtype=np.int64)
    keys = np.empty(n)
    member = np.zeros((lanes, n), dtype=np.bool_)
    for b in range(n_worlds):
        base = b * n
        for k in range(n):
            i = base + k
            keys[k] = x[i] if alive[i] else np.inf
            along = -_VEHICLE_LENGTH <= x[i] and x[i] < lane_length + _VEHICLE_LENGTH
            for lane in range(lanes):
                lateral = y[i] - lane * lane_width
                member[lane, k] = (
                    abs(lateral) <= lane_width / 2 + ON_LANE_MARGIN_M and along and alive[i]
                )
        order = np.argsort(keys, kind="mergesort")
        for lane in range(lanes):
            last = -1
            for p in range(n):
                k = order[p]
                rear[lane, base + k] = last
                if member[lane, k]:
                    last = base + k
            last = -1
            for p in range(n - 1, -1, -1):
                k = order[p]
                front[lane, base + k] = last
                if member[lane, k]:
                    last = base + k
    return front, rear


@njit(cache=True)
def trig_and_base(
    heading: FloatArray,
    speed: FloatArray,
    target_speed: FloatArray,
    speed_limit: float,
) -> tuple[FloatArray, FloatArray]:
    """``trig`` ``(4, B·N)`` = cos ψ, sin ψ, v cos ψ, v sin ψ, and IDM's ``power`` base
    ``max(v, 0) / |not_zero(v0)|`` with ``v0`` the target speed clipped to the limit."""
    total = heading.size
    trig = np.empty((4, total))
    base = np.empty(total)
    for i in range(total):
        c, s = math.cos(heading[i]), math.sin(heading[i])
        trig[0, i], trig[1, i] = c, s
        trig[2, i], trig[3, i] = speed[i] * c, speed[i] * s
        v0 = min(max(target_speed[i], 0.0), speed_limit)
        base[i] = max(speed[i], 0.0) / abs(_not_zero(v0))
    return trig, base


@njit(cache=True)
def mobil_operands(
    lane: IntArray,
    delta: FloatArray,
    rear: IntArray,
    base: FloatArray,
    cand: IntArray,
    cand_lane: IntArray,
) -> tuple[FloatArray, FloatArray]:
    """The ``power`` operands of ``IDMVehicle.mobil``'s six accelerations per candidate
    (deciding vehicle ``cand[k]``, lane ``cand_lane[k]``): ``(6K,)`` bases and exponents (the
    deciding vehicle's δ for all six, as highway-env's ``self.acceleration(ego, …)``)."""
    count = cand.size
    req_base = np.empty(6 * count)
    req_exp = np.empty(6 * count)
    for k in range(count):
        d, lc = cand[k], cand_lane[k]
        own_rear, new_rear = rear[lane[d], d], rear[lc, d]
        egos = (d, d, new_rear, new_rear, own_rear, own_rear)
        for r in range(6):
            e = egos[r]
            req_base[6 * k + r] = base[e if e >= 0 else 0]
            req_exp[6 * k + r] = delta[d]
    return req_base, req_exp


@njit(cache=True)
def plan(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    target_speed: FloatArray,
    delta: FloatArray,
    timer: FloatArray,
    alive: BoolArray,
    is_agent: BoolArray,
    crashed: BoolArray,
    agent_flat: IntArray,
    maneuver: IntArray,
    n_worlds: int,
    lanes: int,
    lane_width: float,
    lane_length: float,
    speed_limit: float,
) -> tuple[
    IntArray, IntArray, IntArray, FloatArray, FloatArray, IntArray, IntArray, FloatArray, FloatArray
]:
    """Step 1 of ``Road.act``: everything before the first ``power``.

    Returns:
        ``(front, rear, target, trig, base, cand, cand_lane, req_base, req_exp)``: the
        neighbour tables; the target lanes after the agents' decisions; ``trig`` ``(4, B·N)``
        = cos ψ, sin ψ, v cos ψ, v sin ψ; ``base`` = ``max(v, 0)/|v0|`` of every vehicle; the
        MOBIL candidates (deciding vehicle, lane; left candidates of all worlds first, as
        highway-env's ``side_lanes`` order) and the six ``power`` operands of each. The
        deciding NPCs' timers are reset in place.
    """
    total = x.size
    front, rear = neighbour_tables(x, y, alive, n_worlds, lanes, lane_width, lane_length)
    trig, base = trig_and_base(heading, speed, target_speed, speed_limit)
    target = target_lane.copy()

    # agents: AgentVehicle.act; a lane change in progress is committed
    for a in range(agent_flat.size):
        i = agent_flat[a]
        m = maneuver[a]
        if not alive[i] or crashed[i] or m == _KEEP:
            continue
        now = target[i]
        lateral = y[i] - now * lane_width
        lateral_speed = speed[i] * math.sin(heading[i] - 0.0)
        approach = -lateral_speed if lateral > 0 else lateral_speed
        if now != lane[i] or approach > _APPROACH:
            continue
        wanted = lane[i] + (-1 if m == _LEFT else 1)
        if 0 <= wanted < lanes and _reachable(x[i], y[i], wanted, lane_width, lane_length):
            target[i] = wanted

    # NPCs: IDMVehicle.change_lane_policy, MOBIL branch
    cand = np.empty(2 * total, dtype=np.int64)
    cand_lane = np.empty(2 * total, dtype=np.int64)
    count = 0
    decide = np.zeros(total, dtype=np.bool_)
    for i in range(total):
        npc = alive[i] and not is_agent[i] and not crashed[i]
        if npc and lane[i] == target_lane[i] and _DELAY < timer[i]:
            decide[i] = True
            timer[i] = 0.0
    for side in (-1, 1):
        for i in range(total):
            lc = lane[i] + side
            if (
                decide[i]
                and 0 <= lc < lanes
                and not (abs(speed[i]) < 1)
                and _reachable(x[i], y[i], lc, lane_width, lane_length)
            ):
                cand[count], cand_lane[count] = i, lc
                count += 1
    cand, cand_lane = cand[:count], cand_lane[:count]
    req_base, req_exp = mobil_operands(lane, delta, rear, base, cand, cand_lane)
    return front, rear, target, trig, base, cand, cand_lane, req_base, req_exp


@njit(cache=True)
def mobil_verdicts(
    x: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    front: IntArray,
    rear: IntArray,
    trig: FloatArray,
    cand: IntArray,
    cand_lane: IntArray,
    req_pow: FloatArray,
) -> BoolArray:
    """``IDMVehicle.mobil`` of each candidate (deciding vehicle, lane) from the six
    ``power`` values :func:`plan` asked for, ``(K,)`` bool."""
    vx, vy, cos, sin = trig[2], trig[3], trig[0], trig[1]
    out = np.zeros(cand.size, dtype=np.bool_)
    for k in range(cand.size):
        d, lc = cand[k], cand_lane[k]
        own_front, own_rear = front[lane[d], d], rear[lane[d], d]
        new_front, new_rear = front[lc, d], rear[lc, d]
        p = req_pow[6 * k : 6 * k + 6]
        self_new = _accel(d, new_front, p[0], x, speed, vx, vy, cos, sin)
        self_old = _accel(d, own_front, p[1], x, speed, vx, vy, cos, sin)
        new_follower_old = _accel(new_rear, new_front, p[2], x, speed, vx, vy, cos, sin)
        new_follower_new = _accel(new_rear, d, p[3], x, speed, vx, vy, cos, sin)
        old_follower_old = _accel(own_rear, d, p[4], x, speed, vx, vy, cos, sin)
        old_follower_new = _accel(own_rear, own_front, p[5], x, speed, vx, vy, cos, sin)
        safe = not (new_follower_new < -_MAX_BRAKING)
        jerk = (
            self_new
            - self_old
            + _POLITENESS
            * (new_follower_new - new_follower_old + old_follower_new - old_follower_old)
        )
        out[k] = safe and not (jerk < _MIN_GAIN)
    return out


@njit(cache=True)
def idm_accelerations(
    x: FloatArray,
    speed: FloatArray,
    trig: FloatArray,
    ego: IntArray,
    front_of: IntArray,
    power: FloatArray,
) -> FloatArray:
    """``IDMVehicle.acceleration(ego, front)`` for flat indices (-1: none), unclipped."""
    out = np.empty(ego.size)
    for k in range(ego.size):
        out[k] = _accel(ego[k], front_of[k], power[k], x, speed, trig[2], trig[3], trig[0], trig[1])
    return out


@njit(cache=True)
def decide(
    x: FloatArray,
    speed: FloatArray,
    heading: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    target: IntArray,
    alive: BoolArray,
    is_agent: BoolArray,
    crashed: BoolArray,
    steering_offset: FloatArray,
    acceleration: FloatArray,
    agent_flat: IntArray,
    agent_offset: FloatArray,
    agent_accel: FloatArray,
    front: IntArray,
    rear: IntArray,
    trig: FloatArray,
    cand: IntArray,
    cand_lane: IntArray,
    req_pow: FloatArray,
    own_pow: FloatArray,
    n_worlds: int,
) -> NDArray[np.int8]:
    """Step 3 of ``Road.act``: MOBIL verdicts, the abort rule, accelerations.

    Writes the final target lanes into ``target`` (the caller stores them), the NPCs' and live
    agents' accelerations into ``acceleration`` and the agents' heading offsets into
    ``steering_offset`` (0 elsewhere), in place.

    Returns:
        ``(B·N,)`` int8 steering mode (:data:`MODE_KEEP`, :data:`MODE_CONTROL`,
        :data:`MODE_ZERO`).
    """
    total = x.size
    n = total // n_worlds
    accepted = mobil_verdicts(x, speed, lane, front, rear, trig, cand, cand_lane, req_pow)
    for k in range(cand.size):  # left candidates first: an accepted right lane wins
        if accepted[k]:
            target[cand[k]] = cand_lane[k]

    # abort a lane change when a vehicle ahead within the desired gap targets the same lane;
    # vehicles earlier in the list have acted already (their final target), later ones not
    cos, sin = trig[0], trig[1]
    for b in range(n_worlds):
        base = b * n
        for k in range(n):
            i = base + k
            if not (alive[i] and not is_agent[i] and not crashed[i]):
                continue
            goal = target_lane[i]
            if lane[i] == goal:
                continue
            v = speed[i]
            for kj in range(n):
                j = base + kj
                if kj == k or not alive[j] or lane[j] == goal:
                    continue
                gap = x[j] - x[i]
                if not (0 < gap):
                    continue
                dvx = v * cos[i] - speed[j] * cos[j]
                dvy = v * sin[i] - speed[j] * sin[j]
                dv = dvx * cos[i] + dvy * sin[i]
                d_star = _D0 + v * _T + v * dv / _TWO_SQRT_AB
                seen = target[j] if kj < k else target_lane[j]
                if gap < d_star and seen == goal:
                    target[i] = lane[i]
                    break

    mode = np.zeros(total, dtype=np.int8)
    vx, vy = trig[2], trig[3]
    for i in range(total):
        steering_offset[i] = 0.0
        if not alive[i] or is_agent[i] or crashed[i]:
            continue
        mode[i] = MODE_CONTROL
        accel = _accel(i, front[lane[i], i], own_pow[i], x, speed, vx, vy, cos, sin)
        if lane[i] != target[i]:
            other = _accel(i, front[target[i], i], own_pow[i], x, speed, vx, vy, cos, sin)
            accel = _minimum(accel, other)
        acceleration[i] = _minimum(_maximum(accel, -_ACC_MAX), _ACC_MAX)
    for a in range(agent_flat.size):
        i = agent_flat[a]
        if not alive[i]:
            continue
        if crashed[i]:
            mode[i] = MODE_ZERO
            acceleration[i] = 0.0
        else:
            mode[i] = MODE_CONTROL
            steering_offset[i] = agent_offset[a]
            acceleration[i] = agent_accel[a]
    return mode


@njit(cache=True)
def advance(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    steering: FloatArray,
    acceleration: FloatArray,
    beta: FloatArray,
    timer: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    n_worlds: int,
    lanes: int,
    lane_width: float,
    lane_length: float,
    dt: float,
    min_speed_npc: float,
    min_speed_agent: float,
    diagonal: float,
) -> None:
    """``Road.step(dt)`` in place: timers, ``Vehicle.step`` with ``beta = atan(tan(δ')/2)``
    (δ' the clipped steering), the closest lane, and the collision test of all pairs.

    ``impact`` is ``(B·N, 2)``.
    """
    total = x.size
    n = total // n_worlds
    for i in range(total):
        if not alive[i]:
            continue
        agent = is_agent[i]
        if not agent:
            timer[i] = timer[i] + dt
        elif not crashed[i]:  # AgentVehicle.step: braking stops an agent, never reverses
            acceleration[i] = _maximum(acceleration[i], -speed[i] / dt)
        v = speed[i]
        # Vehicle.clip_actions
        a = -1.0 * v if crashed[i] else acceleration[i]
        floor = min_speed_agent if agent else min_speed_npc
        if v > _MAX_SPEED:
            a = _minimum(a, 1.0 * (_MAX_SPEED - v))
        elif v < floor:
            a = _maximum(a, 1.0 * (floor - v))
        angle = heading[i] + beta[i]
        new_x = x[i] + v * math.cos(angle) * dt
        new_y = y[i] + v * math.sin(angle) * dt
        if has_impact[i]:
            new_x = new_x + impact[i, 0]
            new_y = new_y + impact[i, 1]
            crashed[i] = True
            has_impact[i] = False
        new_heading = heading[i] + v * math.sin(beta[i]) / _HALF_LENGTH * dt
        new_speed = v + a * dt
        if agent and new_speed < 0.0:
            new_speed = 0.0
        # RoadNetwork.get_closest_lane_index: first lane of smallest distance
        past_end = max(new_x - lane_length, 0.0)
        before_start = max(0 - new_x, 0.0)
        wrapped = ((new_heading - 0.0 + np.pi) % (2 * np.pi)) - np.pi
        angle_term = 1.0 * abs(wrapped)
        best = 0
        best_distance = abs(new_y - 0 * lane_width) + past_end + before_start + angle_term
        for lane_id in range(1, lanes):
            distance = abs(new_y - lane_id * lane_width) + past_end + before_start + angle_term
            if distance < best_distance:
                best, best_distance = lane_id, distance
        x[i], y[i], heading[i], speed[i], lane[i] = new_x, new_y, new_heading, new_speed, best
    _collide(x, y, heading, speed, crashed, impact, has_impact, alive, n_worlds, n, dt, diagonal)


@njit(cache=True)
def _corners_into(x: float, y: float, heading: float, out: FloatArray) -> None:
    """``RoadObject.polygon()`` without the closing point into ``out`` ``(4, 2)`` [m]."""
    c, s = math.cos(heading), math.sin(heading)
    lx = (-_HALF_LENGTH, -_HALF_LENGTH, _HALF_LENGTH, _HALF_LENGTH)
    ly = (-_HALF_WIDTH, _HALF_WIDTH, _HALF_WIDTH, -_HALF_WIDTH)
    for p in range(4):
        out[p, 0] = c * lx[p] + (-s) * ly[p] + x
        out[p, 1] = s * lx[p] + c * ly[p] + y


@njit(cache=True)
def sat(
    a: FloatArray,
    b: FloatArray,
    da_x: float,
    da_y: float,
    db_x: float,
    db_y: float,
) -> tuple[bool, bool, float, float]:
    """``utils.are_polygons_intersecting`` of two ``(4, 2)`` quadrilaterals displaced by
    ``d_a``, ``d_b``: ``(intersecting, will_intersect, tx, ty)`` (see :mod:`.collisions`)."""
    rel_x, rel_y = da_x - db_x, da_y - db_y
    intersecting = True
    best_abs = np.inf
    best_distance = 0.0
    best_nx = best_ny = 0.0
    for e in range(8):
        poly = a if e < 4 else b
        p = e % 4
        q = (p + 1) % 4
        nx = -poly[q, 1] + poly[p, 1]
        ny = poly[q, 0] - poly[p, 0]
        norm = math.sqrt(nx * nx + ny * ny)
        nx, ny = nx / norm, ny / norm
        min_a = max_a = a[0, 0] * nx + a[0, 1] * ny
        min_b = max_b = b[0, 0] * nx + b[0, 1] * ny
        for r in range(1, 4):
            pa = a[r, 0] * nx + a[r, 1] * ny
            pb = b[r, 0] * nx + b[r, 1] * ny
            min_a, max_a = min(min_a, pa), max(max_a, pa)
            min_b, max_b = min(min_b, pb), max(max_b, pb)
        distance = min_b - max_a if min_a < min_b else min_a - max_b
        if distance > 0:
            intersecting = False
        vp = nx * rel_x + ny * rel_y
        if vp < 0:
            min_a = min_a + vp
        else:
            max_a = max_a + vp
        distance = min_b - max_a if min_a < min_b else min_a - max_b
        if distance > 0:
            # will_intersect is False: separated when swept, so also now (the swept interval
            # holds the static one, rounding included); highway-env stops here too
            return False, False, 0.0, 0.0
        if abs(distance) < best_abs:  # first smallest, as np.argmin
            best_abs, best_distance, best_nx, best_ny = abs(distance), distance, nx, ny
    cx = (a[0, 0] + a[1, 0] + a[2, 0] + a[3, 0]) / 4 - (b[0, 0] + b[1, 0] + b[2, 0] + b[3, 0]) / 4
    cy = (a[0, 1] + a[1, 1] + a[2, 1] + a[3, 1]) / 4 - (b[0, 1] + b[1, 1] + b[2, 1] + b[3, 1]) / 4
    sign = 1.0 if cx * best_nx + cy * best_ny > 0 else -1.0
    size = abs(best_distance) * sign
    return intersecting, True, size * best_nx, size * best_ny


@njit(cache=True)
def handle_pair(
    i: int,
    j: int,
    poly_i: FloatArray,
    poly_j: FloatArray,
    speed: FloatArray,
    heading: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    dt: float,
) -> None:
    """``Vehicle.handle_collisions(other, dt)`` of one pair past the spherical pre-check, in
    place: the swept SAT test of the two boxes ``poly_i``, ``poly_j`` [m], half the
    translation as each one's pending impact [m], both crashed when they intersect now."""
    hit, will, tx, ty = sat(
        poly_i,
        poly_j,
        speed[i] * math.cos(heading[i]) * dt,
        speed[i] * math.sin(heading[i]) * dt,
        speed[j] * math.cos(heading[j]) * dt,
        speed[j] * math.sin(heading[j]) * dt,
    )
    if will:
        impact[i, 0], impact[i, 1] = tx / 2, ty / 2
        impact[j, 0], impact[j, 1] = -tx / 2, -ty / 2
        has_impact[i] = has_impact[j] = True
    if hit:
        crashed[i] = crashed[j] = True


@njit(cache=True)
def collide_span(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    lo: int,
    hi: int,
    reach_m: float,
    dt: float,
    corners: FloatArray,
    filled: BoolArray,
) -> None:
    """``Road.step``'s ``handle_collisions(other, dt)`` of every live pair ``lo <= i < j < hi``
    (one world's slots) in list order, in place: later pairs overwrite an earlier impact.

    A pair is tested when its centres are within ``reach_m + speed[i]·dt`` [m] (highway-env's
    spherical pre-check, ``reach_m`` the mean of the two diagonals). Each vehicle's box is
    computed once, when a first pair needs it, into ``corners[i − lo]`` (``filled`` marks
    them; both are scratch of at least ``hi − lo`` rows): positions do not change during the
    loop, so every pair sees the bits a fresh ``polygon()`` would give.
    """
    for k in range(hi - lo):
        filled[k] = False
    for i in range(lo, hi):
        if not alive[i]:
            continue
        reach = reach_m + speed[i] * dt
        # |dx| bounds the distance from below up to rounding: a pair this far apart in x
        # is out of reach without the square root (the margin keeps the verdict exact)
        skip = reach * (1.0 + 1e-9)
        for j in range(i + 1, hi):
            if not alive[j]:
                continue
            dx, dy = x[j] - x[i], y[j] - y[i]
            if abs(dx) > skip:
                continue
            if math.sqrt(dx * dx + dy * dy) > reach:
                continue
            a, b = i - lo, j - lo
            if not filled[a]:
                _corners_into(x[i], y[i], heading[i], corners[a])
                filled[a] = True
            if not filled[b]:
                _corners_into(x[j], y[j], heading[j], corners[b])
                filled[b] = True
            handle_pair(i, j, corners[a], corners[b], speed, heading, crashed, impact,
                        has_impact, dt)  # fmt: skip


@njit(cache=True)
def _collide(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    n_worlds: int,
    n: int,
    dt: float,
    diagonal: float,
) -> None:
    """:func:`collide_span` of every world (``n`` slots each)."""
    corners = np.empty((n, 4, 2))
    filled = np.empty(n, dtype=np.bool_)
    for b in range(n_worlds):
        collide_span(x, y, heading, speed, crashed, impact, has_impact, alive, b * n,
                     (b + 1) * n, diagonal, dt, corners, filled)  # fmt: skip


@njit(cache=True)
def recycle(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    crashed: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    ids: IntArray,
    next_id: IntArray,
    agent_slots: IntArray,
    stretch: float,
    min_gap: float,
    lane_width: float,
    preference: IntArray,
) -> BoolArray:
    """:func:`socialrow.envs.traffic.recycle` of every world, in place, list order kept.

    NPCs farther than ``stretch/2`` from the mean x of the world's live agents re-enter at the
    other end (``± stretch``) in the first lane of ``preference[lane]`` with no vehicle within
    ``min_gap`` of the new x, centred, heading 0; each moved vehicle gets the metrics id
    ``next_id[b]`` (incremented). ``x`` … ``is_agent`` and ``ids`` are ``(B, N)``.

    Returns:
        ``(B, N)`` bool mask of the moved vehicles.
    """
    n_worlds, n = x.shape
    moved = np.zeros((n_worlds, n), dtype=np.bool_)
    half = stretch / 2
    for b in range(n_worlds):
        total = 0.0
        live = 0
        for a in range(agent_slots.shape[1]):
            k = agent_slots[b, a]
            if alive[b, k]:
                total += x[b, k]  # left to right, as the highway engine's sum()
                live += 1
        if live == 0:
            continue
        centre = total / live
        for k in range(n):
            if not alive[b, k] or is_agent[b, k] or crashed[b, k]:
                continue
            old = x[b, k]
            if not (old < centre - half or old > centre + half):
                continue
            new_x = old + stretch if old < centre - half else old - stretch
            for option in range(preference.shape[1]):
                lane_id = preference[lane[b, k], option]
                blocked = False
                for j in range(n):
                    near = not (abs(x[b, j] - new_x) >= min_gap)
                    if alive[b, j] and lane[b, j] == lane_id and near:
                        blocked = True
                        break
                if not blocked:
                    x[b, k], y[b, k], heading[b, k] = new_x, lane_id * lane_width, 0.0
                    lane[b, k] = target_lane[b, k] = lane_id
                    moved[b, k] = True
                    ids[b, k] = next_id[b]
                    next_id[b] += 1
                    break
    return moved


@njit(cache=True)
def apply_steering(
    mode: NDArray[np.int8], angle: FloatArray, max_angle: float, steering: FloatArray
) -> None:
    """The end of step 4: each slot's steering [rad] by its mode, in place — the angle
    ``angle`` clipped to ±``max_angle`` (``np.minimum(np.maximum(…))``, as
    ``steering_control`` clips it) for :data:`MODE_CONTROL`, 0 for :data:`MODE_ZERO`, kept
    for :data:`MODE_KEEP`."""
    for i in range(mode.size):
        if mode[i] == MODE_CONTROL:
            steering[i] = _minimum(_maximum(angle[i], -max_angle), max_angle)
        elif mode[i] == MODE_ZERO:
            steering[i] = 0.0


@njit(cache=True)
def max_alive_x(
    x: FloatArray,
    alive: BoolArray,
) -> float:
    """The largest x of a live vehicle (-inf if none)."""
    best = -np.inf
    for i in range(x.size):
        if alive[i] and x[i] > best:
            best = x[i]
    return best


@njit(cache=True)
def world_lane_leaders(
    x: FloatArray, lane: IntArray, alive: BoolArray, lanes: int, length: float
) -> tuple[IntArray, FloatArray]:
    """Same-lane leaders of every slot of every world (``metrics.lane_leaders`` per world).

    In each world and lane, the live slots ordered by ``x`` (ties in slot order: a stable
    sort); each slot's leader is the next one, its gap ``(x_lead − L/2) − (x + L/2)`` [m].
    A hand loop: one small sort per (world, lane) instead of two sorts of all B·N rows.

    Args:
        x: ``(B, N)`` centre x [m]; ``lane``: ``(B, N)`` lanes; ``alive``: ``(B, N)``.
        lanes: lanes of the road; ``length``: vehicle length [m].

    Returns:
        ``(leader, gap)``: flat ``(B·N,)`` leader slots (−1 without) and gaps (inf without).
    """
    n_worlds, n = x.shape
    leader = np.full(n_worlds * n, -1, dtype=np.int64)
    gap = np.full(n_worlds * n, np.inf)
    rows = np.empty(n, dtype=np.int64)
    keys = np.empty(n)
    half = 0.5 * length
    for b in range(n_worlds):
        for ln in range(lanes):
            m = 0
            for k in range(n):
                if alive[b, k] and lane[b, k] == ln:
                    rows[m] = k
                    keys[m] = x[b, k]
                    m += 1
            if m < 2:
                continue
            order = np.argsort(keys[:m], kind="mergesort")  # stable: ties in slot order
            for q in range(m - 1):
                fol, lead = rows[order[q]], rows[order[q + 1]]
                leader[b * n + fol] = b * n + lead
                gap[b * n + fol] = (x[b, lead] - half) - (x[b, fol] + half)
    return leader, gap


@njit(cache=True)
def world_frame(
    alive: BoolArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    ids: IntArray,
    target_lane: IntArray,
    crashed: BoolArray,
    slots: IntArray,
    start_x: FloatArray,
    lane_width: float,
    half_lane_width: float,
    x_min: float,
    x_max: float,
) -> tuple[IntArray, FloatArray, IntArray, FloatArray, IntArray, NDArray[np.bool_]]:
    """One world's frame for the episode layer (:class:`~.episode.WorldEpisode`): the live
    slots' columns and its agents' columns, in one pass instead of ~20 gathers.

    Args:
        alive, x, y, heading, speed, lane, ids, target_lane, crashed: ``(N,)`` one world's
            slots (centres [m], headings [rad], speeds [m/s]).
        slots: ``(A,)`` the live agents' slots; ``start_x``: ``(A,)`` their x at reset [m].
        lane_width: lane width [m]; ``half_lane_width``: its half, and ``x_min``, ``x_max``
            the x bounds of ``on_road`` [m] (as :func:`.kinematics.on_road` computes them).

    Returns:
        ``rows`` ``(n,)``: the live slots in slot order (``np.nonzero``); ``frame``
        ``(5, n)``: their x, y, heading, speed and x again (the lane coordinate ``s``);
        ``frame_int`` ``(2, n)``: their lanes and metrics ids; ``agent`` ``(3, A)``: the
        agents' y, speed and progress ``x − start_x`` [m]; ``agent_int`` ``(2, A)``: their
        lanes and target lanes; ``agent_flags`` ``(2, A)``: crashed and ``on_road``
        (``|y − lane · width| <= width/2`` and ``x_min <= x < x_max``).
    """
    m = 0
    for k in range(alive.shape[0]):
        if alive[k]:
            m += 1
    rows = np.empty(m, dtype=np.int64)
    frame = np.empty((5, m))
    frame_int = np.empty((2, m), dtype=np.int64)
    r = 0
    for k in range(alive.shape[0]):
        if alive[k]:
            rows[r] = k
            frame[0, r], frame[1, r], frame[4, r] = x[k], y[k], x[k]
            frame[2, r], frame[3, r] = heading[k], speed[k]
            frame_int[0, r], frame_int[1, r] = lane[k], ids[k]
            r += 1
    a = slots.shape[0]
    agent = np.empty((3, a))
    agent_int = np.empty((2, a), dtype=np.int64)
    agent_flags = np.empty((2, a), dtype=np.bool_)
    for i in range(a):
        k = slots[i]
        agent[0, i], agent[1, i] = y[k], speed[k]
        agent[2, i] = x[k] - start_x[i]
        agent_int[0, i], agent_int[1, i] = lane[k], target_lane[k]
        agent_flags[0, i] = crashed[k]
        lateral = y[k] - lane[k] * lane_width
        agent_flags[1, i] = abs(lateral) <= half_lane_width and x_min <= x[k] and x[k] < x_max
    return rows, frame, frame_int, agent, agent_int, agent_flags
