"""The lane arrays against highway-env's own lanes and network, on every scenario's network.

For each scenario network: the numbering and tables against ``network.graph``; every lane
method at random points (on and near lanes, mid-curve, at lane ends and lane edges, headings
perturbed) to 1e-9 (booleans exactly, except at a boundary within rounding); the closest lane
(with and without heading, ties at junction nodes and midway between parallel lanes: the first
in graph order); ``next_lane`` with and without routes. One test shows that a wrong formula
(a shifted phase) fails them.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.road import RoadNetwork

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import SCENARIOS, get_scenario
from socialrow.envs.scenarios import highway as highway_scenario
from socialrow.envs.vectorized import lanes as la
from socialrow.envs.vectorized.lanes import BOX_X_HI, BOX_X_LO, BOX_Y_HI, BOX_Y_LO, LaneArrays

TOL = 1e-9
POINTS = 120
"""Random points per scenario and test (≥ 25 asked)."""


def scenario_network(name: str) -> RoadNetwork:
    """The highway-env network of a scenario (highway's from its default config)."""
    if name == "highway":
        return highway_scenario.make_network(EnvConfig())
    return get_scenario(name).network


@pytest.fixture(scope="module", params=SCENARIOS)
def network(request: pytest.FixtureRequest) -> RoadNetwork:
    return scenario_network(request.param)


def random_points(
    arrays: LaneArrays, lanes: list[AbstractLane], rng: np.random.Generator, count: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(code, s, r, x, y, heading)`` of points around random lanes: ``s`` uniform over the
    lane ± 8 m or exactly at its start, end, ``after_end`` threshold or ends ± VEHICLE_LENGTH;
    ``r`` within ±1.5 lane widths or exactly on an edge (± width/2, ± width/2 + 1, ± 2 width);
    headings the lane's ± noise, sometimes reversed."""
    code = rng.integers(len(lanes), size=count)
    s, r, heading = np.empty(count), np.empty(count), np.empty(count)
    x, y = np.empty(count), np.empty(count)
    for i, c in enumerate(code):
        lane = lanes[c]
        length, width = float(lane.length), float(lane.width_at(0))
        special_s = (0.0, length, length - 2.5, -5.0, length + 5.0, length / 2)
        special_r = (width / 2, -width / 2, width / 2 + 1, -width / 2 - 1, 2 * width, 0.0)
        s[i] = rng.choice(special_s) if rng.uniform() < 0.3 else rng.uniform(-8, length + 8)
        r[i] = rng.choice(special_r) if rng.uniform() < 0.3 else rng.uniform(-1.5, 1.5) * width
        x[i], y[i] = lane.position(s[i], r[i])
        flip = np.pi if rng.uniform() < 0.1 else 0.0
        heading[i] = lane.heading_at(s[i]) + rng.normal(0, 0.3) + flip
    return code, s, r, x, y, heading


def assert_bools(got: np.ndarray, expected: list[bool], margins: list[float], what: str) -> None:
    """Equal booleans, except where highway-env's own decision lies within rounding of its
    boundary (``|margin| ≤ TOL``)."""
    for k, (g, e, m) in enumerate(zip(got.tolist(), expected, margins, strict=True)):
        assert g == e or abs(m) <= TOL, (what, k, g, e, m)


def test_numbering_and_tables_match_the_graph(network: RoadNetwork) -> None:
    arrays = LaneArrays.from_network(network)
    indices = list(network.lanes_dict())
    assert list(arrays.lane_index) == indices
    assert all(arrays.index_of[i] == k for k, i in enumerate(indices))
    for code, index in enumerate(indices):
        lane = network.get_lane(index)
        kind = {StraightLane: la.STRAIGHT, SineLane: la.SINE, CircularLane: la.CIRCULAR}
        assert arrays.kind[code] == kind[type(lane)]
        assert arrays.length[code] == lane.length and arrays.width[code] == lane.width
        assert arrays.speed_limit[code] == lane.speed_limit
        assert arrays.priority[code] == lane.priority and arrays.forbidden[code] == lane.forbidden
        assert arrays.line_types[code].tolist() == [int(t) for t in lane.line_types]
        if isinstance(lane, CircularLane):
            assert arrays.center[code].tolist() == lane.center.tolist()
            assert (arrays.radius[code], arrays.clockwise_sign[code]) == (
                lane.radius,
                lane.direction,
            )
            assert arrays.start_phase[code] == lane.start_phase
            assert arrays.end_phase[code] == lane.end_phase
        else:
            assert arrays.start[code].tolist() == lane.start.tolist()
            assert arrays.end[code].tolist() == lane.end.tolist()
            assert arrays.direction[code].tolist() == lane.direction.tolist()
            assert arrays.direction_lateral[code].tolist() == lane.direction_lateral.tolist()
            assert arrays.heading[code] == lane.heading
        if isinstance(lane, SineLane):
            assert (arrays.amplitude[code], arrays.pulsation[code], arrays.phase[code]) == (
                lane.amplitude,
                lane.pulsation,
                lane.phase,
            )
        _from, _to, _id = index
        road = arrays.lane_road[code]
        assert arrays.roads[road] == (_from, _to) and arrays.lane_id[code] == _id
        assert arrays.nodes[arrays.lane_from[code]] == _from
        assert arrays.nodes[arrays.lane_to[code]] == _to
        first, count = arrays.road_first_lane[road], arrays.road_lane_count[road]
        all_side = [arrays.lane_index[c] for c in range(first, first + count)]
        assert all_side == network.all_side_lanes(index)
        side = [arrays.lane_index[c] for c in arrays.side_lanes[code] if c >= 0]
        assert side == network.side_lanes(index)
        assert arrays.side_lanes[code, 0] == (code - 1 if _id > 0 else -1)
        successors = [arrays.roads[r] for r in arrays.successor_roads[code] if r >= 0]
        assert successors == [(_to, n) for n in network.graph.get(_to, {})]
        node = arrays.lane_to[code]
        leaving = range(
            arrays.node_first_road[node],
            arrays.node_first_road[node] + arrays.node_road_count[node],
        )
        assert [arrays.roads[r] for r in leaving] == successors
    assert not arrays.length.flags.writeable


def test_lane_methods_match_highway_env(network: RoadNetwork) -> None:
    arrays = LaneArrays.from_network(network)
    lanes = network.lanes_list()
    rng = np.random.default_rng(len(lanes))
    code, s, r, x, y, heading = random_points(arrays, lanes, rng, POINTS)
    # every point also queried on a random other lane (far points, other kinds)
    other = rng.integers(len(lanes), size=POINTS)
    code = np.concatenate([code, other])
    s, r, x, y, heading = (np.concatenate([v, v]) for v in (s, r, x, y, heading))
    objs = [lanes[c] for c in code]
    positions = np.stack([x, y], axis=1)

    px, py = arrays.position(code, s, r)
    expected = np.array([lane.position(a, b) for lane, a, b in zip(objs, s, r, strict=True)])
    np.testing.assert_allclose(np.stack([px, py], axis=1), expected, rtol=0, atol=TOL)

    got_s, got_r = arrays.local_coordinates(code, x, y)
    coords = np.array([lane.local_coordinates(p) for lane, p in zip(objs, positions, strict=True)])
    np.testing.assert_allclose(np.stack([got_s, got_r], axis=1), coords, rtol=0, atol=TOL)

    ref_heading = [lane.heading_at(a) for lane, a in zip(objs, s, strict=True)]
    np.testing.assert_allclose(arrays.heading_at(code, s), ref_heading, rtol=0, atol=TOL)
    ref_width = [lane.width_at(a) for lane, a in zip(objs, s, strict=True)]
    np.testing.assert_array_equal(arrays.width_at(code, s), ref_width)

    ref_distance = [lane.distance(p) for lane, p in zip(objs, positions, strict=True)]
    np.testing.assert_allclose(arrays.distance(code, x, y), ref_distance, rtol=0, atol=TOL)
    ref_dwh = [
        lane.distance_with_heading(p, h)
        for lane, p, h in zip(objs, positions, heading, strict=True)
    ]
    got_dwh = arrays.distance_with_heading(code, x, y, heading)
    np.testing.assert_allclose(got_dwh, ref_dwh, rtol=0, atol=TOL)

    ls, lr = coords[:, 0], coords[:, 1]
    lengths = np.array([lane.length for lane in objs])
    widths = np.array([lane.width for lane in objs])
    vl = AbstractLane.VEHICLE_LENGTH
    for margin in (0.0, 1.0):
        expected_on = [
            bool(lane.on_lane(p, margin=margin)) for lane, p in zip(objs, positions, strict=True)
        ]
        edges = np.minimum.reduce(
            [np.abs(np.abs(lr) - widths / 2 - margin), np.abs(ls + vl), np.abs(ls - lengths - vl)]
        )
        assert_bools(arrays.on_lane(code, x, y, margin), expected_on, edges.tolist(), "on_lane")
    reachable = [bool(lane.is_reachable_from(p)) for lane, p in zip(objs, positions, strict=True)]
    edges = np.minimum.reduce(
        [np.abs(np.abs(lr) - 2 * widths), np.abs(ls), np.abs(ls - lengths - vl)]
    )
    assert_bools(arrays.is_reachable_from(code, x, y), reachable, edges.tolist(), "reachable")
    after = [bool(lane.after_end(p)) for lane, p in zip(objs, positions, strict=True)]
    edges = np.abs(ls - (lengths - vl / 2))
    assert_bools(arrays.after_end(code, x, y), after, edges.tolist(), "after_end")
    # the cases reach both sides of every test
    assert 0 < sum(after) < len(after) and 0 < sum(reachable) < len(reachable)


def test_closest_lane_matches_get_closest_lane_index(network: RoadNetwork) -> None:
    arrays = LaneArrays.from_network(network)
    lanes = network.lanes_list()
    rng = np.random.default_rng(7)
    _, _, _, x, y, heading = random_points(arrays, lanes, rng, POINTS)
    # ties: lane ends meeting at junction nodes, points midway between parallel lanes
    ends = [lane.position(lane.length, 0.0) for lane in lanes]
    mids = [
        (np.asarray(a.position(a.length / 3, 0.0)) + b.position(a.length / 3, 0.0)) / 2
        for a, b in itertools.pairwise(lanes)
        if isinstance(a, StraightLane) and type(a) is type(b)
    ]
    extra = np.array(ends + mids)
    x, y = np.concatenate([x, extra[:, 0]]), np.concatenate([y, extra[:, 1]])
    heading = np.concatenate([heading, rng.normal(0, 1, len(extra))])
    index = list(network.lanes_dict())
    for use_heading in (True, False):
        h = heading if use_heading else None
        got = arrays.closest_lane(x, y, h)
        expected = [
            network.get_closest_lane_index(np.array(p), None if h is None else h[k])
            for k, p in enumerate(zip(x, y, strict=True))
        ]
        lanes_of = network.lanes_dict()
        ties = 0
        for k, (c, e) in enumerate(zip(got.tolist(), expected, strict=True)):
            if index[c] == e:
                continue
            # a tie within rounding (lane ends meeting at a node): both lanes equally close
            point = np.array([x[k], y[k]])
            hk = None if h is None else h[k]
            mine = lanes_of[index[c]].distance_with_heading(point, hk)
            assert abs(mine - lanes_of[e].distance_with_heading(point, hk)) <= TOL, (k, c, e)
            ties += 1
        assert ties <= len(extra) // 4


def test_closest_lane_pruned_search_is_the_full_argmin(network: RoadNetwork) -> None:
    """The search skips lanes by their boxes and may start from a hint; the answer must stay
    the first minimum of every lane's distance, bit for bit, near lanes and far from all."""
    arrays = LaneArrays.from_network(network)
    lanes = network.lanes_list()
    rng = np.random.default_rng(11)
    _, _, _, x, y, heading = random_points(arrays, lanes, rng, POINTS)
    lo = np.array([x.min(), y.min()]) - 60.0
    hi = np.array([x.max(), y.max()]) + 60.0
    spread = rng.uniform(lo, hi, (POINTS, 2))  # also far outside every lane's box
    x, y = np.concatenate([x, spread[:, 0]]), np.concatenate([y, spread[:, 1]])
    heading = np.concatenate([heading, rng.uniform(-4.0, 4.0, POINTS)])
    n, codes = x.size, np.arange(arrays.count)
    for use_heading in (True, False):
        h = heading if use_heading else None
        each = np.stack(
            [
                arrays.distance_with_heading(np.full(n, c), x, y, heading)
                if use_heading
                else arrays.distance(np.full(n, c), x, y)
                for c in codes
            ]
        )
        expected = np.argmin(each, axis=0)  # the first minimum, as get_closest_lane_index
        for hint in (None, np.full(n, -1), rng.integers(-1, arrays.count, n), expected):
            np.testing.assert_array_equal(arrays.closest_lane(x, y, h, hint), expected)
    # the boxes do prune: most far points are outside most lanes' boxes
    g = arrays.tables.geometry
    px, py = spread[:, :1], spread[:, 1:]
    outside = (px < g[:, BOX_X_LO]) | (px > g[:, BOX_X_HI])
    outside |= (py < g[:, BOX_Y_LO]) | (py > g[:, BOX_Y_HI])
    assert outside.mean() > 0.3


def highway_env_routes(name: str) -> list[list[tuple[str, str, int | None]]]:
    """Routes as highway-env's ``vehicle.route`` holds them (ids ``None`` on some roads)."""
    if name == "highway":
        return [[("0", "1", lane)] for lane in range(4)]
    from socialrow.envs.scenarios.network import highway_env_route

    scenario = get_scenario(name)
    return [highway_env_route(scenario.network, route) for route in scenario.routes]


@pytest.mark.parametrize("name", SCENARIOS)
def test_next_lane_matches_road_network(name: str) -> None:
    network = scenario_network(name)
    arrays = LaneArrays.from_network(network)
    rng = np.random.default_rng(3)
    routes = highway_env_routes(name)
    size = max(len(route) for route in routes)
    cases = 0
    for _ in range(60):
        route = list(routes[rng.integers(len(routes))])
        k = int(rng.integers(len(route)))
        _from, _to, _id = route[k]
        # the current lane: the route's road, any of its lanes
        current = (_from, _to, int(_id if _id is not None and rng.uniform() < 0.5 else
                                   rng.integers(len(network.graph[_from][_to]))))  # fmt: skip
        lane = network.get_lane(current)
        position = lane.position(lane.length - rng.uniform(-3, 3), rng.uniform(-3, 3))
        variant = rng.integers(4)
        if variant == 0:
            given: list | None = route[k:]  # head on the current road: popped
        elif variant == 1:
            given = route[k + 1 :]  # head already the next road
        elif variant == 2:
            given = None  # no route: closest lane over every next road
        else:
            given = route[: max(k, 1)]  # a route that does not continue here
        before = list(given) if given is not None else None
        roads, ids, length = arrays.encode_route(before, size)
        got, head = la.next_lane(arrays.tables, arrays.index_of[current], roads, ids, length, 0,
                                 *position)  # fmt: skip
        expected = network.next_lane(current, route=given, position=position)
        assert arrays.lane_index[got] == expected, (current, before)
        assert length - head == (len(given) if given is not None else 0)
        cases += 1
    # a dead end keeps the lane (the last lane of a route ends at a node no road leaves)
    last = (*routes[0][-1][:2], routes[0][-1][2] or 0)
    if last[1] not in network.graph:
        roads, ids, length = arrays.encode_route(None)
        got, _ = la.next_lane(arrays.tables, arrays.index_of[last], roads, ids, 0, 0, 0.0, 0.0)
        assert arrays.lane_index[got] == network.next_lane(last, position=np.zeros(2)) == last
    assert cases == 60


def test_next_lane_many_is_next_lane_per_row() -> None:
    network = scenario_network("roundabout")
    arrays = LaneArrays.from_network(network)
    routes = highway_env_routes("roundabout")
    size = max(len(route) for route in routes)
    encoded = [arrays.encode_route(route, size) for route in routes]
    roads = np.stack([e[0] for e in encoded])
    ids = np.stack([e[1] for e in encoded])
    lengths = np.array([e[2] for e in encoded])
    current = arrays.codes([(*route[0][:2], route[0][2] or 0) for route in routes])
    lane_length = arrays.length[current]
    x, y = arrays.position(current, lane_length, np.zeros_like(lane_length))
    heads = np.zeros(len(routes), np.int64)
    got, new_heads = la.next_lane_many(arrays.tables, current, roads, ids, lengths, heads, x, y)
    for k in range(len(routes)):
        one = la.next_lane(arrays.tables, current[k], roads[k], ids[k], lengths[k], 0, x[k], y[k])
        assert (got[k], new_heads[k]) == one


def test_unsupported_lane_class_is_refused() -> None:
    network = RoadNetwork()

    class Odd(StraightLane):
        pass

    network.add_lane("a", "b", Odd([0, 0], [10, 0]))
    with pytest.raises(TypeError, match="Odd"):
        LaneArrays.from_network(network)


@pytest.mark.parametrize(
    ("column", "kind"),
    [(la.PHASE, la.SINE), (la.START_PHASE, la.CIRCULAR), (la.START_X, la.STRAIGHT)],
    ids=["sine-phase", "circle-start-phase", "straight-start"],
)
def test_a_wrong_lane_parameter_fails_the_comparison(column: int, kind: int) -> None:
    """The comparisons can fail: a sine phase, a circular start phase or a start point off by
    1e-3 puts local coordinates off highway-env's by far more than the tolerance."""
    network = scenario_network("roundabout")
    arrays = LaneArrays.from_network(network)
    lanes = network.lanes_list()
    geometry = arrays.tables.geometry.copy()
    geometry[:, column] += 1e-3
    geometry.setflags(write=False)  # as the tables' arrays: the same compiled specialisation
    tables = arrays.tables._replace(geometry=geometry)
    rng = np.random.default_rng(0)
    code, _, _, x, y, _ = random_points(arrays, lanes, rng, POINTS)
    s, r = la.local_coordinates_many(tables, code, x, y)
    points = np.stack([x, y], axis=1)
    expected = np.array([lanes[c].local_coordinates(p) for c, p in zip(code, points, strict=True)])
    error = np.abs(np.stack([s, r], axis=1) - expected).max(axis=1)
    affected = arrays.kind[code] == kind
    assert affected.any() and (error[affected] > 100 * TOL).mean() > 0.9
    good_s, good_r = la.local_coordinates_many(arrays.tables, code, x, y)
    np.testing.assert_allclose(np.stack([good_s, good_r], axis=1), expected, rtol=0, atol=TOL)
