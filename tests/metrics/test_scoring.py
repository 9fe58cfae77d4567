"""Scoring recorded trajectories: known answers, invariances, real recordings, outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given
from hypothesis import strategies as st

from socialrow.metrics.lanes import cluster_lanes, road_frames
from socialrow.metrics.readers import TrajectoryError, read_trajectories
from socialrow.metrics.scoring import (
    EVENT_COLUMNS,
    SCORE_COLUMNS,
    ScoreOptions,
    headway_series,
    parse_density,
    score_files,
    score_trajectories,
    write_table,
)

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
DT = 0.1


def recording(
    tracks: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]], **extra: object
) -> dict[str, np.ndarray]:
    """A generic recording from ``{id: (x, y, speed)}``, one sample per 0.1 s frame."""
    cols: dict[str, list[float]] = {
        k: []
        for k in ("vehicle_id", "frame", "t_s", "x_m", "y_m", "speed_mps", "length_m", "width_m")
    }
    for vid, (x, y, v) in tracks.items():
        n = len(x)
        cols["vehicle_id"] += [vid] * n
        cols["frame"] += list(range(n))
        cols["t_s"] += list(np.arange(n) * DT)
        cols["x_m"] += list(x)
        cols["y_m"] += list(y)
        cols["speed_mps"] += list(v)
        cols["length_m"] += [4.5] * n
        cols["width_m"] += [1.8] * n
    out = {k: np.asarray(v) for k, v in cols.items()}
    out.update({k: np.asarray(v) for k, v in extra.items()})
    return out


def by_id(scores_table: pa.Table) -> dict[int, dict[str, object]]:
    return {r["vehicle_id"]: r for r in scores_table.to_pylist()}


# ---------------------------------------------------------------------- known answers


def test_cut_in_is_charged_to_the_cutter() -> None:
    t = np.arange(60) * DT
    a = (20.0 * t, np.zeros_like(t), np.full_like(t, 20.0))
    # B, 12 m ahead in the left lane, moves into A's lane between 1 s and 3 s
    b = (12.0 + 20.0 * t, np.clip(3.7 - 3.7 * (t - 1.0) / 2.0, 0.0, 3.7), np.full_like(t, 20.0))
    sc = score_trajectories(recording({1: a, 2: b}), density=0.0)
    rows = by_id(sc.vehicles)
    assert rows[2]["row_violations"] == 1 and rows[2]["row_violations_suffered"] == 0
    assert rows[1]["row_violations"] == 0 and rows[1]["row_violations_suffered"] == 1
    assert rows[1]["headway_intrusions"] == rows[2]["headway_intrusions"] == 0
    assert rows[2]["lane_changes"] == 1 and rows[1]["lane_changes"] == 0
    assert rows[2]["peak_violation_area_m2"] > 0 and rows[2]["peak_violation_depth_m"] > 0
    (ev,) = sc.events
    assert (ev.owner_id, ev.intruder_id, ev.kind, ev.responsible_id) == (1, 2, "violation", 2)
    assert 1.0 < ev.start_s < 3.0
    assert sc.info.format == "generic" and sc.lane_source == "clustered"
    # A's THW to B after the cut-in: gap 12 - 4.5 = 7.5 m at 20 m/s
    assert rows[1]["min_thw_s"] == pytest.approx(7.5 / 20.0, rel=0.01)


def test_tailgater_is_charged_with_a_headway_intrusion() -> None:
    t = np.arange(100) * DT
    lead = (100.0 + 15.0 * t, np.zeros_like(t), np.full_like(t, 15.0))
    v = np.maximum(15.0, 25.0 - 2.0 * np.maximum(0.0, t - 4.0))
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * DT)])
    sc = score_trajectories(recording({1: lead, 2: (x, np.zeros_like(t), v)}), density=0.0)
    rows = by_id(sc.vehicles)
    assert rows[2]["headway_intrusions"] == 1
    assert rows[1]["headway_intrusions"] == 0
    assert all(
        r["row_violations"] == 0 and r["row_violations_suffered"] == 0 for r in rows.values()
    )
    (ev,) = sc.events
    assert (ev.owner_id, ev.intruder_id, ev.kind, ev.responsible_id) == (
        2,
        1,
        "headway_intrusion",
        2,
    )
    assert ev.end_s is not None and ev.end_s > ev.start_s
    assert math.isinf(rows[1]["min_thw_s"]) and rows[2]["min_thw_s"] < 3.0


def test_parallel_lanes_have_no_events() -> None:
    t = np.arange(100) * DT
    tracks = {
        k + 1: (20.0 * t + 15.0 * k, np.full_like(t, 3.7 * k), np.full_like(t, 20.0))
        for k in range(3)
    }
    sc = score_trajectories(recording(tracks))
    assert sc.events == ()
    assert sc.num_lanes == 3
    for r in sc.vehicles.to_pylist():
        assert r["row_violations"] == r["row_violations_suffered"] == r["headway_intrusions"] == 0
        assert r["lane_changes"] == 0 and math.isinf(r["min_thw_s"])
        assert r["avg_speed_mps"] == pytest.approx(20.0)
        assert r["avg_abs_accel_mps2"] == pytest.approx(0.0)
        assert r["duration_s"] == pytest.approx(10.0) and r["frames"] == 100
    assert sc.density_veh_km > 0


def test_table_columns_and_single_frame_vehicle() -> None:
    t = np.arange(20) * DT
    rec = recording(
        {1: (20 * t, 0 * t, 0 * t + 20), 2: (np.array([300.0]), np.array([0.0]), np.array([10.0]))}
    )
    sc = score_trajectories(rec)
    assert tuple(sc.vehicles.column_names) == SCORE_COLUMNS
    assert tuple(sc.events_table().column_names) == EVENT_COLUMNS
    single = by_id(sc.vehicles)[2]
    assert single["frames"] == 1 and math.isnan(single["avg_abs_accel_mps2"])
    assert single["avg_speed_mps"] == 10.0
    assert any("single frame" in w for w in sc.info.warnings)


def test_progress_reports_every_chunk() -> None:
    t = np.arange(50) * DT
    calls: list[tuple[int, int]] = []
    score_trajectories(
        recording({1: (20 * t, 0 * t, 0 * t + 20)}),
        options=ScoreOptions(chunk_frames=20),
        progress=lambda d, n: calls.append((d, n)),
    )
    assert calls == [(20, 50), (40, 50), (50, 50)]


def test_options_and_density_parsing() -> None:
    assert parse_density("auto") == "auto" and parse_density("120") == 120.0
    with pytest.raises(TrajectoryError, match="neither a number"):
        parse_density("dense")
    with pytest.raises(TrajectoryError, match="density"):
        score_trajectories(recording({1: (np.zeros(2), np.zeros(2), np.zeros(2))}), density=-1.0)


# ---------------------------------------------------------------------- properties


@st.composite
def random_traffic(draw: st.DrawFn) -> dict[str, np.ndarray]:
    """Vehicles on 4 lanes along +x, random speeds, accelerations and lane changes."""
    n_veh = draw(st.integers(2, 6))
    n_frames = draw(st.integers(3, 30))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    cols: dict[str, list[float]] = {
        k: []
        for k in (
            "vehicle_id",
            "frame",
            "t_s",
            "x_m",
            "y_m",
            "heading_rad",
            "speed_mps",
            "length_m",
            "width_m",
            "lane_id",
        )
    }
    for v in range(n_veh):
        first = int(rng.integers(0, max(1, n_frames // 2)))
        frames = np.arange(first, n_frames)
        lane0 = int(rng.integers(0, 4))
        lane1 = int(np.clip(lane0 + rng.integers(-1, 2), 0, 3))
        speed = np.clip(rng.uniform(5, 30) + rng.normal(0, 1, frames.size).cumsum(), 0, 40)
        x = rng.uniform(0, 120) + np.concatenate([[0], np.cumsum(speed[:-1] * DT)])
        switch = rng.uniform(0, 1)
        frac = np.clip((frames - first) / max(1, frames.size - 1) - switch, 0, 0.3) / 0.3
        y = 3.7 * (lane0 + (lane1 - lane0) * frac)
        cols["vehicle_id"] += [v + 1] * frames.size
        cols["frame"] += frames.tolist()
        cols["t_s"] += (frames * DT).tolist()
        cols["x_m"] += x.tolist()
        cols["y_m"] += y.tolist()
        cols["heading_rad"] += (0.3 * (lane1 - lane0) * (frac > 0) * (frac < 1)).tolist()
        cols["speed_mps"] += speed.tolist()
        cols["length_m"] += [float(rng.uniform(3.5, 6))] * frames.size
        cols["width_m"] += [float(rng.uniform(1.5, 2.2))] * frames.size
        cols["lane_id"] += np.where(frac < 0.5, lane0, lane1).tolist()
    return {k: np.asarray(v) for k, v in cols.items()}


def _counts(sc_table: pa.Table) -> dict[int, tuple[int, int, int, int]]:
    return {
        r["vehicle_id"]: (
            r["row_violations"],
            r["row_violations_suffered"],
            r["headway_intrusions"],
            r["lane_changes"],
        )
        for r in sc_table.to_pylist()
    }


@given(random_traffic())
def test_counts_are_consistent(rec: dict[str, np.ndarray]) -> None:
    sc = score_trajectories(rec)
    t = sc.vehicles
    for c in ("row_violations", "row_violations_suffered", "headway_intrusions", "lane_changes"):
        assert t.schema.field(c).type == pa.int64()
        assert min(t.column(c).to_pylist()) >= 0
    committed = sum(t.column("row_violations").to_pylist())
    assert committed == sum(t.column("row_violations_suffered").to_pylist())
    assert committed == sum(e.kind == "violation" for e in sc.events)


@given(random_traffic(), st.integers(0, 2**31 - 1))
def test_relabelling_ids_changes_nothing(rec: dict[str, np.ndarray], seed: int) -> None:
    ids = np.unique(rec["vehicle_id"])
    new = np.random.default_rng(seed).permutation(1000)[: ids.size] + 7
    mapping = dict(zip(ids.tolist(), new.tolist(), strict=True))
    relabelled = {**rec, "vehicle_id": np.array([mapping[int(i)] for i in rec["vehicle_id"]])}
    a, b = score_trajectories(rec), score_trajectories(relabelled)
    ca, cb = _counts(a.vehicles), _counts(b.vehicles)
    assert {mapping[k]: v for k, v in ca.items()} == cb
    ra, rb = by_id(a.vehicles), by_id(b.vehicles)
    for k, row in ra.items():
        assert rb[mapping[k]]["min_thw_s"] == pytest.approx(row["min_thw_s"])


@given(
    random_traffic(),
    st.floats(-np.pi, np.pi),
    st.floats(-5e3, 5e3),
    st.floats(-5e3, 5e3),
    st.booleans(),
)
def test_rigid_motion_changes_nothing(
    rec: dict[str, np.ndarray], angle: float, dx: float, dy: float, data_lanes: bool
) -> None:
    c, s = math.cos(angle), math.sin(angle)
    moved = {
        **rec,
        "x_m": c * rec["x_m"] - s * rec["y_m"] + dx,
        "y_m": s * rec["x_m"] + c * rec["y_m"] + dy,
        "heading_rad": rec["heading_rad"] + angle,
    }
    if not data_lanes:  # lanes from lateral clustering in the heading-aligned frame
        rec = {k: v for k, v in rec.items() if k != "lane_id"}
        moved = {k: v for k, v in moved.items() if k != "lane_id"}
    a, b = score_trajectories(rec), score_trajectories(moved)
    assert _counts(a.vehicles) == _counts(b.vehicles)
    assert a.density_veh_km == pytest.approx(b.density_veh_km)
    for ra, rb in zip(a.vehicles.to_pylist(), b.vehicles.to_pylist(), strict=True):
        for col in ("min_thw_s", "min_ttc_s", "peak_violation_area_m2", "distance_m"):
            assert rb[col] == pytest.approx(ra[col], rel=1e-6, abs=1e-6)


@given(st.integers(2, 6), st.integers(3, 40), st.integers(0, 2**31 - 1))
def test_reversing_non_overlapping_traffic_gives_no_violations(
    n_veh: int, n_frames: int, seed: int
) -> None:
    """One vehicle per lane, lanes 3.7 m apart, never changing lane: no box ever reaches
    another vehicle, forwards or with time reversed (driving the other way)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) * DT
    tracks = {}
    for k in range(n_veh):
        v = rng.uniform(0, 35)
        tracks[k + 1] = (rng.uniform(-50, 50) + v * t, np.full_like(t, 3.7 * k), np.full_like(t, v))
    rec = recording(tracks)
    back = {
        **rec,
        "x_m": rec["x_m"][::-1].copy(),
        "y_m": rec["y_m"][::-1].copy(),
        "speed_mps": rec["speed_mps"][::-1].copy(),
    }
    back["vehicle_id"] = rec["vehicle_id"][::-1].copy()
    back["length_m"] = rec["length_m"][::-1].copy()
    back["width_m"] = rec["width_m"][::-1].copy()
    for r in (rec, back):
        sc = score_trajectories(r)
        assert sc.events == ()
        assert sum(sc.vehicles.column("row_violations").to_pylist()) == 0


