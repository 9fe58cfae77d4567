"""Vehicles in lane-graph coordinates: one table per step for the episode layer and the metrics.

A vehicle's place on a highway-env road is its lane ``lane_index = (from, to, id)`` and its
local coordinates on that lane (``s`` along it, lateral offset). :class:`LaneGraph` numbers
every lane of a ``RoadNetwork`` with a *lane code* (unique per lane of the map), knows which
lanes cross (the conflict zones of :mod:`socialrow.metrics.pet`), and follows each vehicle's
*path* — its lane, then the lanes its route takes next — so that leaders are searched along the
path (a leader just past a lane boundary counts) and never across lanes that merely cross it.

The metrics' lane id is ``id`` (the position across the road), so that following a route onto
the next road (a turn, a ramp joining, entering a roundabout) is not a lane change; a lane change
is a move between parallel lanes of one road ``(from, to)``.

Also the layer under :class:`socialrow.wrappers.RowCompliance` (highway-env's own envs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.pet import ConflictZones, crossing_zones

SAMPLE_STEP_M = 1.0
"""Spacing of the centre-line samples of the conflict-zone search on curved lanes [m]."""


@dataclass(slots=True)  # built once per world and step: no frozen-dataclass setattr cost
class LaneFrame:
    """One step's vehicles in lane-graph coordinates, in ``vehicles`` order (N rows)."""

    x: FloatArray
    """World x of the centres [m]."""
    y: FloatArray
    """World y of the centres [m] (highway-env's: drawn downwards)."""
    heading: FloatArray
    """Headings [rad]."""
    speed: FloatArray
    """Speeds [m/s]."""
    length: FloatArray
    """Lengths [m]."""
    width: FloatArray
    """Widths [m]."""
    lane: IntArray
    """Lane id across the road (``lane_index[2]``)."""
    s: FloatArray
    """Longitudinal coordinate of the centre along its lane [m]."""
    priority: IntArray
    """highway-env ``lane.priority`` of the lane (higher has right of way)."""
    changing: np.ndarray
    """Whether the vehicle is changing lanes: its target lane is another lane of its road."""
    path_codes: IntArray
    """``(N, H)`` lane codes of the path (current lane first), padded with -1."""
    path_offsets: FloatArray
    """``(N, H)`` distance from the start of the current lane to each path lane's start [m]."""
    path_max_s: FloatArray
    """``(N, H)`` a vehicle on path lane h counts as on the path while its ``s`` is at most this
    [m]: inf for the path's own lanes, the shared first metres for a lane that diverges from
    it (:attr:`LaneGraph.diverging`)."""
    road: list[tuple[str, str]]
    """Each vehicle's road ``(from, to)``."""


class LaneGraph:
    """Lane codes, conflict zones and paths of one ``RoadNetwork`` (module docstring).

    Args:
        network: the road network.
        path_lanes: lanes in a path, the current one included (>= 1).
        zones: whether to search the conflict zones where lanes cross (for PET); a network
            of parallel lanes has none, and the search costs a few ms per lane pair.
    """

    def __init__(self, network: RoadNetwork, path_lanes: int = 3, zones: bool = True) -> None:
        if path_lanes < 1:
            raise ValueError(f"path_lanes must be >= 1, got {path_lanes}")
        self.network = network
        self.path_lanes = int(path_lanes)
        self.codes: dict[LaneIndex, int] = {}
        self.lanes: list[AbstractLane] = []
        for _from, tos in network.graph.items():
            for _to, lane_list in tos.items():
                for k, lane in enumerate(lane_list):
                    self.codes[(_from, _to, k)] = len(self.lanes)
                    self.lanes.append(lane)
        self.zones: ConflictZones = conflict_zones(self.lanes) if zones else crossing_zones([], [])
        self.diverging: dict[int, list[tuple[int, float]]] = _diverging(network, self.codes)
        """Lane code -> ``(code, s)`` of the lanes that leave the same node for another road
        and overlap it for their first ``s`` metres (the start of a junction's connectors:
        a car that has just entered the right-turn connector is still ahead of one going
        straight)."""

    def frame(self, vehicles: Sequence[Vehicle]) -> LaneFrame:
        """The lane-graph table of ``vehicles`` (one pass over the objects)."""
        network = self.network
        n = len(vehicles)
        table = np.zeros((n, 9))
        changing = np.zeros(n, dtype=bool)
        paths = []
        roads: list[tuple[str, str]] = []
        for k, v in enumerate(vehicles):
            index = v.lane_index
            lane = network.get_lane(index)
            s = float(lane.local_coordinates(v.position)[0])
            table[k] = (
                v.position[0], v.position[1], v.heading, v.speed, v.LENGTH, v.WIDTH,
                index[2], s, getattr(lane, "priority", 0),
            )  # fmt: skip
            target = getattr(v, "target_lane_index", None)
            changing[k] = target is not None and target[:2] == index[:2] and target[2] != index[2]
            paths.append(self._with_diverging(*self.path(v, index, lane)))
            roads.append(index[:2])
        width = max([self.path_lanes, *(len(p[0]) for p in paths)])
        codes = np.full((n, width), -1, dtype=np.int64)
        offsets = np.zeros((n, width))
        max_s = np.full((n, width), np.inf)
        for k, (path, starts, limits) in enumerate(paths):
            codes[k, : len(path)] = path
            offsets[k, : len(path)] = starts
            max_s[k, : len(path)] = limits
        return LaneFrame(
            x=table[:, 0],
            y=table[:, 1],
            heading=table[:, 2],
            speed=table[:, 3],
            length=table[:, 4],
            width=table[:, 5],
            lane=table[:, 6].astype(np.int64),
            s=table[:, 7],
            priority=table[:, 8].astype(np.int64),
            changing=changing,
            path_codes=codes,
            path_offsets=offsets,
            path_max_s=max_s,
            road=roads,
        )

    def _with_diverging(
        self, codes: list[int], starts: list[float]
    ) -> tuple[list[int], list[float], list[float]]:
        """A path with the lanes diverging from each of its lanes appended (same start, their
        shared length as the limit); the path's own lanes have no limit."""
        limits = [np.inf] * len(codes)
        out, at = list(codes), list(starts)
        for code, start in zip(codes, starts, strict=True):
            for other, shared in self.diverging.get(code, ()):
                if other not in codes:
                    out.append(other)
                    at.append(start)
                    limits.append(shared)
        return out, at, limits

    def path(
        self, vehicle: Vehicle, index: LaneIndex, lane: AbstractLane
    ) -> tuple[list[int], list[float]]:
        """Lane codes of the vehicle's path and where each lane starts along it [m].

        The path is its lane, then up to ``path_lanes − 1`` next lanes: along its ``route``
        where it has one, the only way on where there is one, else it stops (:func:`next_lane`).
        """
        code = self.codes.get(index)
        if code is None:  # a lane the network did not have when the graph was built
            return [-1], [0.0]
        codes, starts = [code], [0.0]
        route: Sequence[LaneIndex] = getattr(vehicle, "route", None) or ()
        current, end = index, float(lane.length)
        while len(codes) < self.path_lanes:
            nxt = next_lane(self.network, current, route)
            if nxt is None or nxt not in self.codes:
                break
            codes.append(self.codes[nxt])
            starts.append(end)
            end += float(self.network.get_lane(nxt).length)
            current = nxt
        return codes, starts


