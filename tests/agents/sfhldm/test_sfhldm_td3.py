"""One TD3 update through torchrl's TD3Loss and SoftUpdate."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config
from socialrow.agents.sfhldm.td3 import TD3

NET = NetworkConfig(observed_vehicles=2, history_length=3, lstm_hidden=8, hidden=16)


def _filled(policy_delay: int, tau: float = 0.05) -> TD3:
    torch.manual_seed(0)
    config = TD3Config(steps=100, batch_size=16, policy_delay=policy_delay, tau=tau)
    td3 = TD3(NET, config)
    rng = np.random.default_rng(0)
    n, shape = 64, (64, NET.history_length, NET.observation_dim)
    td3.extend(
        rng.normal(size=shape),
        rng.uniform(-1, 1, (n, 5)),
        rng.normal(size=n),
        rng.normal(size=shape),
        rng.random(n) < 0.2,
        np.zeros(n, bool),
    )
    return td3


def _snapshot(params) -> dict:
    return {k: v.detach().clone() for k, v in params.items(True, True)}


def test_one_update_moves_online_weights_and_targets_by_exactly_tau() -> None:
    td3 = _filled(policy_delay=1, tau=0.05)
    loss = td3.loss
    actor0, critic0 = _snapshot(loss.actor_network_params), _snapshot(loss.qvalue_network_params)
    target_actor0 = _snapshot(loss.target_actor_network_params)
    target_critic0 = _snapshot(loss.target_qvalue_network_params)
    out = td3.update()
    assert set(out) == {"loss_qvalue", "loss_actor"}
    actor1, critic1 = _snapshot(loss.actor_network_params), _snapshot(loss.qvalue_network_params)
    assert any(not torch.equal(actor0[k], actor1[k]) for k in actor0)
    for k in critic0:  # both critics (dim 0 of the stacked parameters) learn
        for i in range(2):
            if k[-1] == "weight":
                assert not torch.equal(critic0[k][i], critic1[k][i]), (k, i)
    for before, online, now in (
        (target_actor0, actor1, _snapshot(loss.target_actor_network_params)),
        (target_critic0, critic1, _snapshot(loss.target_qvalue_network_params)),
    ):
        for k in before:
            expected = before[k] + 0.05 * (online[k] - before[k])
            torch.testing.assert_close(now[k], expected, rtol=0, atol=1e-6)
            assert not torch.allclose(now[k], online[k]) or torch.equal(before[k], online[k])
    # the actor module itself is what the loss trains
    head = td3.actor.head[0].weight
    assert torch.equal(head, actor1[("module", "head", "0", "weight")])


def test_actor_and_targets_wait_for_the_policy_delay() -> None:
    td3 = _filled(policy_delay=2)
    loss = td3.loss
    actor0 = _snapshot(loss.actor_network_params)
    targets0 = _snapshot(loss.target_qvalue_network_params)
    assert set(td3.update()) == {"loss_qvalue"}
    assert all(torch.equal(actor0[k], v) for k, v in _snapshot(loss.actor_network_params).items())
    now = _snapshot(loss.target_qvalue_network_params)
    assert all(torch.equal(targets0[k], now[k]) for k in now)
    assert set(td3.update()) == {"loss_qvalue", "loss_actor"}
    now = _snapshot(loss.target_qvalue_network_params)
    assert any(not torch.equal(targets0[k], now[k]) for k in now)


def test_learning_rate_anneals_linearly_to_final_lr() -> None:
    td3 = _filled(policy_delay=1)
    td3.total_updates = 4
    lrs = []
    for _ in range(5):
        td3.update()
        lrs.append(td3.critic_optimizer.param_groups[0]["lr"])
    start, end = td3.config.critic_lr, td3.config.final_lr
    assert lrs[0] == pytest.approx(start)
    assert lrs[2] == pytest.approx(start + (end - start) * 0.5)
    assert lrs[4] == pytest.approx(end)


def test_state_dict_round_trip_reproduces_updates() -> None:
    a = _filled(policy_delay=1)
    a.update()
    buffer = io.BytesIO()
    torch.save(a.state_dict(), buffer)  # as in a checkpoint: tensors and plain values only
    buffer.seek(0)
    b = _filled(policy_delay=1)
    b.load_state_dict(torch.load(buffer, weights_only=True))
    batch = a.buffer.sample()
    torch.manual_seed(1)
    la = a.update(batch.clone())
    torch.manual_seed(1)
    lb = b.update(batch.clone())
    assert la == lb


def test_single_critic_actor_loss_matches_torchrl_stock_loss_and_gradients() -> None:
    lean = _filled(policy_delay=1)
    lean.loss.control_l2_weight = 0.0  # the priors are extra terms (test_sfhldm_saturation.py)
    stock = TD3(NET, lean.config, lean=False)
    stock.load_state_dict(lean.state_dict())
    batch = lean.sample()
    losses, grads = [], []
    for td3 in (lean, stock):
        loss, _ = td3.loss.actor_loss(batch.clone())
        td3.actor.zero_grad()
        loss.backward()
        losses.append(loss.detach())
        grads.append([p.grad.clone() for p in td3.actor.parameters()])
        assert all(p.grad is None for p in td3.loss.qvalue_network_params.values(True, True))
    torch.testing.assert_close(losses[0], losses[1])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b)


def test_lean_value_loss_matches_torchrl_stock_loss_and_gradients() -> None:
    lean = _filled(policy_delay=1)
    lean.update()  # targets and online weights now differ
    stock = TD3(NET, lean.config, lean=False)
    buffer = io.BytesIO()
    torch.save(lean.state_dict(), buffer)
    buffer.seek(0)
    stock.load_state_dict(torch.load(buffer, weights_only=True))
    batch = lean.sample()
    losses, grads = [], []
    for td3 in (lean, stock):
        td3.critic_optimizer.zero_grad(set_to_none=True)
        torch.manual_seed(7)  # the same target-smoothing noise
        loss, _ = td3.loss.value_loss(batch.clone())
        loss.backward()
        losses.append(loss.detach())
        grads.append([p.grad.clone() for p in td3.loss.qvalue_network_params.values(True, True)])
    torch.testing.assert_close(losses[0], losses[1])
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b)


def test_foreach_soft_update_moves_targets_exactly_as_torchrl_soft_update() -> None:
    from torchrl.objectives import SoftUpdate

    from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config
    from socialrow.agents.sfhldm.td3 import TD3, ForeachSoftUpdate

    torch.manual_seed(0)
    td3 = TD3(NetworkConfig(history_length=2, lstm_hidden=8, hidden=16), TD3Config(steps=10))
    fast = ForeachSoftUpdate(td3.loss, tau=0.01)
    stock = SoftUpdate(td3.loss, tau=0.01)  # constructing one copies the weights to the targets
    for p in td3.loss.parameters():
        p.data.add_(0.1 * torch.randn_like(p))
    targets = [td3.loss.target_actor_network_params, td3.loss.target_qvalue_network_params]
    before = [t.clone() for t in targets]
    for _ in range(3):
        fast.step()
    after_fast = [t.clone() for t in targets]
    for target, old in zip(targets, before, strict=True):
        target.data.copy_(old)
    for _ in range(3):
        stock.step()
    for fast_t, stock_t, old in zip(after_fast, targets, before, strict=True):
        assert bool((fast_t == stock_t).all())  # identical floats
        assert bool((fast_t != old).any())  # and they did move
