"""Absolute right-of-way area A_ROW (paper §III-C, eq. 5–7).

A_ROW of vehicle j is a box ahead of j whose width is j's width ω and whose length is the
density-discounted stopping distance (eq. 7)::

    L = v² / (2 a_max) · 1 / (1 + k_ρ ρ)

with v the speed [m/s], a_max the maximum deceleration [m/s²], ρ the road density
[vehicles/km, all lanes together] and k_ρ the density coefficient [km/vehicle].

Two forms are provided (:class:`ArowConfig`.form):

* ``"oriented"`` (default): a box of length L and width ω along the heading θ, starting at
  the front bumper (centre + length/2 along θ). Rotation and translation invariant.
* ``"axis_aligned"``: the paper-exact eq. (5–6) with (x, y) the vehicle centre,
  ``min(x, x + L cosθ) ≤ X ≤ max(x, x + L cosθ)`` and ``|Y − y| ≤ ω/2``. Its frame is the
  world x-axis (heading 0, or π when cosθ < 0) and its extent along that axis is L|cosθ|.
  It is NOT rotation invariant: the same scene rotated gives other boxes (a vehicle heading
  along y has a zero-length box), so use it only to reproduce the paper on x-aligned roads.

Every box is described in its own frame (origin, axis heading) as the rectangle
``0 ≤ s ≤ length_m``, ``|n| ≤ width_m / 2``; :mod:`socialrow.metrics.violations` uses that
frame to tell lateral entries from longitudinal ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from socialrow.metrics.geometry import FloatArray, _as_vector, _common_length, _corners
from socialrow.metrics.kernels import arow_geometry

ArowForm = Literal["oriented", "axis_aligned"]
AttributionMode = Literal["auto", "geometric", "priority"]


@dataclass(frozen=True)
class ArowConfig:
    """How A_ROW boxes are built."""

    a_max_mps2: float = 5.0
    """Maximum deceleration a_max in the stopping distance [m/s²], > 0."""
    k_rho_km: float = 0.01
    """Density coefficient k_ρ [km/vehicle], >= 0 (0.01 halves L at 100 vehicles/km)."""
    form: ArowForm = "oriented"
    """Box form: ``"oriented"`` along the heading from the front bumper, or the paper-exact
    ``"axis_aligned"`` eq. (5–6) from the centre (not rotation invariant)."""
    min_length_m: float = 0.0
    """Floor on L [m], >= 0; 0 keeps the paper's zero-length (never overlapping) box at
    standstill."""
    attribution: AttributionMode = "auto"
    """Who is charged with a violation (and its r_d): ``"geometric"`` — the vehicle whose
    footprint entered the other's box across its lateral side (the paper); ``"priority"`` — the
    vehicle without priority by the road's rules (:mod:`socialrow.metrics.priority`): an entry
    by a priority vehicle into the box of one that had to yield is that vehicle's yield
    failure; ``"auto"`` — priority where the road defines priorities, else geometric."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.a_max_mps2) and self.a_max_mps2 > 0):
            raise ValueError(f"a_max_mps2 must be finite and > 0, got {self.a_max_mps2}")
        if not (np.isfinite(self.k_rho_km) and self.k_rho_km >= 0):
            raise ValueError(f"k_rho_km must be finite and >= 0, got {self.k_rho_km}")
        if self.form not in ("oriented", "axis_aligned"):
            raise ValueError(f"form must be 'oriented' or 'axis_aligned', got {self.form!r}")
        if not (np.isfinite(self.min_length_m) and self.min_length_m >= 0):
            raise ValueError(f"min_length_m must be finite and >= 0, got {self.min_length_m}")
        if self.attribution not in ("auto", "geometric", "priority"):
            raise ValueError(
                f"attribution must be 'auto', 'geometric' or 'priority', got {self.attribution!r}"
            )


