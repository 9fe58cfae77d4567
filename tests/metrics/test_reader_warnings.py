"""Readers warn whenever they fall back to a default the file should have given.

Every fallback (frame rate, units, sizes, headings and speeds from motion, lanes) gives exactly
one warning line per file that says what was missing, what was assumed and how to give the
real value; a file that gives the value gives no warning; the warnings reach the scores'
``info`` and the CLI's stderr, and change no number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest

from socialrow.metrics.readers import CANONICAL_COLUMNS, TrajectoryError, read_trajectories
from socialrow.metrics.scoring import score_files, score_trajectories


def write_csv(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def only(warnings: tuple[str, ...], text: str) -> str:
    """The one warning containing ``text`` (fails on none or several)."""
    hits = [w for w in warnings if text in w]
    assert len(hits) == 1, (text, warnings)
    assert "\n" not in hits[0]
    return hits[0]


def none_about(warnings: tuple[str, ...], *texts: str) -> None:
    assert not [w for w in warnings if any(t in w for t in texts)], warnings


# ---------------------------------------------------------------------- highD frame rate

HIGHD_HEADER = "frame,id,x,y,width,height,xVelocity,yVelocity,laneId"


def highd_tracks(path: Path, frames: int = 30) -> Path:
    """Three vehicles, 40 frames each, in their own lanes, sorted as highD's files are."""
    rows = [
        f"{f},{v},{20.0 * v + 1.2 * f},{4.0 * v},4.0,2.0,30.0,0.0,{v}"
        for v in (1, 2, 3)
        for f in range(1, frames + 1)
    ]
    return write_csv(path, HIGHD_HEADER, rows)


def test_highd_with_its_recording_meta_uses_its_frame_rate_without_warning(
    tmp_path: Path,
) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    (tmp_path / "01_recordingMeta.csv").write_text(
        "id,frameRate,locationId,speedLimit\n1,20,2,33.33\n"
    )
    sc = score_trajectories(tracks)
    assert sc.info.warnings == ()
    assert sc.info.dt_s == pytest.approx(1 / 20)
    tr = read_trajectories(tracks)
    assert tr.info.warnings == ()
    assert np.allclose(tr.t_s, tr.frame / 20.0)
    # the scores follow the 20 Hz: 30 frames last 1.5 s; 1.2 m per frame make 24 m/s of motion
    v = sc.vehicles.to_pylist()
    assert all(r["duration_s"] == pytest.approx(30 / 20) for r in v)
    assert all(r["last_t_s"] - r["first_t_s"] == pytest.approx(29 / 20) for r in v)


def test_highd_frame_rate_hz_given_needs_no_meta(tmp_path: Path) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    tr = read_trajectories(tracks, frame_rate_hz=30)
    assert tr.info.warnings == () and tr.info.dt_s == pytest.approx(1 / 30)
    # given, it wins over the meta file; still no warning
    (tmp_path / "01_recordingMeta.csv").write_text("garbage\x00\x01")
    tr = read_trajectories(tracks, frame_rate_hz=30)
    assert tr.info.warnings == () and tr.info.dt_s == pytest.approx(1 / 30)


def test_highd_without_recording_meta_warns_25_hz(tmp_path: Path) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    tr = read_trajectories(tracks)
    assert tr.info.dt_s == pytest.approx(1 / 25)
    w = only(tr.info.warnings, "frame rate")
    assert str(tmp_path / "01_recordingMeta.csv") in w and "beside the tracks file" in w
    assert "frame rate assumed 25 Hz" in w and "frame_rate_hz=" in w
    assert len(tr.info.warnings) == 1
    sc = score_trajectories(tracks)
    assert sc.info.warnings == tr.info.warnings
    assert all(r["duration_s"] == pytest.approx(30 / 25) for r in sc.vehicles.to_pylist())


