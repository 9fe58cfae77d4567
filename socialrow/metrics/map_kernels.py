"""Compiled (numba) loops of lane-map scoring: candidate lanes of every row, the per-vehicle
choice of one lane sequence, and each frame's leaders along the vehicles' paths.

Why hand-written loops: a recording at an intersection has 10⁵–10⁷ rows and a map of a few
hundred lanes. The NumPy formulations — every row against every lane segment, a Viterbi pass
over ``(rows, candidates, candidates)`` temporaries, or
:func:`~socialrow.metrics.headway.path_leaders`' ``(N, N, H)`` comparison per frame —
allocate per row what these loops keep in registers.
:func:`frame_path_leaders` gives exactly :func:`~socialrow.metrics.headway.path_leaders` of
each frame (``tests/metrics/test_map_matching.py`` compares them).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from socialrow.metrics.geometry import FloatArray, IntArray

OFF_MAP_COST = 3.0
"""Per-row cost of matching a row to no lane (it lies on none, or every lane disagrees with
its heading)."""


@njit(cache=True)
def segment_grid(
    ax: FloatArray,
    ay: FloatArray,
    bx: FloatArray,
    by: FloatArray,
    reach: FloatArray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
) -> tuple[IntArray, IntArray]:
    """Cells (``nx × ny`` of ``cell`` metres from ``(x0, y0)``) → segments whose bounding box,
    widened by ``reach``, touches them, as CSR ``(cell_start (nx·ny + 1,), segments)``."""
    ns = ax.shape[0]
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(2):
        if k == 1:
            for c in range(nx * ny):
                counts[c + 1] += counts[c]
            fill = counts[:-1].copy()
            out = np.empty(counts[-1], dtype=np.int64)
        for s in range(ns):
            lo_x = min(ax[s], bx[s]) - reach[s]
            hi_x = max(ax[s], bx[s]) + reach[s]
            lo_y = min(ay[s], by[s]) - reach[s]
            hi_y = max(ay[s], by[s]) + reach[s]
            i0 = max(0, math.floor((lo_x - x0) / cell))
            i1 = min(nx - 1, math.floor((hi_x - x0) / cell))
            j0 = max(0, math.floor((lo_y - y0) / cell))
            j1 = min(ny - 1, math.floor((hi_y - y0) / cell))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    c = i * ny + j
                    if k == 0:
                        counts[c + 1] += 1
                    else:
                        out[fill[c]] = s
                        fill[c] += 1
    return counts, out


@njit(cache=True)
def lane_candidates(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    seg_ax: FloatArray,
    seg_ay: FloatArray,
    seg_ux: FloatArray,
    seg_uy: FloatArray,
    seg_len: FloatArray,
    seg_s0: FloatArray,
    seg_lane: IntArray,
    lane_half_width: FloatArray,
    lane_length: FloatArray,
    cell_start: IntArray,
    cell_segments: IntArray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    tolerance_m: float,
    max_heading_rad: float,
    k_max: int,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """The lanes each row may be on, best first.

    A row is on lane ``l`` when its centre lies within ``half_width + tolerance_m`` of the
    lane's centre line (measured to the nearest point of the polyline; beyond the ends only
    up to ``tolerance_m``) and its heading is within ``max_heading_rad`` of the line's
    direction there. Cost: ``(lateral / half_width)² + (heading error / max_heading)²``.

    Returns:
        ``(lane (R, K), s (R, K) [m], lateral (R, K) [m, left +], cost (R, K))``, lane -1
        where fewer than ``K`` lanes qualify.
    """
    n = x.shape[0]
    cand_lane = np.full((n, k_max), -1, dtype=np.int64)
    cand_s = np.zeros((n, k_max))
    cand_lat = np.zeros((n, k_max))
    cand_cost = np.full((n, k_max), np.inf)
    n_lanes = lane_half_width.shape[0]
    best_d = np.full(n_lanes, np.inf)
    best_s = np.zeros(n_lanes)
    best_lat = np.zeros(n_lanes)
    best_h = np.zeros(n_lanes)
    touched = np.empty(n_lanes, dtype=np.int64)
    for r in range(n):
        px, py = x[r], y[r]
        i = math.floor((px - x0) / cell)
        j = math.floor((py - y0) / cell)
        if i < 0 or i >= nx or j < 0 or j >= ny:
            continue
        c = i * ny + j
        nt = 0
        for q in range(cell_start[c], cell_start[c + 1]):
            sg = cell_segments[q]
            dx, dy = px - seg_ax[sg], py - seg_ay[sg]
            t = dx * seg_ux[sg] + dy * seg_uy[sg]
            lat = -dx * seg_uy[sg] + dy * seg_ux[sg]
            lane = seg_lane[sg]
            s_on = seg_s0[sg] + t
            if t < 0.0:
                over = -t if seg_s0[sg] == 0.0 else 0.0
                tt = 0.0
            elif t > seg_len[sg]:
                end = seg_s0[sg] + seg_len[sg]
                over = t - seg_len[sg] if end >= lane_length[lane] - 1e-9 else 0.0
                tt = seg_len[sg]
            else:
                over = 0.0
                tt = t
            if over > tolerance_m:
                continue
            ex, ey = dx - tt * seg_ux[sg], dy - tt * seg_uy[sg]
            d = math.hypot(ex, ey)
            if d > lane_half_width[lane] + tolerance_m:
                continue
            if best_d[lane] == np.inf:
                touched[nt] = lane
                nt += 1
            if d < best_d[lane]:
                best_d[lane] = d
                best_s[lane] = min(max(s_on, 0.0), lane_length[lane])
                best_lat[lane] = lat
                best_h[lane] = math.atan2(seg_uy[sg], seg_ux[sg])
        # keep the K cheapest of the touched lanes (insertion into a sorted row)
        for a in range(nt):
            lane = touched[a]
            err = heading[r] - best_h[lane]
            err = abs((err + math.pi) % (2.0 * math.pi) - math.pi)
            if err <= max_heading_rad:
                hw = lane_half_width[lane]
                cost = (best_lat[lane] / hw) ** 2 + (err / max_heading_rad) ** 2
                pos = k_max
                while pos > 0 and cost < cand_cost[r, pos - 1]:
                    pos -= 1
                if pos < k_max:
                    for m in range(k_max - 1, pos, -1):
                        cand_lane[r, m] = cand_lane[r, m - 1]
                        cand_s[r, m] = cand_s[r, m - 1]
                        cand_lat[r, m] = cand_lat[r, m - 1]
                        cand_cost[r, m] = cand_cost[r, m - 1]
                    cand_lane[r, pos] = lane
                    cand_s[r, pos] = best_s[lane]
                    cand_lat[r, pos] = best_lat[lane]
                    cand_cost[r, pos] = cost
            best_d[lane] = np.inf
    return cand_lane, cand_s, cand_lat, cand_cost


@njit(cache=True)
def choose_lanes(
    order: IntArray,
    vehicle_start: IntArray,
    cand_lane: IntArray,
    cand_cost: FloatArray,
    transition: FloatArray,
    off_map_cost: float,
) -> IntArray:
    """Per vehicle, the lane sequence of least total cost (Viterbi).

    State of a row: one of its candidates, or off the map (the last column, cost
    ``off_map_cost``). Cost of a sequence: the rows' candidate costs plus
    ``transition[a, b]`` for each move from lane ``a`` to lane ``b`` (index ``L`` = off the
    map).

    Args:
        order: ``(R,)`` rows grouped by vehicle, each vehicle's rows in time order.
        vehicle_start: ``(V + 1,)`` where each vehicle's rows start in ``order``.
        cand_lane, cand_cost: ``(R, K)`` from :func:`lane_candidates`.
        transition: ``(L + 1, L + 1)`` move costs.
        off_map_cost: cost of a row off the map.

    Returns:
        ``(R,)`` the chosen candidate column per row (``K`` = off the map).
    """
    n, k = cand_lane.shape
    k1 = k + 1
    off = transition.shape[0] - 1
    choice = np.empty(n, dtype=np.int64)
    for v in range(vehicle_start.shape[0] - 1):
        a, b = vehicle_start[v], vehicle_start[v + 1]
        m = b - a
        if m == 0:
            continue
        back = np.empty((m, k1), dtype=np.int64)
        cost = np.full(k1, np.inf)
        r0 = order[a]
        for c in range(k):
            if cand_lane[r0, c] >= 0:
                cost[c] = cand_cost[r0, c]
        cost[k] = off_map_cost
        new = np.empty(k1)
        for t in range(1, m):
            r, rp = order[a + t], order[a + t - 1]
            for c in range(k1):
                if c < k:
                    lane = cand_lane[r, c]
                    if lane < 0:
                        new[c] = np.inf
                        back[t, c] = k
                        continue
                    own = cand_cost[r, c]
                else:
                    lane = off
                    own = off_map_cost
                best, arg = np.inf, k
                for p in range(k1):
                    if cost[p] == np.inf:
                        continue
                    prev = cand_lane[rp, p] if p < k else off
                    if prev < 0:
                        continue
                    val = cost[p] + transition[prev, lane]
                    if val < best:
                        best, arg = val, p
                new[c] = best + own
                back[t, c] = arg
            for c in range(k1):
                cost[c] = new[c]
        best, arg = np.inf, k
        for c in range(k1):
            if cost[c] < best:
                best, arg = cost[c], c
        for t in range(m - 1, -1, -1):
            choice[order[a + t]] = arg
            if t > 0:
                arg = back[t, arg]
    return choice


@njit(cache=True)
def frame_path_leaders(
    starts: IntArray,
    path_lanes: IntArray,
    path_offsets: FloatArray,
    path_max_s: FloatArray,
    s: FloatArray,
    length: FloatArray,
) -> tuple[IntArray, FloatArray]:
    """:func:`~socialrow.metrics.headway.path_leaders` of every frame: per row, the nearest
    row of its frame whose centre is ahead along its path (``path_lanes[:, 0]`` is the row's
    lane, -1 = unknown; a vehicle on path lane h counts while its ``s`` is at most
    ``path_max_s[:, h]``), and the bumper gap.

    Returns:
        ``(leader (R,) row index or -1, gap (R,) [m], inf for none)``.
    """
    n, h = path_lanes.shape
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    for f in range(starts.shape[0] - 1):
        a, b = starts[f], starts[f + 1]
        for fo in range(a, b):
            if path_lanes[fo, 0] < 0:
                continue
            sf = s[fo]
            best_pos, best_row = np.inf, -1
            for k in range(a, b):
                lk = path_lanes[k, 0]
                if k == fo or lk < 0:
                    continue
                pos = np.inf
                for q in range(h):
                    if path_lanes[fo, q] == lk and s[k] <= path_max_s[fo, q]:
                        p = path_offsets[fo, q] + s[k]
                        if p < pos:
                            pos = p
                if pos == np.inf:
                    continue
                if not (pos > sf or (pos == sf and k > fo)):
                    continue
                if pos < best_pos or (pos == best_pos and k < best_row):
                    best_pos, best_row = pos, k
            if best_row >= 0:
                leader[fo] = best_row
                gap[fo] = (best_pos - 0.5 * length[best_row]) - (sf + 0.5 * length[fo])
    return leader, gap
