"""One time step of every vehicle, as arrays: the input of the per-step metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.geometry import FloatArray, IntArray, _as_int_vector, _as_vector


@dataclass(frozen=True)
class Snapshot:
    """State of the N vehicles present at one step.

    The constructor accepts any array-likes (and scalars for ``length``/``width``), validates
    them and stores float64 / int64 arrays of shape ``(N,)``.
    """

    t_s: float
    """Time of the step [s]."""
    ids: IntArray
    """``(N,)`` unique integer vehicle ids."""
    x: FloatArray
    """``(N,)`` vehicle centre x [m]."""
    y: FloatArray
    """``(N,)`` vehicle centre y [m]."""
    heading: FloatArray
    """``(N,)`` heading [rad]."""
    speed: FloatArray
    """``(N,)`` speed [m/s]."""
    length: FloatArray
    """``(N,)`` vehicle length [m], > 0."""
    width: FloatArray
    """``(N,)`` vehicle width [m], > 0."""
    lane: IntArray
    """``(N,)`` integer lane id, -1 (any negative) = unknown."""
    s: FloatArray
    """``(N,)`` longitudinal coordinate of the centre along the road/lane direction [m]."""

    def __post_init__(self) -> None:
        t = float(self.t_s)
        if not np.isfinite(t):
            raise ValueError(f"t_s must be finite, got {self.t_s}")
        ids = _as_int_vector("ids", self.ids)
        n = ids.shape[0]
        if n > 1 and np.unique(ids).size != n:
            raise ValueError("ids must be unique within a snapshot")
        fields: dict[str, object] = {
            "t_s": t,
            "ids": ids,
            "x": _as_vector("x", self.x, n),
            "y": _as_vector("y", self.y, n),
            "heading": _as_vector("heading", self.heading, n),
            "speed": _as_vector("speed", self.speed, n),
            "length": _as_vector("length", self.length, n, strictly_positive=True),
            "width": _as_vector("width", self.width, n, strictly_positive=True),
            "lane": _as_int_vector("lane", self.lane, n),
            "s": _as_vector("s", self.s, n),
        }
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @classmethod
    def trusted(cls, t_s: float, **arrays: np.ndarray) -> Snapshot:
        """A snapshot from arrays the caller guarantees valid, without re-validating them.

        For producers that build the arrays themselves every step (socialrow's env): float64
        / int64 arrays of one shape ``(N,)``, finite, unique ids, positive sizes. Costs no
        per-field checks (the validating constructor is ~10× slower on a small road).
        """
        snap = object.__new__(cls)
        object.__setattr__(snap, "t_s", float(t_s))
        for name in ("ids", "x", "y", "heading", "speed", "length", "width", "lane", "s"):
            object.__setattr__(snap, name, arrays[name])
        return snap

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return int(self.ids.shape[0])

    def density_veh_km(self, stretch_m: float) -> float:
        """Vehicles per km of road (all lanes together) if this snapshot covers ``stretch_m``.

        Args:
            stretch_m: length of the observed road stretch [m], > 0.

        Returns:
            ``N / (stretch_m / 1000)`` [vehicles/km].
        """
        if not (np.isfinite(stretch_m) and stretch_m > 0):
            raise ValueError(f"stretch_m must be finite and > 0, got {stretch_m}")
        return self.n / (stretch_m / 1000.0)


class IdIndex:
    """Stable dense indices for integer vehicle ids: 0, 1, 2, … in order of first sight.

    Lets per-vehicle state live in flat arrays across steps in which vehicles come and go;
    lookups are vectorized (binary search in a sorted copy of the known ids).
    """

    def __init__(self) -> None:
        self._ids = np.zeros(0, dtype=np.int64)  # index -> id
        self._sorted_ids = self._ids
        self._sorted_index = self._ids
        self._last: tuple[IntArray, IntArray] | None = None  # (ids, index) of the last add

    def __len__(self) -> int:
        return int(self._ids.shape[0])

    @property
    def ids(self) -> IntArray:
        """``(M,)`` the known ids, by index."""
        return self._ids

    def find(self, ids: IntArray) -> tuple[IntArray, NDArray[np.bool_]]:
        """Index of each id (0 where unknown) and whether it is known.

        Args:
            ids: ``(K,)`` int64 ids.
        """
        if self._sorted_ids.size == 0:
            return np.zeros(ids.shape, dtype=np.int64), np.zeros(ids.shape, dtype=bool)
        pos = np.minimum(np.searchsorted(self._sorted_ids, ids), self._sorted_ids.size - 1)
        return self._sorted_index[pos], self._sorted_ids[pos] == ids

    def add(self, ids: IntArray) -> IntArray:
        """Index of each id, giving unseen ids the next indices.

        Args:
            ids: ``(K,)`` int64 ids, unique.
        """
        last = self._last
        if last is not None and last[0].shape == ids.shape and bool((last[0] == ids).all()):
            return last[1].copy()  # the same vehicles as the previous step (the usual case)
        index, found = self.find(ids)
        if found.all():
            self._last = (ids.copy(), index.copy())
            return index
        new = ids[~found]
        first = self._ids.size
        self._ids = np.concatenate([self._ids, new])
        order = np.argsort(self._ids, kind="stable")
        self._sorted_ids, self._sorted_index = self._ids[order], order.astype(np.int64)
        index[~found] = np.arange(first, self._ids.size)
        self._last = (ids.copy(), index.copy())
        return index
