"""``world_frame`` against ``lane_frame``, ``agent_road`` and ``progress_and_arrival``, bit
for bit, on worlds whose slots have been reused (the three network roads); the compiled
``zone_sides``, ``leader_headways`` and ``stable_argsort`` against their NumPy formulations."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from socialrow.envs import vector_env
from socialrow.envs.episode import leader_headways, zone_sides
from socialrow.envs.vectorized.graph_episode import world_frame
from socialrow.envs.vectorized.graph_frame import agent_road, lane_frame
from socialrow.envs.vectorized.graph_state import stable_argsort
from socialrow.envs.vectorized.graph_traffic import progress_and_arrival
from socialrow.metrics.headway import time_headway, time_to_collision


def _same(a: object, b: object) -> bool:
    """Equal values, dtypes and shapes (floats by their bytes: signed zeros and inf too)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return a == b


@pytest.mark.parametrize("scenario", ["merge", "intersection", "roundabout"])
def test_world_frame_equals_the_three_functions(scenario: str) -> None:
    venv = vector_env(num_worlds=4, scenario=scenario, n_agents=2, seed=3, metrics=False)
    venv.reset()
    rng = np.random.default_rng(0)
    checked = 0
    for step in range(60):
        act = {"maneuver": rng.integers(0, 3, (4, 2)), "control": rng.uniform(-0.2, 0.2, (4, 2, 2))}
        venv.step(act)
        if step % 7:
            continue
        for b, episode in enumerate(venv.episodes):
            live = np.array([episode.agent_slot[a] for a in episode.agents], dtype=np.int64)
            if live.size == 0:
                continue
            tables, lanes = episode._frame_tables, venv.world.lanes
            path_lanes = episode.scenario.path_lanes
            state = venv.world.state
            reference = state.copy()
            frame, slots = lane_frame(reference, b, lanes, tables, path_lanes)
            road = agent_road(reference, b, live, lanes)
            progress, at_end = progress_and_arrival(reference, b, live, episode.traffic)
            fused_state = state.copy()
            fused = world_frame(fused_state, b, live, lanes, tables, path_lanes)
            assert _same(fused.slots, slots)
            for name in [f.name for f in dataclasses.fields(frame)]:
                assert _same(getattr(fused.frame, name), getattr(frame, name)), name
            for name in road._fields:
                assert _same(getattr(fused.road, name), getattr(road, name)), name
            assert _same(fused.progress_m, progress) and _same(fused.at_end, at_end)
            assert _same(fused_state.route_k, reference.route_k)
            assert _same(fused.ids, state.ids[b, slots])
            assert _same(fused.agent_ids, state.ids[b, live])
            assert _same(fused.crashed, state.crashed[b, live])
            assert _same(fused.speed_mps, state.speed[b, live])
            assert _same(fused.yielding, state.is_yielding[b, live])
            checked += 1
    assert checked > 10


def test_world_frame_refuses_an_agent_without_a_route() -> None:
    venv = vector_env(num_worlds=1, scenario="merge", n_agents=1, seed=0, metrics=False)
    venv.reset()
    episode = venv.episodes[0]
    slot = episode.agent_slot[episode.agents[0]]
    state = venv.world.state
    state.path_length[0, slot] = 0
    with pytest.raises(ValueError, match="without a route"):
        world_frame(
            state,
            0,
            np.array([slot]),
            venv.world.lanes,
            episode._frame_tables,
            episode.scenario.path_lanes,
        )


def test_zone_sides_equals_the_numpy_formulation() -> None:
    rng = np.random.default_rng(4)
    for rows, width, zones in ((0, 3, 2), (5, 1, 0), (40, 6, 7), (200, 12, 16)):
        codes = rng.integers(-1, 9, (rows, width))
        max_s = np.where(rng.random((rows, width)) < 0.6, np.inf, rng.uniform(0, 50, (rows, width)))
        lanes = np.sort(rng.integers(0, 9, (zones, 2)), axis=1)
        driven = np.where(np.isinf(max_s), codes, -1)
        on_a = (driven[:, :, None] == lanes[None, None, :, 0]).any(axis=1)
        on_b = (driven[:, :, None] == lanes[None, None, :, 1]).any(axis=1)
        expected = np.where(on_a, 0, np.where(on_b, 1, -1))
        assert _same(zone_sides(codes, max_s, lanes), expected)


def test_leader_headways_equals_the_numpy_formulation() -> None:
    rng = np.random.default_rng(5)
    n = 300
    leader = rng.integers(-1, n, n)
    gap = np.where(rng.random(n) < 0.2, np.inf, rng.uniform(-3.0, 60.0, n))
    speed = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(-1.0, 30.0, n))
    lead_speed = np.where(leader >= 0, speed[np.maximum(leader, 0)], 0.0)
    thw = time_headway(gap, speed, check=False)
    ttc = np.where(leader >= 0, time_to_collision(gap, speed, lead_speed, check=False), np.inf)
    got_thw, got_ttc = leader_headways(leader, gap, speed)
    assert _same(got_thw, thw) and _same(got_ttc, ttc)


def test_stable_argsort_equals_numpys_stable_sort() -> None:
    rng = np.random.default_rng(6)
    for size in (0, 1, 2, 17, 80):
        for high in (2, 5, 1000):
            keys = rng.integers(-3, high, size)
            assert _same(stable_argsort(keys), np.argsort(keys, kind="stable"))
    largest = np.iinfo(np.int64).max
    keys = np.array([4, largest, 1, largest, 3, 0, largest], dtype=np.int64)
    assert _same(stable_argsort(keys), np.argsort(keys, kind="stable"))
