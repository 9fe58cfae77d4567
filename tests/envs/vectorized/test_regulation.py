"""The right-of-way kernels against highway-env's ``RegulatedRoad`` on every network scenario.

Each case is a real ``RegulatedRoad`` populated by the scenario at high density, then perturbed:
about half of the vehicles moved along a lane of their route (junction connectors inside the
intersection/roundabout included, a parallel lane sometimes, near lane ends and past them, off
the centre line), their ``vehicle.route`` as it would be there (the head not yet consumed,
already popped by ``follow_road``, one road behind, or empty), random speeds, some exactly on
top of another vehicle (the tie of ``respect_priorities``), some of another size (the
spherical pre-check reads the first vehicle's ``LENGTH``), some already yielding, and two
``MDPVehicle``s (which never yield) mixed into the list. The same world as arrays must give
highway-env's predicted trajectories (1e-9), the conflict pairs and yielding vehicles of
``enforce_road_rules``' pair loop and the target speeds, ``is_yielding`` and ``yield_timer``
after it (exactly). highway-env's own ``enforce_road_rules`` runs on the road, with each
vehicle's ``predict_trajectory_constant_speed`` memoized (it is pure; highway-env recomputes it
for every pair, ~1 s per call on town) and its ``is_conflict_possible``/``respect_priorities``
calls recorded; the batched kernel must give the same on B stacked worlds. Also: the box test
on random boxes, the ``IndexError`` of a route id a road lacks, the prediction after
``follow_road`` popped the route's head, a ``YIELD_DURATION`` > 0, and ``RegulatedRoad.step``'s
cadence for several ``dt``. Perturbation tests show that a swapped priority and the textbook
box rotation fail.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pytest
from highway_env import utils
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.scenarios.network import NetworkScenario, highway_env_route
from socialrow.envs.vectorized import regulation as rg
from socialrow.envs.vectorized.lanes import PRIORITY, LaneArrays, LaneTables
from socialrow.envs.vehicles import AgentVehicle

TOL = 1e-9
NAMES = ("merge", "intersection", "roundabout", "town")
SEEDS = range(25)
"""Random states per scenario."""
CASES = [(name, seed) for name in NAMES for seed in SEEDS]
LONG_TIMES = np.arange(0.25, 12.0, 0.25)
"""Longer predictions than the rule's, so that every route is walked over several lanes [s]."""

Route = list[tuple[str, str, int | None]]


@functools.cache
def arrays_of(name: str) -> LaneArrays:
    return LaneArrays.from_network(network_scenario(name).network)


def network_scenario(name: str) -> NetworkScenario:
    scenario = get_scenario(name)
    assert isinstance(scenario, NetworkScenario)
    return scenario


@dataclass
class Case:
    """A perturbed road, its vehicles as arrays, and highway-env's verdicts on it."""

    name: str
    road: RegulatedRoad
    arrays: LaneArrays
    lane: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray
    route_roads: np.ndarray
    route_ids: np.ndarray
    route_length: np.ndarray
    head: np.ndarray
    can_yield: np.ndarray
    target_speed: np.ndarray
    is_yielding: np.ndarray
    yield_timer: np.ndarray
    predictions: list[tuple[np.ndarray, np.ndarray]]
    """highway-env's ``(positions (T, 2), headings (T,))`` of each vehicle at the rule's times."""
    checked: list[tuple[int, int, bool]]
    """Every ``is_conflict_possible(v_i, v_j)`` call of ``enforce_road_rules``, in order."""
    yielded: list[tuple[int, int, int]]
    """Every ``respect_priorities(v_i, v_j)`` call: ``(i, j, slot of the returned vehicle)``."""
    after: tuple[np.ndarray, np.ndarray, np.ndarray]
    """``target_speed``, ``is_yielding``, ``yield_timer`` after ``enforce_road_rules``."""


