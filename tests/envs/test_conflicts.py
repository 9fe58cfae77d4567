"""Hand-built conflicts with known answers on the real scenario roads.

Vehicles are scripted (tests/envs/scenes.py): every position is a hand-chosen distance along
a route of the scenario's lanes at a hand-chosen speed, so the A_ROW boxes (length
v²/(2·5 m/s²) at ρ = 0, width 2 m, from the front bumper along the heading), the conflict zone
of two perpendicular 4 m lanes (a 4 m × 4 m square around the crossing point) and the gaps
along a path are all computed by hand below.

intersection geometry (``intersection`` scenario, highway-env y down): the major road's
eastbound lane ``o1 → ir1 → il3 → o3`` runs along y = 2 from x = -71 (priority 3); the minor
road's northbound lane ``o0 → ir0 → il2 →`` exit along x = 2 from y = 71 towards -y
(priority 1). They cross at (2, 2); the stop line of the minor road is y = 11.
"""

from __future__ import annotations

import numpy as np
import pytest
from scenes import DT, Scene, exit_route

from socialrow.envs.episode import PriorityRecord

MAJOR = exit_route("intersection", ("o1", "ir1"), ("ir1", "il3"))
"""Eastbound on the major road: centre x = -71 + d, y = 2."""
MINOR = exit_route("intersection", ("o0", "ir0"), ("ir0", "il2"))
"""Northbound on the minor road: centre x = 2, y = 71 - d."""
LEFT_TURN = exit_route("intersection", ("o0", "ir0"), ("ir0", "il1"))
"""From the south arm left to the west arm."""
HALF = 2.5
"""Half a highway-env vehicle length [m]."""


def _only_record(scene: Scene) -> PriorityRecord:
    records = scene.metrics.priority_records
    assert len(records) == 1, records
    return records[0]


# ---------------------------------------------------------------- intersection
def _minor_crosses_ahead_of_major(attribution: str) -> Scene:
    """The minor car (10 m/s) crosses y = 2 at t = 3 s; the major car (12 m/s, A_ROW 14.4 m)
    has its front at x = -4 then: its box [-4, 10.4] × [1, 3] covers the minor car's x ∈ [1, 3]
    while the minor car crosses y ∈ [1, 3] (t ∈ [2.65, 3.35] s), and the major car's front
    stays short of x = 1 until t = 3.42 s (no contact)."""
    scene = Scene("intersection", attribution)
    scene.add(MAJOR, d=-6.5 - 36.0 + 71.0, speed=12.0)  # x = -6.5 at t = 3
    scene.add(MINOR, d=71.0 - 32.0, speed=10.0)  # y = 2 at t = 3
    scene.run(60)
    return scene


@pytest.mark.parametrize("attribution", ["priority", "geometric"])
def test_entering_the_intersection_across_a_priority_path_is_charged(attribution: str) -> None:
    scene = _minor_crosses_ahead_of_major(attribution)
    counts = scene.counts()
    assert counts[1] == (1, 0, 0, 1)  # minor: committed, suffered, headway, yield failures
    assert counts[0] == (0, 1, 0, 0)
    record = _only_record(scene)
    assert (record.kind, record.owner_id, record.intruder_id) == ("violation", 0, 1)
    assert (record.priority_id, record.yield_failure_id) == (0, 1)
    assert record.rule == "lane_priority"
    assert 2.5 <= record.start_s <= 3.0  # the minor car reaches y = 3 + 1 at t = 2.65 s


def test_a_minor_car_that_stops_before_the_conflict_is_not_charged() -> None:
    """The minor car brakes at 4 m/s² from 8 m/s and stops with its front on the stop line
    (y = 11); its A_ROW (v²/10) ends before its stopping point (v²/8), never reaching the
    major lane (y ≤ 3). The major car crosses x = 2 at t = 3 s."""
    scene = Scene("intersection")
    scene.add(MAJOR, d=2.0 - 36.0 + 71.0, speed=12.0)
    minor = scene.add(MINOR, d=71.0 - 21.5, speed=8.0)
    minor.accel = -4.0
    scene.run(60)
    assert minor.speed == 0.0
    assert minor.vehicle.position[1] == pytest.approx(11.0 + HALF)
    assert scene.counts() == {0: (0, 0, 0, 0), 1: (0, 0, 0, 0)}
    assert scene.metrics.priority_records == []


