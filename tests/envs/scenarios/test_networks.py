"""The network scenarios (``merge``, ``intersection``, ``roundabout``, ``town``): geometry,
priorities, placement, traffic upkeep, progress and arrival, and the faster road's parity with
highway-env's."""

from __future__ import annotations

import itertools
import math
import pickle

import numpy as np
import pytest
from highway_env import utils
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.scenarios.network import (
    CHORD_TOLERANCE_M,
    CRASH_CLEAR_S,
    HIDDEN_SPAWN_M,
    MIN_SPACING_M,
    SPAWNS_PER_STEP,
    NetworkScenario,
    boxes_overlap,
)
from socialrow.envs.vehicles import AgentVehicle

NETWORKS = ("merge", "intersection", "roundabout", "town")

# Entry and exit lanes listed by hand from highway-env's node names.
ENTRIES = {
    "intersection": {(f"o{i}", f"ir{i}", 0) for i in range(4)},
    "roundabout": {(f"{a}er", f"{a}es", 0) for a in "senw"},
    "merge": {("a", "b", 0), ("a", "b", 1), ("j", "k", 0)},
    "town": {
        ("R:ser", "R:ses", 0),
        ("R:ner", "R:nes", 0),
        ("R:wer", "R:wes", 0),
        ("I:o0", "I:ir0", 0),
        ("I:o2", "I:ir2", 0),
        ("I:o3", "I:ir3", 0),
        ("M:j", "M:k", 0),
    },
}
EXITS = {
    "intersection": {(f"il{i}", f"x{i}", 0) for i in range(4)},
    "roundabout": {(f"{a}xs", f"{a}xr", 0) for a in "senw"},
    "merge": {("c", "d", 0), ("c", "d", 1)},
    "town": {
        ("R:sxs", "R:sxr", 0),
        ("R:nxs", "R:nxr", 0),
        ("R:wxs", "R:wxr", 0),
        ("I:il0", "I:x0", 0),
        ("I:il2", "I:x2", 0),
        ("M:c", "M:d", 0),
        ("M:c", "M:d", 1),
    },
}
RING_M = 2 * math.pi * 20.0  # roundabout-v0's inner ring lane
# Road lengths by hand: intersection 4 arms × 60 m; roundabout ring + 4 straight arms × 30 m;
# merge motorway 80 + 80 + 60 m and ramp 30 + 80 m; town: intersection 4 × 40 m, roundabout
# ring + 4 × 20 m, merge with a 40 m motorway end.
ROAD_LENGTH_M = {
    "intersection": 240.0,
    "roundabout": RING_M + 120.0,
    "merge": 330.0,
    "town": 160.0 + RING_M + 80.0 + 310.0,
}


def _scenario(name: str) -> NetworkScenario:
    scenario = get_scenario(name)
    assert isinstance(scenario, NetworkScenario)
    return scenario


def _scene(name: str, density: object, n_agents: int, seed: int = 0):
    config = EnvConfig.build(scenario=name, density=density, n_agents=n_agents)
    scenario = _scenario(name)
    road = scenario.make_road(config, np.random.RandomState(seed))
    rng = np.random.default_rng(seed)
    agents, npcs = scenario.populate(road, config, rng, config.total_vehicles)
    return config, scenario, road, rng, agents, npcs


def _drive_agents(road: Road, agents: list[AgentVehicle]) -> None:
    """A crude driver: accelerate to 8 m/s, brake when the vehicle ahead is near."""
    for agent in agents:
        front, _ = road.neighbour_vehicles(agent)
        gap = agent.lane_distance_to(front) if front is not None else float("inf")
        accel = -4.0 if gap < 12.0 else (1.5 if agent.speed < 8.0 else 0.0)
        agent.command(1, 0.0, accel)


