"""The trained SF-HLDM policy as a socialrow :class:`~socialrow.agents.Agent`.

``SFHLDMAgent()`` loads the shipped ``socialrow/checkpoints/sf-hldm.pt``; ``SFHLDMSAgent()``
and ``SFHLDMEAgent()`` the ablations' ``sf-hldm-s.pt`` and ``sf-hldm-e.pt``. Any of them takes
another checkpoint path, and ``from_checkpoint(dict)`` rebuilds one from a checkpoint that
:func:`socialrow.agents.load` has read (``weights_only=True``).

Each step the agent appends the observation to its history (H observations, the first one
repeated at the start of an episode), runs the actor and decodes the action vector: the
argmax of the three maneuver scores is the maneuver, the two bounded components the heading
offset [rad] and the acceleration [m/s²]. The policy is deterministic; ``reset(seed)`` only
clears the history.

The full model was trained with the intention slots filled by the model named in its
checkpoint's ``config["intention_checkpoint"]`` (exposed as :attr:`intention_checkpoint`),
or with zeros when that is None; an evaluation should attach the same model to its env.

The observations are encoded for the road in each ``info`` (``lanes_count``, ``lane_width_m``;
see :mod:`socialrow.agents.features`): a network with ``"lanes"`` inputs (all shipped ones)
drives any road, one with ``"table1"`` inputs refuses a road of another lane count than it was
trained on (:class:`~socialrow.agents.features.RoadMismatchError` at the first :meth:`act`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from socialrow.agents.base import Action, make_action
from socialrow.agents.checkpoint import read_checkpoint
from socialrow.agents.features import TRAINED_ROAD, RoadGeometry, network_inputs, road_from_info
from socialrow.agents.sfhldm.config import VARIANTS, NetworkConfig, network_from_dict
from socialrow.agents.sfhldm.history import BatchedHistory
from socialrow.agents.sfhldm.networks import Actor, decode_action
from socialrow.agents.sfhldm.rollout import CHECKPOINT_DIR

_SLOT = np.zeros(1, dtype=np.int64)
"""The one slot of an agent's :class:`BatchedHistory`."""


class SFHLDMAgent:
    """SF-HLDM driving one vehicle.

    Args:
        checkpoint: a ``.pt`` written by ``socialrow train sf-hldm…``; default: the shipped one.

    Raises:
        FileNotFoundError: the checkpoint does not exist.
        ValueError: it is not a weights-only SF-HLDM checkpoint (the message says why).
    """

    default_checkpoint: ClassVar[str] = "sf-hldm.pt"
    """File in ``socialrow/checkpoints`` that the no-argument constructor loads."""

    def __init__(self, checkpoint: str | Path | None = None) -> None:
        path = (
            Path(checkpoint) if checkpoint is not None else CHECKPOINT_DIR / self.default_checkpoint
        )
        if not path.is_file():
            raise FileNotFoundError(
                f"SF-HLDM checkpoint {path} does not exist (train one: socialrow train "
                f"{self.default_checkpoint.removesuffix('.pt')})"
            )
        try:
            data = read_checkpoint(path)
        except Exception as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"{path}: not a weights-only SF-HLDM checkpoint ({reason})") from exc
        self._setup(data, str(path))

    @classmethod
    def from_checkpoint(cls, checkpoint: dict[str, Any]) -> SFHLDMAgent:
        """Rebuild an agent from a checkpoint dict (as read with ``weights_only=True``)."""
        agent = cls.__new__(cls)
        agent._setup(checkpoint, "checkpoint")
        return agent

    def _setup(self, checkpoint: dict[str, Any], where: str) -> None:
        config = checkpoint.get("config")
        if not isinstance(config, dict) or config.get("variant") not in VARIANTS:
            raise ValueError(f"{where}: not an SF-HLDM checkpoint (config.variant missing)")
        try:
            self.network: NetworkConfig = network_from_dict(config["network"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: bad network config ({exc})") from exc
        self.variant: str = config["variant"]
        """``sf-hldm``, ``sf-hldm-s`` or ``sf-hldm-e``."""
        train = config.get("train")
        self.trained_scenario: str = str((train or {}).get("scenario", "highway"))
        """The scenario the policy was trained on (it refuses to drive another)."""
        self.intention_checkpoint: str | None = config.get("intention_checkpoint")
        """Intention model the policy was trained with (a file name in socialrow/checkpoints)."""
        self.actor = Actor(self.network)
        try:
            self.actor.load_state_dict(checkpoint["state_dict"])
        except (KeyError, RuntimeError) as exc:
            first = str(exc).strip().splitlines()[0]
            raise ValueError(f"{where}: weights do not fit the network config ({first})") from exc
        self.actor.eval()
        self._history = BatchedHistory(1, self.network.history_length, self.network.observation_dim)
        self._started = False
        self._road: RoadGeometry = TRAINED_ROAD
        """The road of the last :meth:`act`'s ``info``."""
        self._held: Action | None = None
        self._age = 0
        self._shape = (1 + self.network.observed_vehicles, 10)

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clears the observation history; the next act decides)."""
        self._started = False
        self._held = None
        self._age = 0

    def action_vector(
        self, observation: np.ndarray, road: RoadGeometry | None = None
    ) -> np.ndarray:
        """Push ``observation`` into the history and return the actor's ``(5,)`` action vector.

        Args:
            observation: the raw ``(1 + K, 10)`` observation.
            road: the road it was observed on (it is encoded for it as it is); None: the road
                of the last :meth:`act`'s ``info`` (the trained road before).
        """
        road = self._road if road is None else road
        obs = np.asarray(observation, dtype=np.float32)
        if obs.shape != self._shape:
            raise ValueError(f"observation must have shape {self._shape}, got {obs.shape}")
        net = self.network
        row = network_inputs(obs, net.features, net.use_intention, road).numpy()[None]
        if self._started:  # the current observation last, as ObservationHistory.push
            self._history.rows[0] = self._history.pushed(_SLOT, row)[0]
        else:  # an episode starts with H copies of its first observation
            self._history.restart(_SLOT, row)
            self._started = True
        with torch.no_grad():
            return self.actor(torch.from_numpy(self._history.rows[0].copy())).numpy()

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        """The hierarchical action for the Table I observation on the road of ``info``.

        The actor decides every ``network.decision_steps`` calls (as in training) and the
        action is held in between; call :meth:`reset` at each episode start. The observation
        is encoded for ``info``'s ``lanes_count`` and ``lane_width_m`` (missing keys: the
        trained road).

        Raises:
            RoadMismatchError: the network cannot drive the road of ``info`` (see the module
                docstring).
        """
        self._road = road_from_info(info, self.network.features, self.trained_scenario)
        if self._held is None or self._age % self.network.decision_steps == 0:
            vector = torch.from_numpy(self.action_vector(observation))
            maneuver, control = decode_action(vector)
            self._held = make_action(int(maneuver), float(control[0]), float(control[1]))
        self._age += 1
        return self._held


class SFHLDMSAgent(SFHLDMAgent):
    """The SF-HLDM-S ablation (no situation awareness); default ``sf-hldm-s.pt``."""

    default_checkpoint: ClassVar[str] = "sf-hldm-s.pt"


class SFHLDMEAgent(SFHLDMAgent):
    """The SF-HLDM-E ablation (no GA); default ``sf-hldm-e.pt``."""

    default_checkpoint: ClassVar[str] = "sf-hldm-e.pt"
