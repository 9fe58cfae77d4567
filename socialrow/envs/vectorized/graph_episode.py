"""What :class:`~.network_env.NetworkWorldEpisode` reads of its world after each step, in one
compiled call.

:func:`world_frame` is :func:`~.graph_frame.lane_frame`, :func:`~.graph_frame.agent_road` and
:func:`~.graph_traffic.progress_and_arrival` of one world together (the same formulas, the same
values bit for bit; tested against the three). Why one call: each of them gathers a dozen
columns of the world's slots in NumPy and calls a few compiled functions, so at a few dozen
vehicles a world they cost ~80 µs a step in call overhead, once per world per step; the fused
kernel gathers the columns itself.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from socialrow.envs.lane_graph import LaneFrame
from socialrow.envs.scenarios.network import ARRIVAL_TOLERANCE_M
from socialrow.envs.vectorized.graph_frame import AgentRoad, FrameTables, _paths
from socialrow.envs.vectorized.graph_state import GraphState, stable_argsort
from socialrow.envs.vectorized.graph_traffic import _route_position
from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.lanes import (
    LANE_COUNT,
    LANE_ID,
    LENGTH,
    PRIORITY,
    ROAD,
    SINE,
    STRAIGHT,
    LaneArrays,
    LaneTables,
    local_coordinates,
    on_lane,
    width_at,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

_NO_ROUTE = 1
""":func:`_agent_columns`' error: an agent without a route."""
_NO_LANE = 2
""":func:`_agent_columns`' error: ``route_position`` found no route lane."""


class WorldFrame(NamedTuple):
    """One world's vehicles after a step: the episode layer's frame and its agents' road."""

    frame: LaneFrame
    """:func:`~.graph_frame.lane_frame`'s frame (list order)."""
    slots: IntArray
    """``(N,)`` each frame row's slot."""
    road: AgentRoad
    """:func:`~.graph_frame.agent_road` of the agents' slots."""
    progress_m: FloatArray
    """``(A,)`` :func:`~.graph_traffic.progress_and_arrival`'s progress of the agents [m]."""
    at_end: BoolArray
    """``(A,)`` its ``arrived`` (within the tolerance of the route's end)."""
    ids: IntArray
    """``(N,)`` each frame row's metrics id."""
    agent_ids: IntArray
    """``(A,)`` the agents' metrics ids."""
    crashed: BoolArray
    """``(A,)`` whether each agent has crashed."""
    speed_mps: FloatArray
    """``(A,)`` the agents' speeds [m/s]."""
    yielding: BoolArray
    """``(A,)`` whether each agent must yield (``is_yielding``)."""


@njit(cache=True)
def _frame_rows(
    t: LaneTables,
    f: FrameTables,
    alive: BoolArray,
    order: IntArray,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    ids: IntArray,
    target: IntArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_head: IntArray,
    route_length: IntArray,
    path_lanes: int,
) -> tuple[
    IntArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    IntArray, FloatArray, IntArray, IntArray, BoolArray, IntArray, IntArray, FloatArray,
    FloatArray,
]:  # fmt: skip
    """The frame's per-row columns of one world (``alive``, ``order`` … its ``(N,)`` rows):
    ``(slots, x, y [m], heading [rad], speed [m/s], length, width [m], metrics id, s [m],
    lane id, priority, changing, road code, path codes, path offsets [m], path limits [m])``,
    list order (``lane_frame``'s)."""
    live = np.flatnonzero(alive)
    slots = live[stable_argsort(order[live])]  # as GraphState.listed
    n = slots.size
    s = np.empty(n)
    lane_id = np.empty(n, np.int64)
    priority = np.empty(n, np.int64)
    changing = np.empty(n, np.bool_)
    road = np.empty(n, np.int64)
    code = lane[slots]
    for i in range(n):  # hand loop: a few lookups per vehicle
        k = slots[i]
        s[i], _ = local_coordinates(t, code[i], x[k], y[k])
        lane_id[i] = t.lane_graph[code[i], LANE_ID]
        priority[i] = t.lane_graph[code[i], PRIORITY]
        road[i] = t.lane_graph[code[i], ROAD]
        changing[i] = t.lane_graph[target[k], ROAD] == road[i] and target[k] != code[i]
    codes, offsets, limits = _paths(
        t,
        f,
        code,
        route_roads[slots],
        route_ids[slots],
        route_head[slots],
        route_length[slots],
        path_lanes,
    )
    return (
        slots, x[slots], y[slots], heading[slots], speed[slots], np.full(n, LENGTH_M),
        np.full(n, WIDTH_M), ids[slots], s, lane_id, priority, changing, road, codes, offsets,
        limits,
    )  # fmt: skip


