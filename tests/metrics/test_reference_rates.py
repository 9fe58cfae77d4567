"""Human reference rates: per vehicle-km and vehicle-hour, the same arithmetic for recordings
(``Scores.summary``, ``score --summary``) and agents (``evaluate`` summaries)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from socialrow.evaluate import RATE_COLUMNS, episode_rates, summary_rows
from socialrow.metrics.scoring import score_files, score_trajectories, summary_table
from socialrow.metrics.summary import flatten, pet_distribution, reference_rates

DT = 0.1
INF = math.inf


def two_vehicles() -> dict[str, list[float]]:
    """Two vehicles with round exposures: 1.5 km + 0.5 km = 2 veh-km, 0.5 h + 1.5 h = 2 veh-h."""
    return {
        "distance_m": [1500.0, 500.0],
        "duration_s": [1800.0, 5400.0],
        "violations": [2, 1],
        "yield_failures": [1, 0],
        "headway_intrusions": [0, 4],
        "thw_below_1s_s": [900.0, 0.0],
        "min_pet_s": [0.5, INF],
    }


def test_rates_by_hand() -> None:
    r = reference_rates(**two_vehicles())
    assert (r["vehicle_km"], r["vehicle_hours"]) == (2.0, 2.0)
    assert r["row_violations_per_vehicle_km"] == 1.5  # 3 violations / 2 veh-km
    assert r["row_violations_per_vehicle_hour"] == 1.5  # 3 / 2 veh-h
    assert r["yield_failures_per_vehicle_km"] == 0.5
    assert r["yield_failures_per_vehicle_hour"] == 0.5
    assert r["headway_intrusions_per_vehicle_km"] == 2.0
    assert r["headway_intrusions_per_vehicle_hour"] == 2.0
    assert r["share_thw_below_1s"] == 0.125  # 900 s of 7200 s
    assert r["min_pet"] == {"n": 1, "p10_s": 0.5, "p50_s": 0.5, "p90_s": 0.5, "below_1s": 1}
    flat = flatten(r)
    assert flat["min_pet_p50_s"] == 0.5 and flat["min_pet_below_1s"] == 1
    assert "min_pet" not in flat


def test_rates_of_different_exposures() -> None:
    """Per km and per hour differ where speed is not 1 km/h: 3 km in 0.1 h."""
    r = reference_rates([3000.0], [360.0], [6], [0], [3], [36.0], [INF])
    assert (r["vehicle_km"], r["vehicle_hours"]) == (3.0, 0.1)
    assert r["row_violations_per_vehicle_km"] == 2.0
    assert r["row_violations_per_vehicle_hour"] == pytest.approx(60.0)
    assert r["headway_intrusions_per_vehicle_km"] == 1.0
    assert r["share_thw_below_1s"] == 0.1
    assert r["min_pet"]["n"] == 0 and math.isnan(r["min_pet"]["p50_s"])


def test_no_exposure_gives_nan_rates_not_errors() -> None:
    r = reference_rates([], [], [], [], [], [], [])
    assert (r["vehicle_km"], r["vehicle_hours"]) == (0.0, 0.0)
    for key in ("row_violations_per_vehicle_km", "yield_failures_per_vehicle_hour"):
        assert math.isnan(r[key])
    assert math.isnan(r["share_thw_below_1s"])
    standing = reference_rates([0.0], [10.0], [1], [0], [0], [0.0], [INF])
    assert math.isnan(standing["row_violations_per_vehicle_km"])
    assert standing["row_violations_per_vehicle_hour"] == 360.0


def test_rates_need_one_entry_per_vehicle() -> None:
    args = two_vehicles()
    args["min_pet_s"] = [0.5]
    with pytest.raises(ValueError, match="one entry per vehicle"):
        reference_rates(**args)


def test_pet_distribution() -> None:
    d = pet_distribution([3.0, 0.4, INF, 1.0, float("nan"), 2.0])
    assert d["n"] == 4 and d["below_1s"] == 1  # 1.0 is not below 1 s
    p10, p50, p90 = np.percentile([0.4, 1.0, 2.0, 3.0], [10, 50, 90])
    assert (d["p10_s"], d["p50_s"], d["p90_s"]) == (p10, p50, p90)
    assert d["p50_s"] == 1.5


# ---------------------------------------------------------------------- recordings


def follower_recording(n: int = 50) -> dict[str, np.ndarray]:
    """Leader 1 and follower 2 in one lane at 20 m/s, 10 m bumper gap (THW 0.5 s) all along;
    5 s of 0.1 s frames."""
    t = np.arange(n) * DT
    cols: dict[str, list[float]] = {
        k: [] for k in ("vehicle_id", "frame", "t_s", "x_m", "y_m", "speed_mps", "length_m",
                        "width_m", "lane_id")
    }  # fmt: skip
    for vid, x0 in ((1, 14.5), (2, 0.0)):
        cols["vehicle_id"] += [vid] * n
        cols["frame"] += list(range(n))
        cols["t_s"] += list(t)
        cols["x_m"] += list(x0 + 20.0 * t)
        cols["y_m"] += [0.0] * n
        cols["speed_mps"] += [20.0] * n
        cols["length_m"] += [4.5] * n
        cols["width_m"] += [1.8] * n
        cols["lane_id"] += [0] * n
    return {k: np.asarray(v) for k, v in cols.items()}


def test_scores_summary_holds_the_reference_rates() -> None:
    s = score_trajectories(follower_recording(), density=0.0)
    v = {r["vehicle_id"]: r for r in s.vehicles.to_pylist()}
    assert v[2]["thw_below_1s_s"] == pytest.approx(5.0) and v[1]["thw_below_1s_s"] == 0.0
    summary = s.summary()
    json.dumps(summary, allow_nan=False)  # plain JSON: NaN and inf became None
    km = (v[1]["distance_m"] + v[2]["distance_m"]) / 1000.0
    hours = (v[1]["duration_s"] + v[2]["duration_s"]) / 3600.0
    assert summary["vehicle_km"] == pytest.approx(km)
    assert summary["vehicle_hours"] == pytest.approx(hours)
    assert summary["share_thw_below_1s"] == pytest.approx(0.5)  # the follower's whole time
    assert summary["headway_intrusions_per_vehicle_km"] == pytest.approx(
        summary["headway_intrusions"] / km
    )
    assert summary["row_violations_per_vehicle_hour"] == 0.0
    assert summary["min_pet"] == {"n": 0, "p10_s": None, "p50_s": None, "p90_s": None,
                                  "below_1s": 0}  # fmt: skip
    assert summary["pet"]["n"] == len(s.pet_s) == 0
    assert summary["types"] == {"car": 2}
    assert summary["obstacles"] == {} and summary["priority_rules"] is False
    assert summary["lane_source"] == "data"
    for key in ("vehicles", "frames", "row_violations", "median_min_thw_s"):  # kept
        assert key in summary


@pytest.mark.parametrize("suffix", [".csv", ".json", ".parquet"])
def test_score_files_writes_one_summary_row_per_recording(tmp_path: Path, suffix: str) -> None:
    src = tmp_path / "rec.parquet"
    pq.write_table(pa.table(follower_recording()), src)
    short = tmp_path / "short.parquet"
    pq.write_table(pa.table(follower_recording(20)), short)
    target = tmp_path / f"summary{suffix}"
    results = score_files([src, short], density="0", summary_out=target)
    if suffix == ".json":
        rows = json.loads(target.read_text())
    elif suffix == ".csv":
        rows = pacsv.read_csv(target).to_pylist()
    else:
        rows = pq.read_table(target).to_pylist()
    assert len(rows) == 2
    for row, result in zip(rows, results, strict=True):
        expected = flatten(result.summary())
        assert set(row) == set(expected)
        for key in ("vehicle_km", "row_violations_per_vehicle_km", "share_thw_below_1s"):
            assert row[key] == pytest.approx(expected[key])
        assert row["types_car"] == 2 and row["min_pet_n"] == 0
        assert row["min_pet_p50_s"] is None  # no PET measured on a straight road
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_summary_table_takes_the_union_of_columns() -> None:
    a = score_trajectories(follower_recording(), density=0.0)
    rec = follower_recording()
    rec["agent_type"] = np.where(rec["vehicle_id"] == 1, "truck", "car")
    b = score_trajectories(rec, density=0.0)
    table = summary_table([a, b])
    assert table.column("types_car").to_pylist() == [2, 1]
    assert table.column("types_truck").to_pylist() == [0, 1]


def test_bad_summary_destination_writes_nothing(tmp_path: Path) -> None:
    src = tmp_path / "rec.parquet"
    pq.write_table(pa.table(follower_recording()), src)
    with pytest.raises(ValueError, match=r"\.csv, \.parquet or \.json"):
        score_files([src], summary_out=tmp_path / "summary.xlsx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.parquet"]


# ---------------------------------------------------------------------- evaluate


def episode_row(agent: str, **values: object) -> dict[str, object]:
    base: dict[str, object] = {"agent": agent, "density": "medium"}
    return {**base, **values}


def test_episode_rates_use_the_same_function() -> None:
    v = two_vehicles()
    rows = [
        episode_row(
            "idm",
            distance_m=v["distance_m"][k],
            duration_s=v["duration_s"][k],
            row_violations=v["violations"][k],
            yield_failures=v["yield_failures"][k],
            headway_intrusions=v["headway_intrusions"][k],
            thw_below_1s_s=v["thw_below_1s_s"][k],
            min_pet_s=None if v["min_pet_s"][k] == INF else v["min_pet_s"][k],  # as journalled
        )
        for k in range(2)
    ]
    rates = episode_rates(rows)
    assert tuple(rates) == RATE_COLUMNS
    expected = flatten(reference_rates(**v))
    assert rates == {k: expected[k] for k in RATE_COLUMNS}
    assert rates["row_violations_per_vehicle_km"] == 1.5 and rates["min_pet_below_1s"] == 1


def test_old_rows_without_the_new_field_give_nan_not_zero() -> None:
    row = episode_row(
        "idm", distance_m=1000.0, duration_s=36.0, row_violations=1, yield_failures=0,
        headway_intrusions=0, min_pet_s=None,
    )  # fmt: skip
    rates = episode_rates([row])
    assert math.isnan(rates["share_thw_below_1s"])  # a journal from before thw_below_1s_s
    assert rates["row_violations_per_vehicle_km"] == 1.0


def test_summary_rows_carry_the_rates_per_group() -> None:
    from socialrow.evaluate import SUMMARY_METRICS

    def row(agent: str, km: float, violations: int) -> dict[str, object]:
        metrics: dict[str, object] = dict.fromkeys(SUMMARY_METRICS, 0.0)
        metrics.update(row_violations=violations, min_pet_s=None)
        return episode_row(
            agent, **metrics, distance_m=1000.0 * km, duration_s=1800.0, thw_below_1s_s=180.0
        )

    rows = [row("idm", 1.0, 0), row("idm", 3.0, 2), row("aggressive", 2.0, 8)]
    summary = {g["agent"]: g for g in summary_rows(rows)}
    assert summary["idm"]["vehicle_km"] == 4.0 and summary["idm"]["vehicle_hours"] == 1.0
    assert summary["idm"]["row_violations_per_vehicle_km"] == 0.5  # 2 / 4 veh-km
    assert summary["idm"]["row_violations_per_vehicle_hour"] == 2.0
    assert summary["aggressive"]["row_violations_per_vehicle_km"] == 4.0
    assert summary["idm"]["share_thw_below_1s"] == 0.1
    assert summary["idm"]["row_violations_mean"] == 1.0  # the existing columns stay
