"""The highD files ``bench/score_speed.py`` generates: read back by socialrow's highD reader as
the traffic they were made from, with highD's own columns filled as highD defines them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pyarrow.csv as pacsv
import pytest

from socialrow.metrics.readers import read_trajectories

BENCH = Path(__file__).resolve().parents[2] / "bench" / "score_speed.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("score_speed_bench", BENCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_highd_files_read_back_as_the_generated_traffic(bench: ModuleType, tmp_path: Path) -> None:
    rows = 6_000
    path = bench.write_highd(tmp_path / "rec", rows, 20)
    assert path.name == "01_tracks.csv"
    tracks = pacsv.read_csv(path)
    assert tuple(tracks.column_names) == bench.HIGHD_TRACKS_COLUMNS
    tr = read_trajectories(str(path))
    assert tr.info.format == "highd" and tr.info.detected
    assert tr.info.dt_s == pytest.approx(0.1)  # from 01_recordingMeta.csv, not highD's 25 Hz
    assert tr.info.types == ("car",) and tr.info.lane_source == "data"
    assert tr.num_rows == rows
    # the same vehicles and frames, centre positions back from the corners to 0.01 m
    truth = bench.generate(rows, 20).to_pandas().sort_values(["frame", "vehicle_id"])
    assert np.array_equal(tr.frame - tr.frame.min(), truth.frame.to_numpy() - truth.frame.min())
    for got, want in ((tr.x_m, truth.x_m), (tr.y_m, truth.y_m)):
        assert np.abs(got - want.to_numpy()).max() < 0.011
    # speed from highD's velocity vector: the lateral speed of a lane change (~1.2 m/s) adds
    # up to ~0.03 m/s to the longitudinal one
    dv = tr.speed_mps - truth.speed_mps.to_numpy()
    assert dv.min() > -0.011 and dv.max() < 0.06 and np.median(np.abs(dv)) < 0.006


def test_highd_neighbour_ids_are_the_nearest_vehicles(bench: ModuleType) -> None:
    t = bench.highd_tables(bench.generate(3_000, 20))[0].to_pandas()
    centre = t.x + 0.5 * t.width
    checked = 0
    for _, frame in t.groupby("frame"):
        if len(frame) < 6 or checked >= 600:
            continue
        for i, row in frame.iterrows():
            for lane_col, dl in (("preceding", 0), ("leftPreceding", -1), ("rightPreceding", 1)):
                others = frame[(frame.laneId == row.laneId + dl) & (frame.id != row.id)]
                ahead = others[centre[others.index] >= centre[i]]
                alongside = np.abs(centre[ahead.index] - centre[i]) < 0.5 * (
                    ahead.width + row.width
                )
                want = 0
                if len(ahead):
                    nearest = ahead.index[np.argmin(centre[ahead.index].to_numpy())]
                    want = 0 if alongside[nearest] else int(t.id[nearest])
                assert int(row[f"{lane_col}Id"]) == want, (i, lane_col)
            checked += 1
    assert checked == 600
