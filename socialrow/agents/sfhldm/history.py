"""The recent observation history the SF-HLDM networks read, one ring per vehicle.

Observations are encoded with :func:`socialrow.agents.features.network_inputs` (intention
slots zeroed when the network does not use them): the scaled, flattened Table I rows
``(1 + K) · 10`` and, for ``features="lanes"``, the 17 lane features. At the start of an
episode the history is filled with copies of the first observation, so a network always sees
``H`` rows, the current observation last. The history holds one observation per decision.
"""

from __future__ import annotations

import numpy as np

from socialrow.agents.features import Features, network_inputs


def encode_observation(
    observation: np.ndarray, use_intention: bool, features: Features = "table1"
) -> np.ndarray:
    """Raw ``(..., 1 + K, 10)`` observations as the networks' flat ``(..., D)`` float32 input."""
    return network_inputs(observation, features, use_intention=use_intention).numpy()


class ObservationHistory:
    """The last ``length`` encoded observations of one vehicle.

    Args:
        length: H, observations kept [decisions].
        use_intention: keep the intention slots (False zeroes them).
        features: network-input version.
    """

    def __init__(self, length: int, use_intention: bool, features: Features = "table1") -> None:
        if length < 1:
            raise ValueError(f"history length must be at least 1, got {length}")
        self.length = length
        self.use_intention = use_intention
        self.features: Features = features
        self._rows: np.ndarray | None = None

    def reset(self) -> None:
        """Forget everything (a new episode)."""
        self._rows = None

    def push(self, observation: np.ndarray) -> np.ndarray:
        """Append a raw observation; returns the ``(H, D)`` history (a copy), current last."""
        row = encode_observation(observation, self.use_intention, self.features)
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


class BatchedHistory:
    """:class:`ObservationHistory` for N vehicles at once: an ``(N, H, D)`` array.

    Args:
        n: vehicles (slots).
        length: H [decisions].
        dim: D, features of one encoded observation.
    """

    def __init__(self, n: int, length: int, dim: int) -> None:
        self.rows = np.zeros((n, length, dim), np.float32)

    def restart(self, slots: np.ndarray, encoded: np.ndarray) -> None:
        """Fill the histories of ``slots`` with copies of their first observations ``(M, D)``."""
        self.rows[slots] = encoded[:, None, :]

    def pushed(self, slots: np.ndarray, encoded: np.ndarray) -> np.ndarray:
        """The ``(M, H, D)`` histories of ``slots`` with ``encoded`` appended (not stored)."""
        return np.concatenate([self.rows[slots, 1:], encoded[:, None, :]], axis=1)
