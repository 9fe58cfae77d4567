"""Scoring recordings at intersections: hand-made scenes with known answers (a lane map of a
four-way junction, vehicles driving given lanes at given speeds — ``urban_scenes.py``), the
batched path against the per-frame reference, rotation invariance, and the real INTERACTION
sample."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from urban_scenes import LANE_W, Drive, intersection_map, recording, route

from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers import Trajectories, TrajectoryError, read_trajectories
from socialrow.metrics.scoring import ScoreOptions, Scores, _score, score_trajectories

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data"
INTERACTION = SHARED / "interaction-intersection"


def scored(
    table: pa.Table, lane_map: LaneMap | None, *, lanes: str = "auto", per_frame: bool = False,
    types: str | None = None,
) -> Scores:  # fmt: skip
    tr = read_trajectories(table, map="none")
    if lane_map is not None:
        tr = dataclasses.replace(tr, lane_map=lane_map)
    opts = ScoreOptions(lanes=lanes, types=None if types is None else frozenset(types.split(",")))
    return _score(tr, opts, None, per_frame=per_frame)


def rows(sc: Scores) -> dict[int, dict[str, object]]:
    return {r["vehicle_id"]: r for r in sc.vehicles.to_pylist()}


# A on the priority road (W -> E); B from the south runs across in front of it; C from the
# north stops at its stop line until A has passed, then goes.
PRIORITY_SCENE = [
    Drive(1, route("W", "E"), 40.0, 0.0, 12.0, 10.0),
    Drive(2, route("S", "N"), 42.0, 0.0, 12.0, 10.0),
    Drive(3, route("N", "S"), 60.0, 0.0, 14.0, [(0, 10), (1.5, 0), (7, 0), (9, 8), (14, 8)]),
]


@pytest.mark.parametrize("per_frame", [False, True])
def test_car_running_across_is_charged_the_one_that_waited_is_not(per_frame: bool) -> None:
    m = intersection_map(1, priority_road="EW")
    sc = scored(recording(m, PRIORITY_SCENE), m, per_frame=per_frame)
    assert sc.lane_source == "map" and sc.priority_rules
    ev = sc.event_table.to_pylist()
    violations = [e for e in ev if e["kind"] == "violation"]
    assert [(e["owner_id"], e["intruder_id"]) for e in violations] == [(1, 2)]
    (e,) = violations
    assert e["rule"] == "lane_priority" and e["priority_id"] == 1 and e["yield_failure_id"] == 2
    assert e["owner_type"] == e["intruder_type"] == "car"
    v = rows(sc)
    assert (v[2]["row_violations"], v[2]["yield_failures"]) == (1, 1)
    for waited in (1, 3):
        assert (v[waited]["row_violations"], v[waited]["yield_failures"]) == (0, 0)


def test_without_rules_the_charge_is_geometric() -> None:
    m = intersection_map(1)  # no priorities on the map
    sc = scored(recording(m, PRIORITY_SCENE), m)
    assert not sc.priority_rules
    ev = [e for e in sc.event_table.to_pylist() if e["kind"] == "violation"]
    assert [(e["intruder_id"], e["rule"], e["priority_id"]) for e in ev] == [(2, "geometric", -1)]
    assert rows(sc)[2]["yield_failures"] == 0


def test_batched_equals_per_frame_on_an_intersection() -> None:
    m = intersection_map(2, priority_road="EW")
    drives = [
        *PRIORITY_SCENE,
        Drive(4, route("W", "E", 1), 20.0, 0.0, 10.0, 12.0),
        Drive(5, route("W", "E", 1), 32.0, 0.0, 10.0, 9.0),
        Drive(6, route("E", "S", 0), 50.0, 1.0, 9.0, 8.0),
    ]
    table = recording(m, drives)
    a, b = scored(table, m), scored(table, m, per_frame=True)
    assert a.vehicles.equals(b.vehicles)
    assert a.event_table.equals(b.event_table)


@pytest.mark.parametrize("lanes", ["map", "paths"])
def test_turns_are_not_lane_changes(lanes: str) -> None:
    m = intersection_map(2)
    drives = [
        Drive(1, route("W", "N", 0), 50.0, 0.0, 9.0, 8.0),  # left turn
        Drive(2, route("W", "S", 1), 50.0, 0.0, 9.0, 8.0),  # right turn
        Drive(3, route("S", "N", 0), 50.0, 0.0, 9.0, 8.0),  # straight on
    ]
    sc = scored(recording(m, drives), m if lanes == "map" else None, lanes=lanes)
    assert sc.lane_source == lanes
    assert {k: r["lane_changes"] for k, r in rows(sc).items()} == {1: 0, 2: 0, 3: 0}


@pytest.mark.parametrize("lanes", ["map", "paths"])
def test_a_real_lane_change_counts_once(lanes: str) -> None:
    m = intersection_map(2)
    # on the right lane, then across to the left lane over 3 s (lateral offset ramps 0 -> 3.5 m)
    table = recording(m, [Drive(1, route("W", "E", 1), 0.0, 0.0, 9.0, 10.0)])
    t = np.asarray(table.column("t_s"))
    shift = np.clip((t - 2.0) / 3.0, 0.0, 1.0) * LANE_W
    slope = np.where((t > 2.0) & (t < 5.0), LANE_W / 30.0, 0.0)  # d(shift)/ds at 10 m/s
    table = table.set_column(
        table.schema.get_field_index("y_m"), "y_m", pa.array(np.asarray(table["y_m"]) + shift)
    )
    table = table.set_column(
        table.schema.get_field_index("heading_rad"), "heading_rad", pa.array(np.arctan(slope))
    )
    sc = scored(table, m if lanes == "map" else None, lanes=lanes)
    assert rows(sc)[1]["lane_changes"] == 1


def _crossing_scene() -> list[Drive]:
    # A eastbound, B northbound, both at 10 m/s; B reaches the crossing 2 s after A
    return [
        Drive(1, route("W", "E"), 60.0, 0.0, 8.0, 10.0),
        Drive(2, route("S", "N"), 40.0, 0.0, 8.0, 10.0),
    ]


def _time_at(d: Drive, s: float) -> float:
    """When a constant-speed drive's centre reaches path coordinate s."""
    assert isinstance(d.speed, float)
    return d.t0 + (s - d.s0) / d.speed


