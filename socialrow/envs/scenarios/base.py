"""What every scenario provides to the episode layer.

A :class:`Scenario` owns the road: it builds the highway-env ``Road`` (network and road class),
places the agents and the NPC traffic on it, keeps the traffic at the configured (possibly
time-varying) density while the episode runs, and says how far each agent has come along its
route and whether it has arrived. Everything else — observation, SCE reward, A_ROW tracking,
priorities, PET, episode recording, termination, infos — is the episode layer's
(:mod:`socialrow.envs.episode`), written once against lane-graph coordinates.

Vehicles carry two attributes set by the scenario:

* ``metrics_id`` — set by the env, not the scenario (a fresh id whenever a vehicle is new to
  the metrics: spawned, or recycled to another place);
* ``socialrow_route`` — the full route of an agent, a tuple of highway-env lane indices
  ``(from, to, id)`` from its spawn lane to its destination lane (highway-env's own
  ``vehicle.route`` is consumed as the vehicle drives); on ``highway`` there is none.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.vehicles import AgentVehicle

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig
    from socialrow.envs.lane_graph import LaneFrame, LaneGraph


class Scenario(ABC):
    """A road layout with its traffic (see the module docstring)."""

    name: ClassVar[str]
    """The scenario's name in :data:`socialrow.envs.scenarios.SCENARIOS`."""
    has_priorities: ClassVar[bool] = False
    """Whether the road defines right-of-way priorities (lane priorities, a merge, a
    roundabout). Where it does, violation events carry a rule verdict and
    ``ArowConfig.attribution="priority"`` is the default charge; on a single road (``highway``)
    the verdict is ``none`` and the charge is the paper's geometric one."""
    path_lanes: ClassVar[int] = 3
    """Lanes in a vehicle's path for the leader search (its own included)."""
    shares_network: ClassVar[bool] = False
    """Whether every road :meth:`make_road` builds shares one (never mutated) network object,
    so that its lane graph and conflict zones are computed once."""

    def lane_frame(self, vehicles: Sequence[Vehicle], graph: LaneGraph) -> LaneFrame:
        """The vehicles in lane-graph coordinates (:meth:`LaneGraph.frame`)."""
        return graph.frame(vehicles)

    @abstractmethod
    def road_length_m(self, config: EnvConfig) -> float:
        """Length of road the density is counted on [m]: vehicles = density [veh/km, all
        lanes] × this / 1000."""

    @abstractmethod
    def capacity(self, config: EnvConfig) -> int:
        """The most vehicles (agents included) the road can hold at once without placing cars
        closer than the spawner allows; a density asking for more is refused."""

    @abstractmethod
    def make_road(self, config: EnvConfig, np_random: np.random.RandomState) -> Road:
        """A fresh highway-env ``Road`` (no vehicles yet) with ``np_random`` as its generator."""

    @abstractmethod
    def populate(
        self, road: Road, config: EnvConfig, rng: np.random.Generator, n_vehicles: int
    ) -> tuple[list[AgentVehicle], list[Vehicle]]:
        """Put ``n_vehicles`` vehicles on the road, ``config.n_agents`` of them agents.

        Returns:
            The agents in order ``vehicle_0 …`` and the NPCs; all are in ``road.vehicles``.
        """

    @abstractmethod
    def maintain(
        self,
        road: Road,
        config: EnvConfig,
        rng: np.random.Generator,
        agents: Sequence[AgentVehicle],
        n_target: int,
    ) -> list[Vehicle]:
        """Keep the traffic after a step: recycle or remove NPCs that left (an exit reached,
        the window left) and spawn new ones at the entries while fewer than ``n_target``
        vehicles are on the road (agents included), never on top of another vehicle.

        Args:
            agents: the live agents (never moved or removed).
            n_target: vehicles wanted on the road now (the density schedule's value).

        Returns:
            The vehicles that are new to the metrics (spawned, or moved to another place):
            the env gives them fresh metrics ids.
        """

    @abstractmethod
    def progress_m(self, vehicle: AgentVehicle) -> float:
        """Distance the agent has driven along its route since the episode started [m]."""

    @abstractmethod
    def arrived(self, vehicle: AgentVehicle, config: EnvConfig) -> bool:
        """Whether the agent has reached the end of its route."""

    def lateral_m(self, vehicle: Vehicle) -> float:
        """The ego row's ``y`` of the observation: lateral position across the vehicle's road
        [m], lane ``k``'s centre at ``k · width`` (on ``highway``: world y)."""
        lane = vehicle.road.network.get_lane(vehicle.lane_index)
        _, lat = lane.local_coordinates(vehicle.position)
        return float(vehicle.lane_index[2] * lane.width_at(0.0) + lat)

    def road_at(self, vehicle: Vehicle) -> tuple[int, float]:
        """``(lanes_count, lane_width_m)`` of the road the vehicle is on (its parallel lanes
        and their width at the vehicle [m]), for ``infos``."""
        _from, _to, _ = vehicle.lane_index
        lanes = vehicle.road.network.graph[_from][_to]
        lane = vehicle.road.network.get_lane(vehicle.lane_index)
        s, _ = lane.local_coordinates(vehicle.position)
        return len(lanes), float(lane.width_at(s))


__all__ = ["Scenario"]
