"""Traffic of the network scenarios on :class:`~socialrow.envs.vectorized.graph_state.GraphState`.

:func:`maintain_world` is :meth:`NetworkScenario.maintain
<socialrow.envs.scenarios.network.NetworkScenario.maintain>` on one world of a ``GraphState``:
NPCs past their route's end or off the network leave, crashed NPCs leave
:data:`~socialrow.envs.scenarios.network.CRASH_CLEAR_S` after their crash, then up to
:data:`~socialrow.envs.scenarios.network.SPAWNS_PER_STEP` new NPCs enter at random entries or,
when the entries cannot supply them, on free placement slots out of the agents' sight. It draws
exactly what the original draws, in the same order and from the same generators — the
episode's ``np.random.Generator`` (``permutation`` of the entries every call, of the slots when
there is room left, ``integers`` for the route, ``uniform`` for the target speed) and the road's
``np.random.RandomState`` (``IDMVehicle.randomize_behavior``'s ``DELTA``) — so that the same
vehicles leave and the same new vehicles appear, in the order highway-env appends them.

:func:`progress_and_arrival` is :meth:`NetworkScenario.progress_m` and
:meth:`NetworkScenario.arrived` of the agents
(:func:`~socialrow.envs.scenarios.network.route_position` semantics, its fallback for crossing
connectors included), which the env needs every step.

What it needs.

* :class:`TrafficTables` (built once per scenario, :meth:`TrafficTables.for_scenario`): the
  scenario's ``geometry`` (entries, slots, ``routes_from``, ``routes_through``) as spawn
  *points* (the entries' spawn positions first, then the slots), and per route its lane codes,
  highway-env ``vehicle.route`` (:func:`~socialrow.envs.scenarios.network.highway_env_route`,
  encoded), cumulative lane lengths, the position of each lane code in it and its lowest lane
  speed limit. Everything a new vehicle gets that does not depend on the other vehicles — its
  position and heading, the closest lane highway-env's constructor finds there, IDM's initial
  ``timer = (Σ position · π) mod LANE_CHANGE_DELAY``, and per route ``socialrow_start_m`` and
  ``socialrow_route_k`` after ``_set_route`` — is computed once by highway-env's and the
  scenario's own code on a probe vehicle, so it is bit-identical.
* ``GraphState.route_k``: each vehicle's ``socialrow_route_k`` (the route lane
  :func:`route_position` last matched; its fallback starts there), read and updated as the
  original reads and updates it (NPCs tested for leaving, new vehicles, the agents' progress).

Floats. Decisions that need a vehicle's lane coordinates (done, leader distance, progress) use
the compiled lane formulas of :mod:`~socialrow.envs.vectorized.lanes` (≈1e-12 m from
highway-env's); the placement test :func:`~socialrow.envs.scenarios.network.too_close` is
pre-filtered by a vectorized centre distance and then decided by the original function, so it
is exact; distances to the agents use the original's NumPy operations elementwise, also exact.
So new vehicles' speeds (from the leader distance) agree to ~1e-12 m/s, everything else bit
for bit; a decision sitting within that rounding of its boundary could go the other way.

Hand loops. The spawning loops stay Python loops, as in the original: each accepted vehicle
changes what the next entry or slot may take and the draws stop with the last one taken, so
their order decides what is drawn. The route searches are numba loops (a route of its own
length per vehicle, lane formulas of its lanes: no array expression does that).

Not here: the env's removal of agents that finished (their slots' ``alive`` set False by the
caller, as the env removes them from ``road.vehicles``), and ``road.invalidate()`` (a cache of
socialrow's fast highway road; ``RegulatedRoad`` has none). Cost: ~0.2–0.6 ms per world and
call with spawns (Python control flow and scalar draws), against ~1–3 ms for the original on
its highway-env road; :func:`progress_and_arrival` ~20 µs per call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.behavior import IDMVehicle
from numba import njit

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios.base import Scenario
from socialrow.envs.scenarios.network import (
    ARRIVAL_TOLERANCE_M,
    CHORD_TOLERANCE_M,
    CRASH_CLEAR_S,
    HIDDEN_SPAWN_M,
    MIN_SPACING_M,
    OFF_NETWORK_M,
    SPAWNS_PER_STEP,
    NetworkScenario,
    Route,
    equilibrium_speed_mps,
    highway_env_route,
    too_close,
)
from socialrow.envs.vectorized.graph_state import GraphState, clear_slot, free_slot
from socialrow.envs.vectorized.lanes import (
    LENGTH,
    ROAD,
    ROAD_COUNT,
    TO_NODE,
    LaneArrays,
    LaneTables,
    local_coordinates,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

_NEAR_M = MIN_SPACING_M - CHORD_TOLERANCE_M + 1e-6
"""Centre distance below which :func:`too_close` is asked [m] (its own threshold plus a margin,
so that the vectorized pre-filter never decides a case the original would decide otherwise)."""


@dataclass(frozen=True, eq=False)
class TrafficTables:
    """What :func:`maintain_world` needs of a network scenario, as arrays (module docstring).

    Spawn points ``0 … E−1`` are the entries (``geometry.entries`` order, the spawn position
    :data:`~socialrow.envs.scenarios.network.MIN_SPACING_M` / 2 along the entry lane), points
    ``E … E+S−1`` the placement slots (``geometry.slots`` order). ``O`` is the most route
    options of a point, ``Q`` the number of distinct routes, ``P`` the longest route (lanes),
    ``R`` the longest highway-env route, ``L`` the number of lanes.
    """

    lanes: LaneArrays
    """The network's lane arrays (lane codes)."""
    entry_count: int
    """E: the first E points are the entries."""
    point_x: FloatArray
    """``(E+S,)`` spawn position x [m]."""
    point_y: FloatArray
    """``(E+S,)`` spawn position y [m]."""
    point_heading: FloatArray
    """``(E+S,)`` spawn heading (the lane's there) [rad]."""
    point_lane: IntArray
    """``(E+S,)`` lane code highway-env's constructor finds there (``vehicle.lane_index``)."""
    point_timer: FloatArray
    """``(E+S,)`` ``IDMVehicle``'s initial ``timer`` there [s]."""
    point_options: IntArray
    """``(E+S, O)`` route ids a vehicle spawned there draws from (``routes_from`` of an entry,
    ``routes_through`` of a slot's lane, in their order), −1 padded."""
    point_option_count: IntArray
    """``(E+S,)`` valid entries of ``point_options``."""
    point_start_m: FloatArray
    """``(E+S, O)`` ``socialrow_start_m`` of a vehicle spawned there on each option [m]."""
    point_route_k: IntArray
    """``(E+S, O)`` its ``socialrow_route_k`` after ``_set_route``."""
    route_path: IntArray
    """``(Q, P)`` lane codes of each route (``socialrow_route``), −1 padded."""
    route_path_length: IntArray
    """``(Q,)`` lanes of each route."""
    route_roads: IntArray
    """``(Q, R)`` road codes of its highway-env ``vehicle.route``, −1 padded."""
    route_ids: IntArray
    """``(Q, R)`` lane ids of its highway-env route (−1 for ``None`` and padding)."""
    route_length: IntArray
    """``(Q,)`` entries of its highway-env route."""
    route_cumulative: FloatArray
    """``(Q, P+1)`` lane lengths summed up to each lane of the route (``np.cumsum``, as
    ``_leader_distance_m``) [m], NaN padded."""
    route_where: IntArray
    """``(Q, L)`` position of each lane code in the route (the last one if repeated), −1 for
    lanes off the route."""
    route_limit_mps: FloatArray
    """``(Q,)`` lowest lane speed limit on the route [m/s] (inf where no lane has one)."""

    @classmethod
    def for_scenario(cls, scenario: Scenario, lanes: LaneArrays) -> TrafficTables:
        """Tabulate ``scenario``'s spawn points and routes (``lanes`` of its network).

        Raises:
            TypeError: for a scenario that is not a :class:`NetworkScenario` (``highway``).
        """
        if not isinstance(scenario, NetworkScenario):
            raise TypeError(f"{scenario.name!r} is not a network scenario")
        geometry = scenario.geometry
        network = scenario.network
        road = RegulatedRoad(network=network, np_random=np.random.RandomState(0))
        route_ids: dict[Route, int] = {}
        points: list[tuple[np.ndarray, float, Sequence[Route]]] = []
        half = MIN_SPACING_M / 2
        for entry in geometry.entries:  # as NetworkScenario._spawn_at computes them
            lane = network.get_lane(entry)
            position = lane.position(half, 0.0)
            points.append((position, float(lane.heading_at(half)), geometry.routes_from[entry]))
        for slot in geometry.slots:
            points.append((slot.position, slot.heading, geometry.routes_through[slot.lane_index]))
        width = max(len(options) for _, _, options in points)
        count = len(points)
        point_lane = np.empty(count, np.int64)
        point_timer = np.empty(count)
        point_options = np.full((count, width), -1, np.int64)
        point_start_m = np.full((count, width), np.nan)
        point_route_k = np.full((count, width), -1, np.int64)
        for p, (position, heading, options) in enumerate(points):
            probe = IDMVehicle(road, position, heading, 0.0)
            point_lane[p] = lanes.index_of[probe.lane_index]
            point_timer[p] = float(probe.timer)
            for j, route in enumerate(options):
                scenario._set_route(probe, route)
                point_options[p, j] = route_ids.setdefault(tuple(route), len(route_ids))
                point_start_m[p, j] = float(probe.socialrow_start_m)
                point_route_k[p, j] = int(probe.socialrow_route_k)
        routes = list(route_ids)
        longest = max(len(route) for route in routes)
        encoded = [lanes.encode_route(highway_env_route(network, route)) for route in routes]
        size = max(length for _, _, length in encoded)
        route_path = np.full((len(routes), longest), -1, np.int64)
        route_cumulative = np.full((len(routes), longest + 1), np.nan)
        route_where = np.full((len(routes), lanes.count), -1, np.int64)
        route_roads = np.full((len(routes), size), -1, np.int64)
        route_lane_ids = np.full((len(routes), size), -1, np.int64)
        route_limit = np.full(len(routes), np.inf)
        for q, route in enumerate(routes):
            codes = lanes.codes(route)
            route_path[q, : len(route)] = codes
            lengths = [network.get_lane(index).length for index in route]
            route_cumulative[q, : len(route) + 1] = np.concatenate(([0.0], np.cumsum(lengths)))
            for k, code in enumerate(codes.tolist()):
                route_where[q, code] = k  # a dict built in route order: the last one wins
            roads, ids, length = encoded[q]
            route_roads[q, :length], route_lane_ids[q, :length] = roads, ids
            limits = [network.get_lane(index).speed_limit for index in route]
            known = [float(v) for v in limits if v is not None]
            route_limit[q] = min(known) if known else math.inf
        option_count = np.array([len(options) for _, _, options in points], np.int64)
        tables = cls(
            lanes=lanes,
            entry_count=len(geometry.entries),
            point_x=np.array([float(position[0]) for position, _, _ in points]),
            point_y=np.array([float(position[1]) for position, _, _ in points]),
            point_heading=np.array([heading for _, heading, _ in points]),
            point_lane=point_lane,
            point_timer=point_timer,
            point_options=point_options,
            point_option_count=option_count,
            point_start_m=point_start_m,
            point_route_k=point_route_k,
            route_path=route_path,
            route_path_length=np.array([len(route) for route in routes], np.int64),
            route_roads=route_roads,
            route_ids=route_lane_ids,
            route_length=np.array([length for _, _, length in encoded], np.int64),
            route_cumulative=route_cumulative,
            route_where=route_where,
            route_limit_mps=route_limit,
        )
        for value in vars(tables).values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
        return tables

    @property
    def slot_count(self) -> int:
        """S: placement slots (points ``E … E+S−1``)."""
        return int(self.point_x.size) - self.entry_count

    @property
    def path_size(self) -> int:
        """Longest route [lanes]: the least ``path`` size of a ``GraphState`` (P)."""
        return int(self.route_path.shape[1])

    @property
    def route_size(self) -> int:
        """Longest highway-env route: the least ``route_roads`` size of a ``GraphState`` (R)."""
        return int(self.route_roads.shape[1])