@pytest.mark.parametrize("lanes", ["map", "paths"])
def test_right_angle_crossing_has_no_headway_and_the_hand_computed_pet(lanes: str) -> None:
    m = intersection_map(1)
    a, b = _crossing_scene()
    sc = scored(recording(m, [a, b]), m if lanes == "map" else None, lanes=lanes)
    v = rows(sc)
    assert v[1]["min_thw_s"] == v[2]["min_thw_s"] == np.inf
    assert v[1]["min_ttc_s"] == v[2]["min_ttc_s"] == np.inf
    # A drives along y = -w/2 (x from -92), B along x = +w/2 (y from -92); they cross at
    # (w/2, -w/2). The zone is as wide as the lanes (map) or the vehicles (paths); A leaves
    # it when its rear passes the zone's far edge, B enters when its front reaches its edge.
    half = LANE_W / 2 if lanes == "map" else a.width / 2
    a_to_cross = 80.0 + 12.0 + LANE_W / 2  # along A's path from its lane's start
    b_to_cross = 80.0 + 12.0 - LANE_W / 2
    t_a_out = _time_at(a, a_to_cross + half + a.length / 2)
    t_b_in = _time_at(b, b_to_cross - half - b.length / 2)
    assert sc.pet_s == pytest.approx((t_b_in - t_a_out,), abs=1e-9)
    assert v[1]["min_pet_s"] == v[2]["min_pet_s"] == pytest.approx(t_b_in - t_a_out, abs=1e-9)


