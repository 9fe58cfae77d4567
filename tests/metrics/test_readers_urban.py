"""Readers of urban recordings: road-user types, inD/rounD/exiD, Argoverse 2, ScenarioNet, and
the lane map handed to the canonical frame (hand-made files with known answers)."""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import socialrow.metrics.readers as readers
from socialrow.metrics.lane_map import DEFAULT_LANE_WIDTH_M, LaneMap
from socialrow.metrics.readers import (
    CANONICAL_COLUMNS,
    TrajectoryError,
    detect_format,
    read_trajectories,
)
from socialrow.metrics.road_users import DEFAULT_SIZE_M, ROAD_USER_TYPES

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
CAR, TRUCK, PED, BIKE = (
    ROAD_USER_TYPES.index(t) for t in ("car", "truck", "pedestrian", "bicycle")
)
ANGLE = np.deg2rad(37.0)


def _write(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def _rotated(x: float, y: float, angle: float) -> tuple[float, float]:
    c, s = np.cos(angle), np.sin(angle)
    return c * x - s * y, s * x + c * y


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


# ---------------------------------------------------------------------- drone: inD, rounD, exiD

DRONE_HEADER = (
    "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,"
    "xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,"
    "lonAcceleration,latAcceleration"
)
# track: (class, start (x, y) [m], heading [deg], speed [m/s], width, length)
DRONE_TRACKS = {
    0: ("car", (10.0, -20.0), 30.0, 8.0, 1.9, 4.6),
    1: ("pedestrian", (3.0, 4.0), 270.0, 1.5, 0.0, 0.0),
    2: ("truck_bus", (-5.0, 0.0), 180.0, 5.0, 2.5, 11.0),
}


def _drone_files(
    folder: Path, *, angle: float = 0.0, extra: str = "", meta: bool = True, frames: int = 6
) -> Path:
    """``01_tracks.csv`` with its meta files: every track drives straight at constant speed."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for tid, (_cls, (x0, y0), head, v, w, length) in DRONE_TRACKS.items():
        th = np.deg2rad(head) + angle
        for f in range(frames):
            x, y = _rotated(x0, y0, angle)
            x, y = x + v * np.cos(th) * f / 25.0, y + v * np.sin(th) * f / 25.0
            vx, vy = v * np.cos(th), v * np.sin(th)
            heading_deg = (head + np.rad2deg(angle)) % 360.0
            x, y, vx, vy, heading_deg = (float(v) for v in (x, y, vx, vy, heading_deg))
            rows.append(
                f"1,{tid},{f},{f},{x!r},{y!r},{heading_deg!r},{w},{length},{vx!r},{vy!r},"
                f"0,0,{v},0,0,0" + ("," + extra.split("=")[1] if extra else "")
            )
    header = DRONE_HEADER + ("," + extra.split("=")[0] if extra else "")
    tracks = _write(folder / "01_tracks.csv", header, rows)
    if meta:
        _write(
            folder / "01_tracksMeta.csv",
            "recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class",
            [
                f"1,{t},0,{frames - 1},{frames},{c[4]},{c[5]},{c[0]}"
                for t, c in DRONE_TRACKS.items()
            ],
        )
    _write(folder / "01_recordingMeta.csv", "recordingId,locationId,frameRate", ["1,2,25"])
    return tracks


def _track(tr: Any, vid: int) -> np.ndarray:
    return np.flatnonzero(tr.vehicle_id == vid)


def test_drone_reads_centres_radians_types_and_default_sizes(tmp_path: Path) -> None:
    tracks = _drone_files(tmp_path)
    assert detect_format(tracks) == "ind"
    tr = read_trajectories(tracks)
    assert tr.info.format == "ind" and tr.info.detected
    assert tr.info.dt_s == pytest.approx(0.04)
    assert tr.info.types == ("car", "truck", "pedestrian")
    for tid, (cls, (x0, y0), head, v, w, length) in DRONE_TRACKS.items():
        rows = _track(tr, tid)
        first = rows[0]
        assert tr.x_m[first] == pytest.approx(x0) and tr.y_m[first] == pytest.approx(y0)
        assert tr.heading_rad[rows] == pytest.approx(_wrap(np.full(rows.size, np.deg2rad(head))))
        assert tr.speed_mps[rows] == pytest.approx(v)
        want = {"car": CAR, "truck_bus": TRUCK, "pedestrian": PED}[cls]
        assert (tr.agent_type[rows] == want).all()
        if cls == "pedestrian":  # inD gives pedestrians 0 x 0: the type's default size
            assert tr.length_m[first] == DEFAULT_SIZE_M["pedestrian"][0]
            assert tr.width_m[first] == DEFAULT_SIZE_M["pedestrian"][1]
        else:
            assert (tr.length_m[first], tr.width_m[first]) == (length, w)
    (warning,) = tr.info.warnings
    assert "1 road user(s) without a size" in warning and "pedestrian 0.6 m x 0.6 m" in warning
    assert "heading converted from degrees to radians" in tr.info.notes


def test_drone_rotated_copy_reads_rotated(tmp_path: Path) -> None:
    a = read_trajectories(_drone_files(tmp_path / "a"))
    b = read_trajectories(_drone_files(tmp_path / "b", angle=ANGLE))
    c, s = np.cos(ANGLE), np.sin(ANGLE)
    assert b.x_m == pytest.approx(c * a.x_m - s * a.y_m)
    assert b.y_m == pytest.approx(s * a.x_m + c * a.y_m)
    assert _wrap(b.heading_rad - a.heading_rad) == pytest.approx(np.full(a.num_rows, ANGLE))
    assert b.speed_mps == pytest.approx(a.speed_mps)
    assert np.array_equal(a.agent_type, b.agent_type)
    assert np.array_equal(a.length_m, b.length_m)


def test_exid_detected_from_its_own_columns_round_only_when_asked(tmp_path: Path) -> None:
    exid = _drone_files(tmp_path / "x", extra="laneletId=1234")
    assert detect_format(exid) == "exid"
    assert read_trajectories(exid).info.format == "exid"
    plain = _drone_files(tmp_path / "r")
    tr = read_trajectories(plain, "round")
    assert tr.info.format == "round" and not tr.info.detected
    ind = read_trajectories(plain)
    for c in CANONICAL_COLUMNS:
        assert np.array_equal(getattr(tr, c), getattr(ind, c)), c


def test_drone_without_tracks_meta_reads_cars_with_a_warning(tmp_path: Path) -> None:
    tr = read_trajectories(_drone_files(tmp_path, meta=False))
    assert (tr.agent_type == CAR).all() and tr.info.types == ("car",)
    assert any("no 01_tracksMeta.csv beside" in w for w in tr.info.warnings)


def test_drone_unknown_class_names_meta_file_column_and_row(tmp_path: Path) -> None:
    tracks = _drone_files(tmp_path)
    meta = tmp_path / "01_tracksMeta.csv"
    meta.write_text(meta.read_text().replace("pedestrian", "hovercraft"))
    with pytest.raises(
        TrajectoryError, match=r"01_tracksMeta.csv, column 'class', row 2: unknown road-user type"
    ) as err:
        read_trajectories(tracks)
    assert "'hovercraft'" in str(err.value) and "\n" not in str(err.value)


def test_drone_without_recording_meta_assumes_25_hz(tmp_path: Path) -> None:
    tracks = _drone_files(tmp_path)
    (tmp_path / "01_recordingMeta.csv").unlink()
    tr = read_trajectories(tracks)
    assert tr.info.dt_s == pytest.approx(0.04)
    assert any("frame rate assumed 25 Hz" in w for w in tr.info.warnings)


# ---------------------------------------------------------------------- highD classes

HIGHD_HEADER = "id,frame,x,y,width,height,xVelocity,yVelocity,laneId"


def _highd(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    rows = [
        f"{vid},{f},{x0 + 1.2 * f},{y},{length},{w},30.0,0.0,{lane}"
        for vid, x0, y, length, w, lane in (
            (1, 0.0, 10.0, 4.5, 1.8, 2),
            (2, 50.0, 14.0, 12.0, 2.5, 3),
        )
        for f in range(1, 6)
    ]
    return _write(folder / "01_tracks.csv", HIGHD_HEADER, rows)


def test_highd_class_from_tracks_meta(tmp_path: Path) -> None:
    tracks = _highd(tmp_path)
    bare = read_trajectories(tracks, frame_rate_hz=25)
    assert (bare.agent_type == CAR).all() and bare.info.warnings == ()
    _write(
        tmp_path / "01_tracksMeta.csv", "id,width,height,class", ["2,12,2.5,Truck", "1,4.5,1.8,Car"]
    )
    tr = read_trajectories(tracks, frame_rate_hz=25)
    assert (tr.agent_type[tr.vehicle_id == 1] == CAR).all()
    assert (tr.agent_type[tr.vehicle_id == 2] == TRUCK).all()
    assert tr.info.types == ("car", "truck") and tr.info.warnings == ()
    for c in CANONICAL_COLUMNS:
        if c != "agent_type":
            assert np.array_equal(getattr(tr, c), getattr(bare, c)), c


# ---------------------------------------------------------------------- INTERACTION, generic

INTERACTION_VEHICLES = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,psi_rad,length,width"
INTERACTION_PEDESTRIANS = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy"


def _interaction_folder(folder: Path, pedestrian_type: str = "pedestrian/bicycle") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    _write(
        folder / "vehicle_tracks_000.csv",
        INTERACTION_VEHICLES,
        [
            f"{k},{f},{100 * f},car,{10.0 * k + 0.5 * f},0,5.0,0,0.0,4.2,1.7"
            for k in (1, 2)
            for f in range(1, 6)
        ],
    )
    _write(
        folder / "pedestrian_tracks_000.csv",
        INTERACTION_PEDESTRIANS,
        [f"P1,{f},{100 * f},{pedestrian_type},3.0,{0.12 * f},0,1.2" for f in range(1, 6)],
    )
    return folder


def test_interaction_folder_keeps_both_files_types(tmp_path: Path) -> None:
    folder = _interaction_folder(tmp_path / "scene")
    assert detect_format(folder) == "interaction"
    tr = read_trajectories(folder)
    labels = {tr.info.id_labels[int(v)] for v in np.unique(tr.vehicle_id)}
    assert labels == {"1", "2", "P1"}  # no id collides
    ped = np.array([tr.info.id_labels[int(v)] == "P1" for v in tr.vehicle_id])
    assert (tr.agent_type[ped] == BIKE).all() and (tr.agent_type[~ped] == CAR).all()
    assert tr.length_m[ped] == pytest.approx(1.0) and tr.width_m[ped] == pytest.approx(0.8)
    assert tr.length_m[~ped] == pytest.approx(4.2) and tr.width_m[~ped] == pytest.approx(1.7)
    assert tr.heading_rad[ped] == pytest.approx(np.pi / 2)  # from its velocity: no psi_rad
    assert tr.heading_rad[~ped] == pytest.approx(0.0)
    (w,) = tr.info.warnings
    assert "no length/width columns in pedestrian_tracks_000.csv" in w


def test_interaction_unknown_agent_type_names_file_column_and_row(tmp_path: Path) -> None:
    folder = _interaction_folder(tmp_path / "scene", pedestrian_type="unicorn")
    with pytest.raises(
        TrajectoryError,
        match=r"pedestrian_tracks_000.csv, column 'agent_type', row 1: unknown road-user "
        r"type 'unicorn'",
    ):
        read_trajectories(folder)


def test_generic_agent_type_and_per_type_default_sizes(tmp_path: Path) -> None:
    rows = [
        f"{k},{f},{2.0 * k + 0.1 * f},{3.0 * k},{t}"
        for f in range(5)
        for k, t in ((1, "car"), (2, "Pedestrian"), (3, "bus"))
    ]
    tr = read_trajectories(
        _write(tmp_path / "g.csv", "vehicle_id,frame,x_m,y_m,agent_type", rows), frame_rate_hz=10
    )
    want = {
        1: (CAR, (5.0, 2.0)),
        2: (PED, DEFAULT_SIZE_M["pedestrian"]),
        3: (2, DEFAULT_SIZE_M["bus"]),
    }
    for vid, (code, (length, width)) in want.items():
        rows_v = tr.vehicle_id == vid
        assert (tr.agent_type[rows_v] == code).all()
        assert (tr.length_m[rows_v] == length).all() and (tr.width_m[rows_v] == width).all()
    assert any("pedestrian 0.6 m x 0.6 m" in w for w in tr.info.warnings)
    with pytest.raises(TrajectoryError, match=r"g2.csv, column 'agent_type', row 2: unknown"):
        read_trajectories(
            _write(
                tmp_path / "g2.csv",
                "vehicle_id,frame,x_m,y_m,agent_type",
                ["1,0,0,0,car", "1,1,1,0,spaceship"],
            )
        )


def test_canonical_frame_carries_types_and_no_map_by_default(tmp_path: Path) -> None:
    rows = [f"{k},{f},{0.5 * f},{3.0 * k}" for f in range(4) for k in (1, 2)]
    tr = read_trajectories(_write(tmp_path / "g.csv", "vehicle_id,frame,x_m,y_m", rows))
    assert "agent_type" in CANONICAL_COLUMNS
    assert tr.to_arrow().column("agent_type").to_pylist() == [0] * tr.num_rows
    assert tr.agent_type.dtype == np.int64 and tr.lane_map is None
    assert tr.info.types == ("car",)


@pytest.mark.skipif(not (SHARED / "interaction-intersection").is_dir(), reason="shared/data absent")
def test_real_interaction_folder_reads_vehicles_and_pedestrians() -> None:
    folder = SHARED / "interaction-intersection"
    tr = read_trajectories(folder, map="none")
    assert tr.info.format == "interaction"
    assert set(tr.info.types) == {"car", "bicycle"}
    ped = np.array([tr.info.id_labels[int(v)].startswith("P") for v in tr.vehicle_id])
    assert ped.any() and (~ped).any()
    assert (tr.agent_type[ped] == BIKE).all() and (tr.agent_type[~ped] == CAR).all()
    assert np.isfinite(tr.heading_rad).all() and (tr.length_m > 0).all()
    vehicles = read_trajectories(folder / "vehicle_tracks_000.csv", map="none")
    assert int((~ped).sum()) == vehicles.num_rows
    assert tr.lane_map is None


@pytest.mark.skipif(not (SHARED / "interaction-intersection").is_dir(), reason="shared/data absent")
def test_real_interaction_folder_loads_the_osm_beside_it() -> None:
    pytest.importorskip("socialrow.metrics.readers.maps")
    tr = read_trajectories(SHARED / "interaction-intersection")
    notes = [n for n in tr.info.notes if n.startswith("map: ")]
    if tr.lane_map is None:  # the map reader refused the file: said in a warning
        assert any("beside the recording not read" in w for w in tr.info.warnings)
    else:
        assert notes and notes[0].endswith(".osm") and tr.lane_map.num_lanes > 0


# ---------------------------------------------------------------------- Argoverse 2

AV2_TRACKS = {
    "AV": ("vehicle", (0.0, 0.0), 0.3, 9.0),
    "42": ("pedestrian", (5.0, 7.0), -1.2, 1.4),
    "77": ("cyclist", (-3.0, 2.0), 2.5, 4.0),
    "99": ("static", (1.0, 1.0), 0.0, 0.0),
}


def _av2_table(angle: float = 0.0, steps: int = 5) -> pa.Table:
    cols: dict[str, list[Any]] = {
        k: []
        for k in (
            "observed", "track_id", "object_type", "object_category", "timestep",
            "position_x", "position_y", "heading", "velocity_x", "velocity_y", "scenario_id",
            "start_timestamp", "end_timestamp", "num_timestamps", "focal_track_id", "city",
        )
    }  # fmt: skip
    for tid, (kind, (x0, y0), th0, v) in AV2_TRACKS.items():
        th = th0 + angle
        for t in range(steps):
            x, y = _rotated(x0, y0, angle)
            row = {
                "observed": True,
                "track_id": tid,
                "object_type": kind,
                "object_category": 2,
                "timestep": t + 3,
                "position_x": x + v * np.cos(th) * 0.1 * t,
                "position_y": y + v * np.sin(th) * 0.1 * t,
                "heading": th,
                "velocity_x": v * np.cos(th),
                "velocity_y": v * np.sin(th),
                "scenario_id": "abc",
                "start_timestamp": 0,
                "end_timestamp": 1,
                "num_timestamps": 110,
                "focal_track_id": "42",
                "city": "PIT",
            }
            for k, val in row.items():
                cols[k].append(val)
    return pa.table(cols)


def test_av2_scenario_reads_types_times_and_default_sizes(tmp_path: Path) -> None:
    path = tmp_path / "scenario_abc.parquet"
    pq.write_table(_av2_table(), path)
    assert detect_format(path) == "av2" and detect_format(tmp_path) == "av2"
    tr = read_trajectories(path)
    assert tr.info.format == "av2" and tr.info.dt_s == pytest.approx(0.1)
    assert tr.t_s.min() == pytest.approx(0.3)  # timestep x 0.1 s
    assert set(tr.info.types) == {"car", "pedestrian", "bicycle", "static"}
    want = {"vehicle": "car", "pedestrian": "pedestrian", "cyclist": "bicycle", "static": "static"}
    for tid, (kind, (x0, y0), th, v) in AV2_TRACKS.items():
        code = next(c for c, lab in tr.info.id_labels.items() if lab == tid)
        rows = tr.vehicle_id == code
        first = np.flatnonzero(rows)[0]
        assert (tr.x_m[first], tr.y_m[first]) == pytest.approx((x0, y0))
        assert tr.heading_rad[rows] == pytest.approx(th)
        assert tr.speed_mps[rows] == pytest.approx(v)
        name = want[kind]
        assert (tr.agent_type[rows] == ROAD_USER_TYPES.index(name)).all()
        assert (tr.length_m[rows] == DEFAULT_SIZE_M[name][0]).all()
        assert (tr.width_m[rows] == DEFAULT_SIZE_M[name][1]).all()
    assert any("Argoverse 2 gives no sizes" in n for n in tr.info.notes)
    assert tr.info.warnings == ()
    folder_read = read_trajectories(tmp_path)
    assert np.array_equal(folder_read.x_m, tr.x_m)


def test_av2_rotated_copy_reads_rotated(tmp_path: Path) -> None:
    pq.write_table(_av2_table(), tmp_path / "a.parquet")
    pq.write_table(_av2_table(ANGLE), tmp_path / "b.parquet")
    a, b = read_trajectories(tmp_path / "a.parquet"), read_trajectories(tmp_path / "b.parquet")
    c, s = np.cos(ANGLE), np.sin(ANGLE)
    assert b.x_m == pytest.approx(c * a.x_m - s * a.y_m)
    assert b.y_m == pytest.approx(s * a.x_m + c * a.y_m)
    assert _wrap(b.heading_rad - a.heading_rad) == pytest.approx(np.full(a.num_rows, ANGLE))
    assert b.speed_mps == pytest.approx(a.speed_mps)


def test_av2_nan_position_names_file_column_and_row(tmp_path: Path) -> None:
    table = _av2_table()
    y = table.column("position_y").to_numpy().copy()
    y[6] = np.nan
    path = tmp_path / "scenario_nan.parquet"
    pq.write_table(
        table.set_column(table.schema.get_field_index("position_y"), "position_y", [y]), path
    )
    with pytest.raises(TrajectoryError, match=r"scenario_nan.parquet, column 'position_y', row 7"):
        read_trajectories(path)


def test_av2_unknown_object_type_names_file_column_and_row(tmp_path: Path) -> None:
    table = _av2_table()
    kinds = table.column("object_type").to_pylist()
    kinds[11] = "ufo"
    path = tmp_path / "scenario_ufo.parquet"
    pq.write_table(
        table.set_column(table.schema.get_field_index("object_type"), "object_type", [kinds]), path
    )
    with pytest.raises(
        TrajectoryError, match=r"scenario_ufo.parquet, column 'object_type', row 12: unknown"
    ):
        read_trajectories(path)


def _tiny_map(source: str = "<test>") -> LaneMap:
    return LaneMap.from_lanes(
        ["a", "b"], [[(0, 0), (10, 0)], [(10, 0), (20, 0)]], successors=[["b"], []], source=source
    )


def test_map_beside_the_scenario_is_handed_over(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pq.write_table(_av2_table(), tmp_path / "scenario_abc.parquet")
    (tmp_path / "log_map_archive_abc.json").write_text("{}")
    (tmp_path / "log_map_archive_other.json").write_text("{}")
    seen: list[str] = []

    def fake_read_map(path: str | os.PathLike[str]) -> LaneMap:
        seen.append(os.fspath(path))
        return _tiny_map(os.fspath(path))

    monkeypatch.setattr(readers, "_read_map", fake_read_map)
    tr = read_trajectories(tmp_path / "scenario_abc.parquet")
    assert seen == [str(tmp_path / "log_map_archive_abc.json")]  # its own, of the two
    assert tr.lane_map is not None and tr.lane_map.num_lanes == 2
    assert f"map: {tmp_path / 'log_map_archive_abc.json'}" in tr.info.notes
    assert read_trajectories(tmp_path / "scenario_abc.parquet", map="none").lane_map is None
    given = _tiny_map("given")
    assert read_trajectories(tmp_path / "scenario_abc.parquet", map=given).lane_map is given
    other = read_trajectories(tmp_path / "scenario_abc.parquet", map=tmp_path / "x.osm")
    assert seen[-1] == str(tmp_path / "x.osm") and other.lane_map is not None
    # another scenario's map is not this one's: none loaded
    (tmp_path / "log_map_archive_abc.json").unlink()
    seen.clear()
    assert read_trajectories(tmp_path / "scenario_abc.parquet").lane_map is None and not seen


def test_map_file_that_cannot_be_read_is_a_warning_when_found_an_error_when_given(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pq.write_table(_av2_table(), tmp_path / "scenario_abc.parquet")
    (tmp_path / "log_map_archive_abc.json").write_text("{}")

    def refuse(path: str | os.PathLike[str]) -> LaneMap:
        raise TrajectoryError(os.fspath(path), "no lanes")

    monkeypatch.setattr(readers, "_read_map", refuse)
    tr = read_trajectories(tmp_path / "scenario_abc.parquet")
    assert tr.lane_map is None and any("not read" in w for w in tr.info.warnings)
    with pytest.raises(TrajectoryError, match="no lanes"):
        read_trajectories(
            tmp_path / "scenario_abc.parquet", map=tmp_path / "log_map_archive_abc.json"
        )


def test_av2_map_hand_off_with_the_real_map_reader(tmp_path: Path) -> None:
    maps = pytest.importorskip("socialrow.metrics.readers.maps")
    pq.write_table(_av2_table(), tmp_path / "scenario_abc.parquet")
    (tmp_path / "log_map_archive_abc.json").write_text("{}")
    tr = read_trajectories(tmp_path / "scenario_abc.parquet")
    try:
        expected = maps.read_map(tmp_path / "log_map_archive_abc.json")
    except (TrajectoryError, ValueError):
        assert tr.lane_map is None and any("not read" in w for w in tr.info.warnings)
    else:
        assert tr.lane_map is not None and tr.lane_map.num_lanes == expected.num_lanes


# ---------------------------------------------------------------------- ScenarioNet


def _scenario(steps: int = 6, with_ts: bool = True) -> dict[str, Any]:
    ts = np.round(np.arange(steps) * 0.1, 6)

    def track(
        kind: str,
        x0: float,
        y0: float,
        th: float,
        v: float,
        size: tuple[float, float] | None,
        valid: np.ndarray,
    ) -> dict[str, Any]:
        t = np.arange(steps) * 0.1
        pos = np.stack([x0 + v * np.cos(th) * t, y0 + v * np.sin(th) * t, np.zeros(steps)], axis=1)
        state: dict[str, Any] = {
            "position": pos,
            "heading": np.full(steps, th),
            "velocity": np.stack(
                [np.full(steps, v * np.cos(th)), np.full(steps, v * np.sin(th))], axis=1
            ),
            "height": np.full(steps, 1.5),
            "valid": valid,
        }
        if size is not None:
            state["length"] = np.full((steps, 1), size[0])
            state["width"] = np.full(steps, size[1])
        return {
            "type": kind,
            "state": state,
            "metadata": {"track_length": steps, "object_id": kind},
        }

    all_valid = np.ones(steps, dtype=bool)
    late = np.arange(steps) >= 2
    return {
        "id": "scn-1",
        "version": "1.0",
        "length": steps,
        "tracks": {
            "sdc": track("VEHICLE", 0.0, 0.0, 0.5, 10.0, (4.8, 2.1), all_valid),
            "ped7": track("PEDESTRIAN", 4.0, -3.0, 2.0, 1.2, None, late),
            "cyc": track("CYCLIST", -6.0, 1.0, -0.4, 5.0, (1.7, 0.7), all_valid),
        },
        "map_features": {
            "100": {
                "type": "LANE_SURFACE_STREET",
                "polyline": np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]]),
                "entry_lanes": [],
                "exit_lanes": ["101"],
                "left_neighbor": [{"feature_id": "102", "self_start_index": 0}],
                "right_neighbor": [],
            },
            "101": {
                "type": "LANE_FREEWAY",
                "polyline": np.array([[30.0, 0.0], [60.0, 0.0]]),
                "entry_lanes": ["100"],
                "exit_lanes": [],
                "left_neighbor": [],
                "right_neighbor": [],
                "width": 3.2,
            },
            "102": {
                "type": "LANE_SURFACE_STREET",
                "polyline": np.array([[0.0, 3.5], [30.0, 3.5]]),
                "exit_lanes": [],
                "right_neighbor": ["100"],
            },
            "200": {"type": "ROAD_LINE_SOLID_SINGLE_WHITE", "polyline": np.zeros((3, 3))},
        },
        "dynamic_map_states": {},
        "metadata": {"ts": ts, "sdc_id": "sdc", "dataset": "waymo"}
        if with_ts
        else {"sdc_id": "sdc"},
    }


def _pickle(path: Path, obj: object) -> Path:
    with open(path, "wb") as fh:
        pickle.dump(obj, fh)
    return path


def test_scenarionet_reads_valid_steps_types_sizes_and_lanes(tmp_path: Path) -> None:
    path = _pickle(tmp_path / "sd_waymo_1.pkl", _scenario())
    assert detect_format(path) == "scenarionet"
    tr = read_trajectories(path)
    assert tr.info.format == "scenarionet" and tr.info.dt_s == pytest.approx(0.1)
    by_label = {lab: tr.vehicle_id == code for code, lab in tr.info.id_labels.items()}
    sdc, ped, cyc = by_label["sdc"], by_label["ped7"], by_label["cyc"]
    assert int(sdc.sum()) == 6 and int(ped.sum()) == 4  # only the valid steps
    assert tr.t_s[ped].min() == pytest.approx(0.2)
    assert tr.x_m[ped].min() == pytest.approx(4.0 + 1.2 * np.cos(2.0) * 0.5)
    assert tr.heading_rad[sdc] == pytest.approx(0.5) and tr.speed_mps[sdc] == pytest.approx(10.0)
    assert (tr.agent_type[sdc] == CAR).all() and (tr.agent_type[ped] == PED).all()
    assert (tr.agent_type[cyc] == BIKE).all()
    assert (tr.length_m[sdc] == 4.8).all() and (tr.width_m[sdc] == 2.1).all()
    assert (tr.length_m[ped] == DEFAULT_SIZE_M["pedestrian"][0]).all()
    assert any("without a positive length/width" in w for w in tr.info.warnings)
    lm = tr.lane_map
    assert lm is not None and lm.lane_ids == ("100", "101", "102")
    assert lm.successors == ((1,), (), ())
    assert lm.left.tolist() == [2, -1, -1] and lm.right.tolist() == [-1, -1, 0]
    assert lm.widths_m.tolist() == [DEFAULT_LANE_WIDTH_M, 3.2, DEFAULT_LANE_WIDTH_M]


def test_scenarionet_without_ts_assumes_10_hz(tmp_path: Path) -> None:
    tr = read_trajectories(_pickle(tmp_path / "s.pkl", _scenario(with_ts=False)))
    assert tr.info.dt_s == pytest.approx(0.1)
    assert any("no metadata.ts: frame rate assumed 10 Hz" in w for w in tr.info.warnings)


class _Evil:
    """Unpickling this would run a shell command creating ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return os.system, (f"touch {self.marker}",)


class _EvilWrite:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        return open, (str(self.marker), "w")


@pytest.mark.parametrize("evil", [_Evil, _EvilWrite])
def test_scenarionet_pickle_never_runs_code(tmp_path: Path, evil: type) -> None:
    marker = tmp_path / "marker"
    scenario = _scenario()
    scenario["tracks"]["sdc"]["metadata"]["payload"] = evil(marker)
    path = _pickle(tmp_path / "evil.pkl", scenario)
    with pytest.raises(
        TrajectoryError,
        match=r"evil.pkl: refuses to unpickle \w+\.(system|open): a recording may hold only "
        r"NumPy arrays and builtins",
    ):
        read_trajectories(path)
    assert not marker.exists()


def test_scenarionet_refuses_a_class_of_the_test_module(tmp_path: Path) -> None:
    path = _pickle(tmp_path / "cls.pkl", {"tracks": {"a": LaneMap}})
    with pytest.raises(
        TrajectoryError, match=r"refuses to unpickle socialrow.metrics.lane_map.LaneMap"
    ):
        read_trajectories(path)


def test_scenarionet_valid_of_the_wrong_shape_names_track_and_shapes(tmp_path: Path) -> None:
    scenario = _scenario()
    scenario["tracks"]["cyc"]["state"]["valid"] = np.ones(4, dtype=bool)
    path = _pickle(tmp_path / "bad.pkl", scenario)
    with pytest.raises(
        TrajectoryError,
        match=r"bad.pkl: track cyc: valid has shape \(4,\) but position has \(6, 3\)",
    ):
        read_trajectories(path)


def test_scenarionet_unknown_type_and_non_pickle(tmp_path: Path) -> None:
    scenario = _scenario()
    scenario["tracks"]["cyc"]["type"] = "DRAGON"
    with pytest.raises(TrajectoryError, match=r"u.pkl: track cyc: unknown road-user type 'DRAGON'"):
        read_trajectories(_pickle(tmp_path / "u.pkl", scenario))
    scenario = _scenario()
    scenario["tracks"]["cyc"]["state"]["heading"] = ["north"] * 6
    with pytest.raises(TrajectoryError, match=r"h.pkl: track cyc: unreadable state"):
        read_trajectories(_pickle(tmp_path / "h.pkl", scenario))
    (tmp_path / "t.pkl").write_text("not a pickle at all\n")
    with pytest.raises(TrajectoryError, match=r"t.pkl: not a readable scenario pickle"):
        read_trajectories(tmp_path / "t.pkl")
    with pytest.raises(TrajectoryError, match=r"cannot be read as format 'generic'"):
        read_trajectories(_pickle(tmp_path / "s.pkl", _scenario()), "generic")