def place(vehicle: Vehicle, route: Route, rng: np.random.Generator) -> Route:
    """Move ``vehicle`` onto a random lane of its highway-env ``route``; its ``vehicle.route``
    there (returned)."""
    network = vehicle.road.network
    k = int(rng.integers(len(route)))
    _from, _to, _id = route[k]
    lanes = network.graph[_from][_to]
    lane_id = int(rng.integers(len(lanes))) if _id is None or rng.uniform() < 0.2 else _id
    lane = lanes[lane_id]
    length = float(lane.length)
    u = rng.uniform()
    if u < 0.25:  # near the end: the prediction crosses onto the next lane
        s = length - rng.uniform(0.0, 6.0)
    elif u < 0.35:  # past the end: the closest lane may already be the next one
        s = length + rng.uniform(0.0, 4.0)
    elif u < 0.45:
        s = rng.uniform(-3.0, 2.0)
    else:
        s = rng.uniform(0.0, length)
    vehicle.position = np.array(lane.position(s, rng.normal(0.0, 0.5)), np.float64)
    vehicle.heading = float(lane.heading_at(s) + rng.normal(0.0, 0.1))
    options = [route[k:], route[k + 1 :], route[max(k - 1, 0) :], []]
    return list(options[int(rng.choice(4, p=[0.55, 0.25, 0.12, 0.08]))])


def perturbed_road(name: str, seed: int) -> RegulatedRoad:
    """A populated high-density road of scenario ``name``, perturbed (module docstring)."""
    config = EnvConfig.build(scenario=name, density="high", n_agents=2)
    scenario = network_scenario(name)
    road = scenario.make_road(config, np.random.RandomState(seed))
    assert isinstance(road, RegulatedRoad)
    rng = np.random.default_rng(seed)
    scenario.populate(road, config, rng, config.total_vehicles)
    network = road.network
    vehicles: list[Vehicle] = list(road.vehicles)
    for _ in range(2):  # MDPVehicles: in the conflicts, never yielding
        mdp = MDPVehicle(road, np.zeros(2), 0.0, 0.0)
        mdp.socialrow_route = scenario.routes[int(rng.integers(len(scenario.routes)))]
        vehicles.insert(int(rng.integers(len(vehicles) + 1)), mdp)
    for k, v in enumerate(vehicles):
        assert isinstance(v, ControlledVehicle)
        full = highway_env_route(network, v.socialrow_route)
        if isinstance(v, MDPVehicle) or rng.uniform() < 0.5:
            v.route = place(v, full, rng)
        if k > 0 and rng.uniform() < 0.05:  # on top of an earlier vehicle: a tie
            other = vehicles[int(rng.integers(k))]
            v.position, v.heading = other.position.copy(), other.heading
            v.socialrow_route, v.route = other.socialrow_route, list(other.route or [])
        v.speed = 0.0 if rng.uniform() < 0.1 else float(rng.uniform(0.0, 20.0))
        v.on_state_update()  # lane_index, lane: the closest lane
        if rng.uniform() < 0.1:  # another size (an instance attribute, as highway-env reads it)
            v.LENGTH, v.WIDTH = float(rng.uniform(3.5, 9.0)), float(rng.uniform(1.6, 2.6))
        if rng.uniform() < 0.2:  # yielding since an earlier call
            v.is_yielding, v.yield_timer, v.color = True, int(rng.integers(0, 4)), None
        elif rng.uniform() < 0.1:  # yielded once, released
            v.is_yielding, v.yield_timer = False, int(rng.integers(0, 4))
    road.vehicles = vehicles
    return road