@pytest.mark.parametrize(
    ("content", "expect"),
    [
        (b"\x00\x01\x02garbage\xff\xfe", "unreadable ("),
        (b"\xff\xfe\xfa,\x00", "unreadable ("),
        (b"", "unreadable (no header line)"),
        (b"id,frameRate\n", "unreadable (no data row)"),
        (b"id,locationId\n1,2\n", "has no frameRate column"),
        (b"id,frameRate\n1,fast\n", "frameRate 'fast' is not a positive number"),
        (b"id,frameRate\n1,0\n", "frameRate '0' is not a positive number"),
        (b"id,frameRate\n1,-25\n", "frameRate '-25' is not a positive number"),
        (b"id,frameRate\n1,nan\n", "frameRate 'nan' is not a positive number"),
        (b"id,frameRate\n1\n", "frameRate None is not a positive number"),
    ],
)
def test_highd_bad_recording_meta_warns_and_falls_back(
    tmp_path: Path, content: bytes, expect: str
) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    meta = tmp_path / "01_recordingMeta.csv"
    meta.write_bytes(content)
    tr = read_trajectories(tracks)
    assert tr.info.dt_s == pytest.approx(1 / 25)
    assert np.isfinite(tr.t_s).all()
    w = only(tr.info.warnings, "frame rate assumed 25 Hz")
    assert w.startswith(f"{meta} ") and expect in w
    assert "give frameRate in 01_recordingMeta.csv or pass frame_rate_hz=" in w


def test_highd_meta_column_names_are_matched_like_the_tracks(tmp_path: Path) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    (tmp_path / "01_recordingMeta.csv").write_text("\ufeffid, FrameRate \n1, 50 \n")
    tr = read_trajectories(tracks)
    assert tr.info.warnings == () and tr.info.dt_s == pytest.approx(1 / 50)


def test_highd_not_named_tracks_or_in_memory_warns(tmp_path: Path) -> None:
    tracks = highd_tracks(tmp_path / "recording.csv")
    (tmp_path / "recording_recordingMeta.csv").write_text("id,frameRate\n1,20\n")
    w = only(read_trajectories(tracks).info.warnings, "frame rate assumed 25 Hz")
    assert "recording.csv is not a file named NN_tracks.csv" in w and "frame_rate_hz=" in w
    table = pacsv.read_csv(tracks)
    pq.write_table(table, tmp_path / "01_tracks.parquet")
    for source in (table, tmp_path / "01_tracks.parquet"):
        tr = read_trajectories(source)
        assert tr.info.dt_s == pytest.approx(1 / 25)
        only(tr.info.warnings, "frame rate assumed 25 Hz")
        assert read_trajectories(source, frame_rate_hz=25).info.warnings == ()


def test_highd_without_lane_ids_warns(tmp_path: Path) -> None:
    rows = [f"{f},1,{1.2 * f},4.0,4.0,2.0,30.0,0.0" for f in range(1, 11)]
    path = write_csv(tmp_path / "01_tracks.csv", HIGHD_HEADER.rsplit(",", 1)[0], rows)
    w = only(read_trajectories(path, frame_rate_hz=25).info.warnings, "lane")
    assert w.startswith("no laneId column") and "clusters" in w and "give laneId" in w


# ---------------------------------------------------------------------- generic tables

FULL_HEADER = "vehicle_id,frame,t_s,x_m,y_m,heading_rad,speed_mps,length_m,width_m,lane_id"


def generic_file(
    path: Path,
    drop: tuple[str, ...] = (),
    vehicles: tuple[int, ...] = (1, 2, 3),
    frames: int = 20,
    length: float = 4.5,
    width: float = 1.8,
) -> Path:
    """Vehicles driving along +x in lanes 3.7 m apart at 10 m/s, 10 Hz; ``drop`` leaves
    columns out."""
    header = FULL_HEADER.split(",")
    rows = []
    for v in vehicles:
        for f in range(frames):
            values = {
                "vehicle_id": v,
                "frame": f,
                "t_s": f"{0.1 * f:.1f}",
                "x_m": 15.0 * v + 1.0 * f,
                "y_m": 3.7 * (v % 2),
                "heading_rad": 0.0,
                "speed_mps": 10.0,
                "length_m": length,
                "width_m": width,
                "lane_id": v % 2,
            }
            rows.append(",".join(str(values[c]) for c in header if c not in drop))
    return write_csv(path, ",".join(c for c in header if c not in drop), rows)


def test_generic_file_giving_everything_has_no_warning(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "full.csv")
    assert read_trajectories(path).info.warnings == ()
    assert score_trajectories(path).info.warnings == ()


def test_generic_without_sizes_warns_once_with_the_default_sizes(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "g.csv", drop=("length_m", "width_m"))
    tr = read_trajectories(path)
    w = only(tr.info.warnings, "size")
    assert w.startswith("no length_m/width_m columns: vehicle sizes assumed 5 m x 2 m")
    assert "give length_m and width_m" in w and "default_length_m=/default_width_m=" in w
    assert len(tr.info.warnings) == 1
    assert (tr.length_m == 5.0).all() and (tr.width_m == 2.0).all()
    # other defaults are named as used
    tr = read_trajectories(path, default_length_m=4.2, default_width_m=1.7)
    assert "vehicle sizes assumed 4.2 m x 1.7 m" in only(tr.info.warnings, "size")


