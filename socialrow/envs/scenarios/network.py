"""What the scenarios that simulate a whole road network share (``merge``, ``intersection``,
``roundabout``, ``town``).

Unlike ``highway``'s moving window, these scenarios simulate a fixed network: vehicles enter at
the network's entries, drive a route of highway-env lane indices ``(from, to, id)`` to an exit
and leave there. :class:`NetworkScenario` implements the :class:`~.base.Scenario` interface once
for all of them; a subclass only describes its :class:`Layout` (the network, its routes, which
roads the density is counted on and where vehicles may be placed).

Road. A highway-env ``RegulatedRoad`` (``highway_env.road.regulation``) on the layout's
``RoadNetwork``: every half second it predicts the vehicles' trajectories along their routes and
makes the highway-env ``IDMVehicle`` on the lower-priority lane (``lane.priority``, higher has
the right of way; the rear one on ties) of each possible conflict yield. highway-env's objects
run unmodified (the reference engine; fast paths for these roads belong to the vectorized
engine). The network is built once per scenario and shared by every road
:meth:`NetworkScenario.make_road` makes (highway-env never mutates a network), so its lane graph
and conflict zones are computed once. ``EnvConfig.lanes_count`` and
``lane_width_m`` are ``highway``'s: these layouts keep highway-env's 4 m lanes and their own lane
counts.

Placement. Vehicles are placed on fixed *slots*: points on the lane centre lines of the layout's
placeable lanes (every lane of a route except the junction connectors), :data:`MIN_SPACING_M`
apart along each lane and half of that from its ends (so that two slots on consecutive lanes are
also :data:`MIN_SPACING_M` apart), keeping only slots not :func:`too_close` to an earlier slot
(lanes that meet at a junction node). The lanes are those of the routes and, on multi-lane
roads, their parallel lanes (with the route continued from there). The number of slots is
the scenario's :meth:`~NetworkScenario.capacity`. Agents take entry-lane slots (one entry each
first, then behind each other), NPCs a random choice of the other slots, each with a random route
through its slot's lane. Initial speeds are lowered to IDM's equilibrium speed for the distance
to the vehicle ahead along the route, so a dense scene starts as a queue, not as a pile-up.

Traffic. After each step (:meth:`NetworkScenario.maintain`) NPCs past the end of their route (or
off the network) leave, crashed NPCs are removed after :data:`CRASH_CLEAR_S` (a wreck does not
block the network for the rest of the episode), and while fewer vehicles than wanted are on the
road (the density schedule's value at that time), up to :data:`SPAWNS_PER_STEP` new NPCs
enter at random entries whose first :data:`MIN_SPACING_M` is free; when the entries cannot
supply them (queues back up to them, or the schedule rises faster than vehicles can enter) the
rest are placed on free placement slots at least :data:`HIDDEN_SPAWN_M` from every agent, as
at the start. Agents are never moved or removed.

Routes given to highway-env. ``vehicle.socialrow_route`` is the full route with a lane id on
every road. highway-env's own ``vehicle.route`` (consumed by ``ControlledVehicle.follow_road``
as the vehicle drives; its first element is the lane the vehicle is on, as
``plan_route_to`` stores it) carries the same roads, but the lane id ``None`` where a multi-lane
road has as many lanes as the one before it (and no fewer than any before it), so that
highway-env keeps the vehicle in the lane it drives in (a vehicle that changed lanes on the
roundabout's ring is not pulled back). Elsewhere (where the lane count changes, one-lane
roads) the id is the one highway-env's ``next_lane`` picks there anyway (the closest lane); it
must be explicit for ``position_heading_along_route``, which would otherwise look up
the current lane id on a road that may not have it (the on-ramp's lane 2 has no continuation
with id 2; a ring lane 1 none on the exit).

Progress. :func:`route_position` finds the vehicle on its route by its road; where
highway-env's closest lane is off the route (a crossing connector inside the intersection; the
ring's other lane is on the route's road and fine) it takes the route lane the vehicle lies on
best instead of that lane's coordinate, so progress does not jump inside junctions.
"""

from __future__ import annotations

