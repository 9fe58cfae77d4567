"""The feature layout of intention inference: L = 3 × 3 region vectors per time step.

Around the *target* vehicle (the one whose intention is inferred) the road is cut into a grid
of 3 lanes (left / own / right, by lane id: ``lane − 1``, ``lane``, ``lane + 1``; lane 0 is the
leftmost) × 3 longitudinal regions (behind / alongside / ahead), ``L = 9`` regions in
lane-major order (:data:`REGIONS`). Region 4 (own lane, alongside) is the target itself.

Each region holds the **nearest vehicle in it** (smallest ``|dx|``), described by the
:data:`REGION_FEATURES` block, relative to the target in the road frame:

=============  =================================================================
``presence``   1 when a vehicle is in the region (always 1 for the target's own region)
``dx_m``       longitudinal offset of its centre, + ahead [m]
``dy_m``       lateral offset, + to the right (towards higher lane ids) [m]
``dvx_mps``    longitudinal speed difference, neighbour − target [m/s]
``dvy_mps``    lateral speed difference [m/s]
=============  =================================================================

Absent regions are all zeros. The target's own state is the :data:`EGO_FEATURES` block (15):
lateral offset from its lane centre [m, + right], lateral speed vy [m/s, + right], heading
relative to the road [rad, + right], speed [m/s], longitudinal acceleration [m/s²], whether a
lane exists to its left / right (0 or 1), and the occupancy (0 or 1) of the 8 regions around
it.

The region vector the models see is ``v_t^i = [region block of i | ego block]`` (``d = 5 + 15
= 20``): the target's own block is repeated in every region, so the attention-weighted sum
``z_t = Σ_i α_t^i v_t^i`` of eq. (1) always carries it unchanged (the weights sum to one), next
to the attention-weighted view of the neighbours. The occupancy flags are there because S-TA
masks absent regions out of its softmax: without them ``z_t`` could not tell an empty
adjacent lane — the strongest invitation to change lanes — from an unobserved one. The stored
datasets keep the two blocks apart (:func:`region_vectors` joins them) to avoid repeating the
ego block nine times on disk.

Region bounds: *alongside* is ``|dx| ≤ alongside_m``, *ahead*/*behind* reach ``range_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LANES: tuple[str, ...] = ("left", "own", "right")
LONGITUDINAL: tuple[str, ...] = ("behind", "alongside", "ahead")
REGIONS: tuple[str, ...] = tuple(f"{lane}_{lon}" for lane in LANES for lon in LONGITUDINAL)
"""Region names in feature order (lane-major); ``REGIONS[EGO_REGION] == "own_alongside"``."""
EGO_REGION = 4
"""Index of the target's own region (own lane, alongside)."""
N_REGIONS = len(REGIONS)
REGION_FEATURES: tuple[str, ...] = ("presence", "dx_m", "dy_m", "dvx_mps", "dvy_mps")
NEIGHBOUR_REGIONS: tuple[int, ...] = tuple(r for r in range(len(REGIONS)) if r != EGO_REGION)
"""Indices of the 8 regions around the target."""
EGO_FEATURES: tuple[str, ...] = (
    "lateral_offset_m",
    "vy_mps",
    "heading_rad",
    "speed_mps",
    "ax_mps2",
    "left_lane",
    "right_lane",
    *(f"occupied_{REGIONS[r]}" for r in NEIGHBOUR_REGIONS),
)
REGION_DIM = len(REGION_FEATURES)
EGO_DIM = len(EGO_FEATURES)
FEATURE_DIM = REGION_DIM + EGO_DIM
"""Width d of a region vector as the models see it."""
PRESENCE = REGION_FEATURES.index("presence")
"""Index of the presence channel in a region vector."""

CLASSES: tuple[str, ...] = ("left", "keep", "right")
"""Intention classes, in label / probability-column order (the env's maneuver order)."""
LEFT, KEEP, RIGHT = 0, 1, 2


@dataclass(frozen=True)
class FeatureConfig:
    """Geometry of the region grid (units in brackets)."""

    alongside_m: float = 5.0
    """Half-length of the *alongside* regions: ``|dx| ≤ alongside_m`` [m]."""
    range_m: float = 60.0
    """Longitudinal reach of the *ahead* and *behind* regions [m]."""

    def __post_init__(self) -> None:
        if not 0 < self.alongside_m < self.range_m:
            raise ValueError(
                f"need 0 < alongside_m < range_m, got {self.alongside_m} and {self.range_m}"
            )


