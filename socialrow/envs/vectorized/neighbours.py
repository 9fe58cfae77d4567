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


def argsort_rows(keys: FloatArray) -> IntArray:
    """``np.argsort(keys, axis=-1, kind="stable")`` wherever the result can be told apart.

    NumPy's default sort of float64 is several times faster than its stable sort (SIMD
    quicksort against a merge sort), and without ties both give the one sorting permutation, so
    the stable sort runs only when a row holds two equal finite keys. Infinite keys (absent
    vehicles, out-of-range distances) may come out in any order among themselves: every caller
    ignores those entries.

    Args:
        keys: ``(…, M)`` float keys (no NaN).

    Returns:
        ``(…, M)`` int64 indices that sort each row.
    """
    order: IntArray = np.argsort(keys, axis=-1)
    ranked = np.take_along_axis(keys, order, axis=-1)
    if ((ranked[..., 1:] == ranked[..., :-1]) & np.isfinite(ranked[..., 1:])).any():
        order = np.argsort(keys, axis=-1, kind="stable")
    return order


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


def flat_neighbour_table(
    x: FloatArray, alive: BoolArray, members: BoolArray
) -> tuple[IntArray, IntArray]:
    """Front and rear vehicle of every vehicle in every lane, lanes first, as flat indices.

    Each lane's members are ranked in x order: the vehicle ahead of sorted position ``p`` is
    the member of rank ``c(p) + 1``, the one behind it that of rank ``c(p) − m(p)``, with
    ``c(p)`` the number of members at or before ``p`` (one cumulative sum) and ``m(p)``
    whether ``p`` itself is one; the ranked members of all (lane, world) rows are one
    ``flatnonzero``, so every lookup is a single gather over flat indices (multi-dimensional
    fancy indexing costs several times more on these shapes).

    Args:
        x: ``(B, N)`` centre x [m].
        alive: ``(B, N)`` vehicles on the road (dead slots sort last).
        members: ``(L, B, N)`` lane membership from :func:`lane_members`.

    Returns:
        ``(front, rear)``: ``(L, B·N)`` int64 flat index ``b·N + slot`` of the vehicle ahead /
        behind each vehicle in each lane, -1 for none.
    """
    n_lanes, n_worlds, n = members.shape
    total = n_worlds * n
    order = argsort_rows(np.where(alive, x, np.inf))  # (B, N); dead slots never neighbours
    flat_order = (order + (np.arange(n_worlds) * n)[:, None]).ravel()  # sorted pos -> flat
    member_sorted = members.reshape(n_lanes, total)[:, flat_order].reshape(n_lanes, n_worlds, n)
    count = np.cumsum(member_sorted, axis=2)  # members at or before each sorted position
    ranked = np.flatnonzero(member_sorted)  # (l, b, p) of every member, rank order per row
    totals = count[..., -1:]  # (L, B, 1)
    first: IntArray = (np.cumsum(totals.ravel()) - totals.ravel()).reshape(n_lanes, n_worlds, 1)
    who = np.append(flat_order[ranked % total], -1)  # rank -> flat index; last entry: none
    none = ranked.size
    ahead = np.where(count < totals, first + count, none)
    behind = count - member_sorted
    behind = np.where(behind > 0, first + behind - 1, none)
    front = np.empty((n_lanes, total), dtype=np.int64)
    rear = np.empty((n_lanes, total), dtype=np.int64)
    # back from sorted positions to slots: sorted position p of world b is flat_order[b·N + p]
    front[:, flat_order] = who[ahead].reshape(n_lanes, total)
    rear[:, flat_order] = who[behind].reshape(n_lanes, total)
    return front, rear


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
    out = []
    for table in flat_neighbour_table(x, alive, members):
        if not flat:
            table = np.where(table >= 0, table % n, -1)
        out.append(np.ascontiguousarray(table.T).reshape(n_worlds, n, n_lanes))
    return out[0], out[1]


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