# --- compiled route positions ---------------------------------------------------------------


@njit(cache=True)
def _route_position(
    t: LaneTables, path: IntArray, path_length: int, last: int, lane: int, x: float, y: float
) -> tuple[int, float, int]:
    """``route_position``: ``(k, s [m], new socialrow_route_k)``; ``k`` −1 where the fallback
    has no lane to try (``socialrow_route_k`` past the route: highway-env's assertion)."""
    here = t.lane_graph[lane, ROAD]
    for k in range(path_length):  # the first route lane on the vehicle's road
        if t.lane_graph[path[k], ROAD] == here:
            s, _ = local_coordinates(t, path[k], x, y)
            return k, s, k
    best_k, best_s, best_cost = -1, 0.0, 0.0
    for k in range(last, min(last + 2, path_length)):  # the route lane it lies on best
        s, lat = local_coordinates(t, path[k], x, y)
        length = t.geometry[path[k], LENGTH]
        cost = abs(lat) + max(0.0, -s) + max(0.0, s - length)
        if best_k < 0 or cost < best_cost:
            best_k, best_s, best_cost = k, s, cost
    return best_k, best_s, last


@njit(cache=True)
def _clear_leavers(
    t: LaneTables,
    alive: BoolArray,
    is_agent: BoolArray,
    crashed: BoolArray,
    crashed_s: FloatArray,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    path: IntArray,
    path_length: IntArray,
    route_k: IntArray,
    order: IntArray,
    ids: IntArray,
    dt_s: float,
    clear_s: float,
) -> bool:
    """The leavers of one world (its ``(N,)`` rows, changed in place): crashed NPCs'
    ``crashed_s`` advanced by ``dt_s`` [s] and cleared from ``clear_s`` [s] on, the other NPCs
    tested by ``_is_done`` (``route_k`` updated) and cleared when done (``alive`` False,
    ``order`` and ``ids`` −1). Returns whether a route position failed (``route_position``'s
    fallback found no lane); then only ``crashed_s`` has changed."""
    n = alive.size
    done = np.zeros(n, np.bool_)
    new_k = route_k.copy()
    failed = False
    for i in range(n):  # crashed NPCs' clock first, as the NumPy formulation did
        if alive[i] and not is_agent[i] and crashed[i]:
            crashed_s[i] += dt_s
    # a hand loop: per vehicle a route search of its own length and lane formulas of its lanes
    for i in range(n):
        if not alive[i] or is_agent[i]:
            continue
        if crashed[i]:
            done[i] = crashed_s[i] >= clear_s
            continue
        s, lat = local_coordinates(t, lane[i], x[i], y[i])
        if abs(lat) > OFF_NETWORK_M:
            done[i] = True
            continue
        if path_length[i] == 0:
            dead_end = t.node_graph[t.lane_graph[lane[i], TO_NODE], ROAD_COUNT] == 0
            done[i] = s > t.geometry[lane[i], LENGTH] and dead_end
            continue
        k, s, new_k[i] = _route_position(
            t, path[i], path_length[i], route_k[i], lane[i], x[i], y[i]
        )
        failed = failed or k < 0
        last = path[i, path_length[i] - 1]
        done[i] = k == path_length[i] - 1 and s >= t.geometry[last, LENGTH]
    if failed:
        return True
    for i in range(n):
        route_k[i] = new_k[i]
        if done[i]:
            alive[i] = False
            order[i] = -1
            ids[i] = -1
    return False


