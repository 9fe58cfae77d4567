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

from socialrow.metrics.pet import PET_HORIZON_S, ConflictZones, PetMeasurement, crossing_zones
from socialrow.metrics.priority import RULES, owner_has_priority, paths_cross, priority_rules

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

GEOMETRIC = "geometric"
"""The rule of an event judged by the paper's geometric charge alone."""
MIN_TRACK_POINTS = 2
ZONE_MARGIN_M = 15.0
"""Rows farther than this beyond a zone's corners (plus half the vehicle) are not compared
with it: between two frames nothing crosses a zone's boundaries from there [m]."""
TRACK_STEP_M = 1.0
"""Spacing of the points a track is thinned to before its crossings are sought [m]."""


def driven_lanes(path_lanes: IntArray, path_max_s_m: FloatArray | None = None) -> IntArray:
    """The lanes a path drives on or towards, for PET: its lanes, less those that only
    share their first metres with it (a finite ``path_max_s_m``); ``(P, W)`` in, ``(P, W)``
    out (a path table or one path per row)."""
    if path_max_s_m is None:
        return path_lanes
    out: IntArray = np.where(np.isfinite(path_max_s_m), -1, path_lanes)
    return out


def track_zones(
    vehicle_id: IntArray,
    x_m: FloatArray,
    y_m: FloatArray,
    t_s: FloatArray,
    width_m: FloatArray,
    speed_mps: FloatArray,
    *,
    horizon_s: float = PET_HORIZON_S,
) -> tuple[ConflictZones, IntArray]:
    """Zones where the tracks of two vehicles cross (no map), and every row's "lane".

    Each vehicle's track (its moving rows) is a "lane" as wide as the vehicle; pairs whose
    time spans are more than ``horizon_s`` apart never give a PET and are skipped.
    ``zones.lanes`` holds the two vehicles' indices into ``np.unique(vehicle_id)``, and each
    row's lane (``(R, 1)``, for :func:`pet_measurements`) is its vehicle's index.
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
    row_lanes = np.asarray(code, dtype=np.int64).reshape(-1, 1)  # a vehicle's "lane": itself
    return zones, row_lanes


@dataclass(frozen=True)
class PetColumns:
    """PETs as columns, in :class:`~socialrow.metrics.pet.PetTracker` order: each row one
    :class:`~socialrow.metrics.pet.PetMeasurement` (:meth:`measurements` builds them).

    Attributes:
        zone: ``(N,)`` row of the zone in the :class:`~socialrow.metrics.pet.ConflictZones`.
        first_id: ``(N,)`` the vehicle that passed first.
        second_id: ``(N,)`` the vehicle that entered after it.
        pet_s: ``(N,)`` entry of the second minus exit of the first [s].
        t_s: ``(N,)`` time of the frame at which the second vehicle entered [s].
    """

    zone: IntArray
    first_id: IntArray
    second_id: IntArray
    pet_s: FloatArray
    t_s: FloatArray

    @classmethod
    def empty(cls) -> PetColumns:
        """No PETs."""
        none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float64)
        return cls(none_i, none_i, none_i, none_f, none_f)

    @property
    def size(self) -> int:
        """Number of PETs."""
        return int(self.pet_s.shape[0])

    def measurements(self) -> list[PetMeasurement]:
        """One :class:`~socialrow.metrics.pet.PetMeasurement` per row, in order."""
        cols = (self.zone, self.first_id, self.second_id, self.pet_s, self.t_s)
        return [
            PetMeasurement(z, a, b, p, t)
            for z, a, b, p, t in zip(*(c.tolist() for c in cols), strict=True)
        ]


def pet_measurements(
    zones: ConflictZones,
    row_lanes: IntArray,
    vehicle_id: IntArray,
    frame_index: IntArray,
    frame_t_s: FloatArray,
    x_m: FloatArray,
    y_m: FloatArray,
    heading_rad: FloatArray,
    length_m: FloatArray,
    *,
    row_path: IntArray | None = None,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
    horizon_s: float = PET_HORIZON_S,
    vehicle_rows: tuple[IntArray, IntArray] | None = None,
) -> list[PetMeasurement]:
    """The PETs a :class:`~socialrow.metrics.pet.PetTracker` fed every frame would measure
    (module docstring), in its order: :func:`pet_columns` (same arguments) as objects."""
    return pet_columns(
        zones, row_lanes, vehicle_id, frame_index, frame_t_s, x_m, y_m, heading_rad, length_m,
        row_path=row_path, heading_cos_sin=heading_cos_sin, horizon_s=horizon_s,
        vehicle_rows=vehicle_rows,
    ).measurements()  # fmt: skip


def pet_columns(
    zones: ConflictZones,
    row_lanes: IntArray,
    vehicle_id: IntArray,
    frame_index: IntArray,
    frame_t_s: FloatArray,
    x_m: FloatArray,
    y_m: FloatArray,
    heading_rad: FloatArray,
    length_m: FloatArray,
    *,
    row_path: IntArray | None = None,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
    horizon_s: float = PET_HORIZON_S,
    vehicle_rows: tuple[IntArray, IntArray] | None = None,
) -> PetColumns:
    """The PETs a :class:`~socialrow.metrics.pet.PetTracker` fed every frame would measure
    (module docstring), in its order, as columns (a recording's tens of thousands of PETs
    cost more as objects than to measure).

    A row drives towards side 0 of zone z when ``zones.lanes[z, 0]`` is among its lanes,
    else towards side 1 when ``zones.lanes[z, 1]`` is.

    Args:
        zones: ``Z`` conflict zones.
        row_lanes: ``(R, H)`` the lanes each row drives on or towards, -1 padded
            (:func:`driven_lanes`; :func:`track_zones`' for zones of tracks), or with
            ``row_path`` a ``(P, H)`` table of them.
        row_path: ``(R,)`` row of ``row_lanes`` of each row (-1: none), ``None`` when
            ``row_lanes`` has one row per row.
        heading_cos_sin: ``np.cos`` and ``np.sin`` of ``heading_rad`` where at hand.
        vehicle_rows: :func:`~socialrow.metrics.map_matching.vehicle_groups` of
            ``vehicle_id`` where at hand.
        vehicle_id: ``(R,)`` ids, rows sorted by frame then id.
        frame_index: ``(R,)`` frame (0 … F−1) of each row.
        frame_t_s: ``(F,)`` time of each frame [s].
        x_m, y_m, heading_rad, length_m: ``(R,)`` the rows' centres [m], headings [rad] and
            lengths [m].
        horizon_s: longest PET [s].
    """
    from socialrow.metrics.map_kernels import zone_events, zone_pets
    from socialrow.metrics.map_matching import vehicle_groups

    nz = zones.lanes.shape[0]
    lanes = np.ascontiguousarray(row_lanes, dtype=np.int64)
    if row_path is None:
        lanes = lanes.reshape(vehicle_id.shape[0], -1)
        row_path = np.arange(vehicle_id.shape[0], dtype=np.int64)
    if nz == 0 or vehicle_id.size == 0 or not (lanes >= 0).any():
        return PetColumns.empty()
    n_lanes = int(max(lanes.max(), zones.lanes.max())) + 1
    # lane -> zones (CSR)
    zl = zones.lanes.reshape(-1)
    zone_of = np.repeat(np.arange(nz, dtype=np.int64), 2)
    by_lane = np.argsort(zl, kind="stable")
    lz_zone = zone_of[by_lane]
    lz_start = np.searchsorted(zl[by_lane], np.arange(n_lanes + 1)).astype(np.int64)
    radius = np.hypot(*(zones.corners - zones.point[:, None, :]).transpose(2, 0, 1)).max(axis=1)
    reach = radius + ZONE_MARGIN_M
    order, vstart = (
        vehicle_rows
        if vehicle_rows is not None
        else vehicle_groups(np.asarray(vehicle_id, dtype=np.int64))
    )
    cos_sin = heading_cos_sin or (np.cos(heading_rad), np.sin(heading_rad))
    ez, ef, ep, ev, et, es, ek = zone_events(
        order, vstart, np.asarray(vehicle_id, np.int64), np.asarray(frame_index, np.int64),
        np.asarray(frame_t_s, np.float64), x_m, y_m, cos_sin[0], cos_sin[1], length_m,
        np.ascontiguousarray(row_path, dtype=np.int64), lanes, lz_start, lz_zone,
        np.ascontiguousarray(zones.lanes), np.ascontiguousarray(zones.corners),
        np.ascontiguousarray(zones.point), reach,
    )  # fmt: skip
    if ez.size == 0:
        return PetColumns.empty()
    srt = np.lexsort((ev, ep, ef, ez))
    oz, o1, o2, op, of = zone_pets(
        ez[srt], ef[srt], ep[srt], ev[srt], et[srt], es[srt], ek[srt],
        np.asarray(frame_t_s, np.float64), float(horizon_s),
    )  # fmt: skip
    # the tracker's order: by frame, then entering vehicle (row order), then zone
    out = np.lexsort((oz, o2, of))
    return PetColumns(
        np.asarray(oz[out], dtype=np.int64),
        np.asarray(o1[out], dtype=np.int64),
        np.asarray(o2[out], dtype=np.int64),
        np.asarray(op[out], dtype=np.float64),
        np.asarray(frame_t_s, dtype=np.float64)[of[out]],
    )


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
