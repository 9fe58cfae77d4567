"""Append-only JSON-lines journals: what every resumable run writes as it goes.

A journal is one file. Its first line is a **header** naming the kind of run and every option
that determines every record of it (seed, densities, episode duration, engine, a dataset's
contents, training settings, …); each later line is one finished **record** under a key that is
unique within the run (an episode, a trained model). A run started again with the same output
resumes: the records already there are read back instead of being computed again.

The rules that make a resume safe (``socialrow evaluate``, ``socialrow intention
evaluate|sweep``):

* **Never reuse another run's records.** A resume whose header differs from the journal's is
  refused with one line naming each differing option and both values.
* **A torn last line is cut away before anything is appended.** A run killed in the middle of
  a write leaves a last line without its newline; :func:`repair_tail` truncates the file to its
  last complete line, so the next record starts on a line of its own. The record that was being
  written is computed again.
* **A bad line anywhere else is an error** naming the file and line, never skipped: complete
  lines are only ever written whole, so a broken one means the file was edited or damaged.
  So is a key written twice.
* Every record is flushed and fsynced before the run goes on, so a record that a run reported
  finished survives a crash of the process or the machine.

Journals are written by hand here (no library keeps an append-only, crash-repairable
JSON-lines file with a typed header); the format is plain JSON lines so that ``jq`` and pandas
read it.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

JOURNAL_VERSION = 1
"""Version of the header layout; a journal of another version is refused."""

TEAR_ENV = "SOCIALROW_JOURNAL_TEAR_S"
"""Fault injection for crash tests: when set to a number of seconds, every line is written in
two halves with that pause between them, so that a test can kill a run mid-write."""


class JournalError(ValueError):
    """A journal that cannot be resumed (one-line message naming the file and the reason)."""


def repair_tail(path: Path) -> int:
    """Cut a torn last line (one without its newline) off ``path``.

    Args:
        path: an append-only text file of lines (a journal, a CSV log); may be missing.

    Returns:
        The number of bytes removed (0 when the file is missing, empty or whole).
    """
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return 0
    if size == 0:
        return 0
    with path.open("rb+") as fh:
        fh.seek(size - 1)
        if fh.read(1) == b"\n":
            return 0
        # Walk back in blocks to the last newline; lines are short (a few kB).
        end = size
        keep = 0
        while end > 0:
            start = max(0, end - 65536)
            fh.seek(start)
            block = fh.read(end - start)
            cut = block.rfind(b"\n")
            if cut >= 0:
                keep = start + cut + 1
                break
            end = start
        fh.truncate(keep)
        fh.flush()
        os.fsync(fh.fileno())
    return size - keep


def append_line(path: Path, text: str) -> None:
    """Append one line (``text`` plus a newline) to ``path``, flushed and fsynced."""
    data = (text + "\n").encode("utf-8")
    tear = os.environ.get(TEAR_ENV)
    with path.open("ab") as fh:
        if tear:
            half = len(data) // 2
            fh.write(data[:half])
            fh.flush()
            time.sleep(float(tear))
            data = data[half:]
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_text(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` all at once: a crash leaves the old file or the new one.

    The text goes to a temporary file beside ``path``, is fsynced, then renamed over it.
    """
    atomic_write_bytes(path, text.encode("utf-8"), make_parents=False)


def atomic_write_bytes(path: Path, data: bytes, *, make_parents: bool = True) -> None:
    """:func:`atomic_write_text` for bytes (videos, traces); the folder is made if need be."""
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def differences(
    old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = ""
) -> list[tuple[str, Any, Any]]:
    """The (dotted name, old value, new value) of every leaf where two nested dicts differ."""
    out: list[tuple[str, Any, Any]] = []
    for key in sorted(set(old) | set(new)):
        name = f"{prefix}{key}"
        a, b = old.get(key, "<absent>"), new.get(key, "<absent>")
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out.extend(differences(a, b, f"{name}."))
        elif a != b:
            out.append((name, a, b))
    return out


