"""engine="vectorized" on the network scenarios: whole episodes equal the highway-env engine's,
PettingZoo conformance, torchrl specs, pickling and drawing."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from socialrow.agents import load
from socialrow.envs import parallel_env
from socialrow.envs.vectorized.network_env import VectorizedNetworkEnv

NETWORK_SCENARIOS = ("merge", "intersection", "roundabout", "town")
SHORT = {"duration_s": 3.0}


def _drive(engine: str, scenario: str, seed: int, density: str, n_agents: int, noise: bool,
           duration_s: float) -> dict:  # fmt: skip
    """One whole episode with idm agents (plus random maneuvers and controls when ``noise``)."""
    env = parallel_env(
        scenario=scenario, density=density, n_agents=n_agents, seed=seed, engine=engine,
        duration_s=duration_s,
    )  # fmt: skip
    drivers = {a: load("idm") for a in env.possible_agents}
    for k, driver in enumerate(drivers.values()):
        driver.reset(seed=k)
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    trace: dict = {"obs": [obs], "rewards": [], "infos": [infos], "done": []}
    while env.agents:
        actions = {a: drivers[a].act(obs[a], infos[a]) for a in env.agents}
        if noise and rng.uniform() < 0.15:
            for a in actions:
                actions[a] = {"maneuver": int(rng.integers(3)), "control": rng.uniform(-1, 1, 2)}
        obs, rewards, terms, truncs, infos = env.step(actions)
        trace["obs"].append(obs)
        trace["rewards"].append(rewards)
        trace["infos"].append(infos)
        trace["done"].append((terms, truncs))
    trace["metrics"] = env.episode_metrics
    trace["events"] = env.episode.tracker.events
    trace["priority"] = env.episode.priority_records
    trace["vehicles"] = [(v.metrics_id, tuple(v.position), v.speed) for v in env.road.vehicles]
    return trace


CASES = [
    ("merge", 0, "medium", 2, False, 20.0),
    ("merge", 1, "high", 3, True, 12.0),
    ("intersection", 2, "medium", 2, True, 20.0),
    ("intersection", 3, "60-150", 1, False, 15.0),  # a rising schedule: spawns at the entries
    ("roundabout", 4, "high", 2, True, 15.0),
    ("town", 5, "medium", 2, True, 10.0),
]


@pytest.mark.parametrize(("scenario", "seed", "density", "n_agents", "noise", "duration_s"), CASES)
def test_whole_episode_matches_highway_env_engine(
    scenario: str, seed: int, density: str, n_agents: int, noise: bool, duration_s: float
) -> None:
    """Same seed, same actions: observations, rewards, terminations, infos, events, priority
    verdicts and episode metrics agree (to 1e-6), and the same vehicles are on the road."""
    ref = _drive("highway-env", scenario, seed, density, n_agents, noise, duration_s)
    vec = _drive("vectorized", scenario, seed, density, n_agents, noise, duration_s)
    assert ref["events"] and ref["priority"]  # conflicts happened, and were judged
    assert len(ref["obs"]) == len(vec["obs"])
    for step, (a, b) in enumerate(zip(ref["obs"], vec["obs"], strict=True)):
        assert a.keys() == b.keys(), step
        for agent in a:
            np.testing.assert_allclose(b[agent], a[agent], atol=1e-6, err_msg=f"step {step}")
            for key, value in ref["infos"][step][agent].items():
                np.testing.assert_allclose(
                    np.asarray(vec["infos"][step][agent][key], dtype=float),
                    np.asarray(value, dtype=float),
                    atol=1e-6,
                    err_msg=f"{key} at step {step}",
                )
    for step, (a, b) in enumerate(zip(ref["rewards"], vec["rewards"], strict=True)):
        assert b.keys() == a.keys()
        for agent in a:
            assert b[agent] == pytest.approx(a[agent], abs=1e-6), step
        assert vec["done"][step] == ref["done"][step], step
    assert len(vec["events"]) == len(ref["events"])
    for mine, theirs in zip(vec["events"], ref["events"], strict=True):
        assert (mine.owner_id, mine.intruder_id, mine.kind) == (
            theirs.owner_id,
            theirs.intruder_id,
            theirs.kind,
        )
        assert mine.start_s == pytest.approx(theirs.start_s, abs=1e-9)
        assert mine.peak_area_m2 == pytest.approx(theirs.peak_area_m2, abs=1e-6)
    assert vec["priority"] == ref["priority"]
    assert vec["metrics"].keys() == ref["metrics"].keys()
    for agent, metrics in ref["metrics"].items():
        for field, value in metrics.as_dict().items():
            assert vec["metrics"][agent].as_dict()[field] == pytest.approx(value, abs=1e-6), field
    assert [v[0] for v in vec["vehicles"]] == [v[0] for v in ref["vehicles"]]
    np.testing.assert_allclose(
        [v[1] for v in vec["vehicles"]], [v[1] for v in ref["vehicles"]], atol=1e-6
    )


@pytest.mark.parametrize("scenario", NETWORK_SCENARIOS)
def test_parallel_api_and_seed(scenario: str) -> None:
    env = parallel_env(scenario=scenario, n_agents=2, seed=1, engine="vectorized", **SHORT)
    assert isinstance(env, VectorizedNetworkEnv)
    parallel_api_test(env, num_cycles=30)
    parallel_seed_test(
        lambda: parallel_env(scenario=scenario, n_agents=2, engine="vectorized", **SHORT)
    )


@pytest.mark.parametrize("scenario", ["intersection", "roundabout"])
def test_torchrl_check_env_specs(scenario: str) -> None:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    wrapped = PettingZooWrapper(
        parallel_env(scenario=scenario, n_agents=2, seed=0, engine="vectorized", **SHORT),
        done_on_any=False,
        use_mask=True,
        seed=0,
    )
    check_env_specs(wrapped, seed=0)


def test_pickle_roundtrip_continues_identically() -> None:
    a = parallel_env(scenario="merge", n_agents=2, seed=3, engine="vectorized", **SHORT)
    a.reset(seed=3)
    b = pickle.loads(pickle.dumps(a))
    action = {"maneuver": 1, "control": np.zeros(2, np.float32)}
    for _ in range(8):
        oa, ra, *_ = a.step(dict.fromkeys(a.agents, action))
        ob, rb, *_ = b.step(dict.fromkeys(b.agents, action))
        assert ra == rb
        for agent in oa:
            np.testing.assert_array_equal(oa[agent], ob[agent])


def test_render_draws_the_network() -> None:
    env = parallel_env(
        scenario="roundabout", n_agents=1, seed=0, engine="vectorized", render_mode="rgb_array"
    )
    env.reset(seed=0)
    for _ in range(3):
        env.step({"vehicle_0": {"maneuver": 1, "control": np.zeros(2)}})
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.std() > 1.0


def test_vector_env_worlds_are_parallel_envs_with_shifted_seeds() -> None:
    """vector_env(scenario=…): world b's steps are parallel_env(engine="vectorized")'s reset
    with seed + b, auto-reset included (3 s episodes)."""
    from socialrow.envs import vector_env

    kw = {"scenario": "intersection", "n_agents": 2, "density": "medium", "duration_s": 2.0}
    venv = vector_env(num_worlds=2, seed=7, **kw)
    envs = [parallel_env(engine="vectorized", **kw) for _ in range(2)]
    obs, info = venv.reset()
    singles = [env.reset(seed=7 + b) for b, env in enumerate(envs)]
    for b, (o, _) in enumerate(singles):
        for i, agent in enumerate(envs[b].possible_agents):
            np.testing.assert_array_equal(obs[b, i], o[agent])
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(45):
        maneuver = rng.integers(0, 3, (2, 2))
        control = rng.uniform(-1, 1, (2, 2, 2)) * [0.1, 3.0]
        obs, reward, terminated, _, info = venv.step({"maneuver": maneuver, "control": control})
        for b, env in enumerate(envs):
            if not env.agents:
                continue
            actions = {
                a: {"maneuver": int(maneuver[b, i]), "control": control[b, i]}
                for i, a in enumerate(env.possible_agents)
                if a in env.agents
            }
            o, r, te, _, inf = env.step(actions)
            for i, agent in enumerate(env.possible_agents):
                if agent in r:
                    assert reward[b, i] == r[agent]
                    assert terminated[b, i] == te[agent]
                    np.testing.assert_array_equal(
                        obs[b, i] if not info["reset"][b] else info["final_obs"][b, i], o[agent]
                    )
                    assert info["row_violations"][b, i] == inf[agent]["row_violations"]
            if not env.agents:
                resets += 1
                assert info["reset"][b]
                env.reset()
    assert resets >= 2
