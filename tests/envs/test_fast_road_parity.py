"""FastRoad reproduces highway-env's Road exactly.

Equality here is exact (``==`` on floats, ``is`` on vehicles), never a tolerance: FastRoad only
takes a decision from its vectorised values when it is certified against rounding, and otherwise
defers to the stock lane methods (see ``socialrow.envs.fast_road``).
"""

from __future__ import annotations

import copy
import pickle
from typing import Any

import numpy as np
import pytest
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.lane import CircularLane, SineLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, Obstacle

from socialrow.envs import fast_road
from socialrow.envs.fast_road import (
    FastHighwayEnv,
    FastRoad,
    FastRoadNetwork,
    _vecdot_exact,
    use_fast_road,
)

STEPS = 400
"""Steps of each trajectory run (10 Hz simulation and policy) [steps]."""


# ------------------------------------------------------------------------------------- helpers
def highway_config(n_vehicles: int, n_agents: int, connected: bool = False) -> dict[str, Any]:
    config: dict[str, Any] = {
        "vehicles_count": n_vehicles,
        "controlled_vehicles": n_agents,
        "simulation_frequency": 10,  # [Hz]
        "policy_frequency": 10,  # [Hz]
        "duration": 10_000,  # [s]
        "neighbour_vehicles_connected_lanes": connected,
    }
    if n_agents > 1:
        config["action"] = {
            "type": "MultiAgentAction",
            "action_config": {"type": "DiscreteMetaAction"},
        }
        config["observation"] = {
            "type": "MultiAgentObservation",
            "observation_config": {"type": "Kinematics"},
        }
    return config


def world_state(road: Road) -> list[tuple[Any, ...]]:
    """Everything that defines the traffic: position, heading, speed, lanes, crash state."""
    return [
        (
            k,
            *v.position.tolist(),
            float(v.heading),
            float(v.speed),
            v.lane_index,
            getattr(v, "target_lane_index", None),
            v.crashed,
        )
        for k, v in enumerate(road.vehicles)
    ]


def assert_same_world(stock: Road, fast: Road, step: int) -> None:
    a, b = world_state(stock), world_state(fast)
    if a != b:
        first = (
            next((x, y) for x, y in zip(a, b, strict=False) if x != y) if len(a) == len(b) else None
        )
        pytest.fail(f"step {step}: worlds differ ({len(a)} vs {len(b)} vehicles), first: {first}")


def random_actions(n_agents: int, steps: int, seed: int) -> list[int | tuple[int, ...]]:
    """A fixed random sequence of DiscreteMetaAction indices (0 … 4)."""
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, 5, size=(steps, n_agents)).tolist()
    return [row[0] if n_agents == 1 else tuple(row) for row in draws]


# -------------------------------------------------------------------------------- trajectories
@pytest.mark.parametrize(
    ("n_vehicles", "n_agents", "seed", "connected"),
    [(20, 1, 0, False), (50, 1, 1, False), (20, 4, 2, True), (50, 4, 3, False)],
)
def test_trajectories_identical(n_vehicles: int, n_agents: int, seed: int, connected: bool) -> None:
    """Every vehicle's state is bit-identical to stock highway-env's at every one of 400 steps.

    The dynamics are driven through ``env._simulate(action)``, the part of ``env.step`` that
    moves the world (the observation, reward and info only read it; see the next test).
    """
    config = highway_config(n_vehicles, n_agents, connected)
    stock, fast = HighwayEnv(config=config), FastHighwayEnv(config=config)
    stock.reset(seed=seed)
    fast.reset(seed=seed)
    assert isinstance(fast.road, FastRoad) and type(stock.road) is Road
    assert_same_world(stock.road, fast.road, 0)
    for step, action in enumerate(random_actions(n_agents, STEPS, seed), start=1):
        stock._simulate(action)
        fast._simulate(action)
        assert_same_world(stock.road, fast.road, step)
    assert any(v.crashed for v in stock.road.vehicles) or n_vehicles < 50  # collisions exercised