import functools
import itertools
from abc import abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.lane import AbstractLane, StraightLane, lane_from_config
from highway_env.road.regulation import RegulatedRoad
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.scenarios.base import Scenario
from socialrow.envs.vehicles import AgentVehicle

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig

LaneIndex = tuple[str, str, int]
"""highway-env lane index ``(from node, to node, lane id)``."""
RoadId = tuple[str, str]
"""A road: the ``(from, to)`` nodes of its parallel lanes."""
Route = tuple[LaneIndex, ...]
"""Lane indices from an entry lane to an exit lane, each lane's ``to`` the next one's ``from``."""

MIN_SPACING_M = 10.0
"""Least centre-to-centre distance of two placed or spawned vehicles on one lane [m] (a 5 m
car and a 5 m gap: IDM's jam distance, so the densest start is a standing queue)."""
CHORD_TOLERANCE_M = 0.25
"""Centre distances down to :data:`MIN_SPACING_M` minus this are far enough [m]: two slots
:data:`MIN_SPACING_M` apart along a curved lane are a slightly shorter chord apart."""
CRASH_CLEAR_S = 2.0
"""A crashed NPC is removed this long after its crash [s]."""
SPAWNS_PER_STEP = 2
"""Most NPCs :meth:`NetworkScenario.maintain` adds in one step."""
HIDDEN_SPAWN_M = 40.0
"""A vehicle placed on a free slot inside the network (the entries blocked or a rising density
schedule) is placed at least this far from every agent [m]."""
AGENT_START_FRACTION = 0.5
"""The first agent on an entry lane takes the slot nearest this fraction of the lane's length
from its start (the ones after it the slots behind)."""
ARRIVAL_TOLERANCE_M = 1.0
"""An agent has arrived within this distance before the end of its route's last lane [m]."""
OFF_NETWORK_M = 8.0
"""An NPC this far from the centre line of the lane it is nearest to has left the network [m]."""
ABREAST_M = 3.0
"""Two vehicles at least this far to the side of each other [m] are abreast (on parallel 4 m
lanes: 4 m), and may be nearer than :data:`MIN_SPACING_M`."""


# --- building networks ---------------------------------------------------------------------


def highway_env_network(env_class: type[AbstractEnv]) -> RoadNetwork:
    """The ``RoadNetwork`` a highway-env environment's ``_make_road`` builds, without making the
    environment (no observation, action or rendering set up).

    ``_make_road`` only reads ``self.config`` and ``self.np_random`` (which it hands to the
    ``Road`` it makes, none of its geometry is random), so a bare instance with the class's
    default config is enough.
    """
    env = object.__new__(env_class)  # no __init__: it would build spaces, a viewer, a scene
    env.config = env_class.default_config()
    env.np_random = np.random.default_rng(0)
    env._make_road()
    return env.road.network


def trimmed(lane: StraightLane, start_s: float, end_s: float) -> StraightLane:
    """A copy of a straight lane cut to its stretch from ``start_s`` to ``end_s`` [m] (local
    longitudinal coordinates); everything else (width, lines, limits, priority) is kept."""
    config = lane.to_config()["config"]
    config["start"] = lane.position(start_s, 0.0)
    config["end"] = lane.position(end_s, 0.0)
    return StraightLane(**config)


def replace_lane(network: RoadNetwork, index: LaneIndex, lane: AbstractLane) -> None:
    """Put ``lane`` in place of the network's lane ``index``."""
    _from, _to, _id = index
    network.graph[_from][_to][_id] = lane


def set_priority(network: RoadNetwork, roads: Iterable[RoadId], priority: int) -> None:
    """Set ``lane.priority`` of every lane of the given roads (highway-env: higher has the right
    of way)."""
    for _from, _to in roads:
        for lane in network.graph[_from][_to]:
            lane.priority = priority


def translated(lane: AbstractLane, offset: np.ndarray) -> AbstractLane:
    """A copy of ``lane`` moved by ``offset`` [m] (through highway-env's ``to_config``)."""
    cfg = lane.to_config()
    config = dict(cfg["config"])
    for key in ("start", "end", "center"):
        if key in config:
            config[key] = np.asarray(config[key], dtype=float) + offset
    return lane_from_config({"class_path": cfg["class_path"], "config": config})


