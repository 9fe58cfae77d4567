"""The ``highway`` scenario: a straight multi-lane motorway, traffic in a window around the agents.

Road: highway-env's ``RoadNetwork.straight_road_network`` layout (:func:`make_network`) —
``lanes_count`` ``StraightLane`` s of ``lane_width_m`` from x = 0 to :data:`ROAD_LENGTH_M`,
nodes ``"0"`` → ``"1"``, lane 0 leftmost — with highway-env's own, unmodified ``Road``.
Traffic: ``density × stretch_m / 1000`` vehicles (100 veh/km on the default 400 m stretch: 40
vehicles over all lanes) spread over the stretch centred on the agents; an NPC that falls out
of the window re-enters at its other end (:mod:`socialrow.envs.traffic`). Progress is
``x − x₀``; an agent arrives after ``route_length_m``. There are no priorities: the only
conflict is a lane change, charged geometrically.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.scenarios.base import Scenario
from socialrow.envs.vehicles import AgentVehicle

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig
    from socialrow.envs.lane_graph import LaneFrame, LaneGraph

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


class HighwayScenario(Scenario):
    """The straight motorway (module docstring)."""

    name = "highway"
    has_priorities = False
    path_lanes = 1  # one straight lane per lane id: the leader is the next car in the lane

    def lane_frame(self, vehicles: Sequence[Vehicle], graph: LaneGraph) -> LaneFrame:
        """The straight road's frame without lane lookups: ``s = x`` (lanes start at x = 0
        along +x), lane code = lane id, no priorities."""
        from socialrow.envs.lane_graph import LaneFrame

        n = len(vehicles)
        # One pass over the vehicle objects; the arrays below are views of this table.
        table = np.array(
            [
                (v.position[0], v.position[1], v.heading, v.speed, v.LENGTH, v.WIDTH,
                 v.lane_index[2])
                for v in vehicles
            ],
            dtype=np.float64,
        ).reshape(n, 7)  # fmt: skip
        lane = table[:, 6].astype(np.int64)
        return LaneFrame(
            x=table[:, 0],
            y=table[:, 1],
            heading=table[:, 2],
            speed=table[:, 3],
            length=table[:, 4],
            width=table[:, 5],
            lane=lane,
            s=table[:, 0].copy(),
            priority=np.zeros(n, dtype=np.int64),
            changing=np.zeros(n, dtype=bool),
            path_codes=lane[:, None],
            path_offsets=np.zeros((n, 1)),
            path_max_s=np.full((n, 1), np.inf),
            road=[("0", "1")] * n,
        )

    def road_length_m(self, config: EnvConfig) -> float:
        return float(config.stretch_m)

    def capacity(self, config: EnvConfig) -> int:
        # the spawner needs 8 m per vehicle and lane (a 5 m car and 3 m)
        return int(config.stretch_m * config.lanes_count / 8.0)

    def make_road(self, config: EnvConfig, np_random: np.random.RandomState) -> Road:
        return Road(network=make_network(config), np_random=np_random)

    def populate(
        self, road: Road, config: EnvConfig, rng: np.random.Generator, n_vehicles: int
    ) -> tuple[list[AgentVehicle], list[Vehicle]]:
        from socialrow.envs.traffic import spawn

        centre = config.stretch_m  # leaves road behind the stretch for recycled traffic
        agents, npcs = spawn(road, config, rng, centre, n_vehicles)
        for agent in agents:
            agent.socialrow_start_x = float(agent.position[0])
        return agents, list(npcs)

    def maintain(
        self,
        road: Road,
        config: EnvConfig,
        rng: np.random.Generator,
        agents: Sequence[AgentVehicle],
        n_target: int,
    ) -> list[Vehicle]:
        from socialrow.envs.traffic import add_to_window, recycle

        centre = sum(float(v.position[0]) for v in agents) / len(agents)
        surplus = len(road.vehicles) - n_target
        moved = recycle(road, config, centre, remove=max(surplus, 0))
        for vehicle in moved:
            if vehicle.crashed:  # a recycled wreck re-enters as a moving vehicle
                vehicle.crashed, vehicle.impact = False, None
                vehicle.speed = float(getattr(vehicle, "target_speed", vehicle.speed))
        if surplus < 0:
            moved += add_to_window(road, config, rng, centre, -surplus)
        return moved

    def progress_m(self, vehicle: AgentVehicle) -> float:
        return float(vehicle.position[0] - vehicle.socialrow_start_x)

    def arrived(self, vehicle: AgentVehicle, config: EnvConfig) -> bool:
        return self.progress_m(vehicle) >= config.route_length_m

    def lateral_m(self, vehicle: Vehicle) -> float:
        return float(vehicle.position[1])


SCENARIO = HighwayScenario()

__all__ = ["ROAD_LENGTH_M", "SCENARIO", "HighwayScenario", "make_network"]