@pytest.mark.parametrize(("attribution", "major_committed"), [("priority", 0), ("geometric", 1)])
def test_a_priority_car_passing_a_fast_minor_car_is_the_minor_cars_yield_failure(
    attribution: str, major_committed: int
) -> None:
    """The major car (12 m/s) crosses x = 2 at t = 3 s; the minor car approaches at 14 m/s
    (A_ROW 19.6 m) with its front reaching y = 3 at t = 3.5 s, after the major car has left
    x ∈ [1, 3] (t = 3.29 s): the major car drives through the minor car's box."""
    scene = Scene("intersection", attribution)
    scene.add(MAJOR, d=2.0 - 36.0 + 71.0, speed=12.0)
    scene.add(MINOR, d=71.0 - (3.0 + HALF + 14.0 * 3.5), speed=14.0)
    scene.run(45)
    record = _only_record(scene)
    assert (record.kind, record.owner_id, record.intruder_id) == ("violation", 1, 0)
    assert (record.priority_id, record.yield_failure_id) == (0, 1)
    assert record.rule == "lane_priority"
    counts = scene.counts()
    assert counts[0] == (major_committed, 0, 0, 0)
    assert counts[1] == (0, 1, 0, 1)


def test_crossing_paths_have_no_leader_but_a_hand_computed_pet() -> None:
    """The minor car (10 m/s, y = 32 at t = 0) leaves the 4 m × 4 m zone [0, 4] × [0, 4] when
    its rear passes y = 0: y = -2.5 at t = 3.45 s; the major car (10 m/s, x = -40 at t = 0)
    enters it when its front reaches x = 0: x = -2.5 at t = 3.75 s. PET = 0.30 s."""
    scene = Scene("intersection")
    v_major, x0 = 10.0, -40.0
    v_minor, y0 = 10.0, 32.0
    scene.add(MAJOR, d=x0 + 71.0, speed=v_major)
    scene.add(MINOR, d=71.0 - y0, speed=v_minor)
    scene.run(60)
    t_out = (y0 - (0.0 - HALF)) / v_minor
    t_in = ((0.0 - HALF) - x0) / v_major
    expected = t_in - t_out
    assert expected == pytest.approx(0.30)
    pairs = [m for m in scene.metrics.pet.measurements if {m.first_id, m.second_id} == {0, 1}]
    assert len(pairs) == 1, scene.metrics.pet.measurements
    (pet,) = pairs
    assert (pet.first_id, pet.second_id) == (1, 0)
    assert pet.pet_s == pytest.approx(expected, abs=DT)
    assert scene.metrics.pet.min_pet(0) == pytest.approx(expected, abs=DT)
    for out in scene.outs:
        assert out["leader"].tolist() == [-1, -1]
        assert np.isinf(out["thw"]).all() or np.isnan(out["thw"]).all()


def test_a_left_turn_is_not_a_lane_change() -> None:
    scene = Scene("intersection")
    car = scene.add(LEFT_TURN, d=40.0, speed=8.0)
    scene.run(70)  # 56 m: across the 20.4 m turn and onto the west arm
    assert car.vehicle.lane_index == LEFT_TURN[-1]
    assert scene.metrics.finish({0: False})[0].lane_changes == 0