def copy_network(
    target: RoadNetwork,
    source: RoadNetwork,
    offset: Sequence[float],
    prefix: str,
    rename: Mapping[str, str] | None = None,
) -> None:
    """Add translated copies of all of ``source``'s lanes to ``target``.

    Args:
        offset: translation [m], ``(x, y)``.
        prefix: prepended to every node name (``"I:"``: ``o0`` becomes ``I:o0``).
        rename: full new names for some of ``source``'s nodes instead (to join two networks at a
            shared node: the lanes of both must meet at the same point).
    """
    rename = dict(rename or {})
    shift = np.asarray(offset, dtype=float)

    def node(name: str) -> str:
        return rename.get(name, prefix + name)

    for _from, to_dict in source.graph.items():
        for _to, lanes in to_dict.items():
            for lane in lanes:
                target.add_lane(node(_from), node(_to), translated(lane, shift))


def route_along(network: RoadNetwork, nodes: Sequence[str], first_id: int = 0) -> Route:
    """The route through ``nodes`` starting in lane ``first_id``: on each next road the same lane
    id where it has as many lanes, else the lane closest to where the previous lane ends (what
    highway-env's ``RoadNetwork.next_lane`` does)."""
    route: list[LaneIndex] = [(nodes[0], nodes[1], first_id)]
    for _from, _to in itertools.pairwise(nodes[1:]):
        prev = route[-1]
        prev_lane = network.get_lane(prev)
        lanes = network.graph[_from][_to]
        if len(lanes) == len(network.graph[prev[0]][prev[1]]):
            lane_id = prev[2]
        else:
            end = prev_lane.position(prev_lane.length, 0.0)
            lane_id = min(range(len(lanes)), key=lambda i: lanes[i].distance(end))
        route.append((_from, _to, lane_id))
    return tuple(route)


def shortest_route(network: RoadNetwork, start: str, goal: str, first_id: int = 0) -> Route:
    """:func:`route_along` highway-env's ``shortest_path`` from node ``start`` to ``goal``.

    Raises:
        ValueError: when ``goal`` cannot be reached.
    """
    nodes = network.shortest_path(start, goal)
    if len(nodes) < 2:
        raise ValueError(f"no path from {start!r} to {goal!r}")
    return route_along(network, nodes, first_id)


def is_connected(route: Sequence[LaneIndex]) -> bool:
    """Whether each lane of ``route`` ends at the node the next one starts from."""
    return all(a[1] == b[0] for a, b in itertools.pairwise(route))


def carriageway_length_m(network: RoadNetwork, roads: Iterable[RoadId]) -> float:
    """Summed length of the roads' lane 0 [m] (a road's parallel lanes counted once)."""
    return float(sum(network.graph[f][t][0].length for f, t in roads))


def highway_env_route(network: RoadNetwork, route: Route) -> list[tuple[str, str, int | None]]:
    """The route as ``vehicle.route`` for highway-env (module docstring): lane id ``None`` where
    a multi-lane road has as many lanes as the road before it and at least as many as every
    road before it (``position_heading_along_route`` puts the vehicle's current lane id there)."""
    out: list[tuple[str, str, int | None]] = [route[0]]
    most = len(network.graph[route[0][0]][route[0][1]])
    for prev, index in itertools.pairwise(route):
        count = len(network.graph[index[0]][index[1]])
        same = count == len(network.graph[prev[0]][prev[1]])
        # None only where every lane id the vehicle can have until then exists on this road
        out.append((index[0], index[1], None) if same and count >= most > 1 else index)
        most = max(most, count)
    return out


# --- where vehicles are on their routes ----------------------------------------------------