@pytest.mark.parametrize(
    ("drop", "expect"),
    [
        (
            "width_m",
            "no width_m column: vehicle widths assumed 2 m; give width_m, or pass "
            "default_width_m= to assume other widths",
        ),
        (
            "length_m",
            "no length_m column: vehicle lengths assumed 5 m; give length_m, or pass "
            "default_length_m= to assume other lengths",
        ),
    ],
)
def test_generic_one_size_missing_names_it(tmp_path: Path, drop: str, expect: str) -> None:
    tr = read_trajectories(generic_file(tmp_path / "g.csv", drop=(drop,)))
    assert tr.info.warnings == (expect,)


def test_assumed_sizes_score_like_given_ones(tmp_path: Path) -> None:
    """The warning changes nothing: the sizes assumed score bit for bit like the same sizes
    given in the file."""
    missing = score_trajectories(generic_file(tmp_path / "a.csv", drop=("length_m", "width_m")))
    given = score_trajectories(generic_file(tmp_path / "b.csv", length=5.0, width=2.0))
    assert missing.info.warnings and not given.info.warnings
    assert missing.vehicles.equals(given.vehicles)
    assert missing.event_table.equals(given.event_table)


def test_generic_without_time_warns_10_hz_and_frame_rate_hz_silences(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "g.csv", drop=("t_s",))
    tr = read_trajectories(path)
    w = only(tr.info.warnings, "frame rate")
    assert (
        w
        == "no t_s column: frame rate assumed 10 Hz; give t_s or pass frame_rate_hz= (--frame-rate)"
    )
    assert tr.info.dt_s == pytest.approx(0.1) and len(tr.info.warnings) == 1
    tr = read_trajectories(path, frame_rate_hz=20)
    assert tr.info.warnings == () and tr.info.dt_s == pytest.approx(0.05)
    assert np.allclose(tr.t_s, tr.frame / 20.0)


def test_generic_headings_and_speeds_from_motion_warn(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "g.csv", drop=("heading_rad", "speed_mps"))
    tr = read_trajectories(path)
    h = only(tr.info.warnings, "heading")
    assert h.startswith("no heading_rad or vx_mps/vy_mps columns: headings derived from the")
    assert "central difference over 1 s" in h and "give heading_rad" in h
    s = only(tr.info.warnings, "speed")
    assert s.startswith("no speed_mps or vx_mps/vy_mps columns: speeds derived from the motion")
    assert len(tr.info.warnings) == 2
    assert np.allclose(tr.speed_mps, 10.0) and np.allclose(tr.heading_rad, 0.0)
    # a velocity vector gives both: no warning
    rows = path.read_text().splitlines()
    vel = [rows[0] + ",vx_mps,vy_mps", *(r + ",10.0,0.0" for r in rows[1:])]
    tr = read_trajectories(write_csv(tmp_path / "v.csv", vel[0], vel[1:]))
    assert tr.info.warnings == ()


def test_generic_without_lanes_warns_and_scores_clustered(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "g.csv", drop=("lane_id",))
    sc = score_trajectories(path)
    w = only(sc.info.warnings, "lane")
    assert w == (
        "no lane_id column: lane ids unknown (-1), so scoring clusters the lateral positions "
        "into lanes; give lane_id"
    )
    assert sc.lane_source == "clustered" and len(sc.info.warnings) == 1


def test_unmeasurable_frame_period_warns(tmp_path: Path) -> None:
    # times but no frames, and every vehicle seen once: the times cannot tell the period
    rows = [f"{v},{0.5 * v:.1f},{10.0 * v},0.0,0.0,10.0,4.5,1.8,0" for v in range(1, 4)]
    header = "vehicle_id,t_s,x_m,y_m,heading_rad,speed_mps,length_m,width_m,lane_id"
    path = write_csv(tmp_path / "s.csv", header, rows)
    tr = read_trajectories(path)
    w = only(tr.info.warnings, "frame period")
    assert "assumed 0.1 s (10 Hz)" in w and "frame_rate_hz=" in w
    tr = read_trajectories(path, frame_rate_hz=4)
    none_about(tr.info.warnings, "frame period")
    assert tr.info.dt_s == pytest.approx(0.25)


