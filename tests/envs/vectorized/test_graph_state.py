"""Lane-graph worlds as arrays: a highway-env road read into ``GraphState`` and viewed back."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import MDPVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.vectorized.graph_state import GraphState, free_slot, load_road, road_view
from socialrow.envs.vectorized.lanes import LaneArrays
from socialrow.envs.vehicles import AgentVehicle

NETWORK_SCENARIOS = ("merge", "intersection", "roundabout", "town")


def _road(name: str, seed: int):  # type: ignore[no-untyped-def]
    scenario = get_scenario(name)
    config = EnvConfig.build(scenario=name, density="high", n_agents=2)
    road = scenario.make_road(config, np.random.RandomState(seed))
    rng = np.random.default_rng(seed)
    scenario.populate(road, config, rng, config.total_vehicles)
    for k, v in enumerate(road.vehicles):
        v.metrics_id = 100 + k
    road.steps = 7
    return scenario, road


def _attributes(v: object) -> dict[str, object]:
    keys = ("lane_index", "target_lane_index", "target_speed", "crashed", "route")
    out = {k: getattr(v, k) for k in keys}
    out.update(
        position=tuple(v.position),  # type: ignore[attr-defined]
        heading=v.heading,  # type: ignore[attr-defined]
        speed=v.speed,  # type: ignore[attr-defined]
        action=dict(v.action),  # type: ignore[attr-defined]
        cls=type(v),
        metrics_id=v.metrics_id,  # type: ignore[attr-defined]
        socialrow_route=tuple(v.socialrow_route),  # type: ignore[attr-defined]
        socialrow_start_m=v.socialrow_start_m,  # type: ignore[attr-defined]
        yielding=getattr(v, "is_yielding", False),
    )
    if isinstance(v, IDMVehicle):
        out.update(delta=v.DELTA, timer=v.timer)
    if isinstance(v, AgentVehicle):
        out.update(maneuver=v.maneuver, offset=v.steering_offset_rad)
    return out


@pytest.mark.parametrize("name", NETWORK_SCENARIOS)
def test_a_road_read_into_arrays_and_viewed_back_is_the_same_road(name: str) -> None:
    scenario, road = _road(name, 3)
    road.vehicles[1].is_yielding, road.vehicles[1].yield_timer = True, 0
    road.vehicles[2].crashed, road.vehicles[2].impact = True, np.array([0.1, -0.2])
    road.vehicles[0].route = road.vehicles[0].route[1:]  # partly consumed
    lanes = LaneArrays.from_network(scenario.network)
    n = len(road.vehicles)
    size = max(len(route) for route in scenario.routes)
    state = GraphState.empty(2, n + 3, route_size=size, path_size=size)
    load_road(state, 1, road, lanes)
    assert state.alive[1].sum() == n and not state.alive[0].any()
    assert state.regulation_steps[1] == 7
    view = road_view(state, 1, scenario.network, lanes)
    assert view.steps == 7 and len(view.vehicles) == n
    for original, copy in zip(road.vehicles, view.vehicles, strict=True):
        assert _attributes(copy) == _attributes(original)
    np.testing.assert_array_equal(view.vehicles[2].impact, [0.1, -0.2])
    again = GraphState.empty(2, n + 3, route_size=size, path_size=size)
    load_road(again, 1, view, lanes)
    for field in state.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(again, field), getattr(state, field), err_msg=field)
    assert free_slot(state, 1) == n


def test_refuses_other_vehicle_classes_and_too_many_vehicles() -> None:
    scenario, road = _road("merge", 0)
    lanes = LaneArrays.from_network(scenario.network)
    with pytest.raises(ValueError, match="do not fit"):
        load_road(GraphState.empty(1, 2, 12, 12), 0, road, lanes)
    v = road.vehicles[0]
    road.vehicles[0] = MDPVehicle(road, v.position, v.heading, v.speed)
    with pytest.raises(TypeError, match="MDPVehicle"):
        load_road(GraphState.empty(1, 200, 12, 12), 0, road, lanes)
    full = GraphState.empty(1, 1, 12, 12)
    full.alive[0, 0] = True
    with pytest.raises(RuntimeError, match="no free vehicle slot"):
        free_slot(full, 0)
