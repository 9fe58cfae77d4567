"""The ``highway`` scenario: several controlled vehicles among highway-env IDM/MOBIL traffic.

=================  ==========================================================================
Agents             ``vehicle_0 … vehicle_{n-1}`` (``n_agents``), rearmost first
Action             ``Dict(maneuver=Discrete(3), control=Box([-0.5, -5], [0.5, 5]))`` — see
                   :mod:`socialrow.envs.vehicles` for the exact semantics
Observation        ``Box(-inf, inf, (1 + K, 10), float32)`` — see :mod:`socialrow.envs.observation`
Reward             the SCE sum r_v + r_c + r_s + r_d + r_t (paper eq. 9–13), per agent
Termination        collision, leaving the road, or arrival after ``route_length_m``
Truncation         ``duration_s`` elapsed
Step               0.1 s (10 Hz simulation and decisions)
=================  ==========================================================================

The world is highway-env's: its ``Road`` on a straight ``RoadNetwork`` of ``lanes_count``
``StraightLane`` s of ``lane_width_m`` (lane k's centre line at ``y = k · lane_width_m``, lane 0
leftmost, built by :func:`make_network`), its ``IDMVehicle``
(IDM + MOBIL) traffic and its kinematic bicycle model. Every step, one snapshot of all vehicles
feeds the observation and the metrics layer, which tracks every vehicle's A_ROW box (NPCs
included) and the right-of-way violation events between all of them.

``infos[agent]`` carries live metrics with fixed keys and numeric values (torchrl's
``PettingZooWrapper`` turns them into tensors): the A_ROW box corners, counts of violations
committed/suffered and headway intrusions so far, THW and TTC to the leader, lane index, the
road's ``lanes_count`` and ``lane_width_m`` (so that an agent can build its inputs for the road it
is given), speed, progress and the reward terms. The Table IV summary of a finished agent is in
:attr:`HighwayParallelEnv.episode_metrics`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle
from pettingzoo import ParallelEnv

from socialrow.envs.config import EnvConfig
from socialrow.envs.observation import N_FEATURES, build_observations
from socialrow.envs.traffic import recycle, spawn
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD, AgentVehicle
from socialrow.metrics.headway import _lane_leaders, _time_headway, _time_to_collision
from socialrow.metrics.recorder import EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.rewards import SpeedTerm, sce_reward
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import StepViolations, ViolationTracker

TERM_NAMES = {"speed": "r_v", "comfort": "r_c", "safety": "r_s", "row": "r_d", "terminal": "r_t"}
"""Info keys of the SCE reward terms (paper eq. 9–13)."""

IntentionModel = Callable[[Snapshot], np.ndarray]
"""Maps a snapshot of N vehicles to (N, 3) probabilities of (left, keep, right)."""

INFO_KEYS: tuple[str, ...] = (
    "arow_box",
    "arow_length_m",
    "row_violations",
    "row_violations_suffered",
    "headway_intrusions",
    "thw_s",
    "ttc_s",
    "lane_index",
    "target_lane_index",
    "lanes_count",
    "lane_width_m",
    "speed_mps",
    "progress_m",
    "crashed",
    "offroad",
    "arrived",
    "r_v",
    "r_c",
    "r_s",
    "r_d",
    "r_t",
)


ROAD_LENGTH_M = 1e5
"""Length of the straight road's lanes [m] (episodes stay far from its end)."""


