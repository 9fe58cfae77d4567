"""Reading the columns a format needs out of table members, with checks.

A format (:mod:`socialrow.metrics.readers.formats`) names *fields* (``vehicle_id``, ``frame``,
``x`` …) and the source column names each may come under. This module finds those columns in
a table's header, streams them in batches and converts each batch to NumPy, so that every
bad value is reported with its file, column and 1-based data row:

* names match case-insensitively and ignoring a trailing unit in brackets
  (``local_x(m)`` matches ``local_x``); the unit is kept as a hint,
* numbers may be stored as numbers or as text (Parquet dictionaries of strings included),
* a non-numeric value, an empty cell, NaN or inf in a used column is an error,
* identifiers may be integers or text; text identifiers are numbered in order of appearance.
"""

from __future__ import annotations

import difflib
import functools
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.sources import (
    CSV_BLOCK_BYTES,
    Source,
    TableMember,
    column_names,
    iter_batches,
    table_rows,
)

FieldKind = Literal["id", "float", "text"]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_UNIT_SUFFIX = re.compile(r"^(?P<name>.*?)\s*[\(\[](?P<unit>[^\)\]]*)[\)\]]\s*$")


def normalize_name(name: str) -> tuple[str, str | None]:
    """Lower-cased column name without a trailing ``(unit)`` / ``[unit]``, and that unit.

    >>> normalize_name("local_x(m)")
    ('local_x', 'm')
    """
    m = _UNIT_SUFFIX.match(name.strip())
    if m and m.group("name"):
        return m.group("name").strip().lower(), m.group("unit").strip().lower() or None
    return name.strip().lower(), None


@dataclass(frozen=True)
class Field:
    """One quantity a format reads.

    Attributes:
        name: the field name used by the readers (``vehicle_id``, ``x`` …).
        aliases: normalized source column names that carry it, first match wins.
        kind: ``"id"`` (integer or text identifiers), ``"float"`` or ``"text"``.
        required: whether the format cannot do without it.
        positive: values must be > 0 (sizes).
    """

    name: str
    aliases: tuple[str, ...]
    kind: FieldKind = "float"
    required: bool = False
    positive: bool = False


@dataclass
class RawTable:
    """The fields of one source, concatenated over its members (file order).

    Attributes:
        values: field name → ``(R,)`` array (float64, int64 codes for ids, object for text).
        columns: field name → the source column it came from.
        units: field name → the unit written in the column name (``local_x(m)`` → ``m``).
        all_columns: every column name of the first member (for messages).
        member_labels: label of each member.
        member_starts: ``(M,)`` global index of each member's first row.
        id_labels: for text identifiers, code → label; empty when ids were integers.
        num_rows: R.
    """

    values: dict[str, NDArray[np.generic]] = field(default_factory=dict)
    columns: dict[str, str] = field(default_factory=dict)
    units: dict[str, str | None] = field(default_factory=dict)
    all_columns: list[str] = field(default_factory=list)
    member_labels: list[str] = field(default_factory=list)
    member_starts: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    id_labels: dict[int, str] = field(default_factory=dict)
    num_rows: int = 0

    def locate(self, global_row: int) -> tuple[str, int]:
        """The member label and its 1-based data row of a global row index."""
        k = int(np.searchsorted(self.member_starts, global_row, side="right")) - 1
        return self.member_labels[k], int(global_row - self.member_starts[k]) + 1

    def error(
        self, field_name: str | None, global_row: int | None, message: str
    ) -> TrajectoryError:
        """A :class:`TrajectoryError` located at a field's column and a global row."""
        column = self.columns.get(field_name) if field_name else None
        if global_row is None:
            label = self.member_labels[0] if self.member_labels else "?"
            if len(self.member_labels) > 1:
                label = label.split(":")[0]
            return TrajectoryError(label, message, column=column)
        label, row = self.locate(global_row)
        return TrajectoryError(label, message, column=column, row=row)

    def get(self, name: str) -> NDArray[np.generic] | None:
        """The field's values, or ``None`` when the source lacks it."""
        return self.values.get(name)


