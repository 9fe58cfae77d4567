"""The table formats: which columns each reads and how they map to socialrow's frame.

======================  =====================================================================
format                  columns (case-insensitive; a trailing ``(unit)`` is ignored)
======================  =====================================================================
``highd``               ``id, frame, x, y, width, height, xVelocity, yVelocity`` [, ``laneId``]
                        — x, y: upper-left corner of the bounding box [m]; width: length
                        along x, height: width [m]; frame rate ``frame_rate_hz``, or
                        ``frameRate`` of the ``NN_recordingMeta.csv`` beside an
                        ``NN_tracks.csv``, or 25 Hz with a warning.
``ngsim``               ``Vehicle_ID, Frame_ID, Local_X, Local_Y`` [, ``Global_Time`` (ms),
                        ``v_Length, v_Width, v_Vel, Lane_ID``] — Local_Y is the longitudinal
                        axis, so ``x_m = Local_Y`` and ``y_m = Local_X``; positions are the
                        *front* centre of the vehicle; 10 Hz; feet unless the names say
                        metres (``units``).
``interaction``         ``track_id, frame_id, x, y`` [, ``timestamp_ms, vx, vy, psi_rad,
                        length, width, agent_type``] — centre positions [m], 10 Hz.
``generic``             ``vehicle_id, x_m, y_m`` and ``frame`` and/or ``t_s`` [, ``heading_rad,
                        speed_mps, vx_mps, vy_mps, length_m, width_m, lane_id, agent_type``]
                        — centre positions; ``agent_type`` names a road-user type (``car``,
                        ``pedestrian`` …); other names via ``columns={"old": "new"}``.
``ind``, ``round``,     ``trackId, frame, xCenter, yCenter, heading`` [, ``width, length,
``exid``                xVelocity, yVelocity``] of the drone recordings inD, rounD and exiD
                        (:mod:`socialrow.metrics.readers.drone`; read alike) — centre
                        positions [m], heading in degrees; ``class`` from the
                        ``NN_tracksMeta.csv`` beside; frame rate as for highD. Auto-detection
                        says ``exid`` where ``laneletId``/``latLaneCenterOffset`` are present,
                        else ``ind`` (``round`` only when asked for).
``av2``                 Argoverse 2 ``scenario_<id>.parquet``: ``track_id, timestep,
                        position_x, position_y, object_type`` [, ``heading, velocity_x,
                        velocity_y``] (:mod:`socialrow.metrics.readers.av2`) — 10 Hz, no
                        sizes (per-type defaults).
======================  =====================================================================

``scenarionet`` (a ``.pkl`` scenario, :mod:`socialrow.metrics.readers.scenarionet`) and
``commonroad`` (``.xml``) are not tables. Where a format has road-user types (highD's and the
drone recordings' ``class``, ``agent_type``, ``object_type``) they are mapped with
:func:`socialrow.metrics.road_users.type_codes`: an unknown name is refused naming file,
column and row; sizes missing are the per-type
:data:`~socialrow.metrics.road_users.DEFAULT_SIZE_M` (cars: ``default_length_m`` x
``default_width_m``).

Where a file lacks what its format could give, the reader assumes a default and says so in
one warning per file (``info.warnings``) naming the missing column or file, the value assumed
and how to give the real one: the frame rate (no time column; highD without a readable
``frameRate``), the units (NGSIM names without a unit and no lengths to check them, or lengths
that contradict them), the sizes (:data:`DEFAULT_LENGTH_M` x :data:`DEFAULT_WIDTH_M`), headings
and speeds from motion, and lanes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics import road_users
from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers.columns import Field, RawTable, normalize_name
from socialrow.metrics.readers.errors import TrajectoryError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

FEET_TO_M = 0.3048
"""Exact length of the international foot [m]."""
DEFAULT_LENGTH_M = 5.0
"""Length assumed for a vehicle whose size the recording lacks [m]."""
DEFAULT_WIDTH_M = 2.0
"""Width assumed for a vehicle whose size the recording lacks [m]."""
VULNERABLE_SIZE_M = (1.0, 0.8)
"""(length, width) assumed for INTERACTION ``pedestrian/bicycle`` agents without a size [m]."""
HIGHD_FRAME_RATE_HZ = 25.0
"""highD's frame rate, used where no ``NN_recordingMeta.csv`` gives one [Hz]."""
NGSIM_FRAME_RATE_HZ = 10.0
"""NGSIM's frame rate, used where a file has no ``Global_Time`` [Hz]."""
INTERACTION_FRAME_RATE_HZ = 10.0
"""INTERACTION's frame rate, used where a file has no ``timestamp_ms`` [Hz]."""
GENERIC_FRAME_RATE_HZ = 10.0
"""Frame rate assumed for a generic table with frames but no ``t_s`` [Hz]."""

