"""Crossing conflicts in recordings: PET per pair whose paths cross, and who had priority in
each right-of-way event — the simulator's rules (:mod:`socialrow.metrics.pet`,
:mod:`socialrow.metrics.priority`) applied to a whole recording at once.

**PET.** The conflict zones are the map's (lanes that cross,
:attr:`~socialrow.metrics.lane_map.LaneMap.zones`), or without a map those of the vehicles'
own tracks (two tracks that cross make a zone as wide as the two vehicles,
:func:`track_zones`). A vehicle drives towards a zone's side 0 or 1 while the zone's first or
second lane is on its path (with a map) or while it is the zone's first or second vehicle
(without). :func:`pet_measurements` gives exactly the :class:`~socialrow.metrics.pet.PetTracker`
measurements of a frame-by-frame replay (``tests/metrics/test_conflicts_recorded.py``
compares them), but touches only the rows of vehicles near each zone and runs the tracker's
bookkeeping over the few entries and exits, not over every frame.

**Priority.** Where the map carries right-of-way rules, every violation event and every
headway intrusion between crossing paths is judged at its start by rules 1–4 of
:mod:`socialrow.metrics.priority` (lane priority from the map, keep your lane, right before
left in y-up coordinates, tie); the vehicle without priority has a yield failure. Elsewhere
the charge is the paper's geometric one and the event's rule says ``geometric``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.pet import (
    PET_HORIZON_S,
    ConflictZones,
    PetMeasurement,
    crossing_zones,
    zone_gaps,
)
from socialrow.metrics.priority import RULES, owner_has_priority, paths_cross, priority_rules

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

GEOMETRIC = "geometric"
"""The rule of an event judged by the paper's geometric charge alone."""
MIN_TRACK_POINTS = 2
TRACK_STEP_M = 1.0
"""Spacing of the points a track is thinned to before its crossings are sought [m]."""


@dataclass(frozen=True)
class ZoneSides:
    """Which rows drive towards which side of which zone: ``K`` (row, zone, side) triples,
    sorted by zone, then vehicle, then time."""

    row: IntArray
    zone: IntArray
    side: IntArray


def map_zone_sides(
    zones: ConflictZones, path_lanes: IntArray, path_max_s_m: FloatArray | None = None
) -> ZoneSides:
    """Triples of rows whose path holds a zone's first (side 0) or second (side 1) lane.

    Args:
        zones: the map's conflict zones.
        path_lanes: ``(R, H)`` each row's path lanes (-1 padded).
        path_max_s_m: ``(R, H)`` the paths' limits: entries with a finite limit (lanes that
            merely share their first metres with the path) lead to no zone.
    """
    if path_max_s_m is not None:
        path_lanes = np.where(np.isfinite(path_max_s_m), -1, path_lanes)
    nz = zones.lanes.shape[0]
    rows_l, zone_l, side_l = [], [], []
    if nz == 0 or path_lanes.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return ZoneSides(e, e.copy(), e.copy())
    n_lanes = int(max(path_lanes.max(), zones.lanes.max())) + 1
    # lane -> zones it is side 0 / side 1 of
    by_lane: list[list[tuple[int, int]]] = [[] for _ in range(n_lanes)]
    for z, (a, b) in enumerate(zones.lanes.tolist()):
        by_lane[a].append((z, 0))
        by_lane[b].append((z, 1))
    r_idx, h_idx = np.nonzero(path_lanes >= 0)
    lanes = path_lanes[r_idx, h_idx]
    for lane in np.unique(lanes).tolist():
        if not by_lane[lane]:
            continue
        rows = r_idx[lanes == lane]
        for z, side in by_lane[lane]:
            rows_l.append(rows)
            zone_l.append(np.full(rows.size, z, dtype=np.int64))
            side_l.append(np.full(rows.size, side, dtype=np.int64))
    if not rows_l:
        e = np.zeros(0, dtype=np.int64)
        return ZoneSides(e, e.copy(), e.copy())
    row, zone, side = np.concatenate(rows_l), np.concatenate(zone_l), np.concatenate(side_l)
    # a row on both lanes of a zone drives towards side 0 (the tracker takes one side)
    key = zone * (path_lanes.shape[0] + 1) + row
    order = np.lexsort((side, key))
    keep = np.ones(order.size, dtype=bool)
    keep[1:] = key[order][1:] != key[order][:-1]
    order = order[keep]
    return ZoneSides(row[order], zone[order], side[order])