# ---------------------------------------------------------------- lane changes / routes
@pytest.mark.parametrize(
    ("scenario", "route", "d", "last"),
    [
        (
            "roundabout",
            [("ses", "se", 0), ("se", "ex", 1), ("ex", "exs", 0), ("exs", "exr", 0)],
            5.0,
            ("exs", "exr", 0),
        ),  # lane ids 0 → 1 → 0: entering and leaving the ring
        ("merge", [("k", "b", 0), ("b", "c", 2)], 50.0, ("b", "c", 2)),  # ids 0 → 2
    ],
    ids=["roundabout-entry-exit", "merge-ramp"],
)
def test_following_a_route_onto_another_road_is_not_a_lane_change(
    scenario: str, route: list[tuple[str, str, int]], d: float, last: tuple[str, str, int]
) -> None:
    scene = Scene(scenario)
    car = scene.add(route, d=d, speed=10.0)
    scene.run(50)
    assert car.vehicle.lane_index == last
    assert scene.metrics.finish({0: False})[0].lane_changes == 0


def test_a_lane_change_on_the_motorway_counts_once() -> None:
    """From lane 0 (y = 0) to lane 1 (y = 4) of merge's ``b → c`` at 1 m/s sideways."""
    scene = Scene("merge")
    car = scene.add([("b", "c", 0), ("c", "d", 0)], d=5.0, speed=15.0)
    car.target_override = ("b", "c", 1)

    def steer(s: Scene) -> None:
        c = s.cars[0]
        c.lat_rate = 4.0 if c.lat < 4.0 - 1e-9 else 0.0
        if c.lat_rate == 0.0:
            c.lat = 4.0
        c.lane_override = ("b", "c", 1) if c.lat > 2.0 else None

    scene.run(30, steer)  # 4 m at 4 m/s: done after 1 s, then 2 s on lane 1
    assert car.vehicle.lane_index == ("b", "c", 1)
    assert car.vehicle.position[1] == pytest.approx(4.0)
    assert scene.metrics.finish({0: False})[0].lane_changes == 1


# ---------------------------------------------------------------- merge
def _merge_scene(gap_m: float, attribution: str) -> Scene:
    """Mainline car on ``b → c`` lane 1 (y = 4) at s = 2, 20 m/s (A_ROW 40 m from its front);
    the ramp car on the acceleration lane (lane 2, y = 8) ``gap_m`` ahead, 20 m/s, moving
    into lane 1 at 4 m/s sideways (over 1 s); the mainline car brakes at 3 m/s² from 0.5 s."""
    scene = Scene("merge", attribution)
    scene.add([("b", "c", 1), ("c", "d", 1)], d=2.0, speed=20.0)
    ramp = scene.add([("b", "c", 2)], d=2.0 + gap_m, speed=20.0)
    ramp.target_override = ("b", "c", 1)

    def steer(s: Scene) -> None:
        mainline, ramp = s.cars
        if s.t_s >= 0.5 - 1e-9:
            mainline.accel = -3.0
        ramp.lat_rate = -4.0 if ramp.lat > -4.0 + 1e-9 else 0.0
        if ramp.lat_rate == 0.0:
            ramp.lat = -4.0
        ramp.lane_override = ("b", "c", 1) if ramp.lat < -2.0 else None

    scene.run(15, steer)
    assert ramp.vehicle.lane_index == ("b", "c", 1)
    assert ramp.vehicle.position[1] == pytest.approx(4.0)
    return scene


@pytest.mark.parametrize("attribution", ["priority", "geometric"])
def test_a_ramp_car_that_cuts_in_ahead_of_a_mainline_car_is_charged(attribution: str) -> None:
    scene = _merge_scene(12.0, attribution)  # 12 m ahead: inside the 40 m box
    counts = scene.counts()
    assert counts[1] == (1, 0, 0, 1)
    assert counts[0] == (0, 1, 0, 0)
    record = _only_record(scene)
    assert (record.owner_id, record.intruder_id) == (0, 1)
    assert (record.priority_id, record.yield_failure_id) == (0, 1)
    assert record.rule == "lane_priority"  # it enters the box still on the ramp lane


def test_a_ramp_car_that_merges_into_a_free_gap_is_not_charged() -> None:
    scene = _merge_scene(50.0, "priority")  # its rear 7.5 m past the end of the 40 m box
    assert scene.counts() == {0: (0, 0, 0, 0), 1: (0, 0, 0, 0)}
    assert scene.metrics.priority_records == []


