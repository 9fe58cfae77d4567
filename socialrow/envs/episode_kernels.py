"""Compiled (numba) passes of the episode layer's per-step arithmetic (:mod:`.episode`).

Why: at B = 1 the episode layer around a world step is a few dozen vehicles and a handful of
agents, and written as whole-array NumPy each of its small formulas (finite-difference
accelerations, same-lane leaders, THW/TTC, the SCE terms) is several NumPy calls of ~1 µs
each, mostly call overhead: ~100 µs per step, more than the world step itself. Each function
here is one such group of formulas as one loop.

Bit for bit: the loops perform the very operations of the NumPy formulations they replace,
in the same order (no fastmath, so no reassociation and no fused multiply-add), and take
every transcendental (``cos``, ``sin``) as an operand computed by NumPy.
``tests/envs/test_episode_kernels.py`` checks each against its NumPy original.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from socialrow.metrics.geometry import FloatArray, IntArray


@njit(cache=True)
def _np_maximum(a: float, b: float) -> float:
    """``np.maximum(a, b)`` with its signed zeros: ``b`` unless ``a > b`` (NaN propagates)."""
    if a != a:
        return a
    return a if a > b else b


@njit(cache=True)
def frame_kinematics(
    ids: IntArray,
    x: FloatArray,
    y: FloatArray,
    speed: FloatArray,
    cos: FloatArray,
    sin: FloatArray,
    prev_ids: IntArray,
    prev_velocity: FloatArray,
    dt_s: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, tuple[IntArray, FloatArray] | None]:
    """Positions, velocities, finite-difference accelerations and longitudinal accelerations
    of one frame, as :meth:`Episode.observe` computes them with NumPy.

    Args:
        ids: ``(N,)`` metrics ids of the frame's vehicles.
        x, y: ``(N,)`` centres [m]; ``speed``: ``(N,)`` [m/s].
        cos, sin: ``(N,)`` NumPy's ``cos``/``sin`` of the headings.
        prev_ids: ``(M,)`` the previous frame's ids, sorted; ``prev_velocity``: ``(M, 2)``
            their velocities [m/s] in that order.
        dt_s: the step [s].

    Returns:
        ``position`` ``(N, 2)`` [m], ``velocity`` ``(N, 2)`` [m/s] (``v · (cos, sin)``),
        ``acceleration`` ``(N, 2)`` [m/s²] (``(v − v_prev) / dt`` of the same id, 0 for a new
        id; the id found as ``np.searchsorted``'s left insertion point, clipped to the last
        entry), ``accel_long`` ``(N,)`` [m/s²] (acceleration along the heading), and the next
        step's ``prev_ids``/``prev_velocity`` (``ids[np.argsort(ids)]`` and the velocities in
        that order) — or, when ``ids`` repeat an id (an order any sort may break differently
        from NumPy's), ``None`` for the caller to sort with NumPy.
    """
    n, m = ids.shape[0], prev_ids.shape[0]
    position = np.empty((n, 2))
    velocity = np.empty((n, 2))
    acceleration = np.zeros((n, 2))
    accel_long = np.empty(n)
    for i in range(n):
        position[i, 0], position[i, 1] = x[i], y[i]
        vx, vy = speed[i] * cos[i], speed[i] * sin[i]
        velocity[i, 0], velocity[i, 1] = vx, vy
        if m:
            lo, hi = 0, m  # np.searchsorted(prev_ids, ids[i]), side="left"
            while lo < hi:
                mid = (lo + hi) >> 1
                if prev_ids[mid] < ids[i]:
                    lo = mid + 1
                else:
                    hi = mid
            at = min(lo, m - 1)
            if prev_ids[at] == ids[i]:
                acceleration[i, 0] = (vx - prev_velocity[at, 0]) / dt_s
                acceleration[i, 1] = (vy - prev_velocity[at, 1]) / dt_s
        accel_long[i] = acceleration[i, 0] * cos[i] + acceleration[i, 1] * sin[i]
    # unique ids have one sorting permutation, whatever the sort: NumPy's argsort's
    by_id = np.argsort(ids)
    sorted_ids = ids[by_id]
    for i in range(n - 1):
        if sorted_ids[i] == sorted_ids[i + 1]:
            return position, velocity, acceleration, accel_long, None
    sorted_velocity = np.empty((n, 2))
    for i in range(n):
        sorted_velocity[i, 0], sorted_velocity[i, 1] = velocity[by_id[i], 0], velocity[by_id[i], 1]
    return position, velocity, acceleration, accel_long, (sorted_ids, sorted_velocity)


@njit(cache=True)
def lane_leader_headways(
    lane: IntArray, s: FloatArray, length: FloatArray, speed: FloatArray
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Same-lane leaders, bumper gaps, THW and TTC of one frame in one pass: what
    ``lane_leaders(check=False)`` and :func:`~socialrow.envs.episode.leader_headways` give.

    The rows sorted by lane, then ``s`` (two stable sorts: ``np.lexsort((s, lane))``'s
    order, equal ``s`` in row order); each row's leader is the next row of its lane (none
    for a negative lane id).

    Args:
        lane: ``(N,)`` lane ids (negative: unknown, no leader, leads nobody).
        s: ``(N,)`` centre along the lane [m]; ``length``: ``(N,)`` [m].
        speed: ``(N,)`` [m/s].

    Returns:
        ``(leader, gap, thw, ttc)``: ``(N,)`` leader row (−1 without), bumper gap
        ``(s_l − len_l/2) − (s_f + len_f/2)`` [m] (inf without), THW ``max(gap, 0) / v`` [s]
        (inf where ``v <= 0``) and TTC ``max(gap, 0) / (v − v_l)`` [s] (inf without a leader
        or while not closing in).
    """
    n = lane.shape[0]
    leader = np.full(n, -1, dtype=np.int64)
    gap = np.full(n, np.inf)
    if n >= 2:
        by_s = np.argsort(s, kind="mergesort")
        order = by_s[np.argsort(lane[by_s], kind="mergesort")]
        for q in range(n - 1):
            fol, lead = order[q], order[q + 1]
            if lane[fol] == lane[lead] and lane[fol] >= 0:
                leader[fol] = lead
                gap[fol] = (s[lead] - 0.5 * length[lead]) - (s[fol] + 0.5 * length[fol])
    thw, ttc = leader_headway_columns(leader, gap, speed)
    return leader, gap, thw, ttc


@njit(cache=True, inline="always")
def leader_headway_columns(
    leader: IntArray, gap: FloatArray, speed: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """THW ``max(gap, 0) / v`` [s] (inf where ``v <= 0``) and TTC ``max(gap, 0) /
    (v − v_leader)`` [s] (inf without a leader, while not closing in or for an infinite gap)
    of every vehicle to its leader (row ``leader``, −1 for none; bumper ``gap`` [m]; ``speed``
    [m/s]): :func:`~socialrow.metrics.headway.time_headway` and
    :func:`~socialrow.metrics.headway.time_to_collision` element by element, with NumPy's
    ``maximum``."""
    n = gap.shape[0]
    thw = np.full(n, np.inf)
    ttc = np.full(n, np.inf)
    for i in range(n):
        clamped = _np_maximum(gap[i], 0.0)
        if speed[i] > 0.0:
            thw[i] = clamped / speed[i]
        if leader[i] >= 0:
            closing = speed[i] - speed[leader[i]]
            if closing > 0.0 and np.isfinite(gap[i]):
                ttc[i] = clamped / closing
    return thw, ttc


@njit(cache=True)
def sce_terms(
    speed: FloatArray,
    weighted: FloatArray,
    step: int,
    accel: FloatArray,
    prev_accel: FloatArray,
    ttc: FloatArray,
    r_d: FloatArray,
    arrived: np.ndarray,
    crashed: np.ndarray,
    offroad: np.ndarray,
    dt_s: float,
    v_ref_mps: float,
    w_speed: float,
    w_comfort: float,
    w_safety: float,
    ttc_threshold_s: float,
    terminal_collision: float,
    terminal_offroad: float,
    terminal_arrived: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, bool]:
    """The SCE terms (eq. 9–13) of A agents at one step, as ``running_speed_reward``,
    ``comfort_reward``, ``safety_reward`` and ``terminal_rewards`` compute them, and their
    sum in ``sce_reward``'s order.

    Args:
        speed: ``(A,)`` speeds [m/s]; ``weighted``: ``(A,)`` running ``Σ k·|v_k − v_ref|``.
        step: the step index k of the episode (0 at its first update).
        accel, prev_accel: ``(A,)`` longitudinal accelerations now and before [m/s²].
        ttc: ``(A,)`` TTC [s]; ``r_d``: ``(A,)`` the r_d term.
        arrived, crashed, offroad: ``(A,)`` terminal flags.
        dt_s: the step [s]; ``v_ref_mps``: reference speed [m/s].
        w_speed, w_comfort, w_safety: ω_v, ω_c, ω_s; ``ttc_threshold_s``: τ [s].
        terminal_collision, terminal_offroad, terminal_arrived: ω_t times each outcome.

    Returns:
        ``(r_v, weighted, r_c, r_s, r_t, total, ok)``; ``ok`` is False where
        ``comfort_reward`` or ``safety_reward`` would raise (a non-finite acceleration, a NaN
        TTC).
    """
    a = speed.shape[0]
    r_v, new_weighted = np.empty(a), np.empty(a)
    r_c, r_s, r_t, total = np.empty(a), np.empty(a), np.empty(a), np.empty(a)
    ok = True
    # k(k+1)/2 as Python computes it from the int step; 1 on the first step (not used there)
    denominator = 1.0 if step == 0 else (step * (step + 1)) / 2.0
    for i in range(a):
        dev = abs(speed[i] - v_ref_mps)
        if step == 0:
            new_weighted[i] = 0.0
            r_v[i] = -w_speed * dev
        else:
            new_weighted[i] = weighted[i] + step * dev
            r_v[i] = -w_speed * new_weighted[i] / denominator
        if not (np.isfinite(accel[i]) and np.isfinite(prev_accel[i])) or ttc[i] != ttc[i]:
            ok = False
        r_c[i] = -w_comfort * abs(accel[i] - prev_accel[i]) / dt_s
        clamped = (ttc_threshold_s - _np_maximum(ttc[i], 0.0)) / ttc_threshold_s
        r_s[i] = -w_safety * _np_maximum(0.0, clamped)
        if crashed[i]:
            r_t[i] = terminal_collision
        elif offroad[i]:
            r_t[i] = terminal_offroad
        elif arrived[i]:
            r_t[i] = terminal_arrived
        else:
            r_t[i] = 0.0
        total[i] = 0.0 + r_v[i] + r_c[i] + r_s[i] + r_d[i] + r_t[i]
    return r_v, new_weighted, r_c, r_s, r_t, total, ok


@njit(cache=True)
def agent_leader_columns(
    rows: IntArray,
    leader: IntArray,
    gap: FloatArray,
    length: FloatArray,
    speed: FloatArray,
    thw: FloatArray,
    ttc: FloatArray,
    box_length: FloatArray,
) -> FloatArray:
    """The agents' float ``infos`` columns of the frame's leaders and boxes, as
    :meth:`Episode.infos` computes them with NumPy.

    Args:
        rows: ``(A,)`` the agents' frame rows.
        leader, gap: ``(N,)`` each row's leader row (−1 without) and bumper gap [m].
        length, speed: ``(N,)`` [m], [m/s]; ``thw``, ``ttc``: ``(N,)`` [s].
        box_length: ``(N,)`` A_ROW box lengths [m].

    Returns:
        ``(5, A)``: ``arow_length_m``, ``thw_s``, ``ttc_s``, ``leader_distance_m`` (centre to
        centre, ``gap + (len + len_l)/2``; inf without a leader) and ``leader_speed_mps``
        (0 without) of each agent.
    """
    a = rows.shape[0]
    out = np.empty((5, a))
    for i in range(a):
        r = rows[i]
        out[0, i], out[1, i], out[2, i] = box_length[r], thw[r], ttc[r]
        lead = leader[r]
        if lead >= 0:
            out[3, i] = gap[r] + 0.5 * (length[r] + length[lead])
            out[4, i] = speed[lead]
        else:
            out[3, i] = np.inf
            out[4, i] = 0.0
    return out


__all__ = [
    "agent_leader_columns",
    "frame_kinematics",
    "lane_leader_headways",
    "leader_headway_columns",
    "sce_terms",
]