def test_one_warning_per_file_not_per_row_or_table(tmp_path: Path) -> None:
    folder = tmp_path / "tracks"
    folder.mkdir()
    drop = ("length_m", "width_m", "t_s", "lane_id")
    for k in range(3):
        generic_file(folder / f"{k}.csv", drop=drop, vehicles=(10 * k + 1, 10 * k + 2))
    big = generic_file(tmp_path / "big.csv", drop=drop, vehicles=tuple(range(1, 40)), frames=60)
    for source in (folder, big):
        warnings = read_trajectories(source).info.warnings
        assert len(warnings) == 3, warnings
        only(warnings, "sizes assumed")
        only(warnings, "frame rate assumed")
        only(warnings, "lane ids unknown")


def test_sizes_present_in_later_tables_only_is_an_error(tmp_path: Path) -> None:
    folder = tmp_path / "tracks"
    folder.mkdir()
    generic_file(folder / "a.csv", drop=("length_m",), vehicles=(1,))
    generic_file(folder / "b.csv", vehicles=(2,))
    with pytest.raises(TrajectoryError, match=r"a\.csv: missing column\(s\) length_m that other"):
        read_trajectories(folder)


def test_an_empty_size_cell_is_an_error_not_a_default(tmp_path: Path) -> None:
    path = generic_file(tmp_path / "g.csv")
    lines = path.read_text().splitlines()
    cells = lines[3].split(",")
    cells[FULL_HEADER.split(",").index("width_m")] = ""
    lines[3] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TrajectoryError, match=r"column 'width_m', row 3: value is empty"):
        read_trajectories(path)


# ---------------------------------------------------------------------- NGSIM, INTERACTION


def ngsim_file(path: Path, header: str, with_time: bool = True, feet: bool = False) -> Path:
    scale = 1 / 0.3048 if feet else 1.0
    rows = []
    for v in (1, 2):
        for f in range(20):
            cells = [str(v), str(f)]
            if with_time:
                cells.append(str(1_000_000 + 100 * f))
            cells += [f"{3.7 * v * scale:.4f}", f"{(20.0 * v + f) * scale:.4f}"]
            n_rest = len(header.split(",")) - len(cells)
            rest = [f"{4.5 * scale:.4f}", f"{1.8 * scale:.4f}", f"{10.0 * scale:.4f}", str(v)]
            rows.append(",".join(cells + rest[:n_rest]))
    return write_csv(path, header, rows)


def test_ngsim_giving_everything_has_no_warning(tmp_path: Path) -> None:
    header = "Vehicle_ID,Frame_ID,Global_Time,Local_X,Local_Y,v_Length,v_Width,v_Vel,Lane_ID"
    tr = read_trajectories(ngsim_file(tmp_path / "n.csv", header, feet=True))
    assert tr.info.units == "ft" and tr.info.warnings == ()
    assert tr.info.dt_s == pytest.approx(0.1)
    assert np.allclose(tr.length_m, 4.5) and np.allclose(tr.speed_mps, 10.0)


def test_ngsim_without_global_time_warns_10_hz(tmp_path: Path) -> None:
    header = "Vehicle_ID,Frame_ID,Local_X,Local_Y,v_Length,v_Width,v_Vel,Lane_ID"
    path = ngsim_file(tmp_path / "n.csv", header, with_time=False, feet=True)
    tr = read_trajectories(path)
    assert tr.info.warnings == (
        "no Global_Time column: frame rate assumed 10 Hz; give Global_Time or pass "
        "frame_rate_hz= (--frame-rate)",
    )
    assert read_trajectories(path, frame_rate_hz=10).info.warnings == ()


def test_ngsim_units_from_the_names_case_without_lengths_warn(tmp_path: Path) -> None:
    upper = ngsim_file(
        tmp_path / "u.csv", "Vehicle_ID,Frame_ID,Global_Time,Local_X,Local_Y", feet=True
    )
    tr = read_trajectories(upper)
    assert tr.info.units == "ft"
    w = only(tr.info.warnings, "unit")
    assert "feet assumed from the upper case of 'Local_X'" in w and "--units m|ft" in w
    none_about(read_trajectories(upper, units="ft").info.warnings, "unit")
    lower = ngsim_file(tmp_path / "l.csv", "vehicle_id,frame_id,global_time,local_x,local_y")
    w = only(read_trajectories(lower).info.warnings, "unit")
    assert "metres assumed from the lower case of 'local_x'" in w
    # a unit in the names gives it
    named = ngsim_file(tmp_path / "m.csv", "Vehicle_ID,Frame_ID,Global_Time,Local_X(m),Local_Y(m)")
    tr = read_trajectories(named)
    assert tr.info.units == "m"
    none_about(tr.info.warnings, "unit")