# ---------------------------------------------------------------- roundabout
RING = [("sx", "se", 1), ("se", "ex", 1), ("ex", "ee", 1)]
"""Circulating on the ring's outer lane past the south entry."""
ENTRY = [("ses", "se", 0), ("se", "ex", 1), ("ex", "ee", 1)]
"""Entering from the south arm into the outer lane."""


@pytest.mark.parametrize("attribution", ["priority", "geometric"])
def test_entering_the_roundabout_in_front_of_circulating_traffic_is_charged(
    attribution: str,
) -> None:
    """The entering car reaches the ring (the end of its 17 m entry lane) at t = 1 s at
    10 m/s; the circulating car (10 m/s, A_ROW 10 m) is 12 m before the entry node then."""
    scene = Scene("roundabout", attribution)
    ring_in = float(scene.road.network.get_lane(RING[0]).length)
    scene.add(RING, d=ring_in - 12.0 - 10.0, speed=10.0)
    scene.add(ENTRY, d=17.0 - 10.0, speed=10.0)
    scene.run(30)
    counts = scene.counts()
    assert counts[1][0] == 1 and counts[1][3] == 1  # the entering car: committed, failed
    assert counts[0] == (0, 1, 0, 0)
    record = _only_record(scene)
    assert (record.owner_id, record.intruder_id) == (0, 1)
    assert (record.priority_id, record.yield_failure_id) == (0, 1)
    assert record.rule == "lane_priority"  # entry lanes 0, ring 1


def test_entering_the_roundabout_behind_circulating_traffic_is_not_charged() -> None:
    """The circulating car is already 20 m past the entry node when the entering car joins."""
    scene = Scene("roundabout")
    ring_in = float(scene.road.network.get_lane(RING[0]).length)
    scene.add(RING, d=ring_in + 20.0 - 10.0, speed=10.0)
    scene.add(ENTRY, d=17.0 - 10.0, speed=10.0)
    scene.run(20)
    assert scene.counts()[1][0] == 0 and scene.counts()[0][1] == 0
    assert scene.counts()[0][3] == 0 and scene.counts()[1][3] == 0


# ---------------------------------------------------------------- THW along the path
def test_thw_across_a_lane_boundary_equals_the_hand_value() -> None:
    """merge: follower on ``a → b`` lane 0 (80 m) at s = 60, leader just past the boundary on
    ``b → c`` lane 0 at s = 10: gap = (80 − 60) + 10 − (5 + 5)/2 = 25 m; THW = 25 / 20."""
    scene = Scene("merge")
    scene.add([("a", "b", 0), ("b", "c", 0), ("c", "d", 0)], d=60.0, speed=20.0)
    scene.add([("b", "c", 0), ("c", "d", 0)], d=10.0, speed=15.0)
    out = scene.observe()
    assert out["leader"][0] == 1
    assert out["gap"][0] == pytest.approx(25.0)
    assert out["thw"][0] == pytest.approx(25.0 / 20.0)
    assert out["ttc"][0] == pytest.approx(25.0 / (20.0 - 15.0))
    assert out["leader"][1] == -1


def test_thw_follows_the_route_at_a_junction() -> None:
    """intersection: the follower (route straight on) is 50 m along the 60 m south arm; a car
    2 m into the right turn is not on its path; one 6 m into the straight connector is its
    leader: gap = (60 − 50) + 6 − 5 = 11 m; THW = 11 / 10."""
    scene = Scene("intersection")
    scene.add(MINOR, d=50.0, speed=10.0)
    scene.add(exit_route("intersection", ("ir0", "il3")), d=10.0, speed=5.0)
    scene.add(MINOR[1:], d=6.0, speed=5.0)
    out = scene.observe()
    assert out["leader"][0] == 2
    assert out["gap"][0] == pytest.approx(11.0)
    assert out["thw"][0] == pytest.approx(1.1)