class ArowBoxes(NamedTuple):
    """A_ROW boxes of N vehicles, each the rectangle ``0 ≤ s ≤ length_m, |n| ≤ width_m/2``
    in its own frame (``s`` along ``axis_heading`` from ``origin``, ``n`` to the left)."""

    corners: FloatArray
    """``(N, 4, 2)`` world corners [m], counter-clockwise."""
    origin: FloatArray
    """``(N, 2)`` frame origin [m]: front bumper centre (oriented) or vehicle centre
    (axis_aligned)."""
    axis_heading: FloatArray
    """``(N,)`` frame heading [rad]: the vehicle heading (oriented), 0 or π (axis_aligned)."""
    length_m: FloatArray
    """``(N,)`` box extent along ``axis_heading`` [m]: L (oriented) or L|cosθ|
    (axis_aligned)."""
    width_m: FloatArray
    """``(N,)`` box width [m] (the vehicle width ω)."""
    stopping_length_m: FloatArray
    """``(N,)`` L of eq. (7) after ``min_length_m`` [m]."""


def arow_length(
    speed_mps: ArrayLike, density_veh_km: ArrayLike, a_max_mps2: float, k_rho_km: float
) -> FloatArray:
    """A_ROW length, eq. (7): ``L = v² / (2 a_max) · 1 / (1 + k_ρ ρ)``.

    Args:
        speed_mps: speed v [m/s], scalar or array (``|v|`` is used, so reversing counts too).
        density_veh_km: road density ρ [vehicles/km, all lanes], ``>= 0``, scalar or an array
            broadcastable against ``speed_mps``.
        a_max_mps2: maximum deceleration [m/s²], ``> 0``.
        k_rho_km: density coefficient [km/vehicle], ``>= 0``.

    Returns:
        Lengths [m] with the broadcast shape of the inputs (``(N,)`` for ``(N,)`` speeds).

    Raises:
        ValueError: on NaN/inf, shapes that do not broadcast or out-of-range parameters.
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    rho = np.asarray(density_veh_km, dtype=np.float64)
    if not (np.isfinite(v).all() and np.isfinite(rho).all()):
        raise ValueError("speed_mps and density_veh_km must be finite (no NaN or inf)")
    if rho.size and rho.min() < 0:
        raise ValueError(f"density_veh_km must be >= 0, got min {rho.min()}")
    try:
        np.broadcast_shapes(v.shape, rho.shape)
    except ValueError:
        raise ValueError(
            f"density_veh_km shape {rho.shape} does not broadcast against speed {v.shape}"
        ) from None
    if not (np.isfinite(a_max_mps2) and a_max_mps2 > 0):
        raise ValueError(f"a_max_mps2 must be finite and > 0, got {a_max_mps2}")
    if not (np.isfinite(k_rho_km) and k_rho_km >= 0):
        raise ValueError(f"k_rho_km must be finite and >= 0, got {k_rho_km}")
    return _arow_length(v, rho, a_max_mps2, k_rho_km)


def _arow_length(v: FloatArray, rho: FloatArray, a_max: float, k_rho: float) -> FloatArray:
    """:func:`arow_length` without validation."""
    out: FloatArray = v * v / (2.0 * a_max) / (1.0 + k_rho * rho)
    return out


def local_density(x: ArrayLike, y: ArrayLike, radius_m: float) -> FloatArray:
    """Road density ρ around each vehicle, for eq. (7) where the road stretch is not known.

    Counts the vehicles (itself included) whose centres lie within ``radius_m`` of each
    vehicle, all lanes and directions together, per km of a stretch ``2 · radius_m`` long:
    ``ρ_j = count_j / (2 radius_m / 1000)``. Euclidean distances: rotation invariant.

    Args:
        x: ``(N,)`` centre x [m]; ``y``: ``(N,)`` centre y [m].
        radius_m: half the stretch [m], > 0.

    Returns:
        ``(N,)`` ρ [vehicles/km].

    Raises:
        ValueError: on mismatched shapes, NaN/inf or a non-positive radius.
    """
    n = _common_length(x=x, y=y)
    xs, ys = _as_vector("x", x, n), _as_vector("y", y, n)
    if not (np.isfinite(radius_m) and radius_m > 0):
        raise ValueError(f"radius_m must be finite and > 0, got {radius_m}")
    d2 = (xs[:, None] - xs[None, :]) ** 2 + (ys[:, None] - ys[None, :]) ** 2
    count = (d2 <= radius_m * radius_m).sum(axis=1)
    out: FloatArray = count / (2.0 * radius_m / 1000.0)
    return out


def arow_boxes(
    x: ArrayLike,
    y: ArrayLike,
    heading: ArrayLike,
    speed: ArrayLike,
    length: ArrayLike,
    width: ArrayLike,
    density_veh_km: ArrayLike,
    config: ArowConfig | None = None,
) -> ArowBoxes:
    """A_ROW boxes of N vehicles.

    Args:
        x: vehicle centre x [m], shape ``(N,)``.
        y: vehicle centre y [m], shape ``(N,)``.
        heading: heading θ [rad], shape ``(N,)``.
        speed: speed v [m/s], shape ``(N,)``.
        length: vehicle length [m], ``> 0``, shape ``(N,)`` or scalar.
        width: vehicle width ω [m], ``> 0``, shape ``(N,)`` or scalar.
        density_veh_km: road density ρ [vehicles/km, all lanes], scalar or ``(N,)``.
        config: box parameters; ``ArowConfig()`` when omitted.

    Returns:
        The boxes (see :class:`ArowBoxes`).

    Raises:
        ValueError: on mismatched shapes, NaN/inf or non-positive sizes.
    """
    n = _common_length(x=x, y=y, heading=heading, speed=speed)
    return _arow_boxes(
        _as_vector("x", x, n),
        _as_vector("y", y, n),
        _as_vector("heading", heading, n),
        _as_vector("speed", speed, n),
        _as_vector("length", length, n, strictly_positive=True),
        _as_vector("width", width, n, strictly_positive=True),
        _as_vector("density_veh_km", density_veh_km, n, min_value=0.0),
        config if config is not None else ArowConfig(),
    )


def _arow_boxes(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    length: FloatArray,
    width: FloatArray,
    density: FloatArray,
    config: ArowConfig,
    cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> ArowBoxes:
    """:func:`arow_boxes` on validated arrays; ``cos_sin``: ``(cos, sin)`` of ``heading`` when
    the caller has them."""
    stop = _arow_length(speed, density, config.a_max_mps2, config.k_rho_km)
    if config.min_length_m > 0.0:
        stop = np.maximum(stop, config.min_length_m)
    c, s = cos_sin if cos_sin is not None else (np.cos(heading), np.sin(heading))
    if config.form == "oriented":
        origin = np.stack([x + 0.5 * length * c, y + 0.5 * length * s], axis=1)
        axis = heading
        extent = stop
        centre_x = origin[:, 0] + 0.5 * stop * c
        centre_y = origin[:, 1] + 0.5 * stop * s
    else:  # axis_aligned, eq. (5-6): from the centre along ±x by L cosθ
        origin = np.stack([x, y], axis=1)
        axis = np.where(c < 0.0, np.pi, 0.0)
        extent = stop * np.abs(c)
        centre_x = x + 0.5 * stop * c
        centre_y = y
    corners = _corners(
        centre_x, centre_y, axis, extent, width, (c, s) if config.form == "oriented" else None
    )
    return ArowBoxes(corners, origin, axis, extent, width, stop)


def _arow_geometry(
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    length: FloatArray,
    width: FloatArray,
    density: FloatArray,
    config: ArowConfig,
    cos_sin: tuple[FloatArray, FloatArray],
) -> tuple[ArowBoxes, FloatArray, FloatArray, FloatArray]:
    """:func:`_arow_boxes` and the footprints (:func:`~socialrow.metrics.geometry._corners`)
    with their bounding boxes, bit for bit, in one compiled pass after NumPy's ``cos``/``sin``
    (:func:`socialrow.metrics.kernels.arow_geometry`; ~40 NumPy calls otherwise).

    Returns:
        ``(boxes, box_bounds, footprints, footprint_bounds)``; bounds ``(4, N)`` = x_min,
        x_max, y_min, y_max [m].
    """
    c, s = cos_sin
    oriented = config.form == "oriented"
    if oriented:
        axis, ac, as_ = heading, c, s
    else:  # axis_aligned
        axis = np.where(c < 0.0, np.pi, 0.0)
        ac, as_ = np.cos(axis), np.sin(axis)
    corners, origin, extent, stop, box_bounds, fps, fp_bounds = arow_geometry(
        x, y, c, s, speed, density, length, width, 2.0 * config.a_max_mps2, config.k_rho_km,
        config.min_length_m, oriented, ac, as_,
    )  # fmt: skip
    return ArowBoxes(corners, origin, axis, extent, width, stop), box_bounds, fps, fp_bounds
