"""Each loss on a hand-built batch against a hand-computed value."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from socialrow.agents.baselines.losses import (
    DQfDLoss,
    dqn_loss,
    large_margin_loss,
    n_step_returns,
)
from socialrow.agents.baselines.networks import q_actor, q_network
from socialrow.agents.baselines.transitions import episode_transitions

# A linear Q-network Q(s) = W s on 2-d states with 3 actions; s = e0, s' = e1.
W_ONLINE = torch.tensor([[1.0, 0.0], [0.0, 0.0], [0.0, 5.0]])
"""Q_online(s) = (1, 0, 0); Q_online(s') = (0, 0, 5): the online argmax at s' is action 2."""
W_TARGET = torch.tensor([[0.0, 3.0], [0.0, 1.0], [0.0, 2.0]])
"""Q_target(s') = (3, 1, 2): the target's own argmax at s' would be action 0."""
S = torch.tensor([1.0, 0.0])
S_NEXT = torch.tensor([0.0, 1.0])


def _linear_loss(double_dqn: bool, gamma: float = 0.9):  # type: ignore[no-untyped-def]
    net = nn.Linear(2, 3, bias=False)
    with torch.no_grad():
        net.weight.copy_(W_ONLINE)
    loss = dqn_loss(q_actor(net, 3), 3, gamma=gamma, loss_function="l2", double_dqn=double_dqn)
    for value in loss.target_value_network_params.values(True, True):
        value.data.copy_(W_TARGET)
    return loss


def _batch(
    reward: float, terminated: bool = False, steps: int | None = None, n: int = 1
) -> TensorDict:
    fields = {
        "observation": S.expand(n, 2).clone(),
        "action": torch.zeros(n, dtype=torch.long),
        "next": {
            "observation": S_NEXT.expand(n, 2).clone(),
            "reward": torch.full((n, 1), reward),
            "done": torch.full((n, 1), terminated),
            "terminated": torch.full((n, 1), terminated),
        },
    }
    if steps is not None:
        fields["steps_to_next_obs"] = torch.full((n, 1), steps)
    return TensorDict(fields, batch_size=[n])


def test_double_dqn_target_uses_online_argmax_and_target_value() -> None:
    # target = r + γ Q_target(s', argmax_a Q_online(s', a)) = 1 + 0.9 · 2 = 2.8; Q(s, 0) = 1
    loss = _linear_loss(double_dqn=True)
    assert loss(_batch(reward=1.0))["loss"].item() == pytest.approx((2.8 - 1.0) ** 2)


def test_without_double_dqn_the_target_takes_its_own_max() -> None:
    # target = r + γ max_a Q_target(s', a) = 1 + 0.9 · 3 = 3.7 — what double DQN avoids
    loss = _linear_loss(double_dqn=False)
    assert loss(_batch(reward=1.0))["loss"].item() == pytest.approx((3.7 - 1.0) ** 2)


def test_terminal_transitions_do_not_bootstrap() -> None:
    loss = _linear_loss(double_dqn=True)
    assert loss(_batch(reward=-2.0, terminated=True))["loss"].item() == pytest.approx(9.0)


def test_n_step_target_discounts_by_gamma_to_the_k() -> None:
    # k = 3 steps to the bootstrap state: target = R + 0.9³ · 2
    loss = _linear_loss(double_dqn=True)
    expected = (1.5 + 0.9**3 * 2.0 - 1.0) ** 2
    assert loss(_batch(reward=1.5, steps=3))["loss"].item() == pytest.approx(expected)


def test_dueling_aggregation_is_value_plus_mean_subtracted_advantage() -> None:
    net = q_network(4, 3, hidden=8, hidden_layers=2, dueling=True)
    value_out, advantage_out = net.value[-1], net.advantage[-1]
    with torch.no_grad():
        value_out.weight.zero_()
        value_out.bias.fill_(2.0)
        advantage_out.weight.zero_()
        advantage_out.bias.copy_(torch.tensor([1.0, 2.0, 6.0]))
    # Q = V + A − mean(A) = 2 + (1, 2, 6) − 3
    q = net(torch.randn(5, 4))
    torch.testing.assert_close(q, torch.tensor([[0.0, 1.0, 5.0]]).expand(5, 3))


def test_dueling_streams_on_random_weights() -> None:
    torch.manual_seed(0)
    net = q_network(4, 3, hidden=8, hidden_layers=2, dueling=True)
    x = torch.randn(6, 4)
    features = net.features(x)
    value, advantage = net.value(features), net.advantage(features)
    torch.testing.assert_close(net(x), value + advantage - advantage.mean(-1, keepdim=True))
    # the shared trunk has one hidden layer, each stream one more: the MLP's depth
    assert sum(isinstance(m, nn.Linear) for m in net.features.modules()) == 1
    plain = q_network(4, 3, hidden=8, hidden_layers=2, dueling=False)
    assert sum(isinstance(m, nn.Linear) for m in plain.modules()) == 3


def test_large_margin_loss_by_hand() -> None:
    q = torch.tensor([[1.0, 2.0, 0.5], [1.0, 2.0, 0.5], [3.0, 0.0, 2.5]])
    expert = torch.tensor([0, 1, 0])
    # row 0: max(1 + 0, 2 + 0.8, 0.5 + 0.8) − 1 = 1.8
    # row 1: max(1.8, 2, 1.3) − 2 = 0
    # row 2: max(3, 0.8, 3.3) − 3 = 0.3 (the expert's lead is below the margin)
    torch.testing.assert_close(
        large_margin_loss(q, expert, margin=0.8), torch.tensor([1.8, 0.0, 0.3])
    )
    torch.testing.assert_close(
        large_margin_loss(q, expert[:, None], margin=0.0), torch.tensor([1.0, 0.0, 0.0])
    )


def test_n_step_returns_by_hand() -> None:
    returns, last, steps = n_step_returns(torch.tensor([1.0, 2.0, 3.0, 4.0]), gamma=0.5, n=2)
    torch.testing.assert_close(returns, torch.tensor([1 + 0.5 * 2, 2 + 0.5 * 3, 3 + 0.5 * 4, 4.0]))
    assert last.tolist() == [1, 2, 3, 3]
    assert steps.tolist() == [2, 2, 2, 1]


def test_episode_transitions_carry_the_terminal_flag_into_the_window() -> None:
    obs = torch.arange(4, dtype=torch.float32)[:, None]
    td = episode_transitions(
        obs,
        torch.tensor([0, 1, 2, 3]),
        torch.ones(4),
        obs + 1,
        terminated=True,
        gamma=0.5,
        n_step=3,
    )
    # windows of steps 2 and 3 reach the crash at step 3: no bootstrap; steps 0, 1 bootstrap
    assert td["n_step", "terminated"].squeeze(-1).tolist() == [False, True, True, True]
    assert td["next", "terminated"].squeeze(-1).tolist() == [False, False, False, True]
    assert td["n_step", "observation"].squeeze(-1).tolist() == [3.0, 4.0, 4.0, 4.0]
    assert td["n_step", "steps"].squeeze(-1).tolist() == [3, 3, 2, 1]
    torch.testing.assert_close(td["n_step", "reward"][0], torch.tensor([1.75]))
    truncated = episode_transitions(
        obs, torch.zeros(4), torch.ones(4), obs + 1, terminated=False, gamma=0.5, n_step=3
    )
    assert not truncated["n_step", "terminated"].any()


def test_dqfd_loss_terms_by_hand() -> None:
    loss = _linear_loss(double_dqn=True)
    dqfd = DQfDLoss(loss, margin=0.8, n_step_weight=0.5, supervised_weight=2.0, l2_weight=0.1)
    batch = _batch(reward=1.0, n=2)
    batch["action"] = torch.tensor([0, 2])
    batch["demo"] = torch.tensor([[True], [False]])
    batch["n_step"] = TensorDict(
        {
            "observation": S_NEXT.expand(2, 2).clone(),
            "reward": torch.tensor([[2.0], [2.0]]),
            "terminated": torch.tensor([[False], [True]]),
            "steps": torch.tensor([[2], [1]]),
        },
        batch_size=[2],
    )
    terms = dqfd(batch)
    # 1-step: sample 0: (1 − 2.8)²; sample 1: Q(s, 2) = 0, target 2.8 → 2.8²
    assert terms["loss_td"].item() == pytest.approx(((1 - 2.8) ** 2 + 2.8**2) / 2)
    # n-step: sample 0 target 2 + 0.81 · 2 = 3.62; sample 1 terminated: target 2
    expected_n = ((1 - 3.62) ** 2 + (0 - 2.0) ** 2) / 2
    assert terms["loss_n_step"].item() == pytest.approx(0.5 * expected_n)
    # margin on the demonstration only: Q(s) = (1, 0, 0), a_E = 0: max(1, 0.8, 0.8) − 1 = 0
    assert terms["loss_margin"].item() == pytest.approx(0.0)
    batch["action"] = torch.tensor([1, 2])  # a_E = 1: max(1.8, 0, 0.8) − 0 = 1.8
    assert dqfd(batch)["loss_margin"].item() == pytest.approx(2.0 * 1.8)
    # L2 over the online weights only (not the target copy): Σ W² = 1 + 25
    assert terms["loss_l2"].item() == pytest.approx(0.1 * 26.0)


def test_dqfd_loss_without_demonstrations_has_no_margin_term() -> None:
    dqfd = DQfDLoss(_linear_loss(double_dqn=True))
    batch = _batch(reward=1.0, n=2)
    batch["demo"] = torch.zeros(2, 1, dtype=torch.bool)
    batch["n_step"] = TensorDict(
        {
            "observation": S_NEXT.expand(2, 2).clone(),
            "reward": torch.ones(2, 1),
            "terminated": torch.zeros(2, 1, dtype=torch.bool),
            "steps": torch.ones(2, 1, dtype=torch.long),
        },
        batch_size=[2],
    )
    assert dqfd(batch)["loss_margin"].item() == 0.0
