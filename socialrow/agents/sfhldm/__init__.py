"""SF-HLDM (paper §III-B/C): a TD3 policy over the hierarchical action, initialised by a GA.

>>> from socialrow.agents.sfhldm import SFHLDMAgent, table_ii, train
>>> agent = SFHLDMAgent()                        # the shipped checkpoint
>>> path = train(table_ii("sf-hldm-e"), "runs/e")  # doctest: +SKIP

Modules: :mod:`~.config` (Table II), :mod:`~.networks` (actor, critic, the action vector),
:mod:`~.history` (observation history), :mod:`~.td3` (torchrl TD3), :mod:`~.ga` (evotorch GA),
:mod:`~.fitness` (eq. 8), :mod:`~.rollout` (episodes in the env), :mod:`~.train` (the
training loop), :mod:`~.agent` (the :class:`~socialrow.agents.Agent`), :mod:`~.cli`.
"""

from __future__ import annotations

from typing import Any

from socialrow.agents.sfhldm.agent import SFHLDMAgent, SFHLDMEAgent, SFHLDMSAgent
from socialrow.agents.sfhldm.config import (
    VARIANTS,
    FitnessWeights,
    GAConfig,
    NetworkConfig,
    TD3Config,
    TrainConfig,
    quick,
    table_ii,
)


def __getattr__(name: str) -> Any:
    if name == "train":  # torchrl, evotorch and tensorboard load only for training
        from socialrow.agents.sfhldm.train import train

        return train
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "VARIANTS",
    "FitnessWeights",
    "GAConfig",
    "NetworkConfig",
    "SFHLDMAgent",
    "SFHLDMEAgent",
    "SFHLDMSAgent",
    "TD3Config",
    "TrainConfig",
    "quick",
    "table_ii",
    "train",
]
