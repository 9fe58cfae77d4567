"""The agents' outputs of all B worlds at once, without the A_ROW metrics layer.

``VectorEnv(..., metrics=False)`` uses :class:`LeanOutputs` instead of one
:class:`~.episode.WorldEpisode` per world: the same observation (Table I, as
:func:`socialrow.envs.observation.build_observations`), the same THW/TTC to the same-lane
leader (as :func:`socialrow.metrics.lane_leaders`), the same terminations and the SCE terms
r_v, r_c, r_s and r_t computed with the operations of :mod:`socialrow.metrics.rewards` — but no
A_ROW boxes, no violation events (r_d = 0, violation counts 0) and no episode summaries, and no
intention slots. Every array is ``(B, …)``, so a step costs a few dozen NumPy calls whatever B.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from socialrow.envs.observation import build_observations_batched
from socialrow.envs.vectorized.kernels import world_lane_leaders
from socialrow.envs.vectorized.kinematics import LENGTH_M, on_road
from socialrow.envs.vectorized.world import BatchedWorld
from socialrow.metrics.headway import time_headway, time_to_collision
from socialrow.metrics.rewards import (
    comfort_reward,
    running_speed_reward,
    safety_reward,
    terminal_rewards,
)


class LeanOutputs:
    """Observation, reward and info arrays of every agent of every world (no A_ROW layer).

    Args:
        world: the batched world.
    """

    def __init__(self, world: BatchedWorld) -> None:
        self.world = world
        n_worlds, n = world.state.shape
        a = world.config.n_agents
        self.steps = np.zeros(n_worlds, dtype=np.int64)
        self.start_x = np.zeros((n_worlds, a))
        self.speed_weighted = np.zeros((n_worlds, a))
        self.prev_accel = np.zeros((n_worlds, a))
        self.prev_ids = np.full((n_worlds, n), -1, dtype=np.int64)
        self.prev_velocity = np.zeros((n_worlds, n, 2))

    def reset_world(self, b: int) -> None:
        """Start world ``b``'s episode (after ``world.reset_world(b, …)``)."""
        s = self.world.state
        self.steps[b] = 0
        self.start_x[b] = s.x[b, self.world.agent_slots[b]]
        self.speed_weighted[b] = 0.0
        self.prev_accel[b] = 0.0
        self.prev_ids[b] = -1

    def observe(self, worlds: np.ndarray) -> dict[str, Any]:
        """Per-vehicle arrays and the agents' observations after a step or a reset.

        Args:
            worlds: ``(B,)`` bool, the worlds whose finite differences advance (others keep
                their previous velocities, as after a reset).

        Returns:
            ``obs`` ``(B, A, 1 + K, 10)`` and the per-vehicle arrays used by :meth:`rewards`.
        """
        w = self.world
        s, cfg = w.state, w.config
        n_worlds, n = s.shape
        bw = np.arange(n_worlds)[:, None]
        slots = w.agent_slots
        cos, sin = np.cos(s.heading), np.sin(s.heading)
        velocity = np.stack([s.speed * cos, s.speed * sin], axis=-1)  # (B, N, 2)
        same = (self.prev_ids == s.ids) & s.alive
        acceleration = np.where(same[..., None], (velocity - self.prev_velocity) / cfg.dt_s, 0.0)
        update = worlds[:, None] & s.alive
        self.prev_ids = np.where(worlds[:, None], np.where(s.alive, s.ids, -1), self.prev_ids)
        self.prev_velocity = np.where(update[..., None], velocity, self.prev_velocity)
        accel_long = acceleration[..., 0] * cos + acceleration[..., 1] * sin

        # Table I observation: the episode layer's, on every world at once
        obs = build_observations_batched(
            slots,
            np.stack([s.x, s.y], axis=-1),
            velocity,
            acceleration,
            s.alive,
            s.x[bw, slots] - self.start_x,
            s.y[bw, slots],
            None,
            cfg.observed_vehicles,
            cfg.observation_range_m,
        )

        # same-lane leaders (lane_leaders on every world at once)
        leader, gap = world_lane_leaders(s.x, s.lane, s.alive, w.lanes_count, LENGTH_M)
        speed = s.speed.ravel()
        thw = time_headway(gap, speed).reshape(n_worlds, n)
        lead_speed = np.where(leader >= 0, speed[np.maximum(leader, 0)], 0.0)
        ttc = np.where(leader >= 0, time_to_collision(gap, speed, lead_speed), np.inf)
        has = leader >= 0
        lead_distance = np.where(has, gap + LENGTH_M, np.inf)  # centre to centre, equal lengths
        return {
            "obs": obs,
            "accel_long": accel_long,
            "thw": thw,
            "ttc": ttc.reshape(n_worlds, n),
            "leader_distance_m": lead_distance.reshape(n_worlds, n),
            "leader_speed_mps": lead_speed.reshape(n_worlds, n),
            "gap": gap.reshape(n_worlds, n),
            "on_road": on_road(s.x, s.y, s.lane, w.lane_width_m, w.lane_length_m),
        }

    def rewards(self, arrays: dict[str, Any], active: np.ndarray) -> dict[str, np.ndarray]:
        """SCE terms, terminations and infos of the agents active at this step, ``(B, A)``.

        Call once per step after :meth:`observe`; advances the episode step counters.
        """
        w = self.world
        s, cfg = w.state, w.config
        weights = cfg.reward
        bw = np.arange(s.shape[0])[:, None]
        slots = w.agent_slots
        self.steps += active.any(axis=1)
        crashed = s.crashed[bw, slots]
        offroad = ~arrays["on_road"][bw, slots]
        progress = s.x[bw, slots] - self.start_x
        arrived = (progress >= cfg.route_length_m) & ~crashed & ~offroad
        accel = arrays["accel_long"][bw, slots]
        speed = s.speed[bw, slots]
        # SpeedTerm.update with the step index k of each world
        k = (self.steps - 1)[:, None]
        r_v, weighted = running_speed_reward(speed, self.speed_weighted, k, weights)
        self.speed_weighted = np.where(active, weighted, self.speed_weighted)
        r_c = comfort_reward(accel, self.prev_accel, cfg.dt_s, weights)
        r_s = safety_reward(arrays["ttc"][bw, slots], weights)
        r_d = np.zeros_like(r_v)
        r_t = terminal_rewards(arrived, crashed, offroad, weights)
        total = 0 + r_v + r_c + r_s + r_d + r_t  # sce_reward's order
        self.prev_accel = np.where(active, accel, self.prev_accel)
        terminated = active & (crashed | offroad | arrived)
        truncated = active & (self.steps >= cfg.max_steps)[:, None] & ~terminated
        return {
            "reward": np.where(active, total, 0.0),
            "terminated": terminated,
            "truncated": truncated,
            "r_v": np.where(active, r_v, 0.0),
            "r_c": np.where(active, r_c, 0.0),
            "r_s": np.where(active, r_s, 0.0),
            "r_d": r_d,
            "r_t": np.where(active, r_t, 0.0),
            **self.state_infos(arrays),
            "arrived": arrived.astype(np.float64),
        }

    def state_infos(self, arrays: dict[str, Any]) -> dict[str, np.ndarray]:
        """The info keys that depend on the state only, ``(B, A)`` each."""
        w = self.world
        s = w.state
        bw = np.arange(s.shape[0])[:, None]
        slots = w.agent_slots
        return {
            "thw_s": arrays["thw"][bw, slots],
            "ttc_s": arrays["ttc"][bw, slots],
            "lane_index": s.lane[bw, slots].astype(np.float64),
            "target_lane_index": s.target_lane[bw, slots].astype(np.float64),
            "speed_mps": s.speed[bw, slots],
            "progress_m": s.x[bw, slots] - self.start_x,
            "crashed": s.crashed[bw, slots].astype(np.float64),
            "offroad": (~arrays["on_road"][bw, slots]).astype(np.float64),
            "lanes_count": np.full(slots.shape, float(w.lanes_count)),
            "lane_width_m": np.full(slots.shape, w.lane_width_m),
            "leader_distance_m": arrays["leader_distance_m"][bw, slots],
            "leader_speed_mps": arrays["leader_speed_mps"][bw, slots],
            # the highway: no priorities, no crossing paths, straight lanes
            "yield_failures": np.zeros(slots.shape),
            "pet_s": np.full(slots.shape, np.inf),
            "min_pet_s": np.full(slots.shape, np.inf),
            "must_yield": np.zeros(slots.shape),
            "lane_straight": np.ones(slots.shape),
            "scenario_index": np.zeros(slots.shape),
        }