@pytest.mark.parametrize("batched", [True, False])
def test_scalar_and_batched_paths_identical(batched: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """The per-vehicle fallback (used where NumPy's batched ufuncs would round differently
    from its scalar calls) and the batched path both reproduce stock highway-env."""
    monkeypatch.setattr(fast_road, "_BATCHED_EXACT", batched)
    config = highway_config(40, 2, False)
    stock, fast = HighwayEnv(config=config), FastHighwayEnv(config=config)
    stock.reset(seed=11)
    fast.reset(seed=11)
    for step, action in enumerate(random_actions(2, 150, 11), start=1):
        stock._simulate(action)
        fast._simulate(action)
        assert_same_world(stock.road, fast.road, step)


@pytest.mark.parametrize("n_agents", [1, 4])
def test_env_step_identical(n_agents: int) -> None:
    """Full ``env.step``: observations, rewards and flags agree too (shorter run)."""
    config = highway_config(30, n_agents)
    stock, fast = HighwayEnv(config=config), FastHighwayEnv(config=config)
    obs_stock, _ = stock.reset(seed=7)
    obs_fast, _ = fast.reset(seed=7)
    np.testing.assert_array_equal(np.asarray(obs_stock), np.asarray(obs_fast))
    for step, action in enumerate(random_actions(n_agents, 60, 7), start=1):
        out_stock, out_fast = stock.step(action), fast.step(action)
        np.testing.assert_array_equal(np.asarray(out_stock[0]), np.asarray(out_fast[0]))
        assert out_stock[1:4] == out_fast[1:4]
        assert_same_world(stock.road, fast.road, step)


def test_use_fast_road_matches_stock() -> None:
    """``use_fast_road`` on a stock env: FastRoad from the next reset on, same trajectories."""
    config = highway_config(30, 1)
    stock, converted = HighwayEnv(config=config), HighwayEnv(config=config)
    stock.reset(seed=11)
    converted.reset(seed=0)
    base = use_fast_road(converted)
    assert base is converted and isinstance(converted.road, FastRoad)
    assert all(v.road is converted.road for v in converted.road.vehicles)
    converted.reset(seed=11)
    assert isinstance(converted.road, FastRoad)
    for step, action in enumerate(random_actions(1, 100, 11), start=1):
        stock._simulate(action)
        converted._simulate(action)
        assert_same_world(stock.road, converted.road, step)


# ------------------------------------------------------------------------ neighbour search
def rotated_network(angle: float) -> RoadNetwork:
    """Segments a→b (3 lanes), b→c (2), c→d (2 sine lanes), b→e (3, a branch), a circular
    lane e→f, all rotated by ``angle`` so that lane directions are not axis-aligned."""
    net = RoadNetwork()
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])

    def straight(start: tuple[float, float], end: tuple[float, float]) -> StraightLane:
        return StraightLane(rot @ np.array(start), rot @ np.array(end))

    for k in range(3):
        net.add_lane("a", "b", straight((0.0, 4.0 * k), (120.0, 4.0 * k)))
        net.add_lane("b", "e", straight((120.0, 4.0 * k), (200.0, 30.0 + 4.0 * k)))
    for k in range(2):
        net.add_lane("b", "c", straight((120.0, 4.0 * k), (230.0, 4.0 * k)))
        start, end = rot @ np.array([230.0, 4.0 * k]), rot @ np.array([330.0, 4.0 * k])
        net.add_lane("c", "d", SineLane(start, end, amplitude=2.0, pulsation=0.05, phase=0.0))
    centre = rot @ np.array([200.0, 80.0])
    net.add_lane("e", "f", CircularLane(centre, 50.0, -np.pi / 2, 0.0))
    return net


