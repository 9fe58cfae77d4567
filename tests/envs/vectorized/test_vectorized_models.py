"""The vectorized engine against highway-env's own objects on random states (to 1e-9).

Each case draws a random road — vehicles in random lanes with lateral offsets, headings, speeds
(some near 0, some above the speed limit), target lanes (lane changes in progress), target
speeds, IDM exponents, MOBIL timers, a few crashed vehicles and socialrow agents with random
commands — and builds it twice: as highway-env ``IDMVehicle`` / ``AgentVehicle`` objects on a
``Road`` and as a one-world :class:`WorldState`. The IDM accelerations, MOBIL verdicts, the
neighbour search, one ``Road.act()`` and one ``Road.step(dt)`` (controller, bicycle model,
timers, collisions, lanes) must agree to 1e-9 — on the default road (4 lanes of 4 m) and on a
narrower one (3 lanes of 3.5 m), where the kernels must take the lane geometry from the config.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.vectorized import idm, kinematics
from socialrow.envs.vectorized.world import BatchedWorld, make_network
from socialrow.envs.vehicles import AgentVehicle

TOL = 1e-9
SEEDS = range(25)
NARROW: dict[str, Any] = {"lanes_count": 3, "lane_width_m": 3.5}
"""A road other than the default: 3 lanes of 3.5 m."""
CASES: list[tuple[int, dict[str, Any]]] = [(seed, {}) for seed in SEEDS] + [
    (seed, NARROW) for seed in range(10)
]
"""(seed, road options): every seed on the default road, ten on the narrow one."""


def random_road(
    seed: int, n: int = 40, n_agents: int = 3, road_options: dict | None = None
) -> tuple[Road, BatchedWorld]:
    """A random road as highway-env objects and as a one-world BatchedWorld."""
    rng = np.random.default_rng(seed)
    config = EnvConfig(n_agents=n_agents, density_veh_km=1000.0 * n / 400.0, **(road_options or {}))
    lanes, width = config.lanes_count, config.lane_width_m
    road = Road(network=make_network(config), np_random=np.random.RandomState(seed))
    world = BatchedWorld(config, 1)
    s = world.state
    agent_slots = rng.choice(n, n_agents, replace=False)
    span = rng.uniform(120.0, 400.0)  # dense or sparse
    for k in range(n):
        lane = int(rng.integers(lanes))
        x = float(rng.uniform(200.0, 200.0 + span))
        y = lane * width + float(rng.normal(0.0, 0.7))
        heading = float(rng.normal(0.0, 0.08))
        speed = float(rng.choice([rng.uniform(0.0, 1.5), rng.uniform(5.0, 25.0), 41.0]))
        target = int(np.clip(lane + rng.choice([0, 0, 0, -1, 1]), 0, lanes - 1))
        if k in agent_slots:
            v = AgentVehicle(road, [x, y], heading, speed)
            v.target_lane_index = ("0", "1", target)
            v.command(int(rng.integers(3)), rng.uniform(-0.5, 0.5), rng.uniform(-5, 5))
            s.target_speed[0, k] = v.target_speed
        else:
            v = IDMVehicle(
                road,
                [x, y],
                heading,
                speed,
                target_lane_index=("0", "1", target),
                target_speed=float(rng.uniform(5.0, 30.0)),
            )
            v.DELTA = float(rng.uniform(*IDMVehicle.DELTA_RANGE))
            v.timer = float(rng.uniform(0.0, 1.5))
            s.target_speed[0, k] = v.target_speed
            s.delta[0, k], s.timer[0, k] = v.DELTA, v.timer
        if rng.uniform() < 0.05:
            v.crashed = True
        road.vehicles.append(v)
        s.x[0, k], s.y[0, k], s.heading[0, k], s.speed[0, k] = x, y, heading, speed
        s.lane[0, k], s.target_lane[0, k] = v.lane_index[2], target
        s.crashed[0, k], s.is_agent[0, k] = v.crashed, k in agent_slots
    s.alive[0] = True
    world.agent_slots[0] = sorted(agent_slots)
    for i, k in enumerate(world.agent_slots[0].tolist()):
        v = road.vehicles[k]
        world.maneuver[0, i] = v.maneuver
        world.steering_offset_rad[0, i] = v.steering_offset_rad
        world.acceleration_mps2[0, i] = v.acceleration_mps2
    return road, world


def world_arrays(road: Road) -> np.ndarray:
    """x, y, heading, speed, lane, target lane, crashed of every vehicle: (N, 7)."""
    return np.array(
        [
            (*v.position, v.heading, v.speed, v.lane_index[2], v.target_lane_index[2], v.crashed)
            for v in road.vehicles
        ],
        dtype=np.float64,
    )


def state_arrays(world: BatchedWorld) -> np.ndarray:
    s = world.state
    columns = (s.x, s.y, s.heading, s.speed, s.lane, s.target_lane, s.crashed)
    return np.stack([np.asarray(c[0], dtype=np.float64) for c in columns], axis=1)


@pytest.mark.parametrize(("seed", "road_options"), CASES)
def test_neighbours_match_road_neighbour_vehicles(seed: int, road_options: dict) -> None:
    road, world = random_road(seed, road_options=road_options)
    front, rear = world.neighbours()
    index = {id(v): k for k, v in enumerate(road.vehicles)}
    for k, v in enumerate(road.vehicles):
        for lane in range(world.lanes_count):
            f, r = road.neighbour_vehicles(v, ("0", "1", lane))
            assert front[0, k, lane] == (index[id(f)] if f is not None else -1)
            assert rear[0, k, lane] == (index[id(r)] if r is not None else -1)


@pytest.mark.parametrize(("seed", "road_options"), CASES)
def test_idm_acceleration_matches_idm_vehicle(seed: int, road_options: dict) -> None:
    road, world = random_road(seed, road_options=road_options)
    mine = world.idm()[0]
    for k, v in enumerate(road.vehicles):
        if not isinstance(v, IDMVehicle):
            continue
        front, rear = road.neighbour_vehicles(v, v.lane_index)
        expected = v.acceleration(ego_vehicle=v, front_vehicle=front, rear_vehicle=rear)
        assert abs(mine[k] - expected) <= TOL * max(1.0, abs(expected))


@pytest.mark.parametrize(("seed", "road_options"), CASES)
def test_mobil_verdicts_match_idm_vehicle(seed: int, road_options: dict) -> None:
    road, world = random_road(seed, road_options=road_options)
    decisions = 0
    for side in (-1, 1):
        mine = world.mobil(side)[0]
        for k, v in enumerate(road.vehicles):
            lane = v.lane_index[2] + side
            if not isinstance(v, IDMVehicle) or not 0 <= lane < world.lanes_count:
                continue
            expected = v.mobil(("0", "1", lane))
            assert bool(mine[k]) == expected, (side, k)
            decisions += expected
    assert decisions > 0  # the cases exercise accepted lane changes too


def test_idm_formula_against_a_hand_value() -> None:
    # free road at half the target speed: a = a_c (1 - 0.5^δ); a leader 30 m ahead at the same
    # speed: minus a_c (d*/d)² with d* = d0 + v T (no closing speed)
    world = BatchedWorld(EnvConfig(n_agents=1), 1)
    s = world.state
    s.alive[0, :2] = True
    s.x[0, :2], s.y[0, :2] = (100.0, 130.0), (4.0, 8.0)
    s.lane[0, :2] = s.target_lane[0, :2] = (1, 2)
    s.speed[0, :2], s.target_speed[0, :2], s.delta[0, :2] = 10.0, 20.0, 4.0
    assert world.idm()[0, 0] == pytest.approx(idm.COMFORT_ACC_MAX * (1 - 0.5**4), abs=1e-12)
    d_star = idm.DISTANCE_WANTED + 10.0 * idm.TIME_WANTED
    behind = idm.COMFORT_ACC_MAX * (1 - 0.5**4 - (d_star / 30.0) ** 2)
    lanes = s.lane.copy()
    lanes[0, 0] = 2  # its acceleration behind the leader in lane 2
    assert world.idm(lanes)[0, 0] == pytest.approx(behind, abs=1e-12)
    assert idm.DISTANCE_WANTED == IDMVehicle.DISTANCE_WANTED == 10.0
    assert idm.TIME_WANTED == 1.5 and idm.POLITENESS == 0.0 and idm.LANE_CHANGE_DELAY == 1.0


@pytest.mark.parametrize(("seed", "road_options"), CASES)
def test_one_act_and_step_match_road(seed: int, road_options: dict) -> None:
    road, world = random_road(seed, road_options=road_options)
    dt = world.config.dt_s
    for _ in range(3):  # three consecutive steps: decisions, impacts, timers carry over
        road.act()
        road.step(dt)
        world.act()
        world.physics_step()
        expected, got = world_arrays(road), state_arrays(world)
        np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
        timers = [v.timer for v in road.vehicles if isinstance(v, IDMVehicle)]
        np.testing.assert_allclose(world.state.timer[0, ~world.state.is_agent[0]], timers, atol=TOL)
        impacts = np.array([np.zeros(2) if v.impact is None else v.impact for v in road.vehicles])
        np.testing.assert_allclose(
            world.state.impact[0] * world.state.has_impact[0][:, None], impacts, atol=TOL
        )


def test_random_steps_exercise_lane_changes_and_collisions() -> None:
    changes = crashes = 0
    for seed in SEEDS:
        _, world = random_road(seed)
        before = world.state.target_lane.copy()
        crashed_before = world.state.crashed.sum()
        world.act()
        world.physics_step()
        changes += int((world.state.target_lane != before).sum())
        crashes += int(world.state.crashed.sum() - crashed_before)
    assert changes > 0 and crashes > 0


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("road_options", [{}, NARROW], ids=["default", "narrow"])
def test_controller_and_bicycle_model_match_vehicle(seed: int, road_options: dict) -> None:
    """Lone vehicles (one world each, so no neighbours) over a wide range of states: the
    controller, ``Vehicle.step`` with its action clipping and the closest lane."""
    rng = np.random.default_rng(seed)
    config = EnvConfig(**road_options)
    lanes, width = config.lanes_count, config.lane_width_m
    road = Road(network=make_network(config), np_random=np.random.RandomState(0))
    count = 50
    world = BatchedWorld(config, count)
    s = world.state
    vehicles = []
    for b in range(count):
        lane = int(rng.integers(lanes))
        v = IDMVehicle(
            road,
            [rng.uniform(0, 500), lane * width + rng.normal(0, 1)],
            rng.normal(0, 0.3),
            rng.uniform(-1, 45),
        )
        target = int(rng.integers(lanes))
        steering = kinematics.steering_control(
            np.array(v.position[1]), np.array(v.heading), np.array(v.speed), np.array(target), width
        )
        assert abs(steering - v.steering_control(("0", "1", target))) <= TOL
        command = {"steering": rng.uniform(-1, 1), "acceleration": rng.uniform(-6, 6)}
        v.act(command)  # IDMVehicle.act ignores it; store it as Vehicle.act would
        v.action = dict(command)
        v.crashed = bool(rng.uniform() < 0.2)
        s.x[b, 0], s.y[b, 0] = v.position
        s.heading[b, 0], s.speed[b, 0], s.crashed[b, 0] = v.heading, v.speed, v.crashed
        s.steering[b, 0], s.acceleration[b, 0] = command["steering"], command["acceleration"]
        s.alive[b, 0] = True
        v.step(0.1)
        vehicles.append(v)
    world.physics_step()
    expected = [(*v.position, v.heading, v.speed) for v in vehicles]
    got = np.stack([s.x[:, 0], s.y[:, 0], s.heading[:, 0], s.speed[:, 0]], axis=1)
    np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    assert s.lane[:, 0].tolist() == [v.lane_index[2] for v in vehicles]
    assert (s.timer[:, 0] == 0.1).all()  # IDMVehicle.step's timer


def test_world_refuses_to_drive_past_the_end_of_the_road() -> None:
    _, world = random_road(0)
    world.state.x[0, 0] = 1e5 - 1.0  # within the last half vehicle length of the lane
    with pytest.raises(RuntimeError, match="end of the"):
        world.step()


def test_argsort_rows_is_the_stable_sort_on_finite_keys() -> None:
    """The fast sort keeps ties in index order and sorts the finite keys as the stable one."""
    from socialrow.envs.vectorized.neighbours import argsort_rows

    rng = np.random.default_rng(0)
    for ties in (False, True):
        keys = rng.uniform(0.0, 100.0, (6, 40))
        if ties:
            keys[:, 5:9] = keys[:, 20:24] = 7.0  # exact ties within rows
        keys[rng.uniform(size=keys.shape) < 0.2] = np.inf
        order = argsort_rows(keys)
        stable = np.argsort(keys, axis=1, kind="stable")
        finite = np.isfinite(np.take_along_axis(keys, stable, axis=1))
        assert np.array_equal(order[finite], stable[finite])
        assert np.array_equal(np.sort(order, axis=1), np.sort(stable, axis=1))


def test_the_narrow_road_cases_need_the_configured_lane_width() -> None:
    """The narrow-road cases can fail: kernels that kept the default 4 m lanes on the 3.5 m
    road (the world's width put back to 4 m) drive other trajectories than highway-env."""
    differs = 0
    for seed in range(5):
        road, world = random_road(seed, road_options=NARROW)
        world.lane_width_m = 4.0  # what a module constant of 4 m would give
        road.act()
        road.step(world.config.dt_s)
        world.act()
        world.physics_step()
        differs += not np.allclose(state_arrays(world), world_arrays(road), rtol=0, atol=TOL)
    assert differs == 5
