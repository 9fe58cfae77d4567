"""Same-lane leaders, time headway (THW) and time to collision (TTC).

Leaders are found in road coordinates — an integer lane id and the longitudinal coordinate
``s`` of the vehicle centre along the road direction — never in raw world x/y, so headways
are right on curved or diagonal roads as long as ``s`` is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from socialrow.metrics.geometry import FloatArray, IntArray, _as_int_vector, _as_vector


def lane_leaders(
    lane: ArrayLike, s_m: ArrayLike, length_m: ArrayLike, *, check: bool = True
) -> tuple[IntArray, FloatArray]:
    """The nearest vehicle ahead in the same lane, and the bumper-to-bumper gap to it.

    Vehicles are grouped by lane id and ordered by ``s`` within a lane (a stable sort, so
    equal ``s`` are ordered by row and the later row counts as ahead). Vehicles with a
    negative (unknown) lane id have no leader and lead nobody.

    Args:
        lane: ``(N,)`` integer lane ids; negative = unknown.
        s_m: ``(N,)`` longitudinal coordinate of the vehicle centre along the road [m].
        length_m: ``(N,)`` (or scalar) vehicle lengths [m], > 0.
        check: validate the inputs (False: the caller built them — ``(N,)`` int64 and finite
            float64 arrays — and skips the checks on a hot path).

    Returns:
        ``(leader_idx, gap_m)``: ``(N,)`` int64 row of the leader (-1 for none) and ``(N,)``
        gap ``(s_l − len_l/2) − (s_f + len_f/2)`` [m] (inf for none; negative when the
        footprints overlap along the lane).

    Raises:
        ValueError: on bad shapes, NaN/inf or non-positive lengths.
    """
    if not check:  # arrays an engine built: int64 lanes, finite float64 s and lengths
        return _lane_leaders(np.asarray(lane), np.asarray(s_m), np.asarray(length_m))
    ln = _as_int_vector("lane", lane)
    n = ln.shape[0]
    s = _as_vector("s_m", s_m, n)
    length = _as_vector("length_m", length_m, n, strictly_positive=True)
    return _lane_leaders(ln, s, length)


def _lane_leaders(lane: IntArray, s: FloatArray, length: FloatArray) -> tuple[IntArray, FloatArray]:
    """:func:`lane_leaders` on validated arrays."""
    n = lane.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    if n < 2:
        return leader, gap
    order = np.lexsort((s, lane))  # by lane, then s; stable, so ties keep row order
    lane_sorted = lane[order]
    follows = (lane_sorted[:-1] == lane_sorted[1:]) & (lane_sorted[:-1] >= 0)
    fol, lead = order[:-1][follows], order[1:][follows]
    leader[fol] = lead
    gap[fol] = (s[lead] - 0.5 * length[lead]) - (s[fol] + 0.5 * length[fol])
    return leader, gap


def path_leaders(
    path_lanes: ArrayLike,
    path_offsets_m: ArrayLike,
    lane: ArrayLike,
    s_m: ArrayLike,
    length_m: ArrayLike,
    path_max_s_m: ArrayLike | None = None,
    *,
    check: bool = True,
) -> tuple[IntArray, FloatArray]:
    """The nearest vehicle ahead along each vehicle's path, and the bumper gap to it.

    A path is the vehicle's own lane followed by the lanes it will drive next (its route
    through a lane graph), so leaders are found along a lane and its successors, never across
    lanes that merely cross the path. Lane codes are unique per lane of the map (unlike the
    lane ids of :func:`lane_leaders`, which number the lanes across one road).

    Args:
        path_lanes: ``(N, H)`` int lane codes of each vehicle's path, its current lane first
            (``path_lanes[:, 0] == lane``), padded with -1.
        path_offsets_m: ``(N, H)`` distance along the path from the start of the current
            lane to the start of each path lane [m] (0 for the first; any value for padding).
        lane: ``(N,)`` int lane code of each vehicle; negative = unknown (no leader, leads
            nobody).
        s_m: ``(N,)`` longitudinal coordinate of the centre along its lane [m].
        length_m: ``(N,)`` (or scalar) vehicle lengths [m], > 0.
        path_max_s_m: ``(N, H)`` a vehicle on path lane h is on the path only while its ``s``
            is at most this [m] (a lane that diverges from the path at its start: a vehicle
            still in the shared first metres is ahead, one that has turned away is not);
            ``None``: no limit.
        check: validate the inputs (False: arrays the caller built, as for
            :func:`lane_leaders`).

    Returns:
        ``(leader_idx, gap_m)`` as :func:`lane_leaders`: ``(N,)`` row of the nearest vehicle
        whose centre is ahead on the path (-1 for none; equal positions: the later row is
        ahead) and ``(N,)`` gap ``(pos_l − len_l/2) − (s_f + len_f/2)`` [m] (inf for none).
        With ``H = 1`` (every path its own lane) this is :func:`lane_leaders`.

    Raises:
        ValueError: on bad shapes, NaN/inf or non-positive lengths.
    """
    if not check:
        return _path_leaders(
            np.asarray(path_lanes),
            np.asarray(path_offsets_m),
            np.asarray(lane),
            np.asarray(s_m),
            np.asarray(length_m),
            None if path_max_s_m is None else np.asarray(path_max_s_m),
        )
    ln = _as_int_vector("lane", lane)
    n = ln.shape[0]
    s = _as_vector("s_m", s_m, n)
    length = _as_vector("length_m", length_m, n, strictly_positive=True)
    lanes = np.asarray(path_lanes, dtype=np.int64)
    offsets = np.asarray(path_offsets_m, dtype=np.float64)
    if lanes.ndim != 2 or lanes.shape[0] != n or offsets.shape != lanes.shape:
        raise ValueError(
            f"path_lanes {lanes.shape} and path_offsets_m {offsets.shape} must be (N={n}, H)"
        )
    if not np.isfinite(offsets[lanes >= 0]).all():
        raise ValueError("path_offsets_m must be finite on the path lanes")
    max_s = None
    if path_max_s_m is not None:
        max_s = np.asarray(path_max_s_m, dtype=np.float64)
        if max_s.shape != lanes.shape or np.isnan(max_s).any():
            raise ValueError(f"path_max_s_m {max_s.shape} must be (N={n}, H) without NaN")
    return _path_leaders(lanes, offsets, ln, s, length, max_s)


def _path_leaders(
    lanes: IntArray,
    offsets: FloatArray,
    lane: IntArray,
    s: FloatArray,
    length: FloatArray,
    max_s: FloatArray | None = None,
) -> tuple[IntArray, FloatArray]:
    """:func:`path_leaders` on validated arrays: an ``(N, N, H)`` comparison."""
    n = lane.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    if n < 2:
        return leader, gap
    on = (lanes[:, None, :] == lane[None, :, None]) & (lane[None, :, None] >= 0)  # (F, K, H)
    if max_s is not None:
        on &= s[None, :, None] <= max_s[:, None, :]
    pos = np.where(on, offsets[:, None, :] + s[None, :, None], np.inf).min(axis=2)  # (F, K)
    rows = np.arange(n)
    ahead = (pos > s[:, None]) | ((pos == s[:, None]) & (rows[None, :] > rows[:, None]))
    ahead &= np.isfinite(pos) & (rows[None, :] != rows[:, None]) & (lane[:, None] >= 0)
    key = np.where(ahead, pos, np.inf)
    # nearest ahead; among equal positions the lowest later row (lane_leaders' stable order)
    best = np.lexsort((np.broadcast_to(rows, (n, n)), key), axis=1)[:, 0]
    has = ahead[rows, best]
    fol, lead = rows[has], best[has]
    leader[fol] = lead
    gap[fol] = (pos[fol, lead] - 0.5 * length[lead]) - (s[fol] + 0.5 * length[fol])
    return leader, gap


def time_headway(gap_m: ArrayLike, speed_mps: ArrayLike, *, check: bool = True) -> FloatArray:
    """Time headway THW = gap / own speed.

    Args:
        gap_m: ``(N,)`` bumper-to-bumper gap to the leader [m]; inf = no leader. Negative gaps
            (overlapping footprints) are clamped to 0, giving THW 0.
        speed_mps: ``(N,)`` own speed [m/s].

    Returns:
        ``(N,)`` THW [s]; inf where there is no leader or the speed is ``<= 0``.

    Raises:
        ValueError: on mismatched shapes or NaN.
    """
    gap = np.asarray(gap_m, dtype=np.float64)
    v = np.asarray(speed_mps, dtype=np.float64)
    if not check:  # arrays the caller built (one shape, no NaN)
        return _time_headway(gap, v)
    if gap.shape != v.shape:
        raise ValueError(f"gap_m {gap.shape} and speed_mps {v.shape} must have one shape")
    if np.isnan(gap).any() or not np.isfinite(v).all():
        raise ValueError("gap_m must not be NaN and speed_mps must be finite")
    return _time_headway(gap, v)


def _time_headway(gap: FloatArray, v: FloatArray) -> FloatArray:
    """:func:`time_headway` on validated arrays."""
    ok = v > 0.0
    out: FloatArray = np.full(np.shape(gap), np.inf)
    np.divide(np.maximum(gap, 0.0), v, out=out, where=ok)
    return out


def time_to_collision(
    gap_m: ArrayLike, v_follower: ArrayLike, v_leader: ArrayLike, *, check: bool = True
) -> FloatArray:
    """Time to collision TTC = gap / (v_follower − v_leader) while closing in.

    Args:
        gap_m: ``(N,)`` bumper-to-bumper gap [m]; inf = no leader; negative gaps are clamped
            to 0 (TTC 0 while closing).
        v_follower: ``(N,)`` follower speed [m/s].
        v_leader: ``(N,)`` leader speed [m/s] (any finite value where there is no leader).

    Returns:
        ``(N,)`` TTC [s]; inf where not closing in (``v_follower <= v_leader``) or no leader.

    Raises:
        ValueError: on mismatched shapes or NaN.
    """
    gap = np.asarray(gap_m, dtype=np.float64)
    vf = np.asarray(v_follower, dtype=np.float64)
    vl = np.asarray(v_leader, dtype=np.float64)
    if not check:  # arrays the caller built (one shape, no NaN)
        return _time_to_collision(gap, vf, vl)
    if not (gap.shape == vf.shape == vl.shape):
        raise ValueError(
            f"gap_m {gap.shape}, v_follower {vf.shape} and v_leader {vl.shape} must match"
        )
    if np.isnan(gap).any() or not (np.isfinite(vf).all() and np.isfinite(vl).all()):
        raise ValueError("gap_m must not be NaN and speeds must be finite")
    return _time_to_collision(gap, vf, vl)


def _time_to_collision(gap: FloatArray, vf: FloatArray, vl: FloatArray) -> FloatArray:
    """:func:`time_to_collision` on validated arrays."""
    closing = vf - vl
    ok = (closing > 0.0) & np.isfinite(gap)
    out: FloatArray = np.full(np.shape(gap), np.inf)
    np.divide(np.maximum(gap, 0.0), closing, out=out, where=ok)
    return out
