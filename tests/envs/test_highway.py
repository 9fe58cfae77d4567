"""Behaviour of the highway scenario: density, action semantics, termination, rendering."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.envs import parallel_env
from socialrow.envs.vehicles import MANEUVER_KEEP, MANEUVER_LEFT, MANEUVER_RIGHT


def keep(accel: float = 0.0) -> dict:
    return {"maneuver": MANEUVER_KEEP, "control": np.array([0.0, accel], np.float32)}


@pytest.mark.parametrize(
    ("density", "expected"), [("low", 24), ("medium", 40), ("high", 60), (80, 32)]
)
def test_vehicle_count_follows_density_and_is_kept(density: object, expected: int) -> None:
    env = parallel_env(density=density, n_agents=2, seed=0, duration_s=30.0, engine="highway-env")
    env.reset(seed=0)
    assert len(env.road.vehicles) == expected  # 400 m stretch: veh/km × 0.4
    for _ in range(150):
        env.step(dict.fromkeys(env.agents, keep()))
        if not env.agents:
            break
        xs = np.array([v.position[0] for v in env.road.vehicles])
        centre = np.mean([env._agent_vehicle[a].position[0] for a in env.agents])
        # recycling keeps (almost) everything inside the stretch around the agents
        assert np.mean(np.abs(xs - centre) <= 200.0 + 30.0) > 0.95
    assert len(env.road.vehicles) == expected - (2 - len(env.agents))


def test_left_maneuver_moves_to_the_left_lane_and_keep_completes_it() -> None:
    env = parallel_env(density="low", n_agents=1, seed=4, duration_s=20.0, lanes_count=4)
    _, infos = env.reset(seed=4)
    start_lane = infos["vehicle_0"]["lane_index"]
    if start_lane == 0:  # pick the direction that exists
        first, expected = MANEUVER_RIGHT, 1
    else:
        first, expected = MANEUVER_LEFT, start_lane - 1
    _, _, _, _, infos = env.step({"vehicle_0": {"maneuver": first, "control": np.zeros(2)}})
    assert infos["vehicle_0"]["target_lane_index"] == expected
    for _ in range(40):  # 4 s of "keep": the change completes, no further change
        _, _, _, _, infos = env.step({"vehicle_0": keep()})
        if not env.agents:
            break
    assert infos["vehicle_0"]["lane_index"] == expected
    assert env.episode_metrics == {} or env.episode_metrics["vehicle_0"].lane_changes == 1


def test_acceleration_command_is_applied() -> None:
    env = parallel_env(density="low", n_agents=1, seed=2, duration_s=5.0)
    _, infos = env.reset(seed=2)
    v0 = infos["vehicle_0"]["speed_mps"]
    _, _, _, _, infos = env.step({"vehicle_0": keep(-2.0)})
    assert infos["vehicle_0"]["speed_mps"] == pytest.approx(v0 - 0.2, abs=1e-9)  # 0.1 s × 2 m/s²


def test_offroad_terminates_and_dead_agents_leave() -> None:
    env = parallel_env(density=30, n_agents=2, seed=5, duration_s=20.0, lanes_count=1)
    env.reset(seed=5)
    steer_out = {"maneuver": MANEUVER_KEEP, "control": np.array([-0.5, 0.0], np.float32)}
    done_agent = None
    for _ in range(100):
        # vehicle_0 heads 0.5 rad off its one lane: it settles 4 m aside, off the road
        actions = {a: (steer_out if a == "vehicle_0" else keep()) for a in env.agents}
        actions["vehicle_9"] = keep()  # an unknown agent's action is ignored, not fatal
        _, _, term, trunc, infos = env.step(actions)
        if "vehicle_0" in term and (term["vehicle_0"] or trunc["vehicle_0"]):
            done_agent = infos["vehicle_0"]
            break
    assert done_agent is not None
    assert done_agent["offroad"] or done_agent["crashed"]
    assert "vehicle_0" not in env.agents
    assert "vehicle_0" in env.episode_metrics
    # actions still sent for the finished agent are ignored
    env.step({"vehicle_0": steer_out, **{a: keep() for a in env.agents}})


def test_bad_action_gets_a_clear_error() -> None:
    env = parallel_env(density="low", n_agents=1, seed=0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="maneuver for vehicle_0"):
        env.step({"vehicle_0": {"maneuver": 5, "control": np.zeros(2)}})
    with pytest.raises(ValueError, match="control for vehicle_0 must be finite"):
        env.step({"vehicle_0": {"maneuver": 1, "control": np.array([np.nan, 0.0])}})


def test_infos_carry_live_metrics_with_fixed_keys() -> None:
    from socialrow.envs.highway import INFO_KEYS

    env = parallel_env(density="high", n_agents=3, seed=0, duration_s=5.0)
    env.reset(seed=0)
    for _ in range(20):
        _, _, _, _, step_infos = env.step(dict.fromkeys(env.agents, keep(1.0)))
        for info in step_infos.values():
            assert tuple(info) == INFO_KEYS
            assert np.asarray(info["arow_box"]).shape == (4, 2)
            assert info["arow_length_m"] >= 0
            assert info["thw_s"] > 0


def test_rgb_frames_show_road_vehicles_and_boxes() -> None:
    env = parallel_env(density="medium", n_agents=2, seed=0, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, keep()))
    frame = env.render()
    assert frame is not None and frame.dtype == np.uint8 and frame.ndim == 3
    assert frame.std() > 10  # not a blank frame
    # agents' boxes: orange blended over the grey road, e.g. (191, 123, 41)
    orange = (
        (frame[..., 0] > 170) & (frame[..., 1] > 90) & (frame[..., 1] < 160) & (frame[..., 2] < 80)
    )
    green = (frame[..., 1] > 150) & (frame[..., 0] < 120) & (frame[..., 2] < 80)
    assert orange.sum() > 50, "the agents' A_ROW boxes are drawn"
    assert green.sum() > 50, "the agents are drawn"
    env.close()


def test_same_seed_same_episode_and_other_seed_differs() -> None:
    def run(seed: int) -> list[float]:
        env = parallel_env(density="medium", n_agents=2, duration_s=3.0)
        env.reset(seed=seed)
        out = []
        while env.agents:
            _, rewards, *_ = env.step(dict.fromkeys(env.agents, keep(0.5)))
            out.extend(rewards.values())
        return out

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_zero_heading_offset_steers_exactly_like_highway_env() -> None:
    env = parallel_env(density="medium", n_agents=1, seed=1, engine="highway-env")
    env.reset(seed=1)
    vehicle = env._agent_vehicle["vehicle_0"]
    for lane_id in range(4):
        target = ("0", "1", lane_id)
        assert vehicle.offset_steering_control(target, 0.0) == vehicle.steering_control(target)


def test_the_reference_engine_runs_on_highway_envs_own_road() -> None:
    """The highway-env engine's highway is a plain, unmodified ``highway_env`` ``Road``; the
    retired ``fast_road`` option is an unknown option now."""
    from highway_env.road.road import Road

    env = parallel_env(density="medium", n_agents=2, seed=0, engine="highway-env")
    env.reset(seed=0)
    assert type(env.road) is Road
    with pytest.raises(TypeError, match="fast_road"):
        parallel_env(fast_road=True)
