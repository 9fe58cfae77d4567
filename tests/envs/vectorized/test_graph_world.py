"""``GraphWorld.step`` against highway-env's ``RegulatedRoad.act(); RegulatedRoad.step(dt)``.

Each case is a real ``RegulatedRoad`` of a network scenario, populated by the scenario at high
density (4-8 agents), a few vehicles removed, then perturbed: about half of the vehicles moved
along a lane of their route (junction connectors and ring arcs included — mid-curve —, a
parallel lane sometimes, near lane ends, exactly at them, past them, before their start, off
the centre line; clear of the others) with their ``vehicle.route`` as it would be there (head
not yet consumed, popped, one road behind, none); some on top of or just beside an earlier
vehicle (collisions, neighbour ties); random speeds (some 0, some above ``MAX_SPEED``), target
speeds, IDM timers and stored actions; lane changes in progress (a side lane as target) and
targets already on the next road; yielding vehicles (``is_yielding``, ``yield_timer``) and
released ones; crashed vehicles, pending impacts, both; agents with random commands (out of
bounds too: ``command`` clips), renewed before each step; ``road.steps`` random, so that some
cases run ``enforce_road_rules`` within the steps. The road is read into a
:class:`GraphWorld` whose slots are then shuffled (list order ≠ slot order) with dead slots
holding ghosts of live vehicles (stale values on top of them, ``alive`` False).

Then three consecutive ``road.act(); road.step(dt)`` of highway-env (its
``enforce_road_rules`` with each vehicle's pure ``predict_trajectory_constant_speed`` memoized
per call: ~1 s per call on town otherwise) against three ``GraphWorld.step()``: after each
step every :class:`GraphState` field of every vehicle, read from the stepped highway-env road
by ``load_road``, equals the world's in list order — floats to 1e-9, codes, booleans, counts
exactly; the routes as what remains of them (the world keeps a head pointer where highway-env
pops: the heads advance exactly as the popped entries); list positions kept; dead slots
untouched. One tolerance: a lane code may differ where highway-env's own closest-lane distances
of the two lanes tie within 1e-9 (the world then takes highway-env's lane and continues).
Also: B = 3 worlds at once (one network per world), the cases' coverage of the rules, and two
wrong engines that fail the comparison (no regulation; collisions, neighbour ties and acting
in slot order instead of list order).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, fields

import numpy as np
import pytest
from highway_env.road.lane import CircularLane
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.scenarios.network import NetworkScenario, highway_env_route
from socialrow.envs.vectorized import graph_world as gw
from socialrow.envs.vectorized import regulation as rg
from socialrow.envs.vectorized.graph_state import GraphState, load_road
from socialrow.envs.vectorized.graph_world import GraphWorld
from socialrow.envs.vectorized.lanes import LaneArrays
from socialrow.envs.vehicles import AgentVehicle

TOL = 1e-9
NAMES = ("merge", "intersection", "roundabout", "town")
SEEDS = range(25)
STEPS = 3
GHOSTS = 5
"""Dead slots per world."""
DT_S = EnvConfig().dt_s
ROUTE_FIELDS = ("route_roads", "route_ids", "route_length", "route_head")

Route = list[tuple[str, str, int | None]]
Command = tuple[int, int, float, float]
"""``(list position, maneuver, steering offset [rad], acceleration [m/s²])``."""


def network_scenario(name: str) -> NetworkScenario:
    scenario = get_scenario(name)
    assert isinstance(scenario, NetworkScenario)
    return scenario


@functools.cache
def arrays_of(name: str) -> LaneArrays:
    return LaneArrays.from_network(network_scenario(name).network)


@functools.cache
def route_size(name: str) -> int:
    network = network_scenario(name).network
    return max(len(highway_env_route(network, r)) for r in network_scenario(name).routes) + 1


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
    if u < 0.25:  # near the end: follow_road switches lanes, the prediction crosses
        s = length - rng.uniform(0.0, 6.0)
    elif u < 0.3:  # exactly at the end: a lane boundary
        s = length
    elif u < 0.4:  # past the end: the closest lane may already be the next one
        s = length + rng.uniform(0.0, 4.0)
    elif u < 0.5:
        s = rng.uniform(-3.0, 2.0)
    else:
        s = rng.uniform(0.0, length)
    vehicle.position = np.array(lane.position(s, rng.normal(0.0, 0.6)), np.float64)
    vehicle.heading = float(lane.heading_at(s) + rng.normal(0.0, 0.1))
    options = [route[k:], route[k + 1 :], route[max(k - 1, 0) :], []]
    return list(options[int(rng.choice(4, p=[0.55, 0.25, 0.12, 0.08]))])


def random_command(rng: np.random.Generator) -> tuple[int, float, float]:
    return int(rng.integers(3)), float(rng.uniform(-0.7, 0.7)), float(rng.uniform(-7.0, 7.0))


def perturbed_road(name: str, seed: int) -> RegulatedRoad:
    """A populated high-density road of scenario ``name``, perturbed (module docstring)."""
    config = EnvConfig.build(scenario=name, density="high", n_agents=4 + seed % 5)
    scenario = network_scenario(name)
    road = scenario.make_road(config, np.random.RandomState(seed))
    assert isinstance(road, RegulatedRoad)
    rng = np.random.default_rng(seed)
    scenario.populate(road, config, rng, config.total_vehicles)
    network = road.network
    vehicles: list[Vehicle] = list(road.vehicles)
    for k, v in enumerate(vehicles):
        assert isinstance(v, IDMVehicle | AgentVehicle)
        v.metrics_id = 100 + k
        if rng.uniform() < 0.5:  # elsewhere on its route, clear of the others (mostly)
            position, heading = v.position, v.heading
            for _ in range(4):
                route = place(v, highway_env_route(network, v.socialrow_route), rng)
                if min(np.linalg.norm(u.position - v.position) for u in vehicles if u is not v) > 6:
                    v.route = route
                    break
                v.position, v.heading = position, heading
        if k > 0 and rng.uniform() < 0.04:  # on top of, or beside, an earlier vehicle
            other = vehicles[int(rng.integers(k))]
            shift = 0.0 if rng.uniform() < 0.5 else rng.uniform(-6.0, 6.0)
            along = np.array([np.cos(other.heading), np.sin(other.heading)])
            v.position = other.position + shift * along + rng.normal(0.0, 0.3, 2) * (shift != 0)
            v.heading = other.heading + (rng.normal(0.0, 0.1) if shift else 0.0)
            v.socialrow_route, v.route = other.socialrow_route, list(other.route or [])
        u = rng.uniform()
        if u < 0.4:  # else the scenario's equilibrium speed behind the leader
            v.speed = 0.0 if u < 0.1 else (41.0 if u < 0.12 else float(rng.uniform(0.0, 20.0)))
        v.on_state_update()  # lane_index, lane: the closest lane
        v.target_lane_index = v.lane_index
        sides = network.side_lanes(v.lane_index)
        if sides and rng.uniform() < 0.15:  # a lane change in progress
            v.target_lane_index = sides[int(rng.integers(len(sides)))]
        elif rng.uniform() < 0.1:  # already targeting the next road
            route = list(v.route or [])
            v.target_lane_index = network.next_lane(v.lane_index, route, v.position)
        v.target_speed = float(rng.uniform(0.0, 20.0))
        v.action = {
            "steering": float(rng.uniform(-0.5, 0.5)),
            "acceleration": float(rng.uniform(-5.0, 5.0)),
        }
        if isinstance(v, IDMVehicle):
            v.timer = float(rng.uniform(0.0, 1.5))
        else:  # drifting toward or away from its lane's centre: lane change in progress or not
            v.heading += float(rng.normal(0.0, 0.08))
            v.command(*random_command(rng))
        if rng.uniform() < 0.2:  # yielding since an earlier call
            v.is_yielding, v.yield_timer, v.color = True, int(rng.integers(0, 4)), None
            v.target_speed = 0.0
        elif rng.uniform() < 0.1:  # yielded once, released
            v.is_yielding, v.yield_timer = False, int(rng.integers(0, 4))
        if rng.uniform() < 0.06:
            v.crashed = True
        if rng.uniform() < 0.06:  # a pending impact (on a crashed vehicle too)
            v.impact = rng.normal(0.0, 0.3, 2)
    for _ in range(seed % 4):  # vehicles that left: worlds of different vehicle counts
        vehicles.pop(int(rng.integers(len(vehicles))))
    road.vehicles = vehicles
    road.steps = int(rng.integers(0, 2 * rg.regulation_period(DT_S)))
    assert not road.objects
    return road


def memoized_step(road: RegulatedRoad) -> None:
    """``road.act(); road.step(dt)``, with each vehicle's (pure) prediction memoized during
    ``enforce_road_rules`` (highway-env recomputes it for every pair)."""
    road.act()

    def enforce_road_rules() -> None:
        for v in road.vehicles:
            memo = v.predict_trajectory_constant_speed(rg.PREDICTION_TIMES_S)

            def predict(times: np.ndarray, _memo: tuple = memo) -> tuple:
                assert np.array_equal(times, rg.PREDICTION_TIMES_S)
                return _memo

            v.predict_trajectory_constant_speed = predict
        try:
            RegulatedRoad.enforce_road_rules(road)
        finally:
            for v in road.vehicles:
                del v.predict_trajectory_constant_speed

    road.enforce_road_rules = enforce_road_rules
    try:
        road.step(DT_S)
    finally:
        del road.enforce_road_rules


@dataclass
class Trajectory:
    """A perturbed road read as one world, and highway-env's three steps of it."""

    name: str
    start: GraphState
    """The road before the steps (slot = list position)."""
    commands: list[list[Command]]
    """The agents' commands given before each step."""
    states: list[GraphState]
    """The road after each step, read by ``load_road``."""
    regulated: list[bool]
    """Whether each step ran ``enforce_road_rules``."""

    @property
    def count(self) -> int:
        return int(self.start.alive[0].sum())