def random_world(road_cls: type[Road], seed: int, connected: bool) -> Road:
    """Vehicles and objects at random on :func:`rotated_network`, with exact ties."""
    rng = np.random.default_rng(seed)
    road = road_cls(
        network=rotated_network(float(rng.uniform(-0.6, 0.6))),
        np_random=np.random.RandomState(seed),
        neighbour_vehicles_connected_lanes=connected,
    )
    lanes = list(road.network.lanes_dict().values())
    for _ in range(40):
        lane = lanes[rng.integers(len(lanes))]
        s = float(rng.uniform(-8.0, lane.length + 8.0))
        position = lane.position(s, float(rng.normal(0.0, 1.8)))
        road.vehicles.append(Vehicle(road, position, lane.heading_at(s), float(rng.uniform(0, 30))))
    for _ in range(8):  # on the edges of on_lane(margin=1): |lateral| = w/2 + 1, s = -5 or L + 5
        lane = lanes[rng.integers(len(lanes))]
        s = float(rng.choice([-lane.VEHICLE_LENGTH, lane.length + lane.VEHICLE_LENGTH, 50.0]))
        lateral = float(rng.choice([-1.0, 1.0])) * (lane.width_at(s) / 2 + 1)
        road.vehicles.append(Vehicle(road, lane.position(s, lateral), lane.heading_at(s), 20.0))
    for _ in range(6):  # exact duplicates: equal s on every lane
        twin = road.vehicles[rng.integers(len(road.vehicles))]
        road.vehicles.append(Vehicle(road, twin.position.copy(), twin.heading, twin.speed))
    for cls in (Obstacle, Obstacle, Landmark):
        lane = lanes[rng.integers(len(lanes))]
        s = float(rng.uniform(0.0, lane.length))
        road.objects.append(cls(road, lane.position(s, 0.0), lane.heading_at(s)))
    road.objects.append(Obstacle(road, road.vehicles[0].position.copy()))  # tie with a vehicle
    return road


def assert_neighbours_match(road: Road) -> None:
    """For every vehicle/object and every lane (and the default lane) answers equal stock's."""
    lane_indexes = [None, *road.network.lanes_dict().keys()]
    outsider = Vehicle(road, road.vehicles[3].position + 0.25, 0.0, 10.0)  # not on the road
    for vehicle in [*road.vehicles, *road.objects, outsider]:
        for lane_index in lane_indexes:
            fast = road.neighbour_vehicles(vehicle, lane_index)
            stock = Road.neighbour_vehicles(road, vehicle, lane_index)
            assert fast[0] is stock[0] and fast[1] is stock[1], (vehicle, lane_index)


