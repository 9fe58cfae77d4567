"""Where recorded trajectories come from: files, archives and folders of tables.

A *source* is one path. It is either a CommonRoad XML scenario or one or more *table members*
(CSV or Parquet) that together form one recording:

* a ``.csv`` / ``.csv.gz`` / ``.tsv`` / ``.txt`` file (delimiter sniffed from the header),
* a ``.parquet`` / ``.pq`` file,
* a folder, a ``.zip``, ``.tar``, ``.tar.gz`` or ``.tgz`` archive of such tables (members in
  name order; e.g. the NGSIM US-101 sample, one CSV per vehicle),
* a ScenarioNet ``.pkl`` scenario (``Source.pickle_path``; never unpickled here),
* a file whose extension says nothing is recognised from its first bytes.

:func:`map_beside` finds the map file lying beside a recording (lanelet2 ``.osm``, Argoverse 2
``log_map_archive_*.json``).

Tables are read in batches with pyarrow and only the columns a format needs are converted,
so the raw table is never held in memory whole.
"""

from __future__ import annotations

import csv
import io
import os
import tarfile
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from socialrow.metrics.readers.errors import TrajectoryError

TableKind = Literal["csv", "parquet", "arrow"]

_CSV_SUFFIXES = (".csv", ".csv.gz", ".csv.bz2", ".tsv", ".txt")
_PARQUET_SUFFIXES = (".parquet", ".pq")
_TAR_SUFFIXES = (".tar", ".tar.gz", ".tgz", ".tar.bz2", ".tar.xz")
_XML_SUFFIXES = (".xml",)
_PICKLE_SUFFIXES = (".pkl",)
_NOT_TABLES = (".osm", ".pdf", ".png", ".jpg", ".jpeg", ".json", ".md", ".npy", ".npz")

# pyarrow CSV block (one batch) [bytes]: pyarrow's default. 16 MiB blocks made the first read
# of a process 1.5-3x slower at 100k rows (fresh buffers to fault in) and were no faster at 1M.
_CSV_BLOCK_BYTES = 1 << 20
CSV_BLOCK_BYTES = _CSV_BLOCK_BYTES  # bytes of CSV text per batch
_PARQUET_BATCH_ROWS = 1 << 20  # rows per Parquet batch
_SNIFF_BYTES = 4096


@dataclass(frozen=True)
class TableMember:
    """One CSV or Parquet table of a source.

    Attributes:
        label: the name used in messages: the path, or ``archive:member``.
        kind: ``"csv"``, ``"parquet"`` or ``"arrow"`` (an in-memory table).
        path: the file on disk, or ``None`` when ``data`` holds the bytes (archive members).
        data: the member's bytes when it came out of an archive.
        table: the in-memory table of kind ``"arrow"``.
    """

    label: str
    kind: TableKind
    path: str | None = None
    data: bytes | None = None
    table: pa.Table | None = None

    @cached_property
    def header_line(self) -> str:
        """The first line of a CSV member (read once: the delimiter, the column names and
        the batches all need it)."""
        return _read_first_line(self)

    def _input(self) -> str | pa.BufferReader:
        if self.data is not None:
            return pa.BufferReader(self.data)
        assert self.path is not None
        return self.path


@dataclass(frozen=True)
class Source:
    """A resolved source: an XML scenario or a list of table members.

    Attributes:
        label: the path as given, for messages.
        xml_path: set when the source is a CommonRoad XML file.
        members: the tables, in read order (empty for XML and pickles).
        pickle_path: set when the source is a ScenarioNet ``.pkl`` scenario.
    """

    label: str
    xml_path: str | None
    members: tuple[TableMember, ...]
    pickle_path: str | None = None


def _lower_name(path: str) -> str:
    return os.path.basename(path).lower()


def _kind_from_name(name: str) -> str | None:
    low = name.lower()
    for kind, suffixes in (
        ("tar", _TAR_SUFFIXES),
        ("csv", _CSV_SUFFIXES),
        ("parquet", _PARQUET_SUFFIXES),
        ("xml", _XML_SUFFIXES),
        ("zip", (".zip",)),
        ("not-a-table", _NOT_TABLES),
    ):
        if low.endswith(suffixes):
            return kind
    return None


