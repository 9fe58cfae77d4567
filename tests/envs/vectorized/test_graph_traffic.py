"""``maintain_world`` and ``progress_and_arrival`` against ``NetworkScenario.maintain``,
``progress_m`` and ``arrived`` on highway-env roads of every network scenario.

Each case runs the env's loop on a highway-env road (``road.act(); road.step(dt)``, then
``maintain``, then the agents' progress) under a density schedule that rises and falls, with
some NPCs crashed or pushed off the network by the test. Before every ``maintain`` the same
road is read into a ``GraphState`` (slots shuffled, list positions spread apart, so that slot
order, list order and free slots differ) and ``maintain_world`` runs on it with copies of both
generators; afterwards the arrays must be those of the reference road read anew, and the
generators in the same state.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.scenarios.highway import make_network
from socialrow.envs.scenarios.network import NetworkScenario
from socialrow.envs.vectorized.graph_state import GraphState, load_road
from socialrow.envs.vectorized.graph_traffic import (
    TrafficTables,
    maintain_world,
    progress_and_arrival,
)
from socialrow.envs.vectorized.lanes import LaneArrays
from socialrow.envs.vehicles import AgentVehicle

NETWORK_SCENARIOS = ("merge", "intersection", "roundabout", "town")
STEPS = 150
PEAK_VEH_KM = {"merge": 80.0, "intersection": 110.0, "roundabout": 110.0, "town": 40.0}
"""Schedule peaks [veh/km] (≈ 30–35 vehicles: the reference road's step is what takes time)."""
B = 1
"""The world ``maintain_world`` runs on (world 0 stays empty)."""

_TABLES: dict[str, tuple[LaneArrays, TrafficTables]] = {}


def _tables(scenario: NetworkScenario) -> tuple[LaneArrays, TrafficTables]:
    if scenario.name not in _TABLES:
        lanes = LaneArrays.from_network(scenario.network)
        _TABLES[scenario.name] = (lanes, TrafficTables.for_scenario(scenario, lanes))
    return _TABLES[scenario.name]


def _config(name: str) -> EnvConfig:
    peak = PEAK_VEH_KM[name]
    schedule = [
        (0.0, 0.4 * peak),
        (3.0, peak),
        (8.0, peak),
        (11.0, 0.25 * peak),
        (15.0, 0.5 * peak),
    ]
    return EnvConfig.build(scenario=name, density=schedule, n_agents=2, duration_s=15.0)


def _scrambled(state: GraphState, perm: np.ndarray) -> None:
    """Shuffle world ``B``'s slots by ``perm`` and spread its list positions apart."""
    for field in dataclasses.fields(state):
        arr = getattr(state, field.name)
        if arr.ndim >= 2:
            arr[B] = arr[B][perm]
    live = state.alive[B]
    state.order[B, live] = 3 * state.order[B, live] + 2


def _rng_state(rs: np.random.RandomState) -> tuple[Any, ...]:
    state = rs.get_state()
    assert isinstance(state, tuple)
    name, keys, pos, has_gauss, cached = state
    return name, keys.tolist(), pos, has_gauss, cached


def _assert_same(state: GraphState, road: Any, lanes: LaneArrays, step: int) -> None:
    """World ``B`` of ``state`` holds the reference road's vehicles in list order."""
    n = len(road.vehicles)
    listed = state.listed(B)
    assert listed.size == n, f"step {step}: {listed.size} vehicles, reference {n}"
    ref = GraphState.empty(1, n, state.route_roads.shape[2], state.path.shape[2])
    load_road(ref, 0, road, lanes)
    for field in dataclasses.fields(state):
        ours, theirs = getattr(state, field.name), getattr(ref, field.name)
        if field.name == "regulation_steps":
            assert ours[B] == theirs[0]
        elif field.name == "order":
            continue  # listed() is the list order; the positions themselves are spread apart
        elif field.name == "speed":  # the leader distance of new vehicles: compiled geometry
            np.testing.assert_allclose(ours[B, listed], theirs[0], rtol=0, atol=1e-12)
        else:
            msg = f"step {step}: {field.name}"
            np.testing.assert_array_equal(ours[B, listed], theirs[0], err_msg=msg)
    assert not state.alive[0].any()


@contextmanager
def _counting(scenario: NetworkScenario, counts: Counter[str]) -> Iterator[None]:
    """Count the reference's entry spawns, blocked entries and hidden spawns."""
    spawn_at, spawn_in_slots = scenario._spawn_at, scenario._spawn_in_slots

    def at(*args: Any) -> Any:
        npc = spawn_at(*args)
        counts["entry spawn" if npc is not None else "blocked entry"] += 1
        return npc

    def in_slots(*args: Any) -> Any:
        added = spawn_in_slots(*args)
        counts["hidden spawn"] += len(added)
        return added

    scenario._spawn_at, scenario._spawn_in_slots = at, in_slots  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        del scenario._spawn_at, scenario._spawn_in_slots


class _Reversed:
    """A generator whose permutations come out reversed (the same draws: only the order in
    which entries and slots are tried is wrong)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def permutation(self, n: int) -> np.ndarray:
        return self._rng.permutation(n)[::-1]

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rng, name)


def _run(name: str, seed: int, steps: int, perturb: str = "") -> Counter[str]:
    """The env's loop on a reference road, ``maintain_world`` checked at every step
    (``perturb``: one extra draw from the episode's or the road's generator at step 5, or
    every permutation reversed)."""
    scenario = get_scenario(name)
    assert isinstance(scenario, NetworkScenario)
    lanes, tables = _tables(scenario)
    config = _config(name)
    road = scenario.make_road(config, np.random.RandomState(seed))
    rng = np.random.default_rng(seed)
    agents, _ = scenario.populate(road, config, rng, config.total_vehicles)
    live: list[AgentVehicle] = list(agents)
    next_id = 0
    for v in road.vehicles:
        v.metrics_id, next_id = next_id, next_id + 1
    test_rng = np.random.default_rng(1000 + seed)
    slots = len(tables.point_x) + 8
    counts: Counter[str] = Counter()
    finished = 0
    pushed: set[int] = set()
    with _counting(scenario, counts):
        for step in range(1, steps + 1):
            road.act()
            road.step(config.dt_s)
            npcs = [v for v in road.vehicles if not isinstance(v, AgentVehicle) and not v.crashed]
            if step % 15 == 0 and npcs:  # a crash: cleared CRASH_CLEAR_S later
                npcs.pop(int(test_rng.integers(len(npcs)))).crashed = True
            if step % 40 == 0 and npcs:  # pushed off the network: leaves at once
                v = npcs[int(test_rng.integers(len(npcs)))]
                s, _ = v.lane.local_coordinates(v.position)
                v.position = v.lane.position(s, 9.0)
                pushed.add(v.metrics_id)
            wanted = config.vehicles_at(step * config.dt_s) - finished

            state = GraphState.empty(2, slots, tables.route_size, tables.path_size)
            load_road(state, B, road, lanes)
            perm = test_rng.permutation(slots)
            _scrambled(state, perm)
            where = np.argsort(perm)  # list position → slot
            agent_slots = [int(where[road.vehicles.index(a)]) for a in live]
            before = {id(v): v for v in road.vehicles}
            ours_rng, ours_np_random = copy.deepcopy(rng), copy.deepcopy(road.np_random)
            if perturb == "permutation" and step == 5:
                ours_rng.permutation(tables.entry_count)
            if perturb == "delta" and step == 5:
                ours_np_random.uniform(3.5, 4.5)
            if perturb == "reversed":
                ours_rng = _Reversed(ours_rng)  # type: ignore[assignment]
            new_slots = maintain_world(
                state, B, tables, config, ours_rng, ours_np_random, agent_slots, wanted
            )

            added = scenario.maintain(road, config, rng, live, wanted)
            for v in added:
                v.metrics_id, next_id = next_id, next_id + 1
            for k in new_slots:
                state.ids[B, k] = next_id - len(added) + new_slots.index(k)
            after = {id(v) for v in road.vehicles}
            for key, v in before.items():
                if key not in after:
                    kind = "off network" if v.metrics_id in pushed else "left at the end"
                    counts["crash cleared" if v.crashed else kind] += 1
            assert len(new_slots) == len(added)
            _assert_same(state, road, lanes, step)
            same = ours_rng.bit_generator.state == rng.bit_generator.state
            assert same, f"step {step}: the episode's generator"
            same = _rng_state(ours_np_random) == _rng_state(road.np_random)
            assert same, f"step {step}: the road's generator"

            if live:
                progress = [scenario.progress_m(v) for v in live]
                arrived = [scenario.arrived(v, config) for v in live]
                ours_progress, ours_arrived = progress_and_arrival(state, B, agent_slots, tables)
                np.testing.assert_allclose(ours_progress, progress, rtol=0, atol=1e-9)
                assert ours_arrived.tolist() == arrived
                assert state.route_k[B, agent_slots].tolist() == [v.socialrow_route_k for v in live]
                counts["arrived"] += int(sum(arrived))
                counts["off route"] += sum(
                    v.lane_index[:2] not in {index[:2] for index in v.socialrow_route} for v in live
                )
            # as the env: agents that crashed or arrived leave the road
            for v, done in zip(list(live), [v.crashed for v in live], strict=True):
                if done or scenario.arrived(v, config):
                    road.vehicles.remove(v)
                    live.remove(v)
                    finished += 1
    return counts


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("name", NETWORK_SCENARIOS)
def test_maintain_world_matches_maintain_step_by_step(name: str, seed: int) -> None:
    start = time.perf_counter()
    counts = _run(name, seed, STEPS)
    for branch in (
        "left at the end",
        "off network",
        "crash cleared",
        "entry spawn",
        "blocked entry",
        "hidden spawn",
    ):
        assert counts[branch] > 0, f"{branch} never happened: {dict(counts)}"
    print(name, seed, dict(counts), f"{time.perf_counter() - start:.1f} s")


@pytest.mark.parametrize(
    ("perturb", "caught"),
    [("permutation", "episode's generator"), ("delta", "road's"), ("reversed", "Arrays are not")],
)
def test_a_wrong_draw_is_caught(perturb: str, caught: str) -> None:
    with pytest.raises(AssertionError, match=caught):
        _run("merge", 0, 30, perturb=perturb)


@pytest.mark.parametrize("name", NETWORK_SCENARIOS)
def test_progress_and_arrival_match_route_position_anywhere(name: str) -> None:
    """Random routes, closest lanes, points around the route's lanes and last matched lanes:
    the match on the vehicle's road and the fallback for a road off the route."""
    scenario = get_scenario(name)
    assert isinstance(scenario, NetworkScenario)
    lanes, tables = _tables(scenario)
    network = scenario.network
    rng = np.random.default_rng(7)
    n, size = 400, max(len(route) for route in scenario.routes)
    state = GraphState.empty(1, n, 1, size)
    probes = []
    for k in range(n):
        route = scenario.routes[int(rng.integers(len(scenario.routes)))]
        at_end = rng.random() < 0.25  # near the route's end: some arrive
        near = network.get_lane(route[-1 if at_end else int(rng.integers(len(route)))])
        low = near.length - 3.0 if at_end else -5.0
        xy = near.position(float(rng.uniform(low, near.length + 5.0)), float(rng.uniform(-3, 3)))
        on_route = rng.random() < 0.5  # else any lane: mostly one off the route
        lane = (
            route[int(rng.integers(len(route)))]
            if on_route
            else lanes.lane_index[int(rng.integers(lanes.count))]
        )
        last = int(rng.integers(len(route)))
        probe = SimpleNamespace(
            road=SimpleNamespace(network=network),
            lane_index=lane,
            position=xy,
            socialrow_route=route,
            socialrow_route_k=last,
            socialrow_start_m=float(rng.uniform(0.0, 50.0)),
        )
        probes.append(probe)
        state.x[0, k], state.y[0, k] = xy
        state.lane[0, k] = lanes.index_of[lane]
        state.path[0, k, : len(route)] = lanes.codes(route)
        state.path_length[0, k] = len(route)
        state.start_m[0, k] = probe.socialrow_start_m
        state.route_k[0, k] = last
    config = _config(name)
    progress = [scenario.progress_m(p) for p in probes]  # type: ignore[arg-type]
    arrived = [scenario.arrived(p, config) for p in probes]  # type: ignore[arg-type]
    ours, ours_arrived = progress_and_arrival(state, 0, np.arange(n), tables)
    np.testing.assert_allclose(ours, progress, rtol=0, atol=1e-9)
    assert ours_arrived.tolist() == arrived and any(arrived)
    assert state.route_k[0].tolist() == [p.socialrow_route_k for p in probes]


def test_tables_hold_the_routes() -> None:
    scenario = get_scenario("town")
    assert isinstance(scenario, NetworkScenario)
    _, tables = _tables(scenario)
    geometry = scenario.geometry
    assert tables.entry_count == len(geometry.entries)
    assert tables.slot_count == len(geometry.slots)
    assert tables.path_size == max(len(route) for route in scenario.routes)
    config = _config("town")
    rngs = np.random.default_rng(0), np.random.RandomState(0)
    with pytest.raises(ValueError, match="needs"):
        maintain_world(GraphState.empty(1, 4, 1, 1), 0, tables, config, *rngs, [], 3)
    full = GraphState.empty(1, 0, tables.route_size, tables.path_size)
    with pytest.raises(RuntimeError, match="no free vehicle slot"):
        maintain_world(full, 0, tables, config, *rngs, [], 3)
    assert maintain_world(full, 0, tables, config, *rngs, [], 0) == []
    highway = get_scenario("highway")
    with pytest.raises(TypeError, match="not a network scenario"):
        TrafficTables.for_scenario(highway, LaneArrays.from_network(make_network(config)))