def make_network(config: EnvConfig) -> RoadNetwork:
    """The highway-env road network of the ``highway`` scenario.

    highway-env's ``RoadNetwork.straight_road_network`` (lanes from x = 0 to
    :data:`ROAD_LENGTH_M` along +x, node names ``"0"`` → ``"1"``, its line types: a continuous
    line at both edges, striped between lanes) with the configured lane width: lane ``k`` is a
    ``StraightLane`` of width ``config.lane_width_m`` whose centre line is at
    ``y = k · config.lane_width_m`` [m]. (``straight_road_network`` itself always uses
    ``StraightLane.DEFAULT_WIDTH``; on the default width both build the same lanes.)
    """
    network = RoadNetwork()
    lanes, width = config.lanes_count, float(config.lane_width_m)
    for lane in range(lanes):
        line_types = (
            LineType.CONTINUOUS_LINE if lane == 0 else LineType.STRIPED,
            LineType.CONTINUOUS_LINE if lane == lanes - 1 else LineType.NONE,
        )
        network.add_lane(
            "0",
            "1",
            StraightLane(
                np.array([0.0, lane * width]),
                np.array([ROAD_LENGTH_M, lane * width]),
                width=width,
                line_types=line_types,
                speed_limit=config.speed_limit_mps,
            ),
        )
    return network


def _make_road(config: EnvConfig, np_random: np.random.RandomState) -> Road:
    network = make_network(config)
    road_cls: type[Road] = Road
    if config.fast_road:
        try:
            from socialrow.envs.fast_road import FastRoad
        except ImportError:  # pragma: no cover - FastRoad ships with socialrow
            pass
        else:
            road_cls = FastRoad
    return road_cls(network=network, np_random=np_random)


