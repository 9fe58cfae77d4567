"""socialrow's canonical trajectory frame and the checks and repairs that lead to it.

Every reader ends in :class:`Trajectories`: one row per (vehicle, frame), sorted by frame then
vehicle id, with the columns of :data:`CANONICAL_COLUMNS`:

=================  =====  ==========================================================
column             unit   meaning
=================  =====  ==========================================================
``vehicle_id``     –      integer id (text ids are numbered, see ``info.id_labels``)
``frame``          –      integer frame number; frames are ``dt_s`` apart
``t_s``            s      time
``x_m``, ``y_m``   m      centre of the vehicle
``heading_rad``    rad    heading in [-π, π] (from the data, its velocity, or its motion)
``speed_mps``      m/s    speed (from the data, its velocity, or its motion)
``length_m``       m      length along the heading, > 0
``width_m``        m      width across the heading, > 0
``lane_id``        –      lane from the data, ``-1`` where the data has none
``agent_type``     –      road-user type code (:data:`~socialrow.metrics.road_users.
                          ROAD_USER_TYPES`; 0 = ``car``, every row of a recording
                          without types)
=================  =====  ==========================================================

Besides the columns, :attr:`Trajectories.lane_map` carries the scene's lane map where the
format has one or a map file lies beside the recording (``None`` otherwise).

Checks and repairs (each a :class:`TrajectoryError` naming file, column and row, or a note in
``info``):

* rows in any order are **sorted** (by vehicle and frame to derive motion, then by frame and
  vehicle); two rows of one vehicle for one frame (or one time) are **refused**;
* a time column that goes backwards while frames go forwards is refused;
* headings missing from the data come from the velocity vector, or else from the motion over
  ``heading_window_s`` (central difference); while a vehicle stands still it keeps its last
  heading; speeds missing come from the velocity vector or the same central difference
  (from the motion: a warning where the format has a column that would have given them);
  headings given outside [-π, π] are wrapped into it (the others are kept bit for bit);
* a vehicle seen in a single frame is kept (it has no motion: speed 0 unless the data gives
  one) and listed in ``info.warnings``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar, cast

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.formats import FRAME_RATE_HINT, Prepared, column_of
from socialrow.metrics.road_users import ROAD_USER_TYPES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CANONICAL_COLUMNS: tuple[str, ...] = (
    "vehicle_id",
    "frame",
    "t_s",
    "x_m",
    "y_m",
    "heading_rad",
    "speed_mps",
    "length_m",
    "width_m",
    "lane_id",
    "agent_type",
)

MIN_HEADING_SPEED_MPS = 0.5
"""Below this speed a velocity vector's direction is not trusted as heading [m/s]."""
MIN_HEADING_DISPLACEMENT_M = 0.25
"""Below this displacement over the heading window the motion gives no heading [m]."""


@dataclass(frozen=True)
class ReadInfo:
    """What a reader did.

    Attributes:
        source: the path (or ``"<table>"``) read.
        format: the format read (``highd``, ``ngsim``, ``interaction``, ``generic``,
            ``ind``, ``round``, ``exid``, ``av2``, ``scenarionet``, ``commonroad``).
        detected: ``True`` when ``format="auto"`` chose it.
        dt_s: time between frames [s].
        units: ``"m"`` or ``"ft"``: the length unit of the source.
        lane_source: ``"data"`` (a lane column), ``"lanelets"`` (CommonRoad map) or
            ``"none"`` (``lane_id`` is -1; scoring clusters lateral positions).
        time_origin_s: subtracted from the source's clock (NGSIM ``Global_Time``) [s].
        num_rows: rows read.
        num_vehicles: distinct vehicles.
        num_frames: distinct frames.
        notes: conversions applied (coordinate swaps, unit conversion, frame alignment …).
        warnings: one line per default assumed for what the data lacks (frame rate, units,
            sizes, headings or speeds from motion, lanes), naming the missing column, the
            value assumed and how to give it; and single-frame or never-moving vehicles.
        id_labels: vehicle id → the source's text id, when ids were text.
        types: the road-user types present (names of
            :data:`~socialrow.metrics.road_users.ROAD_USER_TYPES`, in code order).
    """

    source: str
    format: str
    detected: bool
    dt_s: float
    units: str
    lane_source: str
    time_origin_s: float
    num_rows: int
    num_vehicles: int
    num_frames: int
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    id_labels: Mapping[int, str] = field(default_factory=dict)
    types: tuple[str, ...] = ("car",)