def route_position(vehicle: Vehicle, route: Sequence[LaneIndex]) -> tuple[int, float]:
    """``(k, s)``: the vehicle is on ``route[k]`` at longitudinal coordinate ``s`` [m].

    The vehicle's road is looked up in the route (the route's lane on that road, so a parallel
    lane counts as the route's). Inside a junction highway-env may find a crossing connector
    closest to the vehicle; then the route lane from the last one matched (stored on the vehicle
    as ``socialrow_route_k``) on whose stretch the vehicle lies best is taken, so progress does
    not jump there.
    """
    network = vehicle.road.network
    here = vehicle.lane_index[:2]
    last = int(getattr(vehicle, "socialrow_route_k", 0))
    for k in range(len(route)):
        if route[k][:2] == here:
            vehicle.socialrow_route_k = k
            s, _ = network.get_lane(route[k]).local_coordinates(vehicle.position)
            return k, float(s)
    best: tuple[float, int, float] | None = None
    for k in range(last, min(last + 2, len(route))):
        lane = network.get_lane(route[k])
        s, lat = lane.local_coordinates(vehicle.position)
        cost = abs(lat) + max(0.0, -s) + max(0.0, s - lane.length)
        if best is None or cost < best[0]:
            best = (cost, k, float(s))
    assert best is not None
    return best[1], best[2]


def distance_along_m(vehicle: Vehicle, route: Sequence[LaneIndex]) -> float:
    """Distance from the start of ``route``'s first lane to the vehicle along the route [m]
    (:func:`route_position`; within a lane the local coordinate, unclipped)."""
    network = vehicle.road.network
    k, s = route_position(vehicle, route)
    return float(sum(network.get_lane(index).length for index in route[:k]) + s)


def _is_done(vehicle: Vehicle) -> bool:
    """Whether an NPC has left: past the end of its route's last lane, or off the network."""
    lane = vehicle.road.network.get_lane(vehicle.lane_index)
    s, lat = lane.local_coordinates(vehicle.position)
    if abs(lat) > OFF_NETWORK_M:
        return True
    route = getattr(vehicle, "socialrow_route", None)
    if not route:
        return bool(s > lane.length and not vehicle.road.network.graph.get(vehicle.lane_index[1]))
    k, s = route_position(vehicle, route)
    return k == len(route) - 1 and s >= vehicle.road.network.get_lane(route[-1]).length


def equilibrium_speed_mps(distance_m: float, desired_mps: float) -> float:
    """Highest speed at which IDM's desired centre-to-centre distance ``DISTANCE_WANTED +
    v · TIME_WANTED`` fits ``distance_m`` [m], at most ``desired_mps`` [m/s]."""
    v = (distance_m - IDMVehicle.DISTANCE_WANTED) / IDMVehicle.TIME_WANTED
    return float(np.clip(v, 0.0, desired_mps))


def too_close(p1: np.ndarray, h1: float, p2: np.ndarray, h2: float) -> bool:
    """Whether two vehicles at positions ``p1``, ``p2`` [m] with headings ``h1``, ``h2`` [rad]
    are too close to be placed so: nearer than :data:`MIN_SPACING_M` centre to centre (less
    :data:`CHORD_TOLERANCE_M`) unless
    abreast (at least :data:`ABREAST_M` to the side of each other's heading, as on two parallel
    lanes), and abreast but with their boxes (a car, 1 m longer and wider) overlapping."""
    offset = np.asarray(p2, dtype=float) - np.asarray(p1, dtype=float)
    if float(np.hypot(*offset)) >= MIN_SPACING_M - CHORD_TOLERANCE_M:
        return False
    side_1 = abs(np.cos(h1) * offset[1] - np.sin(h1) * offset[0])
    side_2 = abs(np.cos(h2) * offset[1] - np.sin(h2) * offset[0])
    if side_1 < ABREAST_M or side_2 < ABREAST_M:
        return True
    length, width = float(Vehicle.LENGTH) + 1.0, float(Vehicle.WIDTH) + 1.0
    return boxes_overlap(p1, h1, p2, h2, length, width)


def boxes_overlap(
    p1: np.ndarray, h1: float, p2: np.ndarray, h2: float, length_m: float, width_m: float
) -> bool:
    """Whether two ``length_m`` × ``width_m`` rectangles centred at ``p1``, ``p2`` [m] along
    headings ``h1``, ``h2`` [rad] overlap (separating axes; touching is not overlapping).

    Written out because highway-env's ``utils.rotated_rectangles_intersect`` rotates the point
    by ``+angle`` instead of ``−angle`` in ``point_in_rotated_rectangle``, which mirrors the
    rectangle for headings off the axes (a ring's).
    """
    offset = np.asarray(p2, dtype=float) - np.asarray(p1, dtype=float)
    axes = [np.array([np.cos(h), np.sin(h)]) for h in (h1, h2)]
    axes += [np.array([-a[1], a[0]]) for a in axes]
    u1, u2, v1, v2 = axes
    for axis in axes:
        reach = (length_m / 2) * (abs(u1 @ axis) + abs(u2 @ axis)) + (width_m / 2) * (
            abs(v1 @ axis) + abs(v2 @ axis)
        )
        if abs(offset @ axis) >= reach - 1e-9:
            return False
    return True