# ---------------------------------------------------------------------- lanes


def test_lane_clustering_recovers_ngsim_lanes_on_i80() -> None:
    tr = read_trajectories(DATA / "ngsim_i80_pairs_cut.parquet")
    frames = road_frames(tr.vehicle_id, tr.x_m, tr.y_m, tr.heading_rad, tr.speed_mps)
    lanes = cluster_lanes(frames, tr.vehicle_id, dt_s=tr.info.dt_s)
    # each clustered lane maps to one NGSIM lane
    agree = 0
    for lane in np.unique(lanes):
        _vals, counts = np.unique(tr.lane_id[lanes == lane], return_counts=True)
        agree += counts.max()
    assert agree / tr.num_rows > 0.99


def test_two_way_road_gives_two_direction_groups() -> None:
    t = np.arange(30) * DT
    tracks = {
        1: (20 * t, 0 * t, 0 * t + 20),
        2: (500 - 20 * t, 0 * t + 8.0, 0 * t + 20),
        3: (30 + 20 * t, 0 * t + 3.7, 0 * t + 20),
    }
    sc = score_trajectories(recording(tracks))
    assert len(sc.directions_rad) == 2
    assert abs(abs(sc.directions_rad[0] - sc.directions_rad[1]) - np.pi) < 0.05


