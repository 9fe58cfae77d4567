"""SF-HLDM's defences against tanh saturation: the actor-loss penalty and scaled GA mutation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from evotorch.operators import GaussianMutation

from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config
from socialrow.agents.sfhldm.ga import ActorProblem, genome_scale
from socialrow.agents.sfhldm.networks import Actor, saturation_penalty
from socialrow.agents.sfhldm.td3 import TD3

NET = NetworkConfig(observed_vehicles=2, history_length=3, lstm_hidden=8, hidden=16)


def _saturated_td3(weight: float, lean: bool = True) -> TD3:
    """A TD3 whose actor outputs sit deep in tanh's flat tails (|z| ≈ 6), buffer filled."""
    torch.manual_seed(0)
    config = TD3Config(
        steps=1000,
        batch_size=32,
        policy_delay=1,
        actor_lr=3e-3,
        saturation_weight=weight,
        control_l2_weight=0.0,
    )
    td3 = TD3(NET, config, lean=lean)
    with torch.no_grad():  # what the GA handed over: a huge output bias of alternating sign
        td3.actor.head[-1].bias.copy_(torch.tensor([6.0, -6.0, 6.0, -6.0, 6.0]))
    rng = np.random.default_rng(0)
    n, shape = 256, (256, NET.history_length, NET.observation_dim)
    td3.extend(
        rng.normal(size=shape),
        rng.uniform(-1, 1, (n, 5)),
        rng.normal(size=n),
        rng.normal(size=shape),
        np.zeros(n, bool),
        np.zeros(n, bool),
    )
    return td3


def _mean_abs_z(td3: TD3) -> float:
    with torch.no_grad():
        return float(td3.actor.preactivation(td3.buffer[:256]["observation"]).abs().mean())


def test_penalty_is_zero_inside_the_bound_and_grows_outside() -> None:
    z = torch.tensor([[0.5, -1.9, 2.0, 0.0, 1.0]])
    assert float(saturation_penalty(z, 2.0)) == 0.0
    z = torch.tensor([[3.0, -4.0, 0.0, 0.0, 0.0]])
    assert float(saturation_penalty(z, 2.0)) == pytest.approx(1.0 + 4.0)


@pytest.mark.parametrize("lean", [True, False])
def test_actor_leaves_saturation_with_the_penalty_only(lean: bool) -> None:
    """300 actor steps: with the penalty |z| falls toward tanh's range; without it, stays ≈ 6."""
    results = {}
    for weight in (0.0, 1.0):
        td3 = _saturated_td3(weight, lean=lean)
        before = _mean_abs_z(td3)
        for _ in range(300):
            td3.update()
        results[weight] = (before, _mean_abs_z(td3))
    (before0, after0), (before1, after1) = results[0.0], results[1.0]
    assert before0 == pytest.approx(before1) and before0 > 5.0
    assert after0 > 5.0  # plain TD3: tanh's vanishing gradient keeps it saturated
    assert after1 < 3.0  # the penalty's gradient brings it back toward the bound of 2


def test_penalty_leaves_an_unsaturated_actor_loss_unchanged() -> None:
    """A fresh actor (|z| ≪ 2): the penalised actor loss equals plain −Q."""
    losses = []
    for weight in (0.0, 1.0):
        td3 = _saturated_td3(weight)
        with torch.no_grad():
            td3.actor.head[-1].bias.zero_()
        batch = td3.buffer[:64]
        losses.append(float(td3.loss.actor_loss(batch)[0].detach()))
    assert losses[0] == losses[1]


def test_genome_scale_is_each_layers_init_bound() -> None:
    actor = Actor(NetworkConfig())  # LSTM(90 → 64), Linear 64 → 128 → 128 → 5
    scale = genome_scale(actor)
    assert scale.numel() == sum(p.numel() for p in actor.parameters())
    assert set(torch.unique(scale).tolist()) == pytest.approx(
        sorted({1 / 64**0.5, 1 / 128**0.5}), rel=1e-6
    )
    # default init lies within ±scale gene by gene
    vector = torch.nn.utils.parameters_to_vector(actor.parameters()).detach()
    assert torch.all(vector.abs() <= scale + 1e-7)


def _mutation_size(scaling: str) -> dict[str, float]:
    """Mean |Δw| / init bound per layer after one Table II mutation of 8 fresh actors."""
    net = NetworkConfig()
    problem = ActorProblem(lambda: Actor(net), lambda actor: 0.0, seed=0, scaling=scaling)
    mutation = GaussianMutation(problem, stdev=0.1, mutation_probability=0.05)
    batch = problem.generate_batch(8)
    before = batch.values.clone()
    after = mutation(batch).values
    actor = Actor(net)
    out = {}
    for name, genomes in (("before", before), ("after", after)):
        weights = []
        for g in genomes:
            problem.load_genome(actor, g)
            weights.append(actor.head[-1].weight.detach().clone())
        out[name] = torch.stack(weights)
    changed = out["after"] != out["before"]
    bound = 1 / 128**0.5
    delta = (out["after"] - out["before"]).abs()[changed]
    fraction = float(changed.float().mean())
    return {"relative_change": float(delta.mean()) / bound, "fraction": fraction}


def test_layer_scaled_mutation_perturbs_the_output_layer_relative_to_its_scale() -> None:
    """Table II's N(0, 0.1) on 5 % of the genes: ~8 % of a weight's range scaled, ~90 % raw."""
    scaled, raw = _mutation_size("layer"), _mutation_size("absolute")
    assert 0.02 < scaled["fraction"] < 0.08 and 0.02 < raw["fraction"] < 0.08
    assert scaled["relative_change"] == pytest.approx(0.1 * (2 / np.pi) ** 0.5, rel=0.25)
    assert raw["relative_change"] > 0.7  # a raw mutation is as big as the init range


def test_control_prior_pulls_offset_and_acceleration_toward_zero() -> None:
    """The L2 prior moves only the continuous components' pre-activations toward 0."""
    from socialrow.agents.sfhldm.networks import control_l2

    z = torch.tensor([[3.0, 1.0, -2.0, 0.5, -1.5]])
    assert float(control_l2(z)) == pytest.approx(0.25 + 2.25)
    torch.manual_seed(0)
    config = TD3Config(
        steps=1000, batch_size=32, policy_delay=1, actor_lr=3e-3, control_l2_weight=1.0
    )
    td3 = TD3(NET, config)
    with torch.no_grad():
        td3.actor.head[-1].bias.copy_(torch.tensor([0.0, 0.0, 0.0, 1.5, -1.5]))
    td3_filled = _saturated_td3(0.0)
    td3.buffer = td3_filled.buffer
    obs = td3.buffer[:256]["observation"]
    with torch.no_grad():
        before = td3.actor.preactivation(obs)[:, 3:].abs().mean()
    for _ in range(100):
        td3.update()
    with torch.no_grad():
        after = td3.actor.preactivation(obs)[:, 3:].abs().mean()
    assert before > 1.0 and after < 0.5 * before
