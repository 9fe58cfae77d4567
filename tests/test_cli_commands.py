"""The CLI: exit codes and one-line errors, listing agents, a tiny evaluation."""

from __future__ import annotations

from pathlib import Path

import pytest

from socialrow.cli import main


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evaluate", "--agent", "nobody"], "unknown agent 'nobody'"),
        (["evaluate", "--agent", "no_mod_xyz:Agent"], "cannot import module 'no_mod_xyz'"),
        (["evaluate", "--density", "jam"], "unknown density 'jam'"),
        (["evaluate", "--episodes", "0"], "--episodes 0: must be at least 1"),
        (["evaluate", "--episodes", "many"], "--episodes"),
        (["evaluate", "--workers", "0"], "--workers 0: must be at least 1"),
        (["evaluate", "--engine", "carla"], "--engine carla: unknown"),
        (["evaluate", "--no-such-flag"], "no-such-flag"),
        # square brackets in the user's input are printed, not taken for rich markup
        (["evaluate", "--agent", "no_mod_xyz[s]:Agent"], "no_mod_xyz[s]"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err


def test_agents_lists_builtins(capsys: pytest.CaptureFixture) -> None:
    assert main(["agents"]) == 0
    out = capsys.readouterr().out
    assert "idm" in out and "aggressive" in out and "socialrow" in out


def test_evaluate_writes_outputs(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "res"
    argv = [
        "evaluate",
        "--agent",
        "idm=2",
        "--density",
        "low",
        "--episodes",
        "1",
        "--duration",
        "3",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert {p.name for p in out.iterdir()} >= {
        "episodes.jsonl",
        "summary.csv",
        "summary.json",
        "summary.md",
    }
    assert "idm" in capsys.readouterr().out
    assert main(argv) == 0  # resumes: nothing left to run, same summary


DATA = Path(__file__).resolve().parent / "data"


def test_score_writes_scores_and_events(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out, events = tmp_path / "scores.csv", tmp_path / "events.json"
    argv = [
        "score",
        str(DATA / "ngsim_i80_pairs_cut.parquet"),
        "--out",
        str(out),
        "--events",
        str(events),
    ]
    assert main(argv) == 0
    header = out.read_text().splitlines()[0]
    assert "row_violations" in header and "min_thw_s" in header
    assert events.exists()
    assert "ngsim (detected)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["score", "/no/such/file.csv"], "no such file"),
        (["score", str(DATA / "README.md")], "README.md"),
        (["score", str(DATA / "ngsim_i80_pairs_cut.parquet"), "--format", "weird"], "weird"),
    ],
)
def test_score_bad_input_exits_2(
    argv: list[str], message: str, capsys: pytest.CaptureFixture, tmp_path: Path
) -> None:
    out = tmp_path / "kept.csv"
    out.write_text("previous results\n")
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert out.read_text() == "previous results\n"  # nothing already written is lost


def test_help_keeps_units_in_brackets(capsys: pytest.CaptureFixture) -> None:
    """Units in option help survive rich's markup (``[s]`` would be swallowed as a tag)."""
    assert main(["evaluate", "--help"]) == 0
    out = capsys.readouterr().out
    assert "Episode duration (s)" in out


def test_score_writes_the_summary_and_prints_the_rates(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    import json

    summary = tmp_path / "summary.json"
    argv = [
        "score", str(DATA / "ngsim_i80_pairs_cut.parquet"), "--summary", str(summary),
        "--types", "car,truck", "--lanes", "data", "--map", "none",
    ]  # fmt: skip
    assert main(argv) == 0
    rows = json.loads(summary.read_text())
    assert len(rows) == 1
    row = rows[0]
    assert row["format"] == "ngsim" and row["lane_source"] == "data"
    assert row["vehicle_km"] > 0 and row["vehicle_hours"] > 0
    assert row["headway_intrusions_per_vehicle_km"] == row["headway_intrusions"] / row["vehicle_km"]
    assert 0 < row["share_thw_below_1s"] < 1
    for key in ("min_pet_p50_s", "min_pet_below_1s", "pet_n", "types_car", "priority_rules"):
        assert key in row
    out = capsys.readouterr().out
    assert "reference rates" in out and "ROW/veh-km" in out and "THW<1s" in out
    assert f"wrote {summary}" in out


def test_score_help_lists_every_format(capsys: pytest.CaptureFixture) -> None:
    from socialrow.metrics.readers import ALL_FORMATS

    assert main(["score", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for name in ALL_FORMATS:
        assert name in out
    for option in ("--map", "--lanes", "--types", "--summary"):
        assert option in out


INTERACTION_MAP = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "data"
    / "interaction-intersection"
    / "I_5_INTERACTION_USA__DR_USA_Intersection_EP0.tactics2d.osm"
)


@pytest.mark.skipif(not INTERACTION_MAP.exists(), reason="shared INTERACTION map not present")
def test_score_with_a_map_of_another_place_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "scores.csv"
    argv = [
        "score", str(DATA / "ngsim_i80_pairs_cut.parquet"), "--lanes", "map",
        "--map", str(INTERACTION_MAP), "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"error: --map {INTERACTION_MAP}: the map does not match")
    assert not out.exists()
