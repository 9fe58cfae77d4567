"""SF-HLDM's networks: the hierarchical actor and a critic, and the action vector's layout.

**The action vector** ``a ∈ [-1, 1]⁵`` (policy units) is what the actor outputs, what the
exploration and target-smoothing noise perturb and what the critics read:

=====  ==================================================================================
index  meaning
=====  ==================================================================================
0–2    maneuver scores of (left, keep, right); ``argmax`` picks the target lane (paper §III-B)
3      heading offset: ``0.5 · a₃`` rad, i.e. ``0.5 · tanh(z)`` ∈ [-0.5, 0.5]
4      acceleration: ``5 · a₄`` m/s², i.e. ``5 · tanh(z)`` ∈ [-5, 5]
=====  ==================================================================================

Keeping every component in [-1, 1] lets one noise scale serve the whole vector (torchrl's
``TD3Loss`` adds isotropic smoothing noise); :func:`decode_action` maps it to the env's action.

**The actor** reads the recent observation history ``(B, H, D)`` (scaled and flattened with
:func:`socialrow.agents.features.flatten_observation`, the current observation last): an LSTM
(Table II: 64 hidden) summarises it, two ReLU layers of 128 follow and a tanh bounds the output.
With ``lstm_hidden=0`` (the ``sf-hldm-s`` ablation) the flattened history feeds the MLP directly.

**A critic** ``Q(history, a)`` is an MLP (two ReLU layers of 128) on the flattened history and
the action. The critics have no LSTM: the twin critics are evaluated together from stacked
weights (``TD3Loss`` with ``torch.vmap``, which has no batching rule for ``aten::lstm``;
:meth:`Critic.stacked` with one batched matrix product per layer), and the flattened history
already holds everything the LSTM sees.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from socialrow.agents.sfhldm.config import NetworkConfig

MANEUVER_DIM = 3
"""Maneuver scores (left, keep, right) at the front of the action vector."""
CONTROL_DIM = 2
"""Continuous parameters (heading offset, acceleration) after them."""
ACTION_DIM = MANEUVER_DIM + CONTROL_DIM
"""Length of the action vector."""
HEADING_BOUND_RAD = 0.5
"""Heading-offset bound [rad] (paper §III-B)."""
ACCELERATION_BOUND_MPS2 = 5.0
"""Acceleration bound [m/s²] (paper §III-B)."""
CONTROL_SCALE = (HEADING_BOUND_RAD, ACCELERATION_BOUND_MPS2)
"""Physical value of +1 in each control component."""


def _mlp(in_features: int, hidden: int, out_features: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(in_features, hidden),
        nn.ReLU(),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        nn.Linear(hidden, out_features),
    )


class Actor(nn.Module):
    """Deterministic policy: history ``(B, H, D)`` → action vector ``(B, 5)`` in [-1, 1].

    Args:
        config: network sizes.
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        dim = config.observation_dim
        if config.lstm_hidden > 0:
            self.encoder: nn.LSTM | None = nn.LSTM(dim, config.lstm_hidden, batch_first=True)
            features = config.lstm_hidden
        else:
            self.encoder = None
            features = dim * config.history_length
        self.head = _mlp(features, config.hidden, ACTION_DIM)

    def preactivation(self, history: Tensor) -> Tensor:
        """The head's outputs before the tanh, ``z`` with ``action = tanh(z)``.

        Args:
            history: ``(B, H, D)`` scaled observations, oldest first (``(H, D)`` for one).

        Returns:
            ``(B, 5)`` (or ``(5,)``) unbounded pre-activations.
        """
        single = history.dim() == 2
        if single:
            history = history.unsqueeze(0)
        if self.encoder is not None:
            _, (h, _) = self.encoder(history)
            features = h[-1]
        else:
            features = history.flatten(-2)
        z = self.head(features)
        return z.squeeze(0) if single else z

    def forward(self, history: Tensor) -> Tensor:
        """Actions of a batch of histories.

        Args:
            history: ``(B, H, D)`` scaled observations, oldest first (``(H, D)`` for one).

        Returns:
            ``(B, 5)`` (or ``(5,)``) action vectors in [-1, 1].
        """
        return torch.tanh(self.preactivation(history))