def step_features(
    s: FloatArray,
    y: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    ax: FloatArray,
    lane: IntArray,
    lateral_offset: FloatArray,
    lanes_count: IntArray | int,
    config: FeatureConfig | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Region and ego blocks of every vehicle of one time step, vectorised (O(N²) memory).

    Args:
        s: (N,) longitudinal position along the road [m].
        y: (N,) lateral position, + to the right (towards higher lane ids) [m].
        vx: (N,) longitudinal velocity [m/s].
        vy: (N,) lateral velocity, + right [m/s].
        heading: (N,) heading relative to the road direction, + right [rad].
        speed: (N,) speed [m/s].
        ax: (N,) longitudinal acceleration [m/s²].
        lane: (N,) lane id, 0 = leftmost; negative = unknown (the vehicle then sees no region
            but its own, and is seen by nobody).
        lateral_offset: (N,) lateral offset from the centre of the vehicle's lane, + right [m].
        lanes_count: number of lanes (scalar or (N,)), for the left/right-lane flags.
        config: region geometry.

    Returns:
        ``regions`` (N, L, 5) and ``ego`` (N, 15), float32, in the order of :data:`REGIONS`,
        :data:`REGION_FEATURES` and :data:`EGO_FEATURES`.
    """
    cfg = config or FeatureConfig()
    s, y, vx, vy = (np.asarray(a, dtype=np.float64) for a in (s, y, vx, vy))
    lane = np.asarray(lane, dtype=np.int64)
    n = s.shape[0]
    for name, arr in (("y", y), ("vx", vx), ("vy", vy), ("lane", lane)):
        if arr.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    regions = np.zeros((n, N_REGIONS, REGION_DIM), dtype=np.float32)
    regions[:, EGO_REGION, PRESENCE] = 1.0
    ego = np.empty((n, EGO_DIM), dtype=np.float32)
    count = np.broadcast_to(np.asarray(lanes_count, dtype=np.int64), (n,))
    ego[:, 0] = lateral_offset
    ego[:, 1] = vy
    ego[:, 2] = heading
    ego[:, 3] = speed
    ego[:, 4] = ax
    ego[:, 5] = lane > 0
    ego[:, 6] = (lane >= 0) & (lane < count - 1)
    ego[:, 7:] = 0.0
    if n < 2:
        return regions, ego
    dx = s[None, :] - s[:, None]  # (target, other)
    dl = lane[None, :] - lane[:, None]
    known = (lane >= 0)[:, None] & (lane >= 0)[None, :]
    adx = np.abs(dx)
    valid = known & (np.abs(dl) <= 1) & (adx <= cfg.range_m)
    np.fill_diagonal(valid, False)
    lon = np.where(dx < -cfg.alongside_m, 0, np.where(dx > cfg.alongside_m, 2, 1))
    region = (dl + 1) * 3 + lon
    dist = np.where(valid, adx, np.inf)
    rows = np.arange(n)
    for r in range(N_REGIONS):
        if r == EGO_REGION:
            continue
        d_r = np.where(region == r, dist, np.inf)
        j = np.argmin(d_r, axis=1)
        present = np.isfinite(d_r[rows, j])
        if not present.any():
            continue
        i, j = rows[present], j[present]
        regions[i, r, 0] = 1.0
        regions[i, r, 1] = dx[i, j]
        regions[i, r, 2] = y[j] - y[i]
        regions[i, r, 3] = vx[j] - vx[i]
        regions[i, r, 4] = vy[j] - vy[i]
    ego[:, 7:] = regions[:, list(NEIGHBOUR_REGIONS), PRESENCE]
    return regions, ego


def motion_from_states(
    s: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    previous: FloatArray,
    fresh: NDArray[np.bool_],
    dt_s: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Velocity and acceleration of N vehicles from two consecutive states (env and attachment).

    The velocity is the finite difference of the position over the last step — highway-env's
    bicycle model moves along ``heading + slip``, so ``speed·sin(heading)`` would lag the real
    lateral motion of a lane change; a vehicle without a previous state (``fresh``) falls back
    to ``speed·(cos, sin)(heading)`` and zero acceleration.

    Args:
        s: (N,) longitudinal positions [m].
        y: (N,) lateral positions [m].
        heading: (N,) headings relative to the road [rad].
        speed: (N,) speeds [m/s].
        previous: (N, 3) the previous step's ``(s, y, speed)``; ignored where ``fresh``.
        fresh: (N,) no previous state.
        dt_s: step [s].

    Returns:
        ``vx``, ``vy`` [m/s] and longitudinal acceleration ``ax`` [m/s²], each (N,).
    """
    vx = np.where(fresh, speed * np.cos(heading), (s - previous[:, 0]) / dt_s)
    vy = np.where(fresh, speed * np.sin(heading), (y - previous[:, 1]) / dt_s)
    ax = np.where(fresh, 0.0, (speed - previous[:, 2]) / dt_s)
    return vx, vy, ax


def region_vectors(regions: np.ndarray, ego: np.ndarray) -> np.ndarray:
    """Join the two blocks into the models' input ``x`` (the ego block repeated per region).

    Args:
        regions: (..., T, L, 5) region blocks.
        ego: (..., T, 15) ego blocks.

    Returns:
        (..., T, L, 20) region vectors, same dtype as ``regions``.
    """
    regions = np.asarray(regions)
    ego = np.asarray(ego, dtype=regions.dtype)
    if regions.shape[:-2] != ego.shape[:-1]:
        raise ValueError(f"regions {regions.shape} and ego {ego.shape} do not match")
    tiled = np.broadcast_to(ego[..., None, :], (*regions.shape[:-1], ego.shape[-1]))
    return np.concatenate([regions, tiled], axis=-1)


def presence_mask(regions: np.ndarray) -> np.ndarray:
    """(..., L) boolean mask of the regions holding a vehicle (presence channel > 0.5)."""
    return np.asarray(regions)[..., PRESENCE] > 0.5