def _sniff(head: bytes) -> str | None:
    """Recognises a file from its first bytes."""
    if head.startswith(b"PAR1"):
        return "parquet"
    if head.startswith(b"PK\x03\x04"):
        return "zip"
    if head.startswith(b"\x1f\x8b"):
        return "gzip"
    stripped = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if stripped.startswith(b"<"):
        return "xml"
    if len(head) >= 262 and head[257:262] == b"ustar":
        return "tar"
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        # a multi-byte character cut at the sniff boundary is still text
        try:
            text = head[:-4].decode("utf-8")
        except UnicodeDecodeError:
            return None
    if "\x00" in text:
        return None
    first = text.splitlines()[0] if text.strip() else ""
    if any(d in first for d in (",", "\t", ";")):
        return "csv"
    return None


def _what(head: bytes, sniffed: str | None) -> str:
    """Describes unrecognised content for messages."""
    if sniffed is not None:
        return f"looks like {sniffed} data"
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return "binary data"
    return "text without a header line of delimited column names"


def _xml_root(path: str) -> str | None:
    """The local name of a well-formed XML file's root element, or ``None`` when it is not
    well-formed XML (the whole file is parsed, incrementally)."""
    import xml.etree.ElementTree as ET

    root: str | None = None
    try:
        for _event, elem in ET.iterparse(path, events=("start",)):
            if root is None:
                root = elem.tag.rsplit("}", 1)[-1]
            elem.clear()
    except ET.ParseError:
        return None
    return root


def _member_kind(name: str, data: bytes) -> TableKind | None:
    kind = _kind_from_name(name)
    if kind in ("csv", "parquet"):
        return kind  # type: ignore[return-value]
    if kind is None:
        sniffed = _sniff(data[:_SNIFF_BYTES])
        if sniffed in ("csv", "parquet"):
            return sniffed  # type: ignore[return-value]
    return None


def _archive_members(path: str, kind: str) -> tuple[TableMember, ...]:
    members: list[TableMember] = []
    try:
        if kind == "zip":
            with zipfile.ZipFile(path) as zf:
                for info in sorted(zf.infolist(), key=lambda i: i.filename):
                    if info.is_dir():
                        continue
                    data = zf.read(info)
                    tk = _member_kind(info.filename, data)
                    if tk is not None:
                        members.append(TableMember(f"{path}:{info.filename}", tk, data=data))
        else:
            with tarfile.open(path) as tf:
                # one sequential pass: compressed tars are slow to seek backwards
                found = []
                for tinfo in tf:
                    if not tinfo.isfile():
                        continue
                    fobj = tf.extractfile(tinfo)
                    if fobj is None:
                        continue
                    data = fobj.read()
                    tk = _member_kind(tinfo.name, data)
                    if tk is not None:
                        found.append(TableMember(f"{path}:{tinfo.name}", tk, data=data))
                members = sorted(found, key=lambda m: m.label)
    except (tarfile.TarError, zipfile.BadZipFile, EOFError, OSError) as exc:
        raise TrajectoryError(path, f"cannot read the archive ({exc})") from None
    if not members:
        raise TrajectoryError(path, "the archive holds no CSV or Parquet table")
    return tuple(members)


def table_source(table: pa.Table, label: str = "<table>") -> Source:
    """A source over an in-memory pyarrow table."""
    return Source(label, None, (TableMember(label, "arrow", table=table),))