# ---------------------------------------------------------------------- real recordings


def test_thw_agrees_with_ngsim_on_i80_cut() -> None:
    """NGSIM's time_headway is front-to-front (space_headway / v); socialrow's THW is bumper
    to bumper, so compare with (space_headway - leader length) / v where socialrow's leader
    is NGSIM's preceding vehicle."""
    median, n = _thw_agreement(DATA / "ngsim_i80_pairs_cut.parquet")
    assert n > 1000
    assert median < 0.1


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
def test_thw_agrees_with_ngsim_on_full_i80() -> None:
    median, n = _thw_agreement(SHARED / "ngsim-i80-pairs" / "i80_pairs.parquet")
    assert n > 10000
    assert median < 0.1


def _thw_agreement(path: Path) -> tuple[float, int]:
    ours = headway_series(path)
    ref = pq.read_table(path)
    vid = np.asarray(ref.column("vehicle_id").cast(pa.string()).to_pylist(), dtype=np.int64)
    pre = np.asarray(ref.column("preceding").cast(pa.string()).to_pylist(), dtype=np.int64)
    frame = ref.column("frame_id").to_numpy().astype(np.int64)
    key = {
        (int(a), int(b)): k
        for k, (a, b) in enumerate(
            zip(ours.column("vehicle_id").to_numpy(), ours.column("frame").to_numpy(), strict=True)
        )
    }
    rows = np.array([key[(int(a), int(b))] for a, b in zip(vid, frame, strict=True)])
    leader = ours.column("leader_id").to_numpy()[rows]
    thw = ours.column("thw_s").to_numpy()[rows]
    v = ref.column("v_vel").to_numpy()
    aligned_ref = (
        ref.column("space_headway").to_numpy() - ref.column("preceding_length").to_numpy()
    ) / v
    ok = (leader == pre) & (v > 1.0) & np.isfinite(thw) & np.isfinite(aligned_ref)
    return float(np.median(np.abs(thw[ok] - aligned_ref[ok]))), int(ok.sum())


