"""Per-vehicle time series: finite differences, yaw rate, lane changes."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from socialrow.metrics.geometry import FloatArray, _as_int_vector, _as_vector


def _check_dt(dt_s: float) -> float:
    dt = float(dt_s)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
    return dt


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Wraps angles to ``[-π, π)`` [rad]."""
    a = np.asarray(angle_rad, dtype=np.float64)
    out: FloatArray = (a + np.pi) % (2.0 * np.pi) - np.pi
    return out


def finite_difference(values: ArrayLike, dt_s: float) -> FloatArray:
    """Backward differences ``(v[t] − v[t−1]) / dt``.

    Args:
        values: ``(T,)`` samples taken every ``dt_s``.
        dt_s: sample period [s], > 0.

    Returns:
        ``(T−1,)`` rates (empty for ``T < 2``), in the unit of ``values`` per second.

    Raises:
        ValueError: on a non-1-D or non-finite input or a bad ``dt_s``.
    """
    v = _as_vector("values", values)
    out: FloatArray = np.diff(v) / _check_dt(dt_s)
    return out


def yaw_rate(headings: ArrayLike, dt_s: float) -> FloatArray:
    """Yaw rate from headings, unwrapping the ±π jump.

    Args:
        headings: ``(T,)`` headings [rad] sampled every ``dt_s``.
        dt_s: sample period [s], > 0.

    Returns:
        ``(T−1,)`` yaw rates [rad/s], each change wrapped to ``[-π, π)`` first.

    Raises:
        ValueError: on a non-1-D or non-finite input or a bad ``dt_s``.
    """
    h = _as_vector("headings", headings)
    out: FloatArray = wrap_angle(np.diff(h)) / _check_dt(dt_s)
    return out


def count_lane_changes(lane_ids: ArrayLike) -> int:
    """Number of completed lane changes: changes of lane id between known samples.

    Unknown samples (negative lane id) are skipped, so ``[1, -1, 2]`` is one change and
    ``[1, -1, 1]`` none.

    Args:
        lane_ids: ``(T,)`` integer lane ids over time.

    Returns:
        The number of changes.

    Raises:
        ValueError: on a non-1-D or non-integer input.
    """
    lanes = _as_int_vector("lane_ids", lane_ids)
    known = lanes[lanes >= 0]
    return int(np.count_nonzero(known[1:] != known[:-1]))
