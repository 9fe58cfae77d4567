"""Map matching of recorded rows, the compiled path leaders against the simulator's
:func:`~socialrow.metrics.headway.path_leaders`, and the batched PET against a frame-by-frame
:class:`~socialrow.metrics.pet.PetTracker`."""

from __future__ import annotations

import itertools

import map_matching_reference as reference
import numpy as np
import pytest
from urban_scenes import LANE_W, Drive, busy_junction, drive_rows, intersection_map, route

from socialrow.metrics import map_kernels
from socialrow.metrics.conflicts import driven_lanes, pet_measurements, track_zones
from socialrow.metrics.headway import path_leaders
from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.map_kernels import frame_path_leaders
from socialrow.metrics.map_matching import (
    _CELL_M,
    CANDIDATES,
    MAX_HEADING_RAD,
    OFF_MAP_COST,
    TOLERANCE_M,
    _Segments,
    match_lanes,
    transition_costs,
    vehicle_groups,
)
from socialrow.metrics.pet import PetTracker, zone_gaps


def _rows(lane_map, drives):  # type: ignore[no-untyped-def]
    parts = [drive_rows(lane_map, d) for d in drives]
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    order = np.lexsort((cols["vehicle_id"], cols["frame"]))
    return {k: v[order] for k, v in cols.items()}


def _lane_ids(lane_map, match, cols, vid):  # type: ignore[no-untyped-def]
    lanes = match.lane[cols["vehicle_id"] == vid]
    seq = [int(lanes[0])] + [int(b) for a, b in itertools.pairwise(lanes) if a != b]
    return [lane_map.lane_ids[k] if k >= 0 else "-" for k in seq]


def test_each_drive_is_matched_to_its_route_also_where_connectors_overlap() -> None:
    m = intersection_map(2)
    drives = [
        Drive(1, route("W", "N", 0), 40.0, 0.0, 12.0, 8.0),  # left turn
        Drive(2, route("W", "E", 0), 40.0, 0.0, 12.0, 8.0),  # straight on, same lane
        Drive(3, route("W", "S", 1), 40.0, 0.0, 12.0, 8.0),  # right turn
        Drive(4, route("S", "N", 1), 30.0, 0.0, 12.0, 9.0),
    ]
    cols = _rows(m, drives)
    match = match_lanes(m, cols["vehicle_id"], cols["t_s"], cols["x_m"], cols["y_m"],
                        cols["heading_rad"])  # fmt: skip
    for d in drives:
        assert _lane_ids(m, match, cols, d.vid) == d.lanes
    # s along the lane: on the approach lane s is the path coordinate itself
    first = cols["vehicle_id"] == 1
    on_approach = match.lane[first] == m.lane_ids.index("in_W_0")
    t = cols["t_s"][first][on_approach]
    np.testing.assert_allclose(match.s_m[first][on_approach], 40.0 + 8.0 * t, atol=1e-9)
    np.testing.assert_allclose(match.lateral_m[first], 0.0, atol=1e-6)
    assert (match.change_key == 0).all() and not match.changing.any()
    # the left-turner's path runs on through its connector and exit (offsets: lane lengths)
    row = np.flatnonzero(first)[0]
    path = [m.lane_ids[k] for k in match.path_lanes[row] if k >= 0]
    assert path[:3] == ["in_W_0", "WN_0", "out_N_0"]
    assert match.path_offsets_m[row, 1] == pytest.approx(m.lengths_m[m.lane_ids.index("in_W_0")])
    # ... and holds the other connectors leaving its stop line for the metres they share
    finite = np.isfinite(match.path_max_s_m[row])
    alternatives = {m.lane_ids[k] for k in match.path_lanes[row][finite]}
    assert alternatives == {"WE_0"}


def test_lane_change_between_adjacent_lanes_is_one_and_marks_changing_rows() -> None:
    m = intersection_map(2)
    cols = _rows(m, [Drive(1, route("W", "E", 1), 0.0, 0.0, 8.0, 10.0)])
    t = cols["t_s"]
    cols["y_m"] = cols["y_m"] + np.clip((t - 2.0) / 3.0, 0, 1) * LANE_W  # to lane 0
    match = match_lanes(m, cols["vehicle_id"], t, cols["x_m"], cols["y_m"], cols["heading_rad"])
    assert _lane_ids(m, match, cols, 1) == ["in_W_1", "in_W_0"]
    assert match.change_key[-1] == 1
    changed = t[np.flatnonzero(np.diff(match.lane))[0] + 1]
    assert (np.abs(t[match.changing] - changed) <= 1.5 + 1e-9).all() and match.changing.any()


