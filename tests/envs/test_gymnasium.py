"""The single-ego gymnasium envs ``socialrow/<scenario>-v0``: registration, checker, mapping."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from importlib.metadata import entry_points

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from socialrow.envs import SCENARIOS, SocialRowEnv, flat_to_action, register_envs
from socialrow.envs.gymnasium_env import ACTION_KINDS, FLAT_ACTION_SPACE, env_id
from socialrow.envs.highway import INFO_KEYS
from socialrow.metrics.recorder import EpisodeMetrics

IDS = [env_id(scenario) for scenario in SCENARIOS]
SHORT = {"duration_s": 2.0}  # 20 steps: enough to reach the truncation quickly


def test_every_scenario_is_registered() -> None:
    registered = sorted(i for i in gymnasium.registry if i.startswith("socialrow/"))
    assert registered == sorted(IDS)
    register_envs()  # idempotent: a second call neither raises nor re-registers
    assert sorted(i for i in gymnasium.registry if i.startswith("socialrow/")) == registered
    for i in IDS:
        assert gymnasium.spec(i).max_episode_steps is None  # the env truncates itself


@pytest.mark.parametrize("action", ACTION_KINDS)
@pytest.mark.parametrize("gym_id", IDS)
def test_check_env(gym_id: str, action: str) -> None:
    env = gymnasium.make(gym_id, action=action, render_mode="rgb_array", **SHORT)
    check_env(env.unwrapped, skip_render_check=False)
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.dtype == np.uint8
    env.close()


def test_check_env_vectorized_engine() -> None:
    env = gymnasium.make(IDS[0], action="flat", engine="vectorized", **SHORT)
    check_env(env.unwrapped)


def test_action_spaces() -> None:
    hierarchical = gymnasium.make(IDS[0])
    assert isinstance(hierarchical.action_space, gymnasium.spaces.Dict)
    assert set(hierarchical.action_space.spaces) == {"maneuver", "control"}
    flat = gymnasium.make(IDS[0], action="flat")
    assert flat.action_space == FLAT_ACTION_SPACE
    assert flat.observation_space == hierarchical.observation_space


def _rollout(env: gymnasium.Env, seed: int, steps: int) -> list:
    env.action_space.seed(seed)
    observation, info = env.reset(seed=seed)
    out = [(observation, info)]
    for _ in range(steps):
        step = env.step(env.action_space.sample())
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def _assert_same(a: object, b: object) -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for key in a:
            _assert_same(a[key], b[key])
    elif isinstance(a, tuple | list):
        assert isinstance(b, tuple | list) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("action", ACTION_KINDS)
def test_same_seed_same_trajectory(action: str) -> None:
    first = _rollout(gymnasium.make(IDS[0], action=action, **SHORT), seed=3, steps=40)
    second = _rollout(gymnasium.make(IDS[0], action=action, **SHORT), seed=3, steps=40)
    _assert_same(first, second)
    other = _rollout(gymnasium.make(IDS[0], action=action, **SHORT), seed=4, steps=40)
    assert not np.array_equal(first[0][0], other[0][0])


@pytest.mark.parametrize(
    ("first", "maneuver"),
    [(-1.0, 0), (-0.34, 0), (-1 / 3, 1), (0.0, 1), (1 / 3, 1), (0.34, 2), (1.0, 2), (-7.0, 0)],
)
def test_flat_maneuver_by_thirds(first: float, maneuver: int) -> None:
    assert flat_to_action(np.array([first, 0.0, 0.0]))["maneuver"] == maneuver


def test_flat_control_scaling_and_bounds() -> None:
    action = flat_to_action(np.array([0.0, 0.5, -0.4], np.float32))
    np.testing.assert_allclose(action["control"], [0.25, -2.0], rtol=1e-6)
    assert action["control"].dtype == np.float32
    clipped = flat_to_action(np.array([0.0, 3.0, -9.0]))  # clipped to [-1, 1] first
    np.testing.assert_allclose(clipped["control"], [0.5, -5.0])
    lows = flat_to_action(FLAT_ACTION_SPACE.low)
    highs = flat_to_action(FLAT_ACTION_SPACE.high)
    assert (lows["maneuver"], highs["maneuver"]) == (0, 2)
    np.testing.assert_allclose(lows["control"], [-0.5, -5.0])
    np.testing.assert_allclose(highs["control"], [0.5, 5.0])
    for bad in (np.array([np.nan, 0.0, 0.0]), np.zeros(2)):
        with pytest.raises(ValueError, match="3 finite numbers"):
            flat_to_action(bad)


def test_flat_env_steps_as_the_mapped_hierarchical_action() -> None:
    flat = gymnasium.make(IDS[0], action="flat", **SHORT)
    hierarchical = gymnasium.make(IDS[0], **SHORT)
    flat.reset(seed=5)
    hierarchical.reset(seed=5)
    for value in ([0.9, 0.2, -0.4], [-0.1, -0.6, 1.0], [-0.8, 0.0, 0.3]):
        mapped = flat_to_action(np.array(value))
        _assert_same(flat.step(np.array(value, np.float32)), hierarchical.step(mapped))


def test_infos_carry_the_metrics_and_episode_summary() -> None:
    env = gymnasium.make(IDS[0], action="flat", lanes_count=3, **SHORT)
    _, info = env.reset(seed=0)
    assert set(INFO_KEYS) <= set(info) and info["lanes_count"] == 3
    assert np.asarray(info["arow_box"]).shape == (4, 2)
    keep = np.array([0.0, 0.0, 0.0], np.float32)
    steps = 0
    while True:
        _, reward, terminated, truncated, info = env.step(keep)
        steps += 1
        assert isinstance(reward, float)
        if terminated or truncated:
            break
        assert "episode_metrics" not in info
    assert truncated and not terminated and steps == 20  # 2 s at 10 Hz, no TimeLimit
    fields = [f.name for f in dataclasses.fields(EpisodeMetrics)]
    assert list(info["episode_metrics"]) == fields
    assert info["episode_metrics"]["row_violations"] == info["row_violations"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(keep)


def test_bad_keywords() -> None:
    with pytest.raises(ValueError, match="unknown action"):
        SocialRowEnv(action="discrete")
    with pytest.raises(TypeError, match="n_agents"):
        gymnasium.make(IDS[0], n_agents=2)
    with pytest.raises(TypeError, match="lane_count"):
        gymnasium.make(IDS[0], lane_count=3)


def test_module_prefix_registers_in_a_fresh_interpreter() -> None:
    code = (
        "import gymnasium, sys\n"
        "assert 'socialrow/highway-v0' not in gymnasium.registry\n"
        "env = gymnasium.make('socialrow.envs:socialrow/highway-v0', action='flat')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(type(env.unwrapped).__name__, obs.shape, 'row_violations' in info)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["SocialRowEnv", "(9,", "10)", "True"]


def test_gymnasium_entry_point_names_register_envs() -> None:
    found = {ep.name: ep for ep in entry_points(group="gymnasium.envs")}
    assert "socialrow" in found, "reinstall the package: pip install -e . --no-deps"
    assert found["socialrow"].load() is register_envs
