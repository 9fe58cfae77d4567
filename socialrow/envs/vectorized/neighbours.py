"""Preceding and following vehicles in every lane, for all vehicles of B worlds at once.

highway-env's ``Road.neighbour_vehicles(vehicle, lane_index)`` scans every vehicle of the road
(O(N) per query, O(N²) per step): with ``s`` the vehicle's longitudinal coordinate on the lane,
the front vehicle is the one on the lane (``lane.on_lane(position, margin=1)``: ``|lateral| ≤
width/2 + 1`` and ``−5 ≤ s_v < length + 5``) with the smallest ``s_v ≥ s``, the rear one the
one with the largest ``s_v < s``; the querying vehicle itself is skipped.

On the straight road every query is made at a vehicle's own x, so one stable sort by x per
world answers all of them: the front vehicle of slot ``i`` in lane ``l`` is the next member of
lane ``l`` after ``i`` in x order, the rear one the previous member, O(N log N) per world
(:func:`socialrow.envs.vectorized.kernels.neighbour_tables`). (Exact ties of x between
distinct vehicles, a measure-zero event, may resolve differently than highway-env's list-order
rule.) No library offers this query on batched arrays, hence the hand-written scan.

This module keeps the constants of the query and :func:`argsort_rows`, the sort of the
observation code.
"""

from __future__ import annotations

import numpy as np

from socialrow.envs.vectorized.state import FloatArray, IntArray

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
