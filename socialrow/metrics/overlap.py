"""Overlap of convex quadrilaterals: broad phase, exact area, separating-axis depth.

Shapes are ``(P, 4, 2)`` corner arrays (see :mod:`socialrow.metrics.geometry`). All functions
are vectorized over the ``P`` pairs.

The intersection area is hand-written rather than shapely's ``intersection``: shapely 2.x
costs about 50 µs per call plus about 8 µs per pair here, most of the env's per-step budget
for a few tens of candidate pairs. The NumPy version has fixed shapes (no per-pair Python and
no variable-length polygons): by Green's theorem the area of ``A ∩ B`` is
``½ ∮ (x dy − y dx)`` over its boundary, and that boundary is made of the parts of A's edges
inside B and the parts of B's edges inside A, each found by clipping the edge's parameter
range against the other shape's four half-planes (Cyrus–Beck). Collinear edges shared by A and
B are counted once, from A, and only when both run the same way (interiors on the same side).
Coordinates are taken relative to one corner of B so that large world coordinates (UTM) do not
cancel catastrophically. The tests check it against shapely on random quadrilaterals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.geometry import FloatArray, IntArray, _as_corners, _signed_areas

# Quadrilaterals with |area| at or below this are degenerate (e.g. a zero-length A_ROW box at
# standstill): they have zero area and overlap nothing. [m²]
DEGENERATE_AREA_M2 = 1e-12

_NEXT = np.array([1, 2, 3, 0])

# Distance [m] below which a vertex counts as lying on a clipping line.
_ON_LINE_M = 1e-9


def _prepare(a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Orients the quads counter-clockwise; returns them and the non-degenerate pair mask."""
    area_a, area_b = _signed_areas(a), _signed_areas(b)
    if (area_a < 0).any():
        a = np.where((area_a < 0)[:, None, None], a[:, ::-1], a)
    if (area_b < 0).any():
        b = np.where((area_b < 0)[:, None, None], b[:, ::-1], b)
    ok = (np.abs(area_a) > DEGENERATE_AREA_M2) & (np.abs(area_b) > DEGENERATE_AREA_M2)
    return a, b, ok


