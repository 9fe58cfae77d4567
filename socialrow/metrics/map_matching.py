"""Recorded rows on the lanes of a map, along each vehicle's own path.

:func:`match_lanes` puts every row of a recording on one lane of a
:class:`~socialrow.metrics.lane_map.LaneMap` and gives it lane-graph coordinates — the same
ones the simulator's :class:`~socialrow.envs.lane_graph.LaneFrame` carries:

1. **Candidates.** A row may be on every lane whose centre line passes within half the lane's
   width (+ ``tolerance_m``) of its centre, in a direction within ``max_heading_rad`` of its
   heading. Inside an intersection
   several connectors overlap (the straight one and the turns leaving the same stop line).
2. **One sequence per vehicle.** Of all lane sequences through its candidates, a vehicle gets
   the one of least cost (a Viterbi pass; steps 1 and 2 are one compiled pass per vehicle,
   :func:`~socialrow.metrics.map_kernels.match_vehicle_lanes`): each row costs
   its squared lateral offset and heading error, and each move costs by what it means on the
   map — staying 0, driving on into a successor :data:`SUCCESSOR_COST`, a lane change to an
   adjacent lane :data:`LANE_CHANGE_COST`, leaving or re-entering the map
   :data:`OFF_MAP_MOVE_COST`, a jump between unrelated lanes :data:`JUMP_COST`. So the
   connector a vehicle was on is the one that leads to the lane it leaves by: a vehicle's
   lane is decided by its whole path, not by the nearest centre line.
3. **Coordinates.** ``s`` is the distance along the chosen lane's centre line [m], ``lateral``
   the offset to its left [m].
4. **Paths.** A row's path is its lane followed by the lanes the vehicle drives next, up to the
   first lane change and at most ``horizon`` lanes (then on through a lane's only successor
   where the recording ends), with the offset of each along the path
   (:func:`~socialrow.metrics.headway.path_leaders`' ``path_lanes``/``path_offsets``): a
   leader is a vehicle ahead on the same lane or on the lanes the follower takes next —
   never one on a lane that crosses its path.
5. **Lane changes** are moves between adjacent lanes (``left``/``right`` neighbours); driving
   on into a successor — a turn through an intersection, a ramp joining — is none. ``change_key``
   counts them per vehicle, and ``changing`` marks the rows within
   :data:`CHANGING_WINDOW_S` of one (rule 2 of :mod:`socialrow.metrics.priority`).

Everything is measured along lanes and headings, so a rigid motion of recording and map
together changes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.batch import stable_argsort
from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.map_kernels import (
    OFF_MAP_COST,
    match_vehicle_lanes,
    segment_grid,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

SUCCESSOR_COST = 0.1
"""Cost of driving on from a lane into one of its successors (or a successor's successor)."""
LANE_CHANGE_COST = 4.0
"""Cost of a move to an adjacent lane: a lane change needs a few rows of evidence."""
OFF_MAP_MOVE_COST = 2.0
"""Cost of leaving the map's lanes or coming back onto them."""
JUMP_COST = 12.0
"""Cost of a move between lanes the map does not connect."""
CHANGING_WINDOW_S = 1.5
"""Rows this close in time to a lane change count as changing lanes [s]."""
MAX_HEADING_RAD = np.radians(60.0)
"""Largest heading error of a row on a lane [rad]."""
TOLERANCE_M = 0.75
"""How far beyond a lane's half width (and beyond its ends) a row still counts as on it [m]."""
CANDIDATES = 4
"""Lanes kept per row (a stop line where three connectors overlap, and the lane beside)."""
PATH_HORIZON = 4
"""Lanes driven in a row's path (its own and the next ones)."""
PATH_WIDTH = 10
"""Entries of a row's path, the diverging lanes beside the lanes driven included."""
_CELL_M = 3.0


@dataclass(frozen=True)
class MatchedLanes:
    """Every row of a recording on the lanes of a map (module docstring), in the recording's
    row order.

    Attributes:
        lane: ``(R,)`` lane index into the map, -1 off the map.
        s_m: ``(R,)`` distance along the lane [m] (0 off the map).
        lateral_m: ``(R,)`` offset to the left of the lane's centre line [m].
        path_index: ``(R,)`` the row's path: a row of ``path_table`` (-1 off the map);
            ``path_lanes``, ``path_offsets_m``, ``path_max_s_m`` give them per row.
        path_table: the distinct paths (:class:`PathTable`).
        change_key: ``(R,)`` lane changes of the vehicle so far.
        changing: ``(R,)`` within :data:`CHANGING_WINDOW_S` of a lane change.
        priority: ``(R,)`` the priority level of the row's lane (-1 off the map).
        on_map_share: share of the rows on some lane, in ``[0, 1]``.
    """

    lane: IntArray
    s_m: FloatArray
    lateral_m: FloatArray
    path_index: IntArray
    path_table: PathTable
    change_key: IntArray
    changing: BoolArray
    priority: IntArray
    on_map_share: float
    vehicle_rows: tuple[IntArray, IntArray] | None = None
    """The rows grouped by vehicle (:func:`vehicle_groups`), for later passes over the same
    rows; None where the matching covered a subset of them."""

    @property
    def path_lanes(self) -> IntArray:
        """``(R, W)`` each row's path lanes (-1 padded; all -1 off the map)."""
        return _expand(self.path_table.lanes, self.path_index, -1)

    @property
    def path_offsets_m(self) -> FloatArray:
        """``(R, W)`` where each of a row's path lanes starts along its path [m]."""
        return _expand(self.path_table.offsets_m, self.path_index, 0.0)

    @property
    def path_max_s_m(self) -> FloatArray:
        """``(R, W)`` the limit on ``s`` of each of a row's path lanes [m]."""
        return _expand(self.path_table.max_s_m, self.path_index, np.inf)


class PathTable(NamedTuple):
    """The distinct paths of a recording, ``P`` of them, ``W`` entries each (-1 padded): the
    rows share them through ``MatchedLanes.path_index`` (a junction's thousands of vehicles
    drive a few dozen distinct lane sequences)."""

    lanes: IntArray
    """``(P, W)`` the path's lanes: the row's own first, then those driven next, then lanes
    that share their first metres with it."""
    offsets_m: FloatArray
    """``(P, W)`` where each path lane starts, along the path from the start of the first [m]."""
    max_s_m: FloatArray
    """``(P, W)`` a vehicle on path lane h is on the path while its ``s`` is at most this
    [m] (inf, or the shared first metres of a lane that diverges from the path)."""


def _expand(table: NDArray[Any], index: IntArray, fill: Any) -> NDArray[Any]:
    out = np.full((index.shape[0], table.shape[1]), fill, dtype=table.dtype)
    has = index >= 0
    out[has] = table[index[has]]
    return out


def transition_costs(lane_map: LaneMap) -> FloatArray:
    """``(L + 1, L + 1)`` cost of each move between lanes (index ``L``: off the map)."""
    n = lane_map.num_lanes
    succ = lane_map.successor_matrix
    two = (succ.astype(np.int64) @ succ.astype(np.int64)) > 0
    t = np.full((n + 1, n + 1), JUMP_COST)
    t[:n, :n][two] = SUCCESSOR_COST
    t[:n, :n][succ] = SUCCESSOR_COST
    t[:n, :n][lane_map.adjacent_matrix] = LANE_CHANGE_COST
    np.fill_diagonal(t, 0.0)
    t[n, :n] = OFF_MAP_MOVE_COST
    t[:n, n] = OFF_MAP_MOVE_COST
    return t


class _Segments:
    """The map's centre lines as segments in a grid (what
    :func:`~socialrow.metrics.map_kernels.match_vehicle_lanes` reads)."""

    def __init__(self, lane_map: LaneMap, tolerance_m: float) -> None:
        a_list, b_list, lane_list, s0_list = [], [], [], []
        for k, line in enumerate(lane_map.centerlines):
            seg = np.diff(line, axis=0)
            seg_len = np.hypot(seg[:, 0], seg[:, 1])
            keep = seg_len > 1e-9
            cum = np.concatenate([[0.0], np.cumsum(seg_len)])[:-1]
            a_list.append(line[:-1][keep])
            b_list.append(line[1:][keep])
            s0_list.append(cum[keep])
            lane_list.append(np.full(int(keep.sum()), k, dtype=np.int64))
        a, b = np.concatenate(a_list), np.concatenate(b_list)
        self.lane = np.concatenate(lane_list)
        self.s0 = np.concatenate(s0_list)
        d = b - a
        self.length = np.hypot(d[:, 0], d[:, 1])
        self.ax, self.ay = np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1])
        self.ux, self.uy = d[:, 0] / self.length, d[:, 1] / self.length
        self.half_width = 0.5 * lane_map.widths_m
        self.lane_length = np.array(
            [
                self.s0[self.lane == k][-1] + self.length[self.lane == k][-1]
                for k in range(lane_map.num_lanes)
            ]
        )
        reach = self.half_width[self.lane] + tolerance_m
        lo, hi = a.min(axis=0) - reach.max(), a.max(axis=0) + reach.max()
        lo = np.minimum(lo, b.min(axis=0) - reach.max())
        hi = np.maximum(hi, b.max(axis=0) + reach.max())
        self.x0, self.y0 = float(lo[0]), float(lo[1])
        self.nx = int(np.ceil((hi[0] - lo[0]) / _CELL_M)) + 1
        self.ny = int(np.ceil((hi[1] - lo[1]) / _CELL_M)) + 1
        self.cell_start, self.cell_segments = segment_grid(
            self.ax, self.ay, np.ascontiguousarray(b[:, 0]), np.ascontiguousarray(b[:, 1]),
            reach, self.x0, self.y0, _CELL_M, self.nx, self.ny,
        )  # fmt: skip


