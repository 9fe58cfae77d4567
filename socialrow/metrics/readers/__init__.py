"""Readers of recorded trajectories: highD, inD/rounD/exiD, NGSIM, INTERACTION, Argoverse 2,
ScenarioNet, CommonRoad, generic tables.

Every reader returns :class:`Trajectories`, socialrow's canonical frame (one row per vehicle
and frame, sorted by frame then vehicle id; see :mod:`socialrow.metrics.readers.canonical`),
and raises :class:`TrajectoryError` — a :class:`ValueError` whose one-line message names the
file, column and row — on anything it cannot read faithfully.

>>> from socialrow.metrics.readers import read_trajectories
>>> tr = read_trajectories("tracks.csv")            # doctest: +SKIP
>>> tr.info.format, tr.info.detected, tr.num_rows     # doctest: +SKIP
('highd', True, 1048575)

``format="auto"`` picks the format from the columns (``.xml`` → CommonRoad) and records the
choice in ``info.format`` / ``info.detected``; the readers never print: every default assumed
for something the file lacks (frame rate, units, sizes, headings, lanes) is one line of
``info.warnings`` (the CLI prints them on stderr).

Road-user types (``Trajectories.agent_type``, codes of
:data:`socialrow.metrics.road_users.ROAD_USER_TYPES`) come from the data where it has them;
the scene's lane map (``Trajectories.lane_map``) from the format (CommonRoad, ScenarioNet),
the ``map=`` argument, or the one map file (``*.osm``, ``log_map_archive_*.json``) beside the
recording (see :func:`read_trajectories`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, TypeAlias

import numpy as np
import pyarrow as pa

from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers.canonical import (
    CANONICAL_COLUMNS,
    ReadInfo,
    Trajectories,
    finalize,
)
from socialrow.metrics.readers.columns import read_fields
from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.formats import (
    ALL_FORMATS,
    DEFAULT_LENGTH_M,
    DEFAULT_WIDTH_M,
    FEET_TO_M,
    FIELDS,
    FILLABLE,
    TABLE_FORMATS,
    Prepared,
    detect_table_format,
    prepare,
    signature_text,
)
from socialrow.metrics.readers.sources import (
    Source,
    column_names,
    map_beside,
    resolve_source,
    table_source,
)

__all__ = [
    "ALL_FORMATS",
    "CANONICAL_COLUMNS",
    "DEFAULT_LENGTH_M",
    "DEFAULT_WIDTH_M",
    "FEET_TO_M",
    "ReadInfo",
    "Trajectories",
    "TrajectoryError",
    "detect_format",
    "parse_columns",
    "read_trajectories",
]

TrajectorySource: TypeAlias = str | os.PathLike[str] | pa.Table | Mapping[str, Any]
"""A path (file, archive, folder), a pyarrow table, or a mapping of column → array."""


def parse_columns(text: str | Mapping[str, str] | None) -> dict[str, str]:
    """Parses a column mapping ``"old=new,old2=new2"`` (the CLI's ``--columns``).

    Raises:
        TrajectoryError: on an entry without ``=``.
    """
    if text is None:
        return {}
    if isinstance(text, Mapping):
        return {str(k): str(v) for k, v in text.items()}
    out: dict[str, str] = {}
    for item in text.split(","):
        if not item.strip():
            continue
        old, sep, new = item.partition("=")
        if not sep or not old.strip() or not new.strip():
            raise TrajectoryError("--columns", f"entry {item.strip()!r} is not old=new")
        out[old.strip()] = new.strip()
    return out


def _as_source(source: TrajectorySource) -> Source:
    if isinstance(source, pa.Table):
        return table_source(source)
    if isinstance(source, Mapping):
        try:
            table = pa.table({k: np.asarray(v) for k, v in source.items()})
        except (pa.ArrowException, ValueError, TypeError) as exc:
            raise TrajectoryError(
                "<table>", f"not a table of equal-length columns ({exc})"
            ) from None
        return table_source(table)
    return resolve_source(source)


def detect_format(source: TrajectorySource, columns: Mapping[str, str] | str | None = None) -> str:
    """The format ``format="auto"`` would read a source as.

    Args:
        source: a path, pyarrow table or column mapping.
        columns: renaming applied before detection (``{"old": "new"}``).

    Returns:
        One of ``highd``, ``ngsim``, ``interaction``, ``generic``, ``ind``, ``exid``
        (``round`` is never detected: it reads as ``ind``), ``av2``, ``scenarionet``,
        ``commonroad``.

    Raises:
        TrajectoryError: when no format matches (the message lists what each needs).
    """
    return _detect(_as_source(source), parse_columns(columns))


def _detect(src: Source, rename: dict[str, str]) -> str:
    if src.xml_path is not None:
        return "commonroad"
    if src.pickle_path is not None:
        return "scenarionet"
    names = column_names(src.members[0])
    shown = [rename.get(n, n) for n in names]
    fmt = detect_table_format(shown)
    if fmt is None:
        raise TrajectoryError(
            src.members[0].label,
            f"cannot tell the format from the columns {', '.join(names)}; formats need: "
            f"{signature_text()}; pass format= and/or columns=old=new",
        )
    return fmt


_RELEASE_ROWS = 1 << 20
"""Rows from which the reader hands pyarrow's freed parse buffers back to the system: a large
table's would otherwise stay resident beside its NumPy copy, while a small table's are
reused by the next read (handing them back cost ~150 page faults, ~0.4 ms, a 10k-row read)."""


def read_trajectories(
    source: TrajectorySource,
    format: str = "auto",
    *,
    columns: Mapping[str, str] | str | None = None,
    units: str = "auto",
    frame_rate_hz: float | None = None,
    default_length_m: float = DEFAULT_LENGTH_M,
    default_width_m: float = DEFAULT_WIDTH_M,
    heading_window_s: float = 1.0,
    map: str | os.PathLike[str] | LaneMap | None = None,
) -> Trajectories:
    """Reads a recording into socialrow's canonical frame.

    Args:
        source: a CSV/Parquet file, a CommonRoad ``.xml``, a ScenarioNet ``.pkl``, a folder
            or archive (zip, tar, tar.gz) of tables forming one recording, a pyarrow table,
            or a mapping of column name → array (generic columns).
        format: ``auto``, ``highd``, ``ngsim``, ``interaction``, ``generic``, ``ind``,
            ``round``, ``exid``, ``av2``, ``scenarionet`` or ``commonroad``.
        columns: renaming of source columns applied first, ``{"old": "new"}`` or
            ``"old=new,..."``; e.g. ``{"car": "vehicle_id", "t": "t_s"}`` for a generic table.
        units: ``auto``, ``m`` or ``ft``: the length unit of positions, sizes and speeds
            (``auto``: feet for NGSIM's own ``Local_X``-style names, else metres, or what a
            ``(m)``/``(ft)`` suffix on the column names says).
        frame_rate_hz: frames per second where the data has no time column (else highD's
            ``NN_recordingMeta.csv`` or 25, NGSIM: 10, INTERACTION: 10, generic: 10, each
            with a warning).
        default_length_m: length of vehicles whose size the data lacks [m].
        default_width_m: width of vehicles whose size the data lacks [m].
        heading_window_s: span of the central difference deriving heading/speed from motion
            where the data has neither [s].
        map: the scene's lane map: a :class:`~socialrow.metrics.lane_map.LaneMap`, or a map
            file read with :func:`socialrow.metrics.readers.maps.read_map` (either replaces a
            map the format carries); ``None``: the format's map, else the one ``*.osm`` or
            ``log_map_archive_*.json`` beside the recording (in the folder, or the file's
            folder; an Argoverse 2 scenario takes its own), with the note ``map: <file>``
            (a warning where it cannot be read); ``"none"``: no map file is looked for.

    Returns:
        The canonical recording; ``info`` says what was read and done, and
        ``info.warnings`` every default assumed for what the data lacks.

    Raises:
        TrajectoryError: on an unknown format, a missing file, a file that is not a table,
            missing columns, bad values, duplicate rows, or time going backwards.
    """
    if format not in ALL_FORMATS:
        raise TrajectoryError(
            str(source) if isinstance(source, str | os.PathLike) else "<table>",
            f"unknown format {format!r}; choose one of {', '.join(ALL_FORMATS)}",
        )
    if frame_rate_hz is not None and not (np.isfinite(frame_rate_hz) and frame_rate_hz > 0):
        raise TrajectoryError("frame_rate_hz", f"must be > 0, got {frame_rate_hz}")
    if not (default_length_m > 0 and default_width_m > 0):
        raise TrajectoryError("default size", "default_length_m and default_width_m must be > 0")
    rename = parse_columns(columns)
    src = _as_source(source)
    detected = format == "auto"
    fmt = _detect(src, rename) if detected else format
    if fmt == "commonroad":
        if src.xml_path is None:
            raise TrajectoryError(src.label, "format 'commonroad' needs a CommonRoad .xml file")
        from socialrow.metrics.readers.commonroad import read_commonroad

        prepared = read_commonroad(src.xml_path)
        _attach_map(prepared, source, map)
        return finalize(
            prepared,
            source=src.label,
            detected=detected,
            heading_window_s=heading_window_s,
            lane_source="lanelets" if (prepared.lane_id >= 0).any() else "none",
        )
    if fmt == "scenarionet":
        if src.pickle_path is None:
            raise TrajectoryError(src.label, "format 'scenarionet' needs a ScenarioNet .pkl file")
        from socialrow.metrics.readers.scenarionet import read_scenarionet

        prepared = read_scenarionet(
            src.pickle_path,
            frame_rate_hz=frame_rate_hz,
            default_size_m=(default_length_m, default_width_m),
        )
        _attach_map(prepared, source, map)
        return finalize(
            prepared, source=src.label, detected=detected, heading_window_s=heading_window_s
        )
    if src.xml_path is not None:
        raise TrajectoryError(src.label, f"an XML scenario cannot be read as format {fmt!r}")
    if src.pickle_path is not None:
        raise TrajectoryError(src.label, f"a .pkl scenario cannot be read as format {fmt!r}")
    assert fmt in TABLE_FORMATS
    raw = read_fields(src, FIELDS[fmt], fmt, rename, FILLABLE.get(fmt, frozenset()))
    if raw.num_rows >= _RELEASE_ROWS:  # the parsed batches are numpy arrays now
        pa.default_memory_pool().release_unused()
    prepared = prepare(
        raw,
        fmt,
        label=src.label,
        units=units,
        frame_rate_hz=frame_rate_hz,
        default_size_m=(default_length_m, default_width_m),
    )
    raw.values.clear()  # the prepared arrays are all that is needed from here on
    _attach_map(prepared, source, map)
    return finalize(
        prepared, source=src.label, detected=detected, heading_window_s=heading_window_s
    )


def _read_map(path: str | os.PathLike[str]) -> LaneMap:
    """A map file's lanes (:func:`socialrow.metrics.readers.maps.read_map`, imported here:
    only a recording with a map needs it)."""
    from socialrow.metrics.readers.maps import read_map

    return read_map(path)


def _attach_map(
    prepared: Prepared,
    source: TrajectorySource,
    given: str | os.PathLike[str] | LaneMap | None,
) -> None:
    """Sets ``prepared.lane_map`` from the ``map`` argument or the map file beside the source.

    Raises:
        TrajectoryError: where a map given by path cannot be read.
    """
    if isinstance(given, LaneMap):
        prepared.lane_map = given
        prepared.notes.append(f"map: {given.source}")
        return
    if isinstance(given, str) and given.lower() == "none":
        return
    if given is not None:
        path = os.fspath(given)
        try:
            prepared.lane_map = _read_map(path)
        except ImportError:
            raise TrajectoryError(
                path, "reading a map file needs socialrow.metrics.readers.maps"
            ) from None
        except TrajectoryError:
            raise
        except (ValueError, OSError) as exc:
            raise TrajectoryError(path, f"cannot read the map ({exc})") from None
        prepared.notes.append(f"map: {path}")
        return
    if prepared.lane_map is not None or not isinstance(source, str | os.PathLike):
        return
    found = map_beside(source)
    if found is None:
        return
    try:
        prepared.lane_map = _read_map(found)
    except ImportError:
        prepared.notes.append(f"map: {found} not read (no map reader in this installation)")
        return
    except (ValueError, OSError) as exc:  # TrajectoryError is a ValueError
        prepared.warnings.append(
            f"map {found} beside the recording not read ({exc}); give map= or map='none'"
        )
        return
    prepared.notes.append(f"map: {found}")