# --- the road ------------------------------------------------------------------------------


# --- layouts -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Slot:
    """A place a vehicle may be put at the start of an episode."""

    lane_index: LaneIndex
    s_m: float
    """Longitudinal coordinate on the lane [m]."""
    position: np.ndarray = field(compare=False, repr=False)
    """World position [m], shape ``(2,)``."""
    heading: float = field(compare=False, repr=False)
    """Lane heading there [rad]."""


@dataclass(frozen=True)
class Layout:
    """What a network scenario is made of."""

    network: RoadNetwork
    """The lanes (shared by every road made from it: never mutate them)."""
    routes: tuple[Route, ...]
    """Every route traffic takes, entry lane to exit lane."""
    carriageways: tuple[RoadId, ...]
    """The roads the density is counted on (lane 0 of each summed)."""
    connectors: frozenset[RoadId] = frozenset()
    """Junction connector roads (inside an intersection): no vehicle is placed on them."""


@dataclass(frozen=True)
class Geometry:
    """A :class:`Layout` with what is derived from it once (cached per scenario)."""

    layout: Layout
    road_length_m: float
    """:func:`carriageway_length_m` of the layout's carriageways [m]."""
    entries: tuple[LaneIndex, ...]
    """Distinct first lanes of the routes, in route order."""
    exits: tuple[LaneIndex, ...]
    """Distinct last lanes of the routes, in route order."""
    slots: tuple[Slot, ...]
    """Placement slots (module docstring)."""
    routes_from: Mapping[LaneIndex, tuple[Route, ...]]
    """Routes starting at each entry lane."""
    template: RoadNetwork
    """The network every road of the scenario shares (never mutated)."""
    routes_through: Mapping[LaneIndex, tuple[Route, ...]]
    """Suffixes of the routes from each lane they take, or from a lane parallel to it (the
    route continued from there by :func:`route_along`)."""


def _make_geometry(layout: Layout) -> Geometry:
    network = layout.network
    for route in layout.routes:
        if not is_connected(route):
            raise ValueError(f"route {route!r} is not a connected lane sequence")
    entries = tuple(dict.fromkeys(route[0] for route in layout.routes))
    exits = tuple(dict.fromkeys(route[-1] for route in layout.routes))
    routes_from = {e: tuple(r for r in layout.routes if r[0] == e) for e in entries}
    through: dict[LaneIndex, list[Route]] = {}
    for route in layout.routes:
        nodes = [route[0][0], *(index[1] for index in route)]
        for k, (_from, _to, _) in enumerate(route):
            for lane_id in range(len(network.graph[_from][_to])):
                suffix = route[k:] if lane_id == route[k][2] else None
                suffix = suffix or route_along(network, nodes[k:], lane_id)
                if suffix not in through.setdefault((_from, _to, lane_id), []):
                    through[(_from, _to, lane_id)].append(suffix)
    slots: list[Slot] = []
    half = MIN_SPACING_M / 2
    for index in sorted(through):
        if index[:2] in layout.connectors:
            continue
        lane = network.get_lane(index)
        for s in np.arange(half, lane.length - half + 1e-9, MIN_SPACING_M):
            position = lane.position(float(s), 0.0)
            heading = float(lane.heading_at(float(s)))
            if any(too_close(position, heading, o.position, o.heading) for o in slots):
                continue
            slots.append(Slot(index, float(s), position, heading))
    template = network
    return Geometry(
        layout=layout,
        road_length_m=carriageway_length_m(network, layout.carriageways),
        entries=entries,
        exits=exits,
        slots=tuple(slots),
        routes_from=routes_from,
        template=template,
        routes_through={k: tuple(v) for k, v in through.items()},
    )


