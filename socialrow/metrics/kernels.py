"""Compiled (numba) loops of the batched scoring path (:mod:`socialrow.metrics.batch`) and of
the readers' motion window.

The kernels: each frame's A_ROW overlaps (:func:`frame_overlaps`), the boxes and footprints
(:func:`arow_geometry`), the same-lane leaders (:func:`lane_leaders`), the recorder's vehicle
slots (:func:`assign_slots`) and accumulators (:func:`record_samples`), and the central
differences that derive heading and speed from motion (:func:`motion_window`).

Why hand-written loops: a recording's batch holds thousands of frames of a few dozen
vehicles. The NumPy formulation of the A_ROW overlap test
(:func:`~socialrow.metrics.overlap._candidate_pairs_grouped`, then
:func:`~socialrow.metrics.violations._overlapping_pairs` with the Cyrus–Beck area
:func:`~socialrow.metrics.overlap._overlap_area_ccw` and the SAT depth
:func:`~socialrow.metrics.overlap._penetration_depth_ccw`) works on ``(planes, vertices,
pairs)`` temporaries: dozens of passes over memory per candidate pair, and a sort of the whole
batch for the broad phase. It was half of ``socialrow score``'s time. The same arithmetic as
one loop over each frame's pairs keeps every value in registers.

Bit for bit: each loop performs the very operations of the NumPy functions it replaces, in the
same order and with the same parenthesisation (numba without ``fastmath`` neither
reassociates nor fuses multiply-adds), and ``math.hypot`` is libm's ``hypot``, which NumPy's
``np.hypot`` calls too. ``np.maximum(a, b)`` / ``np.minimum(a, b)`` return ``b`` on ties
(``-0.0`` vs ``0.0``), so the loops write them as ``a if a > b else b`` / ``a if a < b else
b`` (no NaN reaches them: the inputs are finite). ``tests/metrics/test_kernels.py`` compares
every kernel with the NumPy functions, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.overlap import _ON_LINE_M

_DENSE_ROWS = 24
"""Frames with up to this many rows test every (box, footprint) pair; larger ones sweep."""
_SWEEP_MARGIN_M = 1.0
"""Widening of a sweep window [m]: a superset only (the exact bounding-box test decides), so
that rounding in ``lower bound − reach`` never drops a pair."""


@njit(cache=True, inline="always")
def _max(a: float, b: float) -> float:
    """``np.maximum`` of two finite floats (``b`` on ties)."""
    return a if a > b else b


@njit(cache=True, inline="always")
def _min(a: float, b: float) -> float:
    """``np.minimum`` of two finite floats (``b`` on ties)."""
    return a if a < b else b


@njit(cache=True, inline="always")
def _snapped(abs_d: float, ex: float, ey: float) -> int:
    """Whether ``abs_d <= _ON_LINE_M * hypot(ex, ey)`` as computed (1) or not (0), decided
    without the hypot where bounds suffice, else -1.

    ``max(|ex|, |ey|) <= hypot <= |ex| + |ey|``, and each rounding moves a value by at most
    one part in 2⁵²: twice the upper bound exceeds the computed tolerance, half the lower
    bound stays below it (``2 * _ON_LINE_M`` and ``0.5 * _ON_LINE_M`` are exact scalings).
    Edges shorter than 1e-200 m (where the bounds could underflow) always take the hypot.
    """
    s = abs(ex) + abs(ey)
    if s < 1e-200:
        return -1
    if abs_d > (2.0 * _ON_LINE_M) * s:
        return 0
    if abs_d <= (0.5 * _ON_LINE_M) * max(abs(ex), abs(ey)):
        return 1
    return -1


_PUSH_SLACK = 1e-9
"""Margin of :func:`quad_penetration_depth`'s estimates, relative to the largest coordinate
(at least 1 m): the estimate of a push is within ~1e-15 of that scale of the exact push."""

_SCRATCH = 64
"""Floats of scratch space the per-pair functions need (one buffer per kernel call, so that
no pair allocates)."""


@njit(cache=True)
def _half_boundary(w: FloatArray, p: int, c: int, shared_counts: bool) -> float:
    """Twice the signed area swept by the parts of quad ``p``'s edges inside quad ``c``: one
    half of :func:`~socialrow.metrics.overlap._overlap_area_ccw`'s ``total``.

    The quads' coordinates (counter-clockwise, relative to one reference point) are in the
    scratch ``w``: x at ``w[q : q + 4]``, y at ``w[q + 4 : q + 8]`` for ``q`` = ``p``, ``c``;
    ``shared_counts`` for A's half (A's edges lying on a same-way edge of B count);
    ``w[16:64]`` is work space.
    """
    d, back, ce, el = 16, 32, 48, 56  # d[k, v], back[k, v], (cex, cey)[k], (enter, leave)[k]
    for k in range(4):
        k1 = (k + 1) % 4
        cex = w[c + k1] - w[c + k]
        cey = w[c + 4 + k1] - w[c + 4 + k]
        w[ce + k], w[ce + 4 + k] = cex, cey
        # The snap test |d| <= _ON_LINE_M * hypot(cex, cey), with hypot (9 ns) only where
        # |d| falls between bounds of the tolerance that decide it otherwise (see _snapped).
        tol = -1.0
        for v in range(4):
            dv = cex * (w[p + 4 + v] - w[c + 4 + k]) - cey * (w[p + v] - w[c + k])
            snap = _snapped(abs(dv), cex, cey)
            if snap < 0:
                if tol < 0:
                    tol = _ON_LINE_M * math.hypot(cex, cey)
                snap = 1 if abs(dv) <= tol else 0
            w[d + 4 * k + v] = 0.0 if snap == 1 else dv
    for k in range(4):
        for v in range(4):
            w[back + 4 * k + v] = w[d + 4 * k + v] - w[d + 4 * k + (v + 1) % 4]
    total = 0.0
    pair = 0.0
    for v in range(4):
        v1 = (v + 1) % 4
        ex = w[p + v1] - w[p + v]
        ey = w[p + 4 + v1] - w[p + 4 + v]
        cut = False
        for k in range(4):
            bk = w[back + 4 * k + v]
            dk = w[d + 4 * k + v]
            w[el + k] = dk / bk if bk < 0 else 0.0
            w[el + 4 + k] = dk / bk if bk > 0 else 1.0
            if bk == 0 and dk <= 0:
                same_way = shared_counts and ex * w[ce + k] + ey * w[ce + 4 + k] > 0
                if not (dk == 0 and same_way):
                    cut = True
        t0 = _max(_max(w[el], w[el + 1]), _max(w[el + 2], w[el + 3]))
        t1 = _min(_min(w[el + 4], w[el + 5]), _min(w[el + 6], w[el + 7]))
        term = 0.0
        if t1 > t0 and not cut:
            x0, y0 = w[p + v] + t0 * ex, w[p + 4 + v] + t0 * ey
            x1, y1 = w[p + v] + t1 * ex, w[p + 4 + v] + t1 * ey
            term = x0 * y1 - x1 * y0
        if v % 2 == 0:
            pair = term
        elif v == 1:
            total = pair + term
        else:
            total = total + (pair + term)
    return total


@njit(cache=True)
def _relative(a: FloatArray, b: FloatArray, w: FloatArray) -> None:
    """``a`` and ``b`` relative to ``b``'s first corner into ``w``: A's x, y at 0 and 4,
    B's at 8 and 12."""
    for v in range(4):
        w[v] = a[v, 0] - b[0, 0]
        w[4 + v] = a[v, 1] - b[0, 1]
        w[8 + v] = b[v, 0] - b[0, 0]
        w[12 + v] = b[v, 1] - b[0, 1]


