"""A saved stable-baselines3 model as a socialrow agent: ``--agent sb3:path/to/model.zip``.

The model must have been trained on socialrow's flat action (``gymnasium.make(
"socialrow/<scenario>-v0", action="flat")``, action space ``Box(-1, 1, (3,))``); its
deterministic prediction is mapped to the hierarchical action by
:func:`socialrow.envs.gymnasium_env.flat_to_action`, the mapping of the env it was trained in.
Any of stable-baselines3's algorithms with a ``Box`` action loads (PPO, A2C, SAC, TD3, DDPG).

An SB3 zip stores its policy class pickled (cloudpickle), and loading it runs that pickle:
load only models you trust (unlike socialrow's own ``weights_only`` checkpoints).
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from socialrow.agents.base import Action

ALGORITHMS: tuple[str, ...] = ("PPO", "A2C", "SAC", "TD3", "DDPG", "DQN")
"""stable-baselines3 algorithm classes tried, the one the zip's policy class suggests first."""

PREFIX = "sb3:"
"""Agent-spec prefix of a saved stable-baselines3 model."""


class SB3ModelError(ValueError):
    """A file that is not a loadable stable-baselines3 model of socialrow's flat action."""


def _suggested_algorithm(path: Path) -> str | None:
    """The algorithm named by the module of the zip's policy class (no unpickling), if any."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (zipfile.BadZipFile, KeyError, ValueError, OSError) as exc:
        raise SB3ModelError(f"{path}: not a stable-baselines3 model zip ({exc})") from exc
    module = str(data.get("policy_class", {}).get("__module__", ""))
    # stable_baselines3.<algo>.policies; PPO and A2C share stable_baselines3.common.policies
    for name in ALGORITHMS:
        if f".{name.lower()}." in f"{module}.":
            return name
    return "PPO" if module.startswith("stable_baselines3.common") else None


def load_model(path: str | Path) -> Any:
    """Load a stable-baselines3 model zip on the CPU, whichever algorithm saved it.

    Raises:
        SB3ModelError: one line, for a missing file or one no algorithm can load.
    """
    import stable_baselines3

    path = Path(path)
    if not path.is_file():
        raise SB3ModelError(f"stable-baselines3 model {str(path)!r} does not exist")
    first = _suggested_algorithm(path)
    order = sorted(ALGORITHMS, key=lambda name: name != first)
    errors = []
    for name in order:
        try:
            return getattr(stable_baselines3, name).load(path, device="cpu")
        except Exception as exc:  # a zip of another algorithm: try the next one
            errors.append(f"{name}: {str(exc).strip().splitlines()[0] if str(exc) else exc!r}")
    raise SB3ModelError(f"{path}: no stable-baselines3 algorithm loads it ({errors[0]})")


class SB3Agent:
    """Drives a vehicle with a saved stable-baselines3 model (module docstring).

    Args:
        path: the ``.zip`` written by ``model.save(...)``.

    Raises:
        SB3ModelError: one line, for a missing file, a file that is not an SB3 model, or a
            model whose action space is not socialrow's flat ``Box(3,)``.
    """

    def __init__(self, path: str | Path) -> None:
        import torch
        from gymnasium import spaces

        from socialrow.envs.gymnasium_env import FLAT_ACTION_SPACE

        model = load_model(path)
        action_space = model.action_space
        if not (
            isinstance(action_space, spaces.Box) and action_space.shape == FLAT_ACTION_SPACE.shape
        ):
            raise SB3ModelError(
                f"{path}: the model's action space is {action_space}, not socialrow's flat "
                f"{FLAT_ACTION_SPACE} (train on gymnasium.make(..., action='flat'))"
            )
        self.path = str(path)
        """The model file."""
        self.algorithm = type(model).__name__
        """The stable-baselines3 class that loaded it (``PPO``, ``SAC``, …)."""
        self.observation_shape: tuple[int, ...] = tuple(model.observation_space.shape or ())
        """Observation shape the model was trained on, (1 + K, 10) for K observed vehicles."""
        # Wrapped in a torch container so that socialrow.evaluate.agent_fingerprint (which
        # hashes torch modules' state_dicts) covers the policy's weights.
        self.network = torch.nn.ModuleDict({"policy": model.policy})
        """The model's policy network (eval mode, CPU)."""
        self.network.eval()
        self._policy = model.policy

    def reset(self, seed: int | None = None) -> None:
        """Start an episode (the prediction is deterministic: nothing to reseed)."""

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        """Predict deterministically and map the flat action to the hierarchical one.

        Raises:
            ValueError: for an observation of another shape than the model was trained on
                (e.g. another ``observed_vehicles``).
        """
        from socialrow.envs.gymnasium_env import flat_to_action

        observation = np.asarray(observation, dtype=np.float32)
        if observation.shape != self.observation_shape:
            raise ValueError(
                f"{self.path} was trained on observations of shape {self.observation_shape}, "
                f"got {observation.shape}"
            )
        flat, _ = self._policy.predict(observation, deterministic=True)
        return flat_to_action(np.asarray(flat).reshape(-1))


__all__ = ["ALGORITHMS", "PREFIX", "SB3Agent", "SB3ModelError", "load_model"]