def track_zones(
    vehicle_id: IntArray,
    x_m: FloatArray,
    y_m: FloatArray,
    t_s: FloatArray,
    width_m: FloatArray,
    speed_mps: FloatArray,
    *,
    horizon_s: float = PET_HORIZON_S,
) -> tuple[ConflictZones, ZoneSides]:
    """Zones where the tracks of two vehicles cross (no map), and every row's side.

    Each vehicle's track (its moving rows) is a "lane" as wide as the vehicle; pairs whose
    time spans are more than ``horizon_s`` apart never give a PET and are skipped.
    ``zones.lanes`` holds the two vehicles' indices into ``np.unique(vehicle_id)``.
    """
    uniq, code = np.unique(vehicle_id, return_inverse=True)
    moving = speed_mps >= 0.5
    lines: list[FloatArray] = []
    widths = np.zeros(uniq.size)
    span = np.zeros((uniq.size, 2))
    rows_of: list[IntArray] = []
    order = np.argsort(code, kind="stable")
    cut = np.flatnonzero(np.diff(code[order])) + 1
    for k, rows in enumerate(np.split(order, cut)):
        mv = rows[moving[rows]]
        pts = np.stack([x_m[mv], y_m[mv]], axis=1) if mv.size else np.zeros((0, 2))
        if pts.shape[0] >= 2:  # thinned to points about TRACK_STEP_M apart (and its end)
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            keep = np.concatenate([[True], np.diff(np.floor(cum / TRACK_STEP_M)) > 0])
            keep[-1] = True
            pts = pts[keep]
        lines.append(pts)
        widths[k] = float(width_m[rows].max())
        span[k] = (t_s[rows].min(), t_s[rows].max())
        rows_of.append(rows)
    corners, pairs, points = [], [], []
    for a in range(uniq.size):
        if lines[a].shape[0] < MIN_TRACK_POINTS:
            continue
        for b in range(a + 1, uniq.size):
            if lines[b].shape[0] < MIN_TRACK_POINTS:
                continue
            if span[b, 0] - span[a, 1] > horizon_s or span[a, 0] - span[b, 1] > horizon_s:
                continue
            found = crossing_zones([lines[a], lines[b]], [widths[a], widths[b]])
            for q in range(found.lanes.shape[0]):
                corners.append(found.corners[q])
                pairs.append((a, b))
                points.append(found.point[q])
    zones = ConflictZones(
        np.array(corners, dtype=np.float64).reshape(-1, 4, 2),
        np.array(pairs, dtype=np.int64).reshape(-1, 2),
        np.array(points, dtype=np.float64).reshape(-1, 2),
    )
    row_l, zone_l, side_l = [], [], []
    for z, (a, b) in enumerate(zones.lanes.tolist()):
        for which, v in ((0, a), (1, b)):
            rows = rows_of[v]
            row_l.append(rows)
            zone_l.append(np.full(rows.size, z, dtype=np.int64))
            side_l.append(np.full(rows.size, which, dtype=np.int64))
    if not row_l:
        e = np.zeros(0, dtype=np.int64)
        return zones, ZoneSides(e, e.copy(), e.copy())
    return zones, ZoneSides(np.concatenate(row_l), np.concatenate(zone_l), np.concatenate(side_l))


