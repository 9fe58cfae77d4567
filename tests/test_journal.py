"""The journal of resumable runs: header checks, torn tails, bad lines, duplicate keys."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from socialrow.journal import (
    JOURNAL_VERSION,
    Journal,
    JournalError,
    atomic_write_text,
    differences,
    repair_tail,
)

RUN = {"seed": 0, "densities": ["low", "medium"], "env": {"duration_s": 5.0, "engine": "x"}}
OPTIONS = {"seed": "--seed", "densities": "--density", "env.duration_s": "--duration"}


def journal(path: Path, **run: object) -> Journal:
    return Journal(path, kind="evaluate", run={**RUN, **run}, options=OPTIONS)


def test_a_new_journal_starts_with_its_header_and_reads_back_its_records(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "episodes.jsonl"
    book = journal(path)
    assert book.open() == {}
    book.append("a|low|0", {"rows": [1, 2]})
    book.append("a|low|1", {"rows": [3]})
    lines = path.read_text().splitlines()
    assert json.loads(lines[0]) == {"journal": "evaluate", "version": JOURNAL_VERSION, "run": RUN}
    assert json.loads(lines[1]) == {"key": "a|low|0", "rows": [1, 2]}
    assert journal(path).open() == {"a|low|0": {"rows": [1, 2]}, "a|low|1": {"rows": [3]}}
    with pytest.raises(JournalError, match="already written"):
        book.append("a|low|0", {"rows": []})


def test_a_resume_with_other_options_names_each_of_them(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    journal(path).open()
    before = path.read_bytes()
    with pytest.raises(JournalError) as info:
        journal(path, seed=1, env={"duration_s": 2.0, "engine": "x"}).open()
    message = str(info.value)
    assert "--seed 0 there, 1 now" in message
    assert "--duration 5.0 there, 2.0 now" in message
    assert "\n" not in message
    with pytest.raises(JournalError, match="--density low,medium there, low now"):
        journal(path, densities=["low"]).open()
    with pytest.raises(JournalError, match=r"env\.scenario <absent> there, town now"):
        journal(path, env={**RUN["env"], "scenario": "town"}).open()  # type: ignore[dict-item]
    with pytest.raises(JournalError, match="not of 'socialrow intention evaluate'"):
        Journal(path, kind="intention evaluate", run=RUN).open()
    assert path.read_bytes() == before  # a refusal writes nothing


def test_other_versions_and_headerless_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps({"journal": "evaluate", "version": 0, "run": RUN}) + "\n")
    with pytest.raises(JournalError, match="journal version 0"):
        journal(path).open()
    path.write_text(json.dumps({"key": "shared|low|0", "rows": []}) + "\n")
    with pytest.raises(JournalError, match=r"episodes.jsonl:1: no journal header"):
        journal(path).open()


def test_a_bad_line_before_the_end_is_an_error_naming_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    book = journal(path)
    book.open()
    for k in range(3):
        book.append(f"k{k}", {"v": k})
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join([*lines[:2], '{"key": "k1", "v"\n', *lines[3:]]))
    with pytest.raises(JournalError, match=r"episodes.jsonl:3: not a JSON line"):
        journal(path).open()
    path.write_text("".join([*lines[:2], "[1, 2]\n", *lines[3:]]))
    with pytest.raises(JournalError, match=r"episodes.jsonl:3: not a journal record"):
        journal(path).open()
    path.write_text("".join([*lines, lines[1]]))
    with pytest.raises(JournalError, match=r"episodes.jsonl:5: record 'k0' written twice"):
        journal(path).open()


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.text(max_size=30), min_size=1, max_size=6),
    cut=st.floats(min_value=0.0, max_value=0.999),
)
def test_any_torn_last_line_is_cut_away_and_nothing_else(
    tmp_path_factory: pytest.TempPathFactory, values: list[str], cut: float
) -> None:
    path = tmp_path_factory.mktemp("j") / "episodes.jsonl"
    book = journal(path)
    book.open()
    for k, value in enumerate(values):
        book.append(f"k{k}", {"v": value})
    whole = path.read_bytes()
    last_start = whole.rstrip(b"\n").rfind(b"\n") + 1
    torn = whole[: last_start + int(cut * (len(whole) - 1 - last_start))]  # newline never kept
    path.write_bytes(torn)
    records = journal(path).open()
    assert records == {f"k{k}": {"v": v} for k, v in enumerate(values[:-1])}
    assert path.read_bytes() == whole[:last_start]
    book = journal(path)
    book.open()
    book.append(f"k{len(values) - 1}", {"v": values[-1]})
    assert path.read_bytes() == whole  # the redone record is on a line of its own


def test_a_torn_header_is_written_again(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    journal(path).open()
    header = path.read_bytes()
    path.write_bytes(header[:10])
    assert journal(path).open() == {}
    assert path.read_bytes() == header


def test_repair_tail_on_plain_files(tmp_path: Path) -> None:
    path = tmp_path / "episodes.csv"
    assert repair_tail(path) == 0  # missing
    path.write_bytes(b"")
    assert repair_tail(path) == 0
    path.write_bytes(b"step,return\n1,2.5\n2,3")
    assert repair_tail(path) == 3
    assert path.read_bytes() == b"step,return\n1,2.5\n"
    assert repair_tail(path) == 0
    path.write_bytes(b"x" * 200_000)  # one torn line longer than the read-back block
    assert repair_tail(path) == 200_000 and path.read_bytes() == b""


def test_atomic_write_replaces_whole_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "summary.csv"
    atomic_write_text(path, "a\n")
    atomic_write_text(path, "b,c\n")
    assert path.read_text() == "b,c\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.csv"]


def test_differences_are_leaves_with_dotted_names() -> None:
    assert differences({"a": 1, "b": {"c": 2, "d": 3}}, {"a": 1, "b": {"c": 2, "d": 4}}) == [
        ("b.d", 3, 4)
    ]
    assert differences({"a": 1}, {"b": 1}) == [("a", 1, "<absent>"), ("b", "<absent>", 1)]
