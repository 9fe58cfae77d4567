"""Road frames and lanes of recorded trajectories that carry no lane ids.

Everything here is measured in heading-aligned frames, never in raw x/y, so that a rigid
motion of the whole recording (shift or rotation) changes no lane, no ``s`` and no density.

**Direction groups** (:func:`road_frames`). The travel directions are the peaks of the
speed-weighted histogram of all rows' headings (5° bins counted from the headings' axial mean,
smoothed with σ = 10°, peaks at least ``group_gap_rad`` = 45° apart and at least 5 % of the
highest), each refined to the circular mean of the headings within half that angle of it: a
one-way road has one direction, a two-way highway two (opposite), a four-way intersection one
per approach. Every row (a vehicle at one frame) belongs to the direction nearest its own
heading, so a turning vehicle moves from one group to the next. In a group's frame, ``s_m`` is the
coordinate along the group direction and ``lateral_m`` the offset to its left.

**Lanes** (:func:`cluster_lanes`). Within each group the lateral offsets of all its rows are
histogrammed (0.1 m bins, measured from the group's smallest offset), smoothed with a Gaussian
of σ = ``lane_width_m``/8 and split at the density minimum between neighbouring peaks; peaks
closer than 0.6·``lane_width_m`` or less prominent than 5 % of the highest peak do not count
(so a jittery lane is not split and a quiet shoulder lane is kept). Lanes are numbered per
group from the right (smallest offset) to the left, groups after one another. Finally a
vehicle's lane must hold for ``min_dwell_s``: shorter visits (a vehicle weaving on a lane line)
keep the lane it came from, so that jitter is not counted as lane changes.

This assumes roughly straight roads within a direction group (motorway stretches such as
highD or NGSIM); on curved roads prefer lane ids from the data (or CommonRoad lanelets).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.batch import stable_argsort
from socialrow.metrics.kernels import (
    count_below,
    direction_frames,
    heading_histogram,
    near_direction,
    offset_histogram,
    smooth_visits,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

LANE_WIDTH_M = 3.7
"""Nominal lane width [m] (12 ft, the US interstate standard; highD lanes are 3.5–3.75 m)."""
GROUP_GAP_RAD = np.pi / 4
"""Angular gap between vehicle directions that separates two direction groups [rad]."""
MIN_DWELL_S = 1.0
"""Time a vehicle must stay in a clustered lane for the visit to count [s]."""
_BIN_M = 0.1
_DIRECTION_BINS = 72  # 5° bins of the heading histogram
_DIRECTION_SIGMA_RAD = np.radians(10.0)


@dataclass(frozen=True)
class RoadFrames:
    """Heading-aligned road frames of a recording's rows.

    Attributes:
        directions_rad: ``(G,)`` travel direction of each direction group [rad].
        group: ``(R,)`` direction group of each row.
        s_m: ``(R,)`` coordinate along the row's group direction [m].
        lateral_m: ``(R,)`` offset to the left of the group direction [m].
        stretch_m: ``(G,)`` length of road each group covers: range of ``s_m`` [m].
    """

    directions_rad: FloatArray
    group: IntArray
    s_m: FloatArray
    lateral_m: FloatArray
    stretch_m: FloatArray


def _direction_centres(
    heading: FloatArray,
    weight: FloatArray,
    min_separation_rad: float,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """Travel directions: peaks of the weighted circular histogram of headings [rad].

    The histogram's bins start at the headings' axial mean direction, which turns with the
    scene, so a rotation of the whole recording rotates the result and changes nothing else.
    ``heading_cos_sin``: ``np.cos`` and ``np.sin`` of ``heading`` if the caller has them.
    """
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    # Real arithmetic throughout (complex exponentials of every row cost 4× as much), and
    # cos 2θ = 2cos²θ − 1, sin 2θ = 2 sinθ cosθ from the one cos/sin pass. The sums are
    # NumPy's pairwise ones, not np.dot: BLAS's dot runs on every core above 10,000 rows
    # (its sum then depends on the core count) and its idle threads spin for a while after,
    # which cost ~45 ms of CPU per 100k-row score on two cores, as much as scoring itself.
    if heading_cos_sin is None:
        heading_cos_sin = (np.cos(heading), np.sin(heading))
    # One scratch array serves both row-sized products (each fresh temporary of a 10M-row
    # recording is 80 MB of pages to fault in).
    cos_h, sin_h = heading_cos_sin
    wc, ws = weight * cos_h, weight * sin_h
    scratch = np.multiply(wc, cos_h)
    sum_wcc = float(scratch.sum())
    sum_wsc = float(np.multiply(ws, cos_h, out=scratch).sum())
    z2 = complex(2.0 * sum_wcc - float(weight.sum()), 2.0 * sum_wsc)
    del cos_h, sin_h
    ref = float(np.angle(z2) / 2.0) if abs(z2) > 1e-9 * max(float(weight.sum()), 1.0) else 0.0
    nbins = _DIRECTION_BINS
    width = 2 * np.pi / nbins
    hist = heading_histogram(heading, weight, ref, width, nbins)
    dens = gaussian_filter1d(hist, sigma=_DIRECTION_SIGMA_RAD / width, mode="wrap")
    tiled = np.concatenate([dens, dens, dens])
    peaks, _ = find_peaks(
        tiled,
        distance=max(1, int(min_separation_rad / width)),
        prominence=0.05 * float(dens.max()),
    )
    peaks = peaks[(peaks >= nbins) & (peaks < 2 * nbins)] - nbins
    if peaks.size == 0:
        return np.array([float(np.arctan2(ws.sum(), wc.sum()))])
    centres = ref + (peaks + 0.5) * width
    # refine each centre: circular mean of the headings within half a separation of it
    out = []
    for c in centres:
        near = near_direction(heading, float(c), 0.5 * min_separation_rad)
        zc, zs = float(wc[near].sum()), float(ws[near].sum())
        out.append(float(np.arctan2(zs, zc)) if (zc, zs) != (0.0, 0.0) else float(c))
    return np.asarray(out)


def road_frames(
    vehicle_id: ArrayLike,
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    speed_mps: ArrayLike,
    *,
    group_gap_rad: float = GROUP_GAP_RAD,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> RoadFrames:
    """Direction groups and heading-aligned coordinates of every row.

    Args:
        vehicle_id: ``(R,)`` integer vehicle ids.
        x_m: ``(R,)`` centre x [m].
        y_m: ``(R,)`` centre y [m].
        heading_rad: ``(R,)`` headings [rad].
        speed_mps: ``(R,)`` speeds [m/s] (weights: moving rows say more about the road).
        group_gap_rad: smallest angle between two travel directions [rad].
        heading_cos_sin: ``np.cos`` and ``np.sin`` of ``heading_rad`` (float64) where the
            caller has them already (scoring shares them with the A_ROW boxes).

    Returns:
        The road frames (see :class:`RoadFrames`).
    """
    vid = np.asarray(vehicle_id, dtype=np.int64)
    x = np.asarray(x_m, dtype=np.float64)
    y = np.asarray(y_m, dtype=np.float64)
    th = np.asarray(heading_rad, dtype=np.float64)
    v = np.abs(np.asarray(speed_mps, dtype=np.float64))
    n = vid.shape[0]
    if n == 0:
        z = np.zeros(0)
        return RoadFrames(np.zeros(1), np.zeros(0, np.int64), z, z.copy(), np.zeros(1))
    directions = np.ascontiguousarray(
        _direction_centres(th, v + 0.1, group_gap_rad, heading_cos_sin), dtype=np.float64
    )
    # Nearest direction, x·c + y·s and −x·s + y·c with the group's cos/sin (computed once
    # per group), and each group's range of s: one compiled pass (direction_frames).
    group, s_m, lat, stretch = direction_frames(
        th, x, y, directions, np.cos(directions), np.sin(directions)
    )
    return RoadFrames(directions, group, s_m, lat, stretch)


def _split_offsets(offsets: FloatArray, lane_width_m: float) -> FloatArray:
    """Lane boundaries (ascending) in a set of lateral offsets [m]."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.signal import find_peaks

    lo = float(offsets.min())
    span = float(offsets.max()) - lo
    if span < 0.6 * lane_width_m:
        return np.zeros(0)
    nbins = int(np.ceil(span / _BIN_M)) + 1
    hist = offset_histogram(offsets, lo, _BIN_M, nbins)
    pad = int(np.ceil(lane_width_m / _BIN_M))
    dens = gaussian_filter1d(np.pad(hist, pad), sigma=lane_width_m / 8 / _BIN_M, mode="constant")
    peaks, _ = find_peaks(
        dens,
        distance=max(1, int(0.6 * lane_width_m / _BIN_M)),
        prominence=0.05 * float(dens.max()),
    )
    if peaks.size < 2:
        return np.zeros(0)
    bounds = []
    for a, b in itertools.pairwise(peaks):
        seg = dens[a : b + 1]
        m = np.flatnonzero(seg == seg.min())
        k = a + int(m[m.size // 2])
        bounds.append(lo + (k - pad + 0.5) * _BIN_M)
    return np.asarray(bounds)


def _smooth_visits(
    lane: IntArray, vehicle_id: IntArray, min_dwell_rows: int, *, compiled: bool = True
) -> IntArray:
    """Replaces visits shorter than ``min_dwell_rows`` rows by the lane before (or after).

    Rows are in time order within each vehicle (``cluster_lanes``' contract). Ids spanning
    little take the compiled sequential form (:func:`~socialrow.metrics.kernels.smooth_visits`,
    the same lanes); the NumPy form (also with ``compiled=False``, the tests' reference)
    works on runs (maximal stretches of one vehicle in one lane), not rows: the runs are few,
    so after two gathers and one comparison over the rows everything is per run.
    """
    if min_dwell_rows <= 1 or lane.size == 0:
        return lane
    lo, hi = int(vehicle_id.min()), int(vehicle_id.max())
    if compiled and hi - lo < 4 * lane.size + (1 << 16):
        return smooth_visits(lane, vehicle_id, min_dwell_rows, lo, hi - lo + 1)
    order = stable_argsort(vehicle_id)
    lv = lane[order]
    vv = vehicle_id[order]
    n = lv.size
    new_vehicle = np.empty(n, dtype=bool)
    new_vehicle[0] = True
    np.not_equal(vv[1:], vv[:-1], out=new_vehicle[1:])
    new_run = new_vehicle.copy()
    new_run[1:] |= lv[1:] != lv[:-1]
    run_start = np.flatnonzero(new_run)
    run_len = np.diff(np.append(run_start, n))
    valid = run_len >= min_dwell_rows
    if valid.all():
        return lane
    runs = np.arange(run_start.size)
    first_run = new_vehicle[run_start]  # the run opens its vehicle's rows
    seg_first = np.maximum.accumulate(np.where(first_run, runs, 0))
    last_run = np.append(first_run[1:], True)
    seg_last = np.minimum.accumulate(np.where(last_run, runs, runs.size)[::-1])[::-1]
    fwd = np.maximum.accumulate(np.where(valid, runs, -1))  # last valid run at or before
    bwd = np.minimum.accumulate(np.where(valid, runs, runs.size)[::-1])[::-1]  # first after
    src = np.where(fwd >= seg_first, fwd, np.where(bwd <= seg_last, bwd, runs))
    run_lane = lv[run_start]
    out = np.empty_like(lane)
    out[order] = np.repeat(run_lane[src], run_len)
    return out


def cluster_lanes(
    frames: RoadFrames,
    vehicle_id: ArrayLike,
    *,
    lane_width_m: float = LANE_WIDTH_M,
    min_dwell_s: float = MIN_DWELL_S,
    dt_s: float = 0.1,
) -> IntArray:
    """Lane ids from lateral offsets (module docstring).

    Args:
        frames: the rows' road frames from :func:`road_frames`.
        vehicle_id: ``(R,)`` vehicle ids of the rows, in time order within each vehicle.
        lane_width_m: nominal lane width [m], > 0.
        min_dwell_s: shortest visit of a lane that counts [s]; 0 keeps every change.
        dt_s: time between frames [s].

    Returns:
        ``(R,)`` int64 lane ids, ``>= 0``.

    Raises:
        ValueError: on a non-positive lane width or time step.
    """
    if not (np.isfinite(lane_width_m) and lane_width_m > 0):
        raise ValueError(f"lane_width_m must be > 0, got {lane_width_m}")
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    vid = np.asarray(vehicle_id, dtype=np.int64)
    lane = np.zeros(vid.shape[0], dtype=np.int64)
    offset = 0
    groups = frames.directions_rad.size
    for g in range(groups):
        rows: slice | IntArray
        if groups == 1:  # one direction (one-way roads): every row, no gathers
            rows, lat = slice(None), frames.lateral_m
        else:
            rows = np.flatnonzero(frames.group == g)
            lat = frames.lateral_m[rows]
        if lat.size == 0:
            continue
        bounds = _split_offsets(lat, lane_width_m)
        lane[rows] = count_below(lat, bounds, offset)  # offset + np.searchsorted(bounds, lat)
        offset += bounds.size + 1
    dwell_rows = round(min_dwell_s / dt_s)
    return _smooth_visits(lane, vid, dwell_rows)
