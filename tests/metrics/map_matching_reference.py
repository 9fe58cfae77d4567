"""The three-step form of lane-map matching that
:func:`socialrow.metrics.map_kernels.match_vehicle_lanes` fuses into one pass per vehicle:
every row's candidate lanes (:func:`lane_candidates`), the Viterbi choice per vehicle
(:func:`choose_lanes`) and the chosen lane of each row (:func:`chosen_lanes`). Kept here as the
test's oracle: ``test_map_matching.py`` checks that the fused kernel gives the same bits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from socialrow.metrics.geometry import FloatArray, IntArray


@njit(cache=True)
def lane_candidates(
    x: FloatArray,
    y: FloatArray,
    cos_h: FloatArray,
    sin_h: FloatArray,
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
    """The lanes each row may be on, best first (``cos_h``, ``sin_h``: of its heading).

    A row is on lane ``l`` when its centre lies within ``half_width + tolerance_m`` of the
    lane's centre line (measured to the nearest point of the segments that point within
    ``max_heading_rad`` of its heading; beyond the lane's ends only up to ``tolerance_m``).
    Cost: ``(lateral / half_width)² + (1 − cos heading error) / (1 − cos max_heading)``.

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
    touched = np.empty(n_lanes, dtype=np.int64)
    cos_max = math.cos(max_heading_rad)
    best_cos = np.zeros(n_lanes)
    for r in range(n):
        px, py = x[r], y[r]
        i = math.floor((px - x0) / cell)
        j = math.floor((py - y0) / cell)
        if i < 0 or i >= nx or j < 0 or j >= ny:
            continue
        c = i * ny + j
        nt = 0
        ch, sh = cos_h[r], sin_h[r]
        for q in range(cell_start[c], cell_start[c + 1]):
            sg = cell_segments[q]
            ux, uy = seg_ux[sg], seg_uy[sg]
            cos_err = ux * ch + uy * sh
            if cos_err < cos_max:
                continue  # another direction: not a lane this row drives on
            lane = seg_lane[sg]
            dx, dy = px - seg_ax[sg], py - seg_ay[sg]
            lat = -dx * uy + dy * ux
            lim = lane_half_width[lane] + tolerance_m
            if abs(lat) > lim:
                continue
            t = dx * ux + dy * uy
            # farther along than lim before or beyond the segment: its distance exceeds lim
            # too (the test below would drop it; this one skips the arithmetic)
            if t < -lim or t - seg_len[sg] > lim:
                continue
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
            # squared distances: math.hypot (overflow-safe, slow) took a third of the kernel
            d = ex * ex + ey * ey
            if d > lim * lim:
                continue
            if best_d[lane] == np.inf:
                touched[nt] = lane
                nt += 1
            if d < best_d[lane]:
                best_d[lane] = d
                best_s[lane] = min(max(s_on, 0.0), lane_length[lane])
                best_lat[lane] = lat
                best_cos[lane] = cos_err
        # keep the K cheapest of the touched lanes (insertion into a sorted row)
        for a in range(nt):  # every touched lane points within max_heading_rad
            lane = touched[a]
            hw = lane_half_width[lane]
            # heading term: 1 - cos(error), scaled to 1 at max_heading_rad
            turn = (1.0 - best_cos[lane]) / (1.0 - cos_max)
            cost = (best_lat[lane] / hw) ** 2 + turn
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
def chosen_lanes(
    choice: IntArray, cand_lane: IntArray, cand_s: FloatArray, cand_lat: FloatArray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The lane, ``s`` and lateral offset of each row's chosen candidate (column
    ``choice``; the last column + 1 is off the map: lane -1, 0, 0)."""
    n, k = cand_lane.shape
    lane = np.full(n, -1, dtype=np.int64)
    s = np.zeros(n)
    lat = np.zeros(n)
    for r in range(n):
        c = choice[r]
        if c < k:
            lane[r], s[r], lat[r] = cand_lane[r, c], cand_s[r, c], cand_lat[r, c]
    return lane, s, lat
