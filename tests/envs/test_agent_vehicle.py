"""The controlled vehicle's action semantics: committed lane changes, no reversing.

Each test drives one ``AgentVehicle`` alone on a straight 4-lane highway-env road (no traffic),
so the outcome depends on the action semantics only.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest
from highway_env.road.road import Road, RoadNetwork

from socialrow.envs import parallel_env
from socialrow.envs.vehicles import (
    MANEUVER_KEEP,
    MANEUVER_LEFT,
    MANEUVER_RIGHT,
    AgentVehicle,
)

DT_S = 0.1
LANE_WIDTH_M = 4.0


def drive(
    maneuver: Callable[[int], int],
    steps: int,
    speed_mps: float = 15.0,
    acceleration_mps2: float = 0.0,
    lane: int = 1,
) -> dict[str, np.ndarray]:
    """Drive one vehicle for ``steps`` 0.1 s steps; per-step lane, target, y, yaw rate, speed."""
    network = RoadNetwork.straight_road_network(4, length=1e5)
    road = Road(network=network, np_random=np.random.RandomState(0))
    start = network.get_lane(("0", "1", lane))
    vehicle = AgentVehicle(road, start.position(100.0, 0.0), start.heading_at(0.0), speed_mps)
    road.vehicles.append(vehicle)
    out: dict[str, list[float]] = {k: [] for k in ("lane", "target", "y", "yaw", "speed")}
    for t in range(steps):
        vehicle.command(maneuver(t), 0.0, acceleration_mps2)
        heading = vehicle.heading
        road.act()
        road.step(DT_S)
        out["lane"].append(vehicle.lane_index[2])
        out["target"].append(vehicle.target_lane_index[2])
        out["y"].append(float(vehicle.position[1]))
        out["yaw"].append((vehicle.heading - heading) / DT_S)
        out["speed"].append(vehicle.speed)
    return {k: np.asarray(v) for k, v in out.items()}


def alternate(t: int) -> int:
    return MANEUVER_LEFT if t % 2 == 0 else MANEUVER_RIGHT


def left_once(t: int) -> int:
    return MANEUVER_LEFT if t == 0 else MANEUVER_KEEP


def test_alternating_left_right_makes_one_clean_lane_change() -> None:
    """Left, right, left, … at 10 Hz for 2 s: exactly one lane over, like a single change."""
    alternating = drive(alternate, 20)
    single = drive(left_once, 20)
    assert set(alternating["target"].tolist()) == {0}  # the first request, never lane 2
    assert alternating["lane"][-1] == 0
    np.testing.assert_allclose(alternating["y"], single["y"])  # the rights were all ignored
    # no bang-bang steering: the yaw rate never exceeds that of one ordinary lane change
    assert np.abs(alternating["yaw"]).max() <= np.abs(single["yaw"]).max() + 1e-9
    assert np.abs(alternating["yaw"]).mean() < 0.5  # one change in 2 s: 0.31; weaving: > 3


def test_alternating_for_long_completes_every_change() -> None:
    """Held for 8 s, alternation changes lanes only as fast as whole maneuvers allow."""
    run = drive(alternate, 80)
    y_lanes = run["y"] / LANE_WIDTH_M
    changes = np.flatnonzero(np.diff(run["lane"]) != 0)
    assert 1 <= len(changes) <= 5  # ≥ 1.6 s per change; the old semantics never left lane 1
    assert np.all(np.abs(np.diff(run["lane"])) <= 1)
    # every change is a whole one: between two changes the vehicle reaches the lane's centre
    for before, after in itertools.pairwise(changes):
        centre = run["lane"][before + 1]
        assert np.min(np.abs(y_lanes[before + 1 : after + 1] - centre)) < 0.1
    assert np.abs(run["yaw"]).max() <= 1.05 * np.abs(drive(left_once, 80)["yaw"]).max()


def test_request_during_a_change_is_ignored_and_a_later_one_accepted() -> None:
    """A right request mid-change is dropped; after the change completes a new one starts."""
    mid = drive(lambda t: MANEUVER_LEFT if t == 0 else MANEUVER_RIGHT if t == 8 else 1, 40)
    assert mid["target"][8] == 0 and mid["lane"][-1] == 0
    later = drive(lambda t: MANEUVER_LEFT if t == 0 else MANEUVER_RIGHT if t == 35 else 1, 70)
    assert later["target"][34] == 0 and later["target"][35] == 1 and later["lane"][-1] == 1


@pytest.mark.parametrize("speed_mps", [15.0, 2.0, 0.3])
def test_full_braking_stops_without_reversing(speed_mps: float) -> None:
    run = drive(lambda t: MANEUVER_KEEP, 50, speed_mps=speed_mps, acceleration_mps2=-5.0)
    assert np.all(run["speed"] >= 0.0)
    assert run["speed"][-1] == 0.0
    assert np.all(np.diff(run["speed"]) >= -5.0 * DT_S - 1e-12)  # never harder than commanded
    assert np.abs(np.diff(run["y"])).max() < 1e-9  # it stays in its lane while stopping


def test_speed_stays_non_negative_in_the_env() -> None:
    """Full braking for 5 s among traffic: speed 0, not negative, and the agent stays put."""
    env = parallel_env(density="low", n_agents=1, seed=3, duration_s=6.0)
    env.reset(seed=3)
    action = {"maneuver": MANEUVER_KEEP, "control": np.array([0.0, -5.0], np.float32)}
    speeds = []
    infos: dict = {}
    for _ in range(50):
        _, _, _, _, infos = env.step({"vehicle_0": action})
        speeds.append(infos["vehicle_0"]["speed_mps"])
        if not env.agents:
            break
    assert min(speeds) >= 0.0
    if not infos["vehicle_0"]["crashed"]:
        assert speeds[-1] == 0.0


def test_agent_vehicle_min_speed_is_zero() -> None:
    assert AgentVehicle.MIN_SPEED == 0.0