@njit(cache=True)
def quad_overlap_area(a: FloatArray, b: FloatArray, w: FloatArray) -> float:
    """:func:`~socialrow.metrics.overlap._overlap_area_ccw` of one pair of ``(4, 2)``
    counter-clockwise, non-degenerate convex quads [m²]; ``w``: ``(64,)`` scratch."""
    _relative(a, b, w)
    total_a = _half_boundary(w, 0, 8, True)
    total_b = _half_boundary(w, 8, 0, False)
    return _max(0.5 * (total_a + total_b), 0.0)


@njit(cache=True, inline="always")
def _push(w: FloatArray, e: int, nx: float, ny: float) -> float:
    """How far quads A and B (in the scratch ``w``, see :func:`_relative`) must move apart
    along the normal ``(nx, ny)`` to separate: ``min(a_hi − b_lo, b_hi − a_lo)`` of their
    projections."""
    pa0, pb0 = nx * w[0] + ny * w[4], nx * w[8] + ny * w[12]
    pa1, pb1 = nx * w[1] + ny * w[5], nx * w[9] + ny * w[13]
    pa2, pb2 = nx * w[2] + ny * w[6], nx * w[10] + ny * w[14]
    pa3, pb3 = nx * w[3] + ny * w[7], nx * w[11] + ny * w[15]
    a_hi = _max(_max(pa0, pa1), _max(pa2, pa3))
    a_lo = _min(_min(pa0, pa1), _min(pa2, pa3))
    b_hi = _max(_max(pb0, pb1), _max(pb2, pb3))
    b_lo = _min(_min(pb0, pb1), _min(pb2, pb3))
    return _min(a_hi - b_lo, b_hi - a_lo)


@njit(cache=True, inline="always")
def _edge(w: FloatArray, e: int) -> tuple[float, float]:
    """Edge ``e`` of the quads in ``w``: A's edges 0-3, then B's 4-7, as ``(ex, ey)``."""
    q = 0 if e < 4 else 8
    v = e % 4
    v1 = (v + 1) % 4
    return w[q + v1] - w[q + v], w[q + 4 + v1] - w[q + 4 + v]


@njit(cache=True)
def quad_penetration_depth(a: FloatArray, b: FloatArray, w: FloatArray) -> float:
    """:func:`~socialrow.metrics.overlap._penetration_depth_ccw` of one pair of ``(4, 2)``
    non-degenerate convex quads [m]; ``w``: ``(64,)`` scratch.

    The depth is the smallest push over the eight edge normals, each normal ``(−ey, ex)``
    divided by ``hypot(ex, ey)`` (libm's, 8 of the function's ~140 ns). A cheap estimate of
    every axis's push first (``sqrt`` instead of ``hypot``, the division after the
    projections) rules out the axes whose push exceeds the smallest estimate by more than
    ``_PUSH_SLACK`` times the coordinates' scale, far above the estimate's rounding error
    (a few parts in 10¹⁶ of it); the exact push of the rest decides, so the result is the
    NumPy function's, bit for bit, at about half the cost.
    """
    _relative(a, b, w)
    scale = 1.0
    for k in range(16):
        scale = _max(scale, abs(w[k]))
    slack = _PUSH_SLACK * scale
    est = w[16:24]
    low = np.inf
    for e in range(8):
        ex, ey = _edge(w, e)
        norm = math.sqrt(ex * ex + ey * ey)
        if norm > 1e-6:
            est[e] = _push(w, e, -ey, ex) / norm
            low = _min(low, est[e])
        else:  # short edges (and hypot's 1e-12 cut) always take the exact path
            est[e] = -np.inf
    best = np.inf
    for e in range(8):
        if est[e] > low + slack:  # (-inf, a short edge, never is)
            continue
        ex, ey = _edge(w, e)
        norm = math.hypot(ex, ey)
        if not norm > 1e-12:
            continue
        push = _push(w, e, -ey / norm, ex / norm)
        if push < best:
            best = push
    return _max(best, 0.0)


@njit(cache=True)
def _rectangle(
    r: int,
    cx: float,
    cy: float,
    c: float,
    s: float,
    length: float,
    width: float,
    out: FloatArray,
    bounds: FloatArray,
) -> None:
    """:func:`~socialrow.metrics.geometry._corners` of row ``r`` from the heading's cosine and
    sine into ``out[r]``, and their bounding box (:func:`~socialrow.metrics.overlap._bounds`)
    ``(x_min, x_max, y_min, y_max)`` into ``bounds[:, r]``.

    The same arithmetic, operation for operation (so the same bits): corner ``j`` is
    ``(cx + u_j·length·c) − w_j·width·s`` and ``(cy + u_j·length·s) + w_j·width·c`` with
    ``u_j, w_j = ±0.5``, where ``±0.5·length·c`` is ``±(0.5·length·c)`` exactly. The bounds
    follow from the rounding being monotone: e.g. the smallest of the four rounded x's is
    ``min(cx − lc, cx + lc) − |ws|``, rounded.
    """
    half_l, half_w = 0.5 * length, 0.5 * width
    lc, ls, wc, ws = half_l * c, half_l * s, half_w * c, half_w * s
    back_x, front_x, back_y, front_y = cx - lc, cx + lc, cy - ls, cy + ls
    out[r, 0, 0] = back_x + ws
    out[r, 0, 1] = back_y - wc
    out[r, 1, 0] = front_x + ws
    out[r, 1, 1] = front_y - wc
    out[r, 2, 0] = front_x - ws
    out[r, 2, 1] = front_y + wc
    out[r, 3, 0] = back_x - ws
    out[r, 3, 1] = back_y + wc
    aws, awc = abs(ws), abs(wc)
    bounds[0, r] = _min(back_x, front_x) - aws
    bounds[1, r] = _max(back_x, front_x) + aws
    bounds[2, r] = _min(back_y, front_y) - awc
    bounds[3, r] = _max(back_y, front_y) + awc