def resolve_source(source: str | os.PathLike[str]) -> Source:
    """Finds what a path holds.

    Args:
        source: a file, archive or folder.

    Returns:
        The resolved :class:`Source`.

    Raises:
        TrajectoryError: when the path does not exist or holds no table.
    """
    path = os.fspath(source)
    if not os.path.exists(path):
        raise TrajectoryError(path, "no such file or folder")
    if os.path.isdir(path):
        files = sorted(
            str(p)
            for p in Path(path).iterdir()
            if p.is_file() and _kind_from_name(p.name) in ("csv", "parquet")
        )
        if not files:
            raise TrajectoryError(path, "the folder holds no .csv or .parquet table")
        return Source(
            path,
            None,
            tuple(TableMember(f, _kind_from_name(f), path=f) for f in files),  # type: ignore[arg-type]
        )
    if os.path.getsize(path) == 0:
        raise TrajectoryError(path, "the file is empty")
    if path.lower().endswith(_PICKLE_SUFFIXES):
        return Source(path, None, (), pickle_path=path)
    kind = _kind_from_name(path)
    with open(path, "rb") as fh:
        head = fh.read(_SNIFF_BYTES)
    sniffed = _sniff(head)
    if kind is None or kind == "not-a-table":
        if sniffed == "gzip":
            kind = "tar" if tarfile.is_tarfile(path) else "csv"
        elif sniffed == "xml":
            kind = "xml"
        elif sniffed is not None and kind is None:
            kind = sniffed
        else:
            raise TrajectoryError(
                path,
                f"not a trajectory table ({_what(head, sniffed)}); expected CSV, Parquet "
                "or CommonRoad XML",
            )
    if kind == "parquet" and sniffed != "parquet":
        raise TrajectoryError(path, "not a Parquet file (no PAR1 magic bytes)")
    if kind == "csv" and sniffed not in ("csv", "gzip") and not path.lower().endswith(".bz2"):
        raise TrajectoryError(path, f"not a CSV table ({_what(head, sniffed)})")
    if kind == "xml":
        root = _xml_root(path)
        if root is None:
            raise TrajectoryError(path, "not a trajectory table (malformed XML)")
        if root != "commonRoad":
            raise TrajectoryError(
                path,
                f"not a trajectory table: an XML file whose root is <{root}>, "
                "not a CommonRoad scenario <commonRoad>",
            )
        return Source(path, path, ())
    if kind in ("tar", "zip"):
        return Source(path, None, _archive_members(path, kind))
    return Source(path, None, (TableMember(path, kind, path=path),))  # type: ignore[arg-type]


def _csv_delimiter(member: TableMember) -> str:
    """Sniffs the delimiter from the header line (``,``, tab or ``;``)."""
    first = member.header_line
    counts = {d: first.count(d) for d in (",", "\t", ";")}
    best = max(counts, key=lambda d: counts[d])
    return best if counts[best] > 0 else ","


def _read_first_line(member: TableMember) -> str:
    if member.data is not None:
        raw = member.data[: 1 << 16]
    else:
        assert member.path is not None
        with pa.input_stream(member.path, compression="detect") as stream:
            raw = stream.read(1 << 16)
    text = raw.decode("utf-8", errors="replace").lstrip("\ufeff")
    # The first line ends at or before the first "\n": splitting only up to there gives the
    # same line as splitting all 64 KiB (which cost ~0.1 ms a call, ~1 ms per 10k-row score).
    cut = text.find("\n")
    head = text if cut < 0 else text[: cut + 1]
    return head.splitlines()[0] if head else ""


def column_names(member: TableMember) -> list[str]:
    """The column names of a table member.

    Raises:
        TrajectoryError: when the member is not a readable table or has no header.
    """
    if member.table is not None:
        return list(member.table.column_names)
    if member.kind == "parquet":
        try:
            return list(pq.ParquetFile(member._input()).schema_arrow.names)
        except (pa.ArrowException, OSError) as exc:
            raise TrajectoryError(member.label, f"not a readable Parquet file ({exc})") from None
    first = member.header_line
    if not first.strip():
        raise TrajectoryError(member.label, "the file is empty (no header line)")
    delimiter = _csv_delimiter(member)
    names = next(csv.reader(io.StringIO(first), delimiter=delimiter))
    return [n.strip() for n in names]


def table_rows(member: TableMember) -> int:
    """Data rows of an in-memory or Parquet member (from its metadata); 0 for CSV or when the
    Parquet footer cannot be read (the batches then report the problem)."""
    if member.table is not None:
        return int(member.table.num_rows)
    if member.kind == "parquet":
        try:
            return int(pq.ParquetFile(member._input()).metadata.num_rows)
        except (pa.ArrowException, OSError):
            return 0
    return 0


