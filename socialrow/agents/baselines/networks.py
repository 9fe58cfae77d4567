"""Q-networks of the baselines, built from torchrl's ``MLP`` and ``DuelingMlpDQNet``.

Every network maps a flattened, scaled observation ``(B, (1 + K) · 10)``
(:func:`socialrow.agents.features.flatten_observation`) to Q-values ``(B, n_actions)`` over
:class:`~socialrow.agents.baselines.actions.DiscreteActionSet`. The training loop wraps them
in a torchrl ``QValueActor``; the deployed agent calls them directly.
"""

from __future__ import annotations

from torch import nn
from torchrl.data import Categorical
from torchrl.modules import MLP, QValueActor
from torchrl.modules.models import DuelingMlpDQNet

OBSERVATION_KEY = "observation"
"""TensorDict key of the flattened observation."""


def q_network(
    observation_dim: int, n_actions: int, hidden: int, hidden_layers: int, dueling: bool
) -> nn.Module:
    """A Q-network ``(B, observation_dim) → (B, n_actions)`` with ReLU activations.

    Args:
        observation_dim: features of a flattened observation.
        n_actions: discrete actions.
        hidden: features of each hidden layer.
        hidden_layers: hidden layers. A plain MLP has that many; a dueling network has
            ``hidden_layers − 1`` shared ones (at least one) and one more in each of the value
            and advantage streams, so both have the same depth.
        dueling: torchrl's ``DuelingMlpDQNet``: ``Q = V + A − mean_a A``.
    """
    if not dueling:
        return MLP(
            in_features=observation_dim,
            out_features=n_actions,
            num_cells=[hidden] * hidden_layers,
            activation_class=nn.ReLU,
        )
    shared = max(hidden_layers - 1, 1)
    return DuelingMlpDQNet(
        n_actions,
        mlp_kwargs_feature={
            "in_features": observation_dim,
            "num_cells": [hidden] * (shared - 1),
            "out_features": hidden,
            "activation_class": nn.ReLU,
            "activate_last_layer": True,
        },
        mlp_kwargs_output={
            "in_features": hidden,
            "depth": 1,
            "num_cells": hidden,
            "activation_class": nn.ReLU,
        },
    )


def q_actor(network: nn.Module, n_actions: int) -> QValueActor:
    """torchrl's greedy ``QValueActor`` over ``network``: reads ``observation``, writes
    ``action_value`` (B, n_actions), ``action`` (B,) int64 and ``chosen_action_value``."""
    return QValueActor(
        network,
        in_keys=[OBSERVATION_KEY],
        spec=Categorical(n_actions),
        action_space="categorical",
    )