# How to give what a warning says was assumed: the options of ``read_trajectories``,
# ``score_trajectories`` and ``score_files`` (and their ``socialrow score`` flags, where the
# command has one), one phrase each so that every warning words it alike.
FRAME_RATE_HINT = "pass frame_rate_hz= (--frame-rate)"
"""How to give a frame rate the data lacks."""
UNITS_HINT = "give units='m' or units='ft' (--units m|ft)"
"""How to say the length unit of a file."""

DRONE_FORMATS = ("ind", "round", "exid")
"""The drone recordings of the highD family, read alike."""
AV2_FRAME_RATE_HZ = 10.0
"""Argoverse 2's frame rate (``timestep`` x 0.1 s) [Hz]."""
TABLE_FORMATS = ("highd", "ngsim", "interaction", "generic", *DRONE_FORMATS, "av2")
ALL_FORMATS = ("auto", *TABLE_FORMATS, "commonroad", "scenarionet")


def _f(
    name: str, *aliases: str, kind: str = "float", required: bool = False, positive: bool = False
) -> Field:
    return Field(name, aliases, kind, required, positive)  # type: ignore[arg-type]


FIELDS: dict[str, tuple[Field, ...]] = {
    "highd": (
        _f("vehicle_id", "id", kind="id", required=True),
        _f("frame", "frame", required=True),
        _f("x", "x", required=True),
        _f("y", "y", required=True),
        _f("length", "width", required=True, positive=True),
        _f("width", "height", required=True, positive=True),
        _f("vx", "xvelocity", required=True),
        _f("vy", "yvelocity", required=True),
        _f("lane", "laneid"),
    ),
    "ngsim": (
        _f("vehicle_id", "vehicle_id", kind="id", required=True),
        _f("frame", "frame_id", required=True),
        _f("time", "global_time"),
        _f("x", "local_y", required=True),  # longitudinal
        _f("y", "local_x", required=True),  # lateral
        _f("length", "v_length", positive=True),
        _f("width", "v_width", positive=True),
        _f("speed", "v_vel"),
        _f("lane", "lane_id"),
    ),
    "interaction": (
        _f("vehicle_id", "track_id", kind="id", required=True),
        _f("frame", "frame_id", required=True),
        _f("time", "timestamp_ms"),
        _f("x", "x", required=True),
        _f("y", "y", required=True),
        _f("vx", "vx"),
        _f("vy", "vy"),
        _f("heading", "psi_rad"),
        _f("length", "length", positive=True),
        _f("width", "width", positive=True),
        _f("agent_type", "agent_type", kind="text"),
    ),
    "generic": (
        _f("vehicle_id", "vehicle_id", kind="id", required=True),
        _f("frame", "frame"),
        _f("time", "t_s"),
        _f("x", "x_m", required=True),
        _f("y", "y_m", required=True),
        _f("heading", "heading_rad"),
        _f("speed", "speed_mps"),
        _f("vx", "vx_mps"),
        _f("vy", "vy_mps"),
        _f("length", "length_m", positive=True),
        _f("width", "width_m", positive=True),
        _f("lane", "lane_id"),
        _f("agent_type", "agent_type", kind="text"),
    ),
    "ind": (
        _f("vehicle_id", "trackid", kind="id", required=True),
        _f("frame", "frame", required=True),
        _f("x", "xcenter", required=True),
        _f("y", "ycenter", required=True),
        _f("heading", "heading", required=True),
        _f("length", "length"),  # inD gives pedestrians 0: per-type defaults then
        _f("width", "width"),
        _f("vx", "xvelocity"),
        _f("vy", "yvelocity"),
    ),
    "av2": (
        _f("vehicle_id", "track_id", kind="id", required=True),
        _f("frame", "timestep", required=True),
        _f("x", "position_x", required=True),
        _f("y", "position_y", required=True),
        _f("heading", "heading"),
        _f("vx", "velocity_x"),
        _f("vy", "velocity_y"),
        _f("agent_type", "object_type", kind="text", required=True),
    ),
}
FIELDS["round"] = FIELDS["exid"] = FIELDS["ind"]

FILLABLE: dict[str, frozenset[str]] = {
    "interaction": frozenset({"heading", "length", "width"}),
}
"""Fields a table of a multi-table source may lack while another has them (INTERACTION's
``pedestrian_tracks_*.csv`` has no ``psi_rad, length, width`` beside ``vehicle_tracks_*``):
its rows get NaN, and the reader fills them (headings from the motion, per-type sizes)."""

