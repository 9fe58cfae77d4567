"""PettingZoo / torchrl conformance and the public contract of every scenario.

Every scenario of ``SCENARIOS`` × low/medium/high × 1 and 4 agents goes through PettingZoo's
``parallel_api_test``; a sample through ``parallel_seed_test`` and torchrl's
``check_env_specs`` (``PettingZooWrapper(done_on_any=False, use_mask=True)``), also with a
density schedule. Also: the ``infos`` keys and values, the vehicle count under a schedule,
arrival at the end of a route, and the refusals of bad input.
"""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from socialrow.agents.rule_based import IDMAgent
from socialrow.envs import DENSITY_PRESETS, ENGINES, SCENARIOS, parallel_env
from socialrow.envs.episode import INFO_KEYS

DENSITIES = list(DENSITY_PRESETS)
SHORT = {"duration_s": 2.0}
API_SHORT = {"duration_s": 1.0}  # 10 steps: parallel_api_test sees episodes end
NETWORK_SCENARIOS = [s for s in SCENARIOS if s != "highway"]
KEEP = {"maneuver": 1, "control": np.zeros(2, np.float32)}
SCHEDULES: list[Any] = ["60-150", [(0.0, 60.0), (2.0, 150.0), (4.0, 80.0)]]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("n_agents", [1, 4])
@pytest.mark.parametrize("density", DENSITIES)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_parallel_api(scenario: str, density: str, n_agents: int, engine: str) -> None:
    parallel_api_test(
        parallel_env(
            scenario=scenario,
            density=density,
            n_agents=n_agents,
            seed=1,
            engine=engine,
            **API_SHORT,
        ),
        num_cycles=15,
    )


@pytest.mark.parametrize(
    ("scenario", "schedule"),
    [(name, SCHEDULES[k % 2]) for k, name in enumerate(SCENARIOS)],
    ids=[f"{name}-{('ramp', 'points')[k % 2]}" for k, name in enumerate(SCENARIOS)],
)
def test_parallel_api_with_a_density_schedule(scenario: str, schedule: Any) -> None:
    parallel_api_test(
        parallel_env(scenario=scenario, density=schedule, n_agents=2, seed=2, **SHORT),
        num_cycles=25,
    )


FULL = [
    *((name, density, n) for name in SCENARIOS for density in DENSITIES for n in (1, 4)),
    *((name, "60-150", 2) for name in SCENARIOS),
]
"""Every scenario × low/medium/high × 1 and 4 agents, and a density ramp on each."""


@pytest.mark.parametrize(
    ("scenario", "density", "n_agents", "engine"),
    [
        (*cell, engine)
        for cell in FULL
        for engine in ENGINES
        # the vectorized highway holds a constant density (a schedule runs on highway-env)
        if not (engine == "vectorized" and cell[0] == "highway" and cell[1] == "60-150")
    ],
    ids=str,
)
def test_parallel_seed(scenario: str, density: str, n_agents: int, engine: str) -> None:
    parallel_seed_test(
        lambda: parallel_env(
            scenario=scenario, density=density, n_agents=n_agents, engine=engine, **SHORT
        ),
        num_cycles=25,
    )


@pytest.mark.parametrize(("scenario", "density", "n_agents"), FULL, ids=str)
def test_torchrl_wrapper_check_env_specs(scenario: str, density: str, n_agents: int) -> None:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    wrapped = PettingZooWrapper(
        parallel_env(scenario=scenario, density=density, n_agents=n_agents, seed=0, **SHORT),
        done_on_any=False,
        use_mask=True,
        seed=0,
    )
    check_env_specs(wrapped, seed=0)
    rollout = wrapped.rollout(25, break_when_any_done=False)  # past the 2 s duration
    assert rollout.batch_size[0] == 25


