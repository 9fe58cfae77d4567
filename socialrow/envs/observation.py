"""The Table I observation, built with NumPy from one snapshot of all vehicles per step.

Each agent observes an array of shape ``(1 + K, 10)`` (``K = observed_vehicles``), float32:

======  =========================================================================
column  meaning
======  =========================================================================
0       presence (1 for a real row, 0 for padding)
1, 2    x, y [m]: ego row — distance travelled along its route since reset and
        lateral position across its road (lane k's centre is at ``k · lane_width_m``,
        the road's lane width, also in ``infos[agent]``); other rows — position
        relative to the ego, world frame
3, 4    vx, vy [m/s], absolute, road frame
5, 6    ax, ay [m/s²], absolute, finite difference over the last step
7–9     intention slot SI_i: probabilities of (left lane change, keep, right lane
        change) from the attached intention model; zeros without one and on the
        ego row
======  =========================================================================

Rows 1…K are the nearest vehicles within ``observation_range_m``, nearest first; absent rows are
all zeros. On the ``highway`` scenario the world frame is the road frame (lanes along +x); on
curved and crossing roads the other rows stay in the world frame (x, y as highway-env draws
them) while the ego row gives route progress and lateral position.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

FEATURES: tuple[str, ...] = (
    "presence",
    "x",
    "y",
    "vx",
    "vy",
    "ax",
    "ay",
    "si_left",
    "si_keep",
    "si_right",
)
N_FEATURES = len(FEATURES)


def build_observations(
    ego_rows: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    progress_m: np.ndarray,
    intention: np.ndarray | None,
    k_neighbours: int,
    range_m: float,
    ego_lateral_m: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of several egos at once.

    Args:
        ego_rows: (A,) indices of the egos in the vehicle arrays.
        position: (N, 2) positions of all vehicles [m].
        velocity: (N, 2) velocities [m/s].
        acceleration: (N, 2) accelerations [m/s²].
        progress_m: (A,) distance travelled by each ego since reset [m].
        intention: (N, 3) intention probabilities per vehicle, or None.
        k_neighbours: K, the number of surrounding-vehicle rows.
        range_m: observation range [m].
        ego_lateral_m: (A,) the ego rows' y: lateral position across the ego's road [m]
            (lane k's centre at ``k · width``); None: the world y (the ``highway`` road).

    Returns:
        (A, 1 + K, 10) float32 observations.
    """
    n_egos = len(ego_rows)
    rows = np.ascontiguousarray(ego_rows, dtype=np.int64)
    position = np.ascontiguousarray(position, dtype=np.float64)
    n = position.shape[0]
    ego_y = position[rows, 1] if ego_lateral_m is None else ego_lateral_m
    out = np.zeros((1, n_egos, 1 + k_neighbours, N_FEATURES), dtype=np.float32)
    if n_egos == 0:
        return out[0]
    # build_observations_batched's call for one world, without its second round of
    # conversions (this runs every step of the PettingZoo envs)
    with_intention = intention is not None
    _fill_observations(
        out,
        rows.reshape(1, n_egos),
        np.ascontiguousarray(ego_y, dtype=np.float64).reshape(1, n_egos),
        position.reshape(1, n, 2),
        np.ascontiguousarray(velocity, dtype=np.float64).reshape(1, n, 2),
        np.ascontiguousarray(acceleration, dtype=np.float64).reshape(1, n, 2),
        np.ones((1, n), dtype=bool),
        np.ascontiguousarray(progress_m, dtype=np.float64).reshape(1, n_egos),
        np.ascontiguousarray(
            np.asarray(intention).reshape(1, n, 3) if with_intention else _NO_INTENTION,
            dtype=np.float64,
        ),
        with_intention,
        float(range_m),
    )
    return out[0]


_NO_INTENTION = np.zeros((1, 0, 3))
"""``_fill_observations``' intention operand without a model (never read)."""