_SIGNATURES: dict[str, tuple[frozenset[str], ...]] = {
    # every set of one tuple must be present
    "highd": (frozenset({"id", "frame", "x", "y", "width", "height", "xvelocity", "yvelocity"}),),
    "ngsim": (frozenset({"vehicle_id", "frame_id", "local_x", "local_y"}),),
    "interaction": (frozenset({"track_id", "frame_id", "x", "y"}),),
    "generic": (frozenset({"vehicle_id", "x_m", "y_m"}),),
    "ind": (frozenset({"trackid", "frame", "xcenter", "ycenter", "heading"}),),
    "av2": (frozenset({"track_id", "timestep", "position_x", "position_y", "object_type"}),),
}
_EXID_ONLY = frozenset({"laneletid", "latlanecenteroffset"})


# The datasets' own spelling of the column names that are not all lower case (for messages).
_SPELLED: dict[str, dict[str, str]] = {
    "highd": {"laneid": "laneId", "xvelocity": "xVelocity", "yvelocity": "yVelocity"},
    **{
        fmt: {
            "trackid": "trackId",
            "xcenter": "xCenter",
            "ycenter": "yCenter",
            "xvelocity": "xVelocity",
            "yvelocity": "yVelocity",
        }
        for fmt in DRONE_FORMATS
    },
    "ngsim": {
        "vehicle_id": "Vehicle_ID",
        "frame_id": "Frame_ID",
        "global_time": "Global_Time",
        "local_x": "Local_X",
        "local_y": "Local_Y",
        "v_length": "v_Length",
        "v_width": "v_Width",
        "v_vel": "v_Vel",
        "lane_id": "Lane_ID",
    },
}


def column_of(fmt: str, name: str) -> str | None:
    """The column a table format reads a field from, as the dataset spells it (matching
    ignores case), or ``None`` where the format has none (NGSIM's heading, CommonRoad).

    >>> column_of("highd", "lane"), column_of("ngsim", "heading")
    ('laneId', None)
    """
    for f in FIELDS.get(fmt, ()):
        if f.name == name:
            return _SPELLED.get(fmt, {}).get(f.aliases[0], f.aliases[0])
    return None


def detect_table_format(names: list[str]) -> str | None:
    """The table format whose signature columns ``names`` holds, or ``None``.

    Args:
        names: column names (after any renaming).
    """
    keys = {normalize_name(n)[0] for n in names}
    for fmt, sets in _SIGNATURES.items():
        if all(s <= keys for s in sets):
            if fmt == "generic" and not ({"frame", "t_s"} & keys):
                continue
            if fmt == "ind" and _EXID_ONLY & keys:
                return "exid"
            return fmt
    return None


def signature_text() -> str:
    """What auto-detection looks for, for error messages."""
    parts = [f"{fmt} ({', '.join(sorted(s[0]))})" for fmt, s in _SIGNATURES.items()]
    return "; ".join(parts).replace("x_m, y_m)", "x_m, y_m, frame|t_s)")


@dataclass
class Prepared:
    """A recording mapped to socialrow's axes, before sorting and derivation.

    Every array has the source's row order; ``None`` means the source lacks the quantity
    and :mod:`socialrow.metrics.readers.canonical` derives it.
    """

    raw: RawTable
    format: str
    vehicle_id: IntArray
    x_m: FloatArray
    y_m: FloatArray
    length_m: FloatArray
    width_m: FloatArray
    lane_id: IntArray
    frame: FloatArray | None = None
    t_s: FloatArray | None = None
    heading_rad: FloatArray | None = None
    speed_mps: FloatArray | None = None
    vx_mps: FloatArray | None = None
    vy_mps: FloatArray | None = None
    frame_rate_hz: float | None = None
    frame_rate_assumed: bool = False
    """``frame_rate_hz`` is the format's usual rate, given neither by the data nor the caller
    (so a frame period that the times cannot measure is an assumption worth a warning)."""
    position_reference: str = "centre"
    """``"centre"`` or ``"front"`` (NGSIM): front positions are moved back by length/2."""
    frames_from_time: bool = False
    """Derive frames from ``t_s`` (no frame column, or NGSIM frames that restart)."""
    units: str = "m"
    time_origin_s: float = 0.0
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    agent_type: IntArray | None = None
    """Road-user type codes (:data:`socialrow.metrics.road_users.ROAD_USER_TYPES`) per row;
    ``None``: the data has no types (every road user is a car)."""
    lane_map: LaneMap | None = None
    """The scene's lane map where the format carries one (CommonRoad lanelets, a map file
    beside the recording)."""


def _units_from_names(raw: RawTable, fields: tuple[str, ...]) -> str | None:
    for name in fields:
        unit = raw.units.get(name)
        if unit in ("m", "meter", "meters", "metre", "metres", "m/s", "mps"):
            return "m"
        if unit in ("ft", "feet", "foot", "ft/s", "fps"):
            return "ft"
    return None


