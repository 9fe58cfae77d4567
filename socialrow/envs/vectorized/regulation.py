"""highway-env's ``RegulatedRoad`` right-of-way rule on lane graphs, as compiled functions.

A ``RegulatedRoad`` (``highway_env.road.regulation``, the road of socialrow's network
scenarios) calls ``enforce_road_rules`` at the start of every ``step(dt)`` whose step count
(incremented first) is a multiple of ``int(1 / dt / REGULATION_FREQUENCY)`` — every 5th step at
socialrow's ``dt = 0.1`` s, every 7th (0.467 s, not 0.5 s) at highway-env's 15 Hz — before the
vehicles move. The functions here transcribe that call for one world's N vehicle slots
(``road.vehicles`` order; ``alive`` False for slots not on the road) and its lanes as
:class:`~socialrow.envs.vectorized.lanes.LaneTables`:

* :func:`predict_along_route` — ``ControlledVehicle.predict_trajectory_constant_speed(times)``:
  ``s`` the vehicle's coordinate on its *current* lane (``vehicle.lane``) plus ``speed · t``,
  placed by ``RoadNetwork.position_heading_along_route`` on the remaining route
  (``vehicle.route``, or ``[vehicle.lane_index]`` when it is empty): from the route's head,
  whatever road that is, ``s`` minus each lane's length while it exceeds it and a route entry
  is left, the last lane extrapolated past its end. ``follow_road`` pops the head 2.5 m before
  the end of the target lane (``after_end``), while the vehicle is still on it: until its
  closest lane changes, the current lane's ``s`` (≈ its length) is measured from the start of
  the *next* road, and the prediction jumps tens of metres ahead (a vehicle about to enter a
  junction is predicted beyond it). A route entry with lane id ``None`` takes the current
  lane's id (the check against the *current* road's lane count always passes); an id the
  route's road does not have raises ``IndexError`` as highway-env's ``get_lane`` does.
* :func:`is_conflict_possible` — at each prediction time, the spherical pre-check
  ``|p_j − p_i| > LENGTH_i`` (the *first* vehicle's length), then ``rotated_rectangles_intersect``
  of the boxes ``1.5·LENGTH × 0.9·WIDTH`` along the predicted headings; the first time they
  intersect is a conflict. ``utils.point_in_rotated_rectangle`` rotates ``point − centre`` by
  ``+angle`` where the box frame needs ``−angle``: the box tested is the one at heading
  ``−angle`` (the true box mirrored about the x axis through its centre), the same only for
  headings that are multiples of π/2. The test is transcribed as it is (nine points
  of each box — corners, centre, edge midpoints — inside the other, inclusive bounds).
* :func:`respect_priorities` — the lane of higher ``priority`` (of the vehicles' current lanes)
  goes first; on equal priorities the vehicle *behind* yields: ``i`` if ``front_distance_to``
  from ``i`` to ``j`` exceeds the one from ``j`` to ``i`` (``direction_i · (p_j − p_i)``, the
  vehicles' own headings), else ``j`` (ties: ``j``).
* :func:`conflicts` — both, for every live pair ``i < j`` in slot order.
* :func:`enforce_road_rules` — the whole call, in place: first every yielding vehicle whose
  ``yield_timer ≥ YIELD_DURATION · REGULATION_FREQUENCY`` (always, with highway-env's
  ``YIELD_DURATION = 0``) stops yielding and gets its current lane's speed limit as target
  speed, the others count ``yield_timer`` up; then each conflict's yielding vehicle, if it
  ``can_yield`` (a ``ControlledVehicle`` that is not an ``MDPVehicle``: highway-env's
  ``IDMVehicle`` *and* socialrow's ``AgentVehicle``, whose own acceleration command ignores
  the target speed; socialrow reports its ``is_yielding`` as ``must_yield``), gets
  ``target_speed = 0``, ``is_yielding`` and ``yield_timer = 0``. Every pair sets the same
  three values, so the order of the pairs does not change the result (it is kept anyway);
  nothing reads ``target_speed`` or ``is_yielding`` between pairs.
* :func:`enforce_road_rules_many` — the same for B worlds of one network (``(B, N)`` arrays).
* :func:`regulation_period`, :func:`regulation_due` — the cadence of ``RegulatedRoad.step``.

Every vehicle of the road must be a ``ControlledVehicle`` (highway-env calls
``predict_trajectory_constant_speed`` on each; a plain ``Vehicle`` raises ``AttributeError``).
Not covered: ``yielding_vehicle.color`` (rendering; highway-env's ``delattr(v, "color")``
raises if a yielding vehicle lost that attribute).

Floats: highway-env's operations in its order, with plain products where it calls ``np.dot``,
``np.linalg.norm`` and ``@`` (BLAS, which may fuse a multiply-add): predictions agree to ~1e-12
m; a verdict could differ only for a point within an ulp of a box edge or a distance within an
ulp of ``LENGTH`` (none in the tests' states).

Why hand-written loops: numba, because the rule is O(N²) pairs × 11 times × 18 point-in-box
tests with early exits, on lane geometry of three kinds; highway-env's Python loop costs ~1 s
per call on town's 100 vehicles, and no maintained library offers it on arrays.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from highway_env.road.regulation import RegulatedRoad
from numba import njit

from socialrow.envs.vectorized.lanes import (
    FIRST_LANE,
    LANE_COUNT,
    LANE_ID,
    LENGTH,
    PRIORITY,
    ROAD,
    SPEED_LIMIT,
    LaneTables,
    heading_at,
    local_coordinates,
    position,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

_CONFLICT_DEFAULTS = inspect.signature(RegulatedRoad.is_conflict_possible).parameters
REGULATION_FREQUENCY_HZ = int(RegulatedRoad.REGULATION_FREQUENCY)
"""``RegulatedRoad.REGULATION_FREQUENCY``: rule calls per second, nominally [Hz]."""
YIELD_DURATION_S = float(RegulatedRoad.YIELD_DURATION)
"""``RegulatedRoad.YIELD_DURATION``: how long a vehicle keeps yielding [s] (0: until the next
call that finds no conflict for it)."""
HORIZON_S = float(_CONFLICT_DEFAULTS["horizon"].default)
"""``is_conflict_possible``'s prediction horizon [s]."""
TIME_STEP_S = float(_CONFLICT_DEFAULTS["step"].default)
"""``is_conflict_possible``'s prediction step [s]."""
PREDICTION_TIMES_S: FloatArray = np.arange(
    _CONFLICT_DEFAULTS["step"].default,
    _CONFLICT_DEFAULTS["horizon"].default,
    _CONFLICT_DEFAULTS["step"].default,
)
"""``np.arange(step, horizon, step)``: the rule's prediction times 0.25 … 2.75 s [s]."""
PREDICTION_TIMES_S.setflags(write=False)
BOX_LENGTH_FACTOR = 1.5
"""The conflict box is ``1.5 · LENGTH`` long (literal of ``is_conflict_possible``) [-]."""
BOX_WIDTH_FACTOR = 0.9
"""… and ``0.9 · WIDTH`` wide [-]."""

