"""Oriented rectangles and heading-aligned frames.

Every shape in the metrics layer is a convex quadrilateral stored as an array of shape
``(N, 4, 2)``: ``N`` shapes, four corners each, counter-clockwise, world ``(x, y)`` in metres.
Vehicle footprints and A_ROW boxes (:mod:`socialrow.metrics.arow`) are both built here.

The private ``_as_*`` helpers validate array arguments for the whole metrics layer, so that
every public function fails with a :class:`ValueError` naming the offending argument.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Local corners of a unit rectangle centred on the origin, counter-clockwise, starting at the
# rear-right corner (first axis forward, second axis to the left).
_UNIT_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
_NEXT_CORNER = np.array([1, 2, 3, 0])


def _as_vector(
    name: str,
    value: ArrayLike,
    n: int | None = None,
    *,
    min_value: float | None = None,
    strictly_positive: bool = False,
) -> FloatArray:
    """Validates a finite 1-D float array (scalars are broadcast when ``n`` is given).

    Args:
        name: argument name used in error messages.
        value: the array (or scalar) to check.
        n: required length; a scalar is broadcast to it. ``None`` accepts any length.
        min_value: inclusive lower bound, if any.
        strictly_positive: require ``value > 0``.

    Returns:
        A float64 array of shape ``(n,)``.

    Raises:
        ValueError: on a wrong shape, NaN/inf, or a value out of bounds.
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    if strictly_positive and arr.size and arr.min() <= 0.0:
        raise ValueError(f"{name} must be > 0, got min {arr.min()}")
    if min_value is not None and arr.size and arr.min() < min_value:
        raise ValueError(f"{name} must be >= {min_value}, got min {arr.min()}")
    return arr


def _as_int_vector(name: str, value: ArrayLike, n: int | None = None) -> IntArray:
    """Validates a 1-D integer array (floats with integral values are accepted).

    Raises:
        ValueError: on a wrong shape or non-integral values.
    """
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have shape ({n},), got {arr.shape}")
    if arr.dtype.kind in "iub":
        return arr.astype(np.int64, copy=False)
    if arr.dtype.kind == "f":
        if not np.isfinite(arr).all() or not np.array_equal(arr, np.round(arr)):
            raise ValueError(f"{name} must hold integers")
        return arr.astype(np.int64)
    if arr.size == 0:
        return arr.astype(np.int64)
    raise ValueError(f"{name} must hold integers, got dtype {arr.dtype}")


