"""highway-env's collision test (``RoadObject.handle_collisions``) on arrays of vehicle pairs.

highway-env checks every pair ``(i, j)``, ``i`` before ``j`` in ``road.vehicles``, with

1. a circle pre-check: no collision if ``|p_j − p_i| > (diag_i + diag_j)/2 + v_i·dt``;
2. the separating-axis test of ``utils.are_polygons_intersecting`` on the two oriented
   rectangles, also swept by their displacements ``v·dt``: ``intersecting`` (the boxes overlap
   now), ``will_intersect`` (they overlap once displaced) and the minimum translation.

A ``will_intersect`` pair gets impacts ``±translation/2`` (applied at the next step, which
marks both crashed); an ``intersecting`` pair is crashed at once. Pairs are processed in list
order, so a later pair overwrites an earlier impact of the same vehicle.

Here the O(N²) pair loop becomes a sort-and-sweep broad phase along x per world (only pairs
closer in x than the largest pre-check radius survive), then the exact pre-check and a
vectorized separating-axis test on the survivors. The SAT is written out because it must
reproduce highway-env's swept test and translation exactly; socialrow's metrics overlap code
answers a different question (intersection areas).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from socialrow.envs.vectorized.neighbours import argsort_rows
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray


def rectangle_polygons(
    x: FloatArray, y: FloatArray, heading: FloatArray, length_m: float, width_m: float
) -> FloatArray:
    """``RoadObject.polygon()`` without the closing point: ``(K, 4, 2)`` corners [m]."""
    local = np.array(
        [
            [-length_m / 2, -width_m / 2],
            [-length_m / 2, +width_m / 2],
            [+length_m / 2, +width_m / 2],
            [+length_m / 2, -width_m / 2],
        ]
    )
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    px = c * local[:, 0] + (-s) * local[:, 1] + x[:, None]
    py = s * local[:, 0] + c * local[:, 1] + y[:, None]
    return np.stack([px, py], axis=-1)


def polygons_intersecting(
    a: FloatArray, b: FloatArray, displacement_a: FloatArray, displacement_b: FloatArray
) -> tuple[BoolArray, BoolArray, FloatArray]:
    """``utils.are_polygons_intersecting`` for K pairs of quadrilaterals at once.

    Pairs already separated along one of ``a``'s first two edge normals once ``a`` is swept by
    the relative displacement are answered (False, False, 0) without the other six axes: a
    separating swept axis separates the unswept polygons too, so highway-env's loop returns
    the same; only the others go through the full test.

    Args:
        a: ``(K, 4, 2)`` corners of the first polygons [m].
        b: ``(K, 4, 2)`` corners of the second polygons [m].
        displacement_a: ``(K, 2)`` displacement of ``a`` over the step [m].
        displacement_b: ``(K, 2)`` displacement of ``b`` [m].

    Returns:
        ``(intersecting, will_intersect, translation)``: ``(K,)``, ``(K,)`` and ``(K, 2)``
        (the translation is 0 where ``will_intersect`` is False).
    """
    k = a.shape[0]
    intersecting = np.zeros(k, dtype=bool)
    will_intersect = np.zeros(k, dtype=bool)
    translation = np.zeros((k, 2))
    rel = displacement_a - displacement_b
    # the full test's axes 0 and 1 (a's first two edge normals), both at once: (K, 2) arrays,
    # the same operations on the same operands as the full test
    p1, p2 = a[:, 0:2], a[:, 1:3]  # (K, 2 edges, 2)
    nx, ny = -p2[..., 1] + p1[..., 1], p2[..., 0] - p1[..., 0]
    norm = np.sqrt(nx**2 + ny**2)
    nx, ny = nx / norm, ny / norm
    proj_a = a[:, None, :, 0] * nx[..., None] + a[:, None, :, 1] * ny[..., None]  # (K, 2, 4)
    proj_b = b[:, None, :, 0] * nx[..., None] + b[:, None, :, 1] * ny[..., None]
    min_a, max_a = proj_a.min(axis=2), proj_a.max(axis=2)  # exact in any order
    min_b, max_b = proj_b.min(axis=2), proj_b.max(axis=2)
    vp = nx * rel[:, 0:1] + ny * rel[:, 1:2]
    min_a = np.where(vp < 0, min_a + vp, min_a)
    max_a = np.where(vp < 0, max_a, max_a + vp)
    separated = (np.where(min_a < min_b, min_b - max_a, min_a - max_b) > 0).any(axis=1)
    rest = np.nonzero(~separated)[0]
    if rest.size:
        hit, will, shift = _full_sat(a[rest], b[rest], displacement_a[rest], displacement_b[rest])
        intersecting[rest], will_intersect[rest], translation[rest] = hit, will, shift
    return intersecting, will_intersect, translation


def _full_sat(
    a: FloatArray, b: FloatArray, displacement_a: FloatArray, displacement_b: FloatArray
) -> tuple[BoolArray, BoolArray, FloatArray]:
    """:func:`polygons_intersecting` over all eight axes."""
    # Layout (axis, point, pair): every reduction runs over a short leading axis, elementwise
    # across the K pairs (NumPy reduces a short trailing axis slowly).
    k = a.shape[0]
    pa = np.ascontiguousarray(np.moveaxis(a, 0, -1))  # (4, 2, K)
    pb = np.ascontiguousarray(np.moveaxis(b, 0, -1))
    # a's edges, then b's, in polygon order, as highway-env loops: edge e runs p[e] -> p[e + 1]
    both = np.concatenate([pa, pb])  # (8, 2, K)
    ahead = np.concatenate([np.roll(pa, -1, axis=0), np.roll(pb, -1, axis=0)])
    nx = -ahead[:, 1] + both[:, 1]  # (8, K)
    ny = ahead[:, 0] - both[:, 0]
    norm = np.sqrt(nx**2 + ny**2)
    nx, ny = nx / norm, ny / norm
    proj_a = pa[None, :, 0] * nx[:, None] + pa[None, :, 1] * ny[:, None]  # (8, 4, K)
    proj_b = pb[None, :, 0] * nx[:, None] + pb[None, :, 1] * ny[:, None]
    min_a, max_a = proj_a.min(axis=1), proj_a.max(axis=1)  # (8, K)
    min_b, max_b = proj_b.min(axis=1), proj_b.max(axis=1)

    def interval_distance(
        lo_a: FloatArray, hi_a: FloatArray, lo_b: FloatArray, hi_b: FloatArray
    ) -> FloatArray:
        out: FloatArray = np.where(lo_a < lo_b, lo_b - hi_a, lo_a - hi_b)
        return out

    intersecting = np.asarray(~(interval_distance(min_a, max_a, min_b, max_b) > 0).any(axis=0))
    rel = (displacement_a - displacement_b).T  # (2, K)
    vp = nx * rel[0] + ny * rel[1]
    min_a = np.where(vp < 0, min_a + vp, min_a)
    max_a = np.where(vp < 0, max_a, max_a + vp)
    distance = interval_distance(min_a, max_a, min_b, max_b)
    will_intersect = np.asarray(~(distance > 0).any(axis=0))
    best = np.argmin(np.abs(distance), axis=0)  # first smallest, as the strict '<' loop
    cols = np.arange(k)
    axis = np.stack([nx[best, cols], ny[best, cols]], axis=1)  # (K, 2)
    centre = (a[:, 0] + a[:, 1] + a[:, 2] + a[:, 3]) / 4 - (
        b[:, 0] + b[:, 1] + b[:, 2] + b[:, 3]
    ) / 4
    sign = np.where(centre[:, 0] * axis[:, 0] + centre[:, 1] * axis[:, 1] > 0, 1.0, -1.0)
    translation = np.abs(distance[best, cols])[:, None] * sign[:, None] * axis
    translation = np.where(will_intersect[:, None], translation, 0.0)
    return intersecting, will_intersect, translation


DENSE_PAIRS = 20_000
"""Up to this many (world, i, j) entries the pre-check is one dense comparison."""


class _UpperMasks(dict[int, NDArray[np.bool_]]):
    """``i < j`` masks ``(N, N)`` by N, built once."""

    def __missing__(self, n: int) -> NDArray[np.bool_]:
        mask = np.triu(np.ones((n, n), dtype=bool), k=1)
        self[n] = mask
        return mask


_UPPER = _UpperMasks()


def candidate_pairs(
    x: FloatArray,
    y: FloatArray,
    speed: FloatArray,
    alive: BoolArray,
    diagonal_m: float,
    dt_s: float,
) -> tuple[IntArray, IntArray, IntArray]:
    """Pairs that pass highway-env's circle pre-check, ``i < j`` in slot order.

    Args:
        x, y: ``(B, N)`` centres [m].
        speed: ``(B, N)`` speeds [m/s].
        alive: ``(B, N)`` vehicles on the road.
        diagonal_m: vehicle diagonal [m] (all vehicles alike).
        dt_s: step [s].

    Returns:
        ``(world, i, j)`` int64 arrays of the surviving pairs, sorted by (world, i, j).
    """
    n_worlds, n = x.shape
    if n < 2:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    if n_worlds * n * n <= DENSE_PAIRS:
        # few vehicles: one dense (B, N, N) comparison costs fewer NumPy calls than the sweep
        dx = x[:, None, :] - x[:, :, None]  # [b, i, j] = x_j - x_i
        dy = y[:, None, :] - y[:, :, None]
        near = ~(np.sqrt(dx * dx + dy * dy) > diagonal_m + speed[:, :, None] * dt_s)
        near &= _UPPER[n] & alive[:, :, None] & alive[:, None, :]
        w, i, j = np.nonzero(near)  # sorted by (world, i, j)
        return w.astype(np.int64), i.astype(np.int64), j.astype(np.int64)
    reach = diagonal_m + np.abs(np.where(alive, speed, 0.0)).max(initial=0.0) * dt_s
    keys = np.where(alive, x, np.inf)
    # the set of close pairs does not depend on how ties are ordered, and they are sorted below
    order = argsort_rows(keys)
    xs = np.take_along_axis(keys, order, axis=1)
    worlds, first, second = [], [], []
    for offset in range(1, n):
        with np.errstate(invalid="ignore"):  # dead slots: inf - inf = nan, never close
            close = (xs[:, offset:] - xs[:, :-offset]) <= reach
        if not close.any():
            break
        bw, p = np.nonzero(close)
        worlds.append(bw)
        first.append(order[bw, p])
        second.append(order[bw, p + offset])
    if not worlds:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    w = np.concatenate(worlds)
    a = np.concatenate(first)
    b = np.concatenate(second)
    i, j = np.minimum(a, b), np.maximum(a, b)
    dx, dy = x[w, j] - x[w, i], y[w, j] - y[w, i]
    dist = np.sqrt(dx * dx + dy * dy)  # np.linalg.norm's formula
    keep = ~(dist > diagonal_m + speed[w, i] * dt_s)
    w, i, j = w[keep], i[keep], j[keep]
    order_pairs = np.lexsort((j, i, w))
    return w[order_pairs], i[order_pairs], j[order_pairs]