def pet_measurements(
    zones: ConflictZones,
    sides: ZoneSides,
    vehicle_id: IntArray,
    frame_index: IntArray,
    frame_t_s: FloatArray,
    x_m: FloatArray,
    y_m: FloatArray,
    heading_rad: FloatArray,
    length_m: FloatArray,
    *,
    horizon_s: float = PET_HORIZON_S,
) -> list[PetMeasurement]:
    """The PETs a :class:`~socialrow.metrics.pet.PetTracker` fed every frame would measure
    (module docstring), in its order.

    Args:
        zones: ``Z`` conflict zones.
        sides: the rows driving towards each zone's sides (:func:`map_zone_sides`,
            :func:`track_zones`).
        vehicle_id: ``(R,)`` ids, rows sorted by frame then id.
        frame_index: ``(R,)`` frame (0 … F−1) of each row.
        frame_t_s: ``(F,)`` time of each frame [s].
        x_m, y_m, heading_rad, length_m: ``(R,)`` the rows' centres [m], headings [rad] and
            lengths [m].
        horizon_s: longest PET [s].
    """
    nz = zones.lanes.shape[0]
    if nz == 0 or sides.row.size == 0:
        return []
    nframes = frame_t_s.shape[0]
    # per (zone, vehicle): the vehicle's rows from one before its first row with a side
    # until its last row (a vehicle leaves a zone it entered after its side is gone)
    vid_sorted_rows = np.lexsort((frame_index, vehicle_id))
    v_of = vehicle_id[vid_sorted_rows]
    pos_in_vehicle = np.empty(vehicle_id.size, dtype=np.int64)
    pos_in_vehicle[vid_sorted_rows] = np.arange(vehicle_id.size)
    v_cut = np.concatenate([[0], np.flatnonzero(np.diff(v_of)) + 1, [v_of.size]])
    v_first = np.repeat(v_cut[:-1], np.diff(v_cut))  # per sorted position: its vehicle's start
    v_end = np.repeat(v_cut[1:], np.diff(v_cut))
    events: list[list[tuple[int, int, int, float, int, bool]]] = [[] for _ in range(nz)]
    # (frame, phase, vehicle, time, side, stays_inside); phase 0 exit, 1 entry, 2 gone
    key = sides.zone * (int(vehicle_id.max()) + 1) + vehicle_id[sides.row]
    order = np.lexsort((frame_index[sides.row], key))
    srow, szone, sside, skey = sides.row[order], sides.zone[order], sides.side[order], key[order]
    cut = np.concatenate([[0], np.flatnonzero(np.diff(skey)) + 1, [skey.size]])
    for g in range(cut.size - 1):
        a, b = int(cut[g]), int(cut[g + 1])
        z = int(szone[a])
        p0 = int(pos_in_vehicle[srow[a]])
        lo = max(int(v_first[p0]), p0 - 1)
        hi = int(v_end[p0])
        rows = vid_sorted_rows[lo:hi]
        side_of = np.full(rows.size, -1, dtype=np.int64)
        side_pos = pos_in_vehicle[srow[a:b]] - lo
        side_of[side_pos] = sside[a:b]
        entry, exit_ = zone_gaps(
            x_m[rows], y_m[rows], heading_rad[rows], length_m[rows], zones.corners[z : z + 1]
        )
        entry, exit_ = entry[:, 0], exit_[:, 0]
        f = frame_index[rows]
        consecutive = np.diff(f) == 1
        v = int(vehicle_id[rows[0]])
        left = consecutive & (exit_[:-1] > 0.0) & (exit_[1:] <= 0.0)
        came = consecutive & (entry[:-1] > 0.0) & (entry[1:] <= 0.0) & (side_of[1:] >= 0)
        gone = np.flatnonzero(~consecutive)  # absent at frame f[k] + 1
        ev = events[z]
        for k in np.flatnonzero(left).tolist():
            t0, t1 = frame_t_s[f[k]], frame_t_s[f[k + 1]]
            t_out = t0 + (t1 - t0) * exit_[k] / (exit_[k] - exit_[k + 1])
            ev.append((int(f[k + 1]), 0, v, float(t_out), -1, False))
        for k in np.flatnonzero(came).tolist():
            t0, t1 = frame_t_s[f[k]], frame_t_s[f[k + 1]]
            t_in = t0 + (t1 - t0) * entry[k] / (entry[k] - entry[k + 1])
            ev.append(
                (int(f[k + 1]), 1, v, float(t_in), int(side_of[k + 1]), bool(exit_[k + 1] > 0))
            )
        for k in gone.tolist():
            ev.append((int(f[k]) + 1, 2, v, 0.0, -1, False))
        if int(f[-1]) + 1 < nframes:
            ev.append((int(f[-1]) + 1, 2, v, 0.0, -1, False))
    out: list[tuple[int, int, PetMeasurement]] = []
    for z in range(nz):
        ev = sorted(events[z], key=lambda e: (e[0], e[1], e[2]))
        inside: dict[int, int] = {}
        last_exit: list[tuple[float, int] | None] = [None, None]
        for frame, phase, v, t_ev, side, stays in ev:
            if phase == 0:
                s = inside.pop(v, None)
                if s is not None:
                    last = last_exit[s]
                    if last is None or t_ev >= last[0]:
                        last_exit[s] = (t_ev, v)
            elif phase == 1:
                others = [o for o, os in inside.items() if os != side and o != v]
                last = last_exit[1 - side]
                t_frame = float(frame_t_s[frame])
                if others:
                    out.append((frame, v, PetMeasurement(z, others[0], v, 0.0, t_frame)))
                elif last is not None and last[1] != v and t_ev - last[0] <= horizon_s:
                    pet = max(t_ev - last[0], 0.0)
                    out.append((frame, v, PetMeasurement(z, last[1], v, pet, t_frame)))
                if stays:
                    inside[v] = side
            else:
                inside.pop(v, None)
    # the tracker's order: by frame, then entering vehicle (row order), then zone
    out.sort(key=lambda m: (m[0], m[1], m[2].zone))
    return [m for _, _, m in out]


