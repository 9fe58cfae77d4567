"""RowCompliance on highway-env's own envs: untouched env, scripted charges, per-vehicle infos."""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium
import highway_env  # noqa: F401 - registers the highway-env ids
import numpy as np
import pytest
from highway_env.envs.common.abstract import MultiAgentWrapper
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from socialrow.wrappers import ROW_INFO_KEYS, RowCompliance

SMALL: dict[str, dict[str, Any]] = {
    "highway-v0": {"vehicles_count": 8, "duration": 6},
    "highway-fast-v0": {"vehicles_count": 8, "duration": 6},
    "merge-v0": {},
    "intersection-v0": {"duration": 6, "initial_vehicle_count": 3},
    "roundabout-v0": {"duration": 6},
    "racetrack-v0": {"duration": 6, "other_vehicles": 1},
}
"""Each env id with a config small enough for a test."""

MULTI_AGENT = {
    "controlled_vehicles": 2,
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
}


def _make(env_id: str, **config: Any) -> gymnasium.Env[Any, Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # "-v0 is out of date"
        return gymnasium.make(env_id, config={**SMALL.get(env_id, {}), **config})


def _actions(env: gymnasium.Env[Any, Any], n: int) -> list[Any]:
    """A fixed action sequence for ``env``'s action space (no generator involved)."""
    space = env.action_space
    if isinstance(space, gymnasium.spaces.Discrete):
        return [(1, 3, 1, 0, 2, 1)[k % 6] % int(space.n) for k in range(n)]
    if isinstance(space, gymnasium.spaces.Tuple):
        return [
            tuple((1, 3, 0, 1)[(k + a) % 4] % int(sub.n) for a, sub in enumerate(space))
            for k in range(n)
        ]
    assert isinstance(space, gymnasium.spaces.Box)
    return [np.full(space.shape, 0.1 * math.sin(k), dtype=space.dtype) for k in range(n)]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def _run(env: gymnasium.Env[Any, Any], n: int) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = [env.reset(seed=3)[:1]]
    for action in _actions(env, n):
        obs, reward, terminated, truncated, _ = env.step(action)
        out.append((obs, reward, terminated, truncated))
        if np.any(terminated) or np.any(truncated):
            break
    return out


def _place(vehicle: Vehicle, index: tuple[str, str, int], s: float, speed: float) -> None:
    """Puts a vehicle on lane ``index`` at ``s`` [m], along the lane, at ``speed`` [m/s]."""
    lane = vehicle.road.network.get_lane(index)
    vehicle.position = lane.position(s, 0.0)
    vehicle.heading = lane.heading_at(s)
    vehicle.speed = speed
    vehicle.lane_index, vehicle.lane = index, lane
    vehicle.target_lane_index = index
    vehicle.target_speed = speed
    if hasattr(vehicle, "speed_index"):
        vehicle.speed_index = vehicle.speed_to_index(speed)


def _npc(road: Any, index: tuple[str, str, int], s: float, speed: float) -> IDMVehicle:
    """An IDM vehicle that keeps its lane."""
    lane = road.network.get_lane(index)
    v = IDMVehicle(road, lane.position(s, 0.0), lane.heading_at(s), speed, index, speed)
    v.enable_lane_change = False
    return v


# ---------------------------------------------------------------- (a) the env is untouched
@pytest.mark.parametrize("env_id", list(SMALL))
def test_observations_and_rewards_are_the_unwrapped_envs(env_id: str) -> None:
    plain = _run(_make(env_id), 6)
    wrapped_env = RowCompliance(_make(env_id))
    wrapped = _run(wrapped_env, 6)
    assert len(plain) == len(wrapped) >= 2
    for p, w in zip(plain, wrapped, strict=True):
        assert _same(p, w)
    unwrapped: Any = wrapped_env.unwrapped
    reference: Any = _make(env_id).unwrapped
    reference.reset(seed=3)
    for action in _actions(reference, len(plain) - 1):
        reference.step(action)
    assert unwrapped.np_random.bit_generator.state == reference.np_random.bit_generator.state


def test_multi_agent_observations_and_rewards_are_the_unwrapped_envs() -> None:
    for env_id in ("highway-v0", "intersection-v0"):
        plain = _run(_make(env_id, **MULTI_AGENT), 5)
        wrapped = _run(RowCompliance(_make(env_id, **MULTI_AGENT)), 5)
        assert len(plain) == len(wrapped)
        for p, w in zip(plain, wrapped, strict=True):
            assert _same(p, w)


def test_reward_weight_adds_the_row_term_to_the_reward() -> None:
    plain = _make("merge-v0", policy_frequency=5)
    env = RowCompliance(_make("merge-v0", policy_frequency=5), reward_weight=0.5)
    for e in (plain, env):
        e.reset(seed=0)
        _merge_scene(e)
    env.restart_metrics()
    r_d_total = 0.0
    for k in range(6):
        _, r_plain, *_ = plain.step(0 if k == 0 else 1)
        _, reward, *_, info = env.step(0 if k == 0 else 1)
        r_d = sum(row["r_d"] for row in info["row"])
        r_d_total += r_d
        assert reward == pytest.approx(float(r_plain) + 0.5 * r_d, abs=1e-12)
    assert r_d_total < -1.0  # the merge was charged: the test compared real terms


def test_multi_agent_tuple_rewards_get_their_own_row_term() -> None:
    # highway-env's MultiAgentWrapper turns the reward into the tuple of the agents' rewards
    config = {"duration": 5}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        plain = MultiAgentWrapper(gymnasium.make("intersection-multi-agent-v0", config=config))
        env = RowCompliance(
            MultiAgentWrapper(gymnasium.make("intersection-multi-agent-v0", config=config)),
            reward_weight=2.0,
        )
    plain.reset(seed=1)
    env.reset(seed=1)
    for action in _actions(env, 4):
        _, r_plain, *_ = plain.step(action)
        _, reward, *_, info = env.step(action)
        assert isinstance(reward, tuple) and len(reward) == len(info["row"]) == 2
        for k in range(2):
            assert reward[k] == pytest.approx(r_plain[k] + 2.0 * info["row"][k]["r_d"], abs=1e-12)


# ---------------------------------------------------------------- (b) cut-in on highway-v0
def _highway_cut_in(action: int) -> tuple[RowCompliance, Vehicle, Vehicle, dict[str, Any]]:
    env = RowCompliance(
        _make("highway-v0", vehicles_count=0, policy_frequency=5, duration=10), density_veh_km=0.0
    )
    env.reset(seed=0)
    road = env.unwrapped.road  # type: ignore[attr-defined]
    ego = env.unwrapped.vehicle  # type: ignore[attr-defined]
    _place(ego, ("0", "1", 1), 52.0, 25.0)  # lane 1, 12 m ahead of the other (in lane 0)
    other = _npc(road, ("0", "1", 0), 40.0, 25.0)
    road.vehicles = [ego, other]
    env.restart_metrics()
    info: dict[str, Any] = {}
    for k in range(10):
        *_, info = env.step(action if k == 0 else 1)  # 0 = LANE_LEFT, 1 = IDLE
    return env, ego, other, info


def test_a_cut_in_on_highway_is_charged_to_the_cutter() -> None:
    env, ego, other, info = _highway_cut_in(0)
    # the other's A_ROW is v²/(2 a_max) = 62.5 m long: the ego lands 12 m inside it
    assert ego.lane_index == ("0", "1", 0)
    row = info["row"][0]
    assert (row["row_violations"], row["row_violations_suffered"]) == (1, 0)
    assert env.tracker.counts(env.vehicle_id(other)) == {
        "committed": 0,
        "suffered": 1,
        "headway_intrusions": 0,
    }
    assert row["yield_failures"] == 1  # on one road both charges agree
    (record,) = env.priority_records
    assert record.priority_id == env.vehicle_id(other)
    assert record.yield_failure_id == env.vehicle_id(ego)
    assert row["thw_s"] is None  # the ego leads the other and has no leader of its own
    assert env.tracker.counts(env.vehicle_id(ego))["committed"] == 1


def test_keeping_the_lane_on_highway_is_charged_nothing() -> None:
    env, ego, other, info = _highway_cut_in(1)
    assert ego.lane_index == ("0", "1", 1)
    row = info["row"][0]
    assert (row["row_violations"], row["yield_failures"]) == (0, 0)
    assert env.tracker.counts(env.vehicle_id(other))["suffered"] == 0


# ---------------------------------------------------------------- (c) on-ramp of merge-v0
def _merge_scene(env: gymnasium.Env[Any, Any]) -> tuple[Vehicle, Vehicle]:
    """The ego on merge-v0's merging lane, 12 m ahead of a main-road vehicle (A_ROW 40 m)."""
    road = env.unwrapped.road  # type: ignore[attr-defined]
    ego = env.unwrapped.vehicle  # type: ignore[attr-defined]
    _place(ego, ("b", "c", 2), 20.0, 20.0)
    other = _npc(road, ("b", "c", 1), 8.0, 20.0)
    road.vehicles = [ego, other]
    return ego, other


@pytest.mark.parametrize("attribution", ["geometric", "priority"])
def test_an_aggressive_merge_is_charged_and_is_a_yield_failure(attribution: str) -> None:
    env = RowCompliance(
        _make("merge-v0", policy_frequency=5),
        attribution=attribution,  # type: ignore[arg-type]
        reward_weight=1.0,
        density_veh_km=0.0,
    )
    env.reset(seed=0)
    ego, other = _merge_scene(env)
    env.restart_metrics()
    r_d = 0.0
    for k in range(6):
        *_, info = env.step(0 if k == 0 else 1)  # LANE_LEFT into the main road, then IDLE
        r_d += info["row"][0]["r_d"]
    row = info["row"][0]
    assert ego.lane_index == ("b", "c", 1)
    assert (row["row_violations"], row["yield_failures"]) == (1, 1)
    assert env.tracker.counts(env.vehicle_id(other))["suffered"] == 1
    assert r_d < 0.0  # the ego is charged r_d under both attributions: they agree here


def test_priority_attribution_charges_the_vehicle_without_priority() -> None:
    # the main-road vehicle changes lanes into the ramp vehicle's box: geometrically the ramp
    # vehicle (which kept its lane) is inside the changer's box ... the changer yields
    env = RowCompliance(
        _make("highway-v0", vehicles_count=0, policy_frequency=5, duration=10),
        attribution="priority",
        reward_weight=1.0,
        density_veh_km=0.0,
    )
    env.reset(seed=0)
    road = env.unwrapped.road  # type: ignore[attr-defined]
    ego = env.unwrapped.vehicle  # type: ignore[attr-defined]
    _place(ego, ("0", "1", 1), 40.0, 25.0)  # the ego changes lanes behind the other
    other = _npc(road, ("0", "1", 0), 52.0, 25.0)
    road.vehicles = [ego, other]
    env.restart_metrics()
    for k in range(6):
        *_, info = env.step(0 if k == 0 else 1)
    row = info["row"][0]
    oid, eid = env.vehicle_id(other), env.vehicle_id(ego)
    # the other, kept in its lane, is entered by the ego's sweeping box: geometrically the
    # other's violation, under priority the ego's yield failure
    assert env.tracker.counts(oid)["committed"] == 1 and row["row_violations_suffered"] == 1
    assert row["row_violations"] == 0 and row["yield_failures"] == 1
    (record,) = env.priority_records
    assert (record.owner_id, record.intruder_id) == (eid, oid)
    assert (record.priority_id, record.yield_failure_id) == (oid, eid)


# ---------------------------------------------------------------- (d) intersection-v0
def test_crossing_in_front_of_the_major_road_is_charged_and_a_yield_failure() -> None:
    env = RowCompliance(
        _make("intersection-v0", policy_frequency=5, initial_vehicle_count=0, duration=10),
        attribution="priority",
        density_veh_km=0.0,
    )
    env.reset(seed=0)
    road = env.unwrapped.road  # type: ignore[attr-defined]
    ego = env.unwrapped.vehicle  # type: ignore[attr-defined]
    minor, major = ("ir0", "il2", 0), ("ir1", "il3", 0)  # south->north, west->east
    assert road.network.get_lane(minor).priority < road.network.get_lane(major).priority
    # the two straight lanes cross at (2, 2), 9 m along the minor one and 13 m along the major
    _place(ego, minor, 4.0, 9.0)  # front 2.5 m before the crossing point, 1.5 m before the band
    ego.route = [minor, ("il2", "o2", 0)]
    other = _npc(road, major, 7.5, 8.0)  # front 3 m before the crossing, A_ROW 6.4 m long
    other.route = [major, ("il3", "o3", 0)]
    road.vehicles = [ego, other]
    env.restart_metrics()
    for _ in range(3):
        *_, info = env.step(1)  # IDLE: keep 9 m/s
    row = info["row"][0]
    assert row["row_violations"] == 1
    assert row["yield_failures"] == 1
    (record,) = [r for r in env.priority_records if r.owner_id == env.vehicle_id(other)]
    assert record.intruder_id == env.vehicle_id(ego)
    assert record.priority_id == env.vehicle_id(other)


def test_pet_and_priority_of_a_constructed_intersection_crossing_by_hand() -> None:
    env = RowCompliance(
        _make(
            "intersection-v0",
            policy_frequency=5,
            initial_vehicle_count=0,
            spawn_probability=0.0,
            duration=10,
        ),
        attribution="priority",
        density_veh_km=0.0,
    )
    env.reset(seed=0)
    road = env.unwrapped.road  # type: ignore[attr-defined]
    ego = env.unwrapped.vehicle  # type: ignore[attr-defined]
    approach, minor, major = ("o0", "ir0", 0), ("ir0", "il2", 0), ("ir1", "il3", 0)
    # The straight lanes (4 m wide) cross in the square 0 <= x, y <= 4. The major-road vehicle
    # (5 m, 8 m/s, heading +x) starts at x = -3 and leaves the square when its rear passes
    # x = 4: after (4 + 2.5 + 3) / 8 = 1.1875 s. The ego (5 m, 9 m/s, heading -y) starts at
    # y = 20 on the approach and enters when its front reaches y = 4: after (20 - 2.5 - 4) / 9
    # = 1.5 s. PET = 1.5 - 1.1875 = 0.3125 s.
    length = road.network.get_lane(approach).length
    _place(ego, approach, length - 9.0, 9.0)
    ego.route = [approach, minor, ("il2", "o2", 0)]
    other = _npc(road, major, 8.0, 8.0)
    other.route = [major, ("il3", "o3", 0)]
    road.vehicles = [ego, other]
    env.restart_metrics()
    for _ in range(12):
        *_, info = env.step(1)
    row = info["row"][0]
    assert row["pet_s"] == pytest.approx(0.3125, abs=1e-9)
    assert row["min_pet_s"] == pytest.approx(0.3125, abs=1e-9)
    assert not ego.crashed and not other.crashed
    # the ego's A_ROW (8.1 m) reached the side of the passing major-road vehicle: geometrically
    # the ego's headway intrusion; the other had priority, so it is the ego's yield failure
    assert (row["row_violations"], row["headway_intrusions"], row["yield_failures"]) == (0, 1, 1)
    (record,) = env.priority_records
    assert record.kind == "headway_intrusion"
    assert (record.priority_id, record.yield_failure_id) == (
        env.vehicle_id(other),
        env.vehicle_id(ego),
    )


# ---------------------------------------------------------------- (e) multi-agent infos
@pytest.mark.parametrize("env_id", ["highway-v0", "intersection-v0"])
def test_multi_agent_configs_give_one_info_per_controlled_vehicle(env_id: str) -> None:
    env = RowCompliance(_make(env_id, **MULTI_AGENT))
    _, info = env.reset(seed=2)
    controlled = env.unwrapped.controlled_vehicles  # type: ignore[attr-defined]
    assert len(controlled) == 2 and len(info["row"]) == 2
    ids = [row["vehicle_id"] for row in info["row"]]
    assert ids == [env.vehicle_id(v) for v in controlled] and len(set(ids)) == 2
    for k, v in enumerate(controlled):
        box = info["row"][k]["arow_box"]
        # the oriented box starts at the vehicle's front bumper
        front = v.position + 0.5 * v.LENGTH * np.array([np.cos(v.heading), np.sin(v.heading)])
        assert np.isclose(np.linalg.norm(box - front, axis=1).min(), 0.5 * v.WIDTH)
    for action in _actions(env, 40):
        *_, terminated, truncated, info = env.step(action)
        if np.any(terminated) or np.any(truncated):
            break
    assert len(info["episode_metrics"]) == 2
    assert [m["vehicle_id"] for m in info["episode_metrics"]] == ids


# ---------------------------------------------------------------- (f) every env runs
@pytest.mark.parametrize("env_id", ["roundabout-v0", "racetrack-v0", "merge-v0"])
def test_infos_have_the_keys_and_finite_or_none_values(env_id: str) -> None:
    env = RowCompliance(_make(env_id))
    _, info = env.reset(seed=0)
    infos = [info]
    for action in _actions(env, 60):
        *_, terminated, truncated, info = env.step(action)
        infos.append(info)
        if terminated or truncated:
            break
    assert "episode_metrics" in infos[-1]
    for info in infos:
        for row in info["row"]:
            assert tuple(row) == ROW_INFO_KEYS
            assert row["arow_box"].shape == (4, 2) and np.isfinite(row["arow_box"]).all()
            for key in ("thw_s", "ttc_s", "pet_s", "min_pet_s"):
                assert row[key] is None or (math.isfinite(row[key]) and row[key] >= 0)
            for key in ("row_violations", "row_violations_suffered", "yield_failures"):
                assert isinstance(row[key], int) and row[key] >= 0
            assert math.isfinite(row["r_d"]) and math.isfinite(row["arow_length_m"])
    (summary,) = infos[-1]["episode_metrics"]
    assert {"yield_failures", "min_pet_s", "row_violations", "min_thw_s"} <= set(summary)


# ---------------------------------------------------------------- (g) refusals
def test_a_non_highway_env_is_refused_in_one_line() -> None:
    with pytest.raises(TypeError, match="highway-env") as err:
        RowCompliance(gymnasium.make("CartPole-v1"))
    assert "\n" not in str(err.value)


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="reward_weight"):
        RowCompliance(_make("highway-fast-v0"), reward_weight=-1.0)
    with pytest.raises(ValueError, match="attribution"):
        RowCompliance(_make("highway-fast-v0"), attribution="blame")  # type: ignore[arg-type]
