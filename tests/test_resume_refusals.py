"""``socialrow evaluate`` into an --out written with other options: refused (or kept apart).

One test per option that determines an episode; each checks exit code 2, one line on stderr
naming the option and both values, and that nothing already in --out changed.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from socialrow.cli import main

BASE = ["--agent", "idm", "--density", "low", "--episodes", "1", "--duration", "1", "--seed", "0"]


def with_option(option: str, value: str) -> list[str]:
    """BASE with one option's value replaced (or added)."""
    argv = list(BASE)
    if option in argv:
        argv[argv.index(option) + 1] = value
    else:
        argv += [option, value]
    return argv


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("base") / "run"
    assert main(["evaluate", *BASE, "--out", str(out)]) == 0
    return out


def snapshot(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


@pytest.mark.parametrize(
    ("option", "value", "said"),
    [
        ("--seed", "1", "--seed 0 there, 1 now"),
        ("--duration", "2", "--duration 1.0 there, 2.0 now"),
        ("--density", "medium", "--density low there, medium now"),
        ("--density", "low,medium", "--density low there, low,medium now"),
        ("--engine", "highway-env", "--engine vectorized there, highway-env now"),
        ("--lanes", "3", "--lanes 4 there, 3 now"),
        ("--lane-width", "3.5", "--lane-width 4.0 there, 3.5 now"),
        ("--agent", "aggressive", "driven by --agent idm, not aggressive"),
        ("--agent", "idm=2", "had --agent idm=1, not idm=2"),
    ],
)
def test_resume_with_another_option_is_refused(
    finished: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    option: str,
    value: str,
    said: str,
) -> None:
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    before = snapshot(out)
    capsys.readouterr()
    assert main(["evaluate", *with_option(option, value), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert said in lines[0]
    assert "Traceback" not in err
    assert snapshot(out) == before


def test_the_same_options_resume_without_running_anything(
    finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    before = snapshot(out)
    # --workers does not change any episode: the same journal resumes
    assert main(["evaluate", *BASE, "--workers", "2", "--out", str(out)]) == 0
    assert snapshot(out) == before


def test_each_mode_keeps_a_new_agent_apart_in_its_own_world(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["evaluate", *BASE, "--each", "--out", str(out)]
    assert main(argv) == 0
    first = (out / "episodes.jsonl").read_text().splitlines()
    assert main([*argv, "--agent", "aggressive"]) == 0
    lines = (out / "episodes.jsonl").read_text().splitlines()
    assert lines[:2] == first  # idm's episode is kept, not run again
    assert len(lines) == 3 and '"key": "aggressive|low|0"' in lines[2]
    summary = (out / "summary.csv").read_text().splitlines()
    assert [row.split(",")[:2] for row in summary[1:]] == [["idm", "low"], ["aggressive", "low"]]


def test_engine_auto_picks_vectorized_and_resumes_on_the_journals_engine(
    finished: Path, tmp_path: Path
) -> None:
    """``--engine auto`` (the default) wrote the base journal on the vectorized engine; a
    journal written with ``--engine highway-env`` resumes under ``auto`` on highway-env (no
    refusal, nothing run again), and a fresh --out with a density schedule gets highway-env
    (the vectorized highway holds a constant density)."""
    header = json.loads((finished / "episodes.jsonl").read_text().splitlines()[0])
    assert header["run"]["env"]["engine"] == "vectorized"
    out = tmp_path / "reference"
    assert main(["evaluate", *with_option("--engine", "highway-env"), "--out", str(out)]) == 0
    before = snapshot(out)
    assert main(["evaluate", *BASE, "--out", str(out)]) == 0  # auto: the journal's engine
    assert snapshot(out) == before
    scheduled = tmp_path / "schedule"
    assert main(["evaluate", *with_option("--density", "60-150"), "--out", str(scheduled)]) == 0
    header = json.loads((scheduled / "episodes.jsonl").read_text().splitlines()[0])
    assert header["run"]["env"]["engine"] == "highway-env"