@njit(cache=True)
def arow_geometry(
    x: FloatArray,
    y: FloatArray,
    c: FloatArray,
    s: FloatArray,
    speed: FloatArray,
    density: FloatArray,
    length: FloatArray,
    width: FloatArray,
    two_a_max: float,
    k_rho: float,
    min_length_m: float,
    oriented: bool,
    axis_c: FloatArray,
    axis_s: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`~socialrow.metrics.batch._geometry` after the cosine and sine: every row's A_ROW
    box (:func:`~socialrow.metrics.arow._arow_boxes`) and footprint
    (:func:`~socialrow.metrics.geometry._corners`), with their bounding boxes.

    Args:
        x: ``(R,)`` centres [m], and ``y``.
        c: ``(R,)`` ``np.cos(heading)``, and ``s`` its sine.
        speed: ``(R,)`` [m/s]; ``density`` ``(R,)`` [vehicles/km]; ``length``, ``width`` [m].
        two_a_max: ``2.0 * a_max_mps2`` [m/s²]; ``k_rho`` [km]; ``min_length_m`` [m] (0: none).
        oriented: the box form ``"oriented"`` (else ``"axis_aligned"``).
        axis_c: ``(R,)`` cosine of the box axis (``c`` when oriented), and ``axis_s``.

    Returns:
        ``(box_corners, origin, extent, stop, box_bounds, footprints, footprint_bounds)``;
        bounds are ``(4, R)``: ``x_min, x_max, y_min, y_max``.
    """
    n = x.shape[0]
    boxes = np.empty((n, 4, 2))
    fps = np.empty((n, 4, 2))
    origin = np.empty((n, 2))
    extent = np.empty(n)
    stop = np.empty(n)
    box_bounds = np.empty((4, n))
    fp_bounds = np.empty((4, n))
    for r in range(n):
        v = speed[r]
        st = v * v / two_a_max / (1.0 + k_rho * density[r])  # arow._arow_length
        if min_length_m > 0.0:
            st = _max(st, min_length_m)
        stop[r] = st
        if oriented:
            ox = x[r] + 0.5 * length[r] * c[r]
            oy = y[r] + 0.5 * length[r] * s[r]
            ext = st
            centre_x = ox + 0.5 * st * c[r]
            centre_y = oy + 0.5 * st * s[r]
        else:
            ox, oy = x[r], y[r]
            ext = st * abs(c[r])
            centre_x = x[r] + 0.5 * st * c[r]
            centre_y = y[r]
        origin[r, 0], origin[r, 1], extent[r] = ox, oy, ext
        _rectangle(r, centre_x, centre_y, axis_c[r], axis_s[r], ext, width[r], boxes, box_bounds)
        _rectangle(r, x[r], y[r], c[r], s[r], length[r], width[r], fps, fp_bounds)
    return boxes, origin, extent, stop, box_bounds, fps, fp_bounds


@njit(cache=True)
def _sweep_order(
    r0: int,
    m: int,
    lo: FloatArray,
    order: IntArray,
    sorted_lo: FloatArray,
    reuse: bool,
) -> None:
    """Sorts a frame's rows ``r0 … r0 + m − 1`` by ``lo`` into ``order`` (row offsets) and
    ``sorted_lo``.

    With ``reuse`` the frame holds the previous frame's vehicles in the same rows, and
    ``order`` still holds that frame's sorted offsets: vehicles rarely pass one another in
    one frame, so an insertion sort from that order costs about ``m`` steps (a fresh sort of
    every frame was a third of the broad phase). Ties may come in either order: the sweep
    only needs the values ascending.
    """
    if not reuse:
        fresh = np.argsort(lo[r0 : r0 + m])
        for q in range(m):
            order[q] = fresh[q]
    for q in range(m):
        v = lo[r0 + order[q]]
        o = order[q]
        p = q - 1
        while p >= 0 and sorted_lo[p] > v:
            sorted_lo[p + 1] = sorted_lo[p]
            order[p + 1] = order[p]
            p -= 1
        sorted_lo[p + 1] = v
        order[p + 1] = o


@njit(cache=True)
def _carry_order(
    ids: IntArray,
    prev_r0: int,
    prev_m: int,
    r0: int,
    m: int,
    order: IntArray,
    remap: IntArray,
    taken: np.ndarray,
    start: IntArray,
) -> int:
    """Rewrites ``order`` (the previous frame's sorted row offsets, rows ``prev_r0 …``) as a
    permutation of this frame's offsets ``0 … m − 1`` (rows ``r0 …``): the vehicles of both
    frames in the previous order, then this frame's new vehicles in row order. Matches by a
    merge of the two frames' ids (ascending); with ids out of order some vehicles count as
    new, and the result is still a permutation (each row is matched at most once).

    Returns:
        The number of vehicles in both frames; with none ``order`` is left as it was (the
        caller sorts afresh, as for frames that share no vehicle, e.g. the simulator's
        worlds passed as frames).
    """
    for a in range(prev_m):
        remap[a] = -1
    for b in range(m):
        taken[b] = False
    a, b = 0, 0
    while a < prev_m and b < m:
        id_a, id_b = ids[prev_r0 + a], ids[r0 + b]
        if id_a == id_b:
            remap[a] = b
            taken[b] = True
            a += 1
            b += 1
        elif id_a < id_b:
            a += 1
        else:
            b += 1
    q = 0
    for k in range(prev_m):
        if remap[k] >= 0:
            q += 1
    if q == 0:
        return 0
    matched = q
    q = 0
    for k in range(prev_m):
        o = remap[order[k]]
        if o >= 0:
            start[q] = o
            q += 1
    for b in range(m):
        if not taken[b]:
            start[q] = b
            q += 1
    for k in range(m):
        order[k] = start[k]
    return matched


@njit(cache=True)
def frame_overlaps(
    starts: IntArray,
    first_frame: int,
    ids: IntArray,
    owner: np.ndarray,
    box_corners: FloatArray,
    fps: FloatArray,
    box_lx: FloatArray,
    box_hx: FloatArray,
    box_ly: FloatArray,
    box_hy: FloatArray,
    fp_lx: FloatArray,
    fp_hx: FloatArray,
    fp_ly: FloatArray,
    fp_hy: FloatArray,
    min_overlap_m2: float,
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Every (box ``i``, footprint ``j``) pair of one frame, ``i != j``, whose overlap area
    exceeds ``min_overlap_m2``, in the frames ``first_frame …`` of a batch.

    The pairs, areas and depths of the batched tracker's former NumPy path: the broad phase
    keeps the pairs whose bounding boxes overlap or touch (the test of
    :func:`~socialrow.metrics.overlap._candidate_pairs_grouped`, every pair of a small frame,
    a sort and sweep along the frame's wider axis in a large one), then
    :func:`quad_overlap_area` and, for the overlapping pairs, :func:`quad_penetration_depth`.

    Args:
        starts: ``(F + 1,)`` first row of each frame, then ``R``.
        first_frame: frames before it are context only (no pairs).
        ids: ``(R,)`` vehicle ids (a frame with the previous frame's ids, row for row,
            starts its sweep from that frame's order: :func:`_sweep_order`).
        owner: ``(R,)`` whether row ``i``'s box can be entered (non-degenerate).
        box_corners: ``(R, 4, 2)`` A_ROW boxes [m], counter-clockwise.
        fps: ``(R, 4, 2)`` footprints [m], counter-clockwise.
        box_lx: ``(R,)`` boxes' bounds ``x_min`` [m], and so on for ``box_hx … fp_hy``.
        min_overlap_m2: area above which a pair overlaps [m²].

    Returns:
        ``(ia, ib, area, depth)`` of the overlapping pairs, frame after frame (any order
        within one).
    """
    cap = max(64, starts[-1] - starts[first_frame])
    ia = np.empty(cap, dtype=np.int64)
    ib = np.empty(cap, dtype=np.int64)
    area = np.empty(cap)
    depth = np.empty(cap)
    w = np.empty(_SCRATCH)
    widest = 0
    for f in range(first_frame, starts.shape[0] - 1):
        widest = max(widest, starts[f + 1] - starts[f])
    order = np.empty(widest, dtype=np.int64)  # the sweep's row offsets and values
    sorted_lo = np.empty(widest)
    remap = np.empty(widest, dtype=np.int64)  # previous frame's offsets -> this frame's
    taken = np.empty(widest, dtype=np.bool_)
    start = np.empty(widest, dtype=np.int64)
    prev_r0, prev_m, prev_x = -1, -1, True  # the last frame swept, its axis
    n = 0
    for f in range(first_frame, starts.shape[0] - 1):
        r0, r1 = starts[f], starts[f + 1]
        m = r1 - r0
        if m < 2:
            continue
        # a small frame: every pair, in row order; a large one: a sort and sweep along its
        # wider axis (rows whose footprint starts within reach of the box)
        dense = m <= _DENSE_ROWS
        along_x = True
        reach = 0.0
        if not dense:
            x_lo, x_hi = fp_lx[r0], fp_hx[r0]
            y_lo, y_hi = fp_ly[r0], fp_hy[r0]
            reach_x, reach_y = fp_hx[r0] - fp_lx[r0], fp_hy[r0] - fp_ly[r0]
            for j in range(r0 + 1, r1):
                x_lo, x_hi = min(x_lo, fp_lx[j]), max(x_hi, fp_hx[j])
                y_lo, y_hi = min(y_lo, fp_ly[j]), max(y_hi, fp_hy[j])
                reach_x = max(reach_x, fp_hx[j] - fp_lx[j])
                reach_y = max(reach_y, fp_hy[j] - fp_ly[j])
            along_x = x_hi - x_lo >= y_hi - y_lo
            reach = (reach_x if along_x else reach_y) + _SWEEP_MARGIN_M
            reuse = prev_m == m and prev_x == along_x and prev_r0 + m == r0
            q = 0
            while reuse and q < m:
                reuse = ids[prev_r0 + q] == ids[r0 + q]
                q += 1
            if not reuse and prev_x == along_x and prev_m > 0 and prev_r0 + prev_m == r0:
                # The previous frame's vehicles, less those gone, plus those new: its sorted
                # order mapped onto this frame's rows (ids ascend in both) and the new rows
                # after it is nearly sorted too; any order the insertion sort then finishes
                # is a valid sweep (at a junction vehicles come and go in most frames: a fresh
                # sort of each of those cost ~10 % of this loop there).
                reuse = _carry_order(ids, prev_r0, prev_m, r0, m, order, remap, taken, start) > 0
            _sweep_order(r0, m, fp_lx if along_x else fp_ly, order, sorted_lo, reuse)
            prev_r0, prev_m, prev_x = r0, m, along_x
        for i in range(r0, r1):
            if not owner[i]:
                continue
            first, stop, last = 0, np.inf, m
            if not dense:
                a_lo = box_lx[i] if along_x else box_ly[i]
                a_hi = box_hx[i] if along_x else box_hy[i]
                first = np.searchsorted(sorted_lo[:m], a_lo - reach)
                stop = a_hi + _SWEEP_MARGIN_M
            # (a for loop with a break: numba compiles the equivalent while loop ~4x slower)
            for k in range(first, last):
                if not dense and sorted_lo[k] > stop:
                    break
                j = r0 + (k if dense else order[k])
                if j == i:
                    continue
                if not (
                    box_lx[i] <= fp_hx[j]
                    and fp_lx[j] <= box_hx[i]
                    and box_ly[i] <= fp_hy[j]
                    and fp_ly[j] <= box_hy[i]
                ):
                    continue
                a = quad_overlap_area(box_corners[i], fps[j], w)
                if a > min_overlap_m2:
                    if n == cap:
                        cap *= 2
                        ia, ib = _grow_int(ia, cap), _grow_int(ib, cap)
                        area, depth = _grow_float(area, cap), _grow_float(depth, cap)
                    ia[n], ib[n], area[n] = i, j, a
                    depth[n] = quad_penetration_depth(box_corners[i], fps[j], w)
                    n += 1
    return ia[:n].copy(), ib[:n].copy(), area[:n].copy(), depth[:n].copy()


STEP_SAMPLE_COLUMNS = ("slot", "t", "x", "y", "speed", "heading", "lane", "gap", "lead_speed")
"""Columns of one step's buffered samples (:func:`step_samples`, ``EpisodeRecorder``)."""


@njit(cache=True)
def step_samples(
    ids: IntArray,
    tids: IntArray,
    t_s: float,
    x: FloatArray,
    y: FloatArray,
    speed: FloatArray,
    heading: FloatArray,
    lane: IntArray,
    gap: FloatArray,
    leader: IntArray,
) -> tuple[IntArray, FloatArray]:
    """One step's samples of the tracked vehicles present: the gather of
    :meth:`EpisodeRecorder._accumulate <socialrow.metrics.recorder.EpisodeRecorder._accumulate>`
    in one pass instead of ~20 NumPy calls per step.

    Args:
        ids: ``(N,)`` the snapshot's vehicle ids, unique.
        tids: ``(K,)`` the tracked ids (repeats and any order allowed: each is sampled once).
        t_s: the step's time [s].
        x: ``(N,)`` centre x [m]; ``y`` [m], ``speed`` [m/s], ``heading`` [rad], ``lane``
            and ``gap`` [m] (the bumper gap to the lane leader) likewise.
        leader: ``(N,)`` row of each vehicle's lane leader, −1 for none.

    Returns:
        ``(present, sample)``: the tracked ids found in ``ids`` (ascending) and their
        ``(M, len(STEP_SAMPLE_COLUMNS))`` samples, the slot column left to the caller.
    """
    n = ids.shape[0]
    tids = np.unique(tids)
    order = np.argsort(ids)
    sorted_ids = ids[order]
    rows = np.empty(tids.shape[0], dtype=np.int64)
    m = 0
    for q in range(tids.shape[0]):
        p = min(np.searchsorted(sorted_ids, tids[q]), n - 1)
        if n and sorted_ids[p] == tids[q]:
            rows[m] = order[p]
            m += 1
    present = np.empty(m, dtype=np.int64)
    sample = np.empty((m, 9))
    for r in range(m):
        i = rows[r]
        present[r] = ids[i]
        sample[r, 1] = t_s
        sample[r, 2] = x[i]
        sample[r, 3] = y[i]
        sample[r, 4] = speed[i]
        sample[r, 5] = heading[i]
        sample[r, 6] = lane[i]
        sample[r, 7] = gap[i]
        lead = leader[i]
        sample[r, 8] = speed[lead] if lead >= 0 else 0.0
    return present, sample


@njit(cache=True)
def record_samples(
    t_frame: FloatArray,
    starts: IntArray,
    slot: IntArray,
    x: FloatArray,
    y: FloatArray,
    speed: FloatArray,
    heading: FloatArray,
    lane: IntArray,
    gap: FloatArray,
    lead_speed: FloatArray,
    row0: int,
    max_gap_s: float,
    short_thw_s: float,
    n: IntArray,
    n_diff: IntArray,
    sum_speed: FloatArray,
    sum_abs_accel: FloatArray,
    sum_abs_yaw: FloatArray,
    distance: FloatArray,
    min_thw: FloatArray,
    min_ttc: FloatArray,
    n_short_thw: IntArray,
    lane_changes: IntArray,
    last_lane: IntArray,
    last_t: FloatArray,
    last_speed: FloatArray,
    last_heading: FloatArray,
    last_x: FloatArray,
    last_y: FloatArray,
    first_row: IntArray,
    last_row: IntArray,
) -> None:
    """:meth:`BatchEpisodeRecorder.update <socialrow.metrics.batch.BatchEpisodeRecorder.update>`
    after the slots and leaders: every row's sample into its vehicle's accumulators (the
    arrays from ``n`` on, indexed by slot, updated in place).

    Rows go in frame order, so each vehicle's samples arrive in time order and every sum
    adds them one after another, as :class:`~socialrow.metrics.recorder.EpisodeRecorder`
    does; each increment is :func:`~socialrow.metrics.recorder._increments`' (with
    :func:`~socialrow.metrics.kinematics.wrap_angle`; ``%`` is Python's float modulo, as
    NumPy's), THW and TTC are :func:`~socialrow.metrics.headway._time_headway`'s and
    :func:`~socialrow.metrics.headway._time_to_collision`'s, short headways
    :func:`~socialrow.metrics.recorder._short_headway`'s, lane changes
    :func:`~socialrow.metrics.recorder._lane_changed`'s.

    Args:
        t_frame: ``(F,)`` time of each frame [s]; ``starts`` ``(F + 1,)`` its first rows.
        slot: ``(R,)`` accumulator slot of each row's vehicle.
        x: ``(R,)`` [m], and ``y``, ``speed`` [m/s], ``heading`` [rad], ``lane`` (-1 unknown).
        gap: ``(R,)`` gap to the same-lane leader [m] (inf: none); ``lead_speed`` its speed.
        row0: recording row of the batch's first row (for ``first_row``, ``last_row``).
        max_gap_s: samples further apart are not differenced [s].
        short_thw_s: THW below which a sample with a leader counts in ``n_short_thw`` [s]
            (:data:`~socialrow.metrics.recorder.SHORT_THW_S`).
    """
    two_pi = 2.0 * np.pi
    for f in range(starts.shape[0] - 1):
        t = t_frame[f]
        for r in range(starts[f], starts[f + 1]):
            k = slot[r]
            v = speed[r]
            g = gap[r] if gap[r] > 0.0 else 0.0  # np.maximum(gap, 0.0)
            if v > 0.0:
                thw = g / v
                if thw < min_thw[k]:
                    min_thw[k] = thw
                if thw < short_thw_s and math.isfinite(gap[r]):
                    n_short_thw[k] += 1
            closing = v - lead_speed[r]
            if closing > 0.0 and math.isfinite(gap[r]):
                ttc = g / closing
                if ttc < min_ttc[k]:
                    min_ttc[k] = ttc
            dt = t - last_t[k]
            seen = not math.isnan(dt)
            step = math.hypot(x[r] - last_x[k], y[r] - last_y[k]) if seen else 0.0
            differenced = seen and dt <= max_gap_s
            if differenced:
                accel = abs(v - last_speed[k]) / dt
                u = (heading[r] - last_heading[k]) + np.pi
                if not 0.0 <= u < two_pi:  # u % 2π is u itself inside [0, 2π) (fmod's rule)
                    u = u % two_pi
                turn = u - np.pi
                yaw = abs(turn) / dt
            else:
                accel = yaw = 0.0
            distance[k] += step
            sum_abs_accel[k] += accel
            sum_abs_yaw[k] += yaw
            sum_speed[k] += v
            n_diff[k] += 1 if differenced else 0
            n[k] += 1
            ln = lane[r]
            if ln >= 0:
                if last_lane[k] >= 0 and ln != last_lane[k]:
                    lane_changes[k] += 1
                last_lane[k] = ln
            last_t[k] = t
            last_speed[k] = v
            last_heading[k] = heading[r]
            last_x[k] = x[r]
            last_y[k] = y[r]
            if first_row[k] < 0:
                first_row[k] = row0 + r
            last_row[k] = row0 + r


@njit(cache=True)
def _grow_int(a: IntArray, cap: int) -> IntArray:
    out = np.empty(cap, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _grow_float(a: FloatArray, cap: int) -> FloatArray:
    out = np.empty(cap, dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def lane_leaders(
    fidx: IntArray, lane: IntArray, s: FloatArray, length: FloatArray
) -> tuple[IntArray, FloatArray]:
    """:func:`~socialrow.metrics.batch._frame_lane_leaders`: every row's same-lane leader in
    its frame and the gap to it, frame by frame.

    The order is ``_lane_leaders``' (lane, then ``s``, ties in row order): each frame's rows
    of known lane are dealt into per-lane buckets in row order (a counting sort where the
    frame's lane ids span little, else a stable merge sort by lane), and each bucket is
    sorted by ``(s, row)``, i.e. stably by ``s`` (insertion sort, merge sort above 32 rows).
    The gap is the same expression, ``(s[lead] - 0.5·length[lead]) - (s[fol] +
    0.5·length[fol])``.

    Args:
        fidx: ``(R,)`` frame of each row, non-decreasing; ``lane`` ``(R,)`` (-1 unknown).
        s: ``(R,)`` longitudinal coordinate [m]; ``length`` ``(R,)`` [m].

    Returns:
        ``(leader, gap)``: the leader's row (-1: none) and the gap [m] (inf: none).
    """
    n = lane.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    order = np.empty(n, dtype=np.int64)  # a frame's rows by (lane, s)
    a = 0
    while a < n:
        b = a + 1
        while b < n and fidx[b] == fidx[a]:
            b += 1
        lo, hi, m = 0, -1, 0
        for r in range(a, b):
            ln = lane[r]
            if ln >= 0:
                if m == 0 or ln < lo:
                    lo = ln
                if m == 0 or ln > hi:
                    hi = ln
                m += 1
        if m >= 2:
            span = hi - lo + 1
            if span <= 4 * m + 16:  # counting sort by lane (stable: rows in row order)
                count = np.zeros(span + 1, dtype=np.int64)
                for r in range(a, b):
                    if lane[r] >= 0:
                        count[lane[r] - lo + 1] += 1
                for k in range(span):
                    count[k + 1] += count[k]
                for r in range(a, b):
                    if lane[r] >= 0:
                        k = lane[r] - lo
                        order[a + count[k]] = r
                        count[k] += 1
            else:
                rows = np.empty(m, dtype=np.int64)
                k = 0
                for r in range(a, b):
                    if lane[r] >= 0:
                        rows[k] = r
                        k += 1
                rows = rows[np.argsort(lane[rows], kind="mergesort")]
                order[a : a + m] = rows
            k0 = a
            while k0 < a + m:  # each lane's bucket by s, stably
                k1 = k0 + 1
                while k1 < a + m and lane[order[k1]] == lane[order[k0]]:
                    k1 += 1
                if k1 - k0 <= 32:
                    # Insertion sort by (s, row), the stable order by s. A bucket whose rows
                    # run against s (ids ascending while vehicles further ahead have lower
                    # ids) is reversed first, so that its sort is linear too.
                    if s[order[k0]] > s[order[k1 - 1]]:
                        order[k0:k1] = order[k0:k1][::-1].copy()
                    for k in range(k0 + 1, k1):
                        r = order[k]
                        j = k
                        while j > k0 and (
                            s[order[j - 1]] > s[r] or (s[order[j - 1]] == s[r] and order[j - 1] > r)
                        ):
                            order[j] = order[j - 1]
                            j -= 1
                        order[j] = r
                else:
                    bucket = order[k0:k1].copy()
                    order[k0:k1] = bucket[np.argsort(s[bucket], kind="mergesort")]
                for k in range(k0, k1 - 1):
                    f, ld = order[k], order[k + 1]
                    leader[f] = ld
                    gap[f] = (s[ld] - 0.5 * length[ld]) - (s[f] + 0.5 * length[f])
                k0 = k1
        a = b
    return leader, gap


@njit(cache=True)
def assign_slots(
    ids: IntArray, table: IntArray, lo: int, next_slot: int
) -> tuple[IntArray, IntArray]:
    """Slots of the rows' vehicle ids through a dense table, unseen ids getting the next slots
    in order of their first row (:meth:`BatchEpisodeRecorder._slots
    <socialrow.metrics.batch.BatchEpisodeRecorder._slots>`).

    Args:
        ids: ``(R,)`` vehicle ids, each within ``lo … lo + table.size - 1``.
        table: slot of id ``lo + k`` at ``k``, -1 where unseen; updated in place.
        lo: the id at ``table[0]``.
        next_slot: the slot the first unseen id gets.

    Returns:
        ``(slots, new_ids)``: each row's slot, and the unseen ids in the order they got slots.
    """
    n = ids.shape[0]
    slots = np.empty(n, dtype=np.int64)
    new_ids = np.empty(n, dtype=np.int64)
    m = 0
    for r in range(n):
        k = ids[r] - lo
        s = table[k]
        if s < 0:
            s = next_slot + m
            table[k] = s
            new_ids[m] = ids[r]
            m += 1
        slots[r] = s
    return slots, new_ids[:m].copy()


@njit(cache=True)
def motion_window(
    vehicle_id: IntArray, x: FloatArray, y: FloatArray, t: FloatArray, k: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray]:
    """The readers' central differences over ``±k`` rows within each vehicle
    (:func:`~socialrow.metrics.readers.canonical.finalize`): for row ``r`` of a vehicle whose
    rows are ``a … b − 1``, ``lo = max(r − k, a)``, ``hi = min(r + k, b − 1)`` and
    ``x[hi] − x[lo]``, ``y[hi] − y[lo]``, ``t[hi] − t[lo]``, ``hypot`` of the first two
    (libm's, as ``np.hypot``).

    Args:
        vehicle_id: ``(R,)`` ids, rows of one vehicle contiguous and in time order.
        x: ``(R,)`` [m], and ``y``; ``t`` ``(R,)`` [s].
        k: half window [rows], >= 1.

    Returns:
        ``(dx, dy, dt, displacement, single)``, each ``(R,)``; ``single``: the row is its
        vehicle's only one.
    """
    n = vehicle_id.shape[0]
    dx = np.empty(n)
    dy = np.empty(n)
    dt = np.empty(n)
    disp = np.empty(n)
    single = np.zeros(n, dtype=np.bool_)
    a = 0
    while a < n:
        b = a + 1
        while b < n and vehicle_id[b] == vehicle_id[a]:
            b += 1
        for r in range(a, b):
            lo = r - k if r - k > a else a
            hi = r + k if r + k < b - 1 else b - 1
            ex = x[hi] - x[lo]
            ey = y[hi] - y[lo]
            dx[r], dy[r], dt[r] = ex, ey, t[hi] - t[lo]
            disp[r] = math.hypot(ex, ey)
        if b - a == 1:
            single[a] = True
        a = b
    return dx, dy, dt, disp, single


@njit(cache=True)
def heading_histogram(
    heading: FloatArray, weight: FloatArray, ref: float, width: float, nbins: int
) -> FloatArray:
    """The direction groups' weighted histogram of headings
    (:func:`~socialrow.metrics.lanes._direction_centres`) in one pass: bin
    ``clip(int(rel / width), 0, nbins − 1)`` of ``rel = (heading − ref)`` taken modulo 2π as
    ``rel − 2π·floor(rel / 2π)``, weights summed in row order (``np.bincount``'s order, so
    the same bits as the NumPy expression).

    Args:
        heading: ``(R,)`` [rad]; ``weight`` ``(R,)``.
        ref: the bins' origin [rad]; ``width``: bin width [rad]; ``nbins``: bins.

    Returns:
        ``(nbins,)`` summed weights.
    """
    two_pi = 2.0 * np.pi
    hist = np.zeros(nbins)
    for r in range(heading.shape[0]):
        rel = heading[r] - ref
        # floor(rel / 2π) is 0 well inside [0, 2π) and -1 well inside [-2π, 0): there
        # rel − 2π·floor(…) is rel, or rel + 2π exactly (x − (−y) is x + y), chosen without a
        # branch (the sign of rel is a coin flip on a road along ref)
        if -6.28 <= rel < 6.28:
            rel = rel + two_pi if rel < 0.0 else rel
        else:
            rel = rel - two_pi * np.floor(rel / two_pi)
        k = int(rel / width)
        k = 0 if k < 0 else (nbins - 1 if k > nbins - 1 else k)
        hist[k] += weight[r]
    return hist


@njit(cache=True)
def near_direction(heading: FloatArray, centre: float, half_gap: float) -> np.ndarray:
    """Whether each heading lies within ``half_gap`` [rad] of ``centre`` [rad] on the circle:
    ``|d − 2π·round(d / 2π)| <= half_gap`` with ``d = heading − centre`` (``np.round``'s
    half-to-even rounding), ``(R,)`` bool."""
    two_pi = 2.0 * np.pi
    out = np.empty(heading.shape[0], dtype=np.bool_)
    for r in range(heading.shape[0]):
        d = heading[r] - centre
        out[r] = abs(d - two_pi * np.round(d / two_pi)) <= half_gap
    return out


@njit(cache=True)
def nearest_direction(heading: FloatArray, directions: FloatArray) -> IntArray:
    """Per row, the index of the direction nearest its heading: the first of the smallest
    ``|mod(heading − d + π, 2π) − π|``, as the per-direction NumPy passes of
    :func:`~socialrow.metrics.lanes.road_frames` computed it (``%`` on floats is
    ``np.mod``'s floor modulo, bit for bit)."""
    n = heading.shape[0]
    out = np.zeros(n, dtype=np.int64)
    two_pi = 2 * np.pi
    for r in range(n):
        best = np.inf
        for g in range(directions.shape[0]):
            dist = abs((heading[r] - directions[g] + np.pi) % two_pi - np.pi)
            if dist < best:
                best = dist
                out[r] = g
    return out


@njit(cache=True, inline="always")
def _mod_two_pi(x: float) -> float:
    """``x % (2π)`` (Python's float modulo: ``fmod``, plus 2π where negative) up to the sign
    of a zero result, without ``fmod`` (~20 ns) in the ranges that headings and directions
    in [-π, π] give: ``fmod`` is exact, so on [0, 2π) it is ``x`` itself, on [2π, 4π) it is
    ``x − 2π`` (exact by Sterbenz's lemma), and on (−2π, 0) the modulo adds 2π to ``x``."""
    two_pi = 2 * np.pi
    if 0.0 <= x < two_pi:
        return x
    if two_pi <= x < 2.0 * two_pi:
        return x - two_pi
    if -two_pi < x < 0.0:
        return x + two_pi
    return x % two_pi


@njit(cache=True)
def direction_frames(
    heading: FloatArray,
    x: FloatArray,
    y: FloatArray,
    directions: FloatArray,
    cos_d: FloatArray,
    sin_d: FloatArray,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """:func:`~socialrow.metrics.lanes.road_frames` after the directions, in one pass: each
    row's group (:func:`nearest_direction`; 0 with one direction), its :func:`along_across`
    with its group's ``cos_d``, ``sin_d`` (of ``directions`` [rad], as NumPy computed them)
    and each group's ``stretch``: max − min of its rows' along [m] (0 for a group without
    rows) — the same bits as those passes, without the per-row gathers of the group's cosine
    and sine and one masked copy of ``along`` per group.

    Returns:
        ``(group (R,), along (R,) [m], across (R,) [m], stretch (G,) [m])``.
    """
    n = x.shape[0]
    g = directions.shape[0]
    group = np.zeros(n, dtype=np.int64)
    along = np.empty(n)
    across = np.empty(n)
    lo = np.full(g, np.inf)
    hi = np.full(g, -np.inf)
    seen = np.zeros(g, dtype=np.bool_)
    for r in range(n):
        k = 0
        if g > 1:  # nearest_direction's loop
            best = np.inf
            for q in range(g):
                dist = abs(_mod_two_pi(heading[r] - directions[q] + np.pi) - np.pi)
                if dist < best:
                    best = dist
                    k = q
        group[r] = k
        cr, sr = cos_d[k], sin_d[k]
        a = x[r] * cr + y[r] * sr
        along[r] = a
        across[r] = -x[r] * sr + y[r] * cr
        lo[k] = _min(lo[k], a)
        hi[k] = _max(hi[k], a)
        seen[k] = True
    stretch = np.zeros(g)
    for k in range(g):
        if seen[k]:
            stretch[k] = hi[k] - lo[k]
    return group, along, across, stretch


@njit(cache=True)
def rows_in_frame(
    ids: IntArray, starts: IntArray, frame: IntArray, query: IntArray
) -> tuple[IntArray, np.ndarray]:
    """Row of vehicle ``query[k]`` in frame ``frame[k]`` (ids ascending within each frame)
    and whether it is there: the first row of the frame whose id is >= the query (a binary
    search; the frame's end where none is), as :func:`~socialrow.metrics.batch._rows_in_frame`
    gives it."""
    m = query.shape[0]
    row = np.empty(m, dtype=np.int64)
    found = np.zeros(m, dtype=np.bool_)
    for q in range(m):
        lo, end = starts[frame[q]], starts[frame[q] + 1]
        hi = end
        want = query[q]
        while lo < hi:
            mid = (lo + hi) >> 1
            if ids[mid] < want:
                lo = mid + 1
            else:
                hi = mid
        row[q] = lo
        found[q] = lo < end and ids[lo] == want
    return row, found


@njit(cache=True)
def offset_histogram(offsets: FloatArray, lo: float, bin_m: float, nbins: int) -> FloatArray:
    """Counts of lateral offsets in bins of ``bin_m`` [m] from ``lo`` [m]
    (:func:`~socialrow.metrics.lanes._split_offsets`): bin ``min(int((offset − lo) / bin_m),
    nbins − 1)`` of each offset >= ``lo``, as float64 counts ``(nbins,)``."""
    hist = np.zeros(nbins)
    for r in range(offsets.shape[0]):
        k = int((offsets[r] - lo) / bin_m)
        hist[k if k < nbins - 1 else nbins - 1] += 1.0
    return hist


@njit(cache=True)
def count_below(values: FloatArray, bounds: FloatArray, offset: int) -> IntArray:
    """``offset + np.searchsorted(bounds, values)`` for a few ascending ``bounds``: the
    number of bounds strictly below each value, counted (a lane's id from the lane
    boundaries, :func:`~socialrow.metrics.lanes.cluster_lanes`)."""
    out = np.empty(values.shape[0], dtype=np.int64)
    nb = bounds.shape[0]
    for r in range(values.shape[0]):
        v = values[r]
        k = 0
        while k < nb and bounds[k] < v:
            k += 1
        out[r] = offset + k
    return out


@njit(cache=True)
def first_non_integer(values: FloatArray, finite: bool) -> int:
    """Row of the first value that is not a whole number (``v != np.round(v)``; NaN
    included, and with ``finite`` also ±inf), or -1: the readers' check of ids, frames and
    lane ids in one pass without temporaries."""
    for r in range(values.shape[0]):
        v = values[r]
        if v != np.floor(v) or (finite and not abs(v) < np.inf):
            return r
    return -1


@njit(cache=True)
def counting_argsort(values: IntArray, lo: int, span: int) -> IntArray:
    """``np.argsort(values, kind="stable")`` of integers in ``lo … lo + span − 1`` as a
    counting sort: two passes over the values and one over the ``span`` counts (NumPy's
    stable sort of wider integers merges runs; its 16-bit radix sort makes extra passes)."""
    count = np.zeros(span + 1, dtype=np.int64)
    for r in range(values.shape[0]):
        count[values[r] - lo + 1] += 1
    for k in range(span):
        count[k + 1] += count[k]
    out = np.empty(values.shape[0], dtype=np.int64)
    for r in range(values.shape[0]):
        k = values[r] - lo
        out[count[k]] = r
        count[k] += 1
    return out


_NO_LANE = np.iinfo(np.int64).min  # a vehicle's lane before its first row


@njit(cache=True)
def _count_visits(lane: IntArray, vid: IntArray, lo: int, span: int) -> int:
    """Visits (a vehicle's stretch of consecutive rows in one lane) in rows in frame order."""
    cur = np.full(span, _NO_LANE, dtype=np.int64)
    m = 0
    for r in range(lane.shape[0]):
        k = vid[r] - lo
        if cur[k] != lane[r] or cur[k] == _NO_LANE:
            cur[k] = lane[r]
            m += 1
    return m


@njit(cache=True)
def _number_visits(
    lane: IntArray,
    vid: IntArray,
    lo: int,
    span: int,
    visit_lane: IntArray,
    visit_len: IntArray,
    visit_prev: IntArray,
    visit_next: IntArray,
    row_visit: IntArray,
) -> None:
    """Numbers the visits as they open (rows in frame order): each visit's lane, rows, the
    vehicle's visit before and after it (-1: none), and with a non-empty ``row_visit`` the
    visit of every row."""
    cur = np.full(span, -1, dtype=np.int64)
    per_row = row_visit.shape[0] > 0
    m = 0
    for r in range(lane.shape[0]):
        k = vid[r] - lo
        c = cur[k]
        if c < 0 or visit_lane[c] != lane[r]:
            visit_lane[m], visit_len[m], visit_prev[m], visit_next[m] = lane[r], 0, c, -1
            if c >= 0:
                visit_next[c] = m
            cur[k] = m
            c = m
            m += 1
        visit_len[c] += 1
        if per_row:
            row_visit[r] = c


@njit(cache=True)
def smooth_visits(lane: IntArray, vid: IntArray, min_rows: int, lo: int, span: int) -> IntArray:
    """:func:`~socialrow.metrics.lanes._smooth_visits` on rows in frame order (each
    vehicle's rows in time order) without sorting them by vehicle: a vehicle's visit to a
    lane shorter than ``min_rows`` rows takes the lane of its last long-enough visit before
    it, else of its first one after, else keeps its own. Vehicle ids lie in
    ``lo … lo + span − 1``.

    Sequential passes with per-vehicle tables (the sort by vehicle and the scatter back
    touched a 10M-row recording's 80 MB columns in random order: ~1.3 s of a score).

    Returns:
        ``lane`` itself when every visit is long enough, else the smoothed lanes.
    """
    m = _count_visits(lane, vid, lo, span)
    visit_lane = np.empty(m, dtype=np.int64)
    visit_len = np.empty(m, dtype=np.int64)
    prev = np.empty(m, dtype=np.int64)
    nxt = np.empty(m, dtype=np.int64)
    none = np.zeros(0, dtype=np.int64)
    _number_visits(lane, vid, lo, span, visit_lane, visit_len, prev, nxt, none)
    fwd = np.empty(m, dtype=np.int64)  # last long-enough visit at or before, -1 none
    short = False
    for c in range(m):
        if visit_len[c] >= min_rows:
            fwd[c] = c
        else:
            short = True
            fwd[c] = fwd[prev[c]] if prev[c] >= 0 else -1
    if not short:
        return lane
    new_lane = np.empty(m, dtype=np.int64)
    bwd = np.empty(m, dtype=np.int64)  # first long-enough visit at or after, -1 none
    for c in range(m - 1, -1, -1):
        if visit_len[c] >= min_rows:
            bwd[c] = c
        else:
            bwd[c] = bwd[nxt[c]] if nxt[c] >= 0 else -1
        src = fwd[c] if fwd[c] >= 0 else (bwd[c] if bwd[c] >= 0 else c)
        new_lane[c] = visit_lane[src]
    row_visit = np.empty(lane.shape[0], dtype=np.int64)
    _number_visits(lane, vid, lo, span, visit_lane, visit_len, prev, nxt, row_visit)
    out = np.empty_like(lane)
    for r in range(lane.shape[0]):
        out[r] = new_lane[row_visit[r]]
    return out


@njit(cache=True)
def frame_group_density(
    starts: IntArray, group: IntArray, groups: int, stretch_km: FloatArray
) -> FloatArray:
    """The automatic A_ROW density of every row [vehicles/km]: the rows of its frame in its
    direction group (counted as a float) ÷ that group's stretch [km] (``scoring._row_density``'s
    ``counts[key] / stretch_km[group]``, the same bits, without its five row-sized temporaries)."""
    out = np.empty(group.shape[0])
    count = np.zeros(groups)
    for f in range(starts.shape[0] - 1):
        for g in range(groups):
            count[g] = 0.0
        for r in range(starts[f], starts[f + 1]):
            count[group[r]] += 1.0
        for r in range(starts[f], starts[f + 1]):
            out[r] = count[group[r]] / stretch_km[group[r]]
    return out


@njit(cache=True)
def along_across(
    x: FloatArray, y: FloatArray, c: FloatArray, s: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``x·c + y·s`` and ``−x·s + y·c`` of every row (a road frame's ``s_m`` and
    ``lateral_m``; ``c``, ``s`` of length 1 apply to every row), the same bits as the NumPy
    expressions without their four row-sized temporaries."""
    n = x.shape[0]
    along = np.empty(n)
    across = np.empty(n)
    one = c.shape[0] == 1
    for r in range(n):
        cr = c[0] if one else c[r]
        sr = s[0] if one else s[r]
        along[r] = x[r] * cr + y[r] * sr
        across[r] = -x[r] * sr + y[r] * cr
    return along, across


@njit(cache=True)
def zone_gap_columns(
    x: FloatArray,
    y: FloatArray,
    cos_h: FloatArray,
    sin_h: FloatArray,
    length: FloatArray,
    corners: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """:func:`~socialrow.metrics.pet.zone_gaps` of ``N`` vehicles and ``Z`` zones ``(Z, 4,
    2)`` [m], ``cos_h``/``sin_h`` of the headings given (NumPy's, for their bits): ``(entry,
    exit)`` ``(N, Z)`` [m] — the NumPy expression's operations in its order, so the same bits,
    without its three ``(N, Z, 4)`` temporaries (most of a lane-graph PET step)."""
    n, z = x.shape[0], corners.shape[0]
    entry = np.empty((n, z))
    exit_ = np.empty((n, z))
    for i in range(n):
        c, s, half = cos_h[i], sin_h[i], 0.5 * length[i]
        for k in range(z):
            lo = hi = (corners[k, 0, 0] - x[i]) * c + (corners[k, 0, 1] - y[i]) * s
            for v in range(1, 4):
                a = (corners[k, v, 0] - x[i]) * c + (corners[k, v, 1] - y[i]) * s
                lo = a if a < lo else lo
                hi = a if a > hi else hi
            entry[i, k] = lo - half
            exit_[i, k] = hi + half
    return entry, exit_


@njit(cache=True)
def zone_inputs_valid(
    x: FloatArray, y: FloatArray, heading: FloatArray, length: FloatArray, corners: FloatArray
) -> bool:
    """Whether :func:`~socialrow.metrics.pet.zone_gaps`'s arrays are all finite and every
    length > 0 (its checks, in one pass; the caller re-checks one by one to name what is
    wrong)."""
    for i in range(x.shape[0]):
        if not (
            np.isfinite(x[i]) and np.isfinite(y[i]) and np.isfinite(heading[i])
            and np.isfinite(length[i]) and length[i] > 0.0
        ):  # fmt: skip
            return False
    for k in range(corners.shape[0]):
        for v in range(4):
            if not (np.isfinite(corners[k, v, 0]) and np.isfinite(corners[k, v, 1])):
                return False
    return True


@njit(cache=True)
def zone_transitions(
    prev_ids: IntArray,
    ids: IntArray,
    prev_entry: FloatArray,
    prev_exit: FloatArray,
    entry: FloatArray,
    exit_: FloatArray,
    side: IntArray,
) -> tuple[IntArray, IntArray, IntArray, IntArray, IntArray, IntArray, IntArray]:
    """The zone exits and entries between two steps of
    :meth:`PetTracker.update <socialrow.metrics.pet.PetTracker.update>`, and the vehicles
    gone since (one pass instead of ~15 NumPy calls a step).

    Args:
        prev_ids: ``(P,)`` the previous step's ids, unique; ``ids`` ``(N,)`` this step's.
        prev_entry: ``(P, Z)`` the previous step's entry gaps [m]; ``prev_exit`` its exit gaps.
        entry: ``(N, Z)`` this step's entry gaps [m]; ``exit_`` its exit gaps.
        side: ``(N, Z)`` this step's lane side of each zone (0, 1, −1 for neither).

    Returns:
        ``(left_row, left_prev, left_zone, came_row, came_prev, came_zone, gone)``: for each
        exit (an exit gap from > 0 to <= 0) and each entry from a side (an entry gap from > 0
        to <= 0), this step's row, the previous step's row and the zone, ordered by row, then
        zone (NumPy's ``nonzero`` order over the vehicles seen at both steps); then the ids of
        the previous step absent from this one.
    """
    n, p, z = ids.shape[0], prev_ids.shape[0], entry.shape[1]
    sorter = np.argsort(prev_ids)
    ordered = prev_ids[sorter]
    cap = 16
    n_left = n_came = 0
    lefts = np.empty((3, cap), dtype=np.int64)
    cames = np.empty((3, cap), dtype=np.int64)
    for i in range(n):
        q = min(np.searchsorted(ordered, ids[i]), p - 1) if p else 0
        if p == 0 or ordered[q] != ids[i]:
            continue
        j = sorter[q]
        for k in range(z):
            if prev_exit[j, k] > 0.0 and exit_[i, k] <= 0.0:
                if n_left == lefts.shape[1]:
                    lefts = _grow_rows(lefts)
                lefts[0, n_left], lefts[1, n_left], lefts[2, n_left] = i, j, k
                n_left += 1
            if prev_entry[j, k] > 0.0 and entry[i, k] <= 0.0 and side[i, k] >= 0:
                if n_came == cames.shape[1]:
                    cames = _grow_rows(cames)
                cames[0, n_came], cames[1, n_came], cames[2, n_came] = i, j, k
                n_came += 1
    now_sorted = np.sort(ids)
    gone = np.empty(p, dtype=np.int64)
    n_gone = 0
    for j in range(p):
        q = min(np.searchsorted(now_sorted, prev_ids[j]), n - 1) if n else 0
        if n == 0 or now_sorted[q] != prev_ids[j]:
            gone[n_gone] = prev_ids[j]
            n_gone += 1
    return (
        lefts[0, :n_left].copy(), lefts[1, :n_left].copy(), lefts[2, :n_left].copy(),
        cames[0, :n_came].copy(), cames[1, :n_came].copy(), cames[2, :n_came].copy(),
        gone[:n_gone].copy(),
    )  # fmt: skip


@njit(cache=True)
def _grow_rows(a: IntArray) -> IntArray:
    """``a`` ``(R, C)`` with twice the columns (the first ``C`` copied)."""
    out = np.empty((a.shape[0], 2 * a.shape[1]), dtype=a.dtype)
    out[:, : a.shape[1]] = a
    return out