def resolve_columns(
    names: list[str], fields: Iterable[Field], label: str, format_name: str
) -> tuple[dict[str, str], dict[str, str | None]]:
    """Maps each field to a source column of ``names``.

    Returns:
        ``(field → column, field → unit hint)`` for the fields found.

    Raises:
        TrajectoryError: listing the missing required columns and the ones the file has.
    """
    normalized: dict[str, tuple[str, str | None]] = {}
    for n in names:
        key, unit = normalize_name(n)
        normalized.setdefault(key, (n, unit))
    found: dict[str, str] = {}
    units: dict[str, str | None] = {}
    missing: list[str] = []
    for f in fields:
        hit = next((a for a in f.aliases if a in normalized), None)
        if hit is None:
            if f.required:
                missing.append(f.aliases[0] if len(f.aliases) == 1 else "|".join(f.aliases))
            continue
        found[f.name], units[f.name] = normalized[hit]
    if missing:
        hints = []
        for m in missing:
            close = difflib.get_close_matches(m.split("|")[0], list(normalized), n=1, cutoff=0.6)
            if close:
                hints.append(f"{m} (did you mean {normalized[close[0]][0]!r}?)")
            else:
                hints.append(m)
        raise TrajectoryError(
            label,
            f"missing column(s) {', '.join(hints)} for format {format_name!r}; "
            f"the file has: {', '.join(names)}",
        )
    return found, units


def _decoded(arr: pa.Array) -> pa.Array:
    if pa.types.is_dictionary(arr.type):
        return arr.dictionary_decode()
    return arr


def _first_bad_number(arr: pa.Array) -> tuple[int, object] | None:
    for i, v in enumerate(arr.to_pylist()):
        if v is None:
            continue
        try:
            float(v)
        except (TypeError, ValueError):
            return i, v
    return None


def to_float(arr: pa.Array, fail: Callable[[int | None, str], TrajectoryError]) -> FloatArray:
    """Converts an Arrow column to float64 (nulls → NaN).

    Args:
        arr: the column of one batch.
        fail: builds the error from a batch-relative row (or ``None``) and a message.

    Raises:
        TrajectoryError: on a value that is not a number.
    """
    arr = _decoded(arr)
    t = arr.type
    if pa.types.is_floating(t) or pa.types.is_integer(t) or pa.types.is_decimal(t):
        out = pc.cast(arr, pa.float64())
    elif pa.types.is_string(t) or pa.types.is_large_string(t):
        try:
            out = pc.cast(pc.utf8_trim_whitespace(arr), pa.float64())
        except pa.ArrowInvalid:
            bad = _first_bad_number(arr)
            if bad is None:  # pragma: no cover - arrow refused something float() accepts
                raise fail(None, "values are not numbers") from None
            raise fail(bad[0], f"{bad[1]!r} is not a number") from None
    elif pa.types.is_null(t):
        return np.full(len(arr), np.nan)
    else:
        raise fail(None, f"values of type {t} are not numbers")
    return np.asarray(out.to_numpy(zero_copy_only=False), dtype=np.float64)


class IdCoder:
    """Integer vehicle ids from integer or text identifiers, consistent across batches.

    Integer-valued ids are kept as they are. As soon as one id is not an integer, every id of
    the source is numbered 0, 1, … in order of first appearance and the labels are kept.
    """

    def __init__(self) -> None:
        self.codes: dict[str, int] = {}
        self.text = False

    def encode(
        self, arr: pa.Array, fail: Callable[[int | None, str], TrajectoryError]
    ) -> IntArray | NDArray[np.object_]:
        """Ids of one batch: int64 when numeric, else the text labels (coded later)."""
        arr = _decoded(arr)
        if arr.null_count:
            first = int(np.flatnonzero(np.asarray(arr.is_null().to_numpy(zero_copy_only=False)))[0])
            raise fail(first, "the identifier is empty")
        t = arr.type
        if pa.types.is_integer(t):
            return np.asarray(arr.to_numpy(zero_copy_only=False), dtype=np.int64)
        if pa.types.is_floating(t):
            from socialrow.metrics.kernels import first_non_integer  # compiled: when needed

            v = np.asarray(arr.to_numpy(zero_copy_only=False), dtype=np.float64)
            bad = first_non_integer(v, True)
            if bad >= 0:
                raise fail(bad, f"identifier {float(v[bad])!r} is not an integer")
            return v.astype(np.int64)
        if pa.types.is_string(t) or pa.types.is_large_string(t):
            trimmed = pc.utf8_trim_whitespace(arr)
            try:
                as_float = np.asarray(pc.cast(trimmed, pa.float64()).to_numpy(zero_copy_only=False))
                if np.isfinite(as_float).all() and (as_float == np.round(as_float)).all():
                    return as_float.astype(np.int64)
            except pa.ArrowInvalid:
                pass
            return np.asarray(trimmed.to_numpy(zero_copy_only=False), dtype=object)
        raise fail(None, f"identifiers of type {t} are neither integers nor text")

    def finish(self, parts: list[NDArray[np.generic]]) -> tuple[IntArray, dict[int, str]]:
        """Concatenates the batches' ids; text anywhere numbers them all."""
        if not any(p.dtype == object for p in parts):
            ints = [np.asarray(p, dtype=np.int64) for p in parts]
            return (np.concatenate(ints) if ints else np.zeros(0, np.int64)), {}
        labels: dict[str, int] = {}
        out = []
        for p in parts:
            texts = p.astype(str) if p.dtype != object else p
            uniq, first, inv = np.unique(texts, return_index=True, return_inverse=True)
            codes = np.empty(len(uniq), dtype=np.int64)
            for k in np.argsort(first, kind="stable"):
                codes[k] = labels.setdefault(str(uniq[k]), len(labels))
            out.append(codes[inv])
        return np.concatenate(out), {v: k for k, v in labels.items()}


