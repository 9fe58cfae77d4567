"""Group means and Student-t 95% confidence intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from socialrow.metrics import mean_ci95, summarize


def test_ci_matches_scipy_interval() -> None:
    sample = [1.0, 2.0, 3.0, 4.0, 10.0]
    lo, hi = stats.t.interval(0.95, df=4, loc=4.0, scale=stats.sem(sample))
    mean, ci, n = mean_ci95(sample)
    assert (mean, n) == (4.0, 5)
    assert ci == pytest.approx((hi - lo) / 2)
    assert ci == pytest.approx(2.7764451 * math.sqrt(12.5 / 5), rel=1e-6)  # by hand


def test_single_value_and_non_finite_values() -> None:
    assert mean_ci95([3.0]) == (3.0, 0.0, 1)
    assert mean_ci95([3.0, math.inf, math.nan]) == (3.0, 0.0, 1)
    mean, ci, n = mean_ci95([math.inf])
    assert n == 0 and math.isnan(mean) and math.isnan(ci)


def test_summarize_groups_in_a_deterministic_order() -> None:
    rows = [
        {"agent": "idm", "density": 100, "avg_speed_mps": 10.0, "min_thw_s": math.inf},
        {"agent": "sf-hldm", "density": 60, "avg_speed_mps": 15.0, "min_thw_s": 1.0},
        {"agent": "idm", "density": 60, "avg_speed_mps": 12.0, "min_thw_s": 1.5},
        {"agent": "idm", "density": 100, "avg_speed_mps": 14.0, "min_thw_s": 2.0},
    ]
    out = summarize(rows, ("agent", "density"), ["avg_speed_mps", "min_thw_s"])
    assert [(r["agent"], r["density"]) for r in out] == [
        ("idm", 60),
        ("idm", 100),
        ("sf-hldm", 60),
    ]
    idm100 = out[1]
    assert idm100["n"] == 2
    assert idm100["avg_speed_mps_mean"] == pytest.approx(12.0)
    lo, hi = stats.t.interval(0.95, df=1, loc=12.0, scale=stats.sem([10.0, 14.0]))
    assert idm100["avg_speed_mps_ci95"] == pytest.approx((hi - lo) / 2)
    assert idm100["min_thw_s_mean"] == 2.0 and idm100["min_thw_s_n"] == 1  # inf ignored
    assert idm100["min_thw_s_ci95"] == 0.0


def test_summarize_order_does_not_depend_on_row_order() -> None:
    rows = [{"g": g, "m": float(i)} for i, g in enumerate(["b", "a", "c", "a", 2, 1])]
    keys = [r["g"] for r in summarize(rows, ("g",), ["m"])]
    assert keys == [1, 2, "a", "b", "c"]
    assert keys == [r["g"] for r in summarize(rows[::-1], ("g",), ["m"])]


def test_summarize_without_groups_and_errors() -> None:
    (row,) = summarize([{"m": 1}, {"m": 3}], (), ["m"])
    assert row["n"] == 2 and row["m_mean"] == 2.0
    with pytest.raises(ValueError, match="row 1 lacks"):
        summarize([{"m": 1}, {"x": 2}], (), ["m"])
    with pytest.raises(ValueError, match="numeric"):
        summarize([{"m": "fast"}], (), ["m"])
    assert np.isnan(summarize([{"m": math.nan}], (), ["m"])[0]["m_mean"])