def _assert_apart(vehicles: list) -> None:
    """No two vehicles overlap; two on one lane are at least the minimum spacing apart."""
    for i, a in enumerate(vehicles):
        for b in vehicles[i + 1 :]:
            hit, _, _ = utils.are_polygons_intersecting(
                a.polygon(), b.polygon(), np.zeros(2), np.zeros(2)
            )
            assert not hit, (a.lane_index, a.position, b.lane_index, b.position)
            if a.lane_index == b.lane_index:
                gap = np.linalg.norm(a.position - b.position)
                assert gap >= MIN_SPACING_M - CHORD_TOLERANCE_M


@pytest.mark.parametrize("name", NETWORKS)
def test_road_length_and_vehicle_counts_are_the_hand_computed_ones(name: str) -> None:
    length = ROAD_LENGTH_M[name]
    for density, veh_km in (("low", 60), ("medium", 100), ("high", 150)):
        config = EnvConfig.build(scenario=name, density=density)
        assert config.road_length_m == pytest.approx(length)
        assert config.total_vehicles == round(veh_km * length / 1000)
        assert config.total_vehicles <= _scenario(name).capacity(config)


@pytest.mark.parametrize("name", NETWORKS)
def test_too_dense_is_refused_naming_the_density(name: str) -> None:
    with pytest.raises(ValueError, match="density 300 veh/km"):
        EnvConfig.build(scenario=name, density=300)


@pytest.mark.parametrize("name", NETWORKS)
def test_routes_are_connected_from_an_entry_to_an_exit(name: str) -> None:
    scenario = _scenario(name)
    routes = scenario.routes
    assert {r[0] for r in routes} == ENTRIES[name]
    assert {r[-1] for r in routes} == EXITS[name]
    for route in routes:
        assert all(a[1] == b[0] for a, b in itertools.pairwise(route)), route
        for index in route:
            scenario.network.get_lane(index)  # every lane exists
    assert len(set(routes)) == len(routes)


def test_route_sets_are_every_turn() -> None:
    intersection = _scenario("intersection").routes
    pairs = {(r[0][0], r[-1][1]) for r in intersection}
    assert pairs == {(f"o{i}", f"x{j}") for i in range(4) for j in range(4) if i != j}
    assert all(len(r) == 3 for r in intersection)  # approach, turn, exit
    roundabout = _scenario("roundabout").routes
    pairs = {(r[0][0][0], r[-1][1][0]) for r in roundabout}
    assert pairs == {(a, b) for a in "senw" for b in "senw" if a != b}
    merge = _scenario("merge").routes
    assert merge == (
        (("a", "b", 0), ("b", "c", 0), ("c", "d", 0)),
        (("a", "b", 1), ("b", "c", 1), ("c", "d", 1)),
        (("j", "k", 0), ("k", "b", 0), ("b", "c", 2), ("c", "d", 1)),
    )
    town = _scenario("town").routes
    starts = {r[0] for r in town}
    assert starts == ENTRIES["town"]
    # the parts are chained: some routes go through all three
    assert any({i[0][:2] for i in r} >= {"R:", "I:", "M:"} for r in town)


def test_trimmed_arms_keep_highway_envs_junction_geometry() -> None:
    network = _scenario("intersection").network
    west_in = network.get_lane(("o1", "ir1", 0))  # intersection-v0: (-111, 2) → (-11, 2)
    assert np.allclose(west_in.start, [-71.0, 2.0]) and np.allclose(west_in.end, [-11.0, 2.0])
    east_out = network.get_lane(("il3", "x3", 0))
    assert np.allclose(east_out.start, [11.0, 2.0]) and np.allclose(east_out.end, [71.0, 2.0])
    assert network.get_lane(("ir1", "il3", 0)).length == pytest.approx(22.0)
    merge = _scenario("merge").network
    assert np.allclose(merge.get_lane(("a", "b", 1)).start, [150.0, 4.0])
    assert np.allclose(merge.get_lane(("c", "d", 0)).end, [370.0, 0.0])
    assert np.allclose(merge.get_lane(("j", "k", 0)).start, [120.0, 14.5])
    ring = _scenario("roundabout").network.get_lane(("se", "ex", 0))
    assert ring.radius == 20.0


