"""Readers of recorded trajectories: every format, auto-detection, and every bad input."""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from socialrow.metrics.readers import (
    CANONICAL_COLUMNS,
    FEET_TO_M,
    TrajectoryError,
    detect_format,
    parse_columns,
    read_trajectories,
)

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def write_csv(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def generic_rows(n_frames: int = 4, vehicles: tuple[int, ...] = (1, 2)) -> list[str]:
    rows = []
    for f in range(n_frames):
        for k, v in enumerate(vehicles):
            rows.append(f"{v},{f},{f * 0.1:.1f},{10.0 * v + f},{3.7 * k},10.0,4.5,1.8")
    return rows


GENERIC_HEADER = "vehicle_id,frame,t_s,x_m,y_m,speed_mps,length_m,width_m"


# ---------------------------------------------------------------------- formats


def test_generic_canonical_frame_sorted_and_typed(tmp_path: Path) -> None:
    rows = generic_rows()
    rows.reverse()  # any order: sorted on reading
    tr = read_trajectories(write_csv(tmp_path / "g.csv", GENERIC_HEADER, rows))
    assert tr.info.format == "generic" and tr.info.detected
    table = tr.to_arrow()
    assert tuple(table.column_names) == CANONICAL_COLUMNS
    assert tr.vehicle_id.dtype == np.int64 and tr.frame.dtype == np.int64
    assert tr.lane_id.dtype == np.int64 and (tr.lane_id == -1).all()
    assert np.array_equal(tr.frame, [0, 0, 1, 1, 2, 2, 3, 3])
    assert np.array_equal(tr.vehicle_id, [1, 2] * 4)
    assert tr.info.dt_s == pytest.approx(0.1)
    assert "rows sorted by vehicle and frame" in tr.info.notes
    # heading from motion: along +x
    assert np.allclose(tr.heading_rad, 0.0)


def test_generic_column_mapping(tmp_path: Path) -> None:
    path = write_csv(
        tmp_path / "m.csv",
        "car,step,px,py",
        [f"{v},{f},{v * 10 + f},{v}" for f in range(3) for v in (7, 8)],
    )
    with pytest.raises(TrajectoryError, match="cannot tell the format"):
        read_trajectories(path)
    tr = read_trajectories(
        path, columns="car=vehicle_id,step=frame,px=x_m,py=y_m", frame_rate_hz=10.0
    )
    assert tr.info.format == "generic"
    assert np.allclose(tr.speed_mps, 10.0)  # 1 m per 0.1 s frame
    assert tr.length_m[0] == 5.0 and any("assumed 5 m x 2 m" in w for w in tr.info.warnings)
    assert detect_format(path, {"car": "vehicle_id", "step": "frame", "px": "x_m", "py": "y_m"})


def test_parse_columns() -> None:
    assert parse_columns("a=b, c = d") == {"a": "b", "c": "d"}
    with pytest.raises(TrajectoryError, match="not old=new"):
        parse_columns("a")


def test_highd_corner_to_centre_and_frame_rate(tmp_path: Path) -> None:
    header = "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,laneId"
    rows = [f"{f},3,{100 - 1.2 * (f - 1)},20.0,4.0,2.0,-30.0,0.0,0.0,2" for f in range(1, 6)]
    path = write_csv(tmp_path / "01_tracks.csv", header, rows)
    tr = read_trajectories(path)
    assert tr.info.format == "highd"
    assert tr.x_m[0] == pytest.approx(102.0) and tr.y_m[0] == pytest.approx(21.0)
    assert tr.length_m[0] == 4.0 and tr.width_m[0] == 2.0
    assert tr.info.dt_s == pytest.approx(1 / 25)
    assert np.allclose(tr.speed_mps, 30.0)
    assert np.allclose(np.abs(tr.heading_rad), np.pi)  # driving towards -x
    assert tr.info.lane_source == "data" and (tr.lane_id == 2).all()
    # frameRate from the recording's meta file beside it
    (tmp_path / "01_recordingMeta.csv").write_text("id,frameRate\n1,30\n")
    assert read_trajectories(path).info.dt_s == pytest.approx(1 / 30)
    assert read_trajectories(path, frame_rate_hz=10).info.dt_s == pytest.approx(0.1)


def test_ngsim_feet_swap_front_to_centre(tmp_path: Path) -> None:
    header = (
        "Vehicle_ID,Frame_ID,Total_Frames,Global_Time,Local_X,Local_Y,v_Length,v_Width,"
        "v_Vel,Lane_ID"
    )
    rows = [
        f"5,{f},3,{1118846980000 + 100 * (f - 10)},6.0,{100.0 + 5.0 * (f - 10)},15.0,6.0,50.0,2"
        for f in range(10, 13)
    ]
    tr = read_trajectories(write_csv(tmp_path / "ngsim.csv", header, rows))
    i = tr.info
    assert (i.format, i.units) == ("ngsim", "ft")
    # x_m is Local_Y; the front centre moves back by half the length
    assert tr.x_m[0] == pytest.approx((100.0 - 7.5) * FEET_TO_M)
    assert tr.y_m[0] == pytest.approx(6.0 * FEET_TO_M)
    assert tr.length_m[0] == pytest.approx(15.0 * FEET_TO_M)
    assert tr.speed_mps[0] == pytest.approx(50.0 * FEET_TO_M)
    assert tr.t_s[0] == 0.0 and i.time_origin_s == pytest.approx(1118846980.0)
    assert (tr.lane_id == 2).all()
    # explicit metres override
    assert read_trajectories(tmp_path / "ngsim.csv", units="m").info.units == "m"


def test_ngsim_frame_restart_aligned_on_global_time(tmp_path: Path) -> None:
    header = "Vehicle_ID,Frame_ID,Global_Time,local_x(m),local_y(m),v_Vel(m)"
    rows = [f"1,{f},{1000 + 100 * f},2.0,{f * 1.0},10.0" for f in range(5)]
    # a second period: frame ids restart while the clock goes on
    rows += [f"1,{f},{100000 + 100 * f},2.0,{f * 1.0},10.0" for f in range(5)]
    tr = read_trajectories(write_csv(tmp_path / "us101.csv", header, rows))
    assert tr.info.units == "m"
    assert any("aligned on Global_Time" in n for n in tr.info.notes)
    assert np.unique(tr.frame).size == 10
    assert tr.frame[5] - tr.frame[4] == (100000 - 1400) // 100


def test_interaction_text_ids_and_default_sizes(tmp_path: Path) -> None:
    header = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy"
    rows = [
        f"P{k},{f},{100 * f},pedestrian/bicycle,{k + 0.1 * f},0,1,0" for f in (1, 2) for k in (3, 4)
    ]
    tr = read_trajectories(write_csv(tmp_path / "pedestrian_tracks_000.csv", header, rows))
    assert tr.info.format == "interaction"
    assert sorted(tr.info.id_labels.values()) == ["P3", "P4"]
    assert tr.length_m[0] == 1.0 and tr.width_m[0] == 0.8
    assert tr.t_s[0] == pytest.approx(0.1)


def test_in_memory_mapping_and_table() -> None:
    cols = {
        "vehicle_id": [1, 1, 2, 2],
        "frame": [0, 1, 0, 1],
        "x_m": [0.0, 1.0, 0.0, 1.0],
        "y_m": [0.0, 0.0, 4.0, 4.0],
    }
    a = read_trajectories(cols, frame_rate_hz=10)
    b = read_trajectories(pa.table(cols), frame_rate_hz=10)
    assert a.num_rows == b.num_rows == 4
    assert np.array_equal(a.x_m, b.x_m)


def test_archive_and_folder(tmp_path: Path) -> None:
    folder = tmp_path / "tracks"
    folder.mkdir()
    rows = generic_rows()
    write_csv(folder / "a.csv", GENERIC_HEADER, [r for r in rows if r.startswith("1,")])
    write_csv(folder / "b.csv", GENERIC_HEADER, [r for r in rows if r.startswith("2,")])
    tar = tmp_path / "tracks.tar.gz"
    with tarfile.open(tar, "w:gz") as tf:
        for p in sorted(folder.iterdir()):
            tf.add(p, arcname=f"tracks/{p.name}")
    a, b = read_trajectories(folder), read_trajectories(tar)
    assert a.num_rows == b.num_rows == 8
    assert np.array_equal(a.x_m, b.x_m)


def test_parquet_with_dictionary_strings(tmp_path: Path) -> None:
    table = pa.table(
        {
            "vehicle_id": pa.array(["11", "11", "12", "12"]).dictionary_encode(),
            "frame": [0, 1, 0, 1],
            "x_m": [0.0, 1.0, 5.0, 6.0],
            "y_m": [0.0, 0.0, 0.0, 0.0],
            "lane_id": pa.array(["1", "1", "2", "2"]).dictionary_encode(),
        }
    )
    pq.write_table(table, tmp_path / "t.parquet")
    tr = read_trajectories(tmp_path / "t.parquet", frame_rate_hz=10)
    assert sorted(set(tr.vehicle_id.tolist())) == [11, 12]
    assert sorted(set(tr.lane_id.tolist())) == [1, 2]


def test_committed_ngsim_cuts_read() -> None:
    us = read_trajectories(DATA / "ngsim_us101_cut.tar.gz")
    assert us.info.format == "ngsim" and us.info.units == "m"
    assert us.info.num_vehicles == 24 and us.info.lane_source == "none"
    i80 = read_trajectories(DATA / "ngsim_i80_pairs_cut.parquet")
    assert i80.info.format == "ngsim" and i80.info.units == "m"
    assert i80.info.lane_source == "data" and i80.info.num_vehicles == 10
    assert 4.0 < float(np.median(i80.length_m)) < 5.5


def test_commonroad_xml_reads_with_lanelets() -> None:
    """The lanes still come from the lanelets, but as a lane map: the reader no longer joins
    lanelets chained by successors into one lane id (that merged the crossing approaches of
    an intersection into one lane), so its rows carry lane -1 and ``Prepared.lane_map``
    carries the lanelet network, matched along each vehicle's path when scored."""
    pytest.importorskip("commonroad")
    from socialrow.metrics.readers.commonroad import read_commonroad

    tr = read_trajectories(DATA / "USA_US101-3_3_T-1.xml")
    assert tr.info.format == "commonroad" and tr.info.detected
    assert tr.info.dt_s == pytest.approx(0.1)
    assert tr.info.num_vehicles == 12
    assert 3.0 < float(np.median(tr.length_m)) < 6.0
    prepared = read_commonroad(str(DATA / "USA_US101-3_3_T-1.xml"))
    assert (prepared.lane_id == -1).all()
    lanes = prepared.lane_map
    assert lanes is not None and lanes.num_lanes == 12
    assert any(lanes.successors) and (lanes.left >= 0).any()
    assert prepared.agent_type is not None and (prepared.agent_type == 0).all()  # cars


def test_commonroad_without_package_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def fake_import(name: str, *args: object, **kwargs: object) -> object:
        if name.startswith("commonroad"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(TrajectoryError, match=r"socialrow\[commonroad\]"):
        read_trajectories(DATA / "USA_US101-3_3_T-1.xml")


# ---------------------------------------------------------------------- bad input


def one_line(exc: pytest.ExceptionInfo[TrajectoryError]) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_missing_columns_say_which_and_what_exists(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "bad.csv", "vehicle_id,frame,x,y_m", ["1,0,0,0"])
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(path, format="generic")
    msg = one_line(exc)
    assert "bad.csv" in msg and "x_m" in msg and "the file has: vehicle_id, frame, x, y_m" in msg
    assert exc.value.file.endswith("bad.csv")


def test_misnamed_column_suggests(tmp_path: Path) -> None:
    path = write_csv(
        tmp_path / "h.csv", "id,frame,x,y,width,hieght,xVelocity,yVelocity", ["1,1,0,0,4,2,1,0"]
    )
    with pytest.raises(TrajectoryError, match=r"did you mean 'hieght'"):
        read_trajectories(path, format="highd")


@pytest.mark.parametrize(
    ("value", "column", "expect"),
    [
        ("abc", "x_m", "'abc' is not a number"),
        ("", "y_m", "is empty"),
        ("nan", "x_m", "is empty"),  # pyarrow reads NaN text as null
        ("inf", "y_m", "inf"),
        ("0", "length_m", "positive size"),
        ("-1.5", "width_m", "positive size"),
    ],
)
def test_bad_values_name_column_and_row(
    tmp_path: Path, value: str, column: str, expect: str
) -> None:
    rows = [r.split(",") for r in generic_rows()]
    idx = GENERIC_HEADER.split(",").index(column)
    rows[4][idx] = value  # data row 5
    path = write_csv(tmp_path / "v.csv", GENERIC_HEADER, [",".join(r) for r in rows])
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(path)
    msg = one_line(exc)
    assert f"column {column!r}" in msg and "row 5" in msg and expect in msg
    assert exc.value.row == 5 and exc.value.column == column


def test_bad_value_in_parquet_string_column(tmp_path: Path) -> None:
    table = pa.table(
        {"vehicle_id": [1, 1], "frame": [0, 1], "x_m": ["0.0", "zz"], "y_m": [0.0, 0.0]}
    )
    pq.write_table(table, tmp_path / "s.parquet")
    with pytest.raises(TrajectoryError, match=r"column 'x_m', row 2: 'zz' is not a number"):
        read_trajectories(tmp_path / "s.parquet", frame_rate_hz=10)


def test_duplicate_vehicle_frame_refused(tmp_path: Path) -> None:
    rows = generic_rows()
    rows.append(rows[2])  # vehicle 1, frame 1 again
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(write_csv(tmp_path / "d.csv", GENERIC_HEADER, rows))
    msg = one_line(exc)
    assert "duplicate row" in msg and "vehicle 1" in msg and "rows 3 and 9" in msg
    assert "column 'frame'" in msg


def test_time_going_backwards_refused(tmp_path: Path) -> None:
    rows = [r.split(",") for r in generic_rows()]
    rows[4][2] = "0.05"  # vehicle 1 frame 2 earlier than frame 1 (0.1 s)
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(
            write_csv(tmp_path / "b.csv", GENERIC_HEADER, [",".join(r) for r in rows])
        )
    msg = one_line(exc)
    assert "time goes backwards for vehicle 1" in msg and "column 't_s', row 5" in msg


def by_vehicle(rows: list[str]) -> list[str]:
    """``rows`` reordered by (vehicle, frame), as highD and NGSIM files come."""
    return sorted(rows, key=lambda r: (int(r.split(",")[0]), int(r.split(",")[1])))


def test_time_going_backwards_refused_in_vehicle_sorted_file(tmp_path: Path) -> None:
    # Rows already in (vehicle, frame) order take the reader's no-sort path; the error must
    # still name the file's row: vehicle 1's frames are rows 1-4, frame 2 is row 3.
    rows = [r.split(",") for r in by_vehicle(generic_rows())]
    rows[2][2] = "0.05"
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(
            write_csv(tmp_path / "b.csv", GENERIC_HEADER, [",".join(r) for r in rows])
        )
    msg = one_line(exc)
    assert "time goes backwards for vehicle 1" in msg and "column 't_s', row 3" in msg


def test_duplicate_row_refused_in_vehicle_sorted_file(tmp_path: Path) -> None:
    rows = by_vehicle(generic_rows())
    rows.insert(2, rows[1])  # vehicle 1, frame 1 twice, next to each other
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(write_csv(tmp_path / "d.csv", GENERIC_HEADER, rows))
    assert "duplicate row: vehicle 1 has two rows for frame 1 (rows 2 and 3)" in one_line(exc)


def test_vehicle_sorted_frame_sorted_and_shuffled_files_read_alike(tmp_path: Path) -> None:
    rows = generic_rows(n_frames=6, vehicles=(3, 1, 7))
    rng = np.random.default_rng(1)
    variants = [rows, by_vehicle(rows), [rows[i] for i in rng.permutation(len(rows))]]
    read = [
        read_trajectories(write_csv(tmp_path / f"{k}.csv", GENERIC_HEADER, v))
        for k, v in enumerate(variants)
    ]
    for other in read[1:]:
        for c in CANONICAL_COLUMNS:
            assert np.array_equal(getattr(read[0], c), getattr(other, c)), c
    # the note says the rows were sorted only where they were not in vehicle order
    assert not any("rows sorted" in n for n in read[1].info.notes)
    assert any("rows sorted" in n for n in read[0].info.notes)


def test_unsorted_rows_are_sorted_not_refused(tmp_path: Path) -> None:
    rows = generic_rows()
    rng = np.random.default_rng(0)
    shuffled = [rows[i] for i in rng.permutation(len(rows))]
    a = read_trajectories(write_csv(tmp_path / "a.csv", GENERIC_HEADER, rows))
    b = read_trajectories(write_csv(tmp_path / "b.csv", GENERIC_HEADER, shuffled))
    for c in CANONICAL_COLUMNS:
        assert np.array_equal(getattr(a, c), getattr(b, c))


def test_single_frame_vehicle_is_kept_with_warning(tmp_path: Path) -> None:
    rows = [*generic_rows(), "9,2,0.2,500,0,12.0,4.5,1.8"]
    tr = read_trajectories(write_csv(tmp_path / "s.csv", GENERIC_HEADER, rows))
    assert 9 in tr.vehicle_id
    assert any("single frame" in w for w in tr.info.warnings)


def test_non_integer_frame_refused(tmp_path: Path) -> None:
    rows = [r.split(",") for r in generic_rows()]
    rows[1][1] = "0.5"
    with pytest.raises(
        TrajectoryError, match=r"column 'frame', row 2: frame 0.5 is not an integer"
    ):
        read_trajectories(
            write_csv(tmp_path / "f.csv", GENERIC_HEADER, [",".join(r) for r in rows])
        )


def test_empty_file_and_header_only(tmp_path: Path) -> None:
    (tmp_path / "empty.csv").write_bytes(b"")
    with pytest.raises(TrajectoryError, match=r"empty\.csv: the file is empty"):
        read_trajectories(tmp_path / "empty.csv")
    with pytest.raises(TrajectoryError, match="no data rows"):
        read_trajectories(write_csv(tmp_path / "h.csv", GENERIC_HEADER, []))


def test_unknown_format_and_missing_file(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "g.csv", GENERIC_HEADER, generic_rows())
    with pytest.raises(TrajectoryError, match="unknown format 'argo'; choose one of auto"):
        read_trajectories(path, format="argo")
    with pytest.raises(TrajectoryError, match="no such file"):
        read_trajectories(tmp_path / "nope.csv")
    with pytest.raises(TrajectoryError, match="unknown units"):
        read_trajectories(path, units="yards")


@pytest.mark.parametrize(
    ("name", "content", "expect"),
    [
        ("blob.bin", bytes(range(256)) * 4, "binary data"),
        ("notes.txt", b"just some words\nand more\n", "text without a header"),
        ("fake.parquet", b"not parquet at all", "not a Parquet file"),
        ("map.osm", b"<?xml version='1.0'?><osm><node id='1'/></osm>", "root is <osm>"),
        ("broken.xml", b"<commonRoad><unclosed>", "malformed XML"),
        ("data.json", b'{"a": 1}', "not a trajectory table"),
    ],
)
def test_not_a_table(tmp_path: Path, name: str, content: bytes, expect: str) -> None:
    (tmp_path / name).write_bytes(content)
    with pytest.raises(TrajectoryError) as exc:
        read_trajectories(tmp_path / name)
    assert expect in one_line(exc) and name in str(exc.value)


def test_format_mismatch_names_missing_columns(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "g.csv", GENERIC_HEADER, generic_rows())
    with pytest.raises(TrajectoryError, match=r"missing column\(s\) id.*for format 'highd'"):
        read_trajectories(path, format="highd")


def test_archive_without_tables(tmp_path: Path) -> None:
    tar = tmp_path / "x.tar.gz"
    with tarfile.open(tar, "w:gz") as tf:
        data = b"hello"
        info = tarfile.TarInfo("readme.md")
        info.size = len(data)
        tf.addfile(info, io.BytesIO(data))
    with pytest.raises(TrajectoryError, match="holds no CSV or Parquet"):
        read_trajectories(tar)


def test_bad_row_inside_an_archive_names_the_member(tmp_path: Path) -> None:
    tar = tmp_path / "x.tar.gz"
    body = (GENERIC_HEADER + "\n" + "\n".join(generic_rows()) + "\n1,9,0.9,abc,0,1,4,2\n").encode()
    with tarfile.open(tar, "w:gz") as tf:
        info = tarfile.TarInfo("inner/v.csv")
        info.size = len(body)
        tf.addfile(info, io.BytesIO(body))
    with pytest.raises(TrajectoryError, match=r"x.tar.gz:inner/v.csv, column 'x_m', row 9"):
        read_trajectories(tar)


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
def test_shared_non_trajectory_files_are_refused_cleanly() -> None:
    for path in (
        SHARED
        / "interaction-intersection"
        / "I_5_INTERACTION_USA__DR_USA_Intersection_EP0.tactics2d.osm",
        SHARED / "commonroad-ngsim" / "LICENSE.commonroad-io.txt",
    ):
        if path.exists():
            with pytest.raises(TrajectoryError, match="not a"):
                read_trajectories(path)


@pytest.mark.parametrize(
    "text",
    ["a,b\nc,d\n", "a,b\r\nc,d\r\n", "a,b\rc,d\r", "a,b", "\ufeffa;b\n1;2", "\na,b\n", "a\x0bb\nc"],
)
def test_first_line_is_the_first_of_all_lines(tmp_path: Path, text: str) -> None:
    """The header is cut at the first newline before splitting: the same line as splitting
    the whole 64 KiB read (any line break before that newline still ends it)."""
    from socialrow.metrics.readers.sources import TableMember

    path = tmp_path / "h.csv"
    path.write_bytes(text.encode())
    expected = text.lstrip("\ufeff").splitlines()[0]
    assert TableMember(str(path), "csv", path=str(path)).header_line == expected
    assert TableMember("m", "csv", data=text.encode()).header_line == expected


def _ngsim_lengths(tmp_path: Path, lengths: list[float], upper: bool) -> Path:
    """An NGSIM-style file without unit hints in its names (upper-case names: NGSIM's own
    feet; lower-case: a re-export in metres), one vehicle per length."""
    header = (
        "Vehicle_ID,Frame_ID,Global_Time,Local_X,Local_Y,v_Length,v_Width,v_Vel"
        if upper
        else "Vehicle_ID,Frame_ID,Global_Time,local_x,local_y,v_length,v_width,v_vel"
    )
    rows = [
        f"{v},{f},{1000 + 100 * f},{3.0 * v},{10.0 * f},{length},2.0,10.0"
        for v, length in enumerate(lengths, start=1)
        for f in range(3)
    ]
    return write_csv(tmp_path / f"n{upper}.csv", header, rows)


def test_unit_guess_from_the_median_vehicle_length(tmp_path: Path) -> None:
    # metres by the names, but the median length is a car's length in feet
    tr = read_trajectories(_ngsim_lengths(tmp_path, [15.0, 16.0, 4.5], upper=False))
    assert tr.info.units == "ft"
    assert any("median vehicle length 15.0 looks like feet" in w for w in tr.info.warnings)
    # feet by the names, but the median length (under 3) can only be metres
    tr = read_trajectories(_ngsim_lengths(tmp_path, [2.5, 2.0, 12.0], upper=True))
    assert tr.info.units == "m"
    assert any("median vehicle length 2.5 looks like metres" in w for w in tr.info.warnings)
    # one long truck among cars (the longest past the threshold, the median not): no change
    tr = read_trajectories(_ngsim_lengths(tmp_path, [4.5, 4.0, 18.0], upper=False))
    assert tr.info.units == "m" and not any("median" in w for w in tr.info.warnings)


def test_explicit_units_warn_on_implausible_median_length(tmp_path: Path) -> None:
    path = _ngsim_lengths(tmp_path, [40.0, 45.0, 4.5], upper=False)
    tr = read_trajectories(path, units="m")
    assert tr.info.units == "m"
    assert any("median vehicle length is 40.0 m" in w for w in tr.info.warnings)
    # in feet the same numbers are 12-14 m buses: plausible
    tr = read_trajectories(path, units="ft")
    assert not any("median vehicle length" in w for w in tr.info.warnings)
    # a long vehicle among cars keeps the median plausible
    tr = read_trajectories(_ngsim_lengths(tmp_path, [4.5, 4.0, 30.0], upper=False), units="m")
    assert not any("median vehicle length" in w for w in tr.info.warnings)


def test_given_headings_wrapped_into_minus_pi_pi(tmp_path: Path) -> None:
    # headings inside [-π, π] are kept as given, bit for bit; others are the same direction
    given = [0.5, 3 * np.pi / 2, -7.0, np.pi, -np.pi, 2 * np.pi + 0.25, -1e-300, 1.0 - 1e-16]
    rows = [
        f"{v},{f},{0.1 * f:.1f},{10.0 * f},{3.7 * v},{h!r},10.0,4.5,1.8"
        for f in range(2)
        for v, h in enumerate(given, start=1)
    ]
    header = "vehicle_id,frame,t_s,x_m,y_m,heading_rad,speed_mps,length_m,width_m"
    tr = read_trajectories(write_csv(tmp_path / "h.csv", header, rows))
    got = tr.heading_rad[tr.frame == 0][np.argsort(tr.vehicle_id[tr.frame == 0])]
    g = np.asarray(given)
    inside = np.abs(g) <= np.pi
    assert got[inside].tobytes() == g[inside].tobytes()
    assert (np.abs(got) <= np.pi).all()
    assert np.allclose(np.cos(got), np.cos(g)) and np.allclose(np.sin(got), np.sin(g))
