"""One world's episode bookkeeping: observation, SCE reward, metrics and infos of its agents.

:class:`WorldEpisode` reads world ``b`` of a :class:`~.world.BatchedWorld` after each step and
produces exactly what ``HighwayParallelEnv`` produces from its highway-env road: one
:class:`~socialrow.metrics.snapshot.Snapshot` of the vehicles on the road (list order, metrics
ids), the metrics layer on it (``ViolationTracker`` A_ROW boxes and violation events,
``EpisodeRecorder``, THW/TTC to the same-lane leader), the Table I observation
(:func:`socialrow.envs.observation.build_observations`), the SCE reward (eq. 9–13) and the
``infos`` keys of :data:`socialrow.envs.highway.INFO_KEYS`. Terminations (collision, off-road,
arrival after ``route_length_m``) and truncation (``duration_s``) follow the same rules;
finished agents are taken off the road (their slot is marked dead).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from socialrow.envs.observation import build_observations
from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M, on_road
from socialrow.envs.vectorized.world import BatchedWorld
from socialrow.metrics.headway import _lane_leaders, _time_headway, _time_to_collision
from socialrow.metrics.recorder import EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.rewards import comfort_reward, row_reward, safety_reward
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import ViolationTracker

TERM_NAMES = {"speed": "r_v", "comfort": "r_c", "safety": "r_s", "row": "r_d", "terminal": "r_t"}
"""Info keys of the SCE reward terms (as ``socialrow.envs.highway.TERM_NAMES``)."""

IntentionModel = Callable[[Snapshot], np.ndarray]
"""Maps a snapshot of N vehicles to (N, 3) probabilities of (left, keep, right)."""


class WorldEpisode:
    """Episode state of world ``b`` of ``world`` (see the module docstring).

    Args:
        world: the batched world.
        b: the world's index.
        agent_names: ``vehicle_0 …`` in agent order.
    """

    def __init__(self, world: BatchedWorld, b: int, agent_names: list[str]) -> None:
        self.world = world
        self.b = b
        self.possible_agents = list(agent_names)
        self.agents: list[str] = []
        self.intention: IntentionModel | None = None
        self.episode_metrics: dict[str, EpisodeMetrics] = {}
        self.last: dict[str, Any] = {}

    # ------------------------------------------------------------------ reset / step
    def reset(self) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start the episode on the freshly spawned world ``b``; first observations and infos."""
        cfg = self.world.config
        s, b = self.world.state, self.b
        slots = self.world.agent_slots[b]
        self.agents = list(self.possible_agents)
        self._slot = dict(zip(self.agents, slots.tolist(), strict=True))
        self._start_x = {a: float(s.x[b, k]) for a, k in self._slot.items()}
        self._agent_id = {a: int(s.ids[b, k]) for a, k in self._slot.items()}
        self.steps = 0
        self._tracker = ViolationTracker(cfg.arow)
        self._recorder = EpisodeRecorder(cfg.dt_s)
        # SpeedTerm (eq. 9) of every agent: the time-weighted sum of |v - v_ref| per slot
        self._speed_weighted = np.zeros(s.shape[1])
        self._start_x_slots = s.x[b].copy()
        self._prev_accel = dict.fromkeys(self.agents, 0.0)
        self._prev_ids = np.full(s.shape[1], -1, dtype=np.int64)
        self._prev_velocity = np.zeros((s.shape[1], 2))
        self.episode_metrics = {}
        state = self._observe()
        zero = dict.fromkeys(("r_v", "r_c", "r_s", "r_d", "r_t"), 0.0)
        return self._observations(state), {
            a: self._info(a, state, zero, arrived=False) for a in self.agents
        }

    def after_step(
        self,
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Outputs of the step the world has just made (``HighwayParallelEnv.step``'s)."""
        cfg = self.world.config
        s, b = self.world.state, self.b
        self.steps += 1
        state = self._observe()
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        w = cfg.reward
        slots = np.array([self._slot[a] for a in self.agents], dtype=np.int64)
        k = state["row_of_slot"][slots]
        crashed = s.crashed[b, slots]
        offroad = ~state["on_road"][k]
        progress = s.x[b, slots] - self._start_x_array(slots)
        arrived = (progress >= cfg.route_length_m) & ~crashed & ~offroad
        accel = state["accel_long"][k]
        # the SCE terms (socialrow.metrics.rewards, eq. 9-13) of all agents at once, with the
        # very operations of SpeedTerm.update / sce_reward
        r_v = self._speed_reward(state["snapshot"].speed[k], slots)
        prev = np.array([self._prev_accel[a] for a in self.agents])
        r_c = comfort_reward(accel, prev, cfg.dt_s, w)
        r_s = safety_reward(state["ttc"][k], w)
        r_d = self._row_rewards(state["violations"])
        r_t = np.where(
            crashed,
            w.terminal * w.collision,
            np.where(
                offroad, w.terminal * w.offroad, np.where(arrived, w.terminal * w.arrived, 0.0)
            ),
        )
        total = 0 + r_v + r_c + r_s + r_d + r_t  # sum(parts.values()), in sce_reward's order
        counts = self._tracker.count_arrays(np.array([self._agent_id[a] for a in self.agents]))
        for i, agent in enumerate(self.agents):
            self._prev_accel[agent] = float(accel[i])
            terms = {
                "r_v": float(r_v[i]),
                "r_c": float(r_c[i]),
                "r_s": float(r_s[i]),
                "r_d": float(r_d[i]),
                "r_t": float(r_t[i]),
            }
            rewards[agent] = float(total[i])
            terminations[agent] = bool(crashed[i] or offroad[i] or arrived[i])
            truncations[agent] = self.steps >= cfg.max_steps and not terminations[agent]
            infos[agent] = self._info(
                agent, state, terms, arrived=bool(arrived[i]), counts=tuple(c[i] for c in counts)
            )
        observations = self._observations(state)
        self.finish(
            {a: bool(infos[a]["arrived"]) for a in self.agents if terminations[a] or truncations[a]}
        )
        return observations, rewards, terminations, truncations, infos

    def track(self) -> dict[str, Any]:
        """The metrics layer only, for the step the world has just made: the snapshot, the
        A_ROW tracker and the episode recorder advance as in :meth:`after_step`, whose other
        outputs :class:`~.vector.VectorEnv` takes from :class:`~.lean.LeanOutputs` for all
        worlds at once (the same values, bit for bit).

        Returns:
            The agents' (``self.agents`` order) ``r_d`` ``(A,)``, violation ``counts``
            (three ``(A,)``), ``arow_box`` ``(A, 4, 2)`` float32 and ``arow_length_m`` ``(A,)``.
        """
        self.steps += 1
        state = self._track(self._snapshot())
        ids = np.array([self._agent_id[a] for a in self.agents])
        k = state["row_of_slot"][[self._slot[a] for a in self.agents]]
        boxes = state["boxes"]
        return {
            "r_d": self._row_rewards(state["violations"]),
            "counts": self._tracker.count_arrays(ids),
            "arow_box": boxes.corners[k].astype(np.float32),
            "arow_length_m": boxes.length_m[k],
        }

    def finish(self, arrived: dict[str, bool]) -> None:
        """Close the episodes of the agents in ``arrived`` (agent -> whether it arrived):
        their :class:`EpisodeMetrics`, and their vehicles leave the road."""
        if not arrived:
            return
        metrics = self._recorder.finish(arrived={self._agent_id[a]: v for a, v in arrived.items()})
        for agent in arrived:
            self.episode_metrics[agent] = metrics[self._agent_id[agent]]
            # off the road, as road.vehicles.remove
            self.world.state.alive[self.b, self._slot[agent]] = False
        self.agents = [a for a in self.agents if a not in arrived]

    # ------------------------------------------------------------------ internals
    def _start_x_array(self, slots: np.ndarray) -> np.ndarray:
        out: np.ndarray = self._start_x_slots[slots]
        return out

    def _row_rewards(self, violations: Any) -> np.ndarray:
        """r_d (eq. 12) of every live agent from this step's violations."""
        w = self.world.config.reward
        r_d = np.zeros(len(self.agents))
        if len(violations):
            for i, agent in enumerate(self.agents):
                mask = violations.responsible_mask(self._agent_id[agent])
                r_d[i] = row_reward(violations.delta_area_m2[mask], violations.age_s[mask], w)
        return r_d

    def _speed_reward(self, speed: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """``SpeedTerm.update`` of the live agents (all started at step 0)."""
        w = self.world.config.reward
        dev = np.abs(speed - w.v_ref_mps)
        k = self.steps - 1
        if k == 0:
            out: np.ndarray = -w.speed * dev
            self._speed_weighted[slots] = 0.0
        else:
            self._speed_weighted[slots] = self._speed_weighted[slots] + k * dev
            out = -w.speed * self._speed_weighted[slots] / (k * (k + 1) / 2.0)
        return out

    def _progress(self, agent: str) -> float:
        return float(self.world.state.x[self.b, self._slot[agent]] - self._start_x[agent])

    def _snapshot(self) -> dict[str, Any]:
        """The snapshot of the vehicles on the road and its rows' slots."""
        cfg = self.world.config
        s, b = self.world.state, self.b
        rows = np.nonzero(s.alive[b])[0]
        n = rows.size
        ids = s.ids[b, rows]
        x, y = s.x[b, rows], s.y[b, rows]
        heading, speed = s.heading[b, rows], s.speed[b, rows]
        lane = s.lane[b, rows]
        length = np.full(n, LENGTH_M)
        snapshot = Snapshot.trusted(  # arrays built here: float64/int64, finite, unique ids
            self.steps * cfg.dt_s,
            ids=ids,
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            length=length,
            width=np.full(n, WIDTH_M),
            lane=lane,
            s=x.copy(),
        )
        return {"snapshot": snapshot, "rows": rows}

    def _track(self, state: dict[str, Any]) -> dict[str, Any]:
        """Advance the A_ROW tracker and the recorder on ``state`` (from :meth:`_snapshot`);
        adds the violations, boxes, lane leaders and on-road flags to it."""
        cfg = self.world.config
        s, b = self.world.state, self.b
        snapshot, rows = state["snapshot"], state["rows"]
        n = rows.size
        x, y, lane, length = snapshot.x, snapshot.y, snapshot.lane, snapshot.length
        density = n / (cfg.stretch_m / 1000.0)
        violations = self._tracker.update_snapshot(snapshot, density)
        row_of_slot = np.full(s.shape[1], -1, dtype=np.int64)
        row_of_slot[rows] = np.arange(n)
        road_ok = on_road(x, y, lane, self.world.lane_width_m, self.world.lane_length_m)
        agent_ids = [self._agent_id[a] for a in self.agents]
        crashed = {self._agent_id[a]: bool(s.crashed[b, self._slot[a]]) for a in self.agents}
        offroad = {
            self._agent_id[a]: not bool(road_ok[row_of_slot[self._slot[a]]]) for a in self.agents
        }
        leader, gap = _lane_leaders(lane, snapshot.s, length)  # arrays built here: no checks
        self._recorder.update(
            snapshot, violations, agent_ids, crashed=crashed, offroad=offroad, leaders=(leader, gap)
        )
        state.update(
            violations=violations,
            boxes=self._tracker.boxes,
            row_of_slot=row_of_slot,
            on_road=road_ok,
            leader=leader,
            gap=gap,
        )
        return state

    def _observe(self) -> dict[str, Any]:
        """Snapshot, metrics and per-vehicle arrays of the vehicles on the road."""
        cfg = self.world.config
        state = self._snapshot()
        snapshot, rows = state["snapshot"], state["rows"]
        ids, x, y = snapshot.ids, snapshot.x, snapshot.y
        heading, speed = snapshot.heading, snapshot.speed
        position = np.stack([x, y], axis=1)
        direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        velocity = speed[:, None] * direction
        acceleration = np.zeros_like(velocity)
        same = self._prev_ids[rows] == ids
        acceleration[same] = (velocity[same] - self._prev_velocity[rows[same]]) / cfg.dt_s
        self._prev_ids = np.full_like(self._prev_ids, -1)
        self._prev_ids[rows] = ids
        self._prev_velocity[rows] = velocity
        accel_long = np.einsum("ij,ij->i", acceleration, direction)
        state = self._track(state)
        leader, gap = state["leader"], state["gap"]
        thw = _time_headway(gap, speed)
        lead_speed = np.where(leader >= 0, speed[np.maximum(leader, 0)], 0.0)
        ttc = np.where(leader >= 0, _time_to_collision(gap, speed, lead_speed), np.inf)
        state.update(
            position=position,
            velocity=velocity,
            acceleration=acceleration,
            accel_long=accel_long,
            thw=thw,
            ttc=ttc,
        )
        self.last = state
        return self.last

    def _observations(self, state: dict[str, Any]) -> dict[str, np.ndarray]:
        rows = state["row_of_slot"][[self._slot[a] for a in self.agents]]
        intention = self.intention(state["snapshot"]) if self.intention is not None else None
        cfg = self.world.config
        obs = build_observations(
            rows,
            state["position"],
            state["velocity"],
            state["acceleration"],
            np.array([self._progress(a) for a in self.agents]),
            intention,
            cfg.observed_vehicles,
            cfg.observation_range_m,
        )
        return {a: obs[i] for i, a in enumerate(self.agents)}

    def _info(
        self,
        agent: str,
        state: dict[str, Any],
        terms: dict[str, float],
        arrived: bool,
        counts: tuple[int, int, int] | None = None,
    ) -> dict[str, Any]:
        s, b = self.world.state, self.b
        slot = self._slot[agent]
        k = state["row_of_slot"][slot]
        if counts is None:
            c = self._tracker.counts(self._agent_id[agent])
            counts = (c["committed"], c["suffered"], c["headway_intrusions"])
        return {
            "arow_box": state["boxes"].corners[k].astype(np.float32),
            "arow_length_m": float(state["boxes"].length_m[k]),
            "row_violations": int(counts[0]),
            "row_violations_suffered": int(counts[1]),
            "headway_intrusions": int(counts[2]),
            "thw_s": float(state["thw"][k]),
            "ttc_s": float(state["ttc"][k]),
            "lane_index": int(s.lane[b, slot]),
            "target_lane_index": int(s.target_lane[b, slot]),
            "lanes_count": int(self.world.lanes_count),
            "lane_width_m": float(self.world.lane_width_m),
            "speed_mps": float(s.speed[b, slot]),
            "progress_m": self._progress(agent),
            "crashed": bool(s.crashed[b, slot]),
            "offroad": not bool(state["on_road"][k]),
            "arrived": bool(arrived),
            **{key: float(terms[key]) for key in ("r_v", "r_c", "r_s", "r_d", "r_t")},
        }