def test_priorities() -> None:
    net = _scenario("intersection").network
    major = [net.get_lane((f"o{c}", f"ir{c}", 0)).priority for c in (1, 3)]
    minor = [net.get_lane((f"o{c}", f"ir{c}", 0)).priority for c in (0, 2)]
    assert major == [3, 3] and minor == [1, 1]
    assert net.get_lane(("ir1", "il2", 0)).priority == 2  # major left turn
    assert net.get_lane(("ir0", "il1", 0)).priority == 0  # minor left turn
    assert [net.get_lane((f"il{c}", f"x{c}", 0)).priority for c in range(4)] == [3] * 4  # exits
    net = _scenario("merge").network
    mainline = [("a", "b", 0), ("a", "b", 1), ("b", "c", 0), ("b", "c", 1), ("c", "d", 1)]
    ramp = [("j", "k", 0), ("k", "b", 0), ("b", "c", 2)]
    assert min(net.get_lane(i).priority for i in mainline) > max(
        net.get_lane(i).priority for i in ramp
    )
    net = _scenario("roundabout").network
    ring = [net.get_lane(("se", "ex", k)).priority for k in (0, 1)]
    entries = [net.get_lane((f"{a}es", f"{a}e", 0)).priority for a in "senw"]
    assert min(ring) > max(entries)
    exits = [net.get_lane((f"{a}x", f"{a}xs", 0)).priority for a in "senw"]
    assert exits == [min(ring)] * 4  # leaving traffic yields to nobody on the ring
    town = _scenario("town").network
    assert (
        town.get_lane(("I:o1", "I:ir1", 0)).priority > town.get_lane(("I:o0", "I:ir0", 0)).priority
    )
    assert (
        town.get_lane(("R:se", "R:ex", 1)).priority > town.get_lane(("R:ses", "R:se", 0)).priority
    )
    assert town.get_lane(("M:b", "M:c", 1)).priority > town.get_lane(("M:b", "M:c", 2)).priority
    for name in NETWORKS:
        assert _scenario(name).has_priorities


@pytest.mark.parametrize("name", NETWORKS)
@pytest.mark.parametrize(("density", "n_agents"), [("low", 1), ("high", 4)])
def test_populate_places_the_configured_scene(name: str, density: str, n_agents: int) -> None:
    config, scenario, road, _, agents, npcs = _scene(name, density, n_agents)
    assert len(road.vehicles) == config.total_vehicles == len(agents) + len(npcs)
    assert len(agents) == n_agents and all(isinstance(a, AgentVehicle) for a in agents)
    assert all(type(v) is IDMVehicle for v in npcs)
    assert road.vehicles == [*agents, *npcs]
    _assert_apart(road.vehicles)
    exits = EXITS[name]
    for vehicle in road.vehicles:
        route = vehicle.socialrow_route
        assert all(a[1] == b[0] for a, b in itertools.pairwise(route))
        assert route[-1] in exits
        assert route[0] == vehicle.lane_index == vehicle.target_lane_index
        assert [index[:2] for index in vehicle.route] == [index[:2] for index in route]
        assert vehicle.speed >= 0.0
        connectors = {("ir", "il"), ("I:ir", "I:il")}
        assert (vehicle.lane_index[0][:-1], vehicle.lane_index[1][:-1]) not in connectors
    for agent in agents:
        assert agent.socialrow_route[0] in ENTRIES[name]
        assert scenario.progress_m(agent) == pytest.approx(0.0)
        assert not scenario.arrived(agent, config)
    n_entries = len(ENTRIES[name])
    first = {a.socialrow_route[0] for a in agents[:n_entries]}
    assert len(first) == min(n_agents, n_entries)  # one agent per entry first
    for vehicle in npcs:
        assert vehicle.target_speed <= config.npc_speed_range_mps[1]
        assert vehicle.target_speed <= vehicle.lane.speed_limit


