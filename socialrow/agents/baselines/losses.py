"""What torchrl lacks for the baselines: DQfD's large-margin loss, n-step returns, DQfD's sum.

The TD losses themselves are torchrl's ``DQNLoss`` (double DQN targets, ``delay_value=True``)
with its TD(0) estimator, which already discounts by ``gamma ** steps_to_next_obs`` when a
batch carries that key — so the n-step loss is ``DQNLoss`` on n-step transitions.

Written here, because torchrl has no equivalent:

* :func:`large_margin_loss` — DQfD's supervised loss (Hester et al. 2018, eq. 2);
* :func:`n_step_returns` — per-episode n-step returns. torchrl's ``MultiStep`` post-processor
  shifts the next observation by up to n steps but leaves ``("next", "terminated")`` at the
  first step's value, so a transition whose n-step window reaches a crash would bootstrap from
  the crashed state; this function carries the terminal flag of the window's last step;
* :class:`DQfDLoss` — J = J_DQ + λ₁ J_n + λ₂ J_E + λ₃ J_L2 over a mixed batch.
"""

from __future__ import annotations

from typing import Literal

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor, nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, ValueEstimators


def dqn_loss(
    actor: QValueActor,
    n_actions: int,
    gamma: float,
    loss_function: Literal["l2", "smooth_l1", "l1"] = "smooth_l1",
    double_dqn: bool = True,
) -> DQNLoss:
    """torchrl's ``DQNLoss`` as every baseline uses it.

    With ``double_dqn`` the target is ``r + γ^k (1 − terminated) Q_target(s', argmax_a
    Q_online(s', a))`` (k = ``steps_to_next_obs``, 1 if absent); without it
    ``max_a Q_target(s', a)``. ``delay_value=True``: the target network is a copy that a
    ``SoftUpdate``/``HardUpdate`` moves.

    Args:
        actor: the ``QValueActor`` being trained.
        n_actions: discrete actions.
        gamma: discount per step.
        loss_function: regression loss between Q(s, a) and the target.
        double_dqn: double DQN targets.
    """
    loss = DQNLoss(
        actor,
        loss_function=loss_function,
        delay_value=True,
        double_dqn=double_dqn,
        action_space=Categorical(n_actions),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    return loss


def large_margin_loss(q_values: Tensor, expert_actions: Tensor, margin: float) -> Tensor:
    """DQfD's supervised loss ``max_a [Q(s, a) + l(a_E, a)] − Q(s, a_E)`` per sample.

    ``l(a_E, a) = margin`` for ``a ≠ a_E`` and 0 for ``a = a_E``, so the loss is zero exactly
    when the expert's action beats every other by at least the margin.

    Args:
        q_values: (B, A) Q-values of the states.
        expert_actions: (B,) or (B, 1) int64 demonstrated actions a_E.
        margin: l(a_E, a) for a ≠ a_E (≥ 0).

    Returns:
        (B,) non-negative losses.
    """
    actions = expert_actions.reshape(-1, 1).long()
    if q_values.ndim != 2 or actions.shape[0] != q_values.shape[0]:
        raise ValueError(
            f"need q_values (B, A) and expert_actions (B,), got {tuple(q_values.shape)} "
            f"and {tuple(expert_actions.shape)}"
        )
    margins = torch.full_like(q_values, float(margin)).scatter(1, actions, 0.0)
    best = (q_values + margins).max(dim=1).values
    return best - q_values.gather(1, actions).squeeze(1)


def n_step_returns(rewards: Tensor, gamma: float, n: int) -> tuple[Tensor, Tensor, Tensor]:
    """n-step discounted returns within one episode.

    For step t the window is ``k = min(n, T − t)`` steps:
    ``R_t = Σ_{i<k} γ^i r_{t+i}``, bootstrapped from the next observation of step
    ``t + k − 1`` with discount ``γ^k`` (none if that step terminated the episode).

    Args:
        rewards: (T,) rewards r_0 … r_{T−1} of one episode (or its collected part).
        gamma: discount per step.
        n: look-ahead (≥ 1).

    Returns:
        returns (T,) float, last (T,) int64 index ``t + k − 1`` of each window's last step,
        steps (T,) int64 window lengths k.
    """
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    rewards = rewards.reshape(-1)
    length = rewards.shape[0]
    t = torch.arange(length)
    steps = torch.clamp(length - t, max=n)
    returns = torch.zeros_like(rewards)
    for i in range(n):
        index = t + i
        inside = index < length
        returns[inside] += gamma**i * rewards[index[inside]]
    return returns, t + steps - 1, steps


def n_step_batch(batch: TensorDictBase) -> TensorDictBase:
    """View of a replay batch as n-step transitions for ``DQNLoss``.

    Reads the ``n_step`` entries written by
    :func:`socialrow.agents.baselines.transitions.episode_transitions` and maps them to the
    keys ``DQNLoss`` reads; ``steps_to_next_obs`` makes its TD(0) estimator discount by γ^k.
    """
    n_step = batch.get("n_step")
    return TensorDict(
        {
            "observation": batch.get("observation"),
            "action": batch.get("action"),
            "steps_to_next_obs": n_step.get("steps"),
            "next": {
                "observation": n_step.get("observation"),
                "reward": n_step.get("reward"),
                "done": n_step.get("terminated"),
                "terminated": n_step.get("terminated"),
            },
        },
        batch_size=batch.batch_size,
    )


class DQfDLoss(nn.Module):
    """DQfD's loss (Hester et al. 2018, eq. 1) over torchrl's ``DQNLoss``.

    ``J = J_DQ + λ₁ J_n + λ₂ J_E + λ₃ Σ w²``: the 1-step and n-step double-DQN TD losses over
    the whole batch, the large-margin loss over its demonstration samples (``demo`` is True),
    and an L2 penalty on the Q-network's parameters. The value network, its target copy and
    the TD estimator are the wrapped ``DQNLoss``'s.
    """

    def __init__(
        self,
        dqn_loss: DQNLoss,
        margin: float = 0.8,
        n_step_weight: float = 1.0,
        supervised_weight: float = 1.0,
        l2_weight: float = 1e-5,
    ) -> None:
        """
        Args:
            dqn_loss: the TD loss (its ``value_network`` is the ``QValueActor`` being trained).
            margin: l(a_E, a) for a ≠ a_E.
            n_step_weight: λ₁.
            supervised_weight: λ₂.
            l2_weight: λ₃.
        """
        super().__init__()
        self.dqn_loss = dqn_loss
        self.margin = float(margin)
        self.n_step_weight = float(n_step_weight)
        self.supervised_weight = float(supervised_weight)
        self.l2_weight = float(l2_weight)

    def forward(self, batch: TensorDictBase) -> TensorDict:
        """Loss terms of a batch; their sum is what to minimise.

        Args:
            batch: (B,) transitions with ``observation``, ``action``, ``demo`` (B, 1) bool,
                ``next`` (1-step) and ``n_step`` entries.

        Returns:
            ``loss_td``, ``loss_n_step``, ``loss_margin``, ``loss_l2`` (weighted scalars).
        """
        loss_td = self.dqn_loss(batch)["loss"]
        loss_n_step = self.dqn_loss(n_step_batch(batch))["loss"]
        demo = batch.get("demo").reshape(-1)
        params = self.dqn_loss.value_network_params
        if bool(demo.any()):
            with params.to_module(self.dqn_loss.value_network):
                q_values = self.dqn_loss.value_network(
                    TensorDict({"observation": batch.get("observation")[demo]}, [int(demo.sum())])
                ).get("action_value")
            loss_margin = large_margin_loss(q_values, batch.get("action")[demo], self.margin).mean()
        else:
            loss_margin = torch.zeros((), device=loss_td.device)
        loss_l2 = sum((p.pow(2).sum() for p in params.values(True, True)), torch.zeros(()))
        return TensorDict(
            {
                "loss_td": loss_td,
                "loss_n_step": self.n_step_weight * loss_n_step,
                "loss_margin": self.supervised_weight * loss_margin,
                "loss_l2": self.l2_weight * loss_l2,
            },
            batch_size=[],
        )
