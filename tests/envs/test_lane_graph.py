"""``LaneGraph``, ``next_lane`` and ``LaneGraph.frame`` on a small hand-made network.

The network (highway-env coordinates, y drawn downwards; every straight lane 100 m, 4 m wide)::

    a → b   2 lanes: y = 0, y = 4, x 0 → 100            priority 1
    b → c   2 lanes: y = 0, y = 4, x 100 → 200          priority 1 (as many lanes: ids kept)
    b → d   1 lane:  x = 100, y 4 → 104                 (a second road out of b)
    c → e   3 lanes: y = -4, 0, 4, x 200 → 300          (more lanes: the nearest one is taken)
    e → f   1 lane:  a quarter circle, centre (300, 50), radius 50, from (300, 0) to (350, 50)
    g → h   1 lane:  x = 150, y -20 → 20                (crosses both lanes of b → c)
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.lane_graph import LaneGraph, next_lane

RADIUS = 50.0
ARC_M = RADIUS * math.pi / 2


def _network() -> RoadNetwork:
    net = RoadNetwork()
    for k, y in enumerate((0.0, 4.0)):
        net.add_lane("a", "b", StraightLane([0.0, y], [100.0, y], priority=1))
        net.add_lane("b", "c", StraightLane([100.0, y], [200.0, y], priority=1))
        assert len(net.graph["a"]["b"]) == k + 1
    net.add_lane("b", "d", StraightLane([100.0, 4.0], [100.0, 104.0]))
    for y in (-4.0, 0.0, 4.0):
        net.add_lane("c", "e", StraightLane([200.0, y], [300.0, y]))
    net.add_lane("e", "f", CircularLane([300.0, 50.0], RADIUS, -math.pi / 2, 0.0, True, priority=2))
    net.add_lane("g", "h", StraightLane([150.0, -20.0], [150.0, 20.0]))
    return net


ALL_LANES = [
    ("a", "b", 0), ("a", "b", 1), ("b", "c", 0), ("b", "c", 1), ("b", "d", 0),
    ("c", "e", 0), ("c", "e", 1), ("c", "e", 2), ("e", "f", 0), ("g", "h", 0),
]  # fmt: skip


@pytest.fixture(scope="module")
def net() -> RoadNetwork:
    return _network()


@pytest.fixture(scope="module")
def graph(net: RoadNetwork) -> LaneGraph:
    return LaneGraph(net, path_lanes=3, zones=True)


def _vehicle(
    net: RoadNetwork,
    index: tuple[str, str, int],
    s: float,
    lat: float = 0.0,
    speed: float = 10.0,
    route: list | None = None,
    target: tuple[str, str, int] | None = None,
) -> Vehicle:
    lane = net.get_lane(index)
    v = Vehicle(Road(network=net), lane.position(s, lat), lane.heading_at(s), speed)
    v.lane_index, v.lane = index, lane
    v.target_lane_index = target or index
    v.route = route
    return v


# ---------------------------------------------------------------- codes
def test_lane_codes_are_unique_per_lane(graph: LaneGraph) -> None:
    assert set(graph.codes) == set(ALL_LANES)
    assert sorted(graph.codes.values()) == list(range(len(ALL_LANES)))
    for index, code in graph.codes.items():
        assert graph.lanes[code] is graph.network.get_lane(index)


def test_conflict_zones_are_where_the_crossing_lane_meets_each_lane(graph: LaneGraph) -> None:
    zones = graph.zones
    gh = graph.codes[("g", "h", 0)]
    found = {}
    for corners, (a, b), point in zip(zones.corners, zones.lanes, zones.point, strict=True):
        assert gh in (a, b)
        found[b if a == gh else a] = (corners, point)
    assert set(found) == {graph.codes[("b", "c", 0)], graph.codes[("b", "c", 1)]}
    for lane_y in (0.0, 4.0):  # perpendicular 4 m lanes: a 4 m square around the crossing
        corners, point = found[graph.codes[("b", "c", int(lane_y / 4))]]
        np.testing.assert_allclose(point, [150.0, lane_y], atol=1e-9)
        expected = {
            (148.0, lane_y - 2),
            (152.0, lane_y - 2),
            (152.0, lane_y + 2),
            (148.0, lane_y + 2),
        }
        assert {(round(x, 9), round(y, 9)) for x, y in corners} == expected


# ---------------------------------------------------------------- next_lane
@pytest.mark.parametrize(
    ("current", "route", "expected"),
    [
        (("a", "b", 1), [("b", "d", None)], ("b", "d", 0)),  # along the route
        (("a", "b", 0), [("a", "b", 0), ("b", "c", None)], ("b", "c", 0)),  # keeps the id
        (("a", "b", 1), [("b", "c", None)], ("b", "c", 1)),
        (("a", "b", 1), [("b", "c", 0)], ("b", "c", 0)),  # an explicit id on the route
        (("a", "b", 0), [], None),  # two roads out of b and no route
        (("b", "c", 0), [], ("c", "e", 1)),  # the only road on; nearest lane start
        (("b", "c", 1), [], ("c", "e", 2)),
        (("c", "e", 0), [], ("e", "f", 0)),  # 3 lanes into 1
        (("c", "e", 2), [], ("e", "f", 0)),
        (("e", "f", 0), [], None),  # the network ends
        (("g", "h", 0), [], None),
    ],
)
def test_next_lane(
    net: RoadNetwork,
    current: tuple[str, str, int],
    route: list,
    expected: tuple[str, str, int] | None,
) -> None:
    assert next_lane(net, current, route) == expected


# ---------------------------------------------------------------- frame
def test_frame_against_hand_values(net: RoadNetwork, graph: LaneGraph) -> None:
    c = graph.codes
    phi = -math.pi / 4  # halfway round the quarter circle
    vehicles = [
        _vehicle(net, ("a", "b", 0), 30.0),  # no route, two roads out of b: path ends
        _vehicle(net, ("a", "b", 1), 40.0, lat=1.0, route=[("a", "b", 1), ("b", "c", None)]),
        _vehicle(net, ("a", "b", 1), 90.0, route=[("a", "b", 1), ("b", "d", None)]),
        _vehicle(net, ("e", "f", 0), RADIUS * (phi + math.pi / 2), speed=7.0),
        _vehicle(net, ("b", "c", 0), 20.0, target=("b", "c", 1)),  # changing lanes
        _vehicle(net, ("b", "c", 1), 95.0, target=("c", "e", 2)),  # next road: not changing
    ]
    frame = graph.frame(vehicles)
    np.testing.assert_allclose(frame.s, [30.0, 40.0, 90.0, RADIUS * math.pi / 4, 20.0, 95.0])
    np.testing.assert_allclose(
        frame.x, [30.0, 40.0, 90.0, 300 + RADIUS * math.cos(phi), 120.0, 195.0], atol=1e-9
    )
    np.testing.assert_allclose(
        frame.y, [0.0, 5.0, 4.0, 50 + RADIUS * math.sin(phi), 0.0, 4.0], atol=1e-9
    )
    np.testing.assert_allclose(frame.heading[3], math.pi / 4, atol=1e-9)
    np.testing.assert_allclose(frame.speed, [10.0, 10.0, 10.0, 7.0, 10.0, 10.0])
    np.testing.assert_allclose(frame.length, 5.0)
    np.testing.assert_allclose(frame.width, 2.0)
    assert frame.lane.tolist() == [0, 1, 1, 0, 0, 1]
    assert frame.priority.tolist() == [1, 1, 1, 2, 1, 1]
    assert frame.changing.tolist() == [False, False, False, False, True, False]
    assert frame.road == [("a", "b"), ("a", "b"), ("a", "b"), ("e", "f"), ("b", "c"), ("b", "c")]
    # b → d leaves b beside b → c lane 1 and stays within that lane for its first 3 m (its
    # centre line is 2 m, half a lane, off lane 1's at s = 2 m; sampled every metre): each is
    # the other's diverging lane, on the path while a vehicle on it is at s <= 3 m
    bd, bc1 = c[("b", "d", 0)], c[("b", "c", 1)]
    assert graph.diverging[bc1] == [(bd, 3.0)] and graph.diverging[bd] == [(bc1, 3.0)]
    assert c[("b", "c", 0)] not in graph.diverging  # b → d starts 4 m off lane 0
    assert frame.path_codes.tolist() == [
        [c[("a", "b", 0)], -1, -1, -1],
        [c[("a", "b", 1)], bc1, c[("c", "e", 2)], bd],
        [c[("a", "b", 1)], bd, bc1, -1],
        [c[("e", "f", 0)], -1, -1, -1],
        [c[("b", "c", 0)], c[("c", "e", 1)], c[("e", "f", 0)], -1],
        [bc1, c[("c", "e", 2)], c[("e", "f", 0)], bd],
    ]
    np.testing.assert_allclose(
        frame.path_offsets,
        [
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 100.0, 200.0, 100.0],
            [0.0, 100.0, 100.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 100.0, 200.0, 0.0],
            [0.0, 100.0, 200.0, 0.0],
        ],
    )
    inf = math.inf
    assert frame.path_max_s.tolist() == [
        [inf] * 4,
        [inf, inf, inf, 3.0],
        [inf, inf, 3.0, inf],
        [inf] * 4,
        [inf] * 4,
        [inf, inf, inf, 3.0],
    ]


def test_path_lanes_bounds_the_path(net: RoadNetwork) -> None:
    v = _vehicle(net, ("b", "c", 0), 10.0)
    one = LaneGraph(net, path_lanes=1, zones=False).frame([v])
    four = LaneGraph(net, path_lanes=4, zones=False).frame([v])
    assert one.path_codes.shape == (1, 1)
    assert four.path_codes.shape == (1, 4)  # lane 0 of b → c: no lane diverges from it
    assert four.path_codes[0, 3] == -1  # the network ends after e → f
    np.testing.assert_allclose(four.path_offsets[0, :3], [0.0, 100.0, 200.0])
    with pytest.raises(ValueError, match="path_lanes"):
        LaneGraph(net, path_lanes=0)


def test_frame_of_no_vehicles(graph: LaneGraph) -> None:
    frame = graph.frame([])
    assert frame.s.shape == (0,) and frame.path_codes.shape == (0, 3) and frame.road == []
