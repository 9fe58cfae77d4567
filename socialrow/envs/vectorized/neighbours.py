"""Preceding and following vehicles in every lane, for all vehicles of B worlds at once.

highway-env's ``Road.neighbour_vehicles(vehicle, lane_index)`` scans every vehicle of the road
(O(N) per query, O(N²) per step): with ``s`` the vehicle's longitudinal coordinate on the lane,
the front vehicle is the one on the lane (``lane.on_lane(position, margin=1)``: ``|lateral| ≤
width/2 + 1`` and ``−5 ≤ s_v < length + 5``) with the smallest ``s_v ≥ s``, the rear one the
one with the largest ``s_v < s``; the querying vehicle itself is skipped.

On the straight road every query is made at a vehicle's own x, so one stable sort by x per
world answers all of them: the front vehicle of slot ``i`` in lane ``l`` is the next member of
lane ``l`` after ``i`` in x order, the rear one the previous member — a running minimum /
maximum over the sorted members, O(N log N) per world and vectorized over worlds. (Exact ties
of x between distinct vehicles, a measure-zero event, may resolve differently than
highway-env's list-order rule.)

No library offers this query on batched arrays, hence the hand-written scan.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import AbstractLane

from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

ON_LANE_MARGIN_M = 1.0
"""``margin`` of highway-env's ``on_lane`` test inside ``neighbour_vehicles`` [m]."""


def lane_members(
    x: FloatArray,
    y: FloatArray,
    alive: BoolArray,
    lanes_count: int,
    lane_width_m: float,
    lane_length_m: float,
) -> BoolArray:
    """Whether each vehicle counts as being on each lane for neighbour queries.

    Args:
        x: ``(B, N)`` centre x [m].
        y: ``(B, N)`` centre y [m].
        alive: ``(B, N)`` vehicles on the road.
        lanes_count: number of lanes L.
        lane_width_m: lane width [m].
        lane_length_m: lane length [m] (lanes start at x = 0).

    Returns:
        ``(L, B, N)`` bool: highway-env's ``lane.on_lane(position, margin=1)``.
    """
    centres = np.arange(lanes_count, dtype=np.float64)[:, None, None] * lane_width_m
    lateral = y[None] - centres
    longitudinal_ok = (-AbstractLane.VEHICLE_LENGTH <= x) & (
        x < lane_length_m + AbstractLane.VEHICLE_LENGTH
    )
    on: BoolArray = (np.abs(lateral) <= lane_width_m / 2 + ON_LANE_MARGIN_M) & (
        longitudinal_ok & alive
    )[None]
    return on


def neighbour_table(
    x: FloatArray, alive: BoolArray, members: BoolArray, flat: bool = False
) -> tuple[IntArray, IntArray]:
    """Front and rear vehicle of every vehicle in every lane.

    Args:
        x: ``(B, N)`` centre x [m].
        alive: ``(B, N)`` vehicles on the road (dead slots sort last).
        members: ``(L, B, N)`` lane membership from :func:`lane_members`.
        flat: return flat indices ``b·N + slot`` instead of slots.

    Returns:
        ``(front, rear)``: ``(B, N, L)`` int64 slot (or flat index) of the vehicle ahead /
        behind in each lane, -1 for none.
    """
    n_lanes, n_worlds, n = members.shape
    bw = np.arange(n_worlds)[:, None]
    bw3 = bw[..., None]
    order = np.argsort(np.where(alive, x, np.inf), axis=1, kind="stable")  # (B, N)
    # lanes last, in x order: the running min / max run over axis 1 for every lane at once
    member_sorted = np.moveaxis(members, 0, 2)[bw, order]  # (B, N, L)
    pos = np.arange(n)[None, :, None]
    # nearest member at or after each sorted position (reversed running minimum; n = none)
    after = np.minimum.accumulate(np.where(member_sorted, pos, n)[:, ::-1], axis=1)[:, ::-1]
    # nearest member at or before (running maximum; -1 = none)
    before = np.maximum.accumulate(np.where(member_sorted, pos, -1), axis=1)
    who = order + bw * n if flat else order
    padded = np.concatenate([who, np.full((n_worlds, 1), -1)], axis=1)  # position n -> -1
    front_sorted = np.full((n_worlds, n, n_lanes), -1)
    front_sorted[:, :-1] = padded[bw3, after[:, 1:]]  # strictly after
    rear_sorted = np.full((n_worlds, n, n_lanes), -1)
    prev = before[:, :-1]  # strictly before
    rear_sorted[:, 1:] = np.where(prev >= 0, who[bw3, np.maximum(prev, 0)], -1)
    # back from sorted positions to slots: the vehicle at sorted position p is order[b, p]
    front = np.empty_like(front_sorted)
    rear = np.empty_like(rear_sorted)
    front[bw, order] = front_sorted
    rear[bw, order] = rear_sorted
    return front, rear


def pick_lane(table: IntArray, lane: IntArray) -> IntArray:
    """``table[b, i, lane[b, i]]`` (lanes outside the road give -1).

    Args:
        table: ``(B, N, L)`` from :func:`neighbour_table`.
        lane: ``(B, N)`` lane per vehicle.
    """
    n_lanes = table.shape[2]
    valid = (lane >= 0) & (lane < n_lanes)
    picked = np.take_along_axis(table, np.clip(lane, 0, n_lanes - 1)[..., None], axis=2)[..., 0]
    out: IntArray = np.where(valid, picked, -1)
    return out