def _as_corners(name: str, value: ArrayLike, n: int | None = None) -> FloatArray:
    """Validates a finite ``(N, 4, 2)`` corner array.

    Raises:
        ValueError: on a wrong shape or NaN/inf.
    """
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (4, 2):
        raise ValueError(f"{name} must have shape (N, 4, 2), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must hold {n} quadrilaterals, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return arr


def _common_length(**arrays: Any) -> int:
    """Returns the length shared by the 1-D array arguments (scalars do not count).

    Raises:
        ValueError: when the arguments disagree or none is an array.
    """
    sizes = {name: np.shape(a)[0] for name, a in arrays.items() if np.ndim(a) >= 1}
    if not sizes:
        raise ValueError(f"at least one of {', '.join(arrays)} must be a 1-D array")
    if len(set(sizes.values())) > 1:
        detail = ", ".join(f"{k}={v}" for k, v in sizes.items())
        raise ValueError(f"arrays must share one length N, got {detail}")
    return next(iter(sizes.values()))


def rectangle_corners(
    cx: ArrayLike, cy: ArrayLike, heading: ArrayLike, length: ArrayLike, width: ArrayLike
) -> FloatArray:
    """Corners of oriented rectangles.

    Args:
        cx: centre x [m], shape ``(N,)``.
        cy: centre y [m], shape ``(N,)``.
        heading: direction of the length axis [rad], shape ``(N,)``.
        length: extent along the heading [m], ``>= 0``, shape ``(N,)`` or scalar.
        width: extent across the heading [m], ``>= 0``, shape ``(N,)`` or scalar.

    Returns:
        ``(N, 4, 2)`` world corners, counter-clockwise, starting at the rear-right corner
        (rear-right, front-right, front-left, rear-left). Zero length or width gives a
        degenerate (zero-area) rectangle.

    Raises:
        ValueError: on mismatched shapes, NaN/inf or negative sizes.
    """
    n = _common_length(cx=cx, cy=cy, heading=heading, length=length, width=width)
    cx_a = _as_vector("cx", cx, n)
    cy_a = _as_vector("cy", cy, n)
    th = _as_vector("heading", heading, n)
    ln = _as_vector("length", length, n, min_value=0.0)
    wd = _as_vector("width", width, n, min_value=0.0)
    return _corners(cx_a, cy_a, th, ln, wd)


def _corners(
    cx: FloatArray,
    cy: FloatArray,
    heading: FloatArray,
    length: FloatArray,
    width: FloatArray,
    cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """:func:`rectangle_corners` without validation (inputs already checked); ``cos_sin``:
    ``(cos(heading), sin(heading))`` when the caller has them."""
    c, s = cos_sin if cos_sin is not None else (np.cos(heading), np.sin(heading))
    lx = _UNIT_CORNERS[None, :, 0] * length[:, None]  # (N, 4) along heading
    ly = _UNIT_CORNERS[None, :, 1] * width[:, None]  # (N, 4) to the left
    out = np.empty((cx.shape[0], 4, 2))
    out[:, :, 0] = cx[:, None] + lx * c[:, None] - ly * s[:, None]
    out[:, :, 1] = cy[:, None] + lx * s[:, None] + ly * c[:, None]
    return out


def footprints(
    x: ArrayLike, y: ArrayLike, heading: ArrayLike, length: ArrayLike, width: ArrayLike
) -> FloatArray:
    """Vehicle footprints: rectangles centred on the vehicle position.

    Args:
        x: vehicle centre x [m], shape ``(N,)``.
        y: vehicle centre y [m], shape ``(N,)``.
        heading: vehicle heading [rad], shape ``(N,)``.
        length: vehicle length [m], ``> 0``, shape ``(N,)`` or scalar.
        width: vehicle width [m], ``> 0``, shape ``(N,)`` or scalar.

    Returns:
        ``(N, 4, 2)`` counter-clockwise corners (see :func:`rectangle_corners`).

    Raises:
        ValueError: on mismatched shapes, NaN/inf or non-positive sizes.
    """
    n = _common_length(x=x, y=y, heading=heading, length=length, width=width)
    ln = _as_vector("length", length, n, strictly_positive=True)
    wd = _as_vector("width", width, n, strictly_positive=True)
    return _corners(
        _as_vector("x", x, n), _as_vector("y", y, n), _as_vector("heading", heading, n), ln, wd
    )


def to_frame(points: ArrayLike, origin: ArrayLike, heading: ArrayLike) -> FloatArray:
    """Expresses points in per-row frames whose first axis points along ``heading``.

    The returned coordinates are ``(s, n)``: ``s`` along the heading, ``n`` to its left
    (counter-clockwise). Row ``k`` of ``points`` is expressed in frame ``k``.

    Args:
        points: world points [m], shape ``(N, 2)`` or ``(N, K, 2)``.
        origin: frame origins [m], shape ``(N, 2)``.
        heading: frame headings [rad], shape ``(N,)``.

    Returns:
        Local coordinates with the shape of ``points``.

    Raises:
        ValueError: on mismatched shapes or NaN/inf.
    """
    p = np.asarray(points, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float64)
    if p.ndim not in (2, 3) or p.shape[-1] != 2:
        raise ValueError(f"points must have shape (N, 2) or (N, K, 2), got {p.shape}")
    n = p.shape[0]
    if o.shape != (n, 2):
        raise ValueError(f"origin must have shape ({n}, 2), got {o.shape}")
    th = _as_vector("heading", heading, n)
    if not (np.isfinite(p).all() and np.isfinite(o).all()):
        raise ValueError("points and origin must be finite (no NaN or inf)")
    return _to_frame(p, o, th)


def _to_frame(points: FloatArray, origin: FloatArray, heading: FloatArray) -> FloatArray:
    """:func:`to_frame` without validation."""
    c, s = np.cos(heading), np.sin(heading)
    if points.ndim == 3:
        o = origin[:, None, :]
        c, s = c[:, None], s[:, None]
    else:
        o = origin
    d = points - o
    out = np.empty_like(d)
    out[..., 0] = d[..., 0] * c + d[..., 1] * s
    out[..., 1] = -d[..., 0] * s + d[..., 1] * c
    return out


def polygon_areas(corners: ArrayLike) -> FloatArray:
    """Signed shoelace areas of quadrilaterals (positive when counter-clockwise).

    Args:
        corners: ``(N, 4, 2)`` corners [m].

    Returns:
        ``(N,)`` signed areas [m²].
    """
    q = _as_corners("corners", corners)
    return _signed_areas(q)


def _signed_areas(q: FloatArray) -> FloatArray:
    """:func:`polygon_areas` without validation."""
    x, y = q[..., 0], q[..., 1]
    xn, yn = x[..., _NEXT_CORNER], y[..., _NEXT_CORNER]
    out: FloatArray = 0.5 * np.sum(x * yn - xn * y, axis=-1)
    return out