@njit(cache=True)
def _progress_many(
    t: LaneTables,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    path: IntArray,
    path_length: IntArray,
    route_k: IntArray,
    start_m: FloatArray,
) -> tuple[FloatArray, BoolArray, IntArray, BoolArray]:
    """``progress_m`` and ``arrived`` of each agent: ``(progress [m], arrived, new route_k,
    failed)``."""
    n = x.size
    progress = np.empty(n)
    arrived = np.zeros(n, np.bool_)
    failed = np.zeros(n, np.bool_)
    new_k = route_k.copy()
    # a hand loop: per vehicle a route search of its own length and lane formulas of its lanes
    for i in range(n):
        k, s, new_k[i] = _route_position(
            t, path[i], path_length[i], route_k[i], lane[i], x[i], y[i]
        )
        failed[i] = k < 0
        along = 0.0
        for q in range(k):  # Python's sum(lengths[:k]): sequential, from 0
            along += t.geometry[path[i, q], LENGTH]
        progress[i] = (along + s) - start_m[i]
        last = path[i, path_length[i] - 1]
        arrived[i] = k == path_length[i] - 1 and s >= t.geometry[last, LENGTH] - ARRIVAL_TOLERANCE_M
    return progress, arrived, new_k, failed


# --- the API --------------------------------------------------------------------------------