def test_follower_on_the_route_has_the_hand_computed_gap_across_lanes() -> None:
    m = intersection_map(1)
    # both turn left W -> N; the leader is 15 m ahead along the path, on the connector while
    # the follower is still on its approach lane
    lead = Drive(1, route("W", "N"), 85.0, 0.0, 0.5, 10.0)
    follow = Drive(2, route("W", "N"), 70.0, 0.0, 0.5, 10.0)
    sc = scored(recording(m, [lead, follow]), m)
    gap = 15.0 - 4.5
    assert rows(sc)[2]["min_thw_s"] == pytest.approx(gap / 10.0, abs=1e-6)


def test_cyclist_overtaken_by_a_car_keeps_its_type_and_size() -> None:
    m = intersection_map(2)
    bike = Drive(1, route("W", "E", 1), 30.0, 0.0, 8.0, 4.0, length=1.8, width=0.6,
                 agent_type="bicycle", lateral=-0.9)  # fmt: skip
    # the car passes at 12 m/s and cuts back in ahead of the cyclist
    car = Drive(2, route("W", "E", 1), 10.0, 0.0, 8.0, 12.0,
                lateral=[(0, 1.2), (2.5, 1.2), (3.1, -0.9)])  # fmt: skip
    sc = scored(recording(m, [bike, car]), m)
    v = rows(sc)
    assert v[1]["type"] == "bicycle" and v[2]["type"] == "car"
    ev = sc.event_table.to_pylist()
    # the car cuts in ahead of the cyclist: it enters the cyclist's right of way
    assert [(e["owner_id"], e["intruder_id"], e["kind"]) for e in ev] == [(1, 2, "violation")]
    assert v[2]["row_violations"] == 1 and v[1]["row_violations_suffered"] == 1
    for e in ev:
        parties = {e["owner_id"]: e["owner_type"], e["intruder_id"]: e["intruder_type"]}
        assert parties == {1: "bicycle", 2: "car"}
    tr = read_trajectories(recording(m, [bike, car]), map="none")
    assert set(np.unique(tr.length_m[tr.vehicle_id == 1])) == {1.8}
    # bicycles can be left out
    only_cars = scored(recording(m, [bike, car]), m, types="car")
    assert set(rows(only_cars)) == {2} and only_cars.obstacles == {"bicycle": 1}


def test_parked_car_is_not_scored() -> None:
    m = intersection_map(2)
    parked = Drive(1, route("W", "E", 0), 60.0, 0.0, 9.0, 0.0)
    moving = Drive(2, route("W", "E", 1), 10.0, 0.0, 9.0, 10.0)
    sc = scored(recording(m, [parked, moving]), m)
    assert set(rows(sc)) == {2} and sc.obstacles == {"parked": 1}
    with_parked = scored(recording(m, [parked, moving]), m, types="car,parked")
    assert set(rows(with_parked)) == {1, 2}


def test_rotated_by_37_degrees_scores_the_same() -> None:
    m = intersection_map(2, priority_road="EW")
    drives = [*PRIORITY_SCENE, Drive(4, route("W", "E", 1), 20.0, 0.0, 10.0, 12.0)]
    angle = np.radians(37.0)
    base = scored(recording(m, drives), m)
    turned = scored(recording(m, drives, angle_rad=angle), m.transformed(angle))
    for name in base.vehicles.column_names:
        a = base.vehicles.column(name).to_pylist()
        b = turned.vehicles.column(name).to_pylist()
        if isinstance(a[0], float):
            np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6, err_msg=name)
        else:
            assert a == b, name
    assert (
        base.event_table.column("rule").to_pylist() == turned.event_table.column("rule").to_pylist()
    )
    np.testing.assert_allclose(base.pet_s, turned.pet_s, atol=1e-6)
    no_map = scored(recording(m, drives), None, lanes="paths")
    no_map_turned = scored(recording(m, drives, angle_rad=angle), None, lanes="paths")
    np.testing.assert_allclose(
        no_map.vehicles.column("min_thw_s").to_numpy(),
        no_map_turned.vehicles.column("min_thw_s").to_numpy(),
        rtol=1e-6,
    )