def _resolve_units(raw: RawTable, requested: str, fmt: str, label: str) -> tuple[str, list[str]]:
    """Chooses feet or metres; returns the unit and any warning."""
    if requested not in ("auto", "m", "ft"):
        raise TrajectoryError(label, f"unknown units {requested!r}; use 'auto', 'm' or 'ft'")
    warnings: list[str] = []
    length = raw.get("length")
    lengths = np.asarray(length, dtype=np.float64) if length is not None else np.zeros(0)
    if lengths.size and np.isnan(lengths).any():  # a member without sizes (FILLABLE)
        lengths = lengths[~np.isnan(lengths)]
    # The median is only needed where the lengths reach past a threshold: with every length
    # on one side of it, so is the median (np.median's partition is ~5 ms per 1M rows).
    lo_len, hi_len = (float(lengths.min()), float(lengths.max())) if lengths.size else (0, 0)

    def median_beyond(low: float, high: float, scale: float = 1.0) -> float | None:
        """The median length when ``scale`` times it may lie outside ``[low, high]`` (the
        product rounds monotonically, so the extremes decide), else ``None``."""
        if not lengths.size or low <= lo_len * scale <= hi_len * scale <= high:
            return None
        return float(np.median(lengths))

    if requested == "auto":
        unit = _units_from_names(raw, ("x", "y", "speed", "length"))
        said = "the column names' unit"
        if unit is None:
            if fmt == "ngsim":
                # NGSIM's own files name columns Local_X … and measure in feet; re-exports
                # in metres (e.g. the shared samples) use lower-case names.
                col = raw.columns.get("y", "")
                unit = "ft" if col[:1].isupper() else "m"
                said = f"the case of {col!r}"
                if not lengths.size:  # no vehicle lengths to check the guess against
                    case, why = (
                        ("upper", "NGSIM's own files are in feet")
                        if unit == "ft"
                        else ("lower", "re-exports in metres use lower-case names")
                    )
                    warnings.append(
                        "no unit in the column names and no v_Length to check one: "
                        f"{'feet' if unit == 'ft' else 'metres'} assumed from the {case} case "
                        f"of {col!r} ({why}); {UNITS_HINT} or a (m)/(ft) suffix on the names"
                    )
            else:
                unit = "m"
                said = f"the {fmt} format"
        median_length = median_beyond(-np.inf, 9.0) if unit == "m" else median_beyond(3.0, np.inf)
        if median_length is not None:
            if unit == "m" and median_length > 9.0:
                warnings.append(
                    f"median vehicle length {median_length:.1f} looks like feet, not the metres "
                    f"{said} suggests: read as feet; {UNITS_HINT}"
                )
                unit = "ft"
            elif unit == "ft" and median_length < 3.0:
                warnings.append(
                    f"median vehicle length {median_length:.1f} looks like metres, not the feet "
                    f"{said} suggests: read as metres; {UNITS_HINT}"
                )
                unit = "m"
        return unit, warnings
    to_m = FEET_TO_M if requested == "ft" else 1.0
    median_length = median_beyond(1.0, 25.0, to_m)
    if median_length is not None:
        in_m = median_length * to_m
        if not 1.0 <= in_m <= 25.0:
            warnings.append(
                f"with units={requested!r} the median vehicle length is {in_m:.1f} m; "
                "check the units"
            )
    return requested, warnings


def _as_lane(raw: RawTable) -> IntArray:
    from socialrow.metrics.kernels import first_non_integer  # compiled: imported when needed

    lane = raw.get("lane")
    if lane is None:
        return np.full(raw.num_rows, -1, dtype=np.int64)
    v = np.asarray(lane, dtype=np.float64)
    bad = first_non_integer(v, False)
    if bad >= 0:
        raise raw.error("lane", bad, f"lane id {float(v[bad])!r} is not an integer")
    return v.astype(np.int64)


def _size_warning(
    fmt: str,
    missing: list[str],
    default: tuple[float, float],
    vulnerable: bool = False,
    others: str = "",
    where: str = "",
) -> str:
    """The one warning about sizes the data lacks: which columns, what was assumed, how to
    give them.

    Args:
        fmt: the format (for its column names).
        missing: ``["length", "width"]`` or one of them.
        default: (length, width) assumed for vehicles [m].
        vulnerable: whether pedestrians and bicycles got :data:`VULNERABLE_SIZE_M` instead.
        others: the per-type sizes assumed for road users other than cars (text).
        where: the table lacking the columns, where others of the source have them.
    """
    cols = [column_of(fmt, name) or name for name in missing]
    pick = [0 if name == "length" else 1 for name in missing]

    def shown(size: tuple[float, float]) -> str:
        return " x ".join(f"{size[k]:g} m" for k in pick)

    what = "sizes" if len(missing) == 2 else f"{missing[0]}s"
    assumed = f"vehicle {what} assumed {shown(default)}"
    if vulnerable:
        assumed += f" ({shown(VULNERABLE_SIZE_M)} for pedestrians and bicycles)"
    if others:
        assumed += f" ({others})"
    options = "/".join(f"default_{name}_m=" for name in missing)
    return (
        f"no {'/'.join(cols)} column{'s' if len(cols) > 1 else ''}"
        f"{f' in {where}' if where else ''}: {assumed}; give "
        f"{' and '.join(cols)}, or pass {options} to assume other {what}"
    )


