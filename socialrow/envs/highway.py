"""socialrow's PettingZoo parallel env: controlled vehicles among highway-env traffic, any scenario.

=================  ==========================================================================
Agents             ``vehicle_0 … vehicle_{n-1}`` (``n_agents``)
Action             ``Dict(maneuver=Discrete(3), control=Box([-0.5, -5], [0.5, 5]))`` — see
                   :mod:`socialrow.envs.vehicles` for the exact semantics
Observation        ``Box(-inf, inf, (1 + K, 10), float32)`` — see :mod:`socialrow.envs.observation`
Reward             the SCE sum r_v + r_c + r_s + r_d + r_t (paper eq. 9–13), per agent
Termination        collision, leaving the road, or arrival (``highway``: after
                   ``route_length_m``; the other scenarios: at the end of the route)
Truncation         ``duration_s`` elapsed
Step               0.1 s (10 Hz simulation and decisions)
=================  ==========================================================================

The world is highway-env's: its ``Road`` on the scenario's ``RoadNetwork``
(:mod:`socialrow.envs.scenarios`: a straight motorway, an on-ramp merge, an intersection, a
roundabout, a small town), its ``IDMVehicle`` (IDM + MOBIL, yielding by lane priority on a
``RegulatedRoad``) traffic and its kinematic bicycle model. Every step, one frame of all
vehicles in lane-graph coordinates feeds the episode layer (:mod:`socialrow.envs.episode`):
observation, SCE reward, the metrics layer — every vehicle's A_ROW box (NPCs included), the
right-of-way violation events between all of them with the road's priority verdict, PET where
paths cross — termination and ``infos``.

``infos[agent]`` carries live metrics with fixed keys and numeric values
(:data:`~socialrow.envs.episode.INFO_KEYS`; torchrl's ``PettingZooWrapper`` turns them into
tensors): the A_ROW box corners, counts of violations committed/suffered, yield failures and
headway intrusions so far, THW and TTC to the leader along the path, PET, the leader's distance
and speed, whether the road's rules make the agent yield now, the lane, the lane count and
width of the agent's road (so that an agent can build its inputs for the road it is given),
speed, progress and the reward terms. The Table IV summary of a finished agent is in
:attr:`HighwayParallelEnv.episode_metrics`.
"""

from __future__ import annotations

import functools
import math
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle
from pettingzoo import ParallelEnv

from socialrow.envs.config import EnvConfig
from socialrow.envs.episode import INFO_KEYS, TERM_NAMES, AgentStatus, Episode, IntentionModel
from socialrow.envs.lane_graph import LaneFrame, LaneGraph
from socialrow.envs.observation import N_FEATURES
from socialrow.envs.scenarios import SCENARIOS, get_scenario
from socialrow.envs.scenarios.base import Scenario
from socialrow.envs.scenarios.highway import ROAD_LENGTH_M, make_network
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD, AgentVehicle
from socialrow.metrics.recorder import EpisodeMetrics