class Critic(nn.Module):
    """One Q-network: ``(history (B, H, D), action (B, 5))`` → ``(B, 1)``.

    Args:
        config: network sizes.
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        self.net = _mlp(
            config.observation_dim * config.history_length + ACTION_DIM, config.hidden, 1
        )

    def forward(self, history: Tensor, action: Tensor) -> Tensor:
        """Q-values ``(B, 1)`` of actions ``(B, 5)`` after histories ``(B, H, D)``."""
        return self.net(torch.cat([history.flatten(-2), action], dim=-1))

    def stacked(self, params: Any, history: Tensor, action: Tensor) -> Tensor:
        """K critics at once, from stacked weights: this module's layers with a leading K dim.

        Args:
            params: this module's parameters stacked ``(K, ...)`` (a TensorDict keyed
                ``net.<layer>.weight`` / ``bias``, as ``TD3Loss`` keeps the twin critics).
            history: ``(B, H, D)``.
            action: ``(B, 5)``.

        Returns:
            ``(K, B)`` Q-values: the same as :meth:`forward` with each critic's weights, in one
            batched matrix product per layer.
        """
        net = params["net"]
        layers = [str(k) for k, m in enumerate(self.net) if isinstance(m, nn.Linear)]
        x = torch.cat([history.flatten(-2), action], dim=-1)  # (B, F)
        x = x.expand(net[layers[0]]["weight"].shape[0], *x.shape)  # (K, B, F)
        for i, k in enumerate(layers):
            weight, bias = net[k]["weight"], net[k]["bias"]  # (K, out, in), (K, out)
            x = torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
            if i < len(layers) - 1:
                x = torch.relu(x)
        return x.squeeze(-1)


def saturation_penalty(preactivation: Tensor, bound: float) -> Tensor:
    """Mean over the batch of ``Σ_i max(0, |z_i| − bound)²``: zero inside tanh's working range.

    tanh's gradient vanishes at large ``|z|`` (``1 − tanh²(3) ≈ 0.01``), so once an output has
    been pushed there (by the GA's mutations or by TD3 itself) the critic's gradient can no
    longer pull it back; this penalty's gradient grows with ``|z|`` instead. With ``bound = 2``
    (``tanh(2) = 0.96``) actions up to 96 % of their range cost nothing.

    Args:
        preactivation: ``(B, 5)`` pre-tanh outputs.
        bound: ``|z|`` below which nothing is charged.

    Returns:
        A scalar.
    """
    excess = (preactivation.abs() - bound).clamp(min=0.0)
    return excess.square().sum(-1).mean()


def control_l2(preactivation: Tensor) -> Tensor:
    """Mean over the batch of ``z₃² + z₄²``, the pre-tanh heading offset and acceleration.

    Args:
        preactivation: ``(B, 5)`` pre-tanh outputs.

    Returns:
        A scalar.
    """
    return preactivation[..., MANEUVER_DIM:].square().sum(-1).mean()


def decode_action(action: Tensor) -> tuple[Tensor, Tensor]:
    """Split action vectors into the env's hierarchical action.

    Args:
        action: ``(..., 5)`` action vectors in [-1, 1] (values outside are clipped).

    Returns:
        ``(maneuver (...,) int64 in {0, 1, 2}, control (..., 2) float32)`` with
        control = ``[heading offset rad ∈ [-0.5, 0.5], acceleration m/s² ∈ [-5, 5]]``.
    """
    maneuver = action[..., :MANEUVER_DIM].argmax(dim=-1)
    scale = torch.tensor(CONTROL_SCALE, dtype=action.dtype, device=action.device)
    control = action[..., MANEUVER_DIM:].clamp(-1.0, 1.0) * scale
    return maneuver, control.float()


def actor_vector(actor: nn.Module) -> Tensor:
    """The actor's weights flattened into one vector (the GA genome)."""
    return torch.nn.utils.parameters_to_vector(actor.parameters()).detach()


def load_actor_vector(actor: nn.Module, vector: Tensor) -> None:
    """Write a flattened genome back into the actor's weights (in place)."""
    with torch.no_grad():
        torch.nn.utils.vector_to_parameters(vector.to(torch.float32), actor.parameters())