@dataclass(frozen=True)
class Verdicts:
    """The priority verdict of each event (in the events' order).

    Attributes:
        rule: ``(E,)`` the rule's name (:data:`~socialrow.metrics.priority.RULES`) or
            :data:`GEOMETRIC`.
        priority_id: ``(E,)`` the vehicle that had priority, -1 where geometric.
        yield_failure_id: ``(E,)`` the vehicle that failed to yield, -1 where geometric.
    """

    rule: tuple[str, ...]
    priority_id: IntArray
    yield_failure_id: IntArray


def judge_events(
    kind: Sequence[str],
    owner_row: IntArray,
    intruder_row: IntArray,
    vehicle_id: IntArray,
    heading_rad: FloatArray,
    priority: IntArray,
    changing: BoolArray,
    *,
    has_rules: bool,
) -> Verdicts:
    """Who had priority in each event (module docstring).

    Args:
        kind: ``(E,)`` ``violation`` or ``headway_intrusion``.
        owner_row: ``(E,)`` the owner's row at the event's start; ``intruder_row`` likewise.
        vehicle_id, heading_rad, priority, changing: ``(R,)`` per row.
        has_rules: the map carries right-of-way rules.
    """
    e = len(kind)
    rule = [GEOMETRIC] * e
    prio_id = np.full(e, -1, dtype=np.int64)
    fail_id = np.full(e, -1, dtype=np.int64)
    if not has_rules or e == 0:
        return Verdicts(tuple(rule), prio_id, fail_id)
    oj, oi = np.asarray(owner_row), np.asarray(intruder_row)
    hj, hi = heading_rad[oj], heading_rad[oi]
    judged = np.array([k == "violation" for k in kind]) | paths_cross(hj, hi)
    judged &= (priority[oj] >= 0) & (priority[oi] >= 0)
    if judged.any():
        j = np.flatnonzero(judged)
        args = (priority[oj[j]], priority[oi[j]], changing[oj[j]], changing[oi[j]], hj[j], hi[j])
        rules = priority_rules(*args)
        owner_first = owner_has_priority(*args, right_hand=-1)
        for k, idx in enumerate(j.tolist()):
            rule[idx] = RULES[int(rules[k])]
        prio_id[j] = np.where(owner_first, vehicle_id[oj[j]], vehicle_id[oi[j]])
        fail_id[j] = np.where(owner_first, vehicle_id[oi[j]], vehicle_id[oj[j]])
    return Verdicts(tuple(rule), prio_id, fail_id)
