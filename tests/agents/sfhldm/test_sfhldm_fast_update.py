"""The fast TD3 update (oneDNN products, split critic layer, tensor batches) is the same math.

Each check compares :class:`~socialrow.agents.sfhldm.td3.TD3`'s default update against the
straightforward formulation on one fixed batch: torchrl's stock ``TD3Loss`` (``lean=False``:
``vmap`` over the twin critics, ``nn.LSTM`` / ``nn.Linear`` modules, the actor loss on both
critics) plus the two actor-loss priors, and the plain module ``forward`` for the networks.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config, table_ii
from socialrow.agents.sfhldm.networks import Actor, Critic, fast_linear
from socialrow.agents.sfhldm.td3 import TD3

SMALL = NetworkConfig(observed_vehicles=2, history_length=3, lstm_hidden=8, hidden=32)
TABLE_II = table_ii("sf-hldm").network  # LSTM 64 over 8 observations of 107, MLP 128 × 128
TOL = {"rtol": 1e-5, "atol": 1e-5}


def _filled(net: NetworkConfig, policy_delay: int = 1, batch: int = 64, lean: bool = True) -> TD3:
    torch.manual_seed(0)
    config = TD3Config(
        steps=1000,
        batch_size=batch,
        policy_delay=policy_delay,
        tau=0.05,
        saturation_weight=1.0,
        control_l2_weight=0.1,
    )
    td3 = TD3(net, config, lean=lean)
    rng = np.random.default_rng(0)
    n, shape = 4 * batch, (4 * batch, net.history_length, net.observation_dim)
    td3.extend(
        rng.normal(size=shape),
        rng.uniform(-1, 1, (n, 5)),
        rng.normal(size=n),
        rng.normal(size=shape),
        rng.random(n) < 0.2,
        np.zeros(n, bool),
    )
    return td3


def _stock_twin(lean: TD3) -> TD3:
    """A ``lean=False`` TD3 in exactly ``lean``'s state (weights, targets, optimizers)."""
    stock = TD3(lean.network, lean.config, lean=False)
    buffer = io.BytesIO()
    torch.save(lean.state_dict(), buffer)
    buffer.seek(0)
    stock.load_state_dict(torch.load(buffer, weights_only=True))
    stock.buffer = lean.buffer
    return stock


def _assert_close_all(
    a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], atol: float = TOL["atol"]
) -> None:
    assert a.keys() == b.keys()
    for key in a:
        torch.testing.assert_close(
            a[key], b[key], rtol=TOL["rtol"], atol=atol, msg=lambda m, key=key: f"{key}: {m}"
        )


def _grads(params) -> dict[str, torch.Tensor]:
    return {str(k): v.grad.clone() for k, v in params.items(True, True)}


@pytest.mark.parametrize("net", [SMALL, TABLE_II], ids=["small", "table-ii"])
def test_critic_loss_and_gradients_equal_the_stock_td3_loss(net: NetworkConfig) -> None:
    lean = _filled(net, batch=32)
    lean.update()  # targets and online weights now differ
    stock = _stock_twin(lean)
    batch = lean.sample()
    losses, grads = [], []
    for td3 in (lean, stock):
        td3.critic_optimizer.zero_grad(set_to_none=True)
        torch.manual_seed(7)  # the same target-smoothing noise
        loss, _ = td3.loss.value_loss(batch.clone())
        loss.backward()
        losses.append(loss.detach())
        grads.append(_grads(td3.loss.qvalue_network_params))
    torch.testing.assert_close(losses[0], losses[1], **TOL)
    _assert_close_all(*grads)


@pytest.mark.parametrize("net", [SMALL, TABLE_II], ids=["small", "table-ii"])
def test_actor_loss_and_gradients_equal_the_stock_td3_loss_plus_priors(
    net: NetworkConfig,
) -> None:
    lean = _filled(net, batch=32)
    lean.update()
    stock = _stock_twin(lean)
    batch = lean.sample()
    cfg = lean.config
    losses, grads = [], []
    for td3 in (lean, stock):
        td3.actor_optimizer.zero_grad(set_to_none=True)
        td3.critic_optimizer.zero_grad(set_to_none=True)  # left over from the update
        loss, _ = td3.loss.actor_loss(batch.clone())
        if td3 is stock:  # the straightforward priors on the module's own pre-activations
            z = td3.actor.preactivation(batch.get("observation"))
            excess = (z.abs() - cfg.saturation_bound).clamp(min=0.0)
            loss = loss + cfg.saturation_weight * excess.square().sum(-1).mean()
            loss = loss + cfg.control_l2_weight * z[:, 3:].square().sum(-1).mean()
        loss.backward()
        losses.append(loss.detach())
        grads.append(_grads(td3.loss.actor_network_params))
        assert all(p.grad is None for p in td3.loss.qvalue_network_params.values(True, True))
    torch.testing.assert_close(losses[0], losses[1], **TOL)
    _assert_close_all(*grads)


