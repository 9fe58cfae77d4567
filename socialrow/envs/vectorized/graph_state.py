"""The state of B worlds on a lane graph (``merge``, ``intersection``, ``roundabout``, ``town``).

:class:`GraphState` is :class:`~socialrow.envs.vectorized.state.WorldState`'s counterpart for
the network scenarios: every array has the leading shape ``(B, N)`` — world ``b``, vehicle
slot ``k`` in highway-env's ``road.vehicles`` order — and the lanes are lane *codes* of
:class:`~socialrow.envs.vectorized.lanes.LaneArrays` (one per lane of the network, in
``network.graph`` order). On top of the highway's arrays it keeps what highway-env keeps on
each vehicle of a ``RegulatedRoad``:

* the route highway-env's ``ControlledVehicle.follow_road`` consumes (``vehicle.route``: road
  codes and lane ids, ``−1`` for ``None``, read from ``route_head``; see
  :meth:`LaneArrays.encode_route <socialrow.envs.vectorized.lanes.LaneArrays.encode_route>`)
  and socialrow's full route (``vehicle.socialrow_route``: lane codes), with the distance along
  it at the vehicle's start (``socialrow_start_m``, for the progress of agents);
* ``RegulatedRoad``'s yielding flags (``is_yielding``, ``yield_timer``) and its step counter
  per world (``regulation_steps``, the cadence of ``enforce_road_rules``);
* the route lane :func:`~socialrow.envs.scenarios.network.route_position` last matched
  (``route_k``: ``vehicle.socialrow_route_k``);
* the crash-clearing clock of :meth:`NetworkScenario.maintain
  <socialrow.envs.scenarios.network.NetworkScenario.maintain>` (``crashed_s``);
* the agents' last decision (``AgentVehicle.command``: maneuver, heading offset,
  acceleration command).

A slot whose vehicle left the road keeps its values with ``alive`` False. A new vehicle takes
the lowest dead slot (:func:`free_slot`) and goes to the end of the list (``order``: its
position in ``road.vehicles``, larger than every live vehicle's), so slot order and list order
differ once slots are reused: :meth:`GraphState.listed` gives the list order.

:func:`load_road` reads a highway-env road into one world and :func:`road_view` builds the
highway-env road of one world's arrays (every attribute ``load_road`` reads, so that stepping
the view continues the world as highway-env would): the bridge of the faithfulness tests, of
spawning through the scenario's own code, and of drawing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from numba import njit

from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.lanes import LaneArrays
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray
from socialrow.envs.vehicles import AgentVehicle


@dataclass
class GraphState:
    """Arrays of B worlds × N vehicle slots on one lane graph (units in brackets)."""

    x: FloatArray
    """``(B, N)`` centre x [m] (highway-env's world frame)."""
    y: FloatArray
    """``(B, N)`` centre y [m] (highway-env's: drawn downwards)."""
    heading: FloatArray
    """``(B, N)`` heading [rad]."""
    speed: FloatArray
    """``(B, N)`` speed [m/s]."""
    lane: IntArray
    """``(B, N)`` lane code of ``vehicle.lane_index`` (the closest lane at the last update)."""
    target_lane: IntArray
    """``(B, N)`` lane code of ``vehicle.target_lane_index``."""
    target_speed: FloatArray
    """``(B, N)`` ``vehicle.target_speed`` [m/s] (0 while yielding)."""
    delta: FloatArray
    """``(B, N)`` IDM exponent ``DELTA`` of each NPC (``randomize_behavior``) [-]."""
    timer: FloatArray
    """``(B, N)`` MOBIL decision timer of each NPC [s]."""
    steering: FloatArray
    """``(B, N)`` ``vehicle.action["steering"]`` [rad]."""
    acceleration: FloatArray
    """``(B, N)`` ``vehicle.action["acceleration"]`` [m/s²]."""
    crashed: BoolArray
    """``(B, N)`` ``vehicle.crashed``."""
    impact: FloatArray
    """``(B, N, 2)`` pending collision displacement [m] (``vehicle.impact``)."""
    has_impact: BoolArray
    """``(B, N)`` ``vehicle.impact is not None``."""
    alive: BoolArray
    """``(B, N)`` the slot holds a vehicle on the road."""
    is_agent: BoolArray
    """``(B, N)`` the slot holds a socialrow ``AgentVehicle`` (else a highway-env
    ``IDMVehicle``)."""
    ids: IntArray
    """``(B, N)`` metrics ids (``vehicle.metrics_id``), −1 for dead slots."""
    order: IntArray
    """``(B, N)`` list position of each slot in ``road.vehicles`` (−1 for dead slots): the
    order in which vehicles act, step and are tested for collisions."""
    route_roads: IntArray
    """``(B, N, R)`` road codes of highway-env's ``vehicle.route`` (−1 padded)."""
    route_ids: IntArray
    """``(B, N, R)`` its lane ids (−1 for ``None`` and padding)."""
    route_length: IntArray
    """``(B, N)`` valid entries of ``route_roads``."""
    route_head: IntArray
    """``(B, N)`` first entry not yet consumed (highway-env pops the list; here a pointer)."""
    path: IntArray
    """``(B, N, P)`` lane codes of ``vehicle.socialrow_route`` (socialrow's full route, one
    lane per road), −1 padded."""
    path_length: IntArray
    """``(B, N)`` valid entries of ``path``."""
    start_m: FloatArray
    """``(B, N)`` ``vehicle.socialrow_start_m``: distance along ``path`` at the start [m]."""
    is_yielding: BoolArray
    """``(B, N)`` ``RegulatedRoad``'s ``vehicle.is_yielding``."""
    yield_timer: IntArray
    """``(B, N)`` its ``vehicle.yield_timer`` [regulation periods]."""
    crashed_s: FloatArray
    """``(B, N)`` time since the NPC crashed (``socialrow_crashed_s``) [s]."""
    maneuver: IntArray
    """``(B, N)`` an agent's held maneuver (0 left, 1 keep, 2 right)."""
    steering_offset: FloatArray
    """``(B, N)`` an agent's heading offset command [rad]."""
    acceleration_command: FloatArray
    """``(B, N)`` an agent's acceleration command [m/s²]."""
    regulation_steps: IntArray
    """``(B,)`` ``RegulatedRoad.steps`` of each world."""
    route_k: IntArray
    """``(B, N)`` ``vehicle.socialrow_route_k``: the lane of ``path`` that
    :func:`~socialrow.envs.scenarios.network.route_position` last matched (its fallback inside
    junctions starts there)."""

    @classmethod
    def empty(cls, num_worlds: int, num_slots: int, route_size: int, path_size: int) -> GraphState:
        """All slots dead; routes of up to ``route_size`` entries, paths of ``path_size``."""
        shape = (num_worlds, num_slots)

        def zeros(dtype: type = np.float64) -> np.ndarray:
            return np.zeros(shape, dtype=dtype)

        def minus_one(*extra: int) -> np.ndarray:
            return np.full((*shape, *extra), -1, dtype=np.int64)

        return cls(
            x=zeros(),
            y=zeros(),
            heading=zeros(),
            speed=zeros(),
            lane=minus_one(),
            target_lane=minus_one(),
            target_speed=zeros(),
            delta=zeros(),
            timer=zeros(),
            steering=zeros(),
            acceleration=zeros(),
            crashed=zeros(bool),
            impact=np.zeros((*shape, 2)),
            has_impact=zeros(bool),
            alive=zeros(bool),
            is_agent=zeros(bool),
            ids=minus_one(),
            order=minus_one(),
            route_roads=minus_one(route_size),
            route_ids=minus_one(route_size),
            route_length=zeros(np.int64),
            route_head=zeros(np.int64),
            path=minus_one(path_size),
            path_length=zeros(np.int64),
            start_m=zeros(),
            is_yielding=zeros(bool),
            yield_timer=zeros(np.int64),
            crashed_s=zeros(),
            maneuver=np.ones(shape, dtype=np.int64),
            steering_offset=zeros(),
            acceleration_command=zeros(),
            regulation_steps=np.zeros(num_worlds, dtype=np.int64),
            route_k=zeros(np.int64),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """``(B, N)``."""
        return (int(self.x.shape[0]), int(self.x.shape[1]))

    def copy(self) -> GraphState:
        """A deep copy."""
        return GraphState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def listed(self, b: int) -> IntArray:
        """World ``b``'s live slots in list order (``road.vehicles`` order)."""
        live = np.flatnonzero(self.alive[b])
        out: IntArray = live[np.argsort(self.order[b, live], kind="stable")]
        return out


@njit(cache=True)
def stable_argsort(keys: IntArray) -> IntArray:
    """``np.argsort(keys, kind="stable")`` of an ``(N,)`` int array (a stable sort's result is
    unique): an insertion sort, hand-written because the keys (list orders) come nearly
    sorted and NumPy's merge sort costs seconds of compile time in each kernel using it."""
    n = keys.size
    out = np.arange(n)
    for i in range(1, n):
        moving = out[i]
        j = i - 1
        while j >= 0 and keys[out[j]] > keys[moving]:  # equal keys keep their order
            out[j + 1] = out[j]
            j -= 1
        out[j + 1] = moving
    return out


def free_slot(state: GraphState, b: int) -> int:
    """The lowest dead slot of world ``b``.

    Raises:
        RuntimeError: when every slot is taken.
    """
    dead = np.flatnonzero(~state.alive[b])
    if dead.size == 0:
        raise RuntimeError(f"world {b} has no free vehicle slot left ({state.shape[1]} slots)")
    return int(dead[0])


def load_road(
    state: GraphState, b: int, road: Road, lanes: LaneArrays, ids: Sequence[int] | None = None
) -> None:
    """Read a highway-env road's vehicles into world ``b`` (slot ``k`` = ``road.vehicles[k]``;
    the other slots dead), with ``road.steps`` of a ``RegulatedRoad``.

    Args:
        state: the arrays to fill.
        b: the world.
        road: a road of the network ``lanes`` was built from, holding ``IDMVehicle`` s and
            socialrow ``AgentVehicle`` s (exactly those classes, highway-env's vehicle size).
        lanes: the network's lane arrays.
        ids: metrics ids in list order (default: each vehicle's ``metrics_id``, else its
            list position).

    Raises:
        TypeError: for a vehicle of another class or size.
        ValueError: for more vehicles than slots, or a route longer than the arrays hold.
    """
    vehicles = list(road.vehicles)
    n = state.shape[1]
    if len(vehicles) > n:
        raise ValueError(f"{len(vehicles)} vehicles do not fit in {n} slots")
    for name in (f.name for f in fields(state)):
        arr = getattr(state, name)
        if name == "regulation_steps":
            arr[b] = int(getattr(road, "steps", 0))
            continue
        arr[b] = _EMPTY.get(name, 0)
    route_size, path_size = state.route_roads.shape[2], state.path.shape[2]
    for k, v in enumerate(vehicles):
        if type(v) not in (IDMVehicle, AgentVehicle):
            raise TypeError(
                f"vehicle {k} is a {type(v).__name__}: only IDMVehicle and "
                "AgentVehicle run on the vectorized engine"
            )
        if v.LENGTH != LENGTH_M or v.WIDTH != WIDTH_M:
            raise TypeError(f"vehicle {k} is {v.LENGTH} × {v.WIDTH} m, not {LENGTH_M} × {WIDTH_M}")
        agent = type(v) is AgentVehicle
        state.x[b, k], state.y[b, k] = float(v.position[0]), float(v.position[1])
        state.heading[b, k], state.speed[b, k] = float(v.heading), float(v.speed)
        state.lane[b, k] = lanes.index_of[v.lane_index]
        state.target_lane[b, k] = lanes.index_of[v.target_lane_index]
        state.target_speed[b, k] = float(v.target_speed)
        state.delta[b, k] = float(getattr(v, "DELTA", IDMVehicle.DELTA))
        state.timer[b, k] = float(getattr(v, "timer", 0.0))
        state.steering[b, k] = float(v.action["steering"])
        state.acceleration[b, k] = float(v.action["acceleration"])
        state.crashed[b, k] = bool(v.crashed)
        if v.impact is not None:
            state.impact[b, k] = v.impact
            state.has_impact[b, k] = True
        state.alive[b, k] = True
        state.is_agent[b, k] = agent
        state.ids[b, k] = (
            k
            if ids is None and not hasattr(v, "metrics_id")
            else (int(ids[k]) if ids is not None else int(v.metrics_id))
        )
        state.order[b, k] = k
        roads, route_ids, length = lanes.encode_route(v.route, route_size)
        state.route_roads[b, k], state.route_ids[b, k] = roads, route_ids
        state.route_length[b, k], state.route_head[b, k] = length, 0
        path = getattr(v, "socialrow_route", ())
        if len(path) > path_size:
            raise ValueError(f"vehicle {k}: a route of {len(path)} lanes does not fit {path_size}")
        state.path[b, k, : len(path)] = lanes.codes(path)
        state.path_length[b, k] = len(path)
        state.start_m[b, k] = float(getattr(v, "socialrow_start_m", 0.0))
        state.is_yielding[b, k] = bool(getattr(v, "is_yielding", False))
        state.yield_timer[b, k] = int(getattr(v, "yield_timer", 0))
        state.crashed_s[b, k] = float(getattr(v, "socialrow_crashed_s", 0.0))
        state.route_k[b, k] = int(getattr(v, "socialrow_route_k", 0))
        if agent:
            state.maneuver[b, k] = int(v.maneuver)
            state.steering_offset[b, k] = float(v.steering_offset_rad)
            state.acceleration_command[b, k] = float(v.acceleration_mps2)


def road_view(
    state: GraphState,
    b: int,
    network: RoadNetwork,
    lanes: LaneArrays,
    np_random: np.random.RandomState | None = None,
) -> RegulatedRoad:
    """A highway-env ``RegulatedRoad`` holding world ``b``'s live vehicles in list order, with
    every attribute :func:`load_road` reads: stepping it continues the world as highway-env
    would (the reference of the faithfulness tests; also for drawing and inspection)."""
    road = RegulatedRoad(network=network, np_random=np_random or np.random.RandomState(0))
    road.steps = int(state.regulation_steps[b])
    for k in state.listed(b).tolist():
        agent = bool(state.is_agent[b, k])
        cls = AgentVehicle if agent else IDMVehicle
        position = np.array([state.x[b, k], state.y[b, k]])
        v = cls(road, position, float(state.heading[b, k]), float(state.speed[b, k]))
        v.lane_index = lanes.lane_index[int(state.lane[b, k])]
        v.lane = network.get_lane(v.lane_index)
        v.target_lane_index = lanes.lane_index[int(state.target_lane[b, k])]
        v.target_speed = float(state.target_speed[b, k])
        if not agent:
            v.DELTA = float(state.delta[b, k])
            v.timer = float(state.timer[b, k])
        v.action = {
            "steering": float(state.steering[b, k]),
            "acceleration": float(state.acceleration[b, k]),
        }
        v.crashed = bool(state.crashed[b, k])
        v.impact = state.impact[b, k].copy() if state.has_impact[b, k] else None
        head, length = int(state.route_head[b, k]), int(state.route_length[b, k])
        v.route = [
            (
                *lanes.roads[int(state.route_roads[b, k, q])],
                None if state.route_ids[b, k, q] < 0 else int(state.route_ids[b, k, q]),
            )
            for q in range(head, length)
        ]
        path = state.path[b, k, : int(state.path_length[b, k])]
        v.socialrow_route = tuple(lanes.lane_index[int(c)] for c in path)
        v.socialrow_route_k = int(state.route_k[b, k])
        v.socialrow_start_m = float(state.start_m[b, k])
        if state.is_yielding[b, k]:
            v.is_yielding = True
        if state.is_yielding[b, k] or state.yield_timer[b, k]:
            v.yield_timer = int(state.yield_timer[b, k])
        if state.crashed_s[b, k]:
            v.socialrow_crashed_s = float(state.crashed_s[b, k])
        v.metrics_id = int(state.ids[b, k])
        if agent:
            v.maneuver = int(state.maneuver[b, k])
            v.steering_offset_rad = float(state.steering_offset[b, k])
            v.acceleration_mps2 = float(state.acceleration_command[b, k])
        road.vehicles.append(v)
    return road


_EMPTY: dict[str, object] = {
    "lane": -1,
    "target_lane": -1,
    "ids": -1,
    "order": -1,
    "route_roads": -1,
    "route_ids": -1,
    "path": -1,
    "maneuver": 1,
    "crashed": False,
    "has_impact": False,
    "alive": False,
    "is_agent": False,
    "is_yielding": False,
}
"""Values of a dead slot (0 elsewhere)."""
_CLEARED = tuple(
    (f.name, _EMPTY.get(f.name, 0)) for f in fields(GraphState) if f.name != "regulation_steps"
)
"""Each per-slot field and its dead value (:func:`clear_slot`'s, read once)."""


__all__ = ["GraphState", "clear_slot", "free_slot", "load_road", "road_view", "stable_argsort"]


def clear_slot(state: GraphState, b: int, k: int) -> None:
    """Give slot ``k`` of world ``b`` the values of a dead slot (those :func:`load_road` leaves
    in unused slots): a new vehicle starts from them (``alive`` stays False until it is set)."""
    for name, value in _CLEARED:
        getattr(state, name)[b, k] = value