class HighwayParallelEnv(ParallelEnv[str, np.ndarray, dict[str, Any]]):
    """PettingZoo parallel env of the ``highway`` scenario (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "socialrow_highway_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        seed: int | None = None,
    ) -> None:
        self.config = config or EnvConfig()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = [f"vehicle_{i}" for i in range(self.config.n_agents)]
        self.agents: list[str] = []
        self._seed = seed
        self._rng: np.random.Generator | None = None
        self._road: Road | None = None
        self._intention: IntentionModel | None = None
        self._viewer: Any = None
        self.episode_metrics: dict[str, EpisodeMetrics] = {}
        """Table IV metrics of each agent whose episode has ended (filled as agents finish)."""

    # ------------------------------------------------------------------ spaces
    @functools.cache  # noqa: B019 - one env, a handful of agents: the PettingZoo convention
    def observation_space(self, agent: str) -> spaces.Space:
        return spaces.Box(
            -np.inf, np.inf, (1 + self.config.observed_vehicles, N_FEATURES), np.float32
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        bound = np.array([STEERING_BOUND_RAD, ACCELERATION_BOUND_MPS2], dtype=np.float32)
        return spaces.Dict(
            {"maneuver": spaces.Discrete(3), "control": spaces.Box(-bound, bound, dtype=np.float32)}
        )

    # ------------------------------------------------------------------ public state
    @property
    def road(self) -> Road:
        """The underlying highway-env ``Road`` (after :meth:`reset`)."""
        if self._road is None:
            raise RuntimeError("call reset() before accessing the road")
        return self._road

    @property
    def time_s(self) -> float:
        """Simulated time since reset [s]."""
        return self._steps * self.config.dt_s

    def set_intention_model(self, model: IntentionModel | None) -> None:
        """Attach a model that fills every observation's intention slots SI_i (None detaches)."""
        self._intention = model

    # ------------------------------------------------------------------ reset / step
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None or self._rng is None:
            self._rng, _ = gymnasium.utils.seeding.np_random(
                seed if seed is not None else self._seed
            )
        rng = self._rng
        assert rng is not None
        cfg = self.config
        self._road = _make_road(cfg, np.random.RandomState(int(rng.integers(2**31 - 1))))
        centre = cfg.stretch_m  # leaves road behind the stretch for recycled traffic
        agent_vehicles, _ = spawn(self._road, cfg, rng, centre)
        self._agent_vehicle = dict(zip(self.possible_agents, agent_vehicles, strict=True))
        self._start_x = {a: float(v.position[0]) for a, v in self._agent_vehicle.items()}
        self._next_id = 0
        for vehicle in self._road.vehicles:
            self._assign_id(vehicle)
        self._agent_id = {a: v.metrics_id for a, v in self._agent_vehicle.items()}
        self.agents = list(self.possible_agents)
        self._steps = 0
        self._tracker = ViolationTracker(cfg.arow)
        self._recorder = EpisodeRecorder(cfg.dt_s)
        self._speed_terms = {a: SpeedTerm(cfg.reward) for a in self.agents}
        self._prev_accel = dict.fromkeys(self.agents, 0.0)
        # (sorted ids, their velocities (K, 2) [m/s]) of the previous step
        self._prev_velocity: tuple[np.ndarray, np.ndarray] = (
            np.zeros(0, np.int64),
            np.zeros((0, 2)),
        )
        self.episode_metrics = {}
        state = self._observe_world()
        zero_terms = dict.fromkeys(("r_v", "r_c", "r_s", "r_d", "r_t"), 0.0)
        observations = self._observations(state)
        infos = {a: self._info(a, state, zero_terms, arrived=False) for a in self.agents}
        return observations, infos

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if self._road is None:
            raise RuntimeError("call reset() before step()")
        cfg = self.config
        for agent, action in actions.items():
            if agent not in self.agents:
                continue  # actions for finished agents are ignored (torchrl sends them)
            maneuver, steering, acceleration = _parse_action(agent, action)
            self._agent_vehicle[agent].command(maneuver, steering, acceleration)
        # highway-env's AbstractEnv._simulate with one frame per decision:
        self._road.act()
        self._road.step(cfg.dt_s)
        self._steps += 1
        live = [self._agent_vehicle[a] for a in self.agents]
        centre = sum(float(v.position[0]) for v in live) / len(live)
        for vehicle in recycle(self._road, cfg, centre):
            if vehicle.crashed:  # a recycled wreck re-enters as a moving vehicle
                vehicle.crashed, vehicle.impact = False, None
                vehicle.speed = float(getattr(vehicle, "target_speed", vehicle.speed))
            self._assign_id(vehicle)
        state = self._observe_world()

        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        truncations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        row = state["row_of"]
        for agent in self.agents:
            vehicle = self._agent_vehicle[agent]
            k = row[self._agent_id[agent]]
            crashed = bool(vehicle.crashed)
            offroad = state["offroad"][self._agent_id[agent]]
            arrived = self._progress(agent) >= cfg.route_length_m and not crashed and not offroad
            mask = state["violations"].responsible_mask(self._agent_id[agent])
            accel = float(state["accel_long"][k])
            total, parts = sce_reward(
                r_v=float(self._speed_terms[agent].update(float(state["snapshot"].speed[k]))),
                accel_mps2=accel,
                prev_accel_mps2=self._prev_accel[agent],
                dt_s=cfg.dt_s,
                ttc_s=float(state["ttc"][k]),
                row_delta_area_m2=state["violations"].delta_area_m2[mask],
                row_age_s=state["violations"].age_s[mask],
                arrived=arrived,
                collided=crashed,
                offroad=offroad,
                w=cfg.reward,
            )
            self._prev_accel[agent] = accel
            terms = {TERM_NAMES[key]: value for key, value in parts.items()}
            rewards[agent] = float(total)
            terminations[agent] = crashed or offroad or arrived
            truncations[agent] = self._steps >= cfg.max_steps and not terminations[agent]
            infos[agent] = self._info(agent, state, terms, arrived=arrived)
        observations = self._observations(state)

        finished = [a for a in self.agents if terminations[a] or truncations[a]]
        if finished:
            metrics = self._recorder.finish(
                arrived={self._agent_id[a]: bool(infos[a]["arrived"]) for a in finished}
            )
            for agent in finished:
                self.episode_metrics[agent] = metrics[self._agent_id[agent]]
                vehicle = self._agent_vehicle[agent]
                if vehicle in self._road.vehicles:
                    self._road.vehicles.remove(vehicle)
            if hasattr(self._road, "invalidate"):
                self._road.invalidate()
            self.agents = [a for a in self.agents if a not in finished]
        return observations, rewards, terminations, truncations, infos

    # ------------------------------------------------------------------ internals
    def _assign_id(self, vehicle: Vehicle) -> None:
        """Give a (new or recycled) vehicle a fresh metrics id, stored on the vehicle."""
        vehicle.metrics_id = self._next_id
        self._next_id += 1

    def _progress(self, agent: str) -> float:
        return float(self._agent_vehicle[agent].position[0] - self._start_x[agent])

    def _observe_world(self) -> dict[str, Any]:
        """One snapshot of every vehicle, the metrics on it and the derived per-vehicle arrays."""
        cfg = self.config
        road = self.road
        vehicles = road.vehicles
        n = len(vehicles)
        # One pass over the vehicle objects; the arrays below are views of this table.
        table = np.array(
            [
                (
                    v.metrics_id,
                    v.position[0],
                    v.position[1],
                    v.heading,
                    v.speed,
                    v.LENGTH,
                    v.WIDTH,
                    v.lane_index[2],
                )
                for v in vehicles
            ],
            dtype=np.float64,
        ).reshape(n, 8)
        ids = table[:, 0].astype(np.int64)
        position = table[:, 1:3]
        heading, speed = table[:, 3], table[:, 4]
        length, width = table[:, 5], table[:, 6]
        lane = table[:, 7].astype(np.int64)
        snapshot = Snapshot.trusted(
            self.time_s,
            ids=ids,
            x=table[:, 1],
            y=table[:, 2],
            heading=heading,
            speed=speed,
            length=length,
            width=width,
            lane=lane,
            s=table[:, 1].copy(),
        )
        direction = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        velocity = speed[:, None] * direction
        # Acceleration from the previous step's velocity of the same id (0 for new ids).
        prev_ids, prev_velocity = self._prev_velocity
        acceleration = np.zeros_like(velocity)
        if prev_ids.size and n:
            at = np.minimum(np.searchsorted(prev_ids, ids), prev_ids.size - 1)
            seen = prev_ids[at] == ids
            acceleration[seen] = (velocity[seen] - prev_velocity[at[seen]]) / cfg.dt_s
        by_id = np.argsort(ids)
        self._prev_velocity = (ids[by_id], velocity[by_id])
        accel_long = np.einsum("ij,ij->i", acceleration, direction)

        density = n / (cfg.stretch_m / 1000.0)
        violations: StepViolations = self._tracker.update_snapshot(snapshot, density)
        row_of = {int(vid): k for k, vid in enumerate(ids.tolist())}
        agent_ids = [self._agent_id[a] for a in self.agents]
        crashed = {self._agent_id[a]: bool(self._agent_vehicle[a].crashed) for a in self.agents}
        offroad = {self._agent_id[a]: not self._agent_vehicle[a].on_road for a in self.agents}
        leader, gap = _lane_leaders(lane, snapshot.s, length)  # arrays built here: no checks
        self._recorder.update(
            snapshot, violations, agent_ids, crashed=crashed, offroad=offroad, leaders=(leader, gap)
        )

        thw = _time_headway(gap, speed)
        lead_speed = np.where(leader >= 0, speed[np.maximum(leader, 0)], 0.0)
        ttc = np.where(leader >= 0, _time_to_collision(gap, speed, lead_speed), np.inf)
        boxes = self._tracker.boxes  # the A_ROW boxes of this step, snapshot order
        self._last_state = {
            "snapshot": snapshot,
            "position": position,
            "velocity": velocity,
            "acceleration": acceleration,
            "accel_long": accel_long,
            "row_of": row_of,
            "thw": thw,
            "ttc": ttc,
            "boxes": boxes,
            "violations": violations,
            "offroad": offroad,  # metrics id -> off the road (agents)
        }
        return self._last_state

    def _observations(self, state: dict[str, Any]) -> dict[str, np.ndarray]:
        rows = np.array([state["row_of"][self._agent_id[a]] for a in self.agents], dtype=np.int64)
        intention = self._intention(state["snapshot"]) if self._intention is not None else None
        obs = build_observations(
            rows,
            state["position"],
            state["velocity"],
            state["acceleration"],
            np.array([self._progress(a) for a in self.agents]),
            intention,
            self.config.observed_vehicles,
            self.config.observation_range_m,
        )
        return {a: obs[i] for i, a in enumerate(self.agents)}

    def _info(
        self, agent: str, state: dict[str, Any], terms: dict[str, float], arrived: bool
    ) -> dict[str, Any]:
        vid = self._agent_id[agent]
        k = state["row_of"][vid]
        vehicle = self._agent_vehicle[agent]
        counts = self._tracker.counts(vid)
        return {
            "arow_box": state["boxes"].corners[k].astype(np.float32),
            "arow_length_m": float(state["boxes"].length_m[k]),
            "row_violations": int(counts["committed"]),
            "row_violations_suffered": int(counts["suffered"]),
            "headway_intrusions": int(counts["headway_intrusions"]),
            "thw_s": float(state["thw"][k]),
            "ttc_s": float(state["ttc"][k]),
            "lane_index": int(vehicle.lane_index[2]),
            "target_lane_index": int(vehicle.target_lane_index[2]),
            "lanes_count": int(self.config.lanes_count),
            "lane_width_m": float(self.config.lane_width_m),
            "speed_mps": float(vehicle.speed),
            "progress_m": self._progress(agent),
            "crashed": bool(vehicle.crashed),
            "offroad": state["offroad"][vid],
            "arrived": bool(arrived),
            **{key: float(terms[key]) for key in ("r_v", "r_c", "r_s", "r_d", "r_t")},
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) of the road around the agents, A_ROW boxes drawn in."""
        from socialrow.envs.rendering import renderer_for

        self._viewer = renderer_for(self.render_mode, self._viewer)
        if self._viewer is None:
            return None
        state = self._last_state
        centre = (
            np.mean([self._agent_vehicle[a].position for a in self.agents], axis=0)
            if self.agents
            else np.mean([v.position for v in self.road.vehicles], axis=0)
        )
        agent_rows = {state["row_of"][self._agent_id[a]] for a in self.agents}
        return self._viewer.render(self.road, centre, state["boxes"].corners, agent_rows)

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_viewer"] = None
        return state


def _parse_action(agent: str, action: Any) -> tuple[int, float, float]:
    """Read ``{"maneuver", "control"}`` (or a flat ``[maneuver, steering, acceleration]``)."""
    if isinstance(action, dict):
        try:
            maneuver = int(np.asarray(action["maneuver"]).reshape(()))
            control = np.asarray(action["control"], dtype=np.float64).reshape(2)
        except (KeyError, ValueError, TypeError) as exc:
            raise ValueError(
                f"action for {agent} must be {{'maneuver': 0|1|2, 'control': [steering, accel]}}, "
                f"got {action!r}"
            ) from exc
    else:
        flat = np.asarray(action, dtype=np.float64).reshape(-1)
        if flat.shape != (3,):
            raise ValueError(f"action for {agent} must have 3 numbers, got {action!r}")
        maneuver, control = round(flat[0]), flat[1:]
    if maneuver not in (0, 1, 2):
        raise ValueError(
            f"maneuver for {agent} must be 0 (left), 1 (keep) or 2 (right), got {maneuver}"
        )
    if not np.all(np.isfinite(control)):
        raise ValueError(f"control for {agent} must be finite, got {control.tolist()}")
    return maneuver, float(control[0]), float(control[1])


__all__ = [
    "INFO_KEYS",
    "ROAD_LENGTH_M",
    "AgentVehicle",
    "HighwayParallelEnv",
    "IntentionModel",
    "make_network",
]
