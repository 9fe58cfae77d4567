"""Rule agents: IDM against hand-computed values; the maneuver they choose."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.agents.rule_based import AggressiveAgent, IDMAgent
from socialrow.envs.observation import N_FEATURES


def observation(ego_v: float, ego_y: float, others: list[tuple[float, float, float]]) -> np.ndarray:
    """Ego plus (dx, dy, vx) rows."""
    obs = np.zeros((9, N_FEATURES), np.float32)
    obs[0, :4] = [1.0, 0.0, ego_y, ego_v]
    for k, (dx, dy, vx) in enumerate(others, start=1):
        obs[k, :4] = [1.0, dx, dy, vx]
    return obs


def test_free_road_idm_acceleration_matches_formula() -> None:
    agent = IDMAgent(desired_speed_mps=20.0)
    agent.reset(seed=0)
    action = agent.act(observation(10.0, 4.0, []), {"lane_index": 1, "lanes_count": 3})
    assert action["control"][1] == pytest.approx(3.0 * (1 - (10 / 20) ** 4), rel=1e-6)
    assert action["maneuver"] == 1


def test_following_idm_acceleration_matches_formula() -> None:
    agent = IDMAgent(desired_speed_mps=20.0)
    agent.reset(seed=0)
    # leader 30 m ahead (centre to centre) at 8 m/s, ego at 10 m/s
    action = agent.act(
        observation(10.0, 4.0, [(30.0, 0.0, 8.0)]), {"lane_index": 1, "lanes_count": 2}
    )
    d_star = 10.0 + 10.0 * 1.5 + 10.0 * 2.0 / (2 * np.sqrt(15.0))
    expected = 3.0 * (1 - 0.5**4) - 3.0 * (d_star / 30.0) ** 2
    assert action["control"][1] == pytest.approx(expected, rel=1e-5)


def test_slow_leader_with_free_left_lane_makes_both_change_left() -> None:
    for cls in (IDMAgent, AggressiveAgent):
        agent = cls(desired_speed_mps=18.0)
        agent.reset(seed=1)
        obs = observation(15.0, 4.0, [(20.0, 0.0, 5.0)])
        maneuvers = {
            agent.act(obs, {"lane_index": 1, "lanes_count": 2, "target_lane_index": 1})["maneuver"]
            for _ in range(12)
        }
        assert 0 in maneuvers, cls.__name__  # left, since lane 2 does not exist


def test_polite_agent_refuses_a_cut_in_the_aggressive_one_takes() -> None:
    # slow leader ahead; left lane has a fast follower 8 m behind (centre to centre)
    obs = observation(14.0, 4.0, [(25.0, 0.0, 8.0), (-8.0, -4.0, 16.0)])
    info = {"lane_index": 1, "lanes_count": 2, "target_lane_index": 1}
    polite, rude = IDMAgent(desired_speed_mps=18.0), AggressiveAgent()
    polite.reset(seed=0)
    rude.reset(seed=0)
    polite_moves = {polite.act(obs, info)["maneuver"] for _ in range(15)}
    rude_moves = {rude.act(obs, info)["maneuver"] for _ in range(15)}
    assert polite_moves == {1}
    assert 0 in rude_moves