def test_committed_us101_cut_scores_plausibly() -> None:
    sc = score_trajectories(DATA / "ngsim_us101_cut.tar.gz")
    assert sc.info.format == "ngsim" and sc.lane_source == "clustered"
    assert 4 <= sc.num_lanes <= 6  # US-101: five main lanes plus an auxiliary lane
    med_speed = float(np.median(sc.vehicles.column("avg_speed_mps").to_numpy()))
    assert 3.0 < med_speed < 30.0
    lc = sc.vehicles.column("lane_changes").to_numpy()
    assert lc.sum() >= 10  # these vehicles were picked because they change lanes
    assert lc.max() <= 6


def _shared_trajectory_files() -> list[Path]:
    if not SHARED.is_dir():
        return []
    keep = (".csv", ".parquet", ".xml", ".tar.gz")
    return sorted(p for p in SHARED.glob("*/*") if p.name.endswith(keep))


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
@pytest.mark.parametrize("path", _shared_trajectory_files(), ids=lambda p: p.name)
def test_every_shared_recording_scores(path: Path) -> None:
    if path.suffix == ".xml":
        pytest.importorskip("commonroad")
    sc = score_trajectories(path)
    t = sc.vehicles
    assert t.num_rows == sc.info.num_vehicles > 0
    speeds = t.column("avg_speed_mps").to_numpy()
    assert np.all(np.isfinite(speeds)) and 0.2 < float(np.median(speeds)) < 40.0
    committed = sum(t.column("row_violations").to_pylist())
    assert committed == sum(t.column("row_violations_suffered").to_pylist())
    thw = t.column("min_thw_s").to_numpy()
    assert np.all(thw >= 0)


