"""The deployed baselines: greedy policies over a trained Q-network.

``DDQNAgent()``, ``DQfDAgent()``, ``BCD3QNAgent()`` and ``DuelingDQNAgent()`` load the
checkpoints shipped in ``socialrow/checkpoints/`` (so ``socialrow evaluate --agent ddqn`` works
out of the box); give a path to load another one. Checkpoints are weights-only
(:mod:`socialrow.agents.checkpoint`) and name their class in ``"agent"``, so
``socialrow.agents.load("run/ddqn.pt")`` restores them too.

The inputs are built for the road in each ``info`` (``lanes_count``, ``lane_width_m``; see
:mod:`socialrow.agents.features`): a network with ``"lanes"`` inputs drives any road, one with
``"table1"`` inputs refuses a road of another lane count than it was trained on
(:class:`~socialrow.agents.features.RoadMismatchError` at the first :meth:`DQNAgent.act`).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
import torch

from socialrow.agents.base import Action
from socialrow.agents.baselines.actions import DiscreteActionSet
from socialrow.agents.baselines.config import ALGORITHMS, algorithm
from socialrow.agents.baselines.networks import q_network
from socialrow.agents.checkpoint import read_checkpoint
from socialrow.agents.features import (
    TRAINED_ROAD,
    RoadGeometry,
    input_dim,
    network_inputs,
    road_from_info,
)


def shipped_checkpoint(name: str) -> Path:
    """Path of the checkpoint shipped for baseline ``name`` (it may be missing)."""
    return Path(str(resources.files("socialrow") / "checkpoints" / f"{name}.pt"))


def agent_target(name: str) -> str:
    """``module:Class`` of the agent class of baseline ``name`` (stored in checkpoints)."""
    return f"socialrow.agents.baselines:{AGENT_CLASSES[name].__name__}"


class DQNAgent:
    """Greedy policy ``argmax_a Q(s, a)`` of a DQN-family baseline (any of the four)."""

    algorithm: ClassVar[str | None] = None
    """Baseline whose shipped checkpoint the no-argument constructor loads (None: give one)."""

    def __init__(self, checkpoint: Path | str | None = None) -> None:
        """
        Args:
            checkpoint: a ``.pt`` written by :func:`socialrow.agents.baselines.train`; None
                loads the shipped ``socialrow/checkpoints/<algorithm>.pt``.

        Raises:
            FileNotFoundError: no such checkpoint (or none shipped).
            ValueError: the checkpoint is not one of this baseline.
        """
        if checkpoint is None:
            if self.algorithm is None:
                raise ValueError("DQNAgent needs a checkpoint path")
            path = shipped_checkpoint(self.algorithm)
            if not path.is_file():
                raise FileNotFoundError(
                    f"no shipped checkpoint {path.name}; train one with "
                    f"'socialrow train {self.algorithm} --out DIR' and pass DIR/{path.name}"
                )
        else:
            path = Path(checkpoint)
            if not path.is_file():
                raise FileNotFoundError(f"checkpoint {path} does not exist")
        self._restore(read_checkpoint(path))

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any]) -> Self:
        """Rebuild from a checkpoint dict read with ``weights_only=True``."""
        agent = cls.__new__(cls)
        agent._restore(checkpoint)
        return agent

    def _restore(self, checkpoint: dict[str, Any]) -> None:
        name = checkpoint.get("algorithm")
        if name not in ALGORITHMS:
            raise ValueError(f"checkpoint names no known baseline (algorithm={name!r})")
        if self.algorithm is not None and name != self.algorithm:
            raise ValueError(f"checkpoint is a {name} agent, not {self.algorithm}")
        spec = algorithm(name)
        config = spec.config.from_dict(checkpoint["config"])
        self.name: str = name
        self.config = config
        lane_change = checkpoint.get("lane_change_accelerations_mps2")
        self.actions = DiscreteActionSet(
            accelerations_mps2=tuple(float(a) for a in checkpoint["accelerations_mps2"]),
            lane_change_accelerations_mps2=(
                None if lane_change is None else tuple(float(a) for a in lane_change)
            ),
        )
        self.observation_shape = tuple(int(d) for d in checkpoint["observation_shape"])
        self.network = q_network(
            input_dim(self.observation_shape, config.features),
            self.actions.n,
            config.hidden,
            config.hidden_layers,
            spec.dueling,
        )
        self.network.load_state_dict(checkpoint["state_dict"])
        self.network.eval()
        self.network.requires_grad_(False)
        self._held: Action | None = None
        self._age = 0
        self._road: RoadGeometry = TRAINED_ROAD
        """The road of the last :meth:`act`'s ``info``."""

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: the next :meth:`act` decides afresh (the policy is greedy)."""
        self._held = None
        self._age = 0

    def q_values(self, observation: np.ndarray, road: RoadGeometry | None = None) -> np.ndarray:
        """Q-values (n_actions,) of one raw observation ``(1 + K, 10)`` (or (B, n_actions)).

        Args:
            observation: raw observation(s).
            road: the road it was observed on (the inputs are built for it as they are);
                None: the road of the last :meth:`act`'s ``info`` (the trained road before).
        """
        road = self._road if road is None else road
        if tuple(np.shape(observation))[-2:] != self.observation_shape:
            raise ValueError(
                f"observation shape {np.shape(observation)} does not end in "
                f"{self.observation_shape}, the shape this network was trained on"
            )
        with torch.no_grad():
            inputs = network_inputs(observation, self.config.features, road=road)
            return self.network(inputs).numpy()

    @property
    def trained_scenario(self) -> str:
        """The scenario the network was trained on (it refuses to drive another)."""
        return self.config.scenario

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        """The discrete action with the highest Q-value, as the hierarchical env action.

        A decision is held for ``config.decision_steps`` calls (0.5 s for the shipped agents),
        as in training; call :meth:`reset` at each episode start. The inputs are built for
        the road of ``info`` (``lanes_count``, ``lane_width_m``; missing keys: the trained road).

        Raises:
            RoadMismatchError: the network cannot drive the road of ``info`` (see the module
                docstring).
        """
        self._road = road_from_info(info, self.config.features, self.config.scenario)
        if self._held is None or self._age % self.config.decision_steps == 0:
            self._held = self.actions.decode(int(np.argmax(self.q_values(observation))))
        self._age += 1
        return self._held


class DDQNAgent(DQNAgent):
    """Double DQN (shipped checkpoint ``ddqn.pt``)."""

    algorithm = "ddqn"


class DQfDAgent(DQNAgent):
    """Deep Q-learning from demonstrations (shipped checkpoint ``dqfd.pt``)."""

    algorithm = "dqfd"


class BCD3QNAgent(DQNAgent):
    """Behaviour cloning + double dueling DQN (shipped checkpoint ``bc-d3qn.pt``)."""

    algorithm = "bc-d3qn"


class DuelingDQNAgent(DQNAgent):
    """Dueling DQN, DulDQN in the paper (shipped checkpoint ``dueling-dqn.pt``)."""

    algorithm = "dueling-dqn"


AGENT_CLASSES: dict[str, type[DQNAgent]] = {
    "ddqn": DDQNAgent,
    "dqfd": DQfDAgent,
    "bc-d3qn": BCD3QNAgent,
    "dueling-dqn": DuelingDQNAgent,
}
"""Agent class of each baseline (what its entry point names)."""