def new_state(name: str, slots: int, worlds: int = 1) -> GraphState:
    return GraphState.empty(worlds, slots, route_size(name), route_size(name))


@functools.cache
def trajectory(name: str, seed: int) -> Trajectory:
    road = perturbed_road(name, seed)
    arrays = arrays_of(name)
    n = len(road.vehicles)
    start = new_state(name, n)
    load_road(start, 0, road, arrays)
    rng = np.random.default_rng(1000 + seed)
    commands, states, regulated = [], [], []
    for _ in range(STEPS):
        given = []
        for k, v in enumerate(road.vehicles):
            if isinstance(v, AgentVehicle) and rng.uniform() < 0.5:
                command = random_command(rng)
                v.command(*command)
                given.append((k, *command))
        commands.append(given)
        regulated.append(rg.regulation_due(road.steps + 1, DT_S))
        memoized_step(road)
        state = new_state(name, n)
        load_road(state, 0, road, arrays)
        states.append(state)
    return Trajectory(name, start, commands, states, regulated)


def scramble(state: GraphState, b: int, rng: np.random.Generator) -> None:
    """Shuffle world ``b``'s slots (list order kept, spaced out) and fill the dead slots with
    ghosts: stale copies of live vehicles, ``alive`` False."""
    n = state.shape[1]
    live = np.flatnonzero(state.alive[b])
    perm = rng.permutation(n)  # old slot k goes to slot perm[k]
    for f in fields(state):
        if f.name == "regulation_steps":
            continue
        arr = getattr(state, f.name)
        arr[b, perm] = arr[b].copy()
    order = state.order[b]
    order[perm[live]] = 3 * state.order[b, perm[live]] + 7
    for k in np.flatnonzero(~state.alive[b]):
        source = perm[live[int(rng.integers(live.size))]]
        for f in fields(state):
            if f.name != "regulation_steps":
                getattr(state, f.name)[b, k] = getattr(state, f.name)[b, source]
        state.alive[b, k], state.order[b, k] = False, -1


