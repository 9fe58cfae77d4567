"""Compiled (numba) loops of lane-map scoring: every row's lane (candidate lanes and the
per-vehicle choice of one lane sequence, :func:`match_vehicle_lanes`), and each frame's
leaders along the vehicles' paths.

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
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from socialrow.metrics.geometry import FloatArray, IntArray

ZONE_EVENTS_MIN_ROOM = 1024
"""Events :func:`zone_events` makes room for at first, at the least (it doubles the room when a
vehicle does not fit)."""
ZONE_EVENTS_ROOM_PER_ROW = 1 / 16
"""... and per row of the recording (a million junction rows give ~40,000 events)."""
OFF_MAP_COST = 3.0
"""Per-row cost of matching a row to no lane (it lies on none, or every lane disagrees with
its heading)."""


@njit(cache=True)
def beside_lanes(
    seg_a: FloatArray,
    seg_u: FloatArray,
    seg_len: FloatArray,
    seg_start: IntArray,
    pts: FloatArray,
    dirs: FloatArray,
    pts_start: IntArray,
    widths: FloatArray,
    lengths: FloatArray,
    succ: NDArray[np.bool_],
    lo: FloatArray,
    hi: FloatArray,
    slack: float,
    cos_min: float,
    min_m: float,
) -> NDArray[np.bool_]:
    """Pairs of lanes, neither succeeding the other, that run beside each other
    (:attr:`~socialrow.metrics.lane_map.LaneMap.side_by_side`, whose NumPy form cost ~0.2 ms
    a pair: 0.2 s on a 32-lane junction, seconds on a city map).

    Lane ``b``'s sample points (``pts``, unit directions ``dirs``, CSR by ``pts_start``) are
    each measured to the nearest segment of lane ``a`` (starts ``seg_a``, unit vectors
    ``seg_u``, lengths ``seg_len``, CSR by ``seg_start``); a point is beside when its
    distance is half the sum of the widths ± ``slack`` × the wider and its direction within
    ``acos(cos_min)`` of that segment's; the pair is beside when those points cover
    ``min_m`` of lane ``b``. ``lo``/``hi``: ``(L, 2)`` bounds of each lane, grown.

    Returns:
        ``(L, L)`` symmetric.
    """
    n = widths.shape[0]
    out = np.zeros((n, n), dtype=np.bool_)
    for a in range(n):
        s0, s1 = seg_start[a], seg_start[a + 1]
        for b in range(n):
            if b == a or succ[a, b] or succ[b, a] or out[a, b]:
                continue
            if (
                lo[a, 0] > hi[b, 0]
                or lo[a, 1] > hi[b, 1]
                or lo[b, 0] > hi[a, 0]
                or lo[b, 1] > hi[a, 1]
            ):
                continue
            want = 0.5 * (widths[a] + widths[b])
            tol = slack * max(widths[a], widths[b])
            p0, p1 = pts_start[b], pts_start[b + 1]
            ok = 0
            for p in range(p0, p1):
                px, py = pts[p, 0], pts[p, 1]
                best, near = np.inf, -1
                for s in range(s0, s1):
                    rx, ry = px - seg_a[s, 0], py - seg_a[s, 1]
                    ux, uy = seg_u[s, 0], seg_u[s, 1]
                    t = min(max(rx * ux + ry * uy, 0.0), seg_len[s])
                    d = math.hypot(rx - t * ux, ry - t * uy)
                    if d < best:
                        best, near = d, s
                if near < 0:
                    continue
                cos = dirs[p, 0] * seg_u[near, 0] + dirs[p, 1] * seg_u[near, 1]
                if abs(best - want) <= tol and cos >= cos_min:
                    ok += 1
            if ok * (lengths[b] / max(p1 - p0 - 1, 1)) >= min_m:
                out[a, b] = True
                out[b, a] = True
    return out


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
def match_vehicle_lanes(
    order: IntArray,
    vehicle_start: IntArray,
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
    transition: FloatArray,
    off_map_cost: float,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Every row's lane on the map, one vehicle at a time: its candidate lanes, then the
    vehicle's lane sequence of least total cost (Viterbi), then each row's lane, ``s`` [m] and
    lateral offset [m, left +] on it.

    **Candidates.** A row is on lane ``l`` when its centre lies within ``half_width +
    tolerance_m`` of the lane's centre line, measured to the nearest point of the segments that
    point within ``max_heading_rad`` of its heading (``cos_h``, ``sin_h``; beyond the lane's
    ends only up to ``tolerance_m``); its cost there is ``(lateral / half_width)² + (1 − cos
    heading error) / (1 − cos max_heading)``, and the ``k_max`` cheapest are kept.

    **Choice.** State of a row: one of its candidates, or off the map (cost
    ``off_map_cost``). Cost of a sequence: the rows' candidate costs plus ``transition[a, b]``
    for each move from lane ``a`` to lane ``b`` (index ``L`` = off the map).

    One vehicle at a time, so that a vehicle's candidates live in scratch rows reused by the
    next one: the three-step form (every row's candidates, then the choice) kept four ``(R,
    K)`` arrays, 128 MB for a million rows, pages that a fresh process faults in — a third of a
    junction's matching. ``tests/metrics/map_matching_reference.py`` keeps that three-step
    form as the test's oracle (the same statements, the same bits).

    Args:
        order: ``(R,)`` rows grouped by vehicle, each vehicle's rows in time order.
        vehicle_start: ``(V + 1,)`` where each vehicle's rows start in ``order``.
        x, y: ``(R,)`` row centres [m]; ``cos_h``, ``sin_h``: of their headings.
        seg_ax … seg_lane: the map's centre-line segments (start [m], unit direction, length
            [m], ``s`` at their start [m], lane); ``lane_half_width``, ``lane_length`` [m] per
            lane; ``cell_start``, ``cell_segments``, ``x0``, ``y0``, ``cell``, ``nx``,
            ``ny``: :func:`segment_grid`'s grid of them.
        tolerance_m, max_heading_rad, k_max: as above.
        transition: ``(L + 1, L + 1)`` move costs; ``off_map_cost``: cost of a row off the
            map.

    Returns:
        ``(lane (R,), s (R,) [m], lateral (R,) [m])``: -1, 0, 0 off the map.
    """
    n = x.shape[0]
    k = k_max
    k1 = k + 1
    off = transition.shape[0] - 1
    lane_out = np.full(n, -1, dtype=np.int64)
    s_out = np.zeros(n)
    lat_out = np.zeros(n)
    n_lanes = lane_half_width.shape[0]
    best_d = np.full(n_lanes, np.inf)
    best_s = np.zeros(n_lanes)
    best_lat = np.zeros(n_lanes)
    best_cos = np.zeros(n_lanes)
    touched = np.empty(n_lanes, dtype=np.int64)
    cos_max = math.cos(max_heading_rad)
    m_max = 0
    for v in range(vehicle_start.shape[0] - 1):
        m_max = max(m_max, vehicle_start[v + 1] - vehicle_start[v])
    cl = np.empty((m_max, k), dtype=np.int64)  # the vehicle's candidates, row t of its rows
    cs = np.empty((m_max, k))
    clat = np.empty((m_max, k))
    cc = np.empty((m_max, k))
    back = np.empty((m_max, k1), dtype=np.int64)
    choice = np.empty(m_max, dtype=np.int64)
    cost = np.empty(k1)
    new = np.empty(k1)
    for v in range(vehicle_start.shape[0] - 1):
        a, b = vehicle_start[v], vehicle_start[v + 1]
        m = b - a
        if m == 0:
            continue
        for t in range(m):
            for c in range(k):
                cl[t, c], cs[t, c], clat[t, c], cc[t, c] = -1, 0.0, 0.0, np.inf
            r = order[a + t]
            # the candidates of row r into scratch row t (the statements of the test's
            # reference lane_candidates; its t, a and cost renamed along, u and row_cost)
            px, py = x[r], y[r]
            i = math.floor((px - x0) / cell)
            j = math.floor((py - y0) / cell)
            if i < 0 or i >= nx or j < 0 or j >= ny:
                continue
            cell_k = i * ny + j
            nt = 0
            ch, sh = cos_h[r], sin_h[r]
            for q in range(cell_start[cell_k], cell_start[cell_k + 1]):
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
                along = dx * ux + dy * uy
                # farther along than lim before or beyond the segment: its distance exceeds lim
                # too (the test below would drop it; this one skips the arithmetic)
                if along < -lim or along - seg_len[sg] > lim:
                    continue
                s_on = seg_s0[sg] + along
                if along < 0.0:
                    over = -along if seg_s0[sg] == 0.0 else 0.0
                    tt = 0.0
                elif along > seg_len[sg]:
                    end = seg_s0[sg] + seg_len[sg]
                    over = along - seg_len[sg] if end >= lane_length[lane] - 1e-9 else 0.0
                    tt = seg_len[sg]
                else:
                    over = 0.0
                    tt = along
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
            for u in range(nt):  # every touched lane points within max_heading_rad
                lane = touched[u]
                hw = lane_half_width[lane]
                # heading term: 1 - cos(error), scaled to 1 at max_heading_rad
                turn = (1.0 - best_cos[lane]) / (1.0 - cos_max)
                row_cost = (best_lat[lane] / hw) ** 2 + turn
                pos = k_max
                while pos > 0 and row_cost < cc[t, pos - 1]:
                    pos -= 1
                if pos < k_max:
                    for mm in range(k_max - 1, pos, -1):
                        cl[t, mm] = cl[t, mm - 1]
                        cs[t, mm] = cs[t, mm - 1]
                        clat[t, mm] = clat[t, mm - 1]
                        cc[t, mm] = cc[t, mm - 1]
                    cl[t, pos] = lane
                    cs[t, pos] = best_s[lane]
                    clat[t, pos] = best_lat[lane]
                    cc[t, pos] = row_cost
                best_d[lane] = np.inf
        # the Viterbi pass over this vehicle (rows t of the scratch for rows order[a + t])
        for c in range(k1):
            cost[c] = np.inf
        for c in range(k):
            if cl[0, c] >= 0:
                cost[c] = cc[0, c]
        cost[k] = off_map_cost
        for t in range(1, m):
            for c in range(k1):
                if c < k:
                    lane = cl[t, c]
                    if lane < 0:
                        new[c] = np.inf
                        back[t, c] = k
                        continue
                    own = cc[t, c]
                else:
                    lane = off
                    own = off_map_cost
                best, arg = np.inf, k
                for p in range(k1):
                    if cost[p] == np.inf:
                        continue
                    prev = cl[t - 1, p] if p < k else off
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
            choice[t] = arg
            if t > 0:
                arg = back[t, arg]
        # the chosen lane of each of this vehicle's rows
        for t in range(m):
            c = choice[t]
            if c < k:
                r = order[a + t]
                lane_out[r], s_out[r], lat_out[r] = cl[t, c], cs[t, c], clat[t, c]
    return lane_out, s_out, lat_out


