"""The network scenarios (merge, intersection, roundabout, town) as a PettingZoo env on arrays.

:class:`VectorizedNetworkEnv` is the highway-env engine's
:class:`~socialrow.envs.highway.HighwayParallelEnv` with the world held as arrays (one
:class:`~.graph_world.GraphWorld` world): the same agents, spaces, observation, reward,
terminations, ``infos`` keys and ``episode_metrics``, from the same episode layer
(:class:`~socialrow.envs.episode.Episode`), and with the same seed the same episode:

* reset: the scenario's own ``make_road`` and ``populate`` on a highway-env road (the same
  generators, the same draws), read into the arrays (:func:`~.graph_state.load_road`) and
  dropped;
* step: ``RegulatedRoad.act(); RegulatedRoad.step(dt)`` on the arrays
  (:meth:`GraphWorld.step <socialrow.envs.vectorized.graph_world.GraphWorld.step>`), then
  ``NetworkScenario.maintain`` on the arrays with the same draws
  (:func:`~.graph_traffic.maintain_world`);
* observe: the frame of :meth:`LaneGraph.frame <socialrow.envs.lane_graph.LaneGraph.frame>`
  and the agents' status from the arrays (:mod:`.graph_frame`, :mod:`.graph_traffic`).

``env.road`` is a *view*: a highway-env ``RegulatedRoad`` rebuilt from the arrays on each access
(for drawing and inspection; changing it does not change the world).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium
import numpy as np
from highway_env.road.road import Road

from socialrow.envs.config import EnvConfig
from socialrow.envs.episode import AgentStatus, Episode, LeanRoadMetrics
from socialrow.envs.highway import HighwayParallelEnv, _lane_graph, parse_action
from socialrow.envs.lane_graph import LaneFrame, LaneGraph
from socialrow.envs.scenarios import SCENARIOS, get_scenario
from socialrow.envs.scenarios.network import NetworkScenario
from socialrow.envs.vectorized.graph_episode import WorldFrame, world_frame
from socialrow.envs.vectorized.graph_frame import FrameTables, frame_tables
from socialrow.envs.vectorized.graph_state import load_road, road_view
from socialrow.envs.vectorized.graph_traffic import TrafficTables, maintain_world
from socialrow.envs.vectorized.graph_world import GraphWorld

if TYPE_CHECKING:
    from socialrow.envs.vectorized.network_row_layer import NetworkRowLayer


class NetworkWorldEpisode:
    """World ``b`` of a :class:`GraphWorld`: its traffic and its agents' episode (the
    highway-env engine's ``reset``/``step`` logic on the arrays, see the module docstring).

    Args:
        world: the worlds (one network).
        b: this world.
        config: the env configuration (a network scenario).
        agent_names: ``vehicle_0 …``.
        traffic: the scenario's :class:`TrafficTables` (shared by the worlds).
    """

    def __init__(
        self,
        world: GraphWorld,
        b: int,
        config: EnvConfig,
        agent_names: list[str],
        traffic: TrafficTables,
    ) -> None:
        self.world = world
        self.b = b
        self.config = config
        self.scenario = get_scenario(config.scenario)
        self.possible_agents = list(agent_names)
        self.traffic = traffic
        self.agents: list[str] = []
        self.agent_slot: dict[str, int] = {}
        self.intention: Any = None
        self.episode_metrics: dict[str, Any] = {}
        self.steps = 0
        self._graph: LaneGraph | None = None
        self._frame_tables: FrameTables | None = None
        self._np_random: np.random.RandomState | None = None
        self._rng: np.random.Generator | None = None
        self.last: dict[str, Any] = {}
        self.lean = False
        """Run the episode layer without the A_ROW layer (:class:`LeanRoadMetrics`:
        ``vector_env(..., metrics=False)``), taken up at the next :meth:`reset`."""
        self.row: NetworkRowLayer | None = None
        """The batched tracker and priority layer of all worlds (set by
        :class:`~.network_vector.NetworkVectorEnv`; None: this world's own ``RoadMetrics``),
        taken up at the next :meth:`reset`."""
        self.frame: tuple[LaneFrame, np.ndarray] | None = None
        """The frame of the last :meth:`advance` (or reset) and each row's slot."""
        self.offroad = np.zeros(len(self.possible_agents), dtype=bool)
        """``(A,)`` whether each live agent is off the road in :attr:`frame` (agent order)."""
        self._where: WorldFrame | None = None
        """What :meth:`_frame` read of the world with :attr:`frame` (its agents' columns)."""
        self._live = np.zeros(0, dtype=np.int64)
        """``(A,)`` the live agents' slots (:attr:`agents` order), kept with :attr:`agents`."""
        self._live_rows: list[int] = []
        """Each live agent's index in :attr:`possible_agents`."""

    @property
    def time_s(self) -> float:
        """Simulated time since reset [s]."""
        return self.steps * self.config.dt_s

    def reset(
        self, rng: np.random.Generator
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """A new episode from ``rng`` (the highway-env engine's draws); first outputs."""
        cfg, scenario, b = self.config, self.scenario, self.b
        self._rng = rng
        road = scenario.make_road(cfg, np.random.RandomState(int(rng.integers(2**31 - 1))))
        agent_vehicles, _ = scenario.populate(road, cfg, rng, cfg.total_vehicles)
        for k, vehicle in enumerate(road.vehicles):
            vehicle.metrics_id = k
        self.next_id = len(road.vehicles)
        lanes = self.world.lanes
        load_road(self.world.state, b, road, lanes)
        slot_of = {id(v): k for k, v in enumerate(road.vehicles)}
        self.agent_slot = {
            a: slot_of[id(v)] for a, v in zip(self.possible_agents, agent_vehicles, strict=True)
        }
        self._np_random = road.np_random  # randomize_behavior's generator of later spawns
        if self._graph is None or self._graph.network is not road.network:
            self._graph = _lane_graph(scenario, road)
            self._frame_tables = frame_tables(lanes, self._graph)
        assert self._graph is not None
        self.episode = Episode(
            cfg,
            self.possible_agents,
            priorities=scenario.has_priorities,
            zones=self._graph.zones,
            scenario_index=SCENARIOS.index(scenario.name),
        )
        self.episode.intention = self.intention
        if self.lean:
            self.episode.metrics = LeanRoadMetrics(
                cfg.arow,
                cfg.dt_s,
                priorities=False,
                zones=None,
                attribution=self.episode.attribution,
            )
        elif self.row is not None:  # the batched layer's view of this world
            self.row.reset_world(
                b, np.array([self.agent_slot[a] for a in self.possible_agents], dtype=np.int64)
            )
            self.episode.metrics = self.row.view(b, self.episode.zones)
        s = self.world.state
        self.episode.start({a: int(s.ids[b, k]) for a, k in self.agent_slot.items()})
        self.agents = list(self.possible_agents)
        self._agents_changed()
        self.steps = 0
        self._finished = 0
        self.episode_metrics = self.episode.episode_metrics
        state = self._observe()
        status = self._status()
        return self.episode.observations(state, status), self.episode.infos(state, status)

    def command(self, actions: dict[str, Any]) -> None:
        """Store the live agents' actions (others are ignored, as torchrl sends them)."""
        for agent, action in actions.items():
            if agent not in self.agents:
                continue
            maneuver, steering, acceleration = parse_action(agent, action)
            self.world.command(self.b, self.agent_slot[agent], maneuver, steering, acceleration)

    def after_step(
        self,
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """The traffic and the outputs of the step the world has just made."""
        self.advance()
        return self.respond()

    def advance(self) -> None:
        """The traffic after the step the world has just made, and its frame (the first half
        of :meth:`after_step`: the batched layer runs between the halves)."""
        cfg, b = self.config, self.b
        self.steps += 1
        assert self._rng is not None and self._np_random is not None
        wanted = cfg.vehicles_at(self.time_s) - self._finished
        s = self.world.state
        for slot in maintain_world(
            s, b, self.traffic, cfg, self._rng, self._np_random, self._live, wanted
        ):
            s.ids[b, slot] = self.next_id
            self.next_id += 1
        self._frame()

    def respond(
        self,
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """The outputs of the step on the frame of :meth:`advance` (the second half of
        :meth:`after_step`)."""
        b = self.b
        s = self.world.state
        state = self._observe_frame()
        out = self.episode.outputs(state, self._status())
        _, _, terminations, truncations, infos = out
        finished = [a for a in self.agents if terminations[a] or truncations[a]]
        if finished:
            self.episode.finish({a: bool(infos[a]["arrived"]) for a in finished})
            for agent in finished:
                s.alive[b, self.agent_slot[agent]] = False  # off the road
                s.order[b, self.agent_slot[agent]] = -1
            self._finished += len(finished)
            self.agents = list(self.episode.agents)
            self._agents_changed()
        return out

    def _agents_changed(self) -> None:
        """Refresh :attr:`_live` and :attr:`_live_rows` after :attr:`agents` changed."""
        self._live = np.array([self.agent_slot[a] for a in self.agents], dtype=np.int64)
        self._live_rows = [self.possible_agents.index(a) for a in self.agents]

    def _observe(self) -> dict[str, Any]:
        """One frame of every vehicle from the arrays, the episode layer's metrics on it."""
        self._frame()
        return self._observe_frame()

    def _frame(self) -> None:
        """One frame of every vehicle from the arrays (:attr:`frame`), the live agents'
        place on the road (:attr:`offroad`), their route progress and the columns
        :meth:`_status` reads (one compiled call: :func:`~.graph_episode.world_frame`)."""
        assert self._frame_tables is not None
        where = world_frame(
            self.world.state,
            self.b,
            self._live,
            self.world.lanes,
            self._frame_tables,
            self.scenario.path_lanes,
        )
        self._where = where
        self.frame = (where.frame, where.slots)
        self.offroad = np.zeros(len(self.possible_agents), dtype=bool)
        self.offroad[self._live_rows] = ~where.road.on_road

    def _observe_frame(self) -> dict[str, Any]:
        """The episode layer's metrics on :attr:`frame` (the batched layer's results where
        it runs; it advances this world alone when :meth:`advance` was not followed by its
        update, as after a reset)."""
        s, b = self.world.state, self.b
        assert self.frame is not None and self._where is not None
        frame, slots = self.frame
        where = self._where
        self.rows = slots
        density = slots.shape[0] / (self.config.road_length_m / 1000.0)
        agent_ids = where.agent_ids.tolist()
        crashed = dict(zip(agent_ids, where.crashed.tolist(), strict=True))
        offroad = dict(zip(agent_ids, (~where.road.on_road).tolist(), strict=True))
        if self.row is not None and not self.row.fresh[b]:
            worlds = s.shape[0]
            only = np.zeros(worlds, dtype=bool)
            only[b] = True
            frames: list[tuple[LaneFrame, np.ndarray] | None] = [None] * worlds
            frames[b] = self.frame
            off = np.zeros((worlds, self.offroad.shape[0]), dtype=bool)
            off[b] = self.offroad
            self.row.update(only, frames, np.full(worlds, self.time_s), off)
        self.last = self.episode.observe(self.time_s, where.ids, frame, density, crashed, offroad)
        return self.last

    def _status(self) -> AgentStatus:
        """The live agents' :class:`AgentStatus` from the arrays (read with :attr:`frame`)."""
        assert self._where is not None
        where = self._where
        road = where.road
        crashed = where.crashed
        offroad = ~road.on_road
        n = crashed.shape[0]
        arrived = where.at_end & ~crashed & ~offroad if self.steps else np.zeros(n, dtype=bool)
        return AgentStatus(
            crashed=crashed,
            offroad=offroad,
            arrived=arrived,
            progress_m=where.progress_m,
            lateral_m=road.lateral_m,
            lane_index=road.lane_id,
            target_lane_index=road.target_lane_id,
            lanes_count=road.lanes_count,
            lane_width_m=road.lane_width_m,
            lane_straight=road.lane_straight,
            speed_mps=where.speed_mps,
            must_yield=where.yielding,
        )


class VectorizedNetworkEnv(HighwayParallelEnv):
    """PettingZoo parallel env of a network scenario on the vectorized engine (one world)."""

    def __init__(
        self,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        seed: int | None = None,
    ) -> None:
        super().__init__(config, render_mode=render_mode, seed=seed)
        if not isinstance(self.scenario, NetworkScenario):
            raise ValueError(f"{self.scenario.name!r} is not a network scenario")
        self._world = make_graph_world(self.config, 1)
        self._world_episode = NetworkWorldEpisode(
            self._world,
            0,
            self.config,
            self.possible_agents,
            TrafficTables.for_scenario(self.scenario, self._world.lanes),
        )
        self._started = False

    @property
    def road(self) -> Road:
        """A highway-env ``RegulatedRoad`` view of the vehicles (rebuilt from the arrays)."""
        if not self._started:
            raise RuntimeError("call reset() before accessing the road")
        return road_view(self._world.state, 0, self._world.network, self._world.lanes)

    @property
    def episode(self) -> Episode:
        """The episode layer of the current episode."""
        return self._world_episode.episode

    @property
    def world(self) -> GraphWorld:
        """The underlying one-world :class:`GraphWorld`."""
        return self._world

    @property
    def time_s(self) -> float:
        """Simulated time since reset [s]."""
        return self._world_episode.time_s if self._started else 0.0

    def set_intention_model(self, model: Any) -> None:
        """Attach a model that fills every observation's intention slots SI_i (None detaches)."""
        self._intention = model
        self._world_episode.intention = model
        if self._started:
            self._world_episode.episode.intention = model

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None or self._rng is None:
            self._rng, _ = gymnasium.utils.seeding.np_random(
                seed if seed is not None else self._seed
            )
        assert self._rng is not None
        out = self._world_episode.reset(self._rng)
        self._started = True
        self.agents = list(self._world_episode.agents)
        self.episode_metrics = self._world_episode.episode_metrics
        return out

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
        self._world_episode.command(actions)
        self._world.step()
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
        episode = self._world_episode
        state = episode.last
        s = self._world.state
        live = [episode.agent_slot[a] for a in episode.agents]
        if live:
            centre = np.array([s.x[0, live].mean(), s.y[0, live].mean()])
        else:
            centre = np.mean([v.position for v in road.vehicles], axis=0)
        # the last step's boxes of the vehicles still on the road, in the view's list order
        row_of = {int(k): r for r, k in enumerate(episode.rows.tolist())}
        on_road = [k for k in s.listed(0).tolist() if k in row_of]
        corners = state["boxes"].corners[[row_of[k] for k in on_road]]
        agent_rows = {r for r, k in enumerate(on_road) if k in live}
        return self._viewer.render(
            road,
            centre,
            corners,
            agent_rows,
            scenario=self.config.scenario,
            events=state["violations"],
        )


def make_graph_world(config: EnvConfig, num_worlds: int) -> GraphWorld:
    """``num_worlds`` worlds of the network scenario ``config.scenario``, with room for every
    vehicle its road can hold."""
    scenario = get_scenario(config.scenario)
    assert isinstance(scenario, NetworkScenario)
    route_size = max(len(route) for route in scenario.routes)
    # the road's capacity, the agents, and one step's spawns before the leavers go
    slots = scenario.capacity(config) + config.n_agents + 8
    return GraphWorld(scenario.geometry.template, num_worlds, slots, route_size, config.dt_s)


__all__ = ["NetworkWorldEpisode", "VectorizedNetworkEnv", "make_graph_world"]