def test_transition_costs_rank_staying_successors_lane_changes_and_jumps() -> None:
    m = intersection_map(2)
    c = transition_costs(m)
    a, succ = m.lane_ids.index("in_W_0"), m.lane_ids.index("WN_0")
    adj, far = m.lane_ids.index("in_W_1"), m.lane_ids.index("out_S_0")
    assert c[a, a] == 0.0 < c[a, succ] < c[a, adj] < c[a, far]
    assert c[a, m.num_lanes] == c[m.num_lanes, a] > 0.0


@pytest.mark.parametrize("seed", range(3))
def test_fused_matching_equals_candidates_then_viterbi(seed: int) -> None:
    """match_vehicle_lanes (one vehicle at a time) gives the three-step kernels' lanes, s and
    lateral offsets bit for bit, with rows pushed off their lanes, turned and off the map."""
    m, table = busy_junction(6000, per_frame=12, seed=seed)
    rng = np.random.default_rng(seed)
    vid = np.asarray(table["vehicle_id"], dtype=np.int64)
    n = vid.size
    x = np.asarray(table["x_m"]) + rng.normal(0.0, 0.8, n)
    y = np.asarray(table["y_m"]) + rng.normal(0.0, 0.8, n)
    th = np.asarray(table["heading_rad"]) + rng.normal(0.0, 0.3, n)
    away = rng.random(n) < 0.02  # some rows far off the map
    x[away] += 500.0
    segs = _Segments(m, TOLERANCE_M)
    grid = (
        x, y, np.cos(th), np.sin(th), segs.ax, segs.ay, segs.ux, segs.uy, segs.length,
        segs.s0, segs.lane, segs.half_width, segs.lane_length, segs.cell_start,
        segs.cell_segments, segs.x0, segs.y0, _CELL_M, segs.nx, segs.ny, TOLERANCE_M,
        float(MAX_HEADING_RAD), CANDIDATES,
    )  # fmt: skip
    order, vstart = vehicle_groups(vid)
    cost = transition_costs(m)
    cand_lane, cand_s, cand_lat, cand_cost = reference.lane_candidates(*grid)
    choice = reference.choose_lanes(order, vstart, cand_lane, cand_cost, cost, OFF_MAP_COST)
    ref = reference.chosen_lanes(choice, cand_lane, cand_s, cand_lat)
    got = map_kernels.match_vehicle_lanes(order, vstart, *grid, cost, OFF_MAP_COST)
    assert (ref[0] < 0).any() and (ref[0] >= 0).mean() > 0.5
    for a, b in zip(got, ref, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("seed", range(6))
def test_frame_path_leaders_equal_path_leaders_frame_by_frame(seed: int) -> None:
    rng = np.random.default_rng(seed)
    frames = rng.integers(1, 12, size=30)
    starts = np.concatenate([[0], np.cumsum(frames)]).astype(np.int64)
    n, h = int(starts[-1]), 5
    # a lane appears at most once in a path (as in every path map matching builds)
    lanes = np.array([rng.permutation(8)[:h] for _ in range(n)], dtype=np.int64)
    lanes[rng.random((n, h)) < 0.3] = -1
    lanes[rng.random(n) < 0.1, 0] = -1
    offsets = np.round(rng.uniform(0, 60, size=(n, h)), 1)
    offsets[:, 0] = 0.0
    max_s = np.where(rng.random((n, h)) < 0.3, np.round(rng.uniform(0, 20, (n, h)), 1), np.inf)
    max_s[:, 0] = np.inf
    s = np.round(rng.uniform(0, 40, size=n), 0)  # ties on purpose
    length = rng.uniform(2, 6, size=n)
    index = np.where(lanes[:, 0] >= 0, np.arange(n), -1)
    leader, gap = frame_path_leaders(starts, index, lanes, offsets, max_s, s, length)
    for f in range(frames.size):
        a, b = int(starts[f]), int(starts[f + 1])
        ref_leader, ref_gap = path_leaders(
            lanes[a:b], offsets[a:b], lanes[a:b, 0], s[a:b], length[a:b], max_s[a:b]
        )
        got = np.where(leader[a:b] >= 0, leader[a:b] - a, -1)
        np.testing.assert_array_equal(got, ref_leader)
        np.testing.assert_array_equal(gap[a:b], ref_gap)


def _tracker_replay(zones, row_lanes, cols):  # type: ignore[no-untyped-def]
    """The PetTracker fed every frame: the reference of pet_measurements."""
    nz = zones.lanes.shape[0]
    tracker = PetTracker(nz)
    frames = np.unique(cols["frame"])
    for f in frames:
        rows = np.flatnonzero(cols["frame"] == f)
        entry, exit_ = zone_gaps(cols["x_m"][rows], cols["y_m"][rows], cols["heading_rad"][rows],
                                 cols["length_m"][rows], zones.corners)  # fmt: skip
        on = row_lanes[rows]
        first = (on[:, :, None] == zones.lanes[None, None, :, 0]).any(axis=1)
        second = (on[:, :, None] == zones.lanes[None, None, :, 1]).any(axis=1)
        side = np.where(first, 0, np.where(second, 1, -1))
        tracker.update(float(cols["t_s"][rows[0]]), cols["vehicle_id"][rows], entry, exit_, side)
    return tracker.measurements


def _random_crossings(seed: int) -> list[Drive]:
    rng = np.random.default_rng(seed)
    routes = [("W", "E", 0), ("S", "N", 1), ("E", "W", 1), ("N", "S", 0), ("W", "N", 0),
              ("S", "E", 1), ("E", "S", 0), ("N", "W", 0), ("S", "N", 0)]  # fmt: skip
    drives = []
    for vid in range(1, 9):
        frm, to, k = routes[int(rng.integers(len(routes)))]
        if (frm, to) in {("W", "N"), ("E", "S")}:  # left turns, from lane 0
            k = 0
        if (frm, to) in {("S", "E"), ("N", "W")}:  # right turns, from the right lane
            k = 1
        t0 = float(np.round(rng.uniform(0, 3), 1))
        speed = float(rng.uniform(6, 12))
        drives.append(Drive(vid, route(frm, to, k), float(rng.uniform(50, 75)), t0,
                            float(np.round(rng.uniform(5, 9), 1)), speed))  # fmt: skip
    return drives


@pytest.mark.parametrize("room", [1024, 1])
@pytest.mark.parametrize("seed", range(5))
def test_batched_pet_equals_the_tracker_on_the_map(
    seed: int, room: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Also with room for one event at first: the kernel then stops at every vehicle that
    does not fit and resumes there with twice the room."""
    calls: list[int] = []
    kernel = map_kernels._zone_events_into

    def counted(*args: object) -> tuple[int, int]:
        calls.append(1)
        return kernel(*args)

    monkeypatch.setattr(map_kernels, "_zone_events_into", counted)
    monkeypatch.setattr(map_kernels, "ZONE_EVENTS_MIN_ROOM", room)
    monkeypatch.setattr(map_kernels, "ZONE_EVENTS_ROOM_PER_ROW", 0.0)
    m = intersection_map(2)
    cols = _rows(m, _random_crossings(seed))
    match = match_lanes(m, cols["vehicle_id"], cols["t_s"], cols["x_m"], cols["y_m"],
                        cols["heading_rad"])  # fmt: skip
    sides = driven_lanes(match.path_lanes, match.path_max_s_m)
    fidx = np.unique(cols["frame"], return_inverse=True)[1]
    times = np.unique(cols["t_s"])
    got = pet_measurements(m.zones, sides, cols["vehicle_id"], fidx, times, cols["x_m"],
                           cols["y_m"], cols["heading_rad"], cols["length_m"])  # fmt: skip
    want = _tracker_replay(m.zones, sides, cols)
    assert want, "the scene has crossings"
    assert got == want
    assert (len(calls) > 3) == (room == 1)


@pytest.mark.parametrize("seed", range(3))
def test_batched_pet_equals_the_tracker_on_track_zones(seed: int) -> None:
    m = intersection_map(2)
    cols = _rows(m, _random_crossings(seed + 10))
    zones, sides = track_zones(cols["vehicle_id"], cols["x_m"], cols["y_m"], cols["t_s"],
                               cols["width_m"], cols["speed_mps"])  # fmt: skip
    fidx = np.unique(cols["frame"], return_inverse=True)[1]
    times = np.unique(cols["t_s"])
    got = pet_measurements(zones, sides, cols["vehicle_id"], fidx, times, cols["x_m"],
                           cols["y_m"], cols["heading_rad"], cols["length_m"])  # fmt: skip
    assert got == _tracker_replay(zones, sides, cols)


def test_unlinked_lanes_side_by_side_are_neighbours_crossing_ones_are_not() -> None:
    m = intersection_map(2)
    bare = LaneMap.from_lanes(
        m.lane_ids, m.centerlines, m.widths_m,
        successors=[[m.lane_ids[s] for s in ss] for ss in m.successors],
    )  # fmt: skip
    pairs = {
        (bare.lane_ids[a], bare.lane_ids[b])
        for a, b in zip(*np.nonzero(bare.side_by_side), strict=True)
    }
    declared = {
        (m.lane_ids[a], m.lane_ids[b]) for a, b in zip(*np.nonzero(m.adjacent_matrix), strict=True)
    }
    assert declared <= pairs
    # the straight connectors from the two lanes of an approach also run side by side;
    # crossing connectors and opposite lanes never do
    assert ("WE_0", "WE_1") in pairs
    assert ("WE_0", "SN_0") not in pairs and ("in_W_0", "out_W_0") not in pairs