@njit(cache=True)
def frame_path_leaders(
    starts: IntArray,
    path_index: IntArray,
    path_lanes: IntArray,
    path_offsets: FloatArray,
    path_max_s: FloatArray,
    s: FloatArray,
    length: FloatArray,
) -> tuple[IntArray, FloatArray]:
    """:func:`~socialrow.metrics.headway.path_leaders` of every frame: per row, the nearest
    row of its frame whose centre is ahead along its path, and the bumper gap.

    Row r's path is row ``path_index[r]`` of the path table (-1: off the map, no leader,
    leads nobody); its first lane is the row's lane, and a vehicle on path lane h counts
    while its ``s`` is at most ``path_max_s[., h]``. Each frame's rows are bucketed by lane
    first, so a follower looks only at the vehicles on its path's lanes (a lane appears once
    in a path, so every candidate has one position). Ties go as in ``path_leaders``: the
    lowest row at the nearest position.

    Returns:
        ``(leader (R,) row index or -1, gap (R,) [m], inf for none)``.
    """
    n = path_index.shape[0]
    h = path_lanes.shape[1]
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    n_lanes = 0
    for p in range(path_lanes.shape[0]):
        for q in range(h):
            if path_lanes[p, q] + 1 > n_lanes:
                n_lanes = path_lanes[p, q] + 1
    head = np.full(n_lanes, -1, dtype=np.int64)
    stamp = np.full(n_lanes, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    for f in range(starts.shape[0] - 1):
        a, b = starts[f], starts[f + 1]
        for k in range(b - 1, a - 1, -1):  # buckets in row order
            if path_index[k] < 0:
                continue
            lk = path_lanes[path_index[k], 0]
            if stamp[lk] != f:
                stamp[lk] = f
                head[lk] = -1
            nxt[k] = head[lk]
            head[lk] = k
        for fo in range(a, b):
            p = path_index[fo]
            if p < 0:
                continue
            sf = s[fo]
            best_pos, best_row = np.inf, -1
            for q in range(h):
                lq = path_lanes[p, q]
                if lq < 0 or stamp[lq] != f:
                    continue
                k = head[lq]
                while k >= 0:
                    if k != fo and s[k] <= path_max_s[p, q]:
                        pos = path_offsets[p, q] + s[k]
                        if pos > sf or (pos == sf and k > fo):
                            if pos < best_pos or (pos == best_pos and k < best_row):
                                best_pos, best_row = pos, k
                    k = nxt[k]
            if best_row >= 0:
                leader[fo] = best_row
                gap[fo] = (best_pos - 0.5 * length[best_row]) - (sf + 0.5 * length[fo])
    return leader, gap


def zone_events(
    order: IntArray,
    vstart: IntArray,
    vehicle_id: IntArray,
    fidx: IntArray,
    frame_t: FloatArray,
    x: FloatArray,
    y: FloatArray,
    cos_h: FloatArray,
    sin_h: FloatArray,
    length: FloatArray,
    row_path: IntArray,
    path_lanes: IntArray,
    lz_start: IntArray,
    lz_zone: IntArray,
    zone_lanes: IntArray,
    corners: FloatArray,
    centre: FloatArray,
    reach: FloatArray,
) -> tuple[IntArray, IntArray, IntArray, IntArray, FloatArray, IntArray, NDArray[np.bool_]]:
    """The entries into, exits from and disappearances near the conflict zones that
    :class:`~socialrow.metrics.pet.PetTracker` sees, vehicle by vehicle.

    For each vehicle and each zone one of whose lanes it drives on (row r drives on the lanes
    of row ``row_path[r]`` of ``path_lanes``, -1: none; ``lz_*`` the zones of each lane as
    CSR), the rows within ``reach`` of the zone's centre are compared frame to frame with the
    tracker's arithmetic (:func:`~socialrow.metrics.pet.zone_gaps`,
    :func:`~socialrow.metrics.pet.crossing_time`): an entry where the entry gap turns from
    > 0 to <= 0 and the row drives towards one of the zone's sides; while the tracker has the
    vehicle inside (after an entry with its rear not yet out), an exit where the exit gap
    does the same, or a disappearance (phase 2) at the frame after its last row before a gap.
    An exit or disappearance of a vehicle not inside changes nothing in the tracker and is
    not kept. Rows farther away cannot cross a zone boundary between two frames, and rows
    before a vehicle first gets near are skipped by its longest move between two rows.

    Returns:
        ``(zone, frame, phase, vehicle, time, side, stays)`` per event; phase 0 exit,
        1 entry, 2 gone; ``stays``: after an entry, its rear has not left yet.
    """
    # Events go into preallocated columns; a kernel that outgrows them stops before the
    # vehicle that did not fit and is resumed there with larger ones. (Growing the columns
    # inside the loop, as this kernel first did, made numba count references on every row
    # visited: 0.23 s against 0.03 s on a million junction rows.)
    cap = max(ZONE_EVENTS_MIN_ROOM, int(x.shape[0] * ZONE_EVENTS_ROOM_PER_ROW))
    parts: list[tuple[NDArray[Any], ...]] = []
    v = 0
    n_vehicles = vstart.shape[0] - 1
    while True:
        cols = (
            np.empty(cap, np.int64),
            np.empty(cap, np.int64),
            np.empty(cap, np.int64),
            np.empty(cap, np.int64),
            np.empty(cap),
            np.empty(cap, np.int64),
            np.empty(cap, np.bool_),
        )
        ne, v = _zone_events_into(
            v, *cols, order, vstart, vehicle_id, fidx, frame_t, x, y, cos_h, sin_h, length,
            row_path, path_lanes, lz_start, lz_zone, zone_lanes, corners, centre, reach,
        )  # fmt: skip
        parts.append(tuple(c[:ne] for c in cols))
        if v >= n_vehicles:
            break
        cap *= 2
    if len(parts) == 1:
        return parts[0]  # type: ignore[return-value]
    return tuple(np.concatenate(c) for c in zip(*parts, strict=True))  # type: ignore[return-value]


@njit(cache=True)
def _zone_events_into(
    v0: int,
    ez: IntArray,
    ef: IntArray,
    ep: IntArray,
    ev: IntArray,
    et: FloatArray,
    es: IntArray,
    ek: NDArray[np.bool_],
    order: IntArray,
    vstart: IntArray,
    vehicle_id: IntArray,
    fidx: IntArray,
    frame_t: FloatArray,
    x: FloatArray,
    y: FloatArray,
    cos_h: FloatArray,
    sin_h: FloatArray,
    length: FloatArray,
    row_path: IntArray,
    path_lanes: IntArray,
    lz_start: IntArray,
    lz_zone: IntArray,
    zone_lanes: IntArray,
    corners: FloatArray,
    centre: FloatArray,
    reach: FloatArray,
) -> tuple[int, int]:
    """:func:`zone_events` of the vehicles from ``v0`` on, into the columns ``ez … ek``.

    Returns:
        ``(events written, first vehicle not done)``: the vehicles before it are complete;
        when the columns ran out of room, the events of that vehicle are not counted.
    """
    cap = ez.shape[0]
    ne = 0
    nz = zone_lanes.shape[0]
    stamp = np.full(nz, -1, dtype=np.int64)
    zones_v = np.empty(nz, dtype=np.int64)
    nframes = frame_t.shape[0]
    h = path_lanes.shape[1]
    z_first = np.zeros(nz, dtype=np.int64)
    z_last = np.zeros(nz, dtype=np.int64)
    cur = np.empty(2 * nz * h + 1, dtype=np.int64)
    for v in range(v0, vstart.shape[0] - 1):
        ne_v = ne
        a, b = vstart[v], vstart[v + 1]
        nzv = 0
        prev_p = -2
        ncur = 0
        for i in range(a, b):
            p = row_path[order[i]]
            if p != prev_p:  # the zones of this row's path
                for c in range(ncur):  # the run of the previous path ended at i - 1
                    z_last[cur[c]] = i - 1
                prev_p = p
                ncur = 0
                if p >= 0:
                    for q in range(h):
                        ln = path_lanes[p, q]
                        if ln < 0:
                            continue
                        for j in range(lz_start[ln], lz_start[ln + 1]):
                            z = lz_zone[j]
                            if stamp[z] != v:
                                stamp[z] = v
                                zones_v[nzv] = z
                                z_first[z] = i
                                nzv += 1
                            cur[ncur] = z
                            ncur += 1
        for c in range(ncur):
            z_last[cur[c]] = b - 1
        # the longest move between two of its rows bounds how soon a far row gets near
        step = 0.0
        for i in range(a + 1, b):
            d = math.hypot(x[order[i]] - x[order[i - 1]], y[order[i]] - y[order[i - 1]])
            step = d if d > step else step
        vid = vehicle_id[order[a]]
        for zi in range(nzv):
            z = zones_v[zi]
            za, zb = zone_lanes[z, 0], zone_lanes[z, 1]
            have_prev = False
            e0 = 0.0
            x0 = 0.0
            f0 = -10
            # from the row before the first with the zone on its path (an entry compares
            # two rows); after the last, on while near (it still has to leave the zone)
            i = z_first[z] - 1 if z_first[z] > a else a
            seen_near = False
            inside = False  # the tracker has it inside this zone (its own events decide)
            while i < b:
                r = order[i]
                f = fidx[r]
                # the frame after a gap in the vehicle's rows, or after its last row
                last = i == b - 1 or fidx[order[i + 1]] != f + 1
                dx, dy = x[r] - centre[z, 0], y[r] - centre[z, 1]
                lim = reach[z] + 0.5 * length[r]
                d2 = dx * dx + dy * dy
                near = d2 <= lim * lim
                if not near and not seen_near:
                    # not inside before it has been near: jump the rows that cannot be
                    if step <= 0.0:
                        break
                    i += max(1, int((math.sqrt(d2) - lim) / step))
                    continue
                if near:
                    seen_near = True
                    ch, sh = cos_h[r], sin_h[r]
                    lo, hi = np.inf, -np.inf
                    for k in range(4):
                        al = (corners[z, k, 0] - x[r]) * ch + (corners[z, k, 1] - y[r]) * sh
                        lo = al if al < lo else lo
                        hi = al if al > hi else hi
                    half = 0.5 * length[r]
                    e1 = lo - half
                    x1 = hi + half
                    side = -1
                    if have_prev and f == f0 + 1 and e0 > 0.0 and e1 <= 0.0:
                        # an entry: which side does the row drive towards?
                        p = row_path[r]
                        if p >= 0:
                            for q in range(h):
                                if path_lanes[p, q] == za:
                                    side = 0
                                    break
                            if side < 0:
                                for q in range(h):
                                    if path_lanes[p, q] == zb:
                                        side = 1
                                        break
                    if have_prev and f == f0 + 1:
                        t0, t1 = frame_t[f0], frame_t[f]
                        for phase in range(2):
                            g0 = x0 if phase == 0 else e0
                            g1 = x1 if phase == 0 else e1
                            crossed = g0 > 0.0 and g1 <= 0.0
                            # an exit of a vehicle not inside changes nothing: not kept
                            if crossed and ((phase == 0 and inside) or (phase == 1 and side >= 0)):
                                if ne == cap:
                                    return ne_v, v
                                ez[ne], ef[ne], ep[ne], ev[ne] = z, f, phase, vid
                                et[ne] = t0 + (t1 - t0) * g0 / (g0 - g1)
                                es[ne], ek[ne] = side, x1 > 0.0
                                ne += 1
                                if phase == 0:
                                    inside = False
                                elif x1 > 0.0:
                                    inside = True
                    have_prev, e0, x0, f0 = True, e1, x1, f
                else:
                    have_prev = False
                    if i > z_last[z]:
                        # far, past its path: it does not come back (a gap in its rows
                        # before here gave its disappearance already)
                        break
                if last and f + 1 < nframes and inside:  # gone while inside
                    inside = False
                    if ne == cap:
                        return ne_v, v
                    ez[ne], ef[ne], ep[ne], ev[ne] = z, f + 1, 2, vid
                    et[ne], es[ne], ek[ne] = 0.0, -1, False
                    ne += 1
                if last:
                    have_prev = False
                i += 1
    return ne, vstart.shape[0] - 1


@njit(cache=True)
def zone_pets(
    ez: IntArray,
    ef: IntArray,
    ep: IntArray,
    ev: IntArray,
    et: FloatArray,
    es: IntArray,
    ek: NDArray[np.bool_],
    frame_t: FloatArray,
    horizon: float,
) -> tuple[IntArray, IntArray, IntArray, FloatArray, IntArray]:
    """:class:`~socialrow.metrics.pet.PetTracker`'s bookkeeping over the events of
    :func:`zone_events`, sorted by (zone, frame, phase, vehicle): per zone the vehicles
    inside (in order of entry) and the last exit from each side.

    Returns:
        ``(zone, first, second, pet, frame)`` per PET measured.
    """
    n = ez.shape[0]
    oz = np.empty(n, dtype=np.int64)
    o1 = np.empty(n, dtype=np.int64)
    o2 = np.empty(n, dtype=np.int64)
    op = np.empty(n)
    of = np.empty(n, dtype=np.int64)
    no = 0
    ins_v = np.empty(n, dtype=np.int64)
    ins_s = np.empty(n, dtype=np.int64)
    i = 0
    while i < n:
        z = ez[i]
        j = i
        while j < n and ez[j] == z:
            j += 1
        ni = 0  # vehicles inside, in order of entry
        last_t = np.array([np.nan, np.nan])
        last_v = np.array([-1, -1])
        for k in range(i, j):
            v = ev[k]
            pos = -1
            for m in range(ni):
                if ins_v[m] == v:
                    pos = m
                    break
            if ep[k] == 0 or ep[k] == 2:
                if pos >= 0:
                    s = ins_s[pos]
                    for m in range(pos, ni - 1):
                        ins_v[m], ins_s[m] = ins_v[m + 1], ins_s[m + 1]
                    ni -= 1
                    if ep[k] == 0 and (last_v[s] < 0 or et[k] >= last_t[s]):
                        last_t[s], last_v[s] = et[k], v
                continue
            s = es[k]
            other = -1
            for m in range(ni):
                if ins_s[m] != s and ins_v[m] != v:
                    other = ins_v[m]
                    break
            if other >= 0:
                oz[no], o1[no], o2[no], op[no], of[no] = z, other, v, 0.0, ef[k]
                no += 1
            elif last_v[1 - s] >= 0 and last_v[1 - s] != v and et[k] - last_t[1 - s] <= horizon:
                pet = et[k] - last_t[1 - s]
                oz[no], o1[no], o2[no] = z, last_v[1 - s], v
                op[no], of[no] = pet if pet > 0.0 else 0.0, ef[k]
                no += 1
            if ek[k]:
                if pos >= 0:  # re-entry: its side is the new one, its place stays
                    ins_s[pos] = s
                else:
                    ins_v[ni], ins_s[ni] = v, s
                    ni += 1
        i = j
    return oz[:no], o1[:no], o2[:no], op[:no], of[:no]