class _Appender:
    """The batches of each field, copied into one growing buffer per field as they come.

    Each batch's arrays are copied at once and the batch released, so that Arrow's memory pool
    reuses the same few blocks for every batch; keeping every batch until a final
    ``np.concatenate`` touched fresh memory twice per row and field (the batches and the
    concatenation: ~1.3 GB of page faults at 10M rows, half the load's time there). The
    buffers are sized from a row estimate (:meth:`reserve`) and grow by half when it falls
    short; text and object batches are kept as they come and joined at the end.
    """

    def __init__(self, names: list[str]) -> None:
        self.capacity = 0
        self.bufs: dict[str, NDArray[np.generic]] = {}
        self.used: dict[str, int] = dict.fromkeys(names, 0)
        # per field: (start, stop) in its buffer, or an array kept as it came
        self.parts: dict[str, list[tuple[int, int] | NDArray[np.generic]]] = {n: [] for n in names}

    def reserve(self, rows: int) -> None:
        """Room for ``rows`` rows in every buffer (an estimate: more rows still fit)."""
        if rows > self.capacity:
            self._grow(rows)

    def _grow(self, rows: int) -> None:
        self.capacity = rows
        for name, buf in self.bufs.items():
            new = np.empty(rows, dtype=buf.dtype)
            new[: self.used[name]] = buf[: self.used[name]]
            self.bufs[name] = new

    def append(self, name: str, values: NDArray[np.generic]) -> None:
        parts = self.parts[name]
        buf = self.bufs.get(name)
        k = values.shape[0]
        if values.dtype not in (np.float64, np.int64) or (
            buf is not None and buf.dtype != values.dtype
        ):
            parts.append(values)
            return
        used = self.used[name]
        if used + k > self.capacity:
            self._grow(max(used + k, self.capacity + self.capacity // 2))
            buf = self.bufs.get(name)
        if buf is None:
            buf = self.bufs[name] = np.empty(self.capacity, dtype=values.dtype)
        buf[used : used + k] = values
        parts.append((used, used + k))
        self.used[name] = used + k

    def mark(self) -> tuple[dict[str, int], dict[str, int]]:
        return dict(self.used), {n: len(p) for n, p in self.parts.items()}

    def truncate(self, mark: tuple[dict[str, int], dict[str, int]]) -> None:
        used, counts = mark
        self.used.update(used)
        for name, count in counts.items():
            del self.parts[name][count:]

    def has(self, name: str) -> bool:
        return bool(self.parts[name])

    def whole(self, name: str) -> NDArray[np.generic] | None:
        """The field as one array when every batch went into its buffer, else ``None``."""
        parts = self.parts[name]
        if all(isinstance(p, tuple) for p in parts):
            return self.bufs[name][: self.used[name]]
        return None

    def pop_parts(self, name: str) -> list[NDArray[np.generic]]:
        """The field's batches in order (views of its buffer or the arrays kept)."""
        buf = self.bufs.get(name)
        out: list[NDArray[np.generic]] = []
        for p in self.parts[name]:
            if isinstance(p, tuple):
                assert buf is not None
                out.append(buf[p[0] : p[1]])
            else:
                out.append(p)
        return out

    def release(self, name: str) -> None:
        self.parts[name] = []
        self.bufs.pop(name, None)


def _reserve_after(acc: _Appender, offset: int, rows: int) -> None:
    acc.reserve(offset + rows)


def read_fields(
    source: Source,
    fields: tuple[Field, ...],
    format_name: str,
    rename: dict[str, str] | None = None,
    fillable: frozenset[str] = frozenset(),
) -> RawTable:
    """Reads a format's fields from every member of a table source.

    Args:
        source: a resolved table source.
        fields: what to read.
        format_name: for messages.
        rename: source column → new name, applied to header names before matching.
        fillable: float fields a member may lack while another member has them: its rows
            get NaN (else a member lacking a column the others have is refused).

    Returns:
        The concatenated fields.

    Raises:
        TrajectoryError: on missing columns, values that are not numbers, empty cells, NaN or
            inf, non-positive sizes, or a source without data rows.
    """
    raw = RawTable()
    acc = _Appender([f.name for f in fields])
    coder = IdCoder()
    offset = 0
    starts: list[int] = []
    lacking: dict[str, str] = {}  # field -> the first member without its column
    somewhere: set[str] = set()  # fillable fields some member has
    if fillable and len(source.members) > 1:
        for member in source.members:
            shown = [_renamed(h, rename) for h in column_names(member)]
            somewhere |= set(resolve_columns(shown, fields, member.label, format_name)[0])
        somewhere &= fillable
    for member in source.members:
        header = column_names(member)
        shown = [_renamed(h, rename) for h in header]
        found, units = resolve_columns(shown, fields, member.label, format_name)
        fill = [f.name for f in fields if f.name in somewhere and f.name not in found]
        if not raw.columns:
            raw.columns, raw.units, raw.all_columns = found, units, shown
        back = dict(zip(shown, header, strict=True))
        present = [f for f in fields if f.name in found]
        for f in fields:
            if f.name not in found and f.name not in somewhere:
                lacking.setdefault(f.name, member.label)
        late = [f for f in present if f.name in lacking]
        if late:  # an earlier table lacks a column this one has
            raise TrajectoryError(
                lacking[late[0].name],
                f"missing column(s) {', '.join(f.aliases[0] for f in late)} "
                "that other tables of this source have",
            )
        src_cols = [back[found[f.name]] for f in present]
        starts.append(offset)
        raw.member_labels.append(member.label)
        batches = _member_batches(member, present, src_cols, found)
        for f in present:
            if f.name not in raw.columns:
                raw.columns[f.name] = found[f.name]
        n_member = 0
        mark = acc.mark()
        reserve = functools.partial(_reserve_after, acc, offset)
        for batch_offset, converted in batches(coder, reserve):
            if batch_offset < 0:  # the member is read again (as text): drop its rows so far
                acc.truncate(mark)
                n_member = 0
                continue
            for name, values in converted.items():
                acc.append(name, values)
            del converted
            for name in fill:
                acc.append(name, np.full(batch_offset - n_member, np.nan))
            n_member = batch_offset
        # fields missing from this member but present in others
        missing = [
            f for f in fields if f.name not in found and f.name not in somewhere and acc.has(f.name)
        ]
        if missing:
            raise TrajectoryError(
                member.label,
                f"missing column(s) {', '.join(f.aliases[0] for f in missing)} "
                "that other tables of this source have",
            )
        offset += n_member
    raw.member_starts = np.asarray(starts, dtype=np.int64)
    raw.num_rows = offset
    if offset == 0:
        raise TrajectoryError(source.label, "no data rows (only a header)")
    for f in fields:
        if not acc.has(f.name):
            continue
        if f.kind == "id":
            whole = acc.whole(f.name)
            if whole is not None and whole.dtype != object:
                raw.values[f.name], raw.id_labels = np.asarray(whole, dtype=np.int64), {}
            else:
                raw.values[f.name], raw.id_labels = coder.finish(acc.pop_parts(f.name))
        else:
            whole = acc.whole(f.name)
            if whole is None:
                chunks = acc.pop_parts(f.name)
                whole = chunks[0] if len(chunks) == 1 else np.concatenate(chunks)
                del chunks
            raw.values[f.name] = whole
        acc.release(f.name)
    return raw


def _renamed(name: str, rename: dict[str, str] | None) -> str:
    if not rename:
        return name
    if name in rename:
        return rename[name]
    low = {k.lower(): v for k, v in rename.items()}
    return low.get(name.lower(), name)


def _member_batches(
    member: TableMember, present: list[Field], src_cols: list[str], found: dict[str, str]
) -> Callable[
    [IdCoder, Callable[[int], None]], Iterable[tuple[int, dict[str, NDArray[np.generic]]]]
]:
    """A generator factory over converted batches of one member.

    CSV numbers are first parsed natively as float64 (fast); a value that does not parse makes
    the member be read again with those columns as text, which locates the row: the generator
    then yields ``(-1, {})`` before the member's batches again. Each batch's row end comes
    with its converted arrays; ``reserve`` is told the member's (estimated) row count first.
    """

    def convert(batch: pa.RecordBatch, row0: int, coder: IdCoder) -> dict[str, NDArray[np.generic]]:
        out: dict[str, NDArray[np.generic]] = {}
        for f, col in zip(present, src_cols, strict=True):
            arr = batch.column(col)
            if isinstance(arr, pa.ChunkedArray):
                arr = arr.combine_chunks()

            def fail(row: int | None, msg: str, col: str = found[f.name]) -> TrajectoryError:
                return TrajectoryError(
                    member.label, msg, column=col, row=None if row is None else row0 + row + 1
                )

            if f.kind == "id":
                out[f.name] = coder.encode(arr, fail)
            elif f.kind == "text":
                out[f.name] = np.asarray(
                    _decoded(arr).cast(pa.string()).to_numpy(zero_copy_only=False), dtype=object
                )
            else:
                v = to_float(arr, fail)
                bad = ~np.isfinite(v)
                if f.positive:
                    bad |= v <= 0.0
                if bad.any():
                    i = int(np.flatnonzero(bad)[0])
                    what = (
                        "is empty"
                        if np.isnan(v[i]) and arr.is_null().to_numpy(zero_copy_only=False)[i]
                        else f"is {float(v[i])!r}"
                    )
                    need = "a positive size" if f.positive else "a finite number"
                    raise fail(i, f"value {what}; expected {need}")
                out[f.name] = v
        return out

    def gen(
        coder: IdCoder, reserve: Callable[[int], None]
    ) -> Iterable[tuple[int, dict[str, NDArray[np.generic]]]]:
        pairs = list(zip(present, src_cols, strict=True))
        numeric = {c: pa.float64() for f, c in pairs if f.kind in ("float", "id")}
        text = {c: pa.string() for f, c in pairs if f.kind == "text"}
        if member.kind == "csv":
            row0 = 0
            try:
                for batch in iter_batches(member, src_cols, {**numeric, **text}):
                    if row0 == 0:
                        reserve(_csv_rows_estimate(member, batch.num_rows))
                    converted = convert(batch, row0, coder)
                    row0 += batch.num_rows
                    del batch
                    yield row0, converted
            except pa.ArrowInvalid:
                yield -1, {}  # the caller drops the rows of this member read so far
                row0 = 0
                as_text = {c: pa.string() for c in src_cols}
                for batch in iter_batches(member, src_cols, as_text):
                    converted = convert(batch, row0, coder)
                    row0 += batch.num_rows
                    del batch
                    yield row0, converted
            return
        reserve(table_rows(member))
        row0 = 0
        for batch in iter_batches(member, src_cols):
            converted = convert(batch, row0, coder)
            row0 += batch.num_rows
            del batch
            yield row0, converted

    return gen


def _csv_rows_estimate(member: TableMember, first_rows: int) -> int:
    """Rows of a CSV member from its size and its first block's rows (2% over)."""
    if member.data is not None:
        size = len(member.data)
    elif member.path is not None:
        try:
            size = os.path.getsize(member.path)
        except OSError:
            return first_rows
    else:  # pragma: no cover - a CSV member is a file or bytes
        return first_rows
    block = min(size, CSV_BLOCK_BYTES)
    return int(first_rows * (size / max(block, 1)) * 1.02) + 64
