"""engine="vectorized": PettingZoo conformance, agreement with the highway-env engine, rendering,
and the batched vector_env."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from scipy.stats import ks_2samp

from socialrow.agents import load
from socialrow.envs import DENSITY_PRESETS, parallel_env, vector_env
from socialrow.envs.vectorized import VectorizedHighwayEnv

SHORT = {"duration_s": 3.0}


@pytest.mark.parametrize("density", list(DENSITY_PRESETS))
@pytest.mark.parametrize("n_agents", [1, 4])
def test_parallel_api_vectorized(density: str, n_agents: int) -> None:
    env = parallel_env(density=density, n_agents=n_agents, seed=1, engine="vectorized", **SHORT)
    assert isinstance(env, VectorizedHighwayEnv)
    parallel_api_test(env, num_cycles=40)


@pytest.mark.parametrize("density", list(DENSITY_PRESETS))
@pytest.mark.parametrize("n_agents", [1, 4])
def test_parallel_seed_vectorized(density: str, n_agents: int) -> None:
    parallel_seed_test(
        lambda: parallel_env(density=density, n_agents=n_agents, engine="vectorized", **SHORT)
    )


def test_unknown_engine_is_refused() -> None:
    with pytest.raises(ValueError, match="engine"):
        parallel_env(engine="warp")


def _drive(
    engine: str, seed: int, density: str, n_agents: int, noise: bool, duration_s: float = 40.0
) -> dict:
    """One whole episode with idm agents (plus random maneuvers when ``noise``)."""
    env = parallel_env(
        density=density, n_agents=n_agents, seed=seed, engine=engine, duration_s=duration_s
    )
    drivers = {a: load("idm") for a in env.possible_agents}
    for k, driver in enumerate(drivers.values()):
        driver.reset(seed=k)
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    trace: dict = {"obs": [], "rewards": [], "infos": [], "done": []}
    while env.agents:
        actions = {a: drivers[a].act(obs[a], infos[a]) for a in env.agents}
        if noise and rng.uniform() < 0.1:
            for a in actions:
                actions[a] = {"maneuver": int(rng.integers(3)), "control": rng.uniform(-1, 1, 2)}
        obs, rewards, terms, truncs, infos = env.step(actions)
        trace["obs"].append(obs)
        trace["rewards"].append(rewards)
        trace["infos"].append(infos)
        trace["done"].append((terms, truncs))
    trace["metrics"] = env.episode_metrics
    road = env.road
    trace["npc_speed"] = [v.speed for v in road.vehicles]
    return trace


@pytest.mark.parametrize(
    ("seed", "density", "n_agents", "noise", "duration_s"),
    [
        (0, "medium", 2, False, 40.0),
        (1, "high", 4, True, 40.0),
        (2, "low", 1, True, 40.0),
        (4, "high", 9, False, 12.0),  # 8+ agents: the stretch centre is a longer sum
    ],
)
def test_whole_episode_matches_highway_env_engine(
    seed: int, density: str, n_agents: int, noise: bool, duration_s: float
) -> None:
    """Same seed, same actions: observations, rewards, infos and episode metrics agree."""
    ref = _drive("highway-env", seed, density, n_agents, noise, duration_s)
    vec = _drive("vectorized", seed, density, n_agents, noise, duration_s)
    assert len(ref["obs"]) == len(vec["obs"])
    for step, (a, b) in enumerate(zip(ref["obs"], vec["obs"], strict=True)):
        assert a.keys() == b.keys(), step
        for agent in a:
            np.testing.assert_allclose(b[agent], a[agent], atol=1e-6, err_msg=f"step {step}")
            assert vec["rewards"][step][agent] == pytest.approx(
                ref["rewards"][step][agent], abs=1e-9
            )
            assert vec["done"][step][0][agent] == ref["done"][step][0][agent]
            for key, value in ref["infos"][step][agent].items():
                np.testing.assert_allclose(
                    np.asarray(vec["infos"][step][agent][key], dtype=float),
                    np.asarray(value, dtype=float),
                    atol=1e-6,
                    err_msg=f"{key} at step {step}",
                )
    assert vec["metrics"].keys() == ref["metrics"].keys()
    for agent, metrics in ref["metrics"].items():
        for field, value in metrics.as_dict().items():
            assert vec["metrics"][agent].as_dict()[field] == pytest.approx(value, abs=1e-9)


def test_episode_distributions_agree_between_engines() -> None:
    """Two-sample KS over a fixed seed set: per-step speed and THW of the agents, per-episode
    lane changes and ROW violations; every KS statistic must be at most 0.1 (the two engines
    produce identical trajectories here, so D is 0 unless something diverges)."""
    samples: dict[str, dict[str, list[float]]] = {}
    for engine in ("highway-env", "vectorized"):
        acc: dict[str, list[float]] = {"speed": [], "thw": [], "lanes": [], "row": []}
        for seed in (10, 11, 12):
            trace = _drive(engine, seed, "high", 3, noise=True)
            for infos in trace["infos"]:
                for info in infos.values():
                    acc["speed"].append(info["speed_mps"])
                    if np.isfinite(info["thw_s"]):
                        acc["thw"].append(info["thw_s"])
            for m in trace["metrics"].values():
                acc["lanes"].append(m.lane_changes / m.duration_s)
                acc["row"].append(m.row_violations)
            acc["speed"].extend(trace["npc_speed"])
        samples[engine] = acc
    for key in ("speed", "thw", "lanes", "row"):
        a, b = samples["highway-env"][key], samples["vectorized"][key]
        assert len(a) > 0 and len(b) > 0, key
        assert ks_2samp(a, b).statistic <= 0.1, key


def test_render_draws_the_road_and_changes_with_time() -> None:
    env = parallel_env(
        density="medium", n_agents=2, seed=0, engine="vectorized", render_mode="rgb_array"
    )
    env.reset(seed=0)
    action = {"maneuver": 1, "control": np.array([0.0, 3.0], np.float32)}
    env.step(dict.fromkeys(env.agents, action))
    first = env.render()
    for _ in range(10):
        env.step(dict.fromkeys(env.agents, action))
    second = env.render()
    assert first is not None and second is not None
    assert first.shape == (200, 900, 3) and first.dtype == np.uint8
    assert first.std() > 10  # lanes, vehicles and boxes, not a blank frame
    assert np.abs(first.astype(int) - second.astype(int)).sum() > 0
    # the agents are drawn in the renderer's agent colour (green)
    assert np.any(np.all(first == np.array([50, 200, 0], np.uint8), axis=-1))
    env.close()


def test_vector_env_worlds_are_parallel_envs_with_shifted_seeds() -> None:
    """World b of vector_env(seed=s) follows parallel_env(engine="vectorized") reset with s + b."""
    venv = vector_env(num_worlds=3, n_agents=2, density="medium", seed=5, duration_s=2.0)
    obs, info = venv.reset()
    assert obs.shape == (3, 2, 9, 10) and obs.dtype == np.float32
    refs = [
        parallel_env(density="medium", n_agents=2, engine="vectorized", duration_s=2.0)
        for _ in range(3)
    ]
    ref_obs = [env.reset(seed=5 + b)[0] for b, env in enumerate(refs)]
    for b in range(3):
        for i, agent in enumerate(venv.agent_names):
            np.testing.assert_array_equal(obs[b, i], ref_obs[b][agent])
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(45):  # past the 20-step episodes: every world auto-resets
        maneuver = rng.integers(0, 3, (3, 2))
        control = rng.uniform(-1, 1, (3, 2, 2))
        obs, reward, terminated, truncated, info = venv.step(
            {"maneuver": maneuver, "control": control}
        )
        assert reward.shape == (3, 2) and info["thw_s"].shape == (3, 2)
        for b, env in enumerate(refs):
            live = list(env.agents)
            actions = {
                a: {"maneuver": int(maneuver[b, i]), "control": control[b, i]}
                for i, a in enumerate(venv.agent_names)
                if a in live
            }
            o, r, te, tr, _ = env.step(actions)
            for i, agent in enumerate(venv.agent_names):
                assert info["active"][b, i] == (agent in live), (step, b, agent)
                if agent not in live:
                    continue
                assert reward[b, i] == r[agent] and terminated[b, i] == te[agent]
                assert truncated[b, i] == tr[agent]
                final = info["final_obs"][b, i] if info["reset"][b] else obs[b, i]
                np.testing.assert_array_equal(final, o[agent])
            if not env.agents:
                assert info["reset"][b]
                resets += 1
                o, _ = env.reset()  # continues the world's generator, as the vector env does
                for i, agent in enumerate(venv.agent_names):
                    np.testing.assert_array_equal(obs[b, i], o[agent])
        assert len(info["episodes"]) == int((terminated | truncated).sum())
    assert resets >= 3


def test_vector_env_without_metrics_equals_the_full_path_minus_row_terms() -> None:
    """metrics=False: same observations, terminations, resets and SCE terms but r_d = 0."""
    kw = {"num_worlds": 4, "n_agents": 3, "density": "high", "seed": 3, "duration_s": 3.0}
    full, lean = vector_env(metrics=True, **kw), vector_env(metrics=False, **kw)
    obs_full, info_full = full.reset()
    obs_lean, info_lean = lean.reset()
    np.testing.assert_array_equal(obs_lean, obs_full)
    for key in (
        "thw_s",
        "ttc_s",
        "speed_mps",
        "lane_index",
        "lanes_count",
        "lane_width_m",
        "progress_m",
    ):
        np.testing.assert_array_equal(info_lean[key], info_full[key], err_msg=key)
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(70):
        actions = {
            "maneuver": rng.integers(0, 3, (4, 3)),
            "control": rng.uniform(-1, 1, (4, 3, 2)) * [0.1, 3.0],
        }
        o_f, r_f, te_f, tr_f, i_f = full.step(actions)
        o_l, r_l, te_l, tr_l, i_l = lean.step(actions)
        np.testing.assert_array_equal(o_l, o_f, err_msg=f"obs at {step}")
        np.testing.assert_allclose(r_l, r_f - i_f["r_d"], atol=1e-12, err_msg=f"reward at {step}")
        assert np.array_equal(te_l, te_f) and np.array_equal(tr_l, tr_f), step
        assert np.array_equal(i_l["reset"], i_f["reset"]) and np.array_equal(
            i_l["active"], i_f["active"]
        )
        np.testing.assert_array_equal(i_l["final_obs"], i_f["final_obs"])
        for key in (
            "thw_s",
            "ttc_s",
            "speed_mps",
            "lane_index",
            "target_lane_index",
            "lanes_count",
            "lane_width_m",
            "progress_m",
            "crashed",
            "offroad",
            "arrived",
            "r_v",
            "r_c",
            "r_s",
            "r_t",
        ):
            np.testing.assert_allclose(i_l[key], i_f[key], atol=1e-12, err_msg=f"{key} at {step}")
        assert not i_l["r_d"].any() and not i_l["row_violations"].any()
        resets += int(i_f["reset"].sum())
    assert resets >= 4  # 3 s episodes: every world went through auto-resets


@pytest.mark.parametrize("n_agents", [1, 3])
def test_torchrl_wrapper_check_env_specs_vectorized(n_agents: int) -> None:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    wrapped = PettingZooWrapper(
        parallel_env(density="medium", n_agents=n_agents, seed=0, engine="vectorized", **SHORT),
        done_on_any=False,
        use_mask=True,
        seed=0,
    )
    check_env_specs(wrapped, seed=0)
    assert wrapped.rollout(40, break_when_any_done=False).batch_size[0] == 40


def test_pickle_roundtrip_continues_identically_vectorized() -> None:
    import pickle

    a = parallel_env(density="medium", n_agents=2, seed=3, engine="vectorized", **SHORT)
    a.reset(seed=3)
    b = pickle.loads(pickle.dumps(a))
    action = {"maneuver": 1, "control": np.zeros(2, np.float32)}
    for _ in range(5):
        oa, ra, *_ = a.step(dict.fromkeys(a.agents, action))
        ob, rb, *_ = b.step(dict.fromkeys(b.agents, action))
        assert ra == rb
        for agent in oa:
            np.testing.assert_array_equal(oa[agent], ob[agent])


def test_vector_env_accepts_flat_actions_and_refuses_bad_ones() -> None:
    kw = {"num_worlds": 2, "n_agents": 2, "density": "low", "seed": 0, "duration_s": 1.0}
    a, b = vector_env(**kw), vector_env(**kw)
    a.reset()
    b.reset()
    control = np.array([[[0.1, 1.0], [0.0, -2.0]], [[-0.2, 0.5], [0.0, 0.0]]])
    maneuver = np.array([[0, 1], [2, 1]])
    flat = np.concatenate([maneuver[..., None].astype(float), control], axis=-1)
    out_a = a.step({"maneuver": maneuver, "control": control})
    out_b = b.step(flat)
    np.testing.assert_array_equal(out_a[0], out_b[0])
    np.testing.assert_array_equal(out_a[1], out_b[1])
    with pytest.raises(ValueError, match="maneuver"):
        a.step({"maneuver": np.full((2, 2), 3), "control": control})
    with pytest.raises(ValueError, match="finite"):
        a.step({"maneuver": maneuver, "control": np.full((2, 2, 2), np.nan)})
    with pytest.raises(ValueError, match="intention"):
        vector_env(metrics=False, **kw).set_intention_model(lambda snapshot: None)


def test_vector_env_batched_outputs_equal_the_per_world_path_exactly() -> None:
    """metrics=True takes all but the A_ROW layer from LeanOutputs: bit for bit the outputs of
    one WorldEpisode.after_step per world (the path kept for intention models)."""
    kw = {"num_worlds": 3, "n_agents": 2, "density": "high", "seed": 11, "duration_s": 3.0}
    batched, per_world = vector_env(**kw), vector_env(**kw)
    per_world.per_world = True  # WorldEpisode.after_step in every world
    batched.reset()
    per_world.reset()
    rng = np.random.default_rng(4)
    finished = 0
    for step in range(75):
        actions = {
            "maneuver": np.where(rng.uniform(size=(3, 2)) < 0.2, rng.integers(0, 3, (3, 2)), 1),
            "control": rng.uniform(-1, 1, (3, 2, 2)) * [0.1, 3.0],
        }
        out_b, out_p = batched.step(actions), per_world.step(actions)
        for a, b in zip(out_b[:4], out_p[:4], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {step}")
        info_b, info_p = out_b[4], out_p[4]
        assert info_b.keys() == info_p.keys()
        for key in info_b:
            if key == "episodes":
                assert info_b[key] == info_p[key], step
                finished += len(info_b[key])
            else:
                np.testing.assert_array_equal(info_b[key], info_p[key], err_msg=f"{key} {step}")
    assert finished >= 12  # 3 s episodes: every world reset a few times


def test_vector_env_reset_with_one_seed_per_world() -> None:
    venv = vector_env(num_worlds=3, n_agents=2, density="high")
    obs, _ = venv.reset(seeds=[5, 5, 9])
    assert np.array_equal(obs[0], obs[1])  # the same traffic seed, the same world
    assert not np.array_equal(obs[0], obs[2])
    single, _ = vector_env(num_worlds=1, n_agents=2, density="high", seed=9).reset()
    assert np.array_equal(obs[2], single[0])
    with pytest.raises(ValueError, match="2 seeds for 3 worlds"):
        venv.reset(seeds=[1, 2])