def progress_and_arrival(
    state: GraphState, b: int, slots: IntArray | Sequence[int], tables: TrafficTables
) -> tuple[FloatArray, BoolArray]:
    """``NetworkScenario.progress_m`` and ``arrived`` of the vehicles ``slots`` of world ``b``
    (both call ``route_position``, which updates ``state.route_k`` as it does there).

    Args:
        state: the worlds.
        b: the world.
        slots: ``(P,)`` the vehicles (agents: each with a route).
        tables: the scenario's :class:`TrafficTables` (for its lanes).

    Returns:
        ``progress`` ``(P,)`` distance along the route since the start [m] and ``arrived``
        ``(P,)`` within :data:`~socialrow.envs.scenarios.network.ARRIVAL_TOLERANCE_M` of the
        route's end.

    Raises:
        ValueError: for a vehicle without a route, or one whose ``route_k`` is past its route.
    """
    k = np.asarray(slots, np.int64)
    if np.any(state.path_length[b, k] == 0):
        raise ValueError("progress of a vehicle without a route (socialrow_route)")
    progress, arrived, new_k, failed = _progress_many(
        tables.lanes.tables,
        state.lane[b, k],
        state.x[b, k],
        state.y[b, k],
        state.path[b, k],
        state.path_length[b, k],
        state.route_k[b, k],
        state.start_m[b, k],
    )
    if failed.any():
        raise ValueError("route_position found no route lane (route_k past the route)")
    state.route_k[b, k] = new_k
    return progress, arrived