class HighwayParallelEnv(ParallelEnv[str, np.ndarray, dict[str, Any]]):
    """PettingZoo parallel env of any scenario on highway-env's engine (module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "socialrow_v0",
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
        self.scenario: Scenario = get_scenario(self.config.scenario)
        self.possible_agents = [f"vehicle_{i}" for i in range(self.config.n_agents)]
        self.agents: list[str] = []
        self._seed = seed
        self._rng: np.random.Generator | None = None
        self._road: Road | None = None
        self._graph: LaneGraph | None = None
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

    @property
    def episode(self) -> Episode:
        """The episode layer of the current episode (tracker, recorder, priority records)."""
        return self._episode

    def set_intention_model(self, model: IntentionModel | None) -> None:
        """Attach a model that fills every observation's intention slots SI_i (None detaches)."""
        self._intention = model
        if hasattr(self, "_episode"):
            self._episode.intention = model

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
        scenario = self.scenario
        self._road = scenario.make_road(cfg, np.random.RandomState(int(rng.integers(2**31 - 1))))
        agent_vehicles, _ = scenario.populate(self._road, cfg, rng, cfg.total_vehicles)
        self._agent_vehicle = dict(zip(self.possible_agents, agent_vehicles, strict=True))
        self._next_id = 0
        for vehicle in self._road.vehicles:
            self._assign_id(vehicle)
        if self._graph is None or self._graph.network is not self._road.network:
            self._graph = _lane_graph(scenario, self._road)
        self._episode = Episode(
            cfg,
            self.possible_agents,
            priorities=scenario.has_priorities,
            zones=self._graph.zones,
            scenario_index=SCENARIOS.index(scenario.name),
        )
        self._episode.intention = self._intention
        self._episode.start({a: v.metrics_id for a, v in self._agent_vehicle.items()})
        self.agents = list(self.possible_agents)
        self._steps = 0
        self._finished = 0
        self.episode_metrics = self._episode.episode_metrics
        state = self._observe_world()
        status = self._status(state)
        return self._episode.observations(state, status), self._episode.infos(state, status)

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
            maneuver, steering, acceleration = parse_action(agent, action)
            self._agent_vehicle[agent].command(maneuver, steering, acceleration)
        # highway-env's AbstractEnv._simulate with one frame per decision:
        self._road.act()
        self._road.step(cfg.dt_s)
        self._steps += 1
        live = [self._agent_vehicle[a] for a in self.agents]
        assert self._rng is not None
        # agents that finished leave the road and are not replaced
        wanted = cfg.vehicles_at(self.time_s) - self._finished
        for vehicle in self.scenario.maintain(self._road, cfg, self._rng, live, wanted):
            self._assign_id(vehicle)
        state = self._observe_world()
        out = self._episode.outputs(state, self._status(state))
        _, _, terminations, truncations, infos = out
        finished = [a for a in self.agents if terminations[a] or truncations[a]]
        if finished:
            self._episode.finish({a: bool(infos[a]["arrived"]) for a in finished})
            for agent in finished:
                vehicle = self._agent_vehicle[agent]
                if vehicle in self._road.vehicles:
                    self._road.vehicles.remove(vehicle)
            if hasattr(self._road, "invalidate"):
                self._road.invalidate()
            self._finished += len(finished)
            self.agents = list(self._episode.agents)
        return out

    # ------------------------------------------------------------------ internals
    def _assign_id(self, vehicle: Vehicle) -> None:
        """Give a (new or recycled) vehicle a fresh metrics id, stored on the vehicle."""
        vehicle.metrics_id = self._next_id
        self._next_id += 1

    def _observe_world(self) -> dict[str, Any]:
        """One frame of every vehicle, the episode layer's metrics on it."""
        road = self.road
        vehicles = road.vehicles
        assert self._graph is not None
        ids = np.fromiter((v.metrics_id for v in vehicles), dtype=np.int64, count=len(vehicles))
        frame = self.scenario.lane_frame(vehicles, self._graph)
        density = len(vehicles) / self._road_length_km()  # the live density [veh/km]
        live = self._live_vehicles()
        crashed = {v.metrics_id: bool(v.crashed) for v in live}
        offroad = {v.metrics_id: not v.on_road for v in live}
        self._offroad = offroad
        self._last_state = self._episode.observe(self.time_s, ids, frame, density, crashed, offroad)
        return self._last_state

    def _road_length_km(self) -> float:
        return self.config.road_length_m / 1000.0

    def _live_vehicles(self) -> list[AgentVehicle]:
        return [self._agent_vehicle[a] for a in self.agents]

    def _status(self, state: dict[str, Any]) -> AgentStatus:
        """What the road says of the live agents (:class:`AgentStatus`)."""
        cfg = self.config
        scenario = self.scenario
        vehicles = self._live_vehicles()
        n = len(vehicles)
        crashed = np.array([bool(v.crashed) for v in vehicles], dtype=bool)
        offroad = np.array([self._offroad[v.metrics_id] for v in vehicles], dtype=bool)
        progress = np.array([scenario.progress_m(v) for v in vehicles], dtype=np.float64)
        done = np.array([scenario.arrived(v, cfg) for v in vehicles], dtype=bool)
        arrived = done & ~crashed & ~offroad if self._steps else np.zeros(n, dtype=bool)
        roads = [scenario.road_at(v) for v in vehicles]
        network = self.road.network
        return AgentStatus(
            crashed=crashed,
            offroad=offroad,
            arrived=arrived,
            progress_m=progress,
            lateral_m=np.array([scenario.lateral_m(v) for v in vehicles], dtype=np.float64),
            lane_index=np.array([v.lane_index[2] for v in vehicles], dtype=np.int64),
            target_lane_index=np.array([v.target_lane_index[2] for v in vehicles], np.int64),
            lanes_count=np.array([r[0] for r in roads], dtype=np.int64),
            lane_width_m=np.array([r[1] for r in roads], dtype=np.float64),
            lane_straight=np.array(
                [isinstance(network.get_lane(v.lane_index), StraightLane) for v in vehicles],
                dtype=bool,
            ),
            speed_mps=np.array([float(v.speed) for v in vehicles], dtype=np.float64),
            must_yield=np.array([bool(getattr(v, "is_yielding", False)) for v in vehicles]),
        )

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
        agent_rows = {state["row_of"][self._agent_vehicle[a].metrics_id] for a in self.agents}
        return self._viewer.render(
            self.road,
            centre,
            state["boxes"].corners,
            agent_rows,
            scenario=self.config.scenario,
            events=state["violations"],
        )

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_viewer"] = None
        return state