@pytest.mark.parametrize("name", NETWORKS)
def test_same_seed_same_scene_and_traffic(name: str) -> None:
    def run(seed: int) -> np.ndarray:
        config, scenario, road, rng, agents, _ = _scene(name, "low", 2, seed)
        for step in range(25):
            _drive_agents(road, agents)
            road.act()
            road.step(config.dt_s)
            scenario.maintain(road, config, rng, agents, config.vehicles_at(step * config.dt_s))
        return np.array([[*v.position, v.heading, v.speed] for v in road.vehicles])

    first = run(3)
    assert np.array_equal(first, run(3))
    other = run(4)
    assert first.shape != other.shape or not np.array_equal(first, other)


@pytest.mark.parametrize(
    ("name", "steps"), [("merge", 120), ("intersection", 120), ("roundabout", 120), ("town", 60)]
)
def test_maintain_holds_the_count_without_overlapping_spawns(name: str, steps: int) -> None:
    config, scenario, road, rng, agents, _ = _scene(name, "medium", 2)
    target = config.total_vehicles
    counts = []
    for step in range(steps):
        _drive_agents(road, agents)
        road.act()
        road.step(config.dt_s)
        before = len(road.vehicles)
        new = scenario.maintain(road, config, rng, agents, config.vehicles_at(step * config.dt_s))
        assert len(new) <= SPAWNS_PER_STEP
        assert len(road.vehicles) <= max(target, before)
        assert all(agent in road.vehicles for agent in agents)  # agents are never removed
        for vehicle in new:
            assert vehicle in road.vehicles and type(vehicle) is IDMVehicle
            if vehicle.socialrow_route[0] not in ENTRIES[name]:  # placed inside: out of sight
                gaps = [np.hypot(*(vehicle.position - a.position)) for a in agents]
                assert min(gaps) >= HIDDEN_SPAWN_M
            for other in road.vehicles:
                if other is not vehicle:
                    hit, _, _ = utils.are_polygons_intersecting(
                        vehicle.polygon(), other.polygon(), np.zeros(2), np.zeros(2)
                    )
                    assert not hit
        counts.append(len(road.vehicles))
    assert max(counts) <= target
    assert np.mean(counts[steps // 2 :]) >= 0.75 * target


def test_maintain_follows_a_rising_density() -> None:
    config = EnvConfig.build(scenario="intersection", density="60-150", duration_s=20.0)
    scenario = _scenario("intersection")
    road = scenario.make_road(config, np.random.RandomState(1))
    rng = np.random.default_rng(1)
    agents, _ = scenario.populate(road, config, rng, config.total_vehicles)
    assert len(road.vehicles) == 14  # 60 veh/km × 240 m
    for step in range(200):
        _drive_agents(road, agents)
        road.act()
        road.step(config.dt_s)
        n_target = config.vehicles_at((step + 1) * config.dt_s)
        scenario.maintain(road, config, rng, agents, n_target)
        assert len(road.vehicles) <= n_target
    assert config.vehicles_at(20.0) == 36  # 150 veh/km × 240 m
    assert len(road.vehicles) >= 0.6 * 36


def test_finished_and_crashed_npcs_leave_agents_stay() -> None:
    config, scenario, road, rng, agents, npcs = _scene("intersection", "low", 1)
    done, wreck = npcs[0], npcs[1]
    last = road.network.get_lane(done.socialrow_route[-1])
    done.position = last.position(last.length + 1.0, 0.0)
    done.heading = last.heading_at(last.length)
    done.on_state_update()
    agent = agents[0]
    end = road.network.get_lane(agent.socialrow_route[-1])
    agent.position = end.position(end.length + 3.0, 0.0)
    agent.on_state_update()
    wreck.crashed = True
    n = len(road.vehicles)
    scenario.maintain(road, config, rng, agents, n_target=0)
    assert done not in road.vehicles and wreck in road.vehicles and agent in road.vehicles
    steps_to_clear = round(CRASH_CLEAR_S / config.dt_s)  # 20 steps of 0.1 s
    for _ in range(steps_to_clear - 2):
        scenario.maintain(road, config, rng, agents, n_target=0)
    assert wreck in road.vehicles
    scenario.maintain(road, config, rng, agents, n_target=0)
    assert wreck not in road.vehicles and agent in road.vehicles
    assert len(road.vehicles) == n - 2


@pytest.mark.parametrize("name", NETWORKS)
def test_progress_and_arrival_along_the_route(name: str) -> None:
    config, scenario, road, _, agents, _ = _scene(name, "low", 1)
    agent = agents[0]
    route = agent.socialrow_route
    lengths = [road.network.get_lane(index).length for index in route]
    lane0 = road.network.get_lane(route[0])
    s0, _ = lane0.local_coordinates(agent.position)
    # halfway along the second lane
    second = road.network.get_lane(route[1])
    agent.position = second.position(lengths[1] / 2, 0.0)
    agent.heading = second.heading_at(lengths[1] / 2)
    agent.on_state_update()
    assert scenario.progress_m(agent) == pytest.approx(lengths[0] - s0 + lengths[1] / 2)
    assert not scenario.arrived(agent, config)
    # 0.5 m before the end of the last lane
    last = road.network.get_lane(route[-1])
    agent.position = last.position(lengths[-1] - 0.5, 0.0)
    agent.heading = last.heading_at(lengths[-1] - 0.5)
    agent.on_state_update()
    assert scenario.progress_m(agent) == pytest.approx(sum(lengths) - s0 - 0.5)
    assert scenario.arrived(agent, config)


def test_agents_follow_their_route_through_the_junction() -> None:
    config, scenario, road, _, agents, _ = _scene("roundabout", "low", 1, seed=2)
    road.vehicles[:] = agents  # alone on the road
    agent = agents[0]
    route = agent.socialrow_route
    seen = []
    for _ in range(400):
        agent.command(1, 0.0, 1.0 if agent.speed < 8.0 else 0.0)
        road.act()
        road.step(config.dt_s)
        if agent.lane_index[:2] not in seen:
            seen.append(agent.lane_index[:2])
        if scenario.arrived(agent, config):
            break
    assert scenario.arrived(agent, config)
    assert [index[:2] for index in route] == [r for r in seen if r in {i[:2] for i in route}]
    assert (
        scenario.progress_m(agent)
        > 0.9 * sum(road.network.get_lane(index).length for index in route) - 30.0
    )


@pytest.mark.parametrize("name", NETWORKS)
def test_scenarios_and_roads_pickle(name: str) -> None:
    scenario = _scenario(name)
    assert pickle.loads(pickle.dumps(scenario)) is scenario
    config, _, road, _, _, _ = _scene(name, "low", 1)
    copy = pickle.loads(pickle.dumps(road))
    assert isinstance(copy.network, RoadNetwork)
    for a, b in zip(road.vehicles, copy.vehicles, strict=True):
        assert a.socialrow_route == b.socialrow_route
    for r in (road, copy):
        r.act()
        r.step(config.dt_s)
    assert np.array_equal([v.position for v in road.vehicles], [v.position for v in copy.vehicles])


def test_boxes_overlap_is_exact_off_the_axes() -> None:
    # two 5 × 2 boxes at 45°, side by side 2.5 m apart (no overlap) and 1.5 m apart (overlap)
    h = np.pi / 4
    normal = np.array([-np.sin(h), np.cos(h)])
    assert not boxes_overlap(np.zeros(2), h, 2.5 * normal, h, 5.0, 2.0)
    assert boxes_overlap(np.zeros(2), h, 1.5 * normal, h, 5.0, 2.0)
    along = np.array([np.cos(h), np.sin(h)])
    assert not boxes_overlap(np.zeros(2), h, 5.5 * along, h, 5.0, 2.0)
    # crosswise: the second box reaches 1 m back along the first one's axis, which ends at 2.5 m
    assert boxes_overlap(np.zeros(2), h, 3.0 * along, -h, 5.0, 2.0)
    assert not boxes_overlap(np.zeros(2), h, 3.6 * along, -h, 5.0, 2.0)