def maintain_world(
    state: GraphState,
    b: int,
    tables: TrafficTables,
    config: EnvConfig,
    rng: np.random.Generator,
    np_random: np.random.RandomState,
    agents: IntArray | Sequence[int],
    n_target: int,
) -> list[int]:
    """``NetworkScenario.maintain(road, config, rng, agents, n_target)`` on world ``b``.

    Args:
        state: the worlds; world ``b`` is changed in place: leaving vehicles' slots dead
            (``alive`` False, ``order`` and ``ids`` −1, the rest kept), crashed NPCs'
            ``crashed_s`` advanced, ``route_k`` updated as ``route_position`` updates it, new
            vehicles in :func:`free_slot` s at the end of the list order (``order`` one more
            than the largest live one), ``ids`` −1 for the caller to fill.
        b: the world.
        tables: the scenario's :class:`TrafficTables`.
        config: the episode's configuration (``dt_s``, ``npc_speed_range_mps``,
            ``speed_limit_mps``).
        rng: the episode's generator (the env's ``_rng``), drawn from as the original draws.
        np_random: world ``b``'s road generator (``road.np_random``: ``randomize_behavior``).
        agents: slots of the live agents (those ``maintain`` is given): new NPCs on slots are
            placed at least :data:`~socialrow.envs.scenarios.network.HIDDEN_SPAWN_M` from them.
            Every agent slot is kept whether listed or not, as the original keeps every
            ``AgentVehicle``.
        n_target: vehicles wanted on the road (agents included).

    Returns:
        The new vehicles' slots in the order highway-env appends them to ``road.vehicles``.

    Raises:
        RuntimeError: when a new vehicle finds no free slot.
        ValueError: when the state's routes are shorter than the tables' routes, or a route
            position finds no lane.
    """
    if state.path.shape[2] < tables.path_size or state.route_roads.shape[2] < tables.route_size:
        raise ValueError(
            f"the state holds routes of {state.route_roads.shape[2]} entries and paths of "
            f"{state.path.shape[2]} lanes; the scenario needs {tables.route_size} and "
            f"{tables.path_size}"
        )
    failed = _clear_leavers(
        tables.lanes.tables, state.alive[b], state.is_agent[b], state.crashed[b],
        state.crashed_s[b], state.lane[b], state.x[b], state.y[b], state.path[b],
        state.path_length[b], state.route_k[b], state.order[b], state.ids[b],
        float(config.dt_s), CRASH_CLEAR_S - 1e-9,
    )  # fmt: skip
    if failed:
        raise ValueError("route_position found no route lane (route_k past the route)")

    added: list[int] = []
    # the original's control flow, line by line: it decides what is drawn, and in which order
    on_road = int(state.alive[b].sum())  # each _spawn brings one dead slot to life
    for i in rng.permutation(tables.entry_count).tolist():
        if on_road >= n_target or len(added) >= SPAWNS_PER_STEP:
            break
        if _blocked(state, b, tables, i):
            continue
        added.append(_spawn(state, b, tables, config, rng, np_random, i))
        on_road += 1
    room = min(n_target - on_road, SPAWNS_PER_STEP - len(added))
    if room > 0:
        # the entries are blocked or cannot keep up: the rest on free slots out of sight
        added += _spawn_in_slots(state, b, tables, config, rng, np_random, agents, room)
    return added


