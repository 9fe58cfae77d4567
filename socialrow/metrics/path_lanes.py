"""Lanes from the paths themselves: leaders and lane changes of a recording without a map
whose roads are not straight (intersections, roundabouts, bends).

Lateral clustering (:mod:`socialrow.metrics.lanes`) needs straight roads; at an intersection
it puts vehicles on crossing paths into one "lane" and calls every turn a lane change. Here a
recording's own tracks stand in for the lanes:

* **Leaders.** At a frame, vehicle L leads vehicle F when L is where F is going to drive: F's
  own track, later in the recording, passes within ``lateral_m`` of L's centre with a heading
  within ``max_heading_rad`` of L's, before F's next lane change and within ``horizon_m`` of
  track. The gap is the distance along F's track to that point, less half of both lengths —
  the bumper gap along the path. Vehicles whose paths cross are never leader and follower
  (their headings differ where the paths meet), and a vehicle that turns away from F's path
  stops leading it.
* **Lane changes.** A lane change is a sideways shift without a turn: within
  ``lane_change_max_s`` the vehicle ends up at least ``lane_change_min_m`` to the same side
  of the line through its start along its start heading *and* of the line through its end
  along its end heading, with the two headings within ``lane_change_heading_rad``. On a bend
  the chord lies between the two headings, so the two shifts have opposite signs; a turn
  changes the heading: neither is a lane change.

Limits, by construction: a leader is known only while the follower's track (the recording)
lasts — near the end of a follower's track, or for a follower that stops for good, leaders
further along are missed; two vehicles driving one path in opposite directions are never
leader and follower; an S-bend of the road as sharp as a lane change would count as one.
With a map (:mod:`socialrow.metrics.map_matching`) none of this is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.batch import stable_argsort

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

LATERAL_M = 1.5
"""Largest distance from a follower's later track at which a vehicle is on its path [m]."""
MAX_HEADING_RAD = np.radians(30.0)
"""Largest heading difference between a leader and the follower's track where it is [rad]."""
HORIZON_M = 150.0
"""How far along its track a follower looks for leaders [m]."""
LANE_CHANGE_MIN_M = 2.2
"""Sideways shift that makes a lane change (0.6 of a 3.7 m lane) [m]."""
LANE_CHANGE_MAX_S = 8.0
"""Longest time a lane change takes [s]."""
LANE_CHANGE_HEADING_RAD = np.radians(10.0)
"""Heading at the end of a lane change within this of the start [rad]."""
LANE_CHANGE_SWERVE_RAD = np.radians(15.0)
"""A lane change never turns further than this from its start heading on the way [rad]."""
MIN_SPEED_MPS = 1.0
"""Rows slower than this start no lane change [m/s]."""
_CELL_M = 2.0


@dataclass(frozen=True)
class PathLanes:
    """Leaders and lane changes of every row (module docstring), in the recording's row order.

    Attributes:
        leader: ``(R,)`` row of the leader (same frame), -1 for none.
        gap_m: ``(R,)`` bumper gap to it along the follower's track [m], inf for none.
        change_key: ``(R,)`` lane changes of the vehicle so far.
        changing: ``(R,)`` the row lies within a lane change.
        arc_m: ``(R,)`` distance the vehicle has driven since its first row [m].
    """

    leader: IntArray
    gap_m: FloatArray
    change_key: IntArray
    changing: BoolArray
    arc_m: FloatArray