def test_a_map_of_another_place_is_refused() -> None:
    m = intersection_map(1)
    far = m.transformed(0.0, (500.0, 0.0))
    with pytest.raises(TrajectoryError, match="does not match the recording"):
        scored(recording(m, _crossing_scene()), far)


def test_straight_road_without_lanes_still_clusters() -> None:
    m = intersection_map(2)
    drives = [Drive(1, route("W", "E", 0), 0.0, 0.0, 5.0), Drive(2, route("W", "E", 1), 5.0, 0, 5)]
    sc = scored(recording(m, drives), None)
    assert sc.lane_source == "clustered" and sc.num_lanes == 2


# ---------------------------------------------------------------- the real sample


@pytest.mark.skipif(not INTERACTION.exists(), reason="../shared/data not present")
def test_interaction_sample_lane_changes_only_across_lanelet_boundaries() -> None:
    tr: Trajectories = read_trajectories(INTERACTION / "vehicle_tracks_000.csv")
    assert tr.lane_map is not None
    sc = score_trajectories(tr)
    assert sc.lane_source == "map"
    changes = sc.vehicles.column("lane_changes").to_numpy()
    # 58 "lane changes" with clustered lanes (every turn counted); only real moves between
    # neighbouring lanelets now (17: the two-lane eastbound exit, a turn pocket, the
    # westbound exit)
    assert 0 < changes.sum() <= 20 and changes.max() == 1
    from socialrow.metrics.map_matching import match_lanes

    match = match_lanes(tr.lane_map, tr.vehicle_id, tr.t_s, tr.x_m, tr.y_m, tr.heading_rad)
    adjacent = tr.lane_map.adjacent_matrix
    for vid in sc.vehicles.column("vehicle_id").to_numpy()[changes > 0]:
        rows_v = np.flatnonzero(tr.vehicle_id == vid)
        lanes = match.lane[rows_v]
        on = lanes[lanes >= 0]
        moves = [(a, b) for a, b in itertools.pairwise(on) if a != b]
        assert sum(bool(adjacent[a, b]) for a, b in moves) == 1
    thw = sc.vehicles.column("min_thw_s").to_numpy()
    finite = thw[np.isfinite(thw)]
    assert finite.size > 30 and 0.5 < np.median(finite) < 5.0
    assert np.isfinite(sc.vehicles.column("min_pet_s").to_numpy()).any()


COMMONROAD = SHARED / "commonroad-ngsim"


@pytest.mark.skipif(not COMMONROAD.exists(), reason="../shared/data not present")
@pytest.mark.parametrize("name", ["USA_Lanker-1_1_T-1", "USA_Peach-4_8_T-1"])
def test_commonroad_intersections_have_no_zero_headways(name: str) -> None:
    """Lanelets chained by successors made one lane of a whole intersection, and 16 of
    Lankershim's 24 road users got min THW = min TTC = 0 s although no two footprints ever
    overlap; matched along their own paths, crossing lanelets are distinct lanes."""
    pytest.importorskip("commonroad")
    sc = score_trajectories(COMMONROAD / f"{name}.xml")
    assert sc.lane_source == "map"
    thw = sc.vehicles.column("min_thw_s").to_numpy()
    ttc = sc.vehicles.column("min_ttc_s").to_numpy()
    assert (thw > 0.2).all() and (ttc > 0.2).all()
    assert np.isfinite(thw).any()


@pytest.mark.skipif(not COMMONROAD.exists(), reason="../shared/data not present")
def test_commonroad_us101_lane_change_across_an_unlinked_neighbour() -> None:
    """US-101 4-1's one lane change (vehicle 389, right across lanelets 12 -> 15) counts,
    although the file does not link those two lanelets as neighbours (they run side by
    side: ``LaneMap.side_by_side``)."""
    pytest.importorskip("commonroad")
    sc = score_trajectories(COMMONROAD / "USA_US101-4_1_T-1.xml")
    changes = dict(
        zip(
            sc.vehicles.column("vehicle_id").to_pylist(),
            sc.vehicles.column("lane_changes").to_pylist(),
            strict=True,
        )
    )
    assert {k: c for k, c in changes.items() if c} == {389: 1}