def test_unit_flip_warning_says_how_to_choose(tmp_path: Path) -> None:
    # lower-case names say metres, the lengths (4.5 m in feet) say feet
    header = "vehicle_id,frame_id,global_time,local_x,local_y,v_length,v_width,v_vel,lane_id"
    tr = read_trajectories(ngsim_file(tmp_path / "n.csv", header, feet=True))
    assert tr.info.units == "ft"
    w = only(tr.info.warnings, "median vehicle length")
    assert "looks like feet" in w and "read as feet" in w and "--units m|ft" in w
    assert len(tr.info.warnings) == 1


def test_interaction_fallbacks(tmp_path: Path) -> None:
    header = "track_id,frame_id,agent_type,x,y"
    rows = [
        f"{k},{f},{'car' if k == 1 else 'pedestrian/bicycle'},{k + 1.0 * f},{3.0 * k}"
        for k in (1, 2)
        for f in range(1, 12)
    ]
    tr = read_trajectories(write_csv(tmp_path / "i.csv", header, rows))
    only(tr.info.warnings, "no timestamp_ms column: frame rate assumed 10 Hz")
    w = only(tr.info.warnings, "sizes")
    assert "vehicle sizes assumed 5 m x 2 m (1 m x 0.8 m for pedestrians and bicycles)" in w
    only(tr.info.warnings, "no psi_rad or vx/vy columns: headings derived")
    only(tr.info.warnings, "no vx/vy columns: speeds derived")
    assert len(tr.info.warnings) == 4
    full = "track_id,frame_id,timestamp_ms,agent_type,x,y,vx,vy,psi_rad,length,width"
    rows = [
        f"{k},{f},{100 * f},car,{k + 1.0 * f},{3.0 * k},10.0,0.0,0.0,4.5,1.8"
        for k in (1, 2)
        for f in range(1, 12)
    ]
    assert read_trajectories(write_csv(tmp_path / "f.csv", full, rows)).info.warnings == ()


# ---------------------------------------------------------------------- scores and the CLI


def test_warnings_reach_score_files_and_change_no_number(tmp_path: Path) -> None:
    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    (warned,) = score_files([tracks])
    (given,) = score_files([tracks], frame_rate_hz=25)
    only(warned.info.warnings, "frame rate assumed 25 Hz")
    assert given.info.warnings == ()
    assert warned.vehicles.equals(given.vehicles)
    assert warned.event_table.equals(given.event_table)
    a, b = read_trajectories(tracks), read_trajectories(tracks, frame_rate_hz=25)
    for c in CANONICAL_COLUMNS:
        assert getattr(a, c).tobytes() == getattr(b, c).tobytes(), c


def test_cli_score_prints_each_warning_on_stderr_and_exits_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from socialrow.cli import main

    monkeypatch.chdir(tmp_path)  # short relative paths: rich may wrap, but never at a word
    tracks = highd_tracks(Path("01_tracks.csv"))
    meta = Path("01_recordingMeta.csv")
    meta.write_bytes(b"id,frameRate\n1,\xff\xfe25\n")
    (warning,) = read_trajectories(tracks).info.warnings
    assert warning.startswith("01_recordingMeta.csv unreadable (")
    assert main(["score", str(tracks)]) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert f"warning: 01_tracks.csv: {warning}" in err
    assert err.count("warning:") == 1
    # a file giving everything: no warning at all
    meta.write_text("id,frameRate\n1,25\n")
    assert main(["score", str(tracks)]) == 0
    assert "warning" not in capsys.readouterr().err


def test_cli_score_warning_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from socialrow.cli import main

    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    (warning,) = read_trajectories(tracks).info.warnings
    assert main(["score", str(tracks)]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert f"warning: {tracks}: {warning}" in lines


def test_cli_frame_rate_gives_what_the_file_lacks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from socialrow.cli import main

    tracks = highd_tracks(tmp_path / "01_tracks.csv")
    (warning,) = read_trajectories(tracks).info.warnings
    assert "--frame-rate" in warning  # the warning names the flag that fixes it
    out = tmp_path / "scores.csv"
    assert main(["score", str(tracks), "--frame-rate", "30", "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err
    import pyarrow.csv as pacsv

    rows = pacsv.read_csv(out).to_pylist()
    assert rows and all(r["duration_s"] == pytest.approx(30 / 30) for r in rows)