@njit(cache=True)
def _agent_columns(
    t: LaneTables,
    agents: IntArray,
    lane: IntArray,
    x: FloatArray,
    y: FloatArray,
    target: IntArray,
    path: IntArray,
    path_length: IntArray,
    route_k: IntArray,
    start_m: FloatArray,
    ids: IntArray,
    crashed: BoolArray,
    speed: FloatArray,
    yielding: BoolArray,
) -> tuple[
    FloatArray, IntArray, FloatArray, BoolArray, BoolArray, IntArray, IntArray, FloatArray,
    BoolArray, IntArray, BoolArray, FloatArray, BoolArray, int,
]:  # fmt: skip
    """``agent_road``'s columns and ``progress_and_arrival``'s of the ``agents`` slots of one
    world, and the columns ``AgentStatus`` reads: ``(lateral [m], lanes count, lane width
    [m], on road, straight, lane id, target lane id, progress [m], at end, metrics id,
    crashed, speed [m/s], yielding, error)``; ``route_k`` (the world's row) updated in place
    unless ``error`` is :data:`_NO_ROUTE` (an agent without a route) or :data:`_NO_LANE` (a
    route position found no lane), when nothing is updated."""
    a = agents.size
    lateral = np.empty(a)
    lanes_count = np.empty(a, np.int64)
    width = np.empty(a)
    on_road = np.empty(a, np.bool_)
    straight = np.empty(a, np.bool_)
    lane_id = np.empty(a, np.int64)
    target_id = np.empty(a, np.int64)
    progress = np.empty(a)
    at_end = np.zeros(a, np.bool_)
    new_k = np.empty(a, np.int64)
    for i in range(a):
        if path_length[agents[i]] == 0:
            return (
                lateral, lanes_count, width, on_road, straight, lane_id, target_id, progress,
                at_end, ids[agents], crashed[agents], speed[agents], yielding[agents],
                _NO_ROUTE,
            )  # fmt: skip
    failed = False
    for i in range(a):  # hand loop: the formulas of agent_road and _progress_many per agent
        k = agents[i]
        code = lane[k]
        s, lat = local_coordinates(t, code, x[k], y[k])
        lane_id[i] = t.lane_graph[code, LANE_ID]
        lateral[i] = lane_id[i] * width_at(t, code, 0.0) + lat
        lanes_count[i] = t.road_graph[t.lane_graph[code, ROAD], LANE_COUNT]
        width[i] = width_at(t, code, s)
        on_road[i] = on_lane(t, code, x[k], y[k], 0.0)
        straight[i] = t.kind[code] == STRAIGHT or t.kind[code] == SINE
        target_id[i] = t.lane_graph[target[k], LANE_ID]
        q, along_s, new_k[i] = _route_position(
            t, path[k], path_length[k], route_k[k], code, x[k], y[k]
        )
        failed = failed or q < 0
        along = 0.0
        for p in range(q):  # Python's sum(lengths[:k]): sequential, from 0
            along += t.geometry[path[k, p], LENGTH]
        progress[i] = (along + along_s) - start_m[k]
        last = path[k, path_length[k] - 1]
        at_end[i] = (
            q == path_length[k] - 1 and along_s >= t.geometry[last, LENGTH] - ARRIVAL_TOLERANCE_M
        )
    if not failed:
        for i in range(a):
            route_k[agents[i]] = new_k[i]
    return (
        lateral, lanes_count, width, on_road, straight, lane_id, target_id, progress, at_end,
        ids[agents], crashed[agents], speed[agents], yielding[agents], _NO_LANE if failed else 0,
    )  # fmt: skip


def world_frame(
    state: GraphState,
    b: int,
    agents: IntArray,
    lanes: LaneArrays,
    tables: FrameTables,
    path_lanes: int,
) -> WorldFrame:
    """World ``b``'s frame, its agents' road and their route progress (module docstring).

    Args:
        state: the worlds; world ``b``'s ``route_k`` of the agents is updated as
            :func:`~.graph_traffic.progress_and_arrival` updates it.
        b: the world.
        agents: ``(A,)`` the live agents' slots (each with a route).
        lanes: the network's lane arrays.
        tables: :func:`~.graph_frame.frame_tables` of the network.
        path_lanes: lanes in a path (``LaneGraph.path_lanes``).

    Raises:
        ValueError: for an agent without a route, or one whose ``route_k`` is past its route.
    """
    t = lanes.tables
    lane, x, y, target = state.lane[b], state.x[b], state.y[b], state.target_lane[b]
    ids = state.ids[b]
    (
        slots, fx, fy, heading, speed, length, width, row_ids,
        s, lane_id, priority, changing, road, codes, offsets, limits,
    ) = _frame_rows(
        t, tables, state.alive[b], state.order[b], lane, x, y, state.heading[b],
        state.speed[b], ids, target, state.route_roads[b], state.route_ids[b],
        state.route_head[b], state.route_length[b], path_lanes,
    )  # fmt: skip
    names = lanes.roads
    frame = LaneFrame(
        x=fx,
        y=fy,
        heading=heading,
        speed=speed,
        length=length,
        width=width,
        lane=lane_id,
        s=s,
        priority=priority,
        changing=changing,
        path_codes=codes,
        path_offsets=offsets,
        path_max_s=limits,
        road=[names[r] for r in road.tolist()],
    )
    (
        lateral, lanes_count, lane_width, on_road, straight, agent_lane, agent_target,
        progress, at_end, agent_ids, crashed, agent_speed, yielding, error,
    ) = _agent_columns(
        t, agents, lane, x, y, target, state.path[b], state.path_length[b], state.route_k[b],
        state.start_m[b], ids, state.crashed[b], state.speed[b], state.is_yielding[b],
    )  # fmt: skip
    if error == _NO_ROUTE:
        raise ValueError("progress of a vehicle without a route (socialrow_route)")
    if error == _NO_LANE:
        raise ValueError("route_position found no route lane (route_k past the route)")
    return WorldFrame(
        frame,
        slots,
        AgentRoad(lateral, lanes_count, lane_width, on_road, straight, agent_lane, agent_target),
        progress,
        at_end,
        row_ids,
        agent_ids,
        crashed,
        agent_speed,
        yielding,
    )


__all__ = ["WorldFrame", "world_frame"]