def _spawn_in_slots(
    state: GraphState,
    b: int,
    tables: TrafficTables,
    config: EnvConfig,
    rng: np.random.Generator,
    np_random: np.random.RandomState,
    agents: IntArray | Sequence[int],
    n: int,
) -> list[int]:
    """``NetworkScenario._spawn_in_slots``: up to ``n`` new NPCs on free slots."""
    first = tables.entry_count
    agent_slots = np.asarray(agents, np.int64)
    if agent_slots.size:  # the original's hypot of (agent − slot), for every slot at once
        dx = state.x[b, agent_slots][None, :] - tables.point_x[first:, None]
        dy = state.y[b, agent_slots][None, :] - tables.point_y[first:, None]
        seen = np.min(np.hypot(dx, dy), axis=1) < HIDDEN_SPAWN_M
    else:
        seen = np.zeros(tables.slot_count, bool)
    added: list[int] = []
    # a hand loop as the original's: each slot taken changes what the next one may take, and
    # the draws stop with the n-th new vehicle
    for i in rng.permutation(tables.slot_count).tolist():
        if len(added) >= n:
            break
        if seen[i] or _blocked(state, b, tables, first + i):
            continue
        added.append(_spawn(state, b, tables, config, rng, np_random, first + i))
    return added


def _blocked(state: GraphState, b: int, tables: TrafficTables, point: int) -> bool:
    """Whether a live vehicle of world ``b`` is :func:`too_close` to spawn point ``point``."""
    px, py = float(tables.point_x[point]), float(tables.point_y[point])
    near = _near_slots(state.alive[b], state.x[b], state.y[b], px, py, _NEAR_M)
    position, heading = np.array([px, py]), float(tables.point_heading[point])
    # a hand loop over the few vehicles within reach: the original's test decides each
    for k in near.tolist():
        other = np.array([state.x[b, k], state.y[b, k]])
        if too_close(position, heading, other, float(state.heading[b, k])):
            return True
    return False


@njit(cache=True)
def _near_slots(
    alive: BoolArray, x: FloatArray, y: FloatArray, px: float, py: float, reach_m: float
) -> IntArray:
    """The live slots (of one world's ``(N,)`` rows) whose centre is nearer than ``reach_m``
    to ``(px, py)`` [m], in slot order: :func:`_blocked`'s pre-filter (its margin over
    :func:`too_close`'s own threshold keeps the last bit of ``hypot`` from mattering)."""
    out = np.empty(alive.size, np.int64)
    n = 0
    for k in range(alive.size):
        if alive[k] and math.hypot(x[k] - px, y[k] - py) < reach_m:
            out[n] = k
            n += 1
    return out[:n]