def polygon_overlap_area(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Exact intersection areas of pairs of convex quadrilaterals.

    Args:
        a: ``(P, 4, 2)`` convex quadrilaterals [m], either orientation.
        b: ``(P, 4, 2)`` convex quadrilaterals [m], either orientation.

    Returns:
        ``(P,)`` intersection areas [m²]; 0 for disjoint or touching pairs and whenever either
        quadrilateral is degenerate (area ``<= DEGENERATE_AREA_M2``).

    Raises:
        ValueError: on shapes other than ``(P, 4, 2)`` or NaN/inf.
    """
    qa = _as_corners("a", a)
    qb = _as_corners("b", b, qa.shape[0])
    qa, qb, ok = _prepare(qa, qb)
    out = np.zeros(qa.shape[0])
    if ok.any():
        out[ok] = _overlap_area_ccw(qa[ok], qb[ok])
    return out


def _overlap_area_ccw(a: FloatArray, b: FloatArray) -> FloatArray:
    """Intersection areas of counter-clockwise, non-degenerate convex quads (no checks).

    Both halves of the boundary (A's edges inside B, B's edges inside A) are clipped in one
    batch of ``2P`` rows; arrays are laid out plane-major and contiguous, ``(clip plane k,
    vertex v, row)``, and the size-4 reductions are written out, because NumPy's per-call
    overhead and strided access, not the arithmetic, dominate at these sizes. Each value is
    computed by the same operations as in the straightforward form (``t = −d / (d_next −
    d)`` as ``d / (d − d_next)``, which is the same number in IEEE arithmetic).
    """
    p = a.shape[0]
    ref = b[:, :1, :].transpose(1, 2, 0)  # (1, 2, P)
    # (4 vertices, 2 coords, 2P), contiguous: A's rows then B's (poly), B's then A's (clip)
    poly = np.empty((4, 2, 2 * p))
    np.subtract(a.transpose(1, 2, 0), ref, out=poly[:, :, :p])
    np.subtract(b.transpose(1, 2, 0), ref, out=poly[:, :, p:])
    clip = np.concatenate([poly[:, :, p:], poly[:, :, :p]], axis=2)
    px, py = poly[:, 0], poly[:, 1]  # (4, 2P)
    ex, ey = _rolled_diff(px), _rolled_diff(py)  # edge v: vertex v -> v+1
    cx, cy = clip[:, 0, None], clip[:, 1, None]  # (4 planes, 1, 2P)
    cex, cey = _rolled_diff(cx), _rolled_diff(cy)
    d = cex * (py - cy) - cey * (px - cx)  # (4 planes, 4 vertices, 2P): >= 0 inside plane k
    # Snap vertices within _ON_LINE_M of a plane onto it, so that an edge shared by A and B
    # is recognised as such by both halves despite rounding (rotated scenes).
    np.copyto(d, 0.0, where=np.abs(d) <= _ON_LINE_M * np.hypot(cex, cey))
    back = np.empty_like(d)  # d - d_next = -(d_next - d) along edge v, exactly
    np.subtract(d[:, :3], d[:, 1:], out=back[:, :3])
    np.subtract(d[:, 3], d[:, 0], out=back[:, 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = d / back  # = -d / (d_next - d)
    enter = np.where(back < 0, t, 0.0)
    leave = np.where(back > 0, t, 1.0)
    t0 = np.maximum(np.maximum(enter[0], enter[1]), np.maximum(enter[2], enter[3]))  # (4, 2P)
    t1 = np.minimum(np.minimum(leave[0], leave[1]), np.minimum(leave[2], leave[3]))
    keep = t1 > t0
    # Edges parallel to a plane are cut away if outside it, or if on it unless they are A's
    # edges running the same way as B's edge there (shared boundary, counted once).
    parallel = back == 0
    if parallel.any():
        on_or_out = d <= 0
        same_way = ex * cex + ey * cey > 0
        same_way[:, :, p:] = False
        cut = parallel & on_or_out & ~((d == 0) & same_way)
        cut_any = (cut[0] | cut[1]) | (cut[2] | cut[3])
        keep &= ~cut_any
    x0, y0 = px + t0 * ex, py + t0 * ey
    x1, y1 = px + t1 * ex, py + t1 * ey
    term = np.where(keep, x0 * y1 - x1 * y0, 0.0)  # (4 edges, 2P)
    total = (term[0] + term[1]) + (term[2] + term[3])
    area: FloatArray = np.maximum(0.5 * (total[:p] + total[p:]), 0.0)
    return area


def _rolled_diff(v: FloatArray) -> FloatArray:
    """``v[_NEXT] − v`` along the first axis (4 vertices): edge vectors, contiguous."""
    out = np.empty_like(v)
    np.subtract(v[1:], v[:3], out=out[:3])
    np.subtract(v[0], v[3], out=out[3])
    return out


def penetration_depth(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Penetration depth of pairs of convex quadrilaterals by the separating axis theorem.

    For each edge normal ``u`` of both shapes (for rectangles: the four distinct normals)
    the shortest shift along ``u`` that separates the projections is
    ``min(max_a − min_b, max_b − min_a)``; the depth is the smallest such shift over all
    normals, i.e. the length of the minimum translation that pulls the shapes apart (a
    footprint centred in a box of its own width has depth = that width).

    Args:
        a: ``(P, 4, 2)`` convex quadrilaterals [m], either orientation.
        b: ``(P, 4, 2)`` convex quadrilaterals [m], either orientation.

    Returns:
        ``(P,)`` depths [m]; 0 for disjoint or touching pairs and for degenerate shapes.

    Raises:
        ValueError: on shapes other than ``(P, 4, 2)`` or NaN/inf.
    """
    qa = _as_corners("a", a)
    qb = _as_corners("b", b, qa.shape[0])
    qa, qb, ok = _prepare(qa, qb)
    out = np.zeros(qa.shape[0])
    if ok.any():
        out[ok] = _penetration_depth_ccw(qa[ok], qb[ok])
    return out


def _penetration_depth_ccw(a: FloatArray, b: FloatArray) -> FloatArray:
    """SAT depth of non-degenerate convex quads (no checks; plane-major like the area)."""
    p = a.shape[0]
    ref = b[:, :1, :].transpose(2, 1, 0)  # (2, 1, P)
    q = np.empty((2, 2, 4, p))  # (shape, coord, vertex, P), contiguous
    np.subtract(a.transpose(2, 1, 0), ref, out=q[0])
    np.subtract(b.transpose(2, 1, 0), ref, out=q[1])
    ax, ay, bx, by = q[0, 0], q[0, 1], q[1, 0], q[1, 1]  # (4, P)
    ex = np.concatenate([_rolled_diff(ax), _rolled_diff(bx)])  # (8 edges, P)
    ey = np.concatenate([_rolled_diff(ay), _rolled_diff(by)])
    norm = np.hypot(ex, ey)
    valid = norm > 1e-12
    scale = np.where(valid, norm, 1.0)
    nx, ny = -ey / scale, ex / scale  # (8 axes, P) unit normals
    # projections (4 vertices, 8 axes, P): vertex-major, so that each vertex's is contiguous
    pa = nx * ax[:, None] + ny * ay[:, None]
    pb = nx * bx[:, None] + ny * by[:, None]
    a_hi = np.maximum(np.maximum(pa[0], pa[1]), np.maximum(pa[2], pa[3]))
    a_lo = np.minimum(np.minimum(pa[0], pa[1]), np.minimum(pa[2], pa[3]))
    b_hi = np.maximum(np.maximum(pb[0], pb[1]), np.maximum(pb[2], pb[3]))
    b_lo = np.minimum(np.minimum(pb[0], pb[1]), np.minimum(pb[2], pb[3]))
    push = np.minimum(a_hi - b_lo, b_hi - a_lo)  # shortest shift separating them along the axis
    out: FloatArray = np.maximum(np.where(valid, push, np.inf).min(axis=0), 0.0)
    return out


def candidate_pairs(
    corners_a: ArrayLike, corners_b: ArrayLike, *, exclude_self: bool = False
) -> tuple[IntArray, IntArray]:
    """Axis-aligned bounding-box broad phase between two sets of quadrilaterals.

    Sort and sweep: ``b``'s boxes are sorted along the world axis on which they spread most,
    each ``a`` box takes the run of ``b`` boxes that can reach it along that axis, and the
    full bounding-box test filters that run. Cost O((N + M) log M + candidates).

    Args:
        corners_a: ``(N, 4, 2)`` shapes [m].
        corners_b: ``(M, 4, 2)`` shapes [m].
        exclude_self: drop the pairs ``i == j`` (when ``a`` and ``b`` describe the same N
            objects, e.g. boxes and footprints of the same vehicles).

    Returns:
        ``(ia, ib)``: int64 index arrays of the pairs whose bounding boxes overlap or touch,
        sorted by ``ia`` then ``ib``.

    Raises:
        ValueError: on bad shapes, NaN/inf, or ``exclude_self`` with ``N != M``.
    """
    qa = _as_corners("corners_a", corners_a)
    qb = _as_corners("corners_b", corners_b)
    if exclude_self and qa.shape[0] != qb.shape[0]:
        raise ValueError(
            f"exclude_self needs sets of one size, got {qa.shape[0]} and {qb.shape[0]}"
        )
    ia, ib = _candidate_pairs(qa, qb, exclude_self)
    order = np.lexsort((ib, ia))
    return ia[order], ib[order]


def _bounds(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(x_min, x_max, y_min, y_max)`` of ``(N, 4, 2)`` quads, each ``(N,)``."""
    lo = np.minimum.reduce(q, axis=1)  # the ufunc's reduce: half the cost of q.min(axis=1)
    hi = np.maximum.reduce(q, axis=1)
    return lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]


_DENSE_PAIRS = 1024
"""Up to this many ``a × b`` pairs the broad phase compares every pair (no sort)."""


def _candidate_pairs(a: FloatArray, b: FloatArray, exclude_self: bool) -> tuple[IntArray, IntArray]:
    """:func:`candidate_pairs` on validated arrays, unsorted (ordered by ``ia``)."""
    n, m = a.shape[0], b.shape[0]
    if n == 0 or m == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    alx, ahx, aly, ahy = _bounds(a)
    blx, bhx, bly, bhy = _bounds(b)
    if n * m <= _DENSE_PAIRS:
        # Few boxes (a quiet road): one dense comparison beats sorting, in the same order.
        hit = (alx[:, None] <= bhx[None, :]) & (blx[None, :] <= ahx[:, None])
        hit &= (aly[:, None] <= bhy[None, :]) & (bly[None, :] <= ahy[:, None])
        if exclude_self:
            np.fill_diagonal(hit, False)
        ia, ib = np.nonzero(hit)
        return ia.astype(np.int64, copy=False), ib.astype(np.int64, copy=False)
    if bhx.max() - blx.min() >= bhy.max() - bly.min():
        a_lo, a_hi, b_lo, b_hi = alx, ahx, blx, bhx
    else:
        a_lo, a_hi, b_lo, b_hi = aly, ahy, bly, bhy
    order = np.argsort(b_lo)
    sorted_lo = b_lo[order]
    reach = float((b_hi - b_lo).max())  # a b box overlapping [a_lo, a_hi] starts after a_lo-reach
    start = np.searchsorted(sorted_lo, a_lo - reach, side="left")
    count = np.searchsorted(sorted_lo, a_hi, side="right") - start
    ia = np.repeat(np.arange(n, dtype=np.int64), count)
    offset = np.arange(ia.shape[0]) - np.repeat(np.cumsum(count) - count - start, count)
    ib = order[offset].astype(np.int64)
    hit = (alx[ia] <= bhx[ib]) & (blx[ib] <= ahx[ia]) & (aly[ia] <= bhy[ib]) & (bly[ib] <= ahy[ia])
    if exclude_self:
        hit &= ia != ib
    return ia[hit], ib[hit]


Bounds = tuple[FloatArray, FloatArray, FloatArray, FloatArray]
"""``(x_min, x_max, y_min, y_max)`` of N shapes, each ``(N,)`` [m] (see :func:`_bounds`)."""


def _candidate_pairs_grouped(
    a: Bounds,
    a_group: IntArray,
    b: Bounds,
    b_group: IntArray,
    *,
    margin_m: float = 1.0,
) -> tuple[IntArray, IntArray]:
    """:func:`candidate_pairs` within groups (e.g. the frames of a batch), all groups at once.

    The pairs are exactly those of ``a`` and ``b`` shapes in one group whose bounding boxes
    overlap or touch (the same test as :func:`candidate_pairs`, so a group gives the pairs
    that :func:`candidate_pairs` gives on that group alone). One sort and sweep serves every
    group: ``b``'s boxes are keyed by ``group · span + (lower bound − min)`` along the world
    axis on which they spread most, so that the groups occupy disjoint key ranges; each ``a``
    box takes the run of keys that can reach it, widened by ``margin_m`` so that the rounding
    of the keys never drops a pair, and the exact bounding-box test filters the run.

    Args:
        a: bounding boxes of N shapes (:func:`_bounds` of their corners).
        a_group: ``(N,)`` non-negative group of each ``a`` shape.
        b: bounding boxes of M shapes.
        b_group: ``(M,)`` non-negative group of each ``b`` shape.
        margin_m: widening of the sweep window [m] (a superset only: it costs candidates,
            never changes the result).

    Returns:
        ``(ia, ib)``: int64 rows of the pairs, ordered by ``ia``.
    """
    alx, ahx, aly, ahy = a
    blx, bhx, bly, bhy = b
    n, m = alx.shape[0], blx.shape[0]
    if n == 0 or m == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy()
    x_min, y_min = float(blx.min()), float(bly.min())
    x_spread, y_spread = float(bhx.max()) - x_min, float(bhy.max()) - y_min
    if x_spread >= y_spread:
        a_lo, a_hi, b_lo, b_hi, base, spread = alx, ahx, blx, bhx, x_min, x_spread
    else:
        a_lo, a_hi, b_lo, b_hi, base, spread = aly, ahy, bly, bhy, y_min, y_spread
    reach = float((b_hi - b_lo).max())
    span = float(np.ceil(spread + reach + 2.0 * margin_m + 1.0))
    b_key = b_group * span + (b_lo - base)
    order = np.argsort(b_key)
    sorted_key = b_key[order]
    a_base = a_group * span
    lo = a_base + np.clip(a_lo - (reach + margin_m) - base, 0.0, spread)
    hi = a_base + np.clip(a_hi + margin_m - base, 0.0, spread)
    start = np.searchsorted(sorted_key, lo, side="left")
    count = np.searchsorted(sorted_key, hi, side="right") - start
    offset = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count - start, count)
    # The bounding-box test across the sweep first (it rejects most candidates, those in other
    # lanes), with a's bounds expanded by np.repeat and b's pre-sorted: cheaper than gathers.
    if x_spread >= y_spread:
        a_min, a_max, b_min, b_max = aly, ahy, bly[order], bhy[order]
    else:
        a_min, a_max, b_min, b_max = alx, ahx, blx[order], bhx[order]
    near = (np.repeat(a_min, count) <= b_max[offset]) & (b_min[offset] <= np.repeat(a_max, count))
    ia = np.repeat(np.arange(n, dtype=np.int64), count)[near]
    ib = order[offset[near]].astype(np.int64)
    same = (alx[ia] <= bhx[ib]) & (blx[ib] <= ahx[ia]) & (aly[ia] <= bhy[ib]) & (bly[ib] <= ahy[ia])
    same &= a_group[ia] == b_group[ib]
    return ia[same], ib[same]
