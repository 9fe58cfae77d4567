"""Mean and 95% confidence interval of episode metrics per group (Tables IV–VI)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from numbers import Real
from typing import Any

import numpy as np
from scipy import stats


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
