"""One lane-graph world's vehicles as the episode layer's frame, from the arrays.

:func:`lane_frame` gives, for world ``b`` of a :class:`~.graph_state.GraphState`, exactly the
:class:`~socialrow.envs.lane_graph.LaneFrame` that :meth:`LaneGraph.frame
<socialrow.envs.lane_graph.LaneGraph.frame>` builds from the highway-env vehicles of the same
road — every vehicle's lane id, ``s`` along its lane, the lane's priority, whether it is
changing lanes, and its *path*: its lane, then the lanes its (consumed) highway-env route takes
next (:func:`socialrow.envs.lane_graph.next_lane`'s rule, without popping), with the lanes
diverging from each path lane appended (``LaneGraph.diverging``) — in list order.
:func:`agent_road` gives what the env's ``AgentStatus`` reads from highway-env's objects of some
vehicles (``Scenario.lateral_m`` and ``road_at``, ``on_road``, straight lane, lane ids).

Why a hand loop: the path follows each vehicle's route lane by lane, with highway-env's rule
for the next lane (the route's road, else the only road on, the same lane id or the nearest
lane start); numba, because per-vehicle Python over highway-env's objects costs ~20 µs each.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from socialrow.envs.lane_graph import LaneFrame, LaneGraph
from socialrow.envs.vectorized.graph_state import GraphState
from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.lanes import (
    FIRST_LANE,
    FIRST_ROAD,
    LANE_COUNT,
    LANE_ID,
    ROAD,
    ROAD_COUNT,
    ROAD_FROM,
    SINE,
    STRAIGHT,
    TO_NODE,
    LaneArrays,
    LaneTables,
    local_coordinates_many,
    on_lane_many,
    width_at_many,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray


class FrameTables(NamedTuple):
    """What :func:`lane_frame` needs of a network beyond :class:`LaneTables` (built once)."""

    lane_start: FloatArray
    """``(L, 2)`` each lane's ``position(0, 0)`` [m]."""
    lane_end: FloatArray
    """``(L, 2)`` each lane's ``position(length, 0)`` [m]."""
    lane_length: FloatArray
    """``(L,)`` lane lengths [m]."""
    diverging: IntArray
    """``(L, D)`` ``LaneGraph.diverging`` codes of each lane, −1 padded."""
    diverging_shared: FloatArray
    """``(L, D)`` their shared lengths [m]."""


def frame_tables(lanes: LaneArrays, graph: LaneGraph) -> FrameTables:
    """The :class:`FrameTables` of the network both were built from.

    Raises:
        ValueError: when ``graph`` numbers the lanes differently from ``lanes``.
    """
    if [graph.codes[index] for index in lanes.lane_index] != list(range(len(lanes.lane_index))):
        raise ValueError("the lane graph and the lane arrays number the lanes differently")
    n = len(graph.lanes)
    start = np.array([graph.lanes[k].position(0.0, 0.0) for k in range(n)], dtype=np.float64)
    end = np.array(
        [graph.lanes[k].position(graph.lanes[k].length, 0.0) for k in range(n)], dtype=np.float64
    )
    width = max([1, *(len(v) for v in graph.diverging.values())])
    codes = np.full((n, width), -1, dtype=np.int64)
    shared = np.zeros((n, width))
    for code, pairs in graph.diverging.items():
        for q, (other, length) in enumerate(pairs):
            codes[code, q], shared[code, q] = other, length
    lengths = np.array([float(lane.length) for lane in graph.lanes])
    return FrameTables(start.reshape(n, 2), end.reshape(n, 2), lengths, codes, shared)


@njit(cache=True)
def _next_lane(
    lane_graph: IntArray, road_graph: IntArray, node_graph: IntArray, lane_start: FloatArray,
    lane_end: FloatArray, current: int, roads: IntArray, ids: IntArray, head: int, length: int,
) -> int:  # fmt: skip
    """:func:`socialrow.envs.lane_graph.next_lane` on codes (−1 for ``None``); the arrays of
    :class:`LaneTables` and :class:`FrameTables` it reads, not the named tuples (passing those
    to a function called per path lane cost half of :func:`_paths`)."""
    here_road = lane_graph[current, ROAD]
    to_node = lane_graph[current, TO_NODE]
    next_road, next_id = -1, -1
    for q in range(head, length):
        road = roads[q]
        if road_graph[road, ROAD_FROM] == to_node and road != here_road:
            next_road, next_id = road, ids[q]
            break
    if next_road < 0:
        if node_graph[to_node, ROAD_COUNT] != 1:
            return -1
        next_road = node_graph[to_node, FIRST_ROAD]
    count = road_graph[next_road, LANE_COUNT]
    first = road_graph[next_road, FIRST_LANE]
    if count == 0:
        return -1
    if 0 <= next_id < count:
        return first + next_id
    if count == road_graph[here_road, LANE_COUNT]:
        return first + lane_graph[current, LANE_ID]
    ex, ey = lane_end[current, 0], lane_end[current, 1]
    best, best_distance = 0, math.inf
    for k in range(count):  # min(range, key=hypot): the first nearest
        d = math.hypot(lane_start[first + k, 0] - ex, lane_start[first + k, 1] - ey)
        if d < best_distance:
            best, best_distance = k, d
    return first + best