_GRAPHS: dict[int, tuple[Any, LaneGraph]] = {}


def _lane_graph(scenario: Scenario, road: Road) -> LaneGraph:
    """The lane graph of a road's network, cached per network object (the conflict-zone
    search is done once per network a scenario shares between its roads)."""
    key = id(road.network)
    hit = _GRAPHS.get(key)
    if hit is not None and hit[0] is road.network:
        return hit[1]
    graph = LaneGraph(
        road.network,
        path_lanes=scenario.path_lanes,
        zones=scenario.has_priorities,
    )
    if scenario.shares_network:
        _GRAPHS[key] = (road.network, graph)
    return graph


_FLOAT_CONTROLS = (np.dtype(np.float32), np.dtype(np.float64))
"""Control dtypes whose ``tolist()`` are the float64 values ``parse_action`` reads."""


def _is_agent_action(action: dict[str, Any]) -> bool:
    """Whether ``action`` is ``{"maneuver": int, "control": (2,) float32/64 array}``, which
    ``parse_action`` reads as it is (``tolist`` gives the float64 values exactly)."""
    control = action.get("control")
    return (
        type(action.get("maneuver")) is int
        and type(control) is np.ndarray
        and control.shape == (2,)
        and control.dtype in _FLOAT_CONTROLS
    )


def parse_action(agent: str, action: Any) -> tuple[int, float, float]:
    """Read ``{"maneuver", "control"}`` (or a flat ``[maneuver, steering, acceleration]``)."""
    if type(action) is dict and _is_agent_action(action):
        # the agents' own actions (make_action: an int and a float32 pair): the values of
        # the general path below without its ~10 NumPy calls per agent and step
        maneuver, control = action["maneuver"], action["control"]
    elif isinstance(action, dict):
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
    steering, acceleration = control.tolist()
    if not (math.isfinite(steering) and math.isfinite(acceleration)):
        raise ValueError(f"control for {agent} must be finite, got {control.tolist()}")
    return maneuver, steering, acceleration


RoadParallelEnv = HighwayParallelEnv
"""The env's name for what it is: any scenario, highway-env's engine."""

__all__ = [
    "INFO_KEYS",
    "ROAD_LENGTH_M",
    "TERM_NAMES",
    "AgentVehicle",
    "HighwayParallelEnv",
    "IntentionModel",
    "LaneFrame",
    "RoadParallelEnv",
    "make_network",
    "parse_action",
]