def encoded_routes(
    arrays: LaneArrays, road: RegulatedRoad
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(roads, ids, lengths, heads)``: each ``vehicle.route`` as its full highway-env route
    read from a head where it is a suffix of it, else as it is (head 0)."""
    rows = []
    for v in road.vehicles:
        full = highway_env_route(road.network, v.socialrow_route)
        route = list(v.route or [])
        if len(route) <= len(full) and full[len(full) - len(route) :] == route:
            rows.append((full, len(full) - len(route)))
        else:
            rows.append((route, 0))
    size = max(len(r) for r, _ in rows) + 1
    encoded = [arrays.encode_route(r, size) for r, _ in rows]
    return (
        np.stack([e[0] for e in encoded]),
        np.stack([e[1] for e in encoded]),
        np.array([e[2] for e in encoded], np.int64),
        np.array([h for _, h in rows], np.int64),
    )


def yield_state(road: RegulatedRoad) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``target_speed``, ``is_yielding`` and ``yield_timer`` of every vehicle (0 if unset)."""
    vs = road.vehicles
    return (
        np.array([float(v.target_speed) for v in vs]),
        np.array([bool(getattr(v, "is_yielding", False)) for v in vs]),
        np.array([int(getattr(v, "yield_timer", 0)) for v in vs], np.int64),
    )


def run_highway_env(road: RegulatedRoad) -> tuple[list, list, list]:
    """Predictions, and the recorded pair calls of highway-env's ``road.enforce_road_rules()``
    (which updates the vehicles), with memoized, pure, predictions."""
    slot = {id(v): k for k, v in enumerate(road.vehicles)}
    predictions = []
    for v in road.vehicles:
        positions, headings = v.predict_trajectory_constant_speed(rg.PREDICTION_TIMES_S)
        predictions.append((np.array(positions), np.array(headings)))

        def memo(times: np.ndarray, _v: Vehicle = v, _p: tuple = (positions, headings)) -> tuple:
            assert np.array_equal(times, rg.PREDICTION_TIMES_S)
            return _p

        v.predict_trajectory_constant_speed = memo
    checked: list[tuple[int, int, bool]] = []
    yielded: list[tuple[int, int, int]] = []

    def is_conflict_possible(v1: Vehicle, v2: Vehicle) -> bool:
        found = bool(RegulatedRoad.is_conflict_possible(v1, v2))
        checked.append((slot[id(v1)], slot[id(v2)], found))
        return found

    def respect_priorities(v1: Vehicle, v2: Vehicle) -> Vehicle:
        chosen = RegulatedRoad.respect_priorities(v1, v2)
        yielded.append((slot[id(v1)], slot[id(v2)], slot[id(chosen)]))
        return chosen

    road.is_conflict_possible = is_conflict_possible
    road.respect_priorities = respect_priorities
    try:
        road.enforce_road_rules()
    finally:
        del road.is_conflict_possible, road.respect_priorities
        for v in road.vehicles:
            del v.predict_trajectory_constant_speed
    return predictions, checked, yielded


def make_case(name: str, seed: int) -> Case:
    road = perturbed_road(name, seed)
    arrays = arrays_of(name)
    assert road.network is network_scenario(name).network
    vs = road.vehicles
    roads, ids, lengths, heads = encoded_routes(arrays, road)
    before = yield_state(road)
    arrays_now = {
        "lane": arrays.codes([v.lane_index for v in vs]),
        "x": np.array([v.position[0] for v in vs], np.float64),
        "y": np.array([v.position[1] for v in vs], np.float64),
        "heading": np.array([v.heading for v in vs], np.float64),
        "speed": np.array([v.speed for v in vs], np.float64),
        "length": np.array([v.LENGTH for v in vs], np.float64),
        "width": np.array([v.WIDTH for v in vs], np.float64),
        "can_yield": np.array([not isinstance(v, MDPVehicle) for v in vs]),
    }
    predictions, checked, yielded = run_highway_env(road)
    return Case(
        name=name, road=road, arrays=arrays, route_roads=roads, route_ids=ids,
        route_length=lengths, head=heads, target_speed=before[0], is_yielding=before[1],
        yield_timer=before[2], predictions=predictions, checked=checked, yielded=yielded,
        after=yield_state(road), **arrays_now,
    )  # fmt: skip


@functools.cache
def case(name: str, seed: int) -> Case:
    return make_case(name, seed)


def kernel_rules(
    c: Case, tables: LaneTables | None = None, yield_duration_s: float = rg.YIELD_DURATION_S
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The kernel's ``enforce_road_rules`` on copies of the case's arrays: ``(conflicts,
    (target_speed, is_yielding, yield_timer))``."""
    target_speed, is_yielding = c.target_speed.copy(), c.is_yielding.copy()
    yield_timer = c.yield_timer.copy()
    found = rg.enforce_road_rules(
        c.arrays.tables if tables is None else tables, c.lane, c.x, c.y, c.heading, c.speed,
        c.length, c.width, c.route_roads, c.route_ids, c.route_length, c.head, c.can_yield,
        np.ones(c.lane.size, np.bool_), target_speed, is_yielding, yield_timer,
        yield_duration_s, rg.REGULATION_FREQUENCY_HZ,
    )  # fmt: skip
    return found, (target_speed, is_yielding, yield_timer)


def kernel_predictions(c: Case, times: np.ndarray) -> tuple[np.ndarray, ...]:
    return rg.predict_along_route_many(
        c.arrays.tables, c.lane, c.x, c.y, c.speed, c.route_roads, c.route_ids, c.route_length,
        c.head, times,
    )  # fmt: skip


# --- predictions ----------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_predictions_match_predict_trajectory_constant_speed(name: str, seed: int) -> None:
    c = case(name, seed)
    px, py, ph, _ = kernel_predictions(c, rg.PREDICTION_TIMES_S)
    for i, (positions, headings) in enumerate(c.predictions):
        assert np.abs(positions[:, 0] - px[i]).max() <= TOL, i
        assert np.abs(positions[:, 1] - py[i]).max() <= TOL, i
        assert np.abs(headings - ph[i]).max() <= TOL, i


@pytest.mark.parametrize("name", NAMES)
def test_long_predictions_walk_the_routes(name: str) -> None:
    """Over 12 s predictions cross several lanes of the route, or run past its last one."""
    walked = 0
    for seed in SEEDS[:5]:
        c = case(name, seed)
        px, py, ph, placed = kernel_predictions(c, LONG_TIMES)
        for i, v in enumerate(c.road.vehicles):
            positions, headings = ControlledVehicle.predict_trajectory_constant_speed(v, LONG_TIMES)
            assert np.abs(np.array(positions) - np.c_[px[i], py[i]]).max() <= TOL, i
            assert np.abs(np.array(headings) - ph[i]).max() <= TOL, i
            walked += len(set(placed[i].tolist())) > 2
    assert walked > 10


def test_popped_route_head_predicts_on_the_next_road() -> None:
    """``follow_road`` pops the route's head 2.5 m before the lane's end (``after_end``), while
    the vehicle's lane is still the approach: its coordinate there (≈ the approach's length) is
    then placed on the *next* roads of the route, tens of metres ahead — as highway-env does."""
    c = case("intersection", 0)
    road, arrays = c.road, c.arrays
    route = network_scenario("intersection").routes[0]
    approach = road.network.get_lane(route[0])
    s = approach.length - 2.0
    v = IDMVehicle(road, approach.position(s, 0.0), approach.heading_at(s), 10.0)
    v.route, v.target_lane_index = highway_env_route(road.network, route), route[0]
    v.follow_road()
    assert v.lane_index == route[0] and v.route[0] == route[1]  # popped, still on the approach
    roads, ids, length = arrays.encode_route(v.route)
    px, py, _, placed = rg.predict_along_route(
        arrays.tables, arrays.index_of[route[0]], float(v.position[0]), float(v.position[1]),
        10.0, roads, ids, length, 0, rg.PREDICTION_TIMES_S,
    )  # fmt: skip
    positions, _ = v.predict_trajectory_constant_speed(rg.PREDICTION_TIMES_S)
    assert np.abs(np.array(positions) - np.c_[px, py]).max() <= TOL
    assert np.hypot(px[0] - v.position[0], py[0] - v.position[1]) > 20.0  # 2.5 m expected
    assert arrays.lane_index[placed[0]] not in (route[0], route[1])


def test_route_lane_id_missing_from_its_road_raises_as_highway_env() -> None:
    """A ``None`` route id takes the current lane's id; where the route's road lacks it,
    highway-env's ``get_lane`` raises ``IndexError`` and so does the kernel."""
    name = "roundabout"
    c = case(name, 0)
    arrays, network = c.arrays, c.road.network
    current = next(index for index in arrays.lane_index if index[2] == 1)
    narrow = next(r for r in arrays.roads if len(network.graph[r[0]][r[1]]) == 1)
    v = ControlledVehicle(c.road, network.get_lane(current).position(1.0, 0.0), 0.0, 5.0)
    v.lane_index, v.lane = current, network.get_lane(current)
    v.route = [(*narrow, None)]
    with pytest.raises(IndexError):
        v.predict_trajectory_constant_speed(rg.PREDICTION_TIMES_S)
    roads, ids, length = arrays.encode_route(v.route)
    with pytest.raises(IndexError):
        rg.predict_along_route(
            arrays.tables, arrays.index_of[current], float(v.position[0]),
            float(v.position[1]), 5.0, roads, ids, length, 0, rg.PREDICTION_TIMES_S,
        )  # fmt: skip


# --- conflicts, priorities, the whole call ---------------------------------------------------


@pytest.mark.parametrize(("name", "seed"), CASES)
def test_enforce_road_rules_matches_regulated_road(name: str, seed: int) -> None:
    c = case(name, seed)
    (first, second, yielding), (target_speed, is_yielding, yield_timer) = kernel_rules(c)
    n = c.lane.size
    assert [(i, j) for i, j, _ in c.checked] == [(i, j) for i in range(n) for j in range(i + 1, n)]
    expected = [(i, j) for i, j, found in c.checked if found]
    assert list(zip(first.tolist(), second.tolist(), strict=True)) == expected
    assert [(i, j) for i, j, _ in c.yielded] == expected
    assert yielding.tolist() == [k for _, _, k in c.yielded]
    assert np.array_equal(target_speed, c.after[0])
    assert np.array_equal(is_yielding, c.after[1])
    assert np.array_equal(yield_timer, c.after[2])


@pytest.mark.parametrize("name", NAMES)
def test_batched_worlds_match(name: str) -> None:
    """:func:`enforce_road_rules_many` on B = 6 worlds of one network, routes padded."""
    cases = [case(name, seed) for seed in SEEDS[:6]]
    size = max(c.route_roads.shape[1] for c in cases)

    def padded(a: np.ndarray) -> np.ndarray:
        return np.pad(a, ((0, 0), (0, size - a.shape[1])), constant_values=-1)

    def stack(field: str) -> np.ndarray:
        return np.stack([getattr(c, field) for c in cases])

    target_speed, is_yielding, yield_timer = (
        stack("target_speed"), stack("is_yielding"), stack("yield_timer")
    )  # fmt: skip
    found = rg.enforce_road_rules_many(
        cases[0].arrays.tables, stack("lane"), stack("x"), stack("y"), stack("heading"),
        stack("speed"), stack("length"), stack("width"),
        np.stack([padded(c.route_roads) for c in cases]),
        np.stack([padded(c.route_ids) for c in cases]), stack("route_length"), stack("head"),
        stack("can_yield"), np.ones_like(is_yielding), target_speed, is_yielding, yield_timer,
        rg.YIELD_DURATION_S, rg.REGULATION_FREQUENCY_HZ,
    )  # fmt: skip
    assert found.tolist() == [len(c.yielded) for c in cases]
    for b, c in enumerate(cases):
        assert np.array_equal(target_speed[b], c.after[0])
        assert np.array_equal(is_yielding[b], c.after[1])
        assert np.array_equal(yield_timer[b], c.after[2])


@pytest.mark.parametrize("name", NAMES)
def test_respect_priorities_on_every_pair(name: str) -> None:
    """``respect_priorities`` on all pairs (not only conflicting ones), both orders."""
    for seed in SEEDS[:3]:
        c = case(name, seed)
        vs = c.road.vehicles
        n = len(vs)
        slot = {id(v): k for k, v in enumerate(vs)}
        for i in range(n):
            for j in range(n):
                if i == j:
                    continue
                got = rg.respect_priorities(c.arrays.tables, c.lane, c.x, c.y, c.heading, i, j)
                assert got == slot[id(RegulatedRoad.respect_priorities(vs[i], vs[j]))], (i, j)


def test_conflicts_function_matches_the_pair_loop() -> None:
    """:func:`conflicts` on given predictions, with absent slots skipped like vehicles not on
    the road."""
    c = case("town", 0)
    px, py, ph, _ = kernel_predictions(c, rg.PREDICTION_TIMES_S)
    rng = np.random.default_rng(0)
    alive = rng.uniform(size=c.lane.size) < 0.8
    first, second, yielding = rg.conflicts(
        c.arrays.tables, c.lane, c.x, c.y, c.heading, c.length, c.width, px, py, ph, alive
    )
    expected = [(i, j, k) for i, j, k in c.yielded if alive[i] and alive[j]]
    got = list(zip(first.tolist(), second.tolist(), yielding.tolist(), strict=True))
    assert got == expected and len(expected) > 5


def test_cases_take_every_branch() -> None:
    """Conflicts decided by priority and by the vehicle behind (ties included), agents and
    ``MDPVehicle``s among the yielding verdicts, released and re-yielding vehicles,
    predictions over several lanes and on the own-lane fallback."""
    seen: set[str] = set()
    for name, seed in CASES:
        c = case(name, seed)
        vs = c.road.vehicles
        priority = c.arrays.tables.lane_graph[c.lane, PRIORITY]
        for i, j, k in c.yielded:
            seen.add("priority" if priority[i] != priority[j] else "behind")
            if priority[i] == priority[j] and np.array_equal(vs[i].position, vs[j].position):
                seen.add("tie")
            seen.add(type(vs[k]).__name__)
        after_speed, after_yielding, _ = c.after
        released = c.is_yielding & ~after_yielding
        if released.any():
            seen.add("released")
        if (c.is_yielding & after_yielding).any():
            seen.add("yielding again")
        if (c.head >= c.route_length).any():
            seen.add("own lane")
        if (c.head > 0).any():
            seen.add("consumed head")
        assert np.all(after_speed[after_yielding] == 0)
    assert seen >= {
        "priority", "behind", "tie", "IDMVehicle", "AgentVehicle", "MDPVehicle", "released",
        "yielding again", "own lane", "consumed head",
    }  # fmt: skip


def test_agents_yield_like_npcs() -> None:
    """socialrow's ``AgentVehicle`` is a ``ControlledVehicle``, not an ``MDPVehicle``: the rule
    stops it too (its ``target_speed``, which its own acceleration command ignores)."""
    assert issubclass(AgentVehicle, ControlledVehicle)
    assert not issubclass(AgentVehicle, MDPVehicle)
    stopped = sum(
        bool(c.after[1][k]) for name, seed in CASES for c in [case(name, seed)]
        for k, v in enumerate(c.road.vehicles) if isinstance(v, AgentVehicle)
    )  # fmt: skip
    assert stopped > 0


@pytest.mark.parametrize("seed", range(3))
def test_yield_duration_counts_the_timer(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """With a ``YIELD_DURATION`` > 0, vehicles keep yielding while their timer counts up."""
    monkeypatch.setattr(RegulatedRoad, "YIELD_DURATION", 1.0)
    c = make_case("roundabout", 100 + seed)
    _, (target_speed, is_yielding, yield_timer) = kernel_rules(c, yield_duration_s=1.0)
    assert np.array_equal(target_speed, c.after[0])
    assert np.array_equal(is_yielding, c.after[1])
    assert np.array_equal(yield_timer, c.after[2])
    assert (c.is_yielding & (yield_timer > c.yield_timer)).any()  # counted, not released


# --- the rotated-rectangle test -------------------------------------------------------------


def random_boxes(rng: np.random.Generator, count: int) -> list[tuple]:
    """Pairs of boxes ``(centre, length, width, angle)`` that often overlap, some axis-aligned."""
    pairs = []
    for _ in range(count):
        boxes = []
        for _ in range(2):
            angle = float(rng.choice([0.0, np.pi / 2, -np.pi, rng.uniform(-4, 4)]))
            centre = rng.normal(0.0, 3.0, 2)
            boxes.append((centre, float(rng.uniform(1, 9)), float(rng.uniform(0.5, 3)), angle))
        pairs.append(tuple(boxes))
    return pairs


def textbook_intersect(r1: tuple, r2: tuple) -> bool:
    """Nine points of either box in the other, in the box frame ``R(−angle)·(p − c)``."""

    def inside(p: np.ndarray, box: tuple) -> bool:
        (cx, cy), length, width, angle = box
        c, s = math.cos(angle), math.sin(angle)
        dx, dy = p[0] - cx, p[1] - cy
        u, v = c * dx + s * dy, -s * dx + c * dy
        return abs(u) <= length / 2 and abs(v) <= width / 2

    def corner_inside(a: tuple, b: tuple) -> bool:
        points = utils.rect_corners(*a, include_midpoints=True, include_center=True)
        return any(inside(p, b) for p in points)

    return corner_inside(r1, r2) or corner_inside(r2, r1)


def kernel_intersect(r1: tuple, r2: tuple) -> bool:
    return bool(rg.rotated_rectangles_intersect(*r1[0], *r1[1:], *r2[0], *r2[1:]))


def test_rotated_rectangles_intersect_matches_utils() -> None:
    pairs = random_boxes(np.random.default_rng(0), 3000)
    verdicts = [utils.rotated_rectangles_intersect(a, b) for a, b in pairs]
    assert [kernel_intersect(a, b) for a, b in pairs] == verdicts
    assert 0.2 < np.mean(verdicts) < 0.8
    for a, b in pairs[:500]:
        got = rg.point_in_rotated_rectangle(*a[0], *b[0], *b[1:])
        assert got == utils.point_in_rotated_rectangle(a[0], *b)
        assert rg.has_corner_inside(*a[0], *a[1:], *b[0], *b[1:]) == utils.has_corner_inside(a, b)


# --- wrong rules fail -----------------------------------------------------------------------


def test_swapped_priority_fails() -> None:
    """The lower-priority lane going first gives other yielding verdicts than highway-env."""
    differs = 0
    for name in ("intersection", "town"):
        for seed in SEEDS[:5]:
            c = case(name, seed)
            lane_graph = c.arrays.tables.lane_graph.copy()
            lane_graph[:, PRIORITY] *= -1
            swapped = c.arrays.tables._replace(lane_graph=lane_graph)
            (_, _, yielding), (_, is_yielding, _) = kernel_rules(c, swapped)
            differs += yielding.tolist() != [k for _, _, k in c.yielded]
            differs += not np.array_equal(is_yielding, c.after[1])
    assert differs > 0


def test_textbook_box_rotation_fails() -> None:
    """highway-env's ``point_in_rotated_rectangle`` rotates by ``+angle``: the box-frame
    rotation ``−angle`` gives other verdicts on oblique boxes (equal on axis-aligned ones)."""
    pairs = random_boxes(np.random.default_rng(1), 3000)
    is_aligned = [all(abs(math.sin(2 * b[3])) < 1e-12 for b in p) for p in pairs]
    aligned = [p for p, flag in zip(pairs, is_aligned, strict=True) if flag]
    oblique = [p for p, flag in zip(pairs, is_aligned, strict=True) if not flag]
    assert all(
        textbook_intersect(a, b) == utils.rotated_rectangles_intersect(a, b) for a, b in aligned
    )
    assert sum(textbook_intersect(a, b) != kernel_intersect(a, b) for a, b in oblique) > 50


# --- cadence --------------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.1, 1 / 15, 0.05, 0.2, 0.25, 0.3, 1 / 3, 0.5])
def test_cadence_matches_regulated_road_step(dt: float) -> None:
    road = get_scenario("merge").make_road(EnvConfig(), np.random.RandomState(0))
    assert isinstance(road, RegulatedRoad)
    calls: list[int] = []
    road.enforce_road_rules = lambda: calls.append(road.steps)
    for _ in range(40):
        road.step(dt)
    assert calls == [k for k in range(1, 41) if rg.regulation_due(k, dt)]
    assert len(calls) > 0


def test_cadence_of_a_long_step_raises_as_highway_env() -> None:
    road = get_scenario("merge").make_road(EnvConfig(), np.random.RandomState(0))
    with pytest.raises(ZeroDivisionError):
        road.step(0.6)
    with pytest.raises(ZeroDivisionError):
        rg.regulation_due(1, 0.6)
    assert rg.regulation_period(0.1) == 5 and rg.regulation_period(1 / 15) == 7