@pytest.mark.parametrize("policy_delay", [1, 2])
def test_each_update_moves_every_weight_as_the_stock_update(policy_delay: int) -> None:
    """Three updates (Table II networks), each from the same state, batch and noise in both.

    The stock twin is re-synchronised before every update: Adam normalises its steps, so
    float-rounding differences in near-zero gradients would otherwise compound over updates.
    For the same reason a weight whose gradient is ≈ 0 may move by a visible fraction of the
    learning rate (1e-3) in one and not the other: weights are compared to 5 % of it (the
    gradients themselves agree to 1e-5, tests above).
    """
    lean = _filled(TABLE_II, policy_delay=policy_delay, batch=32)
    names = (
        "actor_network_params",
        "qvalue_network_params",
        "target_actor_network_params",
        "target_qvalue_network_params",
    )
    for _ in range(3):
        stock = _stock_twin(lean)
        batch = lean.sample()
        outs = []
        for td3 in (lean, stock):
            torch.manual_seed(3)
            outs.append(td3.update(batch.clone()))
        assert outs[0].keys() == outs[1].keys()
        for key in outs[0]:
            assert outs[0][key] == pytest.approx(outs[1][key], rel=1e-5, abs=1e-6), key
        for name in names:
            a = {str(k): v.detach() for k, v in getattr(lean.loss, name).items(True, True)}
            b = {str(k): v.detach() for k, v in getattr(stock.loss, name).items(True, True)}
            _assert_close_all(a, b, atol=5e-5)


def test_sampled_tensors_are_the_sampled_batch() -> None:
    td3 = _filled(SMALL)
    state = td3.sample_generator.get_state()
    batch = td3.sample()
    td3.sample_generator.set_state(state)
    tensors = td3.sample_tensors()
    assert torch.equal(tensors.observation, batch["observation"])
    assert torch.equal(tensors.action, batch["action"])
    assert torch.equal(tensors.next_observation, batch["next", "observation"])
    assert torch.equal(tensors.reward, batch["next", "reward"])
    assert torch.equal(tensors.terminated, batch["next", "terminated"])


def test_fast_networks_equal_the_modules_forward() -> None:
    torch.manual_seed(0)
    actor, critics = Actor(TABLE_II), [Critic(TABLE_II) for _ in range(2)]
    history = torch.randn(16, TABLE_II.history_length, TABLE_II.observation_dim)
    action = torch.rand(16, 5) * 2 - 1
    with torch.no_grad():
        params = dict(actor.named_parameters())
        torch.testing.assert_close(
            actor.preactivation_with(params, history), actor.preactivation(history), **TOL
        )
        stacked = torch.func.stack_module_state(critics)[0]
        from tensordict import TensorDict

        nested = TensorDict(stacked, batch_size=[2]).unflatten_keys(".")
        expected = torch.stack([c(history, action).squeeze(-1) for c in critics])
        torch.testing.assert_close(critics[0].stacked(nested, history, action), expected, **TOL)
        part = critics[0].history_part(nested, history)
        torch.testing.assert_close(critics[0].stacked_split(nested, part, action), expected, **TOL)


def test_fast_linear_values_and_gradients_equal_f_linear() -> None:
    torch.manual_seed(0)
    wide = torch.randn(64, 300)
    for x, weight in (
        (torch.randn(64, 100), torch.randn(128, 100)),
        (wide[:, 100:228], torch.randn(32, 128)),  # a column slice: copied, not slow-pathed
        (torch.randn(64, 128), wide[:32, :128]),
    ):
        bias = torch.randn(weight.shape[0])
        outs = []
        for fn in (fast_linear, F.linear):
            leaves = [t.detach().clone().requires_grad_() for t in (x, weight, bias)]
            y = fn(*leaves)
            (y * torch.linspace(-1, 1, y.numel()).view_as(y)).sum().backward()
            outs.append([y.detach(), *(leaf.grad for leaf in leaves)])
        for a, b in zip(*outs, strict=True):
            torch.testing.assert_close(a, b, **TOL)


def test_critic_loss_decreases_and_the_actor_improves_in_a_tiny_run() -> None:
    """Rewards a fixed function of the action, no bootstrap: the critic fits, the actor climbs."""
    torch.manual_seed(0)
    net = SMALL
    config = TD3Config(steps=512, batch_size=64, policy_delay=2, learning_starts=0)
    td3 = TD3(net, config)
    rng = np.random.default_rng(1)
    n, shape = 512, (512, net.history_length, net.observation_dim)
    action = rng.uniform(-1, 1, (n, 5))
    reward = -10.0 * np.square(action[:, 3] - 0.5)  # best heading offset: +0.5 (policy units)
    observation = rng.normal(size=shape)
    td3.extend(
        observation, action, reward, rng.normal(size=shape), np.ones(n, bool), np.zeros(n, bool)
    )

    def regret() -> float:
        return float(np.mean(np.square(td3.act(observation)[:, 3] - 0.5)))

    before = regret()
    critic = [td3.update()["loss_qvalue"] for _ in range(400)]
    assert np.mean(critic[-40:]) < 0.5 * np.mean(critic[:40])
    assert regret() < 0.5 * before


def test_without_onednn_the_same_losses_come_from_f_linear(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the torch build lacks oneDNN's linear, the losses fall back to ``F.linear``."""
    from socialrow.agents.sfhldm import networks

    lean = _filled(SMALL, batch=32)
    batch = lean.sample()
    results = []
    for available in (True, False):
        monkeypatch.setattr(networks, "_ONEDNN", available)
        torch.manual_seed(7)
        loss, _ = lean.loss.value_loss(batch.clone())
        actor_loss, _ = lean.loss.actor_loss(batch.clone())
        results.append(torch.stack([loss.detach(), actor_loss.detach()]))
    torch.testing.assert_close(results[0], results[1], **TOL)