# ---------------------------------------------------------------- infos
def _check_infos(infos: dict[str, dict[str, Any]], scenario: str) -> None:
    for agent, info in infos.items():
        assert set(info) == set(INFO_KEYS), (agent, set(info) ^ set(INFO_KEYS))
        for key, value in info.items():
            if key == "arow_box":
                arr = np.asarray(value)
                assert arr.shape == (4, 2) and np.issubdtype(arr.dtype, np.number), key
            else:
                assert isinstance(value, numbers.Number | np.number | np.bool_), (key, value)
        assert info["scenario_index"] == SCENARIOS.index(scenario)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_infos_have_exactly_the_info_keys_with_numeric_values(scenario: str) -> None:
    env = parallel_env(scenario=scenario, density="medium", n_agents=3, seed=4, **SHORT)
    _, infos = env.reset(seed=4)
    assert set(infos) == set(env.agents) == {"vehicle_0", "vehicle_1", "vehicle_2"}
    _check_infos(infos, scenario)
    for _ in range(30):
        if not env.agents:
            break
        *_, infos = env.step(dict.fromkeys(env.agents, KEEP))
        _check_infos(infos, scenario)


# ---------------------------------------------------------------- density schedule
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_vehicle_count_follows_the_schedule(scenario: str) -> None:
    """A gentle ramp (60 → 100 veh/km over 6 s) driven by an ``idm`` agent: the road never
    holds more than ``vehicles_at(t)`` and keeps up within max(3, 20 %) of it."""
    env = parallel_env(scenario=scenario, density="60-100", n_agents=1, seed=5, duration_s=6.0)
    cfg = env.config
    obs, infos = env.reset(seed=5)
    assert cfg.vehicles_at(0.0) < cfg.vehicles_at(6.0)  # a real ramp
    assert len(env.road.vehicles) == cfg.vehicles_at(0.0)
    agent = IDMAgent()
    agent.reset(5)
    counts, wanted = [], []
    while env.agents:
        a = env.agents[0]
        obs, _, _, _, infos = env.step({a: agent.act(obs[a], infos[a])})
        if not env.agents:
            break
        counts.append(len(env.road.vehicles))
        wanted.append(cfg.vehicles_at(env.time_s))
    counts_a, wanted_a = np.array(counts), np.array(wanted)
    assert counts_a.size >= 30
    assert (counts_a <= wanted_a).all()
    margin = np.maximum(3, 0.2 * wanted_a)
    assert (counts_a >= wanted_a - margin).all(), list(zip(counts, wanted, strict=True))[::5]
    assert counts_a[-1] > counts_a[0]


# ---------------------------------------------------------------- arrival
@pytest.mark.parametrize("scenario", NETWORK_SCENARIOS)
def test_idm_agents_terminate_on_arrival(scenario: str) -> None:
    arrived_any = False
    for seed in range(3):
        env = parallel_env(scenario=scenario, density="low", n_agents=1, seed=seed, duration_s=60)
        obs, infos = env.reset(seed=seed)
        agent = IDMAgent()
        agent.reset(seed)
        while env.agents:
            a = env.agents[0]
            obs, _, terms, truncs, infos = env.step({a: agent.act(obs[a], infos[a])})
            if terms[a] or truncs[a]:
                info = infos[a]
                if info["arrived"]:
                    assert terms[a] and not truncs[a]
                    assert not info["crashed"] and not info["offroad"]
                    assert info["r_t"] > 0
                    assert env.episode_metrics[a].arrived
                    arrived_any = True
                break
        if arrived_any:
            break
    assert arrived_any, f"no IDM agent arrived on {scenario} in 3 episodes"


# ---------------------------------------------------------------- bad input
def test_unknown_scenario_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="nope"):
        parallel_env(scenario="nope")


@pytest.mark.parametrize(
    ("density", "named"),
    [
        ("150-", "150-"),
        (-5, "-5"),
        ("-5", "-5"),
        ([(0, 60), (20, 100), (10, 80)], "10"),
        ([(0, 60), (5, 60), (5, 80)], "5"),
    ],
    ids=str,
)
@pytest.mark.parametrize("scenario", ["highway", "intersection"])
def test_bad_density_is_refused_naming_the_value(scenario: str, density: Any, named: str) -> None:
    with pytest.raises(ValueError, match=r"^[^\n]+$") as info:
        parallel_env(scenario=scenario, density=density)
    assert named in str(info.value)


@pytest.mark.parametrize("scenario", NETWORK_SCENARIOS)
def test_a_density_the_road_cannot_hold_is_refused(scenario: str) -> None:
    with pytest.raises(ValueError, match="5000"):
        parallel_env(scenario=scenario, density=5000)


def test_a_schedule_the_road_cannot_hold_is_refused() -> None:
    with pytest.raises(ValueError, match="5000"):
        parallel_env(scenario="intersection", density=[(0, 60), (2, 5000)])
