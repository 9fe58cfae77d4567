"""The hierarchical action vector: bounds, decoding, and the maneuver's effect in the env."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from socialrow.agents.sfhldm.agent import SFHLDMAgent
from socialrow.agents.sfhldm.config import NetworkConfig
from socialrow.agents.sfhldm.networks import ACTION_DIM, Actor, Critic, decode_action
from socialrow.envs import parallel_env


@pytest.mark.parametrize("lstm_hidden", [0, 16])
def test_actor_output_and_decoded_action_respect_the_bounds(lstm_hidden: int) -> None:
    config = NetworkConfig(history_length=4, lstm_hidden=lstm_hidden, hidden=32)
    torch.manual_seed(0)
    actor = Actor(config)
    with torch.no_grad():  # saturate the output layer so the bounds are actually reached
        actor.head[-1].weight.mul_(1e3)
    history = 100.0 * torch.randn(512, 4, config.observation_dim)
    action = actor(history)
    assert action.shape == (512, ACTION_DIM)
    assert action.abs().max() <= 1.0
    maneuver, control = decode_action(action)
    assert set(maneuver.tolist()) <= {0, 1, 2} and len(set(maneuver.tolist())) > 1
    assert control[:, 0].abs().max() <= 0.5 and control[:, 1].abs().max() <= 5.0
    assert control[:, 0].abs().max() > 0.45 and control[:, 1].abs().max() > 4.5
    q = Critic(config)(history, action)
    assert q.shape == (512, 1)


def test_decode_clips_out_of_range_vectors_and_scales_controls() -> None:
    maneuver, control = decode_action(torch.tensor([[0.1, 0.9, -0.3, 3.0, -0.4]]))
    assert maneuver.tolist() == [1]
    assert control[0].tolist() == pytest.approx([0.5, -2.0])


def _agent_choosing(maneuver: int) -> SFHLDMAgent:
    """An SF-HLDM agent whose actor always outputs scores preferring ``maneuver``."""
    config = NetworkConfig(history_length=2, lstm_hidden=8, hidden=16)
    actor = Actor(config)
    with torch.no_grad():
        last = actor.head[-1]
        last.weight.zero_()
        last.bias.zero_()
        last.bias[maneuver] = 1.0
    checkpoint = {
        "agent": "sf-hldm",
        "state_dict": actor.state_dict(),
        "config": {"variant": "sf-hldm", "network": vars(config).copy()},
    }
    return SFHLDMAgent.from_checkpoint(checkpoint)


@pytest.mark.parametrize("maneuver", [0, 1, 2])
def test_maneuver_argmax_sets_the_target_lane_in_the_env(maneuver: int) -> None:
    env = parallel_env(density="low", n_agents=1, seed=0, duration_s=5.0)
    # find a start in a middle lane, so that both neighbours exist
    for seed in range(50):
        observations, infos = env.reset(seed=seed)
        if 0 < infos["vehicle_0"]["lane_index"] < infos["vehicle_0"]["lanes_count"] - 1:
            break
    lane = infos["vehicle_0"]["lane_index"]
    agent = _agent_choosing(maneuver)
    agent.reset(seed)
    action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
    assert action["maneuver"] == maneuver
    assert np.all(action["control"] == 0.0)
    _, _, _, _, infos = env.step({"vehicle_0": action})
    expected = {0: lane - 1, 1: lane, 2: lane + 1}[maneuver]
    assert infos["vehicle_0"]["target_lane_index"] == expected


@pytest.mark.parametrize("name", ["SFHLDMAgent", "SFHLDMSAgent", "SFHLDMEAgent"])
def test_shipped_checkpoints_load_without_arguments_and_drive(name: str) -> None:
    from socialrow.agents import Agent
    from socialrow.agents.sfhldm import agent as module

    agent = getattr(module, name)()
    assert isinstance(agent, Agent)
    assert agent.variant == agent.default_checkpoint.removesuffix(".pt")
    env = parallel_env(density="medium", n_agents=1, seed=0, duration_s=2.0)
    observations, infos = env.reset(seed=0)
    agent.reset(0)
    while env.agents:
        action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
        assert action["maneuver"] in (0, 1, 2)
        assert abs(action["control"][0]) <= 0.5 and abs(action["control"][1]) <= 5.0
        observations, _, _, _, infos = env.step({"vehicle_0": action})