def _no_types() -> IntArray:
    return np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class Trajectories:
    """A recording in socialrow's canonical frame (see the module docstring).

    All arrays have shape ``(R,)`` and are sorted by ``(frame, vehicle_id)``.

    Attributes:
        agent_type: ``(R,)`` road-user type codes
            (:data:`~socialrow.metrics.road_users.ROAD_USER_TYPES`); left out, every row is
            a car (0).
        lane_map: the scene's lane map, or ``None``.
    """

    vehicle_id: IntArray
    frame: IntArray
    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    speed_mps: FloatArray
    length_m: FloatArray
    width_m: FloatArray
    lane_id: IntArray
    info: ReadInfo
    agent_type: IntArray = field(default_factory=_no_types)
    lane_map: LaneMap | None = None

    def __post_init__(self) -> None:
        n = self.vehicle_id.shape[0]
        if self.agent_type.shape[0] != n:
            if self.agent_type.shape[0]:
                raise ValueError(f"agent_type has {self.agent_type.shape[0]} rows, not {n}")
            object.__setattr__(self, "agent_type", np.zeros(n, dtype=np.int64))

    @property
    def num_rows(self) -> int:
        """R, the number of (vehicle, frame) rows."""
        return int(self.vehicle_id.shape[0])

    def frame_starts(self) -> IntArray:
        """Row index where each distinct frame starts, plus ``R`` at the end: ``(F + 1,)``."""
        if self.num_rows == 0:
            return np.zeros(1, dtype=np.int64)
        cut = np.flatnonzero(np.diff(self.frame)) + 1
        return np.concatenate([[0], cut, [self.num_rows]]).astype(np.int64)

    def to_arrow(self) -> pa.Table:
        """The canonical columns as a pyarrow table (info in the schema metadata)."""
        arrays = [pa.array(getattr(self, c)) for c in CANONICAL_COLUMNS]
        meta = {"socialrow.format": self.info.format, "socialrow.source": self.info.source}
        return pa.Table.from_arrays(arrays, names=list(CANONICAL_COLUMNS), metadata=meta)

    def with_lanes(self, lane_id: IntArray, lane_source: str) -> Trajectories:
        """A copy with other lane ids (e.g. from lateral clustering)."""
        from dataclasses import replace

        return replace(self, lane_id=lane_id, info=replace(self.info, lane_source=lane_source))


def _segments(sorted_vcode: IntArray) -> tuple[IntArray, IntArray]:
    """Per-row start and end (exclusive) of each row's vehicle segment in vehicle order."""
    n = sorted_vcode.shape[0]
    cut = np.flatnonzero(np.diff(sorted_vcode)) + 1
    starts = np.concatenate([[0], cut]).astype(np.int64)
    ends = np.concatenate([cut, [n]]).astype(np.int64)
    lengths = ends - starts
    return np.repeat(starts, lengths), np.repeat(ends, lengths)