def world_of(name: str, seeds: tuple[int, ...], shuffle: bool = True) -> GraphWorld:
    """A world per seed, read from each trajectory's start (slots shuffled)."""
    slots = max(trajectory(name, s).count for s in seeds) + GHOSTS
    world = GraphWorld(
        network_scenario(name).network, len(seeds), slots, route_size(name), DT_S,
        lanes=arrays_of(name),
    )  # fmt: skip
    for b, seed in enumerate(seeds):
        start = trajectory(name, seed).start
        count = start.shape[1]
        for f in fields(start):
            src, dst = getattr(start, f.name), getattr(world.state, f.name)
            if f.name == "regulation_steps":
                dst[b] = src[0]
            else:
                dst[b, :count] = src[0]
        if shuffle:
            scramble(world.state, b, np.random.default_rng(2000 + seed))
    return world


def closest_lane_tie(name: str, ref: GraphState, k: int, code: int) -> bool:
    """Whether highway-env's own ``distance_with_heading`` of lane ``code`` ties within TOL
    with that of the lane it chose for vehicle ``k`` of ``ref``."""
    lanes = network_scenario(name).network.lanes_list()
    position = np.array([ref.x[0, k], ref.y[0, k]])
    heading = float(ref.heading[0, k])
    chosen = lanes[int(ref.lane[0, k])].distance_with_heading(position, heading)
    other = lanes[code].distance_with_heading(position, heading)
    return bool(abs(other - chosen) <= TOL)