class NetworkScenario(Scenario):
    """A scenario simulating a whole road network (module docstring); subclasses give
    :meth:`build_layout`."""

    has_priorities = True
    shares_network = True

    @abstractmethod
    def build_layout(self) -> Layout:
        """The scenario's network, routes and counted roads (built once, then cached)."""

    def __reduce__(self) -> tuple[object, tuple[str]]:
        """Pickle by name: unpickles to the shared instance of ``get_scenario`` (the cached
        geometry does not travel)."""
        from socialrow.envs.scenarios import get_scenario

        return get_scenario, (self.name,)

    @functools.cached_property
    def geometry(self) -> Geometry:
        """The cached :class:`Geometry` of :meth:`build_layout`."""
        return _make_geometry(self.build_layout())

    @property
    def network(self) -> RoadNetwork:
        """The scenario's (shared) road network."""
        return self.geometry.layout.network

    @property
    def routes(self) -> tuple[Route, ...]:
        """Every route of the scenario, entry lane to exit lane."""
        return self.geometry.layout.routes

    def road_length_m(self, config: EnvConfig) -> float:
        return self.geometry.road_length_m

    def capacity(self, config: EnvConfig) -> int:
        return len(self.geometry.slots)

    def make_road(self, config: EnvConfig, np_random: np.random.RandomState) -> Road:
        return RegulatedRoad(network=self.geometry.template, np_random=np_random)

    # -- populate ---------------------------------------------------------------------------

    def populate(
        self, road: Road, config: EnvConfig, rng: np.random.Generator, n_vehicles: int
    ) -> tuple[list[AgentVehicle], list[Vehicle]]:
        geometry = self.geometry
        slots = geometry.slots
        n_vehicles = int(n_vehicles)
        if not config.n_agents <= n_vehicles <= len(slots):
            raise ValueError(
                f"cannot place {n_vehicles} vehicles ({config.n_agents} agents) on the "
                f"{self.name} road: it has {len(slots)} places"
            )
        used: set[int] = set()
        placed: list[tuple[Vehicle, Route]] = []
        agents: list[AgentVehicle] = []
        entries = [geometry.entries[i] for i in rng.permutation(len(geometry.entries))]
        for k in range(config.n_agents):
            entry = entries[k % len(entries)]
            slot_id = self._agent_slot(entry, used)
            used.add(slot_id)
            slot = slots[slot_id]
            options = geometry.routes_through[slot.lane_index]
            from_entry = geometry.routes_from.get(slot.lane_index, options)
            route = from_entry[int(rng.integers(len(from_entry)))]
            agent = AgentVehicle(road, slot.position, slot.heading, 0.0)
            self._set_route(agent, route)
            agents.append(agent)
            placed.append((agent, route))
        free = [i for i in range(len(slots)) if i not in used]
        n_npcs = n_vehicles - config.n_agents
        chosen = sorted(rng.choice(len(free), size=n_npcs, replace=False).tolist())
        npcs: list[Vehicle] = []
        for i in chosen:
            slot = slots[free[i]]
            options = geometry.routes_through[slot.lane_index]
            route = options[int(rng.integers(len(options)))]
            npc = IDMVehicle(road, slot.position, slot.heading, 0.0)
            self._set_route(npc, route)
            npc.randomize_behavior()
            npcs.append(npc)
            placed.append((npc, route))
        for vehicle, route in placed:
            distance = self._leader_distance_m(vehicle, route, placed)
            if isinstance(vehicle, AgentVehicle):
                desired = float(rng.uniform(*config.agent_speed_range_mps))
                desired = min(desired, self._speed_limit_mps(route, config))
                vehicle.speed = equilibrium_speed_mps(distance, desired)
                vehicle.target_speed = vehicle.speed
            else:
                target = min(
                    float(rng.uniform(*config.npc_speed_range_mps)),
                    self._speed_limit_mps(route, config),
                )
                vehicle.target_speed = target
                vehicle.speed = equilibrium_speed_mps(distance, target)
        road.vehicles.extend(agents)
        road.vehicles.extend(npcs)
        return agents, npcs

    def _agent_slot(self, entry: LaneIndex, used: set[int]) -> int:
        """The slot for the next agent on ``entry``: the first free one of the entry lane from
        :data:`AGENT_START_FRACTION` of its length backwards, then forwards; any free
        entry-lane slot, then any free slot, when the lane is full."""
        slots = self.geometry.slots
        lane_length = self.network.get_lane(entry).length
        aim = AGENT_START_FRACTION * lane_length
        on_lane = [i for i, slot in enumerate(slots) if slot.lane_index == entry]
        behind = sorted((i for i in on_lane if slots[i].s_m <= aim), key=lambda i: -slots[i].s_m)
        ahead = sorted((i for i in on_lane if slots[i].s_m > aim), key=lambda i: slots[i].s_m)
        entry_lanes = set(self.geometry.entries)
        fallback = [i for i, slot in enumerate(slots) if slot.lane_index in entry_lanes]
        for i in [*behind, *ahead, *fallback, *range(len(slots))]:
            if i not in used:
                return i
        raise ValueError(f"no free place left on the {self.name} road")  # pragma: no cover

    def _set_route(self, vehicle: Vehicle, route: Route) -> None:
        vehicle.socialrow_route = tuple(route)
        vehicle.route = highway_env_route(self.network, route)
        vehicle.target_lane_index = route[0]
        vehicle.socialrow_route_k = 0
        vehicle.socialrow_start_m = distance_along_m(vehicle, route)

    def _speed_limit_mps(self, route: Route, config: EnvConfig) -> float:
        """The lowest speed limit on the route and the configured one [m/s]."""
        limits = [self.network.get_lane(index).speed_limit for index in route]
        return float(min([config.speed_limit_mps, *(v for v in limits if v is not None)]))

    @staticmethod
    def _leader_distance_m(
        vehicle: Vehicle, route: Route, others: Iterable[tuple[Vehicle, Route]]
    ) -> float:
        """Centre distance to the nearest other vehicle ahead in the route's lanes [m] (inf when
        none)."""
        network = vehicle.road.network
        cumulative = np.concatenate(
            ([0.0], np.cumsum([network.get_lane(index).length for index in route]))
        )
        where = {index: k for k, index in enumerate(route)}
        own = distance_along_m(vehicle, route)
        best = float("inf")
        for other, _ in others:
            if other is vehicle:
                continue
            k = where.get(other.lane_index)
            if k is None:
                continue
            s, _ = network.get_lane(other.lane_index).local_coordinates(other.position)
            ahead = cumulative[k] + float(s) - own
            if 0.0 < ahead < best:
                best = float(ahead)
        return best

    # -- maintain ---------------------------------------------------------------------------

    def maintain(
        self,
        road: Road,
        config: EnvConfig,
        rng: np.random.Generator,
        agents: Sequence[AgentVehicle],
        n_target: int,
    ) -> list[Vehicle]:
        keep = {id(agent) for agent in agents}
        gone: list[Vehicle] = []
        for vehicle in road.vehicles:
            if id(vehicle) in keep or isinstance(vehicle, AgentVehicle):
                continue
            if vehicle.crashed:
                vehicle.socialrow_crashed_s = (
                    float(getattr(vehicle, "socialrow_crashed_s", 0.0)) + config.dt_s
                )
                if vehicle.socialrow_crashed_s >= CRASH_CLEAR_S - 1e-9:
                    gone.append(vehicle)
            elif _is_done(vehicle):
                gone.append(vehicle)
        if gone:
            drop = {id(v) for v in gone}
            road.vehicles[:] = [v for v in road.vehicles if id(v) not in drop]
        added: list[Vehicle] = []
        entries = self.geometry.entries
        for i in rng.permutation(len(entries)).tolist():
            if len(road.vehicles) >= n_target or len(added) >= SPAWNS_PER_STEP:
                break
            npc = self._spawn_at(road, config, rng, entries[i])
            if npc is not None:
                added.append(npc)
        room = min(n_target - len(road.vehicles), SPAWNS_PER_STEP - len(added))
        if room > 0:
            # the entries are blocked (queues reach back to them) or cannot keep up with a
            # rising schedule: place the rest on free slots out of the agents' sight
            added += self._spawn_in_slots(road, config, rng, agents, room)
        if (added or gone) and hasattr(road, "invalidate"):
            road.invalidate()
        return added

    def _spawn_in_slots(
        self,
        road: Road,
        config: EnvConfig,
        rng: np.random.Generator,
        agents: Sequence[AgentVehicle],
        n: int,
    ) -> list[Vehicle]:
        """Up to ``n`` new NPCs on free placement slots (as :meth:`populate` places them) at
        least :data:`HIDDEN_SPAWN_M` from every agent, each with a random route through its
        slot's lane and the IDM equilibrium speed for the distance to its leader."""
        slots = self.geometry.slots
        added: list[Vehicle] = []
        agent_xy = np.array([a.position for a in agents]).reshape(-1, 2)
        for i in rng.permutation(len(slots)).tolist():
            if len(added) >= n:
                break
            slot = slots[i]
            if agent_xy.size and np.min(np.hypot(*(agent_xy - slot.position).T)) < HIDDEN_SPAWN_M:
                continue
            if any(
                too_close(slot.position, slot.heading, v.position, v.heading) for v in road.vehicles
            ):
                continue
            options = self.geometry.routes_through[slot.lane_index]
            route = options[int(rng.integers(len(options)))]
            npc = IDMVehicle(road, slot.position, slot.heading, 0.0)
            self._set_route(npc, route)
            npc.target_speed = min(
                float(rng.uniform(*config.npc_speed_range_mps)),
                self._speed_limit_mps(route, config),
            )
            distance = self._leader_distance_m(npc, route, ((v, ()) for v in road.vehicles))
            npc.speed = equilibrium_speed_mps(distance, npc.target_speed)
            npc.randomize_behavior()
            road.vehicles.append(npc)
            added.append(npc)
        return added

    def _spawn_at(
        self, road: Road, config: EnvConfig, rng: np.random.Generator, entry: LaneIndex
    ) -> IDMVehicle | None:
        """A new NPC at the start of ``entry`` unless a vehicle is :func:`too_close` to it there."""
        lane = self.network.get_lane(entry)
        s = MIN_SPACING_M / 2
        position, heading = lane.position(s, 0.0), float(lane.heading_at(s))
        for other in road.vehicles:
            if too_close(position, heading, other.position, other.heading):
                return None
        options = self.geometry.routes_from[entry]
        route = options[int(rng.integers(len(options)))]
        target = min(
            float(rng.uniform(*config.npc_speed_range_mps)), self._speed_limit_mps(route, config)
        )
        npc = IDMVehicle(road, position, heading, 0.0)
        self._set_route(npc, route)
        npc.target_speed = target
        distance = self._leader_distance_m(npc, route, ((v, ()) for v in road.vehicles))
        npc.speed = equilibrium_speed_mps(distance, target)
        npc.randomize_behavior()
        road.vehicles.append(npc)
        return npc

    # -- progress ---------------------------------------------------------------------------

    def progress_m(self, vehicle: AgentVehicle) -> float:
        route = vehicle.socialrow_route
        return float(distance_along_m(vehicle, route) - vehicle.socialrow_start_m)

    def arrived(self, vehicle: AgentVehicle, config: EnvConfig) -> bool:
        route = vehicle.socialrow_route
        k, s = route_position(vehicle, route)
        last = vehicle.road.network.get_lane(route[-1])
        return k == len(route) - 1 and s >= last.length - ARRIVAL_TOLERANCE_M


__all__ = [
    "ABREAST_M",
    "AGENT_START_FRACTION",
    "ARRIVAL_TOLERANCE_M",
    "CHORD_TOLERANCE_M",
    "CRASH_CLEAR_S",
    "MIN_SPACING_M",
    "SPAWNS_PER_STEP",
    "Geometry",
    "LaneIndex",
    "Layout",
    "NetworkScenario",
    "Route",
    "Slot",
    "boxes_overlap",
    "carriageway_length_m",
    "copy_network",
    "distance_along_m",
    "equilibrium_speed_mps",
    "highway_env_network",
    "highway_env_route",
    "is_connected",
    "replace_lane",
    "route_along",
    "route_position",
    "set_priority",
    "shortest_route",
    "too_close",
    "translated",
    "trimmed",
]
