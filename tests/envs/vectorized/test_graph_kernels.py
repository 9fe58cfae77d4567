"""The graph kernels against highway-env's own vehicles on every scenario's road network.

Each case puts random vehicles on the real network (a real highway-env road: the scenario's
``RegulatedRoad``, the highway's ``Road``): highway-env ``IDMVehicle``s (random target speeds,
IDM exponents, routes, some in a lane change) and socialrow ``AgentVehicle``s, clustered on a
few lanes and their connected lanes, on and off the centre lines, some exactly on top of
another (ties of the neighbour search), near lane ends (``follow_road``), with absent slots
mixed in. The same world as arrays must give highway-env's neighbours (with and without
``neighbour_vehicles_connected_lanes``), IDM accelerations, MOBIL verdicts, the lane-change
policy (abort rule, timer, MOBIL over side lanes), steering (agents' heading offsets too), the
target lane and route after ``follow_road`` and ``IDMVehicle.act``'s commands — to 1e-9,
codes exactly (neighbours: except a decision within rounding, see :func:`rounding_tie`). Two
tests show that the comparisons can fail (a search without the connected lanes, a circular
lane's radius off by 1 cm).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
import pytest
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import SCENARIOS, get_scenario
from socialrow.envs.scenarios import highway as highway_scenario
from socialrow.envs.scenarios.network import highway_env_route
from socialrow.envs.vectorized import graph_kernels as gk
from socialrow.envs.vectorized import lanes as la
from socialrow.envs.vectorized.lanes import CIRCULAR, RADIUS, LaneArrays
from socialrow.envs.vehicles import AgentVehicle

TOL = 1e-9
SEEDS = range(3)
"""Worlds per scenario (36 live vehicles each: ≥ 25 states per scenario and test)."""
CASES = [(name, seed) for name in SCENARIOS for seed in SEEDS]


@functools.cache
def network_of(name: str) -> RoadNetwork:
    if name == "highway":
        return highway_scenario.make_network(EnvConfig())
    return get_scenario(name).network


@functools.cache
def arrays_of(name: str) -> LaneArrays:
    return LaneArrays.from_network(network_of(name))


@functools.cache
def routes_of(name: str) -> tuple[tuple[tuple[str, str, int | None], ...], ...]:
    """highway-env ``vehicle.route``s of the scenario (``None`` ids where socialrow puts them)."""
    if name == "highway":
        return tuple(((("0", "1", lane),)) for lane in range(4))
    network = network_of(name)
    routes = get_scenario(name).routes
    return tuple(tuple(highway_env_route(network, route)) for route in routes)


@dataclass
class World:
    """A highway-env road and the same vehicles as slot arrays (absent slots: ``None``)."""

    name: str
    road: Road
    arrays: LaneArrays
    vehicles: list[Vehicle | None]
    x: np.ndarray = field(init=False)
    y: np.ndarray = field(init=False)
    heading: np.ndarray = field(init=False)
    speed: np.ndarray = field(init=False)
    target_speed: np.ndarray = field(init=False)
    lane: np.ndarray = field(init=False)
    target_lane: np.ndarray = field(init=False)
    delta: np.ndarray = field(init=False)
    alive: np.ndarray = field(init=False)
    route_lane_id: np.ndarray = field(init=False)
    timer: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.refresh()

    def refresh(self) -> None:
        """Read the vehicles' state into the arrays (absent slots keep a live one's position)."""
        live = [v for v in self.vehicles if v is not None]
        rows = []
        for k, v in enumerate(self.vehicles):
            ghost = live[k % len(live)]  # an absent slot sits where a live vehicle is
            u = v if v is not None else ghost
            assert isinstance(u, ControlledVehicle)
            route = getattr(u, "route", None)
            rows.append(
                (
                    *u.position,
                    u.heading,
                    u.speed,
                    u.target_speed,
                    self.arrays.index_of[u.lane_index],
                    self.arrays.index_of[tuple(u.target_lane_index)],
                    getattr(u, "DELTA", IDMVehicle.DELTA),
                    v is not None,
                    route[0][2] if route and route[0][2] is not None else -1,
                    getattr(u, "timer", 0.0),
                )
            )
        columns = list(zip(*rows, strict=True))
        self.x, self.y, self.heading, self.speed, self.target_speed = (
            np.array(c, np.float64) for c in columns[:5]
        )
        self.lane, self.target_lane = (np.array(c, np.int64) for c in columns[5:7])
        self.delta = np.array(columns[7], np.float64)
        self.alive = np.array(columns[8], np.bool_)
        self.route_lane_id = np.array(columns[9], np.int64)
        self.timer = np.array(columns[10], np.float64)

    def slot(self, v: Vehicle | None) -> int:
        if v is None:
            return -1
        return next(k for k, u in enumerate(self.vehicles) if u is v)

    @property
    def state(self) -> tuple[np.ndarray, ...]:
        """``x, y, heading, speed, target_speed, lane`` for the IDM kernels."""
        return self.x, self.y, self.heading, self.speed, self.target_speed, self.lane


def random_world(
    name: str, seed: int, n: int = 36, absent: int = 4, connected: bool = False
) -> World:
    rng = np.random.default_rng(seed)
    network, arrays = network_of(name), arrays_of(name)
    if name == "highway":
        road = Road(network=network, np_random=np.random.RandomState(seed))
    else:
        road = get_scenario(name).make_road(EnvConfig(), np.random.RandomState(seed))
    assert road.neighbour_vehicles_connected_lanes is False  # what socialrow's roads use
    road.neighbour_vehicles_connected_lanes = connected
    lanes = network.lanes_list()
    # a few lanes and the lanes connected to them: vehicles meet across lane boundaries
    pool = set(rng.choice(len(lanes), size=min(5, len(lanes)), replace=False).tolist())
    for c in list(pool):
        pool.update(int(j) for j in arrays.connected_lanes[c] if j >= 0)
        pool.update(int(j) for j in arrays.side_lanes[c] if j >= 0)
    pool_codes = sorted(pool)
    routes = routes_of(name)
    vehicles: list[Vehicle | None] = []
    for _ in range(n):
        code = int(rng.choice(pool_codes))
        lane = lanes[code]
        length = float(lane.length)
        if rng.uniform() < 0.25:  # near the end: follow_road switches lanes
            s = length - rng.uniform(0.0, 5.0)
        else:
            s = rng.uniform(-4.0, length + 4.0)
        r = rng.normal(0.0, 1.0)
        position = lane.position(s, r)
        live = [v for v in vehicles if v is not None]
        if live and rng.uniform() < 0.1:  # exactly on top of another vehicle: a tie
            position = live[int(rng.integers(len(live)))].position.copy()
        heading = float(lane.heading_at(s) + rng.normal(0.0, 0.15))
        speed = float(rng.choice([rng.uniform(0.0, 1.5), rng.uniform(2.0, 22.0)]))
        if rng.uniform() < 0.15:
            v: ControlledVehicle = AgentVehicle(road, position, heading, speed)
            v.target_speed = float(rng.uniform(0.0, 25.0))
        else:
            v = IDMVehicle(road, position, heading, speed, target_speed=rng.uniform(3.0, 30.0))
            v.DELTA = float(rng.uniform(*IDMVehicle.DELTA_RANGE))
            v.timer = float(rng.uniform(0.0, 1.5))
        sides = network.side_lanes(v.lane_index)
        if sides and rng.uniform() < 0.3:  # a lane change in progress
            v.target_lane_index = sides[int(rng.integers(len(sides)))]
        # a route through the vehicle's road: from its road (head popped by follow_road), from
        # the next road, one ending there, or none
        through = [rt for rt in routes if any(e[:2] == v.lane_index[:2] for e in rt)]
        if through and rng.uniform() < 0.8:
            route = list(through[int(rng.integers(len(through)))])
            k = next(i for i, e in enumerate(route) if e[:2] == v.lane_index[:2])
            v.route = [route[k:], route[k + 1 :], route[: k + 1]][int(rng.integers(3))]
        road.vehicles.append(v)
        vehicles.append(v)
    for _ in range(absent):
        vehicles.insert(int(rng.integers(len(vehicles) + 1)), None)
    return World(name, road, arrays, vehicles)


def ids(world: World, found: tuple[Vehicle | None, Vehicle | None]) -> tuple[int, int]:
    return world.slot(found[0]), world.slot(found[1])


@pytest.mark.parametrize("connected", [False, True], ids=["own-lane", "connected-lanes"])
@pytest.mark.parametrize(("name", "seed"), CASES)
def test_neighbours_match_road_neighbour_vehicles(name: str, seed: int, connected: bool) -> None:
    world = random_world(name, seed, connected=connected)
    arrays = world.arrays
    rng = np.random.default_rng(100 + seed)
    queries: list[tuple[int, int]] = []
    for k, v in enumerate(world.vehicles):
        if v is None:
            continue
        lanes = {world.lane[k], world.target_lane[k], *rng.integers(arrays.count, size=2)}
        lanes.update(int(j) for j in arrays.side_lanes[world.lane[k]] if j >= 0)
        queries.extend((k, int(c)) for c in sorted(lanes))
    vehicle = np.array([q[0] for q in queries])
    lane = np.array([q[1] for q in queries])
    front, rear = gk.neighbour_vehicles_many(
        arrays.tables, world.x, world.y, world.alive, vehicle, lane, connected
    )
    found = ties = 0
    for q, (k, c) in enumerate(queries):
        v = world.vehicles[k]
        assert v is not None
        expected = ids(world, world.road.neighbour_vehicles(v, arrays.lane_index[c]))
        if (front[q], rear[q]) != expected:
            assert rounding_tie(world, k, c, connected), (k, arrays.lane_index[c], expected)
            ties += 1
        found += (front[q] >= 0) + (rear[q] >= 0)
    assert found > len(queries) // 2  # the worlds are dense enough to have neighbours
    assert ties <= 2


def rounding_tie(world: World, k: int, lane: int, connected: bool) -> bool:
    """Whether the query ``(k, lane)`` holds a decision within rounding: a vehicle found on a
    connected lane at ``s_v`` within TOL of the querying vehicle's ``s`` (the two coordinates
    come from different lanes' formulas, so an ulp of ``np.arctan2``/``np.dot`` decides
    front or rear), or one within TOL of an ``on_lane`` edge. Exact duplicates on one lane
    are no such tie: both sides compute the same bits and apply the same tie rule."""
    t = world.arrays.tables
    s, _ = la.local_coordinates(t, lane, world.x[k], world.y[k])
    search = [(lane, 0.0)]
    if connected:
        pairs = zip(t.connected_lanes[lane], t.connected_offset[lane], strict=True)
        search += [(int(c), float(o)) for c, o in pairs if c >= 0]
    for j in np.flatnonzero(world.alive):
        if j == k:
            continue
        for m, (c, offset) in enumerate(search):
            s_v, r_v = la.local_coordinates(t, c, world.x[j], world.y[j])
            width, length = t.geometry[c, la.WIDTH], t.geometry[c, la.LENGTH]
            edges = (abs(r_v) - width / 2 - 1, s_v + 5, s_v - length - 5)
            if min(abs(e) for e in edges) <= TOL:
                return True
            if la.on_lane_at(t, c, s_v, r_v, 1.0):
                if m > 0 and abs(s_v + offset - s) <= TOL:
                    return True
                break
    return False


def test_connected_lanes_change_the_neighbours() -> None:
    """The connected-lanes cases can fail: a search of the queried lane only, on roads that
    search connected lanes, misses neighbours across lane boundaries."""
    differs = 0
    for name, seed in CASES:
        world = random_world(name, seed, connected=True)
        slots = np.flatnonzero(world.alive)
        mine = gk.neighbour_vehicles_many(
            world.arrays.tables, world.x, world.y, world.alive, slots, world.lane[slots], False
        )
        for q, k in enumerate(slots):
            v = world.vehicles[k]
            expected = ids(world, world.road.neighbour_vehicles(v, v.lane_index))  # type: ignore[union-attr]
            differs += (mine[0][q], mine[1][q]) != expected
    assert differs > 0


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_idm_acceleration_matches_idm_vehicle(name: str, seed: int) -> None:
    world = random_world(name, seed)
    rng = np.random.default_rng(200 + seed)
    t = world.arrays.tables
    live = np.flatnonzero(world.alive)
    deciders = [k for k in live if isinstance(world.vehicles[k], IDMVehicle)]
    # each IDM vehicle behind its own front vehicle, and random (decider, ego, front) triples
    # (egos that are agents, fronts anywhere, no ego, no front)
    triples = []
    for k in deciders:
        v = world.vehicles[k]
        front, _ = world.road.neighbour_vehicles(v, v.lane_index)  # type: ignore[union-attr]
        triples.append((k, k, world.slot(front)))
    for _ in range(40):
        d = int(rng.choice(deciders))
        ego = int(rng.choice(live)) if rng.uniform() < 0.9 else -1
        front = int(rng.choice(live)) if rng.uniform() < 0.8 else -1
        triples.append((d, ego, front if front != ego else -1))
    decider = np.array([tr[0] for tr in triples])
    ego = np.array([tr[1] for tr in triples])
    front = np.array([tr[2] for tr in triples])
    got = gk.idm_accelerations(t, *world.state, ego, front, world.delta[decider])
    for q, (d, e, f) in enumerate(triples):
        v = world.vehicles[d]
        assert isinstance(v, IDMVehicle)
        other = world.vehicles[e] if e >= 0 else None
        expected = v.acceleration(
            ego_vehicle=other, front_vehicle=world.vehicles[f] if f >= 0 else None
        )
        assert abs(got[q] - expected) <= TOL * max(1.0, abs(expected)), (d, e, f)


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_mobil_matches_idm_vehicle(name: str, seed: int) -> None:
    world = random_world(name, seed)
    arrays = world.arrays
    pairs = []
    for k, v in enumerate(world.vehicles):
        if not isinstance(v, IDMVehicle):
            continue
        pairs.extend((k, arrays.index_of[c]) for c in world.road.network.side_lanes(v.lane_index))
        pairs.append((k, int(world.target_lane[k])))
    vehicle = np.array([p[0] for p in pairs], np.int64)
    candidate = np.array([p[1] for p in pairs], np.int64)
    got = gk.mobil_many(
        arrays.tables, *world.state, world.target_lane, world.route_lane_id, world.delta,
        world.alive, vehicle, candidate, False,
    )  # fmt: skip
    for q, (k, c) in enumerate(pairs):
        v = world.vehicles[k]
        assert isinstance(v, IDMVehicle)
        assert bool(got[q]) == v.mobil(arrays.lane_index[c]), (k, arrays.lane_index[c])


def test_mobil_cases_take_every_branch() -> None:
    """Accepted and refused verdicts, on the incentive and the route branch."""
    seen = set()
    for name, seed in CASES:
        world = random_world(name, seed)
        for k, v in enumerate(world.vehicles):
            if not isinstance(v, IDMVehicle):
                continue
            for c in world.road.network.side_lanes(v.lane_index):
                seen.add((bool(v.mobil(c)), bool(world.route_lane_id[k] >= 0)))
    assert seen == {(True, True), (True, False), (False, True), (False, False)}


def change_lane_policy_reference(world: World) -> dict[int, tuple[int, float]]:
    """``IDMVehicle.change_lane_policy()`` of every IDM vehicle on the unchanged road:
    ``slot → (target lane code, timer)`` (each vehicle's target and timer restored after)."""
    out = {}
    for k, v in enumerate(world.vehicles):
        if not isinstance(v, IDMVehicle):
            continue
        before = (v.target_lane_index, v.timer)
        v.change_lane_policy()
        out[k] = (world.arrays.index_of[tuple(v.target_lane_index)], v.timer)
        v.target_lane_index, v.timer = before
    return out


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_change_lane_policy_matches_idm_vehicle(name: str, seed: int) -> None:
    world = random_world(name, seed)
    expected = change_lane_policy_reference(world)
    slots = np.array(sorted(expected))
    target, timer = gk.change_lane_policies(
        world.arrays.tables, *world.state, world.target_lane, world.route_lane_id, world.delta,
        world.timer, world.alive, slots, False,
    )  # fmt: skip
    for q, k in enumerate(slots):
        assert (target[q], timer[q]) == expected[k], k


def test_change_lane_policy_cases_take_every_branch() -> None:
    """Aborted lane changes, kept ones, new lane changes, and decisions not yet due."""
    aborted = kept = changed = waiting = 0
    for name, seed in CASES:
        world = random_world(name, seed)
        for k, (target, timer) in change_lane_policy_reference(world).items():
            if world.lane[k] != world.target_lane[k]:
                aborted += target == world.lane[k]
                kept += target == world.target_lane[k]
            elif timer == world.timer[k]:
                waiting += 1
            else:
                changed += target != world.lane[k]
    assert min(aborted, kept, changed, waiting) > 0, (aborted, kept, changed, waiting)


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_steering_matches_controlled_vehicle(name: str, seed: int) -> None:
    world = random_world(name, seed)
    arrays = world.arrays
    rng = np.random.default_rng(300 + seed)
    slots, targets, offsets = [], [], []
    for k, v in enumerate(world.vehicles):
        if v is None:
            continue
        # the target lane, the own lane, a successor of it and a random lane
        options = [world.target_lane[k], world.lane[k], int(rng.integers(arrays.count))]
        following = [int(r) for r in arrays.successor_roads[world.lane[k]] if r >= 0]
        if following:
            options.append(int(arrays.road_first_lane[following[0]]))
        for c in options:
            slots.append(k)
            targets.append(int(c))
            offsets.append(rng.uniform(-0.5, 0.5) if isinstance(v, AgentVehicle) else 0.0)
    slot = np.array(slots)
    got = gk.steering_control_many(
        arrays.tables, world.x[slot], world.y[slot], world.heading[slot], world.speed[slot],
        np.array(targets), np.array(offsets),
    )  # fmt: skip
    curved = 0
    for q, (k, c, offset) in enumerate(zip(slots, targets, offsets, strict=True)):
        v = world.vehicles[k]
        index = arrays.lane_index[c]
        if isinstance(v, AgentVehicle):
            expected = v.offset_steering_control(index, offset)
        else:
            assert isinstance(v, ControlledVehicle)
            expected = v.steering_control(index)
        assert abs(got[q] - expected) <= TOL, (k, index)
        curved += arrays.kind[c] != 0
    assert curved > 0 or name in ("highway", "merge")


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_follow_road_and_act_match_idm_vehicle(name: str, seed: int) -> None:
    """``follow_road`` (target lane and route), then ``IDMVehicle.act``'s steering and
    acceleration (lane changes off: ``act`` = follow_road + steering + IDM)."""
    world = random_world(name, seed)
    arrays = world.arrays
    size = max(len(route) for route in routes_of(name)) + 1
    encoded = [
        arrays.encode_route(getattr(v, "route", None) if v is not None else None, size)
        for v in world.vehicles
    ]
    roads = np.stack([e[0] for e in encoded])
    route_ids = np.stack([e[1] for e in encoded])
    lengths = np.array([e[2] for e in encoded])
    heads = np.zeros(len(world.vehicles), np.int64)
    target, new_heads = gk.follow_road_many(
        arrays.tables, world.x, world.y, world.target_lane, roads, route_ids, lengths, heads
    )
    switched = 0
    for k, v in enumerate(world.vehicles):
        if not isinstance(v, IDMVehicle):
            continue
        before = world.target_lane[k]
        v.enable_lane_change = False
        v.act()  # follow_road, steering_control, IDM: highway-env's vehicle.action
        assert arrays.index_of[tuple(v.target_lane_index)] == target[k]
        assert len(v.route or []) == lengths[k] - new_heads[k]
        switched += target[k] != before
    idm_slots = np.array([k for k, v in enumerate(world.vehicles) if isinstance(v, IDMVehicle)])
    accel = gk.idm_commands(
        arrays.tables, *world.state, target, world.delta, world.alive, idm_slots, False
    )
    steering = gk.steering_control_many(
        arrays.tables, world.x[idm_slots], world.y[idm_slots], world.heading[idm_slots],
        world.speed[idm_slots], target[idm_slots], np.zeros(idm_slots.size),
    )  # fmt: skip
    for q, k in enumerate(idm_slots):
        action = world.vehicles[k].action  # type: ignore[union-attr]
        assert abs(accel[q] - action["acceleration"]) <= TOL
        assert abs(steering[q] - action["steering"]) <= TOL
    assert switched > 0 or name == "highway"  # the highway's lanes end at no junction


def test_a_wrong_lane_formula_fails_the_steering_comparison() -> None:
    """The steering cases can fail: circular lanes with a radius off by 1 cm (the lateral
    offset, hence the steering, off) disagree with highway-env. (A shifted start phase would
    not: it reparametrises the same circle, and the steering is the same.)"""
    world = random_world("roundabout", 0)
    arrays = world.arrays
    geometry = arrays.tables.geometry.copy()
    geometry[:, RADIUS] += 1e-2
    geometry.setflags(write=False)
    wrong = arrays.tables._replace(geometry=geometry)
    curved = np.flatnonzero(world.alive & (arrays.kind[world.target_lane] == CIRCULAR))
    assert curved.size > 0
    args = (world.x[curved], world.y[curved], world.heading[curved], world.speed[curved])
    targets, zeros = world.target_lane[curved], np.zeros(curved.size)
    good = gk.steering_control_many(arrays.tables, *args, targets, zeros)
    bad = gk.steering_control_many(wrong, *args, targets, zeros)
    expected = []
    for k in curved:
        v = world.vehicles[k]
        assert isinstance(v, ControlledVehicle)
        expected.append(v.steering_control(v.target_lane_index))
    np.testing.assert_allclose(good, expected, rtol=0, atol=TOL)
    assert (np.abs(bad - np.array(expected)) > 100 * TOL).any()