class Journal:
    """One resumable run's JSON-lines file: a header, then one record per line.

    >>> journal = Journal(path, kind="evaluate", run={"seed": 0}, options={"seed": "--seed"})
    >>> done = journal.open()           # {key: record} of the records already there
    >>> journal.append("shared|medium|0", {"rows": [...]})

    Args:
        path: the journal file (created with its header on :meth:`open`).
        kind: what wrote it (``"evaluate"``, ``"intention evaluate"``, …); another kind's
            journal is refused.
        run: every option that determines every record, as JSON values (nested dicts allowed).
        options: how each entry of ``run`` (dotted for nested ones) is spelt on the command
            line, for the refusal message; entries missing here are named as they are.
    """

    def __init__(
        self,
        path: Path,
        kind: str,
        run: Mapping[str, Any],
        options: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.kind = kind
        # Round-trip through JSON so that tuples compare equal to the lists read back.
        self.run: dict[str, Any] = json.loads(json.dumps(dict(run)))
        self.options = dict(options or {})
        self._keys: set[str] = set()

    def header(self) -> dict[str, Any]:
        """The header line's content."""
        return {"journal": self.kind, "version": JOURNAL_VERSION, "run": self.run}

    def open(self) -> dict[str, dict[str, Any]]:
        """Repair a torn tail, check the header, and return the records already written.

        Creates the file (with its header) when it is missing or empty.

        Returns:
            ``{key: record}`` in file order; each record is the dict given to :meth:`append`.

        Raises:
            JournalError: another run's journal (the differing options named), another kind or
                version, a line that is not a record, a key written twice.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        repair_tail(self.path)
        records: dict[str, dict[str, Any]] = {}
        if not self.path.exists() or self.path.stat().st_size == 0:
            append_line(self.path, json.dumps(self.header()))
            self._keys = set()
            return records
        with self.path.open(encoding="utf-8") as fh:
            for line_no, line in enumerate(fh, start=1):
                try:
                    entry = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise JournalError(
                        f"{self.path}:{line_no}: not a JSON line ({exc.msg}); the file was "
                        "edited or damaged: repair or delete that line, or use another --out"
                    ) from None
                if line_no == 1:
                    self._check_header(entry)
                    continue
                if not isinstance(entry, dict) or not isinstance(entry.get("key"), str):
                    raise JournalError(
                        f"{self.path}:{line_no}: not a journal record (no 'key'); repair or "
                        "delete that line, or use another --out"
                    )
                key = entry.pop("key")
                if key in records:
                    raise JournalError(
                        f"{self.path}:{line_no}: record {key!r} written twice; repair or "
                        "delete one of the lines, or use another --out"
                    )
                records[key] = entry
        self._keys = set(records)
        return records

    def _check_header(self, entry: Any) -> None:
        if not isinstance(entry, dict) or "journal" not in entry or "run" not in entry:
            raise JournalError(
                f"{self.path}:1: no journal header (written by an older socialrow, or not a "
                "journal); use another --out or delete the file"
            )
        if entry["journal"] != self.kind:
            raise JournalError(
                f"{self.path}: a journal of 'socialrow {entry['journal']}', not of "
                f"'socialrow {self.kind}'; use another --out"
            )
        if entry.get("version") != JOURNAL_VERSION:
            raise JournalError(
                f"{self.path}: journal version {entry.get('version')!r}, this socialrow "
                f"writes {JOURNAL_VERSION}; use another --out"
            )
        changed = differences(entry["run"], self.run)
        if changed:
            said = "; ".join(
                f"{self.options.get(name, name)} {_show(old)} there, {_show(new)} now"
                for name, old, new in changed
            )
            raise JournalError(
                f"{self.path} holds a run with other options ({said}); resume with the same "
                "options or use another --out"
            )

    def append(self, key: str, record: Mapping[str, Any]) -> None:
        """Write one finished record (flushed and fsynced before returning).

        Raises:
            JournalError: ``key`` is already in the journal, or :meth:`open` was not called.
        """
        if not self.path.exists():
            raise JournalError(f"{self.path}: open() the journal before appending")
        if key in self._keys:
            raise JournalError(f"{self.path}: record {key!r} is already written")
        append_line(self.path, json.dumps({"key": key, **record}))
        self._keys.add(key)


def _show(value: Any) -> str:
    """A header value as the user typed it: lists comma-joined, strings bare."""
    if isinstance(value, list):
        return ",".join(_show(v) for v in value)
    if isinstance(value, str):
        return value
    return json.dumps(value)