KNOWN_TYPES_HINT = (
    f"known types: {', '.join(road_users.ROAD_USER_TYPES)} and the datasets' names in "
    "socialrow.metrics.road_users.TYPE_ALIASES"
)


def unknown_type_message(name: object) -> str:
    """The message refusing a road-user type name socialrow does not know."""
    return f"unknown road-user type {str(name)!r}; {KNOWN_TYPES_HINT}"


def type_codes_of(raw: RawTable, name: str = "agent_type") -> IntArray | None:
    """Road-user type codes of a text field (``None`` where the source lacks it).

    Raises:
        TrajectoryError: naming file, column and the first row of a type name not in
            :data:`socialrow.metrics.road_users.TYPE_ALIASES`.
    """
    names = raw.get(name)
    if names is None:
        return None
    codes, bad = road_users.type_codes(names)
    if bad is not None:
        row = int(np.flatnonzero(codes < 0)[0])
        raise raw.error(name, row, unknown_type_message(names[row]))
    return codes


def typed_default_sizes(
    codes: IntArray | None, n: int, default: tuple[float, float]
) -> tuple[FloatArray, FloatArray, str]:
    """Sizes assumed per row from its type: ``default`` for cars, else
    :data:`~socialrow.metrics.road_users.DEFAULT_SIZE_M` [m].

    Returns:
        ``(length, width, text)``: the text names the other types' sizes assumed ("" when
        every row is a car), for the warning or note.
    """
    if codes is None:
        return np.full(n, default[0]), np.full(n, default[1]), ""
    length, width = road_users.default_sizes(codes)
    car = codes == road_users.CAR
    length, width = np.where(car, default[0], length), np.where(car, default[1], width)
    present = [road_users.ROAD_USER_TYPES[int(c)] for c in np.unique(codes) if c != road_users.CAR]
    sizes = road_users.DEFAULT_SIZE_M
    text = ", ".join(f"{t} {sizes[t][0]:g} m x {sizes[t][1]:g} m" for t in present)
    return length, width, text


