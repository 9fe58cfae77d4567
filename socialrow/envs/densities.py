"""Traffic density presets (paper §IV-D): vehicles per km of road, all lanes together."""

from __future__ import annotations

DENSITY_PRESETS: dict[str, float] = {"low": 60.0, "medium": 100.0, "high": 150.0}
"""Named densities [vehicles/km, all lanes] as in the paper's Table V."""


def parse_density(density: str | float | int) -> float:
    """Turn a preset name (``low``/``medium``/``high``) or a number into vehicles per km.

    Args:
        density: a preset name or a positive number [vehicles/km, all lanes].

    Returns:
        The density [vehicles/km].

    Raises:
        ValueError: for an unknown name or a non-positive / non-finite number.
    """
    if isinstance(density, str):
        key = density.strip().lower()
        if key in DENSITY_PRESETS:
            return DENSITY_PRESETS[key]
        try:
            value = float(key)
        except ValueError:
            raise ValueError(
                f"unknown density {density!r}: use one of {', '.join(DENSITY_PRESETS)} "
                "or a number of vehicles per km"
            ) from None
    else:
        value = float(density)
    if not value > 0 or value == float("inf"):
        raise ValueError(f"density must be a positive number of vehicles per km, got {density!r}")
    return value


def density_label(density_veh_km: float) -> str:
    """The preset name of a density if it is one, else its number as text (``"80"``)."""
    for name, value in DENSITY_PRESETS.items():
        if value == density_veh_km:
            return name
    return f"{density_veh_km:g}"