@njit(cache=True)
def _paths(
    t: LaneTables,
    f: FrameTables,
    lane: IntArray,
    roads: IntArray,
    ids: IntArray,
    head: IntArray,
    length: IntArray,
    path_lanes: int,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """``LaneGraph.path`` + ``_with_diverging`` of every row: codes, offsets and limits
    ``(N, W)`` (−1, 0, inf padded)."""
    n = lane.size
    # the tables' arrays as locals, read out of the named tuples once
    diverging, shared, lane_length = f.diverging, f.diverging_shared, f.lane_length
    lane_graph, road_graph, node_graph = t.lane_graph, t.road_graph, t.node_graph
    lane_start, lane_end = f.lane_start, f.lane_end
    width = path_lanes * (1 + diverging.shape[1])
    codes = np.full((n, width), -1, dtype=np.int64)
    offsets = np.zeros((n, width))
    limits = np.full((n, width), np.inf)
    used = 0
    for i in range(n):  # hand loop: see the module docstring
        current = lane[i]
        codes[i, 0] = current
        k = 1
        end = lane_length[current]
        route_roads, route_ids = roads[i], ids[i]
        while k < path_lanes:
            nxt = _next_lane(
                lane_graph, road_graph, node_graph, lane_start, lane_end, current, route_roads,
                route_ids, head[i], length[i],
            )  # fmt: skip
            if nxt < 0:
                break
            codes[i, k], offsets[i, k] = nxt, end
            end += lane_length[nxt]
            current = nxt
            k += 1
        own = k
        for p in range(own):
            code = codes[i, p]
            for q in range(diverging.shape[1]):
                other = diverging[code, q]
                if other < 0:
                    break
                seen = False
                for r in range(own):
                    if codes[i, r] == other:
                        seen = True
                if not seen:
                    codes[i, k], offsets[i, k], limits[i, k] = (
                        other,
                        offsets[i, p],
                        (shared[code, q]),
                    )
                    k += 1
        used = max(used, k)
    used = max(used, path_lanes)
    return codes[:, :used].copy(), offsets[:, :used].copy(), limits[:, :used].copy()


def lane_frame(
    state: GraphState,
    b: int,
    lanes: LaneArrays,
    tables: FrameTables,
    path_lanes: int,
) -> tuple[LaneFrame, IntArray]:
    """World ``b``'s vehicles (list order) as ``LaneGraph.frame`` gives them.

    Args:
        state: the worlds.
        b: the world.
        lanes: the network's lane arrays.
        tables: :func:`frame_tables` of the network.
        path_lanes: lanes in a path (``LaneGraph.path_lanes``).

    Returns:
        ``(frame, slots)``: the frame and each row's slot.
    """
    slots = state.listed(b)
    t = lanes.tables
    code = state.lane[b, slots]
    x, y = state.x[b, slots], state.y[b, slots]
    s, _ = local_coordinates_many(t, code, x, y)
    graph = t.lane_graph
    target = state.target_lane[b, slots]
    road = graph[code, ROAD]
    codes, offsets, limits = _paths(
        t,
        tables,
        code,
        state.route_roads[b, slots],
        state.route_ids[b, slots],
        state.route_head[b, slots],
        state.route_length[b, slots],
        path_lanes,
    )
    n = slots.shape[0]
    frame = LaneFrame(
        x=x,
        y=y,
        heading=state.heading[b, slots],
        speed=state.speed[b, slots],
        length=np.full(n, LENGTH_M),
        width=np.full(n, WIDTH_M),
        lane=graph[code, LANE_ID].astype(np.int64),
        s=s,
        priority=lanes.priority[code].astype(np.int64),
        changing=(graph[target, ROAD] == road) & (target != code),
        path_codes=codes,
        path_offsets=offsets,
        path_max_s=limits,
        road=[lanes.roads[int(r)] for r in road.tolist()],
    )
    return frame, slots


class AgentRoad(NamedTuple):
    """What highway-env's objects say of some vehicles' place on the road, ``(K,)`` each."""

    lateral_m: FloatArray
    """``Scenario.lateral_m``: lane id × the lane's width at s = 0 + lateral offset [m]."""
    lanes_count: IntArray
    """Lanes of the vehicle's road (``Scenario.road_at``)."""
    lane_width_m: FloatArray
    """Its lane's width at the vehicle [m] (``Scenario.road_at``)."""
    on_road: BoolArray
    """``vehicle.on_road``: on its lane without margin."""
    lane_straight: BoolArray
    """Its lane is a ``StraightLane`` (highway-env's ``SineLane`` is a subclass of it)."""
    lane_id: IntArray
    """``lane_index[2]``."""
    target_lane_id: IntArray
    """``target_lane_index[2]``."""


def agent_road(state: GraphState, b: int, slots: IntArray, lanes: LaneArrays) -> AgentRoad:
    """:class:`AgentRoad` of the vehicles in ``slots`` of world ``b``."""
    t = lanes.tables
    code = state.lane[b, slots]
    x, y = state.x[b, slots], state.y[b, slots]
    s, lat = local_coordinates_many(t, code, x, y)
    lane_id = t.lane_graph[code, LANE_ID].astype(np.int64)
    width0 = width_at_many(t, code, np.zeros(code.shape[0]))
    return AgentRoad(
        lateral_m=lane_id * width0 + lat,
        lanes_count=t.road_graph[t.lane_graph[code, ROAD], LANE_COUNT].astype(np.int64),
        lane_width_m=width_at_many(t, code, s),
        on_road=on_lane_many(t, code, x, y, 0.0),
        # isinstance(lane, StraightLane), as the highway-env engine asks: SineLane is one
        lane_straight=(t.kind[code] == STRAIGHT) | (t.kind[code] == SINE),
        lane_id=lane_id,
        target_lane_id=t.lane_graph[state.target_lane[b, slots], LANE_ID].astype(np.int64),
    )


__all__ = ["AgentRoad", "FrameTables", "agent_road", "frame_tables", "lane_frame"]