US101 = SHARED / "ngsim-us101" / "ngsim_data_part_370_vehicles.tar.gz"


@pytest.mark.skipif(not US101.exists(), reason="../shared/data not present")
def test_motorway_figures_unchanged_on_us101() -> None:
    """The US-101 sample still clusters lanes (its one heading from slow motion 49.7° off is
    no turn) and gives the figures of docs/scoring.md."""
    s = score_trajectories(US101).summary()
    assert s["lane_source"] == "clustered" and s["lanes"] == 5
    assert (s["row_violations"], s["headway_intrusions"], s["lane_changes"]) == (66, 167, 362)
    assert s["median_min_thw_s"] == pytest.approx(3.15, abs=0.005)


def test_one_noisy_heading_is_no_turn() -> None:
    from socialrow.metrics.path_lanes import is_straight

    vid = np.zeros(100, dtype=np.int64)
    heading = np.zeros(100)
    speed = np.full(100, 10.0)
    heading[50] = 0.9  # one row 52° off
    assert is_straight(vid, heading, speed, dt_s=0.1)
    heading[40:60] = 0.9  # 2 s: a turn
    assert not is_straight(vid, heading, speed, dt_s=0.1)


# ------------------------------------------------ the same answers in every format

FORMATS = ("generic", "av2", "scenarionet", "ind")


def _write_format(fmt: str, folder: Path, lane_map: LaneMap, drives: list[Drive]) -> Path:
    from urban_scenes import write_av2, write_ind, write_scenarionet

    if fmt == "generic":
        import json

        import pyarrow.parquet as pq
        from urban_scenes import av2_map_json

        folder.mkdir(parents=True, exist_ok=True)
        pq.write_table(recording(lane_map, drives), folder / "drives.parquet")
        (folder / "log_map_archive_hand.json").write_text(json.dumps(av2_map_json(lane_map)))
        return folder / "drives.parquet"
    if fmt == "av2":
        return write_av2(folder, lane_map, drives)
    if fmt == "scenarionet":
        folder.mkdir(parents=True, exist_ok=True)
        return write_scenarionet(folder / "hand.pkl", lane_map, drives)
    return write_ind(folder, lane_map, drives)


def _label(sc: Scores, vid: int) -> int:
    """The drive's own id of a scored vehicle (text ids, as Argoverse 2's, are numbered)."""
    return int(sc.info.id_labels.get(vid, vid))


def _rows_by_label(sc: Scores) -> dict[int, dict[str, object]]:
    return {_label(sc, int(k)): r for k, r in rows(sc).items()}


def _sized(drives: list[Drive]) -> list[Drive]:
    """Argoverse 2 has no sizes (cars are read 5 m x 2 m): every format gets those."""
    return [dataclasses.replace(d, length=5.0, width=2.0) for d in drives]


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_charges_the_car_that_ran_across(fmt: str, tmp_path: Path) -> None:
    m = intersection_map(1)
    path = _write_format(fmt, tmp_path / fmt, m, _sized(PRIORITY_SCENE))
    sc = score_trajectories(path)
    # inD has no map: nobody turns here, so the lanes are clustered
    assert sc.info.format == fmt and sc.lane_source == ("clustered" if fmt == "ind" else "map")
    viol = [e for e in sc.event_table.to_pylist() if e["kind"] == "violation"]
    pairs = {(_label(sc, e["owner_id"]), _label(sc, e["intruder_id"])) for e in viol}
    assert pairs == {(1, 2)}
    v = _rows_by_label(sc)
    assert v[2]["row_violations"] >= 1 and v[1]["row_violations"] == v[3]["row_violations"] == 0


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_crossing_has_no_headway_and_the_hand_computed_pet(
    fmt: str, tmp_path: Path
) -> None:
    m = intersection_map(1)
    a, b = _sized(_crossing_scene())
    sc = score_trajectories(_write_format(fmt, tmp_path / fmt, m, [a, b]))
    v = _rows_by_label(sc)
    assert v[1]["min_thw_s"] == v[2]["min_thw_s"] == np.inf
    half = a.width / 2 if fmt == "ind" else LANE_W / 2  # no map in inD: zone of the tracks
    t_a_out = _time_at(a, 80.0 + 12.0 + LANE_W / 2 + half + a.length / 2)
    t_b_in = _time_at(b, 80.0 + 12.0 - LANE_W / 2 - half - b.length / 2)
    assert sc.pet_s == pytest.approx((t_b_in - t_a_out,), abs=1e-6)


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_keeps_turns_apart_from_lane_changes(fmt: str, tmp_path: Path) -> None:
    m = intersection_map(2)
    drives = _sized([
        Drive(1, route("W", "N", 0), 50.0, 0.0, 9.0, 8.0),
        Drive(2, route("W", "S", 1), 50.0, 0.0, 9.0, 8.0),
        Drive(3, route("S", "N", 0), 50.0, 0.0, 9.0, 8.0),
    ])  # fmt: skip
    sc = score_trajectories(_write_format(fmt, tmp_path / fmt, m, drives))
    assert {k: r["lane_changes"] for k, r in _rows_by_label(sc).items()} == {1: 0, 2: 0, 3: 0}