def _spawn(
    state: GraphState,
    b: int,
    tables: TrafficTables,
    config: EnvConfig,
    rng: np.random.Generator,
    np_random: np.random.RandomState,
    point: int,
) -> int:
    """A new NPC at spawn point ``point`` (``_spawn_at`` past its ``too_close`` test, or one
    slot of ``_spawn_in_slots``): route, target speed, leader distance, speed and ``DELTA``
    drawn and computed in the original's order. Returns its slot."""
    option = int(rng.integers(int(tables.point_option_count[point])))
    q = int(tables.point_options[point, option])
    limit = float(min(config.speed_limit_mps, float(tables.route_limit_mps[q])))
    target = min(float(rng.uniform(*config.npc_speed_range_mps)), limit)
    own = float(tables.point_start_m[point, option])
    speed = equilibrium_speed_mps(_leader_distance_m(state, b, tables, q, own), target)
    low, high = IDMVehicle.DELTA_RANGE
    delta = float(np_random.uniform(low=low, high=high))  # IDMVehicle.randomize_behavior
    live = np.flatnonzero(state.alive[b])
    order = int(state.order[b, live].max()) + 1 if live.size else 0
    k = free_slot(state, b)
    clear_slot(state, b, k)
    state.x[b, k], state.y[b, k] = tables.point_x[point], tables.point_y[point]
    state.heading[b, k] = tables.point_heading[point]
    state.speed[b, k] = speed
    state.lane[b, k] = tables.point_lane[point]
    state.target_lane[b, k] = tables.route_path[q, 0]
    state.target_speed[b, k] = target
    state.delta[b, k] = delta
    state.timer[b, k] = tables.point_timer[point]
    state.alive[b, k] = True
    state.order[b, k] = order
    length, path_length = int(tables.route_length[q]), int(tables.route_path_length[q])
    state.route_roads[b, k, :length] = tables.route_roads[q, :length]
    state.route_ids[b, k, :length] = tables.route_ids[q, :length]
    state.route_length[b, k] = length
    state.path[b, k, :path_length] = tables.route_path[q, :path_length]
    state.path_length[b, k] = path_length
    state.start_m[b, k] = own
    state.route_k[b, k] = tables.point_route_k[point, option]
    return k


def _leader_distance_m(
    state: GraphState, b: int, tables: TrafficTables, q: int, own_m: float
) -> float:
    """``NetworkScenario._leader_distance_m`` of a new vehicle at ``own_m`` along route ``q``
    among world ``b``'s live vehicles [m] (inf when none is ahead in the route's lanes)."""
    return float(
        _nearest_ahead_m(
            tables.lanes.tables,
            tables.route_where[q],
            tables.route_cumulative[q],
            state.alive[b],
            state.lane[b],
            state.x[b],
            state.y[b],
            own_m,
        )
    )


@njit(cache=True)
def _nearest_ahead_m(
    t: LaneTables,
    where: IntArray,
    cumulative: FloatArray,
    alive: BoolArray,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    own_m: float,
) -> float:
    """Least ``cumulative[where[lane]] + s − own_m`` over one world's live vehicles on a
    route's lanes (``where`` −1 off them) that is positive [m]; inf when there is none (the
    NumPy formulation's ``min`` of the positive ones: the same sums, and a minimum does not
    depend on the order)."""
    best = math.inf
    for k in range(alive.size):
        if not alive[k] or where[lane[k]] < 0:
            continue
        s, _ = local_coordinates(t, lane[k], x[k], y[k])
        ahead = cumulative[where[lane[k]]] + s - own_m
        if ahead > 0.0 and ahead < best:
            best = ahead
    return best


__all__ = [
    "TrafficTables",
    "maintain_world",
    "progress_and_arrival",
]
