"""Mean and 95% confidence interval of episode metrics per group (Tables IV–VI), and the
exposure-based rates (per vehicle-km and vehicle-hour) that compare agents with recorded
human drivers (:func:`reference_rates`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Real
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

SHORT_PET_S = 1.0
"""Post-encroachment time below which a crossing is a near miss, for ``below_1s`` [s]."""

RATE_COUNTS: tuple[str, ...] = ("row_violations", "yield_failures", "headway_intrusions")
"""The per-vehicle counts :func:`reference_rates` turns into rates per vehicle-km and
vehicle-hour (``<count>_per_vehicle_km``, ``<count>_per_vehicle_hour``)."""


def _sort_key(value: Any) -> tuple[int, Any]:
    """Orders mixed group values: numbers, then strings, then anything else by repr."""
    if isinstance(value, bool | Real) and not isinstance(value, complex):
        return (0, float(value))
    if isinstance(value, str):
        return (1, value)
    return (2, repr(value))


def mean_ci95(values: Sequence[float]) -> tuple[float, float, int]:
    """Mean and half-width of the Student-t 95% confidence interval of the finite values.

    Args:
        values: samples; NaN and ±inf are ignored.

    Returns:
        ``(mean, ci95, n)``: ``ci95 = t_{0.975, n−1} · s / √n`` with the sample standard
        deviation ``s`` (ddof 1), 0 for n = 1; mean and ci95 are NaN for n = 0.
    """
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, 0
    mean = float(x.mean())
    if n == 1:
        return mean, 0.0, 1
    sem = float(x.std(ddof=1)) / math.sqrt(n)
    return mean, float(stats.t.ppf(0.975, n - 1)) * sem, n


def summarize(
    rows: Sequence[Mapping[str, Any]], group_by: tuple[str, ...], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """Groups rows and reports each metric's mean and 95% CI per group.

    Args:
        rows: one mapping per episode and vehicle (e.g. ``EpisodeMetrics.as_dict()`` plus
            ``agent`` and ``density`` keys).
        group_by: the keys whose values form a group (may be empty: one group).
        metrics: numeric keys to summarise.

    Returns:
        One dict per group, ordered by the group values (numbers before strings): the group
        keys, ``n`` (rows in the group), and per metric ``<metric>_mean``, ``<metric>_ci95``
        (Student-t half-width, 0 for one value) and ``<metric>_n`` (finite values used).

    Raises:
        ValueError: when a row lacks a key or a metric value is not a number.
    """
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    needed = (*group_by, *metrics)
    for r, row in enumerate(rows):
        missing = [k for k in needed if k not in row]
        if missing:
            raise ValueError(f"row {r} lacks key(s) {', '.join(missing)}")
        groups.setdefault(tuple(row[k] for k in group_by), []).append(row)
    out: list[dict[str, Any]] = []
    for key in sorted(groups, key=lambda g: tuple(_sort_key(v) for v in g)):
        members = groups[key]
        entry: dict[str, Any] = dict(zip(group_by, key, strict=True))
        entry["n"] = len(members)
        for m in metrics:
            values = []
            for row in members:
                v = row[m]
                if isinstance(v, str) or not isinstance(v, bool | Real | np.number):
                    raise ValueError(f"metric {m!r} must be numeric, got {v!r}")
                values.append(float(v))
            mean, ci, n = mean_ci95(values)
            entry[f"{m}_mean"], entry[f"{m}_ci95"], entry[f"{m}_n"] = mean, ci, n
        out.append(entry)
    return out


def pet_distribution(pet_s: ArrayLike) -> dict[str, float | int]:
    """How post-encroachment times are spread: ``n`` (the finite ones), their 10th, 50th and
    90th percentiles ``p10_s``, ``p50_s``, ``p90_s`` [s] (linear interpolation, NaN for
    ``n == 0``), and ``below_1s`` (how many are below :data:`SHORT_PET_S`).

    Args:
        pet_s: ``(N,)`` PETs [s]; inf (never measured) and NaN are left out.
    """
    x = np.asarray(pet_s, dtype=np.float64).reshape(-1)
    x = x[np.isfinite(x)]
    p10, p50, p90 = np.percentile(x, [10.0, 50.0, 90.0]) if x.size else (math.nan,) * 3
    return {
        "n": int(x.size),
        "p10_s": float(p10),
        "p50_s": float(p50),
        "p90_s": float(p90),
        "below_1s": int(np.count_nonzero(x < SHORT_PET_S)),
    }


def reference_rates(
    distance_m: ArrayLike,
    duration_s: ArrayLike,
    violations: ArrayLike,
    yield_failures: ArrayLike,
    headway_intrusions: ArrayLike,
    thw_below_1s_s: ArrayLike,
    min_pet_s: ArrayLike,
) -> dict[str, Any]:
    """Exposure-based rates of a set of vehicles (one recording, or one agent's episodes), the
    same arithmetic for recorded humans (``socialrow score``) and agents (``socialrow
    evaluate``).

    Every argument is ``(N,)``, one entry per vehicle (per episode and vehicle); a NaN in a
    sum (a field an old result lacks) makes what depends on it NaN.

    Args:
        distance_m: path length of each vehicle [m].
        duration_s: time each was observed [s].
        violations: ROW violations each committed (``row_violations``).
        yield_failures: yield failures of each.
        headway_intrusions: headway intrusions of each.
        thw_below_1s_s: time each spent with a leader less than 1 s ahead [s].
        min_pet_s: minimum PET of each [s] (inf: never measured).

    Returns:
        ``vehicle_km`` (Σ distance / 1000) and ``vehicle_hours`` (Σ duration / 3600);
        ``row_violations_per_vehicle_km`` / ``_per_vehicle_hour`` and the same for
        ``yield_failures`` and ``headway_intrusions`` (Σ count / exposure, NaN where the
        exposure is 0); ``share_thw_below_1s`` (Σ thw_below_1s_s / Σ duration, NaN for no
        time) and ``min_pet`` (:func:`pet_distribution` of ``min_pet_s``). Plain floats and
        ints, NaN where undefined.

    Raises:
        ValueError: on arguments of different lengths.
    """
    arrays = [
        np.asarray(a, dtype=np.float64).reshape(-1)
        for a in (distance_m, duration_s, violations, yield_failures, headway_intrusions,
                  thw_below_1s_s)
    ]  # fmt: skip
    pet = np.asarray(min_pet_s, dtype=np.float64).reshape(-1)
    if len({a.size for a in arrays} | {pet.size}) > 1:
        raise ValueError("reference_rates: every argument needs one entry per vehicle")
    distance, duration, *counts, short = (float(a.sum()) for a in arrays)
    vehicle_km, vehicle_hours = distance / 1000.0, duration / 3600.0

    def per(count: float, exposure: float) -> float:
        return count / exposure if exposure > 0 else math.nan

    out: dict[str, Any] = {"vehicle_km": vehicle_km, "vehicle_hours": vehicle_hours}
    for name, count in zip(RATE_COUNTS, counts, strict=True):
        out[f"{name}_per_vehicle_km"] = per(count, vehicle_km)
        out[f"{name}_per_vehicle_hour"] = per(count, vehicle_hours)
    out["share_thw_below_1s"] = per(short, duration)
    out["min_pet"] = pet_distribution(pet)
    return out


def flatten(record: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one level, keys joined by ``_`` (``{"min_pet": {"p50_s": 2.0}}`` →
    ``{"min_pet_p50_s": 2.0}``), for tables with one column per value."""
    out: dict[str, Any] = {}
    for key, value in record.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}_"))
        else:
            out[name] = value
    return out
