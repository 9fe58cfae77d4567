"""Hand-built scenes on the real scenario roads for the conflict tests.

Vehicles are highway-env ``Vehicle`` objects moved by hand every step (position, heading,
speed and lane set from a scripted distance along a route of lanes), so that every geometric
quantity of a test is known in advance; the metrics run through
:class:`socialrow.envs.episode.RoadMetrics` on :meth:`LaneGraph.frame` frames, with the
:class:`Snapshot` built as ``Episode.observe`` builds it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.episode import RoadMetrics
from socialrow.envs.lane_graph import LaneGraph
from socialrow.envs.scenarios import get_scenario
from socialrow.metrics.arow import ArowConfig
from socialrow.metrics.snapshot import Snapshot

DT = 0.1
"""Step [s]."""
LaneIndex = tuple[str, str, int]


@functools.cache
def road_and_graph(scenario: str) -> tuple[Road, LaneGraph]:
    """The scenario's road (no vehicles) and its lane graph with conflict zones."""
    sc = get_scenario(scenario)
    road = sc.make_road(EnvConfig.build(scenario=scenario), np.random.RandomState(0))
    return road, LaneGraph(road.network, path_lanes=sc.path_lanes, zones=True)


class Scripted:
    """A vehicle driven by hand along ``route``: distance ``d`` [m] from the route's start.

    ``lateral(t)`` (optional) gives a lateral offset [m] from the current lane's centre and
    ``lane_at(t)`` the lane index to report (for lane changes); the heading is the lane's plus
    the angle of the lateral motion.
    """

    def __init__(self, road: Road, route: Sequence[LaneIndex], d: float, speed: float) -> None:
        self.road = road
        self.route = list(route)
        self.d = float(d)
        self.speed = float(speed)
        self.accel = 0.0
        self.lane_override: LaneIndex | None = None
        self.target_override: LaneIndex | None = None
        self.lat = 0.0
        self.lat_rate = 0.0
        lane = road.network.get_lane(self.route[0])
        self.vehicle = Vehicle(road, lane.position(0.0, 0.0), lane.heading_at(0.0), speed)
        self.place()

    def where(self) -> tuple[int, float]:
        """Index into the route and ``s`` on that lane of the current distance."""
        d = self.d
        for k, index in enumerate(self.route):
            length = float(self.road.network.get_lane(index).length)
            if d < length or k == len(self.route) - 1:
                return k, d
            d -= length
        raise AssertionError("unreachable")

    def place(self) -> None:
        k, s = self.where()
        index = self.route[k]
        lane = self.road.network.get_lane(index)
        v = self.vehicle
        v.position = np.asarray(lane.position(s, self.lat), dtype=float)
        dh = float(np.arctan2(self.lat_rate, max(self.speed, 1e-9))) if self.lat_rate else 0.0
        v.heading = float(lane.heading_at(s)) + dh
        v.speed = self.speed
        v.lane_index = self.lane_override or index
        v.lane = self.road.network.get_lane(v.lane_index)
        v.target_lane_index = self.target_override or v.lane_index
        v.route = list(self.route[k:])

    def advance(self, dt: float = DT) -> None:
        new_speed = max(self.speed + self.accel * dt, 0.0)
        self.d += 0.5 * (self.speed + new_speed) * dt
        self.speed = new_speed
        self.lat += self.lat_rate * dt


class Scene:
    """Scripted vehicles on a scenario's road, metrics observed after every step."""

    def __init__(self, scenario: str, attribution: str = "priority") -> None:
        self.road, self.graph = road_and_graph(scenario)
        self.metrics = RoadMetrics(
            ArowConfig(),
            DT,
            priorities=True,
            zones=self.graph.zones,
            attribution=attribution,
        )
        self.cars: list[Scripted] = []
        self.steps = 0
        self.outs: list[dict[str, Any]] = []

    def add(self, route: Sequence[LaneIndex], d: float, speed: float) -> Scripted:
        car = Scripted(self.road, route, d, speed)
        self.cars.append(car)
        return car

    @property
    def t_s(self) -> float:
        return self.steps * DT

    def observe(self) -> dict[str, Any]:
        vehicles = [c.vehicle for c in self.cars]
        frame = self.graph.frame(vehicles)
        ids = np.arange(len(vehicles), dtype=np.int64)
        snapshot = Snapshot.trusted(
            self.t_s,
            ids=ids,
            x=frame.x,
            y=frame.y,
            heading=frame.heading,
            speed=frame.speed,
            length=frame.length,
            width=frame.width,
            lane=frame.lane,
            s=frame.s,
        )
        tracked = ids.tolist()
        out = self.metrics.observe(
            snapshot,
            frame,
            0.0,  # ρ = 0: A_ROW length v²/(2 a_max)
            tracked,
            dict.fromkeys(tracked, False),
            dict.fromkeys(tracked, False),
        )
        self.outs.append(out)
        return out

    def step(self, before: Any = None) -> dict[str, Any]:
        """Advance every car by one step (``before(scene)`` may change the script first)."""
        if before is not None:
            before(self)
        for car in self.cars:
            car.advance()
        for car in self.cars:
            car.place()
        self.steps += 1
        return self.observe()

    def run(self, n: int, before: Any = None) -> None:
        if not self.outs:
            self.observe()
        for _ in range(n):
            self.step(before)

    def counts(self) -> dict[int, tuple[int, int, int, int]]:
        """Per car index: (committed, suffered, headway intrusions, yield failures)."""
        ids = np.arange(len(self.cars), dtype=np.int64)
        committed, suffered, headway, failures = self.metrics.counts(ids)
        return {
            int(i): (int(committed[i]), int(suffered[i]), int(headway[i]), int(failures[i]))
            for i in ids
        }


def exit_route(scenario: str, *roads: tuple[str, str]) -> list[LaneIndex]:
    """The lanes (id 0) of ``roads``, then the only road on from the last one (the exit arm,
    whatever the scenario names its end node)."""
    road, _ = road_and_graph(scenario)
    route = [(f, t, 0) for f, t in roads]
    successors = road.network.graph[route[-1][1]]
    assert len(successors) == 1, successors
    return [*route, (route[-1][1], next(iter(successors)), 0)]
