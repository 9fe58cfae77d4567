"""B worlds on one lane graph stepping as highway-env's ``RegulatedRoad.act(); .step(dt)``.

:class:`GraphWorld` holds the :class:`~socialrow.envs.vectorized.graph_state.GraphState` of B
worlds on one network (``merge``, ``intersection``, ``roundabout``, ``town``: a highway-env
``RegulatedRoad`` of ``IDMVehicle`` s and socialrow ``AgentVehicle`` s) and advances every world
by one step of ``dt_s`` in one compiled pass (:func:`step_worlds`, a loop over worlds calling
:func:`step_world`):

1. **act** (``Road.act``), vehicle by vehicle in list order, each seeing the others' state as
   updated so far (positions change only in ``step``; the target lanes of the vehicles that
   acted earlier are the new ones, as the MOBIL abort rule reads them):

   * an ``IDMVehicle`` (``IDMVehicle.act``): a crashed one returns, keeping its last action;
     otherwise ``follow_road`` (the route consumed by ``next_lane``: ``route_head``
     advances), ``change_lane_policy`` (abort rule, ``LANE_CHANGE_DELAY`` timer, MOBIL over the
     reachable side lanes), ``steering_control`` to the target lane, clipped, and the IDM
     acceleration (the lower of the own and the target lane's during a lane change), clipped;
   * an ``AgentVehicle`` (``AgentVehicle.act``): crashed, a zero action; otherwise
     ``follow_road``, then its held maneuver's side lane of the lane it occupies as target,
     unless ``lane_change_in_progress``, only if the road has that lane and it
     ``is_reachable_from`` the vehicle's position; ``offset_steering_control`` with its heading
     offset; its acceleration command.

2. **step** (``RegulatedRoad.step``): ``steps += 1``; ``enforce_road_rules`` when
   ``steps % int(1 / dt / REGULATION_FREQUENCY) == 0``
   (:func:`~socialrow.envs.vectorized.regulation.enforce_road_rules`); then every vehicle's
   ``step`` in list order — an ``IDMVehicle``'s timer ``+= dt``; an ``AgentVehicle``'s braking
   floor ``−speed/dt`` while not crashed; ``Vehicle.clip_actions`` (a crashed vehicle: steering
   0 and acceleration ``−speed``; the ``MAX_SPEED``/``MIN_SPEED`` bounds), written back into
   the stored action as highway-env does; the bicycle model; a pending impact added to the
   position, marking the vehicle crashed; an agent's speed floored at 0; the closest lane with
   heading (``get_closest_lane_index``) — then ``handle_collisions`` of every pair ``i < j`` in
   list order: the spherical pre-check ``|p_j − p_i| > (diag_i + diag_j)/2 + v_i·dt``, the
   swept separating-axis test (``utils.are_polygons_intersecting``, :func:`.kernels.sat` on
   :func:`.kernels._corners`), impacts ``±translation/2`` (a later pair overwrites) and
   ``crashed`` for overlapping boxes. Every vehicle is ``collidable``, ``solid`` and
   ``check_collisions`` (highway-env's defaults; socialrow never changes them) and the road has
   no ``objects``.

List order. highway-env's order (``road.vehicles``) decides the tie rules of the neighbour
search, the pairs of the rule and of the collision test, and who acts first. The kernels of
:mod:`.graph_kernels` and :mod:`.regulation` scan slots in slot order, so when some world's
slots are reused (``order`` not increasing with the slot) :meth:`GraphWorld.step` permutes the
arrays into list order (live slots by ``order``, dead ones after), steps, and permutes back.

Not covered: ``road.objects`` (obstacles), vehicle classes other than ``IDMVehicle`` and
``AgentVehicle`` (refused by :func:`~socialrow.envs.vectorized.graph_state.load_road`), an
``IDMVehicle`` with ``enable_lane_change`` False (socialrow builds none), other vehicle sizes,
``neighbour_vehicles_connected_lanes`` True (an argument, untested against highway-env here),
``record_history``, and ``YIELDING_COLOR`` (rendering).

Floats: the operations of highway-env in its order; numba's ``atan``/``tan``/``asin``/``**`` and
plain products stand for NumPy's ``arctan``/``tan``/``arcsin``/``power``/``dot``/``norm``, which
may differ in the last bit, so states agree with highway-env to ~1e-12 (the tests use 1e-9); a
decision within that rounding of its threshold (two lanes equally close, boxes just touching)
may go the other way.

Why hand-written loops: numba, because one world step is highway-env's vehicle-by-vehicle act
(each vehicle reading the others' updated targets), a sequential bicycle update with a lane
search over every lane, and an O(N²) pair loop whose later pairs overwrite earlier impacts;
none of this is whole-array arithmetic, and no maintained library steps highway-env's models
on arrays.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from numba import njit

from socialrow.envs.vectorized.graph_kernels import (
    change_lane_policy,
    follow_road,
    idm_command,
    steering_control,
)
from socialrow.envs.vectorized.graph_state import GraphState, load_road, road_view, stable_argsort
from socialrow.envs.vectorized.kernels import collide_span
from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.lanes import (
    FIRST_LANE,
    LANE_COUNT,
    LANE_ID,
    ROAD,
    LaneArrays,
    LaneTables,
    closest_lane,
    heading_at,
    is_reachable_from,
    local_coordinates,
)
from socialrow.envs.vectorized.regulation import (
    REGULATION_FREQUENCY_HZ,
    YIELD_DURATION_S,
    enforce_road_rules,
    regulation_period,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray
from socialrow.envs.vehicles import (
    ACCELERATION_BOUND_MPS2,
    LANE_CHANGE_APPROACH_MPS,
    MANEUVER_KEEP,
    MANEUVER_LEFT,
    STEERING_BOUND_RAD,
    AgentVehicle,
)

NPC_MAX_SPEED_MPS = float(IDMVehicle.MAX_SPEED)
"""``IDMVehicle.MAX_SPEED`` [m/s]."""
NPC_MIN_SPEED_MPS = float(IDMVehicle.MIN_SPEED)
"""``IDMVehicle.MIN_SPEED`` [m/s] (highway-env's −40: an NPC may reverse)."""
AGENT_MAX_SPEED_MPS = float(AgentVehicle.MAX_SPEED)
"""``AgentVehicle.MAX_SPEED`` [m/s]."""
AGENT_MIN_SPEED_MPS = float(AgentVehicle.MIN_SPEED)
"""``AgentVehicle.MIN_SPEED`` [m/s] (0: braking stops an agent)."""
DIAGONAL_M = float(np.sqrt(LENGTH_M**2 + WIDTH_M**2))
"""``RoadObject.diagonal`` of highway-env's vehicle size [m]."""
_HALF_LENGTH = LENGTH_M / 2
_REACH = (DIAGONAL_M + DIAGONAL_M) / 2  # (self.diagonal + other.diagonal) / 2
_FREQUENCY = float(REGULATION_FREQUENCY_HZ)

_MOVED_FIELDS = (
    "x",
    "y",
    "heading",
    "speed",
    "lane",
    "target_lane",
    "target_speed",
    "delta",
    "timer",
    "steering",
    "acceleration",
    "crashed",
    "impact",
    "has_impact",
    "alive",
    "is_agent",
    "route_roads",
    "route_ids",
    "route_length",
    "route_head",
    "is_yielding",
    "yield_timer",
    "maneuver",
    "steering_offset",
    "acceleration_command",
)
"""The :class:`GraphState` fields :func:`step_worlds` reads or writes (permuted into list order
when slots are reused)."""


@njit(cache=True)
def lane_change_in_progress(
    t: LaneTables, x: float, y: float, heading: float, speed: float, lane: int, target: int
) -> bool:
    """``AgentVehicle.lane_change_in_progress``: the target lane is not the occupied one, or
    the vehicle still moves toward its centre faster than ``LANE_CHANGE_APPROACH_MPS``.

    Args:
        t: the lane tables.
        x: centre x [m].
        y: centre y [m].
        heading: heading [rad].
        speed: speed [m/s].
        lane: occupied lane code (``lane_index``).
        target: target lane code (``target_lane_index``).
    """
    if target != lane:
        return True
    s, r = local_coordinates(t, target, x, y)
    lateral_speed = speed * math.sin(heading - heading_at(t, target, s))
    approach = -lateral_speed if r > 0 else lateral_speed
    return approach > LANE_CHANGE_APPROACH_MPS


@njit(cache=True)
def agent_target(
    t: LaneTables,
    x: float,
    y: float,
    heading: float,
    speed: float,
    lane: int,
    target: int,
    maneuver: int,
) -> int:
    """The target lane code after ``AgentVehicle.act``'s maneuver (after ``follow_road``).

    Keep, or a lane change in progress: ``target`` unchanged. Left/right: the lane of id ∓ 1
    of the occupied lane's road, if the road has it and it ``is_reachable_from`` the position.

    Args:
        t: the lane tables.
        x: centre x [m].
        y: centre y [m].
        heading: heading [rad].
        speed: speed [m/s].
        lane: occupied lane code.
        target: target lane code after ``follow_road``.
        maneuver: 0 left, 1 keep, 2 right (any other value is right, as ``AgentVehicle.act``).
    """
    if maneuver == MANEUVER_KEEP or lane_change_in_progress(t, x, y, heading, speed, lane, target):
        return target
    road = t.lane_graph[lane, ROAD]
    wanted = t.lane_graph[lane, LANE_ID] + (-1 if maneuver == MANEUVER_LEFT else 1)
    if 0 <= wanted and wanted < t.road_graph[road, LANE_COUNT]:
        candidate = t.road_graph[road, FIRST_LANE] + wanted
        if is_reachable_from(t, candidate, x, y):
            return candidate
    return target


@njit(cache=True)
def act_world(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    target_speed: FloatArray,
    delta: FloatArray,
    timer: FloatArray,
    steering: FloatArray,
    acceleration: FloatArray,
    crashed: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    route_head: IntArray,
    maneuver: IntArray,
    steering_offset: FloatArray,
    acceleration_command: FloatArray,
    connected: bool,
) -> None:
    """``Road.act()`` of one world whose slots are in list order, in place: target lanes,
    route heads, NPC timers and every vehicle's action (``steering`` [rad], ``acceleration``
    [m/s²]). ``(N,)`` arrays, routes ``(N, R)`` (see :class:`GraphState` for units)."""
    route_lane_id = np.full(x.size, -1, np.int64)
    for i in range(x.size):  # list order: each vehicle sees the earlier ones' new targets
        if not alive[i]:
            continue
        if is_agent[i]:
            if crashed[i]:
                steering[i], acceleration[i] = 0.0, 0.0
                continue
        elif crashed[i]:  # IDMVehicle.act returns: the last action stays
            continue
        target_lane[i], route_head[i] = follow_road(
            t, x[i], y[i], target_lane[i], route_roads[i], route_ids[i], route_length[i],
            route_head[i],
        )  # fmt: skip
        if is_agent[i]:
            target_lane[i] = agent_target(
                t, x[i], y[i], heading[i], speed[i], lane[i], target_lane[i], maneuver[i]
            )
            steering[i] = steering_control(
                t, x[i], y[i], heading[i], speed[i], target_lane[i], steering_offset[i]
            )
            acceleration[i] = acceleration_command[i]
            continue
        head = route_head[i]
        route_lane_id[i] = route_ids[i, head] if head < route_length[i] else -1
        target_lane[i], timer[i] = change_lane_policy(
            t, x, y, heading, speed, target_speed, lane, target_lane, route_lane_id, delta,
            timer, alive, i, connected,
        )  # fmt: skip
        steering[i] = steering_control(t, x[i], y[i], heading[i], speed[i], target_lane[i], 0.0)
        acceleration[i] = idm_command(
            t, x, y, heading, speed, target_speed, lane, target_lane, delta, alive, i, connected
        )


@njit(cache=True)
def move_world(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    timer: FloatArray,
    steering: FloatArray,
    acceleration: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    dt: float,
) -> None:
    """Every vehicle's ``step(dt)`` [s] of one world, list order, in place (module docstring):
    timers, the agents' braking floor, ``clip_actions`` (written into the stored action), the
    bicycle model, pending impacts (``impact`` ``(N, 2)`` [m]) and the closest lane."""
    for i in range(x.size):  # list order (each vehicle's update is its own: order-free)
        if not alive[i]:
            continue
        agent = is_agent[i]
        v = speed[i]
        if not agent:  # IDMVehicle.step
            timer[i] = timer[i] + dt
        elif not crashed[i]:  # AgentVehicle.step: braking stops an agent, never reverses
            acceleration[i] = max(acceleration[i], -v / dt)
        # Vehicle.clip_actions, stored in vehicle.action as highway-env does
        if crashed[i]:
            steering[i] = 0.0
            acceleration[i] = -1.0 * v
        top = AGENT_MAX_SPEED_MPS if agent else NPC_MAX_SPEED_MPS
        floor = AGENT_MIN_SPEED_MPS if agent else NPC_MIN_SPEED_MPS
        if v > top:
            acceleration[i] = min(acceleration[i], 1.0 * (top - v))
        elif v < floor:
            acceleration[i] = max(acceleration[i], 1.0 * (floor - v))
        # Vehicle.step: the kinematic bicycle model
        beta = math.atan(1 / 2 * math.tan(steering[i]))
        angle = heading[i] + beta
        new_x = x[i] + v * math.cos(angle) * dt
        new_y = y[i] + v * math.sin(angle) * dt
        if has_impact[i]:
            new_x = new_x + impact[i, 0]
            new_y = new_y + impact[i, 1]
            crashed[i] = True
            has_impact[i] = False
            impact[i, 0], impact[i, 1] = 0.0, 0.0
        new_heading = heading[i] + v * math.sin(beta) / _HALF_LENGTH * dt
        new_speed = v + acceleration[i] * dt
        if agent and new_speed < 0.0:  # AgentVehicle.step: −1e-17 of rounding → 0
            new_speed = 0.0
        x[i], y[i], heading[i], speed[i] = new_x, new_y, new_heading, new_speed
        # on_state_update; the lane it was on is the likely answer: a bound to start from
        lane[i] = closest_lane(t, new_x, new_y, new_heading, True, lane[i])


@njit(cache=True)
def collide_world(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    dt: float,
) -> None:
    """``handle_collisions(other, dt)`` of every live pair ``i < j`` of one world in list
    order, in place (later pairs overwrite an earlier impact [m]; ``dt`` [s])."""
    n = x.size  # the pair loop of Road.step: the overwrite order depends on it
    corners = np.empty((n, 4, 2))
    filled = np.empty(n, dtype=np.bool_)
    collide_span(x, y, heading, speed, crashed, impact, has_impact, alive, 0, n, _REACH, dt,
                 corners, filled)  # fmt: skip


@njit(cache=True)
def step_world(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    target_speed: FloatArray,
    delta: FloatArray,
    timer: FloatArray,
    steering: FloatArray,
    acceleration: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    route_head: IntArray,
    is_yielding: BoolArray,
    yield_timer: IntArray,
    maneuver: IntArray,
    steering_offset: FloatArray,
    acceleration_command: FloatArray,
    regulate: bool,
    dt: float,
    connected: bool,
) -> None:
    """``road.act(); road.step(dt)`` of one ``RegulatedRoad`` whose slots are in list order,
    in place (``(N,)`` arrays of :class:`GraphState`'s units; ``regulate``: this step's
    ``steps`` is a multiple of the regulation period; ``dt`` [s])."""
    act_world(
        t, x, y, heading, speed, lane, target_lane, target_speed, delta, timer, steering,
        acceleration, crashed, alive, is_agent, route_roads, route_ids, route_length,
        route_head, maneuver, steering_offset, acceleration_command, connected,
    )  # fmt: skip
    if regulate:
        n = x.size
        enforce_road_rules(
            t, lane, x, y, heading, speed, np.full(n, LENGTH_M), np.full(n, WIDTH_M),
            route_roads, route_ids, route_length, route_head, alive.copy(), alive,
            target_speed, is_yielding, yield_timer, YIELD_DURATION_S, _FREQUENCY,
        )  # fmt: skip
    move_world(
        t, x, y, heading, speed, lane, timer, steering, acceleration, crashed, impact,
        has_impact, alive, is_agent, dt,
    )  # fmt: skip
    collide_world(x, y, heading, speed, crashed, impact, has_impact, alive, dt)


@njit(cache=True)
def _list_order(alive: BoolArray, order: IntArray) -> tuple[IntArray, bool]:
    """``(B, N)`` each world's slots by ``order`` (live ones; the dead after them, by slot) and
    whether any world's differ from slot order: NumPy's stable argsort of ``where(alive,
    order, int64 max)`` row by row (a stable sort's result is unique), without its
    temporaries."""
    b_count, n = alive.shape
    perm = np.empty((b_count, n), np.int64)
    key = np.empty(n, np.int64)
    moved = False
    largest = np.iinfo(np.int64).max
    for b in range(b_count):
        for k in range(n):
            key[k] = order[b, k] if alive[b, k] else largest
        perm[b] = stable_argsort(key)
        for k in range(n):
            moved = moved or perm[b, k] != k
    return perm, moved


def list_permutation(state: GraphState) -> IntArray | None:
    """``(B, N)`` slots of each world in list order (live by ``order``, then dead), or None
    when every world's slots already are (no permutation needed)."""
    perm, moved = _list_order(state.alive, state.order)
    return perm if moved else None


@njit(cache=True)
def step_worlds(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    lane: IntArray,
    target_lane: IntArray,
    target_speed: FloatArray,
    delta: FloatArray,
    timer: FloatArray,
    steering: FloatArray,
    acceleration: FloatArray,
    crashed: BoolArray,
    impact: FloatArray,
    has_impact: BoolArray,
    alive: BoolArray,
    is_agent: BoolArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    route_head: IntArray,
    is_yielding: BoolArray,
    yield_timer: IntArray,
    maneuver: IntArray,
    steering_offset: FloatArray,
    acceleration_command: FloatArray,
    regulate: BoolArray,
    dt: float,
    connected: bool,
    perm: IntArray,
) -> None:
    """:func:`step_world` of each of B worlds, on world ``b``'s slots taken in the order
    ``perm[b]`` (:func:`list_permutation`; the identity where slot order is list order): the
    same arguments with a leading world axis (``(B, N)``; ``impact`` ``(B, N, 2)``, routes
    ``(B, N, R)``, ``regulate`` ``(B,)``), each world's rows gathered at ``perm[b]``, stepped
    and put back in this one call (the 25 NumPy gathers and scatters it replaced cost about as
    much as the step of a small world)."""
    # one call site of step_world (each one costs seconds of compile time): every world's
    # rows gathered, in slot order too (a copy of a few dozen rows is cheap here)
    for b in range(x.shape[0]):  # worlds are independent: one sequential world step each
        p = perm[b]
        xb, yb, hb, vb = x[b][p], y[b][p], heading[b][p], speed[b][p]
        lb, tlb, tsb, db = lane[b][p], target_lane[b][p], target_speed[b][p], delta[b][p]
        tb, sb, ab, cb = timer[b][p], steering[b][p], acceleration[b][p], crashed[b][p]
        ib, hib, alb, iab = impact[b][p], has_impact[b][p], alive[b][p], is_agent[b][p]
        rrb, rib, rlb = route_roads[b][p], route_ids[b][p], route_length[b][p]
        rhb, iyb, ytb, mb = route_head[b][p], is_yielding[b][p], yield_timer[b][p], maneuver[b][p]
        sob, acb = steering_offset[b][p], acceleration_command[b][p]
        step_world(
            t, xb, yb, hb, vb, lb, tlb, tsb, db, tb, sb, ab, cb, ib, hib, alb, iab, rrb, rib,
            rlb, rhb, iyb, ytb, mb, sob, acb, regulate[b], dt, connected,
        )  # fmt: skip
        _put(x[b], p, xb)
        _put(y[b], p, yb)
        _put(heading[b], p, hb)
        _put(speed[b], p, vb)
        _put(lane[b], p, lb)
        _put(target_lane[b], p, tlb)
        _put(target_speed[b], p, tsb)
        _put(delta[b], p, db)
        _put(timer[b], p, tb)
        _put(steering[b], p, sb)
        _put(acceleration[b], p, ab)
        _put(crashed[b], p, cb)
        _put(impact[b], p, ib)
        _put(has_impact[b], p, hib)
        _put(alive[b], p, alb)
        _put(is_agent[b], p, iab)
        _put(route_roads[b], p, rrb)
        _put(route_ids[b], p, rib)
        _put(route_length[b], p, rlb)
        _put(route_head[b], p, rhb)
        _put(is_yielding[b], p, iyb)
        _put(yield_timer[b], p, ytb)
        _put(maneuver[b], p, mb)
        _put(steering_offset[b], p, sob)
        _put(acceleration_command[b], p, acb)


@njit(cache=True)
def _put(target: np.ndarray, p: IntArray, values: np.ndarray) -> None:
    """``target[p] = values`` along the first axis (rows of any width)."""
    for k in range(p.size):
        target[p[k]] = values[k]


class GraphWorld:
    """B worlds on one road network, stepping as highway-env's ``RegulatedRoad``.

    Args:
        network: the highway-env road network (straight, sine and circular lanes).
        num_worlds: B.
        num_slots: N, vehicle slots per world.
        route_size: entries of highway-env's ``vehicle.route`` each slot holds.
        dt_s: the step [s]; at most ``1 / REGULATION_FREQUENCY`` (highway-env's
            ``RegulatedRoad.step`` divides by zero beyond).
        path_size: lanes of socialrow's full route each slot holds (default ``route_size``).
        lanes: the network's lane arrays, if already built.
        connected_lanes: the road's ``neighbour_vehicles_connected_lanes`` (socialrow's roads:
            False).

    Raises:
        ValueError: for ``dt_s`` beyond the regulation period.
    """

    def __init__(
        self,
        network: RoadNetwork,
        num_worlds: int,
        num_slots: int,
        route_size: int,
        dt_s: float,
        path_size: int | None = None,
        lanes: LaneArrays | None = None,
        connected_lanes: bool = False,
    ) -> None:
        self.network = network
        self.lanes = lanes if lanes is not None else LaneArrays.from_network(network)
        self.dt_s = float(dt_s)
        self.period = regulation_period(self.dt_s)
        if self.period < 1:
            raise ValueError(
                f"dt_s = {dt_s} s exceeds the regulation period 1/{REGULATION_FREQUENCY_HZ} s"
            )
        self.connected_lanes = bool(connected_lanes)
        size = route_size if path_size is None else path_size
        self.state = GraphState.empty(num_worlds, num_slots, route_size, size)
        self._identity = np.tile(np.arange(num_slots), (num_worlds, 1))
        """``(B, N)`` slot order, the permutation :meth:`step` takes when no slot is out of
        list order."""

    @property
    def num_worlds(self) -> int:
        """B."""
        return self.state.shape[0]

    def load(self, b: int, road: Road) -> None:
        """Read a highway-env road of this network into world ``b`` (:func:`load_road`)."""
        load_road(self.state, b, road, self.lanes)

    def view(self, b: int) -> Road:
        """World ``b`` as a highway-env ``RegulatedRoad`` (:func:`road_view`)."""
        return road_view(self.state, b, self.network, self.lanes)

    def command(
        self, b: int, slot: int, maneuver: int, steering_offset: float, acceleration: float
    ) -> None:
        """``AgentVehicle.command`` of the agent in ``slot`` of world ``b``: it takes effect at
        the next :meth:`step`.

        Args:
            b: the world.
            slot: the agent's slot.
            maneuver: 0 left, 1 keep, 2 right lane change.
            steering_offset: heading offset [rad], clipped to ``±STEERING_BOUND_RAD``.
            acceleration: acceleration command [m/s²], clipped to ``±ACCELERATION_BOUND_MPS2``.

        Raises:
            ValueError: when the slot holds no live agent.
        """
        state = self.state
        if not (state.alive[b, slot] and state.is_agent[b, slot]):
            raise ValueError(f"slot {slot} of world {b} holds no live agent")
        state.maneuver[b, slot] = int(maneuver)
        state.steering_offset[b, slot] = min(
            max(float(steering_offset), -STEERING_BOUND_RAD), STEERING_BOUND_RAD
        )
        state.acceleration_command[b, slot] = min(
            max(float(acceleration), -ACCELERATION_BOUND_MPS2), ACCELERATION_BOUND_MPS2
        )

    def regulation_due(self) -> BoolArray:
        """``(B,)`` whether each world's next step runs ``enforce_road_rules``
        (``(steps + 1) % period == 0``)."""
        due: BoolArray = (self.state.regulation_steps + 1) % self.period == 0
        return due

    def step(self) -> BoolArray:
        """``road.act(); road.step(dt_s)`` of every world, in place.

        Returns:
            ``(B,)`` which worlds ran ``enforce_road_rules`` in this step.
        """
        state = self.state
        due = self.regulation_due()
        state.regulation_steps += 1
        perm = list_permutation(state)
        if perm is None:  # slot order is list order: the identity (one compiled step for both)
            if self._identity.shape != state.shape:
                self._identity = np.tile(np.arange(state.shape[1]), (state.shape[0], 1))
            perm = self._identity
        step_worlds(
            self.lanes.tables, **{name: getattr(state, name) for name in _MOVED_FIELDS},
            regulate=due, dt=self.dt_s, connected=self.connected_lanes, perm=perm,
        )  # fmt: skip
        return due


__all__ = [
    "AGENT_MAX_SPEED_MPS",
    "AGENT_MIN_SPEED_MPS",
    "DIAGONAL_M",
    "NPC_MAX_SPEED_MPS",
    "NPC_MIN_SPEED_MPS",
    "GraphWorld",
    "act_world",
    "agent_target",
    "collide_world",
    "lane_change_in_progress",
    "list_permutation",
    "move_world",
    "step_world",
    "step_worlds",
]
