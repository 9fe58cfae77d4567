"""The paper's DQN-family baselines (§IV-C, Tables IV/V) as socialrow agents.

=============  =========  ===========================================================
name           paper      what it is
=============  =========  ===========================================================
``ddqn``       DDQN       double DQN on an MLP
``dqfd``       DQfD       DQN from ``idm`` demonstrations (margin + n-step + L2 losses)
``bc-d3qn``    BC+D3QN    behaviour cloning of ``idm``, then double dueling DQN
``dueling-dqn`` DulDQN    double DQN with dueling value / advantage streams
=============  =========  ===========================================================

All four choose among the same 15 discrete actions
(:mod:`socialrow.agents.baselines.actions`) and are registered in the ``socialrow.agents``
entry-point group like any plugin; their no-argument constructors load the checkpoints
shipped in ``socialrow/checkpoints/``.

>>> from socialrow.agents import load
>>> agent = load("ddqn")                                   # the shipped checkpoint
>>> from socialrow.agents.baselines import DQNConfig, train
>>> path = train("ddqn", DQNConfig.quick(), "runs/ddqn")  # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Lazy exports (PEP 562): ``socialrow train --help`` and the registry listing import this
# package without paying for torchrl until an agent or the training loop is used.
_EXPORTS: dict[str, str] = {
    "ACCELERATION_LEVELS_MPS2": "actions",
    "ACTIONS": "actions",
    "DiscreteActionSet": "actions",
    "AGENT_CLASSES": "agent",
    "BCD3QNAgent": "agent",
    "DDQNAgent": "agent",
    "DQNAgent": "agent",
    "DQfDAgent": "agent",
    "DuelingDQNAgent": "agent",
    "shipped_checkpoint": "agent",
    "ALGORITHMS": "config",
    "Algorithm": "config",
    "BCD3QNConfig": "config",
    "DQNConfig": "config",
    "DQfDConfig": "config",
    "algorithm": "config",
    "TrainingError": "training",
    "latest_checkpoint": "training",
    "train": "training",
}

__all__ = [
    "ACCELERATION_LEVELS_MPS2",
    "ACTIONS",
    "AGENT_CLASSES",
    "ALGORITHMS",
    "Algorithm",
    "BCD3QNAgent",
    "BCD3QNConfig",
    "DDQNAgent",
    "DQNAgent",
    "DQNConfig",
    "DQfDAgent",
    "DQfDConfig",
    "DiscreteActionSet",
    "DuelingDQNAgent",
    "TrainingError",
    "algorithm",
    "latest_checkpoint",
    "shipped_checkpoint",
    "train",
]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


if TYPE_CHECKING:
    from socialrow.agents.baselines.actions import (
        ACCELERATION_LEVELS_MPS2,
        ACTIONS,
        DiscreteActionSet,
    )
    from socialrow.agents.baselines.agent import (
        AGENT_CLASSES,
        BCD3QNAgent,
        DDQNAgent,
        DQfDAgent,
        DQNAgent,
        DuelingDQNAgent,
        shipped_checkpoint,
    )
    from socialrow.agents.baselines.config import (
        ALGORITHMS,
        Algorithm,
        BCD3QNConfig,
        DQfDConfig,
        DQNConfig,
        algorithm,
    )
    from socialrow.agents.baselines.training import TrainingError, latest_checkpoint, train
