"""One world's episode bookkeeping: observation, SCE reward, metrics and infos of its agents.

:class:`WorldEpisode` reads world ``b`` of a :class:`~.world.BatchedWorld` after each step and
produces exactly what ``HighwayParallelEnv`` produces from its highway-env road, with the very
same episode layer (:class:`socialrow.envs.episode.Episode`): one frame of the vehicles on the
road (list order, metrics ids) in lane-graph coordinates, the metrics layer on it, the Table I
observation, the SCE reward (eq. 9–13) and the ``infos`` keys of
:data:`socialrow.envs.episode.INFO_KEYS`. Terminations (collision, off-road,
arrival after ``route_length_m``) and truncation (``duration_s``) follow the same rules;
finished agents are taken off the road (their slot is marked dead).
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from highway_env.road.lane import AbstractLane

from socialrow.envs.episode import TERM_NAMES, AgentStatus, Episode, IntentionModel
from socialrow.envs.lane_graph import LaneFrame
from socialrow.envs.vectorized.kernels import world_frame
from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.world import BatchedWorld
from socialrow.metrics.recorder import EpisodeMetrics


class WorldEpisode:
    """Episode state of world ``b`` of ``world`` (see the module docstring): the shared
    :class:`~socialrow.envs.episode.Episode` layer fed from the world's arrays.

    Args:
        world: the batched world.
        b: the world's index.
        agent_names: ``vehicle_0 …`` in agent order.
    """

    def __init__(self, world: BatchedWorld, b: int, agent_names: list[str]) -> None:
        self.world = world
        self.b = b
        self.possible_agents = list(agent_names)
        self.layer = Episode(world.config, self.possible_agents)
        self.last: dict[str, Any] = {}
        self._slots_of: tuple[tuple[str, ...], np.ndarray] | None = None
        self._start_x_cache: tuple[tuple[str, ...], np.ndarray] | None = None
        self._vids_cache: tuple[tuple[str, ...], list[int]] | None = None
        self._agent_columns: tuple[dict[str, Any], np.ndarray, np.ndarray, np.ndarray] | None
        self._agent_columns = None
        self._road_km = world.config.road_length_m / 1000.0
        length = float(AbstractLane.VEHICLE_LENGTH)
        # on_road's bounds, computed as kinematics.on_road computes them
        self._on_road_bounds = (
            world.lane_width_m / 2, -length, world.lane_length_m + length
        )  # fmt: skip

    @property
    def agents(self) -> list[str]:
        """The live agents."""
        return self.layer.agents

    @property
    def episode_metrics(self) -> dict[str, EpisodeMetrics]:
        """Table IV metrics of each agent whose episode has ended."""
        return self.layer.episode_metrics

    @property
    def intention(self) -> IntentionModel | None:
        """The intention model filling the observations' SI slots (None: zeros)."""
        return self.layer.intention

    @intention.setter
    def intention(self, model: IntentionModel | None) -> None:
        self.layer.intention = model

    @property
    def steps(self) -> int:
        """Steps since reset."""
        return self.layer.steps

    # ------------------------------------------------------------------ reset / step
    def reset(self) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start the episode on the freshly spawned world ``b``; first observations and infos."""
        s, b = self.world.state, self.b
        slots = self.world.agent_slots[b]
        self._slot = dict(zip(self.possible_agents, slots.tolist(), strict=True))
        self._slots_of = self._start_x_cache = self._vids_cache = None
        # the config's road length is a property that asks the scenario: read once an episode
        self._road_km = self.world.config.road_length_m / 1000.0
        self._start_x = {a: float(s.x[b, k]) for a, k in self._slot.items()}
        self.layer.start({a: int(s.ids[b, k]) for a, k in self._slot.items()})
        state = self._observe(0)
        status = self._status(state, stepped=False)
        return self.layer.observations(state, status), self.layer.infos(state, status)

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
        state = self._observe(self.layer.steps + 1)  # outputs() counts the step
        out = self.layer.outputs(state, self._status(state, stepped=True))
        _, _, terminations, truncations, infos = out
        self.finish(
            {a: bool(infos[a]["arrived"]) for a in self.agents if terminations[a] or truncations[a]}
        )
        return out

    def finish(self, arrived: dict[str, bool]) -> None:
        """Close the episodes of the agents in ``arrived`` (agent -> whether it arrived):
        their :class:`EpisodeMetrics`, and their vehicles leave the road."""
        for agent in self.layer.finish(arrived):
            # off the road, as road.vehicles.remove
            self.world.state.alive[self.b, self._slot[agent]] = False

    # ------------------------------------------------------------------ internals
    def _observe(self, steps: int, kinematics: bool = True) -> dict[str, Any]:
        """The frame of the vehicles on the road after ``steps`` steps, through the episode
        layer's metrics."""
        cfg = self.world.config
        s, b = self.world.state, self.b
        agents, slots = self._agent_slots()
        # the live slots' columns and the agents' in one compiled pass (views of its blocks)
        rows, columns, int_columns, agent, agent_int, agent_flags = world_frame(
            s.alive[b], s.x[b], s.y[b], s.heading[b], s.speed[b], s.lane[b], s.ids[b],
            s.target_lane[b], s.crashed[b], slots, self._start_x_of(agents),
            self.world.lane_width_m, *self._on_road_bounds,
        )  # fmt: skip
        n = rows.size
        x, y, heading, speed, x_along = columns
        lane, ids = int_columns
        const = _constants(n)
        frame = LaneFrame(
            x=x,
            y=y,
            heading=heading,
            speed=speed,
            length=const["length"],
            width=const["width"],
            lane=lane,
            s=x_along,
            priority=const["priority"],
            changing=const["changing"],
            path_codes=lane[:, None],
            path_offsets=const["offsets"],
            path_max_s=const["max_s"],
            road=const["road"],
        )
        # on the road and crashed: only the live agents' are read (their slots are alive)
        crashed_agents, agent_on_road = agent_flags
        vids = self._vids_of(agents)
        crashed = dict(zip(vids, crashed_agents.tolist(), strict=True))
        offroad = dict(zip(vids, (~agent_on_road).tolist(), strict=True))
        density = n / self._road_km
        state = self.layer.observe(
            steps * cfg.dt_s, ids, frame, density, crashed, offroad, kinematics
        )
        state.update(rows=rows, agent_on_road=(agents, agent_on_road))
        self.last = state
        # the agents' columns for _status, which reads them for this very state
        self._agent_columns = (state, agent, agent_int, crashed_agents)
        return state

    def _agent_slots(self) -> tuple[tuple[str, ...], np.ndarray]:
        """The live agents and their slots (kept until the agents change)."""
        agents = tuple(self.agents)
        hit = self._slots_of
        if hit is None or hit[0] != agents:
            hit = self._slots_of = (
                agents, np.array([self._slot[a] for a in agents], dtype=np.int64)
            )  # fmt: skip
        return hit

    def _start_x_of(self, agents: tuple[str, ...]) -> np.ndarray:
        """The x at reset of ``agents`` [m] (kept until the agents change)."""
        hit = self._start_x_cache
        if hit is None or hit[0] != agents:
            hit = self._start_x_cache = (
                agents, np.array([self._start_x[a] for a in agents], dtype=np.float64)
            )  # fmt: skip
        return hit[1]

    def _vids_of(self, agents: tuple[str, ...]) -> list[int]:
        """The metrics ids of ``agents`` (kept until the agents change)."""
        hit = self._vids_cache
        if hit is None or hit[0] != agents:
            hit = self._vids_cache = (agents, [self.layer.agent_id[a] for a in agents])
        return hit[1]

    def _status(self, state: dict[str, Any], stepped: bool) -> AgentStatus:
        """The live agents' :class:`AgentStatus` from the arrays."""
        cfg = self.world.config
        agents, slots = self._agent_slots()
        on_road_agents, agent_on_road = state["agent_on_road"]
        assert on_road_agents == agents, "the status of the agents the frame was observed for"
        assert self._agent_columns is not None, "observe before the status"
        observed, agent, agent_int, crashed = self._agent_columns
        assert observed is state, "the status of the frame last observed"
        a = slots.size
        offroad = ~agent_on_road
        lateral, speed, progress = agent
        arrived = (
            (progress >= cfg.route_length_m) & ~crashed & ~offroad
            if stepped
            else np.zeros(a, dtype=bool)
        )
        return AgentStatus(
            crashed=crashed,
            offroad=offroad,
            arrived=arrived,
            progress_m=progress,
            lateral_m=lateral,
            lane_index=agent_int[0],
            target_lane_index=agent_int[1],
            speed_mps=speed,
            **_status_constants(a, self.world.lanes_count, self.world.lane_width_m),
        )


@functools.cache
def _constants(n: int) -> dict[str, Any]:
    """The frame columns that are the same for every highway world of ``n`` vehicles (read
    only: the metrics layer never writes them)."""
    out: dict[str, Any] = {
        "length": np.full(n, LENGTH_M),
        "width": np.full(n, WIDTH_M),
        "priority": np.zeros(n, dtype=np.int64),
        "changing": np.zeros(n, dtype=bool),
        "offsets": np.zeros((n, 1)),
        "max_s": np.full((n, 1), np.inf),
        "road": [("0", "1")] * n,
    }
    for value in out.values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return out


@functools.cache
def _status_constants(a: int, lanes_count: int, lane_width_m: float) -> dict[str, Any]:
    """The :class:`AgentStatus` columns that are the same for every highway agent (read only:
    the episode layer never writes them)."""
    out: dict[str, Any] = {
        "lanes_count": np.full(a, lanes_count),
        "lane_width_m": np.full(a, lane_width_m),
        "lane_straight": np.ones(a, dtype=bool),
        "must_yield": np.zeros(a, dtype=bool),
    }
    for value in out.values():
        value.flags.writeable = False
    return out


__all__ = ["TERM_NAMES", "IntentionModel", "WorldEpisode"]