def build_observations_batched(
    ego_rows: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    present: np.ndarray,
    progress_m: np.ndarray,
    ego_y_m: np.ndarray,
    intention: np.ndarray | None,
    k_neighbours: int,
    range_m: float,
) -> np.ndarray:
    """:func:`build_observations` of the egos of B worlds at once (the vectorized engine's).

    Args:
        ego_rows: (B, A) rows of the egos in each world's vehicle arrays.
        position: (B, N, 2) positions [m]; ``velocity``, ``acceleration``: (B, N, 2).
        present: (B, N) bool, the rows that hold a vehicle on the road (others are ignored).
        progress_m: (B, A) the ego rows' x [m]; ``ego_y_m``: (B, A) their y [m].
        intention: (B, N, 3) intention probabilities, or None.
        k_neighbours: K; ``range_m``: observation range [m].

    Returns:
        (B, A, 1 + K, 10) float32 observations.
    """
    n_worlds, n_egos = np.shape(ego_rows)
    out = np.zeros((n_worlds, n_egos, 1 + k_neighbours, N_FEATURES), dtype=np.float32)
    if n_egos == 0 or n_worlds == 0:
        return out
    with_intention = intention is not None
    _fill_observations(
        out,
        np.ascontiguousarray(ego_rows, dtype=np.int64),
        np.ascontiguousarray(ego_y_m, dtype=np.float64),
        np.ascontiguousarray(position, dtype=np.float64),
        np.ascontiguousarray(velocity, dtype=np.float64),
        np.ascontiguousarray(acceleration, dtype=np.float64),
        np.ascontiguousarray(present, dtype=np.bool_),
        np.ascontiguousarray(progress_m, dtype=np.float64),
        np.ascontiguousarray(
            intention if with_intention else np.zeros((n_worlds, 0, 3)), dtype=np.float64
        ),
        with_intention,
        float(range_m),
    )
    return out


@njit(cache=True)
def _fill_observations(
    out: np.ndarray,
    ego_rows: np.ndarray,
    ego_y: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    present: np.ndarray,
    progress_m: np.ndarray,
    intention: np.ndarray,
    with_intention: bool,
    range_m: float,
) -> None:
    """The rows of :func:`build_observations_batched`, world by world and ego by ego, into
    the zeroed ``out``.

    A compiled loop, because per ego it is a distance sort of a few dozen vehicles: as
    whole-array NumPy (hypot, argsort, take_along_axis, masked writes) it cost ~20 calls per
    step, most of the observation's time at B = 1. The values are the same bits (``hypot`` is
    libm's in both; the stable sort keeps equal distances in row order).
    """
    n_worlds, n = position.shape[0], position.shape[1]
    k = min(out.shape[2] - 1, n - 1)
    dist = np.empty(n)
    for b in range(n_worlds):
        for a in range(ego_rows.shape[1]):
            r = ego_rows[b, a]
            ex, ey = position[b, r, 0], position[b, r, 1]
            out[b, a, 0, 0] = 1.0
            out[b, a, 0, 1] = progress_m[b, a]
            out[b, a, 0, 2] = ego_y[b, a]
            out[b, a, 0, 3], out[b, a, 0, 4] = velocity[b, r, 0], velocity[b, r, 1]
            out[b, a, 0, 5], out[b, a, 0, 6] = acceleration[b, r, 0], acceleration[b, r, 1]
            if k <= 0:
                continue
            for j in range(n):
                d = math.hypot(position[b, j, 0] - ex, position[b, j, 1] - ey)
                dist[j] = np.inf if (j == r or not present[b, j] or d > range_m) else d
            nearest = np.argsort(dist, kind="mergesort")
            for t in range(k):
                j = nearest[t]
                if not np.isfinite(dist[j]):
                    continue  # absent rows stay zero
                row = out[b, a, 1 + t]
                row[0] = 1.0
                row[1], row[2] = position[b, j, 0] - ex, position[b, j, 1] - ey
                row[3], row[4] = velocity[b, j, 0], velocity[b, j, 1]
                row[5], row[6] = acceleration[b, j, 0], acceleration[b, j, 1]
                if with_intention:
                    row[7], row[8], row[9] = (
                        intention[b, j, 0],
                        intention[b, j, 1],
                        intention[b, j, 2],
                    )