# ---------------------------------------------------------------------- outputs


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".json"])
def test_score_files_writes_each_format(tmp_path: Path, suffix: str) -> None:
    t = np.arange(40) * DT
    rec = recording(
        {
            1: (20 * t, 0 * t, 0 * t + 20),
            2: (12 + 20 * t, np.clip(3.7 - 3.7 * (t - 1.0) / 2.0, 0, 3.7), 0 * t + 20),
        }
    )
    src = tmp_path / "rec.parquet"
    pq.write_table(pa.table(rec), src)
    out, events = tmp_path / f"scores{suffix}", tmp_path / f"events{suffix}"
    seen: list[tuple[int, int]] = []
    results = score_files(
        [src, src],
        out=out,
        events_out=events,
        density="0",
        progress=lambda d, n: seen.append((d, n)),
    )
    assert len(results) == 2 and seen[-1] == (80, 80)
    if suffix == ".json":
        rows = json.loads(out.read_text())
        assert rows[0]["source"] == "rec.parquet" and rows[0]["min_thw_s"] is not None
        assert {r["kind"] for r in json.loads(events.read_text())} == {"violation"}
    elif suffix == ".csv":
        text = out.read_text().splitlines()
        assert text[0].startswith('"source","vehicle_id"') and len(text) == 5
    else:
        table = pq.read_table(out)
        assert table.num_rows == 4 and table.column_names[0] == "source"
        assert pq.read_table(events).num_rows == 2
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_nothing_half_written_on_error(tmp_path: Path) -> None:
    t = np.arange(10) * DT
    good = tmp_path / "good.parquet"
    pq.write_table(pa.table(recording({1: (20 * t, 0 * t, 0 * t + 20)})), good)
    bad = tmp_path / "bad.csv"
    bad.write_text("vehicle_id,frame,x_m,y_m\n1,0,0,0\n1,0,1,0\n")
    out = tmp_path / "scores.csv"
    out.write_text("previous result\n")
    with pytest.raises(TrajectoryError, match="duplicate row"):
        score_files([good, bad], out=out, events_out=tmp_path / "ev.csv")
    assert out.read_text() == "previous result\n"
    assert not (tmp_path / "ev.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "good.parquet", "scores.csv"]
    with pytest.raises(TrajectoryError, match=r"\.csv, \.parquet or \.json"):
        score_files([good], out=tmp_path / "scores.xlsx")


def test_write_table_leaves_no_temp_on_failure(tmp_path: Path) -> None:
    with pytest.raises(AttributeError):
        write_table("not a table", tmp_path / "x.json")  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_example_script_draws_the_paths(tmp_path: Path) -> None:
    import subprocess
    import sys

    import matplotlib.image as mpimg

    script = Path(__file__).resolve().parents[2] / "examples" / "score_external.py"
    out = tmp_path / "paths.png"
    run = subprocess.run(
        [sys.executable, str(script), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert "read as ngsim (detected)" in run.stdout
    pixels = mpimg.imread(out)[..., :3]
    coloured = (pixels.max(axis=-1) - pixels.min(axis=-1)) > 0.2  # not grey/white/black
    assert coloured.mean() > 0.01