_TIMES = np.array(PREDICTION_TIMES_S)  # a global array: numba freezes it as a constant


# --- predictions ----------------------------------------------------------------------------


@njit(cache=True)
def route_lane(t: LaneTables, road: int, lane_id: int, current: int) -> int:
    """``_get_route_head_with_id`` and ``get_lane`` of ``position_heading_along_route``.

    Args:
        t: the lane tables.
        road: road code of the route entry.
        lane_id: its lane id, −1 for ``None``.
        current: code of the vehicle's current lane (``vehicle.lane_index``).

    Returns:
        The lane code of ``(road, id)``; ``None`` is the current lane's id, or 0 if the current
        road had fewer lanes (it never has: the current lane is one of them).

    Raises:
        IndexError: for an id the road does not have (highway-env's ``get_lane``).
    """
    if lane_id < 0:
        current_id = t.lane_graph[current, LANE_ID]
        current_count = t.road_graph[t.lane_graph[current, ROAD], LANE_COUNT]
        lane_id = current_id if current_id < current_count else 0
    if lane_id >= t.road_graph[road, LANE_COUNT]:
        raise IndexError("route lane id out of range of its road (highway-env's get_lane)")
    return t.road_graph[road, FIRST_LANE] + lane_id


@njit(cache=True)
def predict_along_route(
    t: LaneTables,
    lane: int,
    x: float,
    y: float,
    speed: float,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: int,
    head: int,
    times: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """``vehicle.predict_trajectory_constant_speed(times)`` (see the module docstring).

    Args:
        t: the lane tables.
        lane: the vehicle's current lane code (``vehicle.lane_index``).
        x: vehicle centre x [m].
        y: vehicle centre y [m].
        speed: vehicle speed [m/s].
        route_roads: road codes of the route (:meth:`LaneArrays.encode_route`).
        route_ids: lane ids of the route, −1 for ``None``.
        route_length: number of valid route entries.
        head: index of the route's first entry not yet consumed (``vehicle.route[0]``).
        times: ``(T,)`` prediction times [s].

    Returns:
        ``(x, y, heading, lane)`` ``(T,)``: predicted centre [m], heading (the lane's at the
        predicted ``s``, not wrapped) [rad], and the lane code it was placed on.

    Raises:
        IndexError: a route entry's lane id its road does not have (see :func:`route_lane`).
    """
    s0, _ = local_coordinates(t, lane, x, y)
    n = times.size
    px, py, ph = np.empty(n), np.empty(n), np.empty(n)
    placed = np.empty(n, np.int64)
    own = head >= route_length  # `self.route or [self.lane_index]`
    last = route_length - 1
    for k in range(n):  # one walk along the route per time: a hand loop (module docstring)
        s = s0 + speed * times[k]
        if own:
            code = lane
        else:
            e = head
            code = route_lane(t, route_roads[e], route_ids[e], lane)
            while e < last and s > t.geometry[code, LENGTH]:
                s -= t.geometry[code, LENGTH]
                e += 1
                code = route_lane(t, route_roads[e], route_ids[e], lane)
        px[k], py[k] = position(t, code, s, 0.0)
        ph[k] = heading_at(t, code, s)
        placed[k] = code
    return px, py, ph, placed


@njit(cache=True)
def predict_along_route_many(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    speed: FloatArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    head: IntArray,
    times: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, IntArray]:
    """:func:`predict_along_route` of each vehicle ``i`` (route row ``i`` of the ``(N, R)``
    ``route_roads``/``route_ids``): ``(x, y, heading, lane)`` ``(N, T)`` [m, m, rad, -]."""
    n, m = lane.size, times.size
    px, py, ph = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    placed = np.empty((n, m), np.int64)
    for i in range(n):  # hand loop: see the module docstring
        px[i], py[i], ph[i], placed[i] = predict_along_route(
            t, lane[i], x[i], y[i], speed[i], route_roads[i], route_ids[i], route_length[i],
            head[i], times,
        )  # fmt: skip
    return px, py, ph, placed


# --- the rotated-rectangle test -------------------------------------------------------------


@njit(cache=True)
def point_in_rotated_rectangle(
    px: float,
    py: float,
    cx: float,
    cy: float,
    length: float,
    width: float,
    angle: float,
) -> bool:
    """``utils.point_in_rotated_rectangle``: ``R(+angle) · (p − c)`` within
    ``[−length/2, length/2] × [−width/2, width/2]`` (bounds included; lengths [m], angle [rad]).

    highway-env's rotation sign, kept: the box frame would need ``R(−angle)``.
    """
    c, s = math.cos(angle), math.sin(angle)
    dx, dy = px - cx, py - cy
    u = c * dx + -s * dy
    v = s * dx + c * dy
    return -length / 2 <= u and u <= length / 2 and -width / 2 <= v and v <= width / 2


@njit(cache=True)
def has_corner_inside(
    cx1: float,
    cy1: float,
    length1: float,
    width1: float,
    angle1: float,
    cx2: float,
    cy2: float,
    length2: float,
    width2: float,
    angle2: float,
) -> bool:
    """``utils.has_corner_inside(rect1, rect2)``: one of ``rect_corners(rect1,
    include_midpoints=True, include_center=True)`` (4 corners, the centre, 4 edge midpoints)
    inside rect2 (:func:`point_in_rotated_rectangle`). Centres [m], sizes [m], angles [rad]."""
    half_l, half_w = length1 / 2, width1 / 2
    c, s = math.cos(angle1), math.sin(angle1)
    for k in range(9):  # rect_corners' order; the first point inside decides (any)
        if k == 0:
            a, b = -half_l, -half_w
        elif k == 1:
            a, b = -half_l, half_w
        elif k == 2:
            a, b = half_l, half_w
        elif k == 3:
            a, b = half_l, -half_w
        elif k == 4:
            a, b = 0.0, 0.0
        elif k == 5:
            a, b = -half_l, 0.0
        elif k == 6:
            a, b = half_l, 0.0
        elif k == 7:
            a, b = 0.0, -half_w
        else:
            a, b = 0.0, half_w
        # (rotation @ corners.T).T + centre
        x = c * a + -s * b + cx1
        y = s * a + c * b + cy1
        if point_in_rotated_rectangle(x, y, cx2, cy2, length2, width2, angle2):
            return True
    return False


@njit(cache=True)
def rotated_rectangles_intersect(
    cx1: float,
    cy1: float,
    length1: float,
    width1: float,
    angle1: float,
    cx2: float,
    cy2: float,
    length2: float,
    width2: float,
    angle2: float,
) -> bool:
    """``utils.rotated_rectangles_intersect``: a point of either box inside the other
    (:func:`has_corner_inside` both ways). Centres [m], sizes [m], angles [rad]."""
    return has_corner_inside(
        cx1, cy1, length1, width1, angle1, cx2, cy2, length2, width2, angle2
    ) or has_corner_inside(cx2, cy2, length2, width2, angle2, cx1, cy1, length1, width1, angle1)


# --- conflicts and priorities ---------------------------------------------------------------


@njit(cache=True)
def is_conflict_possible(
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    length: FloatArray,
    width: FloatArray,
    i: int,
    j: int,
) -> bool:
    """``RegulatedRoad.is_conflict_possible(v_i, v_j)`` on predicted trajectories.

    Args:
        px: ``(N, T)`` predicted x (:func:`predict_along_route_many`) [m].
        py: ``(N, T)`` predicted y [m].
        ph: ``(N, T)`` predicted heading [rad].
        length: ``(N,)`` ``vehicle.LENGTH`` [m].
        width: ``(N,)`` ``vehicle.WIDTH`` [m].
        i: first vehicle's slot (its length bounds the spherical pre-check).
        j: second vehicle's slot.
    """
    for k in range(px.shape[1]):  # zip over times, first hit returns
        dx, dy = px[j, k] - px[i, k], py[j, k] - py[i, k]
        if math.sqrt(dx * dx + dy * dy) > length[i]:  # fast spherical pre-check
            continue
        if rotated_rectangles_intersect(
            px[i, k], py[i, k], BOX_LENGTH_FACTOR * length[i], BOX_WIDTH_FACTOR * width[i],
            ph[i, k], px[j, k], py[j, k], BOX_LENGTH_FACTOR * length[j],
            BOX_WIDTH_FACTOR * width[j], ph[j, k],
        ):  # fmt: skip
            return True
    return False


@njit(cache=True)
def front_distance_to(x: FloatArray, y: FloatArray, heading: FloatArray, i: int, j: int) -> float:
    """``v_i.front_distance_to(v_j)``: ``direction_i · (p_j − p_i)`` [m] (headings [rad])."""
    return math.cos(heading[i]) * (x[j] - x[i]) + math.sin(heading[i]) * (y[j] - y[i])


@njit(cache=True)
def respect_priorities(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    i: int,
    j: int,
) -> int:
    """``RegulatedRoad.respect_priorities(v_i, v_j)``: the slot of the vehicle that yields.

    The current lane of lower ``priority`` yields; on equal priorities the vehicle behind:
    ``i`` if ``front_distance_to(i → j) > front_distance_to(j → i)``, else ``j``.

    Args:
        t: the lane tables.
        lane: ``(N,)`` current lane codes.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        i: first vehicle's slot.
        j: second vehicle's slot.
    """
    priority_i = t.lane_graph[lane[i], PRIORITY]
    priority_j = t.lane_graph[lane[j], PRIORITY]
    if priority_i > priority_j:
        return j
    if priority_i < priority_j:
        return i
    if front_distance_to(x, y, heading, i, j) > front_distance_to(x, y, heading, j, i):
        return i
    return j


@njit(cache=True)
def conflicts(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    length: FloatArray,
    width: FloatArray,
    px: FloatArray,
    py: FloatArray,
    ph: FloatArray,
    alive: BoolArray,
) -> tuple[IntArray, IntArray, IntArray]:
    """Every possible conflict of ``enforce_road_rules``' pair loop, in its order.

    Args:
        t: the lane tables.
        lane: ``(N,)`` current lane codes.
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        length: ``(N,)`` ``vehicle.LENGTH`` [m].
        width: ``(N,)`` ``vehicle.WIDTH`` [m].
        px: ``(N, T)`` predicted x [m] (:func:`predict_along_route_many` at the rule's times).
        py: ``(N, T)`` predicted y [m].
        ph: ``(N, T)`` predicted heading [rad].
        alive: ``(N,)`` slots on the road (the others are not in ``road.vehicles``).

    Returns:
        ``(first, second, yielding)`` ``(K,)`` slots: each live pair ``first < second`` for
        which :func:`is_conflict_possible` holds, in the pair loop's order, and
        :func:`respect_priorities`' verdict.
    """
    n = lane.size
    first = np.empty(n * (n - 1) // 2, np.int64)
    second = np.empty_like(first)
    yielding = np.empty_like(first)
    count = 0
    for i in range(n):  # the pair loop of enforce_road_rules, in list order
        if not alive[i]:
            continue
        for j in range(i + 1, n):
            if alive[j] and is_conflict_possible(px, py, ph, length, width, i, j):
                first[count], second[count] = i, j
                yielding[count] = respect_priorities(t, lane, x, y, heading, i, j)
                count += 1
    return first[:count], second[:count], yielding[:count]


@njit(cache=True)
def enforce_road_rules(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    length: FloatArray,
    width: FloatArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    head: IntArray,
    can_yield: BoolArray,
    alive: BoolArray,
    target_speed: FloatArray,
    is_yielding: BoolArray,
    yield_timer: IntArray,
    yield_duration_s: float = YIELD_DURATION_S,
    frequency_hz: float = REGULATION_FREQUENCY_HZ,
) -> tuple[IntArray, IntArray, IntArray]:
    """``RegulatedRoad.enforce_road_rules()``: updates ``target_speed``, ``is_yielding`` and
    ``yield_timer`` in place (see the module docstring for the two passes).

    Args:
        t: the lane tables.
        lane: ``(N,)`` current lane codes (``vehicle.lane_index``).
        x: ``(N,)`` centre x [m].
        y: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        speed: ``(N,)`` speed [m/s].
        length: ``(N,)`` ``vehicle.LENGTH`` [m].
        width: ``(N,)`` ``vehicle.WIDTH`` [m].
        route_roads: ``(N, R)`` road codes of the routes (``vehicle.route`` from ``head``).
        route_ids: ``(N, R)`` lane ids of the routes, −1 for ``None``.
        route_length: ``(N,)`` valid route entries.
        head: ``(N,)`` first route entry not yet consumed.
        can_yield: ``(N,)`` a ``ControlledVehicle`` that is not an ``MDPVehicle``.
        alive: ``(N,)`` slots on the road; the others are left unchanged.
        target_speed: ``(N,)`` target speed [m/s] (updated).
        is_yielding: ``(N,)`` ``getattr(vehicle, "is_yielding", False)`` (updated).
        yield_timer: ``(N,)`` calls since the vehicle last started yielding (updated).
        yield_duration_s: ``RegulatedRoad.YIELD_DURATION`` [s].
        frequency_hz: ``RegulatedRoad.REGULATION_FREQUENCY`` [Hz].

    Returns:
        :func:`conflicts`' ``(first, second, yielding)``.

    Raises:
        IndexError: a route entry's lane id its road does not have (:func:`route_lane`).
    """
    n = lane.size
    release = yield_duration_s * frequency_hz
    for i in range(n):  # unfreeze previous yielding vehicles
        if alive[i] and is_yielding[i]:
            if yield_timer[i] >= release:
                target_speed[i] = t.geometry[lane[i], SPEED_LIMIT]
                is_yielding[i] = False
            else:
                yield_timer[i] += 1
    m = _TIMES.size
    px, py, ph = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
    for i in range(n):  # predictions once per vehicle (highway-env: once per pair, same values)
        if alive[i]:
            px[i], py[i], ph[i], _ = predict_along_route(
                t, lane[i], x[i], y[i], speed[i], route_roads[i], route_ids[i],
                route_length[i], head[i], _TIMES,
            )  # fmt: skip
    first, second, yielding = conflicts(t, lane, x, y, heading, length, width, px, py, ph, alive)
    for k in range(yielding.size):  # in the pair loop's order
        v = yielding[k]
        if can_yield[v]:
            target_speed[v] = 0.0
            is_yielding[v] = True
            yield_timer[v] = 0
    return first, second, yielding


@njit(cache=True)
def enforce_road_rules_many(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    length: FloatArray,
    width: FloatArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    head: IntArray,
    can_yield: BoolArray,
    alive: BoolArray,
    target_speed: FloatArray,
    is_yielding: BoolArray,
    yield_timer: IntArray,
    yield_duration_s: float = YIELD_DURATION_S,
    frequency_hz: float = REGULATION_FREQUENCY_HZ,
) -> IntArray:
    """:func:`enforce_road_rules` of B worlds on one network: the arguments of
    :func:`enforce_road_rules` with a leading world axis (``(B, N)``; routes ``(B, N, R)``),
    ``target_speed``/``is_yielding``/``yield_timer`` updated in place.

    Returns:
        ``(B,)`` number of possible conflicts found in each world.

    Raises:
        IndexError: a route entry's lane id its road does not have (:func:`route_lane`).
    """
    found = np.zeros(lane.shape[0], np.int64)
    for b in range(lane.shape[0]):  # worlds are independent: one call each
        first, _, _ = enforce_road_rules(
            t, lane[b], x[b], y[b], heading[b], speed[b], length[b], width[b], route_roads[b],
            route_ids[b], route_length[b], head[b], can_yield[b], alive[b], target_speed[b],
            is_yielding[b], yield_timer[b], yield_duration_s, frequency_hz,
        )  # fmt: skip
        found[b] = first.size
    return found


# --- cadence --------------------------------------------------------------------------------


def regulation_period(dt_s: float, frequency_hz: int = REGULATION_FREQUENCY_HZ) -> int:
    """``int(1 / dt / REGULATION_FREQUENCY)``: steps between rule calls [-] (dt [s]; 0 for
    ``dt > 1 / frequency``, where highway-env's ``step`` raises ``ZeroDivisionError``)."""
    return int(1 / dt_s / frequency_hz)


def regulation_due(steps: int, dt_s: float, frequency_hz: int = REGULATION_FREQUENCY_HZ) -> bool:
    """Whether ``RegulatedRoad.step(dt)`` calls ``enforce_road_rules``.

    Args:
        steps: ``road.steps`` *after* ``step``'s increment (the k-th call has ``steps == k``).
        dt_s: the step's ``dt`` [s].
        frequency_hz: ``RegulatedRoad.REGULATION_FREQUENCY`` [Hz].

    Raises:
        ZeroDivisionError: for ``dt > 1 / frequency``, as highway-env.
    """
    return steps % regulation_period(dt_s, frequency_hz) == 0


__all__ = [
    "BOX_LENGTH_FACTOR",
    "BOX_WIDTH_FACTOR",
    "HORIZON_S",
    "PREDICTION_TIMES_S",
    "REGULATION_FREQUENCY_HZ",
    "TIME_STEP_S",
    "YIELD_DURATION_S",
    "conflicts",
    "enforce_road_rules",
    "enforce_road_rules_many",
    "front_distance_to",
    "has_corner_inside",
    "is_conflict_possible",
    "point_in_rotated_rectangle",
    "predict_along_route",
    "predict_along_route_many",
    "regulation_due",
    "regulation_period",
    "respect_priorities",
    "rotated_rectangles_intersect",
    "route_lane",
]