def compare(
    world: GraphWorld, b: int, ref: GraphState, before: GraphState, name: str
) -> tuple[list[str], int]:
    """Mismatches between world ``b`` and the reference ``ref`` (one world, slot = list
    position), and the number of tolerated closest-lane ties (resynchronised to highway-env's
    lane). ``before``: the world's state before the step (list positions, heads, dead slots)."""
    state = world.state
    bad: list[str] = []
    listed = state.listed(b)
    n = int(ref.alive[0].sum())
    if listed.size != n:
        return [f"{listed.size} live vehicles, highway-env {n}"], 0
    ties = 0
    for f in fields(state):
        name_ = f.name
        ours, theirs = getattr(state, name_), getattr(ref, name_)
        if name_ == "regulation_steps":
            if ours[b] != theirs[0]:
                bad.append(f"regulation_steps {ours[b]} != {theirs[0]}")
            continue
        if name_ in ROUTE_FIELDS or name_ == "order":
            continue
        mine, want = ours[b, listed], theirs[0, :n]
        if name_ == "lane":
            for k in np.flatnonzero(mine != want):
                if closest_lane_tie(name, ref, int(k), int(mine[k])):
                    ties += 1
                    state.lane[b, listed[k]] = want[k]
                else:
                    bad.append(f"lane of vehicle {k}: {mine[k]} != {want[k]}")
            continue
        if mine.dtype == np.float64:
            diff = np.abs(mine - want)
            for k in np.unique(np.argwhere(~(diff <= TOL))[:, 0]):
                bad.append(f"{name_} of vehicle {k}: {mine[k]} != {want[k]}")
        else:
            for k in np.unique(np.argwhere(mine != want)[:, 0]):
                bad.append(f"{name_} of vehicle {k}: {mine[k]} != {want[k]}")
    if not np.array_equal(state.order[b, listed], before.order[b, listed]):
        bad.append("list positions changed")
    for q, k in enumerate(listed):  # what remains of each route; heads advance by the pops
        head, length = state.route_head[b, k], state.route_length[b, k]
        rest = state.route_roads[b, k, head:length], state.route_ids[b, k, head:length]
        left = int(ref.route_length[0, q])
        want_rest = ref.route_roads[0, q, :left], ref.route_ids[0, q, :left]
        popped = before.route_length[b, k] - before.route_head[b, k] - left
        if not (
            np.array_equal(rest[0], want_rest[0])
            and np.array_equal(rest[1], want_rest[1])
            and head == before.route_head[b, k] + popped
            and length == before.route_length[b, k]
            and np.array_equal(state.route_roads[b, k], before.route_roads[b, k])
        ):
            bad.append(f"route of vehicle {q}")
    dead = ~before.alive[b]
    for f in fields(state):
        if f.name != "regulation_steps":
            if not np.array_equal(
                getattr(state, f.name)[b, dead], getattr(before, f.name)[b, dead]
            ):
                bad.append(f"dead slots' {f.name} changed")
    return bad, ties


def give_commands(world: GraphWorld, b: int, commands: list[Command]) -> None:
    listed = world.state.listed(b)
    for k, maneuver, offset, acceleration in commands:
        world.command(b, int(listed[k]), maneuver, offset, acceleration)


def run(name: str, seeds: tuple[int, ...], shuffle: bool = True) -> tuple[list[str], int]:
    """Step a world per seed three times beside highway-env: every mismatch, and the ties."""
    world = world_of(name, seeds, shuffle)
    trajectories = [trajectory(name, s) for s in seeds]
    bad: list[str] = []
    ties = 0
    for step in range(STEPS):
        for b, tr in enumerate(trajectories):
            give_commands(world, b, tr.commands[step])
        before = world.state.copy()
        due = world.step()
        for b, tr in enumerate(trajectories):
            if bool(due[b]) != tr.regulated[step]:
                bad.append(f"world {b} step {step}: regulation {due[b]}")
            found, tied = compare(world, b, tr.states[step], before, name)
            bad.extend(f"seed {seeds[b]} step {step}: {m}" for m in found)
            ties += tied
    return bad, ties


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", NAMES)
def test_graph_world_steps_as_the_regulated_road(name: str, seed: int) -> None:
    bad, ties = run(name, (seed,))
    assert not bad, bad[:10]
    assert ties <= 2