def _sizes(
    raw: RawTable,
    p_warn: list[str],
    default: tuple[float, float],
    fmt: str,
    codes: IntArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    n = raw.num_rows
    length, width = raw.get("length"), raw.get("width")
    missing = [name for name, v in (("length", length), ("width", width)) if v is None]
    if not missing:
        return np.asarray(length, dtype=np.float64), np.asarray(width, dtype=np.float64)
    dl, dw, others = typed_default_sizes(codes, n, default)
    p_warn.append(_size_warning(fmt, missing, default, others=others))
    lo = dl if length is None else np.asarray(length, dtype=np.float64)
    wo = dw if width is None else np.asarray(width, dtype=np.float64)
    return lo, wo


def _lane_warning(raw: RawTable, fmt: str) -> list[str]:
    """A warning where the format has a lane column and the data lacks it."""
    col = column_of(fmt, "lane")
    if col is None or raw.get("lane") is not None:
        return []
    return [
        f"no {col} column: lane ids unknown (-1), so scoring clusters the lateral positions "
        f"into lanes; give {col}"
    ]


def _time_warning(fmt: str, rate_hz: float) -> str:
    """The warning for a table without a time column whose frame rate was assumed."""
    return (
        f"no {column_of(fmt, 'time')} column: frame rate assumed {rate_hz:g} Hz; give "
        f"{column_of(fmt, 'time')} or {FRAME_RATE_HINT}"
    )


def _recording_meta_rate(label: str) -> tuple[float | None, str]:
    """``frameRate`` of highD's ``NN_recordingMeta.csv`` next to ``NN_tracks.csv``.

    Args:
        label: the tracks file (or the source's label).

    Returns:
        ``(rate [Hz], "")``, or ``(None, warning)`` where no rate could be read: the warning
        says what was missing, that :data:`HIGHD_FRAME_RATE_HZ` was assumed and how to give
        the rate.
    """

    def assumed(what: str, how: str) -> tuple[None, str]:
        return None, f"{what}: frame rate assumed {HIGHD_FRAME_RATE_HZ:g} Hz; {how}"

    base = os.path.basename(label)
    if not base.endswith("_tracks.csv"):
        return assumed(
            f"{base or label} is not a file named NN_tracks.csv, so no NN_recordingMeta.csv "
            "gives its frame rate",
            FRAME_RATE_HINT,
        )
    meta = os.path.join(os.path.dirname(label), base[: -len("_tracks.csv")] + "_recordingMeta.csv")
    fix = f"give frameRate in {os.path.basename(meta)} or {FRAME_RATE_HINT}"
    if not os.path.isfile(meta):
        return assumed(f"no {meta} beside the tracks file", fix)
    import csv

    try:
        with open(meta, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            names = {str(n).strip().lower(): n for n in reader.fieldnames or ()}
            row = next(reader, None) if "framerate" in names else None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        return assumed(
            f"{meta} unreadable ({' '.join(str(exc).split()) or type(exc).__name__})", fix
        )
    if not names:
        return assumed(f"{meta} unreadable (no header line)", fix)
    if "framerate" not in names:
        return assumed(f"{meta} has no frameRate column", fix)
    if row is None:
        return assumed(f"{meta} unreadable (no data row)", fix)
    text = row.get(names["framerate"])
    try:
        rate = float(str(text).strip())
    except ValueError:
        rate = float("nan")
    if not (np.isfinite(rate) and rate > 0):
        return assumed(f"{meta} unreadable (frameRate {text!r} is not a positive number)", fix)
    return rate, ""


def tracks_meta_types(
    label: str, vehicle_id: IntArray, id_column: str
) -> tuple[IntArray | None, str | None]:
    """Road-user types from the ``class`` column of the ``NN_tracksMeta.csv`` beside an
    ``NN_tracks.csv`` (highD, inD, rounD, exiD), joined on the track id.

    Args:
        label: the tracks file.
        vehicle_id: ``(R,)`` the track id of each row.
        id_column: the meta file's id column (``id`` for highD, ``trackId`` for the drones).

    Returns:
        ``(codes (R,), warning)``: codes ``None`` where no types could be read, with the
        reason as warning (``None`` when there is simply no such file); a warning with codes
        where some tracks are not in the meta file (read as cars).

    Raises:
        TrajectoryError: on a class name not in
            :data:`~socialrow.metrics.road_users.TYPE_ALIASES` or an id that is not an
            integer (naming the meta file, its column and row).
    """
    base = os.path.basename(label)
    if not base.endswith("_tracks.csv"):
        return None, None
    meta = os.path.join(os.path.dirname(label), base[: -len("_tracks.csv")] + "_tracksMeta.csv")
    if not os.path.isfile(meta):
        return None, None
    import csv

    try:
        with open(meta, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            names = {str(n).strip().lower(): n for n in reader.fieldnames or ()}
            key, cls = names.get(id_column.lower()), names.get("class")
            if key is None or cls is None:
                return None, (
                    f"{meta} has no {id_column}/class columns: every road user read as a car"
                )
            rows = [(r.get(key), r.get(cls)) for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        return None, f"{meta} unreadable ({why}): every road user read as a car"
    ids = np.empty(len(rows), dtype=np.int64)
    for k, (text, _c) in enumerate(rows):
        try:
            value = float(str(text).strip())
        except ValueError:
            value = float("nan")
        if not (np.isfinite(value) and value == round(value)):
            raise TrajectoryError(
                meta, f"track id {text!r} is not an integer", column=key, row=k + 1
            )
        ids[k] = int(value)
    codes, bad = road_users.type_codes([str(c).strip() for _i, c in rows])
    if bad is not None:
        k = int(np.flatnonzero(codes < 0)[0])
        raise TrajectoryError(meta, unknown_type_message(rows[k][1]), column=cls, row=k + 1)
    order = np.argsort(ids, kind="stable")
    ids, codes = ids[order], codes[order]
    at = np.clip(np.searchsorted(ids, vehicle_id), 0, max(ids.size - 1, 0))
    known = ids[at] == vehicle_id if ids.size else np.zeros(vehicle_id.shape, dtype=bool)
    out = np.where(known, codes[at] if ids.size else 0, road_users.CAR).astype(np.int64)
    if known.all():
        return out, None
    lost = np.unique(vehicle_id[~known])
    return out, (
        f"{lost.size} track(s) not in {os.path.basename(meta)} (e.g. {int(lost[0])}): read as cars"
    )


def prepare(
    raw: RawTable,
    fmt: str,
    *,
    label: str,
    units: str = "auto",
    frame_rate_hz: float | None = None,
    default_size_m: tuple[float, float] = (DEFAULT_LENGTH_M, DEFAULT_WIDTH_M),
) -> Prepared:
    """Maps a format's raw fields to socialrow's axes and units.

    Args:
        raw: the fields read with ``FIELDS[fmt]``.
        fmt: one of :data:`TABLE_FORMATS`.
        label: the source, for messages.
        units: ``"auto"``, ``"m"`` or ``"ft"`` (lengths; speeds per second accordingly).
        frame_rate_hz: frames per second when the data has no time column.
        default_size_m: (length, width) for vehicles without a size [m].

    Returns:
        The prepared recording.

    Raises:
        TrajectoryError: on unknown units, non-integer frames or lane ids, or a generic table
            without ``frame`` and ``t_s``.
    """
    warnings: list[str] = []
    unit, unit_warnings = _resolve_units(raw, units, fmt, label)
    warnings += unit_warnings
    scale = FEET_TO_M if unit == "ft" else 1.0

    def get(name: str) -> FloatArray | None:
        v = raw.get(name)
        return None if v is None else np.asarray(v, dtype=np.float64)

    def scaled(name: str) -> FloatArray | None:
        v = get(name)
        if v is None or scale == 1.0:
            return v
        return v * scale

    x, y = scaled("x"), scaled("y")
    assert x is not None and y is not None
    lane = _as_lane(raw)
    warnings += _lane_warning(raw, fmt)
    frame = get("frame")
    if frame is not None:
        from socialrow.metrics.kernels import first_non_integer

        bad = first_non_integer(frame, False)
        if bad >= 0:
            raise raw.error("frame", bad, f"frame {float(frame[bad])!r} is not an integer")
    vid = np.asarray(raw.values["vehicle_id"], dtype=np.int64)
    if fmt in DRONE_FORMATS:
        from socialrow.metrics.readers.drone import prepare_drone

        p = prepare_drone(
            raw,
            fmt,
            label=label,
            vehicle_id=vid,
            x_m=x,
            y_m=y,
            frame=frame,
            lane=lane,
            scale=scale,
            units=unit,
            frame_rate_hz=frame_rate_hz,
            default_size_m=default_size_m,
        )
    elif fmt == "av2":
        from socialrow.metrics.readers.av2 import prepare_av2

        assert frame is not None
        p = prepare_av2(
            raw,
            vehicle_id=vid,
            x_m=x,
            y_m=y,
            frame=frame,
            lane=lane,
            scale=scale,
            units=unit,
            frame_rate_hz=frame_rate_hz,
            default_size_m=default_size_m,
        )
    elif fmt == "highd":
        length, width = _sizes(raw, warnings, default_size_m, fmt)
        length, width = _scale(length, scale), _scale(width, scale)
        codes, why_types = tracks_meta_types(label, vid, "id")
        if why_types:
            warnings.append(why_types)
        rate, why = frame_rate_hz, ""
        if rate is None:
            rate, why = _recording_meta_rate(label)
            if rate is None:
                rate = HIGHD_FRAME_RATE_HZ
                warnings.append(why)
        assert frame is not None
        p = Prepared(
            raw,
            fmt,
            vid,
            x + 0.5 * length,
            y + 0.5 * width,
            length,
            width,
            lane,
            frame=frame,
            t_s=frame / rate,
            vx_mps=scaled("vx"),
            vy_mps=scaled("vy"),
            frame_rate_hz=rate,
            frame_rate_assumed=bool(why),
            units=unit,
            agent_type=codes,
        )
        p.notes.append("positions moved from the bounding box's upper-left corner to its centre")
        if codes is not None:
            p.notes.append("road-user types from the class column of NN_tracksMeta.csv")
    elif fmt == "ngsim":
        length, width = _sizes(raw, warnings, default_size_m, fmt)
        if raw.get("length") is not None:
            length = _scale(length, scale)
        if raw.get("width") is not None:
            width = _scale(width, scale)
        gt = get("time")
        rate = frame_rate_hz or NGSIM_FRAME_RATE_HZ
        p = Prepared(
            raw,
            fmt,
            vid,
            x,
            y,
            length,
            width,
            lane,
            frame=frame,
            speed_mps=scaled("speed"),
            frame_rate_hz=rate,
            frame_rate_assumed=frame_rate_hz is None,
            position_reference="front",
            units=unit,
        )
        if gt is not None:
            p.time_origin_s = float(gt.min()) / 1000.0
            p.t_s = (gt - gt.min()) / 1000.0
            p.frames_from_time = _frames_restart(frame, gt)
            if p.frames_from_time:
                p.notes.append(
                    "Frame_ID restarts or disagrees with Global_Time: frames aligned on Global_Time"
                )
        else:
            assert frame is not None
            p.t_s = frame / rate
            if frame_rate_hz is None:
                warnings.append(_time_warning(fmt, rate))
        p.notes.append(
            "x_m = Local_Y (longitudinal), y_m = Local_X (lateral); front-centre "
            "positions moved back by half the vehicle length"
        )
    elif fmt == "interaction":
        codes = type_codes_of(raw)
        length, width = _interaction_sizes(raw, codes, default_size_m, scale, warnings)
        ts = get("time")
        rate = frame_rate_hz or INTERACTION_FRAME_RATE_HZ
        assert frame is not None
        p = Prepared(
            raw,
            fmt,
            vid,
            x,
            y,
            length,
            width,
            lane,
            frame=frame,
            t_s=ts / 1000.0 if ts is not None else frame / rate,
            heading_rad=get("heading"),
            vx_mps=scaled("vx"),
            vy_mps=scaled("vy"),
            frame_rate_hz=rate,
            frame_rate_assumed=frame_rate_hz is None,
            units=unit,
            agent_type=codes,
        )
        if ts is None and frame_rate_hz is None:
            warnings.append(_time_warning(fmt, rate))
    elif fmt == "generic":
        if frame is None and raw.get("time") is None:
            raise TrajectoryError(
                label,
                f"needs a 'frame' or a 't_s' column; the file has: {', '.join(raw.all_columns)}",
            )
        codes = type_codes_of(raw)
        length, width = _sizes(raw, warnings, default_size_m, fmt, codes)
        if raw.get("length") is not None:
            length = _scale(length, scale)
        if raw.get("width") is not None:
            width = _scale(width, scale)
        t = get("time")
        p = Prepared(
            raw,
            fmt,
            vid,
            x,
            y,
            length,
            width,
            lane,
            frame=frame,
            t_s=t,
            heading_rad=get("heading"),
            speed_mps=scaled("speed"),
            vx_mps=scaled("vx"),
            vy_mps=scaled("vy"),
            frame_rate_hz=frame_rate_hz,
            units=unit,
            frames_from_time=frame is None,
            agent_type=codes,
        )
        if t is None:
            rate = frame_rate_hz or GENERIC_FRAME_RATE_HZ
            if frame_rate_hz is None:
                warnings.append(_time_warning(fmt, rate))
            assert frame is not None
            p.t_s, p.frame_rate_hz = frame / rate, rate
            p.frame_rate_assumed = frame_rate_hz is None
    else:  # pragma: no cover - callers validate the name
        raise TrajectoryError(label, f"unknown format {fmt!r}")
    if unit == "ft":
        p.notes.append("lengths converted from feet to metres")
    p.warnings += warnings
    return p


def _interaction_sizes(
    raw: RawTable,
    codes: IntArray | None,
    default: tuple[float, float],
    scale: float,
    warnings: list[str],
) -> tuple[FloatArray, FloatArray]:
    """INTERACTION's sizes: the data's, else ``default`` for cars, :data:`VULNERABLE_SIZE_M`
    for pedestrians and bicycles (the dataset's ``pedestrian/bicycle`` is either) and the
    per-type defaults for other types; NaN rows are those of a table without the columns
    (a folder's ``pedestrian_tracks_*.csv`` beside its ``vehicle_tracks_*.csv``)."""
    n = raw.num_rows
    dl, dw, _others = typed_default_sizes(codes, n, default)
    if codes is not None:
        vulnerable = np.isin(codes, _VULNERABLE_CODES)
        dl = np.where(vulnerable, VULNERABLE_SIZE_M[0], dl)
        dw = np.where(vulnerable, VULNERABLE_SIZE_M[1], dw)
    out: list[FloatArray] = []
    missing: list[str] = []
    lacking = np.zeros(n, dtype=bool)
    where = ""
    for name, fallback in (("length", dl), ("width", dw)):
        v = raw.get(name)
        if v is None:
            missing.append(name)
            lacking[:] = True
            out.append(fallback)
            continue
        given = _scale(np.asarray(v, dtype=np.float64), scale)
        gaps = np.isnan(given)
        if gaps.any():
            missing.append(name)
            lacking |= gaps
            where = os.path.basename(raw.locate(int(np.flatnonzero(gaps)[0]))[0])
            given = np.where(gaps, fallback, given)
        out.append(given)
    if missing:
        vul = codes is not None and bool(np.isin(codes[lacking], _VULNERABLE_CODES).any())
        others = ""
        if codes is not None:
            rest = codes[lacking]
            rest = rest[~np.isin(rest, [road_users.CAR, *_VULNERABLE_CODES])]
            others = typed_default_sizes(rest, rest.size, default)[2]
        warnings.append(
            _size_warning("interaction", missing, default, vul, others=others, where=where)
        )
    return out[0], out[1]


_VULNERABLE_CODES = tuple(road_users.ROAD_USER_TYPES.index(t) for t in road_users.VULNERABLE)


def _scale(v: FloatArray, scale: float) -> FloatArray:
    """``v * scale`` without a copy when the scale is 1."""
    return v if scale == 1.0 else v * scale


def _frames_restart(frame: FloatArray | None, gt_ms: FloatArray) -> bool:
    """Whether frame numbers fail to follow Global_Time one-to-one (e.g. NGSIM periods)."""
    if frame is None or frame.size < 2:
        return frame is None
    order = np.argsort(gt_ms, kind="stable")
    g, f = gt_ms[order], frame[order]
    same_time = np.diff(g) == 0
    df = np.diff(f)
    return bool(np.any(df[~same_time] <= 0) or np.any(df[same_time] != 0))