def _fill_within(
    values: FloatArray, valid: NDArray[np.bool_], start: IntArray, end: IntArray
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Forward-fills invalid entries from the same segment, then back-fills the leading ones.

    Returns:
        The filled values and whether each entry could be filled.
    """
    n = values.shape[0]
    ar = np.arange(n)
    fwd = np.where(valid, ar, -1)
    np.maximum.accumulate(fwd, out=fwd)
    ok_f = fwd >= start
    bwd = np.where(valid, ar, n)
    bwd = np.minimum.accumulate(bwd[::-1])[::-1]
    ok_b = bwd < end
    src = np.where(ok_f, fwd, np.where(ok_b, bwd, 0))
    return values[src], ok_f | ok_b


def _dominant_axis(heading: FloatArray, weight: FloatArray) -> float:
    """Axial (mod π) mean direction of headings [rad]."""
    if heading.size == 0:
        return 0.0
    z = np.sum(weight * np.exp(2j * heading))
    return float(np.angle(z) / 2.0) if abs(z) > 0 else 0.0


def finalize(
    p: Prepared,
    *,
    source: str,
    detected: bool,
    heading_window_s: float = 1.0,
    lane_source: str | None = None,
) -> Trajectories:
    """Sorts, checks and completes a prepared recording.

    The prepared arrays are released as soon as their sorted copies exist, so that the peak
    memory stays a small multiple of the canonical table.

    Args:
        p: the prepared recording (any row order); its arrays are consumed.
        source: label for ``info.source``.
        detected: whether the format was auto-detected.
        heading_window_s: span of the central difference that derives heading and speed from
            motion [s].
        lane_source: overrides ``info.lane_source``.

    Returns:
        The canonical recording.

    Raises:
        TrajectoryError: on duplicate (vehicle, frame) rows, time going backwards within a
            vehicle, or times off the frame grid.
    """
    raw = p.raw
    n = p.vehicle_id.shape[0]
    vid = p.vehicle_id
    vmin = int(vid.min())
    vrange = int(vid.max()) - vmin + 1
    warnings = list(p.warnings)
    notes = list(p.notes)
    time_col = "time" if "time" in raw.columns else None
    lane_given = bool((p.lane_id >= 0).any())
    assert p.t_s is not None

    # 1. vehicle order, frames, time checks
    order: IntArray | None  # None: the rows are in that order already
    if p.frames_from_time:
        order = np.lexsort((p.t_s, vid))
        vid_v = vid[order]
        t_v = p.t_s[order]
        same = vid_v[1:] == vid_v[:-1]
        _check_duplicates(raw, order, same & (t_v[1:] == t_v[:-1]), vid_v, t_v, "time", "time")
        dt = _mode_step(np.diff(t_v)[same], p, warnings)
        grid = (t_v - float(p.t_s.min())) / dt
        frame_v = np.round(grid).astype(np.int64)
        bad = np.flatnonzero(np.abs(grid - frame_v) > 0.25)
        del grid
        if bad.size:
            i = int(order[bad[0]])
            raise raw.error(
                time_col,
                i,
                f"time {p.t_s[i] + p.time_origin_s:.6g} s is off the {dt:g} s frame grid "
                "(irregular sampling is not supported)",
            )
    else:
        assert p.frame is not None
        frame = p.frame.astype(np.int64)
        p.frame = None
        fmin = int(frame.min())
        span = int(frame.max()) - fmin + 1
        if vrange * span < 2**62:
            key = (vid - vmin) * span + (frame - fmin)
            # Recordings mostly come sorted by vehicle and frame (highD's, NGSIM's and
            # INTERACTION's tracks): strictly increasing keys need no sort and no gathers.
            order = None if bool((key[1:] > key[:-1]).all()) else _key_order(key, vid, frame)
            del key
        else:  # pragma: no cover - astronomically sparse ids and frames
            order = np.lexsort((frame, vid))
        vid_v = _take(vid, order)
        frame_v = _take(frame, order)
        del frame
        same = vid_v[1:] == vid_v[:-1]
        if order is not None:
            _check_duplicates(
                raw, order, same & (frame_v[1:] == frame_v[:-1]), vid_v, frame_v, "frame", "frame"
            )
        t_v = _take(p.t_s, order)
        if time_col is not None:
            back = np.flatnonzero(same & (t_v[1:] <= t_v[:-1]))
            if back.size:
                k = int(back[0])
                raise raw.error(
                    time_col,
                    k + 1 if order is None else int(order[k + 1]),
                    f"time goes backwards for vehicle {_shown(raw, vid_v[k])}: frame "
                    f"{frame_v[k + 1]} at {t_v[k + 1]:.6g} s after frame {frame_v[k]} at "
                    f"{t_v[k]:.6g} s",
                )
        if p.frame_rate_hz is not None and time_col is None:
            dt = 1.0 / p.frame_rate_hz
        else:
            dframe = np.diff(frame_v)[same]
            dt = _mode_step(np.diff(t_v)[same] / np.maximum(dframe, 1), p, warnings)
            del dframe
    p.t_s = None
    p.vehicle_id = _EMPTY_INT
    del vid
    if order is not None and np.any(order[1:] < order[:-1]):
        notes.append("rows sorted by vehicle and frame")

    # 2. motion-derived quantities, in vehicle order
    from socialrow.metrics.kernels import motion_window  # compiled: imported when needed

    x_v = _take(p.x_m, order)
    y_v = _take(p.y_m, order)
    p.x_m = p.y_m = _EMPTY
    k = max(1, round(heading_window_s / (2.0 * dt)))
    # central differences within each vehicle, and which rows are their vehicle's only one
    dx, dy, dtt, disp, single = motion_window(vid_v, x_v, y_v, t_v, k)
    if p.speed_mps is not None:
        speed_v = _take(p.speed_mps, order)
    elif p.vx_mps is not None and p.vy_mps is not None:
        speed_v = np.hypot(_take(p.vx_mps, order), _take(p.vy_mps, order))
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            speed_v = np.where(dtt > 0, disp / np.where(dtt > 0, dtt, 1.0), 0.0)
        _derived(p.format, "speed", f"central difference over {2 * k * dt:g} s", notes, warnings)
    p.speed_mps = None
    del dtt
    given_heading: FloatArray | None = None
    if p.heading_rad is not None:
        given_heading = np.asarray(_take(p.heading_rad, order), dtype=np.float64)
        gaps = np.isnan(given_heading)
        if not gaps.any():
            heading_v = given_heading
            given_heading = None
    if p.heading_rad is None or given_heading is not None:
        # no heading column, or one with gaps (a member of the source without it, e.g.
        # INTERACTION's pedestrian file beside the vehicles'): derived where it lacks
        valid = disp >= MIN_HEADING_DISPLACEMENT_M
        heading_v = np.arctan2(dy, dx)
        if p.vx_mps is not None and p.vy_mps is not None:
            vx, vy = _take(p.vx_mps, order), _take(p.vy_mps, order)
            valid_v = np.hypot(vx, vy) >= MIN_HEADING_SPEED_MPS
            heading_v = np.where(valid_v, np.arctan2(vy, vx), heading_v)
            valid |= valid_v
            del vx, vy, valid_v
            notes.append("heading from the velocity vector")
        else:
            _derived(
                p.format, "heading", f"central difference over {2 * k * dt:g} s", notes, warnings
            )
        if given_heading is not None:
            known = ~np.isnan(given_heading)
            heading_v = np.where(known, given_heading, heading_v)
            valid |= known
            del given_heading, known
        if not valid.all():
            start, end = _segments(vid_v)
            heading_v, filled = _fill_within(heading_v, valid, start, end)
            del start, end
            if not filled.all():
                axis = _dominant_axis(heading_v[filled], np.ones(int(filled.sum())))
                heading_v = np.where(filled, heading_v, axis)
                still = np.unique(vid_v[~filled])
                heading_col = column_of(p.format, "heading")
                warnings.append(
                    f"{still.size} vehicle(s) never move (e.g. {_shown(raw, still[0])}): "
                    "heading assumed along the road's dominant direction"
                    + (f"; give {heading_col}" if heading_col else "")
                )
        del valid
    given = p.heading_rad is not None
    p.heading_rad = p.vx_mps = p.vy_mps = None
    del dx, dy, disp
    if given:  # into [-π, π]; derived headings (arctan2's, the dominant axis) are already
        out = np.flatnonzero(np.abs(heading_v) > np.pi)
        if out.size:
            heading_v = heading_v.copy()  # (may be the prepared array)
            heading_v[out] = np.arctan2(np.sin(heading_v[out]), np.cos(heading_v[out]))
    length_v = _take(p.length_m, order)
    p.length_m = _EMPTY
    if p.position_reference == "front":
        x_v = x_v - 0.5 * length_v * np.cos(heading_v)  # (x_v may be the prepared array)
        y_v = y_v - 0.5 * length_v * np.sin(heading_v)
    singles = np.unique(vid_v[single])
    del single
    if singles.size:
        warnings.append(
            f"{singles.size} vehicle(s) seen in a single frame (e.g. {_shown(raw, singles[0])}): "
            "no motion to score for them"
        )
    num_vehicles = 1 + int(np.count_nonzero(~same)) if n else 0
    del same

    # 3. canonical order: frame, then vehicle
    # Rows are in (vehicle, frame) order with unique pairs, so a stable sort by frame alone
    # gives the (frame, vehicle) permutation (a counting sort where the frames span little).
    from socialrow.metrics.batch import stable_argsort  # compiled: imported when needed

    final = stable_argsort(frame_v)
    frame_out = frame_v[final]
    del frame_v
    source_row = final if order is None else order[final]
    del order
    width_out = np.asarray(p.width_m[source_row], dtype=np.float64)
    p.width_m = _EMPTY
    lane_out = p.lane_id[source_row].astype(np.int64, copy=False)
    p.lane_id = _EMPTY_INT
    if p.agent_type is None:
        type_out = np.zeros(n, dtype=np.int64)
    else:
        type_out = np.asarray(p.agent_type, dtype=np.int64)[source_row]
        p.agent_type = None
    present = np.flatnonzero(np.bincount(type_out, minlength=len(ROAD_USER_TYPES)))
    types = tuple(ROAD_USER_TYPES[int(c)] for c in present)
    del source_row
    # Each column's canonical copy replaces its vehicle-order one at once, so that the block
    # just freed serves the next copy: the peak memory holds one spare column instead of
    # seven (~0.5 GB less fresh memory to fault in at 10M rows; the same bits).
    vehicle_out = vid_v[final]
    del vid_v
    t_out = t_v[final]
    del t_v
    x_out = x_v[final]
    del x_v
    y_out = y_v[final]
    del y_v
    heading_out = heading_v[final]
    del heading_v
    speed_out = np.asarray(speed_v[final], dtype=np.float64)
    del speed_v
    length_out = length_v[final]
    del length_v, final
    info = ReadInfo(
        source=source,
        format=p.format,
        detected=detected,
        dt_s=float(dt),
        units=p.units,
        lane_source=lane_source or ("data" if lane_given else "none"),
        time_origin_s=p.time_origin_s,
        num_rows=n,
        num_vehicles=num_vehicles,
        num_frames=1 + int(np.count_nonzero(np.diff(frame_out))) if n else 0,
        notes=tuple(dict.fromkeys(notes)),
        warnings=tuple(dict.fromkeys(warnings)),
        id_labels=dict(raw.id_labels),
        types=types,
    )
    return Trajectories(
        vehicle_id=vehicle_out,
        frame=frame_out,
        t_s=t_out,
        x_m=x_out,
        y_m=y_out,
        heading_rad=heading_out,
        speed_mps=speed_out,
        length_m=length_out,
        width_m=width_out,
        lane_id=lane_out,
        info=info,
        agent_type=type_out,
        lane_map=p.lane_map,
    )


_A = TypeVar("_A", bound=NDArray[Any])
_EMPTY = np.zeros(0)
_EMPTY_INT = np.zeros(0, dtype=np.int64)


def _key_order(key: IntArray, vid: IntArray, frame: IntArray) -> IntArray:
    """``np.argsort(key, kind="stable")`` of the (vehicle, frame) keys: where the frames never
    decrease (recordings sorted by frame, e.g. Argoverse's and junction exports) a stable sort
    by vehicle alone gives the same permutation — rows of one vehicle keep their (frame) order
    — and vehicle ids span little, which takes a counting sort (several times faster than
    NumPy's merge sort of 64-bit keys)."""
    if bool((frame[1:] >= frame[:-1]).all()):
        from socialrow.metrics.batch import stable_argsort  # compiled: imported when needed

        return stable_argsort(vid)
    return np.argsort(key, kind="stable")


def _take(values: _A, order: IntArray | None) -> _A:
    """``values[order]``, or ``values`` itself where ``order`` is ``None`` (rows already in
    order)."""
    return values if order is None else cast(_A, values[order])


def _shown(raw: RawTable, vid: int | np.integer) -> object:
    """A vehicle id as the source wrote it."""
    return raw.id_labels.get(int(vid), int(vid))


def _derived(fmt: str, what: str, how: str, notes: list[str], warnings: list[str]) -> None:
    """Records that ``what`` (``"heading"`` or ``"speed"``) came from the motion: a warning
    naming the columns that would have given it where the format has any, else a note."""
    wanted = [c for c in (column_of(fmt, what),) if c]
    vx, vy = column_of(fmt, "vx"), column_of(fmt, "vy")
    if vx and vy:
        wanted.append(f"{vx}/{vy}")
    if not wanted:  # the format never gives it (NGSIM's heading): how it is done
        notes.append(f"{what} from motion ({how})")
        return
    plural = "s" if len(wanted) > 1 or "/" in wanted[0] else ""
    warnings.append(
        f"no {' or '.join(wanted)} column{plural}: {what}s derived from the motion ({how}); "
        f"give {' or '.join(wanted)}"
    )


def _mode_step(steps: FloatArray, p: Prepared, warnings: list[str]) -> float:
    """The most common positive step [s] (the frame period), or ``1 / p.frame_rate_hz``
    (0.1 s without a rate) where no vehicle has two rows, with a warning unless the data or
    the caller gave that rate."""
    pos = steps[steps > 0]
    if pos.size == 0:
        rate_hz = p.frame_rate_hz
        dt = 1.0 / rate_hz if rate_hz else 0.1
        if p.frame_rate_assumed or rate_hz is None:
            warnings.append(
                "no vehicle is seen in two frames, so the times do not tell the frame period: "
                f"assumed {dt:g} s ({1.0 / dt:g} Hz); {FRAME_RATE_HINT}"
            )
        return dt
    rounded = np.round(pos, 6)
    # A value held by more than half of the steps is the mode, and the only one: no sort of
    # every step (np.unique's) where the frame period is that regular, as recordings are.
    first = rounded[0]
    if 2 * int(np.count_nonzero(rounded == first)) > rounded.size:
        return float(first)
    vals, counts = np.unique(rounded, return_counts=True)
    return float(vals[np.argmax(counts)])


def _check_duplicates(
    raw: RawTable,
    order: IntArray,
    dup: NDArray[np.bool_],
    vid_v: IntArray,
    key_v: NDArray[np.generic],
    field_name: str,
    what: str,
) -> None:
    hits = np.flatnonzero(dup)
    if not hits.size:
        return
    k = int(hits[0])
    a, b = sorted((int(order[k]), int(order[k + 1])))
    _label_a, row_a = raw.locate(a)
    _label_b, row_b = raw.locate(b)
    raise raw.error(
        field_name,
        b,
        f"duplicate row: vehicle {_shown(raw, vid_v[k])} has two rows for {what} {key_v[k]} "
        f"(rows {row_a} and {row_b}); remove one",
    )