@pytest.mark.parametrize("name", NAMES)
def test_several_worlds_step_at_once(name: str) -> None:
    """B = 3 worlds of one network (different vehicle counts, shuffled slots) in one step."""
    seeds = (3, 10, 17)
    assert len({trajectory(name, s).count for s in seeds}) == len(seeds)
    bad, _ = run(name, seeds)
    assert not bad, bad[:10]


def test_the_cases_cover_the_rules() -> None:
    """The states exercise what the comparison is about: regulation calls that change who
    yields, crashes and impacts arising in the steps, lane changes started, routes consumed,
    vehicles on curves, agents' lane changes, and reused slots."""
    seen = dict.fromkeys(
        ("regulated", "yield", "crash", "impact", "pop", "curve", "lane change", "agent change"),
        0,
    )
    for name in NAMES:
        arrays = arrays_of(name)
        circular = {i for i, lane in enumerate(network_scenario(name).network.lanes_list())
                    if isinstance(lane, CircularLane)}  # fmt: skip
        for seed in SEEDS:
            tr = trajectory(name, seed)
            before = tr.start
            for step, after in enumerate(tr.states):
                n = tr.count
                seen["regulated"] += tr.regulated[step]
                seen["yield"] += tr.regulated[step] and bool(
                    (after.is_yielding[0, :n] != before.is_yielding[0, :n]).any()
                )
                seen["crash"] += int((after.crashed[0] & ~before.crashed[0]).sum())
                seen["impact"] += int((after.has_impact[0]).sum())
                seen["pop"] += int((after.route_length[0] < before.route_length[0]).sum())
                seen["curve"] += sum(int(c) in circular for c in after.lane[0, :n])
                changing = after.target_lane[0, :n] != before.target_lane[0, :n]
                same_road = (
                    arrays.lane_road[after.target_lane[0, :n]]
                    == arrays.lane_road[before.target_lane[0, :n]]
                )
                seen["lane change"] += int((changing & same_road).sum())
                seen["agent change"] += int((changing & same_road & after.is_agent[0, :n]).sum())
                before = after
    assert min(seen.values()) > 0, seen


def test_no_regulation_fails_the_comparison(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world that never enforces the road rules disagrees with highway-env."""
    monkeypatch.setattr(GraphWorld, "regulation_due", lambda self: np.zeros(self.num_worlds, bool))
    failed = sum(bool(run(name, (seed,))[0]) for name in NAMES for seed in range(5))
    assert failed > 0


def test_slot_order_instead_of_list_order_fails_the_comparison(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Acting, searching neighbours and testing collisions in slot order, on worlds whose slots
    were reused, disagrees with highway-env (the same worlds unshuffled agree)."""
    monkeypatch.setattr(gw, "list_permutation", lambda state: None)
    cases = [(name, seed) for name in NAMES for seed in range(8)]
    failed = sum(bool(run(name, (seed,))[0]) for name, seed in cases)
    assert failed > 0
    assert not any(run(name, (seed,), shuffle=False)[0] for name, seed in cases[:4])


def test_command_clips_like_agent_vehicle_and_refuses_other_slots() -> None:
    road = perturbed_road("merge", 0)
    world = GraphWorld(network_scenario("merge").network, 2, 60, route_size("merge"), DT_S)
    world.load(1, road)
    assert len(world.view(1).vehicles) == len(road.vehicles) and not world.state.alive[0].any()
    world.state.alive[1, :3] = False  # vehicles that left
    state = world.state
    agent = int(np.flatnonzero(state.alive[1] & state.is_agent[1])[0])
    npc = int(np.flatnonzero(state.alive[1] & ~state.is_agent[1])[0])
    reference = AgentVehicle(None, np.zeros(2), 0.0, 0.0)
    for command in ((0, 0.9, -9.0), (2, -0.9, 9.0), (1, 0.1, 1.5)):
        world.command(1, agent, *command)
        reference.command(*command)
        assert state.maneuver[1, agent] == reference.maneuver
        assert state.steering_offset[1, agent] == reference.steering_offset_rad
        assert state.acceleration_command[1, agent] == reference.acceleration_mps2
    with pytest.raises(ValueError, match="no live agent"):
        world.command(1, npc, 0, 0.0, 0.0)
    with pytest.raises(ValueError, match="no live agent"):
        world.command(1, 0, 0, 0.0, 0.0)
    with pytest.raises(ValueError, match="regulation period"):
        GraphWorld(network_scenario("merge").network, 1, 4, 4, 0.6)
