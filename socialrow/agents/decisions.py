"""Holding one decision for several simulation steps in a batch of vectorized worlds.

The learned agents decide every ``decision_steps`` simulation steps (0.5 s for the shipped
ones) and hold the action in between. :func:`hold_decision` steps a
:class:`~socialrow.envs.vectorized.VectorEnv` that many times under one batch of actions and
gathers what a replay buffer needs per agent: the summed reward, how the agent's episode ended
within the decision and its last observation. An agent whose episode ends mid-decision holds
"keep lane, no throttle" for the rest (the engine ignores actions of finished agents); a world
that resets mid-decision (all its agents finished) starts its next episode under that action,
and its agents' next decision starts from the observation after the decision.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

KEEP_LANE = 1
"""The maneuver held by agents whose episode ended within a decision."""


@dataclass(frozen=True)
class HeldDecision:
    """One decision of every agent of every world; arrays are ``(B, A)`` unless stated."""

    observations: np.ndarray
    """``(B, A, 1 + K, 10)`` observations after the decision (a reset world: its new episode's)."""
    reward: np.ndarray
    """SCE reward summed over the decision's steps, up to the step the agent's episode ended."""
    ended: np.ndarray
    """The agent's episode ended within the decision (terminated or truncated)."""
    terminated: np.ndarray
    """It ended by collision, leaving the road or arrival (no bootstrap)."""
    truncated: np.ndarray
    """It ended by the time limit."""
    crashed: np.ndarray
    """It ended in a collision."""
    offroad: np.ndarray
    """It ended off the road."""
    arrived: np.ndarray
    """It ended by arriving."""
    last_observations: np.ndarray
    """``(B, A, 1 + K, 10)`` each agent's last observation of the decision's episode: at the
    step it ended, else after the decision."""
    restarted: np.ndarray
    """``(B,)`` the world reset within the decision."""


def hold_decision(
    worlds: Any,
    maneuver: np.ndarray,
    control: np.ndarray,
    decision_steps: int,
    active: np.ndarray | None = None,
) -> HeldDecision:
    """Step ``worlds`` ``decision_steps`` times under one batch of actions.

    Args:
        worlds: a :class:`~socialrow.envs.vectorized.VectorEnv`.
        maneuver: ``(B, A)`` maneuvers (0 left, 1 keep, 2 right).
        control: ``(B, A, 2)`` heading offsets [rad] and accelerations [m/s²].
        decision_steps: simulation steps to hold them.
        active: ``(B, A)`` agents deciding now (default all); the others hold keep lane.
    """
    shape = np.shape(maneuver)
    running = np.ones(shape, dtype=bool) if active is None else np.array(active, dtype=bool)
    reward = np.zeros(shape)
    flags = {k: np.zeros(shape, dtype=bool) for k in ("terminated", "truncated")}
    outcome = {k: np.zeros(shape, dtype=bool) for k in ("crashed", "offroad", "arrived")}
    started = running.copy()
    restarted = np.zeros(shape[0], dtype=bool)
    last: np.ndarray | None = None
    observations: np.ndarray | None = None
    for _ in range(decision_steps):
        observations, rewards, terms, truncs, info = worlds.step(
            {
                "maneuver": np.where(running, maneuver, KEEP_LANE),
                "control": np.where(running[..., None], control, 0.0),
            }
        )
        if last is None:
            last = np.zeros_like(observations)
        reward += np.where(running, rewards, 0.0)
        ended = running & (terms | truncs)
        if ended.any():
            reset = np.broadcast_to(info["reset"][:, None], shape)
            final = np.where(reset[..., None, None], info["final_obs"], observations)
            last[ended] = final[ended]
            flags["terminated"] |= ended & terms
            flags["truncated"] |= ended & truncs
            for key, flag in outcome.items():
                flag |= ended & (info[key] > 0)
            running &= ~ended
        restarted |= info["reset"]
    assert observations is not None and last is not None, "decision_steps must be >= 1"
    last[running] = observations[running]
    return HeldDecision(
        observations=observations,
        reward=reward,
        ended=started & ~running,
        last_observations=last,
        restarted=restarted,
        **flags,
        **outcome,
    )