@njit(cache=True)
def _lane_changes(
    order: IntArray,
    vstart: IntArray,
    t: FloatArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    min_shift: float,
    max_s: float,
    max_turn: float,
    min_speed: float,
) -> tuple[IntArray, BoolArray, FloatArray]:
    """Per row: lane changes so far, inside-a-lane-change flag, and the next change's start
    time (inf for none) — the end of the row's path."""
    n = order.shape[0]
    key = np.zeros(n, dtype=np.int64)
    changing = np.zeros(n, dtype=np.bool_)
    next_start = np.full(n, np.inf)
    for v in range(vstart.shape[0] - 1):
        a, b = vstart[v], vstart[v + 1]
        count = 0
        i = a
        starts = np.empty(b - a)
        ends = np.empty(b - a, dtype=np.int64)
        nc = 0
        while i < b - 1:
            ri = order[i]
            found = -1
            if speed[ri] >= min_speed:
                j = i + 1
                while j < b and t[order[j]] - t[ri] <= max_s:
                    rj = order[j]
                    turn = heading[rj] - heading[ri]
                    turn = (turn + math.pi) % (2.0 * math.pi) - math.pi
                    if abs(turn) > LANE_CHANGE_SWERVE_RAD:
                        break  # a turn (or an S-bend), not a lane change
                    # sideways shift across the heading at either end: the lane offset from
                    # both for a lane change (same heading before and after, same side);
                    # opposite signs on any bend (the chord lies between the two headings)
                    dx, dy = x[rj] - x[ri], y[rj] - y[ri]
                    side_a = -dx * math.sin(heading[ri]) + dy * math.cos(heading[ri])
                    side_b = -dx * math.sin(heading[rj]) + dy * math.cos(heading[rj])
                    if (
                        abs(turn) <= max_turn
                        and min(abs(side_a), abs(side_b)) >= min_shift
                        and side_a * side_b > 0.0
                    ):
                        found = j
                        break
                    j += 1
            if found >= 0:
                starts[nc] = t[ri]
                ends[nc] = found
                nc += 1
                for k in range(i, found + 1):
                    changing[order[k]] = True
                i = found
            else:
                i += 1
        m = 0
        for k in range(a, b):
            r = order[k]
            while m < nc and k >= ends[m]:
                count += 1
                m += 1
            key[r] = count
            # the path ends where the next lane change starts (inside one: the one after)
            nxt = m
            while nxt < nc and starts[nxt] <= t[r]:
                nxt += 1
            next_start[r] = starts[nxt] if nxt < nc else np.inf
    return key, changing, next_start


@njit(cache=True)
def _track_leaders(
    frame_of: IntArray,
    vehicle: IntArray,
    vrow_start: IntArray,
    vrows: IntArray,
    t: FloatArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    length: FloatArray,
    arc: FloatArray,
    path_end_t: FloatArray,
    cell_start: IntArray,
    cell_rows: IntArray,
    x0: float,
    y0: float,
    nx: int,
    ny: int,
    cell: float,
    lateral: float,
    max_heading: float,
    horizon: float,
) -> tuple[IntArray, FloatArray]:
    """For every row l, the followers F whose later track passes l's centre; keeps, per
    follower row, the nearest such l (module docstring)."""
    n = x.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    pos_best = np.full(n, np.inf)
    nv = vrow_start.shape[0] - 1
    best_q_along = np.full(nv, np.inf)
    best_q_pos = np.zeros(nv)
    best_q_row = np.zeros(nv, dtype=np.int64)
    seen = np.empty(nv, dtype=np.int64)
    for lr in range(n):
        px, py, th = x[lr], y[lr], heading[lr]
        i = math.floor((px - x0) / cell)
        j = math.floor((py - y0) / cell)
        ns = 0
        for di in range(-1, 2):
            for dj in range(-1, 2):
                ii, jj = i + di, j + dj
                if ii < 0 or ii >= nx or jj < 0 or jj >= ny:
                    continue
                c = ii * ny + jj
                for qq in range(cell_start[c], cell_start[c + 1]):
                    q = cell_rows[qq]
                    fv = vehicle[q]
                    if fv == vehicle[lr] or t[q] <= t[lr]:
                        continue
                    dh = heading[q] - th
                    dh = abs((dh + math.pi) % (2.0 * math.pi) - math.pi)
                    if dh > max_heading:
                        continue
                    cq, sq = math.cos(heading[q]), math.sin(heading[q])
                    dx, dy = px - x[q], py - y[q]
                    along = dx * cq + dy * sq
                    lat = -dx * sq + dy * cq
                    if abs(lat) > lateral or abs(along) > cell:
                        continue
                    if best_q_along[fv] == np.inf:
                        seen[ns] = fv
                        ns += 1
                    if abs(along) < best_q_along[fv] or (
                        abs(along) == best_q_along[fv] and arc[q] + along < best_q_pos[fv]
                    ):
                        best_q_along[fv] = abs(along)
                        best_q_pos[fv] = arc[q] + along
                        best_q_row[fv] = q
        for a in range(ns):
            fv = seen[a]
            q = best_q_row[fv]
            pos = best_q_pos[fv]
            best_q_along[fv] = np.inf
            # F's row at l's frame
            f_lo, f_hi = vrow_start[fv], vrow_start[fv + 1]
            target = frame_of[lr]
            lo, hi = f_lo, f_hi
            while lo < hi:
                mid = (lo + hi) // 2
                if frame_of[vrows[mid]] < target:
                    lo = mid + 1
                else:
                    hi = mid
            if lo >= f_hi or frame_of[vrows[lo]] != target:
                continue
            fr = vrows[lo]
            if t[q] > path_end_t[fr]:
                continue  # F changes lanes before it gets there
            d = pos - arc[fr]
            if d <= 0.0 or d > horizon:
                continue
            if d < pos_best[fr] or (d == pos_best[fr] and lr < leader[fr]):
                pos_best[fr] = d
                leader[fr] = lr
    gap = np.full(n, np.inf)
    for fr in range(n):
        lr = leader[fr]
        if lr >= 0:
            gap[fr] = pos_best[fr] - 0.5 * length[lr] - 0.5 * length[fr]
    return leader, gap


