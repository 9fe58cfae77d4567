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
