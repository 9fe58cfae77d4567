"""Holding one decision over several steps of vectorized worlds, against stepping by hand."""

from __future__ import annotations

import numpy as np

from socialrow.agents.decisions import hold_decision
from socialrow.envs import vector_env


def _worlds() -> object:
    return vector_env(num_worlds=4, n_agents=1, density="high", seed=7, duration_s=3.0)


def test_held_decisions_equal_stepping_by_hand_through_episode_ends() -> None:
    held_env, hand_env = _worlds(), _worlds()
    held_env.reset()  # type: ignore[attr-defined]
    hand_env.reset()  # type: ignore[attr-defined]
    rng = np.random.default_rng(0)
    saw_end = False
    for _ in range(8):  # 3 s episodes, 0.5 s decisions: every world ends (and resets) once
        maneuver = rng.integers(0, 3, size=(4, 1))
        control = np.stack([np.zeros((4, 1)), rng.uniform(-3, 3, size=(4, 1))], axis=-1)
        held = hold_decision(held_env, maneuver, control, decision_steps=5)
        running = np.ones((4, 1), dtype=bool)
        total = np.zeros((4, 1))
        last = np.zeros_like(held.last_observations)
        terminated = np.zeros((4, 1), dtype=bool)
        for _ in range(5):
            obs, reward, term, trunc, info = hand_env.step(  # type: ignore[attr-defined]
                {
                    "maneuver": np.where(running, maneuver, 1),
                    "control": np.where(running[..., None], control, 0.0),
                }
            )
            total += np.where(running, reward, 0.0)
            ended = running & (term | trunc)
            last[ended] = info["final_obs"][ended]  # one agent per world: it always resets
            terminated |= ended & term
            running &= ~ended
        last[running] = obs[running]
        np.testing.assert_array_equal(held.reward, total)
        np.testing.assert_array_equal(held.ended, ~running)
        np.testing.assert_array_equal(held.terminated, terminated)
        np.testing.assert_array_equal(held.last_observations, last)
        np.testing.assert_array_equal(held.observations, obs)
        np.testing.assert_array_equal(held.restarted, ~running[:, 0])
        saw_end |= bool(held.ended.any())
    assert saw_end


def test_inactive_agents_hold_keep_lane() -> None:
    worlds = _worlds()
    worlds.reset()  # type: ignore[attr-defined]
    active = np.array([[True], [False], [True], [False]])
    held = hold_decision(
        worlds, np.zeros((4, 1), int), np.zeros((4, 1, 2)), decision_steps=2, active=active
    )
    assert not held.ended[~active].any()  # nothing is charged to an agent that did not decide
    np.testing.assert_array_equal(held.reward[~active], 0.0)
