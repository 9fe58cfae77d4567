"""The recent observation history the SF-HLDM networks read, one ring per vehicle.

Observations are scaled with :func:`socialrow.agents.features.scale_observation` (intention
slots zeroed when the network does not use them) and flattened to ``D = (1 + K) · 10``
features. At the start of an episode the history is filled with copies of the first
observation, so a network always sees ``H`` rows, the current observation last.
"""

from __future__ import annotations

import numpy as np

from socialrow.agents.features import scale_observation


def encode_observation(observation: np.ndarray, use_intention: bool) -> np.ndarray:
    """One raw ``(1 + K, 10)`` observation as the networks' flat ``(D,)`` float32 input."""
    return scale_observation(observation, use_intention=use_intention).reshape(-1)


class ObservationHistory:
    """The last ``length`` encoded observations of one vehicle.

    Args:
        length: H, observations kept [steps].
        use_intention: keep the intention slots (False zeroes them).
    """

    def __init__(self, length: int, use_intention: bool) -> None:
        if length < 1:
            raise ValueError(f"history length must be at least 1, got {length}")
        self.length = length
        self.use_intention = use_intention
        self._rows: np.ndarray | None = None

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self._rows = None

    def push(self, observation: np.ndarray) -> np.ndarray:
        """Append a raw observation; returns the ``(H, D)`` history (a copy), current last."""
        row = encode_observation(observation, self.use_intention)
        if self._rows is None or self._rows.shape[1] != row.shape[0]:
            self._rows = np.repeat(row[None, :], self.length, axis=0)
        else:
            self._rows = np.concatenate([self._rows[1:], row[None, :]], axis=0)
        return self._rows.copy()

    @property
    def rows(self) -> np.ndarray:
        """The current ``(H, D)`` history (after at least one :meth:`push`)."""
        if self._rows is None:
            raise RuntimeError("push an observation first")
        return self._rows
