"""The ``highway`` scenario as a PettingZoo ``ParallelEnv`` on the vectorized engine (B = 1).

Same agents, spaces, observation, action, reward, terminations, ``infos`` keys and
``episode_metrics`` as :class:`socialrow.envs.highway.HighwayParallelEnv` (it is a subclass
that replaces the highway-env road by one :class:`~.world.BatchedWorld` world); with the same
seed it starts from the same vehicles, and its IDM/MOBIL traffic, agent controller and
kinematics are highway-env's formulas (see :mod:`socialrow.envs.vectorized`).

``env.road`` is a *view*: a highway-env ``Road`` rebuilt from the arrays on each access (for
drawing and inspection; changing it does not change the world).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.highway import HighwayParallelEnv, IntentionModel, parse_action
from socialrow.envs.vectorized.episode import WorldEpisode
from socialrow.envs.vectorized.world import BatchedWorld, make_network
from socialrow.envs.vehicles import AgentVehicle


def road_view(world: BatchedWorld, b: int) -> Road:
    """A highway-env ``Road`` holding world ``b``'s vehicles on the road (list order).

    NPCs become ``IDMVehicle`` s and agents ``AgentVehicle`` s with the arrays' position,
    heading, speed, lanes, ``crashed`` flag and a ``metrics_id``; the road is not stepped.
    """
    s = world.state
    road = Road(network=make_network(world.config), np_random=np.random.RandomState(0))
    for k in np.nonzero(s.alive[b])[0].tolist():
        position = [float(s.x[b, k]), float(s.y[b, k])]
        cls = AgentVehicle if s.is_agent[b, k] else IDMVehicle
        vehicle = cls(road, position, float(s.heading[b, k]), float(s.speed[b, k]))
        vehicle.lane_index = ("0", "1", int(s.lane[b, k]))
        vehicle.lane = road.network.get_lane(vehicle.lane_index)
        vehicle.target_lane_index = ("0", "1", int(s.target_lane[b, k]))
        vehicle.target_speed = float(s.target_speed[b, k])
        vehicle.crashed = bool(s.crashed[b, k])
        vehicle.metrics_id = int(s.ids[b, k])
        road.vehicles.append(vehicle)
    return road


class VectorizedHighwayEnv(HighwayParallelEnv):
    """PettingZoo parallel env of the ``highway`` scenario on the vectorized engine."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(config, render_mode=render_mode, seed=seed)
        self._world = BatchedWorld(self.config, 1)
        self._world_episode = WorldEpisode(self._world, 0, self.possible_agents)
        self._started = False

    @property
    def road(self) -> Road:
        """A highway-env ``Road`` view of the vehicles (rebuilt from the arrays)."""
        if not self._started:
            raise RuntimeError("call reset() before accessing the road")
        return road_view(self._world, 0)

    @property
    def episode(self) -> Any:
        """The episode layer of the current episode (:class:`~socialrow.envs.episode.Episode`)."""
        return self._world_episode.layer

    @property
    def world(self) -> BatchedWorld:
        """The underlying one-world :class:`BatchedWorld`."""
        return self._world

    @property
    def time_s(self) -> float:
        """Simulated time since reset [s]."""
        return self._world_episode.steps * self.config.dt_s if self._started else 0.0

    def set_intention_model(self, model: IntentionModel | None) -> None:
        """Attach a model that fills every observation's intention slots SI_i (None detaches)."""
        self._intention = model
        self._world_episode.intention = model

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None or self._rng is None:
            self._rng, _ = gymnasium.utils.seeding.np_random(
                seed if seed is not None else self._seed
            )
        assert self._rng is not None
        self._world.reset_world(0, self._rng)
        self._started = True
        observations, infos = self._world_episode.reset()
        self.agents = list(self._world_episode.agents)
        self.episode_metrics = self._world_episode.episode_metrics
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
        if not self._started:
            raise RuntimeError("call reset() before step()")
        world = self._world
        maneuver = world.maneuver.copy()
        steering = world.steering_offset_rad.copy()
        acceleration = world.acceleration_mps2.copy()
        for agent, action in actions.items():
            if agent not in self.agents:
                continue  # actions for finished agents are ignored (torchrl sends them)
            i = self.possible_agents.index(agent)
            maneuver[0, i], steering[0, i], acceleration[0, i] = parse_action(agent, action)
        world.command(maneuver, steering, acceleration)
        world.step()
        out = self._world_episode.after_step()
        self.agents = list(self._world_episode.agents)
        self.episode_metrics = self._world_episode.episode_metrics
        return out

    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) of the road around the agents, A_ROW boxes drawn in."""
        from socialrow.envs.rendering import renderer_for

        self._viewer = renderer_for(self.render_mode, self._viewer)
        if self._viewer is None:
            return None
        road = self.road
        last = self._world_episode.last
        live = [self._world_episode._slot[a] for a in self.agents]
        s = self._world.state
        if live:
            centre = np.array([s.x[0, live].mean(), s.y[0, live].mean()])
        else:
            centre = np.array([np.mean([v.position[0] for v in road.vehicles]), 0.0])
        # boxes of the last step, restricted to the vehicles still on the road (road order)
        row_of_slot = {k: r for r, k in enumerate(last["rows"].tolist())}
        on_road_slots = np.nonzero(s.alive[0])[0].tolist()
        corners = last["boxes"].corners[[row_of_slot[k] for k in on_road_slots]]
        agent_rows = {r for r, k in enumerate(on_road_slots) if k in live}
        return self._viewer.render(road, centre, corners, agent_rows, events=last["violations"])