def vehicle_groups(vehicle_id: IntArray) -> tuple[IntArray, IntArray]:
    """Rows grouped by vehicle (time order kept) and where each vehicle's rows start."""
    order = stable_argsort(vehicle_id)
    vs = vehicle_id[order]
    cut = np.flatnonzero(np.diff(vs)) + 1
    starts = np.concatenate([[0], cut, [vs.size]]).astype(np.int64)
    return order.astype(np.int64), starts


def match_lanes(
    lane_map: LaneMap,
    vehicle_id: ArrayLike,
    t_s: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    *,
    tolerance_m: float = TOLERANCE_M,
    max_heading_rad: float = MAX_HEADING_RAD,
    horizon: int = PATH_HORIZON,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> MatchedLanes:
    """Every row on a lane of ``lane_map`` along its vehicle's path (module docstring).

    Args:
        lane_map: the scene's lanes.
        vehicle_id: ``(R,)`` ids; rows of one vehicle in time order.
        t_s: ``(R,)`` times [s].
        x_m: ``(R,)`` centre x [m]; ``y_m``: centre y [m].
        heading_rad: ``(R,)`` headings [rad].
        tolerance_m: slack beyond a lane's half width [m].
        max_heading_rad: largest heading error on a lane [rad].
        horizon: lanes per path, >= 1.
        heading_cos_sin: ``np.cos`` and ``np.sin`` of ``heading_rad`` where at hand.

    Returns:
        The :class:`MatchedLanes`.
    """
    vid = np.asarray(vehicle_id, dtype=np.int64)
    t = np.asarray(t_s, dtype=np.float64)
    x = np.ascontiguousarray(x_m, dtype=np.float64)
    y = np.ascontiguousarray(y_m, dtype=np.float64)
    th = np.ascontiguousarray(heading_rad, dtype=np.float64)
    n = vid.shape[0]
    segs = _Segments(lane_map, tolerance_m)
    ch, sh = heading_cos_sin if heading_cos_sin is not None else (np.cos(th), np.sin(th))
    order, vstart = vehicle_groups(vid)
    # candidates, Viterbi and the chosen lane fused, one vehicle at a time (no (R, K)
    # candidate arrays)
    lane, s, lat = match_vehicle_lanes(
        order, vstart, x, y, np.ascontiguousarray(ch), np.ascontiguousarray(sh), segs.ax,
        segs.ay, segs.ux, segs.uy, segs.length, segs.s0, segs.lane, segs.half_width,
        segs.lane_length, segs.cell_start, segs.cell_segments,
        segs.x0, segs.y0, _CELL_M, segs.nx, segs.ny, float(tolerance_m),
        float(max_heading_rad), CANDIDATES, transition_costs(lane_map), OFF_MAP_COST,
    )  # fmt: skip
    on = lane >= 0
    index, table, key, changing = _paths(lane_map, lane, t, order, vstart, max(1, int(horizon)))
    prio = np.where(lane >= 0, lane_map.priority[np.maximum(lane, 0)], -1)
    share = float(on.mean()) if n else 1.0
    return MatchedLanes(lane, s, lat, index, table, key, changing, prio, share, (order, vstart))


@njit(cache=True)
def _lane_change_keys(
    order: IntArray,
    vstart: IntArray,
    lane: IntArray,
    t: FloatArray,
    adjacent: NDArray[np.bool_],
    window: float,
) -> tuple[IntArray, NDArray[np.bool_]]:
    """Per row: lane changes of its vehicle so far (moves between adjacent lanes, also across
    off-map stretches) and whether it lies within ``window`` seconds of one."""
    n = order.shape[0]
    key = np.zeros(n, dtype=np.int64)
    changing = np.zeros(n, dtype=np.bool_)
    times = np.empty(n)
    for v in range(vstart.shape[0] - 1):
        a, b = vstart[v], vstart[v + 1]
        count = 0
        last_on = -1
        nc = 0
        for i in range(a, b):
            r = order[i]
            ln = lane[r]
            if ln >= 0:
                if last_on >= 0 and ln != last_on and adjacent[last_on, ln]:
                    count += 1
                    times[nc] = t[r]
                    nc += 1
                last_on = ln
            key[r] = count
        if nc:
            c = 0
            for i in range(a, b):
                r = order[i]
                while c < nc - 1 and times[c + 1] <= t[r]:
                    c += 1
                near = abs(t[r] - times[c]) <= window
                if c + 1 < nc and abs(times[c + 1] - t[r]) <= window:
                    near = True
                changing[r] = near
    return key, changing


def _paths(
    lane_map: LaneMap,
    lane: IntArray,
    t: FloatArray,
    order: IntArray,
    vstart: IntArray,
    horizon: int,
) -> tuple[IntArray, PathTable, IntArray, BoolArray]:
    """Per row: its path (an index into the distinct paths), lane-change count so far and
    changing flag.

    Works on *visits* (maximal runs of a vehicle's rows on one lane): a visit's path depends
    only on its lane and the next visits' lanes, and a junction's vehicles drive few distinct
    such sequences, so each distinct one is worked out once."""
    n = lane.shape[0]
    width = PATH_WIDTH
    key, changing = _lane_change_keys(
        order, vstart, lane, t, lane_map.adjacent_matrix, CHANGING_WINDOW_S
    )
    if n == 0:
        empty = PathTable(
            np.full((0, width), -1, np.int64), np.zeros((0, width)), np.zeros((0, width))
        )
        return np.zeros(0, dtype=np.int64), empty, key, changing
    v_len, v_lane, v_veh = _visits(order, vstart, lane)
    nv = v_len.size
    # the next `horizon` visits' lanes of the same vehicle; -2 past its last visit
    nxt = np.full((nv, horizon + 1), -2, dtype=np.int64)
    nxt[:, 0] = v_lane
    for h in range(1, min(horizon, nv - 1) + 1):
        same = np.zeros(nv, dtype=bool)
        same[: nv - h] = v_veh[h:] == v_veh[: nv - h]
        nxt[: nv - h, h] = np.where(same[: nv - h], v_lane[h:], -2)
    patterns, which = np.unique(nxt, axis=0, return_inverse=True)
    which = which.reshape(-1)
    p_lane = np.full((patterns.shape[0], width), -1, dtype=np.int64)
    p_off = np.zeros((patterns.shape[0], width))
    p_max = np.full((patterns.shape[0], width), np.inf)
    for k, pat in enumerate(patterns.tolist()):
        if pat[0] < 0:
            continue
        later = [x for x in pat[1:] if x != -2]
        ended = -2 in pat[1:]
        lanes_k, off_k, max_k = _visit_path(lane_map, pat[0], later, horizon, ended)
        m = min(len(lanes_k), width)
        p_lane[k, :m], p_off[k, :m], p_max[k, :m] = lanes_k[:m], off_k[:m], max_k[:m]
    index = _spread_visits(order, v_len, p_lane[:, 0] < 0, which)
    return index, PathTable(p_lane, p_off, p_max), key, changing


@njit(cache=True)
def _visits(
    order: IntArray, vstart: IntArray, lane: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """The visits (maximal runs of a vehicle's rows on one lane, consecutive in ``order``):
    each one's number of rows, lane and vehicle (its index in ``vstart``). One compiled pass
    instead of six row-sized NumPy temporaries (a gather, a repeat, masks)."""
    n = order.shape[0]
    v_len = np.empty(n, dtype=np.int64)
    v_lane = np.empty(n, dtype=np.int64)
    v_veh = np.empty(n, dtype=np.int64)
    nv = 0
    for v in range(vstart.shape[0] - 1):
        for i in range(vstart[v], vstart[v + 1]):
            ln = lane[order[i]]
            if i == vstart[v] or ln != v_lane[nv - 1]:
                v_lane[nv], v_veh[nv], v_len[nv] = ln, v, 0
                nv += 1
            v_len[nv - 1] += 1
    return v_len[:nv].copy(), v_lane[:nv].copy(), v_veh[:nv].copy()


@njit(cache=True)
def _spread_visits(
    order: IntArray, v_len: IntArray, no_lane: BoolArray, which: IntArray
) -> IntArray:
    """Per row, the path of its visit (``which[visit]``), or -1 where that path has no lane
    (``no_lane[path]``: a visit off the map)."""
    index = np.empty(order.shape[0], dtype=np.int64)
    i = 0
    for k in range(v_len.shape[0]):
        w = which[k]
        value = -1 if no_lane[w] else w
        for _ in range(v_len[k]):
            index[order[i]] = value
            i += 1
    return index


def _visit_path(
    lane_map: LaneMap, lane: int, later: list[int], horizon: int, last: bool = True
) -> tuple[list[int], list[float], list[float]]:
    """The path of a visit of ``lane`` followed by the visits ``later``: the lanes driven
    (up to a lane change, at most ``horizon``), the lanes diverging from them where they
    start (for the metres they share), and where the recording ends, on through the only
    successor, or into every successor of a lane with several."""
    lengths = lane_map.lengths_m
    adjacent = lane_map.adjacent_matrix
    p_lanes, p_off, p_max = [lane], [0.0], [np.inf]
    prev = lane
    ended = last  # ``later`` runs to the vehicle's last visit
    for nxt in later:
        if len(p_lanes) >= horizon or nxt < 0 or adjacent[prev, nxt]:
            ended = False
            break
        if nxt in p_lanes:
            continue
        p_off.append(p_off[-1] + float(lengths[prev]))
        p_lanes.append(nxt)
        p_max.append(np.inf)
        prev = nxt
    if ended:  # the recording ended on this path
        while len(p_lanes) < horizon and len(lane_map.successors[prev]) == 1:
            nxt = lane_map.successors[prev][0]
            if nxt in p_lanes:
                break
            p_off.append(p_off[-1] + float(lengths[prev]))
            p_lanes.append(nxt)
            p_max.append(np.inf)
            prev = nxt
        if len(lane_map.successors[prev]) > 1:
            start = p_off[-1] + float(lengths[prev])
            for nxt in lane_map.successors[prev]:
                if nxt not in p_lanes:
                    p_lanes.append(nxt)
                    p_off.append(start)
                    p_max.append(np.inf)
    # lanes leaving a path lane's start node that the vehicle did not take
    for h in range(len(p_lanes)):
        if h == 0:
            befores = lane_map.predecessors[lane]
        else:
            before = _predecessor_on_path(lane_map, p_lanes, h)
            befores = () if before is None else (before,)
        for sib in {s for b in befores for s in lane_map.successors[b]}:
            if sib in p_lanes:
                continue
            shared = lane_map.shared_start_m(p_lanes[h], sib)
            if shared > 0.0:
                p_lanes.append(sib)
                p_off.append(p_off[h])
                p_max.append(shared)
    return p_lanes, p_off, p_max


def _predecessor_on_path(lane_map: LaneMap, p_lanes: list[int], h: int) -> int | None:
    """The path lane that ``p_lanes[h]`` succeeds (``None`` for a lane added as an
    alternative)."""
    for q in range(h - 1, -1, -1):
        if p_lanes[h] in lane_map.successors[p_lanes[q]]:
            return p_lanes[q]
    return None
