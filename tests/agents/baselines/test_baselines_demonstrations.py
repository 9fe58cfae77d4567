"""Demonstrations come from the ``idm`` rule agent, discretised."""

from __future__ import annotations

import pytest
import torch

from socialrow.agents import load
from socialrow.agents.baselines.actions import ACTIONS
from socialrow.agents.baselines.demonstrations import (
    DEMO_STREAM,
    collect_demonstrations,
    stream_seed,
)
from socialrow.agents.features import flatten_observation, network_inputs
from socialrow.envs import parallel_env

ENV = {"density": "high", "duration_s": 2.0}


def test_demonstrations_are_the_discretised_idm_actions_on_the_same_observations() -> None:
    demos = collect_demonstrations(30, seed=3, gamma=0.9, n_step=3, **ENV)  # two episodes
    assert demos.batch_size == torch.Size([30])
    assert demos["demo"].all()
    env = parallel_env(n_agents=1, **ENV)
    k = 0
    for episode in range(2):
        seed = stream_seed(3, DEMO_STREAM, episode)
        idm = load("idm")
        idm.reset(seed=seed)
        observations, infos = env.reset(seed=seed)
        while env.agents and k < 30:
            obs = observations["vehicle_0"]
            torch.testing.assert_close(demos["observation"][k], flatten_observation(obs))
            expected = ACTIONS.encode(idm.act(obs, infos["vehicle_0"]))
            assert int(demos["action"][k]) == expected, f"transition {k}"
            observations, rewards, _, _, infos = env.step({"vehicle_0": ACTIONS.decode(expected)})
            assert float(demos["next", "reward"][k]) == pytest.approx(
                rewards["vehicle_0"], rel=1e-6
            )
            torch.testing.assert_close(
                demos["next", "observation"][k], flatten_observation(observations["vehicle_0"])
            )
            k += 1
    assert k == 30
    # the first episode ends (2 s = 20 steps) at index 19; the n-step view stops there
    assert demos["next", "done"].squeeze(-1).nonzero().flatten().tolist() == [19, 29]
    assert demos["n_step", "steps"].squeeze(-1)[17:21].tolist() == [3, 2, 1, 3]
    # the demonstrator does more than one thing in dense traffic
    assert len(set(demos["action"].tolist())) > 1


def test_held_decisions_sum_the_rewards_of_their_steps() -> None:
    """With ``decision_steps`` = 3 a transition spans three env steps under one action."""
    demos = collect_demonstrations(
        8, seed=5, gamma=0.9, decision_steps=3, features="lanes", **ENV
    )  # 2 s = 20 steps: 7 decisions (the last one cut short by the episode end), then one more
    env = parallel_env(n_agents=1, **ENV)
    seed = stream_seed(5, DEMO_STREAM, 0)
    idm = load("idm")
    idm.reset(seed=seed)
    observations, infos = env.reset(seed=seed)
    for k in range(7):
        obs = observations["vehicle_0"]
        torch.testing.assert_close(demos["observation"][k], network_inputs(obs, "lanes"))
        expected = ACTIONS.encode(idm.act(obs, infos["vehicle_0"]))
        assert int(demos["action"][k]) == expected
        total = 0.0
        for j in range(3):
            if j:
                idm.act(observations["vehicle_0"], infos["vehicle_0"])
            observations, rewards, _, _, infos = env.step({"vehicle_0": ACTIONS.decode(expected)})
            total += rewards["vehicle_0"]
            if not env.agents:
                break
        assert float(demos["next", "reward"][k]) == pytest.approx(total, rel=1e-6)
    assert not env.agents  # 20 steps = 6 full decisions and one of 2 steps
    assert demos["next", "done"].squeeze(-1).nonzero().flatten().tolist() == [6, 7]
