"""The natively batched torchrl env: specs, auto-reset against ``vector_env``, the example."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import check_env_specs

from socialrow.envs import SocialRowTorchEnv, torchrl_env, vector_env
from socialrow.envs.torchrl_batched import DEFAULT_INFO_KEYS, NUMERIC_INFO_KEYS

SHORT: dict[str, Any] = {"duration_s": 1.0}
"""10-step episodes: worlds end (and auto-reset) within a short rollout."""

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "torchrl_collect.py"


@pytest.mark.parametrize("num_worlds", [1, 8])
@pytest.mark.parametrize("n_agents", [1, 4])
def test_check_env_specs(n_agents: int, num_worlds: int) -> None:
    env = torchrl_env(num_worlds=num_worlds, n_agents=n_agents, seed=0, **SHORT)
    check_env_specs(env, seed=0)
    rollout = env.rollout(25, break_when_any_done=False)  # past the 10-step duration
    assert rollout.batch_size == (num_worlds, 25)
    group = rollout["next", "agents"]
    assert group["done"].shape == (num_worlds, 25, n_agents, 1)
    assert group["terminated"].shape == group["truncated"].shape == group["done"].shape
    assert group["reward"].shape == (num_worlds, 25, n_agents, 1)
    assert group["mask"].shape == (num_worlds, 25, n_agents)
    assert group["observation"].shape == (num_worlds, 25, n_agents, 9, 10)
    assert rollout["next", "done"].shape == (num_worlds, 25, 1)
    assert rollout["next", "done"].any()  # every world was truncated at least once
    for level in (rollout["next"], group):
        assert torch.equal(level["done"], level["terminated"] | level["truncated"])


@pytest.mark.parametrize("info_keys", [(), NUMERIC_INFO_KEYS])
def test_check_env_specs_with_other_info_keys(info_keys: tuple[str, ...]) -> None:
    env = torchrl_env(num_worlds=2, n_agents=2, seed=0, info_keys=info_keys, **SHORT)
    check_env_specs(env, seed=0)
    info = env.rollout(3).get(("next", "agents", "info"), None)
    assert (info is None) == (not info_keys)
    assert info is None or set(info.keys()) == set(info_keys)


def test_unknown_info_key_raises() -> None:
    with pytest.raises(ValueError, match="arow_box"):
        torchrl_env(num_worlds=1, info_keys=("arow_box",))


def _actions(rng: np.random.Generator, b: int, a: int) -> tuple[np.ndarray, np.ndarray]:
    maneuver = rng.integers(0, 3, (b, a))
    control = np.stack(
        [rng.uniform(-0.5, 0.5, (b, a)), rng.uniform(-5.0, 5.0, (b, a))], axis=-1
    ).astype(np.float32)
    control[0, 1, 0] = 0.5  # world 0's second agent steers off the road before the others end
    return maneuver, control


def test_rollout_matches_vector_env_across_auto_resets() -> None:
    b, a, steps = 3, 2, 32
    env = torchrl_env(num_worlds=b, n_agents=a, seed=5, **SHORT)
    venv = vector_env(num_worlds=b, n_agents=a, seed=5, **SHORT)
    td = env.reset()
    obs, _ = venv.reset()
    np.testing.assert_array_equal(td["agents", "observation"].numpy(), obs)
    rng = np.random.default_rng(0)
    finished = np.zeros((b, a), dtype=bool)  # agents done since their world's last reset
    saw_reset = saw_agent_alone_done = False
    for _ in range(steps):
        maneuver, control = _actions(rng, b, a)
        acting = td["agents", "mask"].clone()  # the agents this transition is valid for
        assert torch.equal(acting, torch.from_numpy(~finished))
        td["agents", "action"] = TensorDict(
            {"maneuver": torch.from_numpy(maneuver), "control": torch.from_numpy(control)},
            batch_size=(b, a),
        )
        stepped, td = env.step_and_maybe_reset(td)
        obs, reward, terminated, truncated, info = venv.step(
            {"maneuver": maneuver, "control": control.astype(np.float64)}
        )
        finished |= terminated | truncated
        reset = info["reset"]
        nxt = stepped["next"]
        # the step's transition ends in the old episode's last observation ...
        last = np.where(reset[:, None, None, None], info["final_obs"], obs)
        np.testing.assert_array_equal(nxt["agents", "observation"].numpy(), last)
        np.testing.assert_array_equal(
            nxt["agents", "reward"].numpy()[..., 0], reward.astype(np.float32)
        )
        np.testing.assert_array_equal(nxt["agents", "done"].numpy()[..., 0], finished)
        np.testing.assert_array_equal(nxt["agents", "mask"].numpy(), ~finished)
        np.testing.assert_array_equal(nxt["done"].numpy()[:, 0], finished.all(axis=1))
        np.testing.assert_array_equal(nxt["done"].numpy()[:, 0], reset)
        for key in DEFAULT_INFO_KEYS:
            np.testing.assert_array_equal(
                nxt["agents", "info", key].numpy(), info[key].astype(np.float32)
            )
        # ... and the next one starts from the fresh episode's first observation
        np.testing.assert_array_equal(td["agents", "observation"].numpy(), obs)
        assert not td["done"][torch.from_numpy(reset)].any()
        if reset.any():
            saw_reset = True
            assert not np.array_equal(obs[reset], info["final_obs"][reset])
            finished[reset] = False
        if (finished.any(axis=1) & ~finished.all(axis=1)).any():
            saw_agent_alone_done = True
            assert (nxt["agents", "reward"][~acting] == 0).all()
            assert nxt["agents", "done"][~acting].all()
    assert saw_reset and saw_agent_alone_done


def test_partial_reset_mid_episode_raises() -> None:
    env = torchrl_env(num_worlds=2, n_agents=1, seed=0, **SHORT)
    td = env.rand_step(env.reset())
    mask = torch.tensor([[True], [False]])
    with pytest.raises(ValueError, match="just ended"):
        env.reset(TensorDict({"_reset": mask}, batch_size=(2,)))
    full = env.reset(TensorDict({"_reset": torch.ones(2, 1, dtype=torch.bool)}, batch_size=(2,)))
    assert not full["done"].any()
    assert td["next", "agents", "observation"].shape == (2, 1, 9, 10)


def test_seeding_is_deterministic_and_later_full_resets_differ() -> None:
    def first_two_resets(seed: int) -> tuple[TensorDictBase, TensorDictBase]:
        env: SocialRowTorchEnv = torchrl_env(num_worlds=2, n_agents=1, **SHORT)
        env.set_seed(seed)
        return env.reset(), env.reset()

    a0, a1 = first_two_resets(3)
    b0, _ = first_two_resets(3)
    c0, _ = first_two_resets(4)
    obs = vector_env(num_worlds=2, n_agents=1, seed=3, **SHORT).reset()[0]
    np.testing.assert_array_equal(a0["agents", "observation"].numpy(), obs)
    assert torch.equal(a0["agents", "observation"], b0["agents", "observation"])
    assert not torch.equal(a0["agents", "observation"], a1["agents", "observation"])
    assert not torch.equal(a0["agents", "observation"], c0["agents", "observation"])


def test_collect_example_runs() -> None:
    spec = importlib.util.spec_from_file_location("torchrl_collect", EXAMPLE)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.main(
        [
            "--num-worlds",
            "2",
            "--frames-per-batch",
            "24",
            "--total-frames",
            "48",
            "--duration-s",
            "1",
        ]
    )
    assert len(rows) == 2
    assert all(np.isfinite(r["mean_reward"]) and r["row_violations"] >= 0 for r in rows)