def iter_batches(
    member: TableMember,
    columns: list[str],
    types: dict[str, pa.DataType] | None = None,
) -> Iterator[pa.RecordBatch]:
    """Streams the given columns of a table member in batches.

    Args:
        member: the table.
        columns: source column names to read (others are skipped while parsing).
        types: for CSV, the Arrow type of each column (``pa.string()`` reads it as text,
            which never fails); columns not named are inferred. Ignored for Parquet.

    Yields:
        Record batches holding ``columns``.

    Raises:
        pyarrow.ArrowInvalid: when a CSV value does not parse as the requested type (the
            caller re-reads the columns as text to locate the row).
        TrajectoryError: on a table that cannot be parsed at all.
    """
    if member.table is not None:
        yield from member.table.select(columns).to_batches(max_chunksize=_PARQUET_BATCH_ROWS)
        return
    if member.kind == "parquet":
        try:
            pf = pq.ParquetFile(member._input())
            yield from pf.iter_batches(batch_size=_PARQUET_BATCH_ROWS, columns=columns)
        except (pa.ArrowException, OSError) as exc:
            raise TrajectoryError(member.label, f"cannot read the Parquet file ({exc})") from None
        return
    delimiter = _csv_delimiter(member)
    header = column_names(member)
    # Whitespace around header names is stripped for matching; read by position instead.
    read_opts = pacsv.ReadOptions(
        block_size=_CSV_BLOCK_BYTES,
        column_names=[f"c{i}" for i in range(len(header))],
        skip_rows=1,
    )
    index = {name: f"c{i}" for i, name in enumerate(header)}
    internal = [index[c] for c in columns]
    conv = pacsv.ConvertOptions(
        include_columns=internal,
        column_types={index[c]: t for c, t in (types or {}).items()},
        strings_can_be_null=True,
        quoted_strings_can_be_null=True,
    )
    parse = pacsv.ParseOptions(delimiter=delimiter)
    try:
        reader = pacsv.open_csv(
            member._input(), read_options=read_opts, parse_options=parse, convert_options=conv
        )
    except StopIteration:
        return
    except pa.ArrowInvalid as exc:
        if "conversion error" in str(exc).lower():
            raise
        if "empty" in str(exc).lower():
            return
        raise TrajectoryError(member.label, f"not a readable CSV table ({exc})") from None
    rename = dict(zip(internal, columns, strict=True))
    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            return
        except pa.ArrowInvalid as exc:
            if "conversion error" in str(exc).lower():
                raise
            raise TrajectoryError(member.label, f"not a readable CSV table ({exc})") from None
        yield pa.RecordBatch.from_arrays(
            [batch.column(batch.schema.get_field_index(i)) for i in internal],
            names=[rename[i] for i in internal],
        )


def map_beside(source: str | os.PathLike[str]) -> str | None:
    """The map file beside a recording: in the folder itself, or in the folder of a file.

    An Argoverse 2 ``scenario_<id>.parquet`` takes its own ``log_map_archive_<id>.json`` (never
    another's); else the folder's only ``*.osm`` or ``log_map_archive_*.json`` file.

    Args:
        source: the recording (file, archive or folder).

    Returns:
        The map's path, or ``None`` where there is none or more than one.
    """
    path = os.fspath(source)
    folder = path if os.path.isdir(path) else os.path.dirname(path) or "."
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return None
    base = os.path.basename(path)
    scenario = base.startswith("scenario_") and base.endswith(_PARQUET_SUFFIXES)
    if scenario:
        own = f"log_map_archive_{base[len('scenario_') :].rsplit('.', 1)[0]}.json"
        if own in names:
            return os.path.join(folder, own)
    maps = [
        n
        for n in names
        if n.lower().endswith(".osm")
        # another scenario's Argoverse 2 map is not this one's
        or (n.startswith("log_map_archive_") and n.endswith(".json") and not scenario)
    ]
    maps = [n for n in maps if os.path.isfile(os.path.join(folder, n))]
    return os.path.join(folder, maps[0]) if len(maps) == 1 else None