# ----------------------------------- the map's own rules: a lanelet2 right_of_way element


@pytest.mark.parametrize(
    ("b_start_m", "b_speed", "geometric_intruder"),
    [(15.0, 10.0, 2), (22.0, [(0.0, 10.0), (1.0, 3.0), (8.0, 3.0)], 1)],
)
def test_lanelet2_right_of_way_decides_who_failed_to_yield(
    tmp_path: Path, b_start_m: float, b_speed: float | list[tuple[float, float]],
    geometric_intruder: int,
) -> None:  # fmt: skip
    """A on the east-west road (the element's right_of_way lanelets) and B from the south (its
    yield lanelets). B runs across in front of A, or creeps into the junction so that A drives
    into B's right of way: the geometric intruder differs, the verdict does not — B had to
    yield, by the lane priority the map's element gives."""
    from test_maps import L, four_way_osm

    from socialrow.metrics.readers.maps import read_map

    osm = four_way_osm(tmp_path / "four_way.osm")
    m = read_map(str(osm))
    a = Drive(1, ["100", "140", "110"], 0.5 * L, 0.0, 8.0, 10.0)
    b = Drive(2, ["120", "142", "130"], b_start_m, 0.0, 8.0, b_speed)
    sc = score_trajectories(read_trajectories(recording(m, [a, b]), map=str(osm)))
    assert sc.lane_source == "map" and sc.priority_rules
    viol = [e for e in sc.event_table.to_pylist() if e["kind"] == "violation"]
    assert geometric_intruder in {e["intruder_id"] for e in viol}
    for e in viol:
        assert (e["rule"], e["priority_id"], e["yield_failure_id"]) == ("lane_priority", 1, 2)
    v = rows(sc)
    assert v[2]["yield_failures"] >= 1 and v[1]["yield_failures"] == 0


def test_headway_series_gives_the_scorers_leaders_at_a_junction() -> None:
    """The per-row series behind min THW follows the same path leaders as scoring."""
    from socialrow.metrics.scoring import headway_series

    m = intersection_map(1)
    lead = Drive(1, route("W", "N"), 85.0, 0.0, 0.5, 10.0)
    follow = Drive(2, route("W", "N"), 70.0, 0.0, 0.5, 10.0)
    tr = dataclasses.replace(
        read_trajectories(recording(m, [lead, follow]), map="none"), lane_map=m
    )
    series = headway_series(tr).to_pydict()
    rows_2 = [k for k, v in enumerate(series["vehicle_id"]) if v == 2]
    assert {series["leader_id"][k] for k in rows_2} == {1}
    assert min(series["thw_s"][k] for k in rows_2) == pytest.approx(
        rows(score_trajectories(tr))[2]["min_thw_s"]
    )