def path_lanes(
    vehicle_id: ArrayLike,
    frame: ArrayLike,
    t_s: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    speed_mps: ArrayLike,
    length_m: ArrayLike,
    *,
    lateral_m: float = LATERAL_M,
    max_heading_rad: float = MAX_HEADING_RAD,
    horizon_m: float = HORIZON_M,
    lane_change_min_m: float = LANE_CHANGE_MIN_M,
) -> PathLanes:
    """Leaders and lane changes of a recording from its tracks (module docstring).

    Args:
        vehicle_id: ``(R,)`` ids, rows sorted by frame (then id), one row per vehicle and
            frame.
        frame: ``(R,)`` frame numbers.
        t_s: ``(R,)`` times [s].
        x_m: ``(R,)`` centre x [m]; ``y_m``: centre y [m].
        heading_rad: ``(R,)`` headings [rad].
        speed_mps: ``(R,)`` speeds [m/s].
        length_m: ``(R,)`` lengths [m].
        lateral_m: how far from a follower's track a leader may be [m].
        max_heading_rad: heading tolerance along the follower's track [rad].
        horizon_m: how far along its track a follower looks [m].
        lane_change_min_m: sideways shift of a lane change [m].

    Returns:
        The :class:`PathLanes`.
    """
    vid = np.asarray(vehicle_id, dtype=np.int64)
    n = vid.shape[0]
    t = np.ascontiguousarray(t_s, dtype=np.float64)
    x = np.ascontiguousarray(x_m, dtype=np.float64)
    y = np.ascontiguousarray(y_m, dtype=np.float64)
    th = np.ascontiguousarray(heading_rad, dtype=np.float64)
    v = np.ascontiguousarray(speed_mps, dtype=np.float64)
    ln = np.ascontiguousarray(np.broadcast_to(length_m, (n,)), dtype=np.float64)
    if n == 0:
        z = np.zeros(0)
        return PathLanes(np.zeros(0, np.int64), z, np.zeros(0, np.int64), np.zeros(0, bool), z)
    uniq, vcode = np.unique(vid, return_inverse=True)
    vcode = vcode.astype(np.int64)
    order = stable_argsort(vcode).astype(np.int64)  # by vehicle, time order kept
    counts = np.bincount(vcode, minlength=uniq.size)
    vstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    # arc length per vehicle
    xo, yo = x[order], y[order]
    step = np.hypot(np.diff(xo, prepend=xo[:1]), np.diff(yo, prepend=yo[:1]))
    step[vstart[:-1]] = 0.0
    cum = np.cumsum(step)
    cum -= np.repeat(cum[vstart[:-1]], counts)
    arc = np.empty(n)
    arc[order] = cum
    key, changing, path_end_t = _lane_changes(
        order, vstart, t, x, y, th, v, float(lane_change_min_m), LANE_CHANGE_MAX_S,
        float(LANE_CHANGE_HEADING_RAD), MIN_SPEED_MPS,
    )  # fmt: skip
    # spatial grid of all rows
    x0, y0 = float(x.min()) - _CELL_M, float(y.min()) - _CELL_M
    nx = int((x.max() - x0) // _CELL_M) + 2
    ny = int((y.max() - y0) // _CELL_M) + 2
    cell = np.floor((x - x0) / _CELL_M).astype(np.int64) * ny + np.floor((y - y0) / _CELL_M).astype(
        np.int64
    )
    cell_rows = stable_argsort(cell).astype(np.int64)
    cell_start = np.searchsorted(cell[cell_rows], np.arange(nx * ny + 1)).astype(np.int64)
    f = np.asarray(frame, dtype=np.int64)
    _, fidx = np.unique(f, return_inverse=True)
    frame_of = fidx.astype(np.int64)
    leader, gap = _track_leaders(
        frame_of, vcode, vstart, order, t, x, y, th, ln, arc, path_end_t,
        cell_start, cell_rows, x0, y0, nx, ny, _CELL_M, float(lateral_m),
        float(max_heading_rad), float(horizon_m),
    )  # fmt: skip
    return PathLanes(leader, gap, key, changing, arc)


@njit(cache=True)
def _first_turn(
    vid: IntArray,
    heading: FloatArray,
    speed: FloatArray,
    min_speed: float,
    turn: float,
    min_rows: int,
) -> bool:
    """Whether some vehicle's moving heading departs more than ``turn`` from its first
    moving heading on at least ``min_rows`` rows (one pass in row order; ids as dense
    codes): one noisy heading is not a turn."""
    n = vid.shape[0]
    lo, hi = vid.min(), vid.max()
    first = np.full(hi - lo + 1, np.nan)
    away = np.zeros(hi - lo + 1, dtype=np.int64)
    for r in range(n):
        if speed[r] < min_speed:
            continue
        k = vid[r] - lo
        if first[k] != first[k]:  # NaN: first moving row of this vehicle
            first[k] = heading[r]
            continue
        d = heading[r] - first[k]
        d = abs((d + math.pi) % (2.0 * math.pi) - math.pi)
        if d > turn:
            away[k] += 1
            if away[k] >= min_rows:
                return True
    return False


def is_straight(
    vehicle_id: ArrayLike,
    heading_rad: ArrayLike,
    speed_mps: ArrayLike,
    *,
    dt_s: float = 0.1,
    turn_rad: float = np.pi / 4,
    min_turn_s: float = 1.0,
) -> bool:
    """Whether no vehicle turns: no vehicle's moving headings (rows in time order per
    vehicle) are further than ``turn_rad`` from its first moving heading for ``min_turn_s``
    of rows in all (``dt_s`` apart) — lateral clustering suits the recording then. A heading
    derived from slow motion may jump for a row or two (NGSIM US-101 has one such row at
    49.7°); a turn lasts seconds."""
    vid = np.asarray(vehicle_id, dtype=np.int64)
    th = np.ascontiguousarray(heading_rad, dtype=np.float64)
    v = np.ascontiguousarray(speed_mps, dtype=np.float64)
    if vid.size == 0:
        return True
    if int(vid.max()) - int(vid.min()) > 4 * vid.size + (1 << 16):  # sparse ids: dense codes
        vid = np.unique(vid, return_inverse=True)[1].astype(np.int64)
    min_rows = max(1, round(min_turn_s / dt_s))
    return not _first_turn(vid, th, v, MIN_SPEED_MPS, float(turn_rad), min_rows)