def next_lane(
    network: RoadNetwork, current: LaneIndex, route: Sequence[LaneIndex]
) -> LaneIndex | None:
    """The lane a vehicle drives after ``current``, ``None`` if unknown.

    Along ``route`` where it names the next road; else the only road on. On the next road the
    vehicle keeps its lane id when that road has as many lanes, else takes the lane starting
    nearest its current lane's end (highway-env's ``RoadNetwork.next_lane`` rule, which this
    follows without popping the route or drawing a random road).
    """
    _from, _to, _id = current
    successors = network.graph.get(_to, {})
    next_to: str | None = None
    next_id: int | None = None
    for step in route:
        if step[0] == _to and step[:2] != current[:2]:
            next_to, next_id = step[1], step[2]
            break
    if next_to is None:
        if len(successors) != 1:
            return None
        next_to = next(iter(successors))
    lanes = successors.get(next_to)
    if not lanes:
        return None
    if next_id is not None and 0 <= next_id < len(lanes):
        return (_to, next_to, next_id)
    if len(lanes) == len(network.graph[_from][_to]):
        return (_to, next_to, _id)
    here = network.get_lane(current)
    end = here.position(here.length, 0.0)
    nearest = min(
        range(len(lanes)), key=lambda k: float(np.hypot(*(lanes[k].position(0.0, 0.0) - end)))
    )
    return (_to, next_to, nearest)


def _diverging(
    network: RoadNetwork, codes: dict[LaneIndex, int]
) -> dict[int, list[tuple[int, float]]]:
    """For every lane, the lanes leaving its start node for another road, with the length over
    which their centre line stays within the lane (sampled every :data:`SAMPLE_STEP_M`)."""
    out: dict[int, list[tuple[int, float]]] = {}
    for _from, tos in network.graph.items():
        if len(tos) < 2:
            continue
        for _to, lanes in tos.items():
            for k, lane in enumerate(lanes):
                half = 0.5 * float(lane.width_at(0.0))
                for other_to, others in tos.items():
                    if other_to == _to:
                        continue
                    for j, other in enumerate(others):
                        shared = _shared_length(lane, other, half)
                        if shared > 0.0:
                            out.setdefault(codes[(_from, _to, k)], []).append(
                                (codes[(_from, other_to, j)], shared)
                            )
    return out


def _shared_length(lane: AbstractLane, other: AbstractLane, half_width_m: float) -> float:
    """How far along ``other`` its centre line stays within ``half_width_m`` of ``lane``'s
    centre line [m] (0 when it starts elsewhere)."""
    s = 0.0
    while s <= float(other.length):
        along, lat = lane.local_coordinates(other.position(s, 0.0))
        if abs(lat) > half_width_m or along < -half_width_m:  # beside it, or behind its start
            return s
        s += SAMPLE_STEP_M
    return float(other.length)


def conflict_zones(lanes: Sequence[AbstractLane]) -> ConflictZones:
    """The conflict zones of a highway-env lane list (rows of ``lanes`` index the zones)."""
    lines = []
    widths = []
    for lane in lanes:
        straight = isinstance(lane, StraightLane)
        count = 2 if straight else max(2, math.ceil(float(lane.length) / SAMPLE_STEP_M) + 1)
        s = np.linspace(0.0, float(lane.length), count)
        lines.append(np.array([lane.position(float(v), 0.0) for v in s]))
        widths.append(float(lane.width_at(0.0)))
    return crossing_zones(lines, widths)


__all__ = ["SAMPLE_STEP_M", "LaneFrame", "LaneGraph", "conflict_zones", "next_lane"]