@pytest.mark.parametrize("connected", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_neighbours_match_stock(seed: int, connected: bool) -> None:
    road = random_world(FastRoad, seed, connected)
    assert_neighbours_match(road)


def test_neighbours_highway_states() -> None:
    """Every vehicle and lane along a stock highway run (connected-lanes option on)."""
    env = FastHighwayEnv(config=highway_config(50, 4, connected=True))
    env.reset(seed=5)
    for action in random_actions(4, 30, 5):
        env._simulate(action)
        assert_neighbours_match(env.road)


def test_invalidate_after_teleport() -> None:
    road = random_world(FastRoad, 9, connected=True)
    assert_neighbours_match(road)  # caches built
    rng = np.random.default_rng(9)
    for vehicle in road.vehicles[:10]:  # teleport in place and by reassignment
        vehicle.position += rng.normal(0.0, 20.0, 2)
    road.vehicles[11].position = road.vehicles[12].position.copy()
    road.invalidate()
    assert_neighbours_match(road)
    # list mutations are noticed without invalidate()
    road.vehicles.append(Vehicle(road, road.vehicles[20].position.copy(), 0.0, 5.0))
    assert_neighbours_match(road)
    road.vehicles.pop(0)
    assert_neighbours_match(road)
    # a querying vehicle that moved since the snapshot forces a rebuild
    mover = road.vehicles[5]
    mover.position[:] = road.vehicles[6].position
    assert road.neighbour_vehicles(mover) == Road.neighbour_vehicles(road, mover)


# ------------------------------------------------------------------------------ collisions
class CountingVehicle(Vehicle):
    """Overrides ``handle_collisions``: FastRoad must then call it for every pair."""

    def handle_collisions(self, other: Any, dt: float = 0) -> None:
        self.calls = getattr(self, "calls", 0) + 1
        super().handle_collisions(other, dt)


def crowded_world(road_cls: type[Road], seed: int, count: int = 60) -> Road:
    """Vehicles packed on a rotated 3-lane road: overlaps, near misses, any heading."""
    rng = np.random.default_rng(seed)
    net = RoadNetwork.straight_road_network(3, length=200.0, angle=float(rng.uniform(-1, 1)))
    road = road_cls(network=net, np_random=np.random.RandomState(seed))
    lanes = net.lanes_list()
    for k in range(count):
        lane = lanes[rng.integers(len(lanes))]
        s = float(rng.uniform(0.0, 2.0 * count))
        cls = CountingVehicle if k % 15 == 0 else Vehicle
        vehicle = cls(
            road,
            lane.position(s, float(rng.normal(0.0, 1.0))),
            lane.heading_at(s) + float(rng.normal(0.0, 0.3)),
            float(rng.uniform(-5.0, 35.0)),
        )
        vehicle.action = {"steering": float(rng.normal(0, 0.1)), "acceleration": 0.0}
        road.vehicles.append(vehicle)
    for cls in (Obstacle, Landmark):
        road.objects.append(cls(road, lanes[1].position(60.0, 0.0), lanes[1].heading_at(60.0)))
    return road


@pytest.mark.parametrize("count", [60, 20])  # the array path and the small-road path
@pytest.mark.parametrize("seed", range(5))
def test_collisions_match_stock(seed: int, count: int) -> None:
    stock, fast = crowded_world(Road, seed, count), crowded_world(FastRoad, seed, count)
    for step in range(10):
        stock.step(0.1)
        fast.step(0.1)
        assert_same_world(stock, fast, step)
        for a, b in zip(stock.vehicles + stock.objects, fast.vehicles + fast.objects, strict=True):
            assert (a.crashed, a.hit, getattr(a, "calls", 0)) == (
                b.crashed,
                b.hit,
                getattr(b, "calls", 0),
            )
            impact_a, impact_b = a.impact, b.impact
            assert (impact_a is None) == (impact_b is None)
            if impact_a is not None:
                np.testing.assert_array_equal(impact_a, impact_b)
    assert any(v.crashed for v in fast.vehicles)


# ------------------------------------------------------------------------------ closest lane
@pytest.mark.parametrize("angle", [0.0, 0.37, -1.2])
def test_closest_lane_matches_stock(angle: float) -> None:
    stock = RoadNetwork.straight_road_network(4, angle=angle)
    fast = FastRoadNetwork.wrap(stock)
    assert fast.graph is stock.graph
    rng = np.random.default_rng(abs(int(angle * 100)))
    lane = stock.get_lane(("0", "1", 0))
    points = [
        lane.position(float(s), float(r)) for s, r in rng.uniform((-50, -4), (10050, 16), (400, 2))
    ]
    # midway between lanes: exact or near ties, decided by rounding in the stock code
    points += [
        lane.position(float(s), 2.0 + 4.0 * k) for k in range(3) for s in rng.uniform(0, 1e4, 300)
    ]
    for point in points:
        for heading in (None, float(rng.normal(angle, 0.5)), angle):
            assert fast.get_closest_lane_index(point, heading) == stock.get_closest_lane_index(
                point, heading
            )


def test_vecdot_matches_dot() -> None:
    """The exact-coordinate path is enabled on this install (else FastRoad is merely slower)."""
    assert _vecdot_exact()


def test_fast_road_pickles_and_copies() -> None:
    """Deep copies and pickles carry the road on, and the copies keep stepping alike."""
    env = FastHighwayEnv(config=highway_config(20, 1))
    env.reset(seed=3)
    env._simulate(1)  # snapshot and caches populated
    clones = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    for _ in range(5):
        for e in [env, *clones]:
            e._simulate(1)
    for clone in clones:
        assert isinstance(clone.road, FastRoad)
        assert all(v.road is clone.road for v in clone.road.vehicles)
        assert_same_world(env.road, clone.road, 6)
