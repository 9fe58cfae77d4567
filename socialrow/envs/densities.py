"""Traffic densities (paper §IV-D): vehicles per km of road, all lanes together.

A density is a preset name, a number, or — the paper's *time-varying* traffic flow — a
schedule: ``"60-150"`` (also ``"low-high"``) ramps linearly from 60 to 150 veh/km over the
episode, and a sequence of ``(t_s, veh/km)`` points is interpolated linearly between them and
held after the last. Spawning and recycling follow the schedule, and A_ROW's ρ (eq. 7) is the
live density.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

DENSITY_PRESETS: dict[str, float] = {"low": 60.0, "medium": 100.0, "high": 150.0}
"""Named densities [vehicles/km, all lanes] as in the paper's Table V."""

DensityPoints = tuple[tuple[float, float], ...]
"""A density schedule: ``(t_s, veh/km)`` points, times increasing from 0."""


@dataclass(frozen=True)
class DensitySchedule:
    """A time-varying density: a ramp ``start → end`` over the episode, or explicit points."""

    start_veh_km: float = 0.0
    """Density at t = 0 of a ramp [veh/km]."""
    end_veh_km: float = 0.0
    """Density at the end of the episode of a ramp [veh/km]."""
    explicit: DensityPoints = ()
    """``(t_s, veh/km)`` points (instead of a ramp)."""

    def points(self, duration_s: float) -> DensityPoints:
        """The schedule's ``(t_s, veh/km)`` points for an episode of ``duration_s`` [s]."""
        if self.explicit:
            return self.explicit
        return ((0.0, self.start_veh_km), (float(duration_s), self.end_veh_km))


DensitySpec = str | float | int | Sequence[Sequence[float]] | DensitySchedule
"""What ``density=`` takes: a preset name, veh/km, a ramp ``"A-B"``, ``(t_s, veh/km)`` points or
a :class:`DensitySchedule`."""


def _value(text: str, whole: object) -> float:
    key = text.strip().lower()
    if key in DENSITY_PRESETS:
        return DENSITY_PRESETS[key]
    try:
        value = float(key)
    except ValueError:
        raise ValueError(
            f"unknown density {whole!r}: use one of {', '.join(DENSITY_PRESETS)}, a number of "
            "vehicles per km, or a ramp such as '60-150'"
        ) from None
    if not value > 0 or value == math.inf:
        raise ValueError(f"density must be a positive number of vehicles per km, got {whole!r}")
    return value


def parse_density(density: DensitySpec) -> float | DensitySchedule:
    """Turn a preset name, a number or a schedule into vehicles per km.

    Args:
        density: ``low``/``medium``/``high``, a positive number [vehicles/km, all lanes], a ramp
            ``"A-B"`` (numbers or preset names), or ``(t_s, veh/km)`` points with times
            increasing from 0.

    Returns:
        The density [vehicles/km], or a :class:`DensitySchedule` for a ramp or points.

    Raises:
        ValueError: for an unknown name, a non-positive / non-finite number, a malformed ramp
            (``"150-"``) or points out of order.
    """
    if isinstance(density, DensitySchedule):
        return density
    if isinstance(density, str):
        text = density.strip()
        head, sep, tail = text.partition("-")
        if sep and head:  # "60-150"; a leading "-" is a negative number, refused below
            if not tail.strip():
                raise ValueError(f"density ramp {density!r} needs an end: e.g. '60-150'")
            return DensitySchedule(_value(head, density), _value(tail, density))
        return _value(text, density)
    if isinstance(density, int | float):
        if isinstance(density, bool):
            raise ValueError(f"density must be a number of vehicles per km, got {density!r}")
        value = float(density)
        if not value > 0 or value == math.inf:
            raise ValueError(
                f"density must be a positive number of vehicles per km, got {density!r}"
            )
        return value
    try:
        points = tuple((float(t), float(v)) for t, v in density)
    except (TypeError, ValueError):
        raise ValueError(f"density schedule must be (t_s, veh/km) pairs, got {density!r}") from None
    if not points:
        raise ValueError("density schedule needs at least one (t_s, veh/km) point")
    if points[0][0] != 0.0:
        raise ValueError(f"density schedule must start at t = 0 s, got {points!r}")
    for (t0, _), (t1, _) in itertools.pairwise(points):
        if not t1 > t0:
            raise ValueError(f"density schedule times must increase: {t0:g} s then {t1:g} s")
    for t, v in points:
        if not (math.isfinite(t) and math.isfinite(v) and v > 0):
            raise ValueError(
                f"density schedule point ({t:g} s, {v:g} veh/km): densities must be positive"
            )
    return DensitySchedule(explicit=points)


def density_fields(density: DensitySpec, duration_s: float) -> dict[str, object]:
    """The configuration fields of a ``density=`` option: ``density_veh_km`` (the value at
    t = 0) and, for a schedule, ``density_schedule`` (its points; a ramp spans ``duration_s``).

    Raises:
        ValueError: as :func:`parse_density`.
    """
    parsed = parse_density(density)
    if isinstance(parsed, float):
        return {"density_veh_km": parsed}
    points = parsed.points(float(duration_s))
    return {"density_veh_km": points[0][1], "density_schedule": points}


def density_label(density_veh_km: float) -> str:
    """The preset name of a density if it is one, else its number as text (``"80"``)."""
    for name, value in DENSITY_PRESETS.items():
        if value == density_veh_km:
            return name
    return f"{density_veh_km:g}"
