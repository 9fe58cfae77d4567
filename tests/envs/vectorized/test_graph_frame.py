"""The episode layer's frame of a lane-graph world, from the arrays, equals ``LaneGraph.frame``."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import StraightLane

from socialrow.envs.config import EnvConfig
from socialrow.envs.lane_graph import LaneGraph
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.vectorized.graph_frame import agent_road, frame_tables, lane_frame
from socialrow.envs.vectorized.graph_state import GraphState, load_road
from socialrow.envs.vectorized.lanes import LaneArrays
from socialrow.envs.vehicles import AgentVehicle

NETWORK_SCENARIOS = ("merge", "intersection", "roundabout", "town")


def _driven_road(name: str, seed: int, steps: int):  # type: ignore[no-untyped-def]
    """A populated road after ``steps`` reference steps (routes consumed, lane changes,
    vehicles inside junctions, spawned vehicles), agents driving random maneuvers."""
    scenario = get_scenario(name)
    config = EnvConfig.build(scenario=name, density="medium", n_agents=2)
    rng = np.random.default_rng(seed)
    road = scenario.make_road(config, np.random.RandomState(seed))
    agents, _ = scenario.populate(road, config, rng, config.total_vehicles)
    for _ in range(steps):
        for agent in agents:
            agent.command(int(rng.integers(3)), rng.uniform(-0.1, 0.1), rng.uniform(-3, 3))
        road.act()
        road.step(config.dt_s)
        scenario.maintain(road, config, rng, agents, config.total_vehicles)
    return scenario, road


@pytest.mark.parametrize("name", NETWORK_SCENARIOS)
@pytest.mark.parametrize("seed, steps", [(0, 0), (1, 25), (2, 60)])
def test_frame_from_the_arrays_equals_the_lane_graphs_frame(
    name: str, seed: int, steps: int
) -> None:
    scenario, road = _driven_road(name, seed, steps)
    graph = LaneGraph(road.network, path_lanes=scenario.path_lanes, zones=False)
    lanes = LaneArrays.from_network(road.network)
    size = max(len(route) for route in scenario.routes)
    state = GraphState.empty(2, len(road.vehicles) + 2, size, size)
    load_road(state, 1, road, lanes)
    mine, slots = lane_frame(state, 1, lanes, frame_tables(lanes, graph), scenario.path_lanes)
    reference = graph.frame(road.vehicles)
    np.testing.assert_array_equal(slots, np.arange(len(road.vehicles)))
    for field in ("x", "y", "heading", "speed", "length", "width", "s", "path_offsets"):
        np.testing.assert_allclose(
            getattr(mine, field), getattr(reference, field), rtol=0, atol=1e-9, err_msg=field
        )
    for field in ("lane", "priority", "changing", "path_codes", "path_max_s"):
        np.testing.assert_array_equal(getattr(mine, field), getattr(reference, field), field)
    assert mine.road == reference.road
    assert (reference.path_codes[:, 1] >= 0).any()  # paths go on past the current lane

    vehicles = road.vehicles
    where = agent_road(state, 1, slots, lanes)
    expected_lateral = [scenario.lateral_m(v) for v in vehicles]
    np.testing.assert_allclose(where.lateral_m, expected_lateral, rtol=0, atol=1e-9)
    counts, widths = zip(*(scenario.road_at(v) for v in vehicles), strict=True)
    np.testing.assert_array_equal(where.lanes_count, counts)
    np.testing.assert_allclose(where.lane_width_m, widths, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(where.on_road, [v.on_road for v in vehicles])
    np.testing.assert_array_equal(where.lane_id, [v.lane_index[2] for v in vehicles])
    np.testing.assert_array_equal(where.target_lane_id, [v.target_lane_index[2] for v in vehicles])
    # the highway-env engine's isinstance(lane, StraightLane): a SineLane counts
    straight = [isinstance(road.network.get_lane(v.lane_index), StraightLane) for v in vehicles]
    np.testing.assert_array_equal(where.lane_straight, straight)
    assert any(isinstance(v, AgentVehicle) for v in vehicles)


def test_a_lane_graph_numbered_otherwise_is_refused() -> None:
    scenario = get_scenario("merge")
    lanes = LaneArrays.from_network(scenario.network)
    graph = LaneGraph(scenario.network, zones=False)
    first, second = graph.lanes[0], graph.lanes[1]
    key0, key1 = list(graph.codes)[:2]
    graph.codes[key0], graph.codes[key1] = 1, 0
    graph.lanes[0], graph.lanes[1] = second, first
    with pytest.raises(ValueError, match="differently"):
        frame_tables(lanes, graph)
