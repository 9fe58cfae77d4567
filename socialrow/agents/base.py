"""The agent protocol every socialrow agent follows, built-in or third-party."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

Action = dict[str, Any]
"""``{"maneuver": 0|1|2, "control": np.ndarray([steering_offset_rad, acceleration_mps2])}``."""


@runtime_checkable
class Agent(Protocol):
    """What :func:`socialrow.agents.load` returns and ``socialrow evaluate`` drives.

    One instance drives one vehicle. ``reset`` is called at the start of every episode with a
    seed derived from the evaluation seed, so a stochastic agent is reproducible.
    """

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode."""
        ...

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        """Choose the hierarchical action from the Table I observation and the live info."""
        ...


def make_action(maneuver: int, steering_rad: float = 0.0, acceleration_mps2: float = 0.0) -> Action:
    """Build an action dict in the env's action space."""
    return {
        "maneuver": int(maneuver),
        "control": np.array([steering_rad, acceleration_mps2], dtype=np.float32),
    }
