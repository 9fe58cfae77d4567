"""ScenarioNet scenarios (format ``scenarionet``): one ``.pkl`` file per scenario.

A scenario is a pickled dict (ScenarioNet's unified description of Waymo, nuScenes, nuPlan,
Argoverse 2 … scenes)::

    {"id", "version", "length",
     "tracks": {track_id: {"type": "VEHICLE" | "PEDESTRIAN" | "CYCLIST" | …,
                           "state": {"position": (T, 3) or (T, 2), "heading": (T,),
                                     "velocity": (T, 2), "length": (T,) or (T, 1),
                                     "width": …, "height": …, "valid": (T,) bool},
                           "metadata": {…}}},
     "map_features": {id: {"type": "LANE_SURFACE_STREET" | "LANE_FREEWAY" | … ,
                           "polyline": (P, 3), "entry_lanes", "exit_lanes",
                           "left_neighbor", "right_neighbor", "width"?}},
     "dynamic_map_states": {…},
     "metadata": {"ts": (T,) [s], "sdc_id", "dataset", …}}

Rows are the time steps where a track is ``valid``; the time is ``metadata.ts`` (else 10 Hz,
with a warning); the frame is the step index. Track types map through
:data:`~socialrow.metrics.road_users.TYPE_ALIASES` (Waymo's ``TYPE_VEHICLE`` spelling
included). Sizes that are missing or not positive become the type's
:data:`~socialrow.metrics.road_users.DEFAULT_SIZE_M`, with a warning.

Lanes are the ``map_features`` of a ``LANE_*`` type: the polyline is the centre line, the
width ``width`` where given (else :data:`~socialrow.metrics.lane_map.DEFAULT_LANE_WIDTH_M`),
the successors ``exit_lanes``, the neighbours the first of ``left_neighbor`` /
``right_neighbor`` (an id, or a dict with ``feature_id``). They form the recording's
:class:`~socialrow.metrics.lane_map.LaneMap`.

**A recording never runs code.** The file is read with a restricted unpickler that admits
only NumPy array reconstruction and builtin containers and scalars; any other global (a
class, a function such as ``os.system``) is refused before it is looked up:
``file.pkl: refuses to unpickle module.name: a recording may hold only NumPy arrays and
builtins``.
"""

from __future__ import annotations

import importlib
import pickle
import warnings as _warnings
from collections.abc import Mapping
from typing import IO, Any

import numpy as np

from socialrow.metrics import road_users
from socialrow.metrics.lane_map import DEFAULT_LANE_WIDTH_M, LaneMap
from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.formats import (
    FRAME_RATE_HINT,
    FloatArray,
    Prepared,
    typed_default_sizes,
    unknown_type_message,
)

SCENARIONET_FRAME_RATE_HZ = 10.0
"""Frame rate assumed for a scenario without ``metadata.ts`` [Hz]."""

_NUMPY_GLOBALS = frozenset(
    {
        (prefix + module, name)
        for prefix in ("numpy.core.", "numpy._core.")
        for module, name in (
            ("multiarray", "_reconstruct"),
            ("multiarray", "scalar"),
            ("numeric", "_frombuffer"),
        )
    }
    | {("numpy", "ndarray"), ("numpy", "dtype")}
)
_BUILTIN_GLOBALS = frozenset(
    ("builtins", name)
    for name in (
        "dict",
        "list",
        "tuple",
        "set",
        "frozenset",
        "str",
        "int",
        "float",
        "bool",
        "complex",
        "bytes",
        "bytearray",
    )
) | {("_codecs", "encode")}  # protocol 2 pickles bytes as _codecs.encode(text, "latin1")
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = _NUMPY_GLOBALS | _BUILTIN_GLOBALS
"""The only (module, name) globals a scenario pickle may refer to."""


class _RestrictedUnpickler(pickle.Unpickler):
    """An unpickler that looks up only :data:`ALLOWED_GLOBALS`."""

    def __init__(self, file: IO[bytes], label: str) -> None:
        super().__init__(file)
        self.label = label

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in ALLOWED_GLOBALS:
            raise TrajectoryError(
                self.label,
                f"refuses to unpickle {module}.{name}: a recording may hold only NumPy arrays "
                "and builtins",
            )
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore")  # numpy.core is deprecated under NumPy 2
            return getattr(importlib.import_module(module), name)


def load_scenario(path: str) -> dict[str, Any]:
    """Unpickles a ScenarioNet scenario, admitting only NumPy arrays and builtins.

    Raises:
        TrajectoryError: on a forbidden global, a file that is not a pickle, or a pickle that
            does not hold a dict.
    """
    try:
        with open(path, "rb") as fh:
            data = _RestrictedUnpickler(fh, path).load()
    except TrajectoryError:
        raise
    except OSError as exc:
        raise TrajectoryError(path, f"cannot read the file ({exc})") from None
    except Exception as exc:  # a malformed pickle raises many kinds (it is untrusted data)
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise TrajectoryError(path, f"not a readable scenario pickle ({msg})") from None
    if not isinstance(data, dict):
        raise TrajectoryError(path, f"not a ScenarioNet scenario (holds a {type(data).__name__})")
    return data


def _per_step(path: str, track: str, name: str, value: Any, steps: int) -> FloatArray:
    """A ``(T,)`` per-step quantity (``(T, 1)`` accepted)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.shape != (steps,):
        raise TrajectoryError(
            path, f"track {track}: {name} has shape {arr.shape}, expected ({steps},)"
        )
    return arr


def read_scenarionet(
    path: str,
    *,
    frame_rate_hz: float | None = None,
    default_size_m: tuple[float, float] = road_users.DEFAULT_SIZE_M["car"],
) -> Prepared:
    """Reads a ScenarioNet ``.pkl`` scenario's tracks and lanes.

    Args:
        path: the ``.pkl`` file.
        frame_rate_hz: frames per second where the scenario has no ``metadata.ts``.
        default_size_m: (length, width) of cars without a size [m].

    Returns:
        The prepared recording, with road-user types and (where the scenario has lanes) its
        lane map.

    Raises:
        TrajectoryError: on a forbidden pickle global, a scenario without tracks, ``valid`` or
            another state of the wrong shape, an unknown track type, or a non-finite position
            of a valid step.
    """
    scenario = load_scenario(path)
    tracks = scenario.get("tracks")
    if not isinstance(tracks, Mapping) or not tracks:
        raise TrajectoryError(path, "the scenario has no tracks")
    meta = scenario.get("metadata") if isinstance(scenario.get("metadata"), Mapping) else {}
    assert isinstance(meta, Mapping)
    warnings: list[str] = []
    notes: list[str] = []
    parts: dict[str, list[Any]] = {k: [] for k in ("id", "step", "x", "y", "th", "vx", "vy")}
    parts.update({k: [] for k in ("l", "w", "type")})
    labels: dict[int, str] = {}
    has_velocity = True
    no_heading = 0
    steps_all: int | None = None
    label = "?"
    try:
        for code, (tid, track) in enumerate(tracks.items()):
            label = str(tid)
            labels[code] = label
            if not isinstance(track, Mapping) or not isinstance(track.get("state"), Mapping):
                raise TrajectoryError(path, f"track {label}: no state dict")
            state = track["state"]
            if "position" not in state:
                raise TrajectoryError(path, f"track {label}: state has no position")
            pos = np.asarray(state["position"], dtype=np.float64)
            if pos.ndim != 2 or pos.shape[1] not in (2, 3):
                raise TrajectoryError(
                    path,
                    f"track {label}: position has shape {pos.shape}, expected (T, 2) or (T, 3)",
                )
            steps = pos.shape[0]
            steps_all = steps if steps_all is None else max(steps_all, steps)
            if "valid" in state:
                valid = np.asarray(state["valid"])
                if valid.ndim == 2 and valid.shape[1] == 1:
                    valid = valid[:, 0]
                if valid.shape != (steps,):
                    raise TrajectoryError(
                        path,
                        f"track {label}: valid has shape {valid.shape} but position has "
                        f"{pos.shape}; expected ({steps},)",
                    )
                valid = valid.astype(bool)
            else:
                valid = np.ones(steps, dtype=bool)
            rows = np.flatnonzero(valid)
            if rows.size == 0:
                continue
            xy = pos[rows, :2]
            bad = np.flatnonzero(~np.isfinite(xy).all(axis=1))
            if bad.size:
                raise TrajectoryError(
                    path, f"track {label} step {int(rows[bad[0]])}: position is not finite"
                )
            kind = track.get("type", "unknown")
            tcode = road_users.type_code(str(kind))
            if tcode is None:
                raise TrajectoryError(path, f"track {label}: {unknown_type_message(kind)}")
            k = rows.size
            parts["id"].append(np.full(k, code, dtype=np.int64))
            parts["step"].append(rows.astype(np.float64))
            parts["x"].append(xy[:, 0])
            parts["y"].append(xy[:, 1])
            parts["type"].append(np.full(k, tcode, dtype=np.int64))
            if "heading" in state:
                parts["th"].append(_per_step(path, label, "heading", state["heading"], steps)[rows])
            else:
                no_heading += 1
                parts["th"].append(np.full(k, np.nan))
            if "velocity" in state:
                vel = np.asarray(state["velocity"], dtype=np.float64)
                if vel.shape != (steps, 2) and not (vel.ndim == 2 and vel.shape[0] == steps):
                    raise TrajectoryError(
                        path,
                        f"track {label}: velocity has shape {vel.shape}, expected ({steps}, 2)",
                    )
                parts["vx"].append(vel[rows, 0])
                parts["vy"].append(vel[rows, 1])
            else:
                has_velocity = False
            for key, name in (("l", "length"), ("w", "width")):
                if name in state:
                    parts[key].append(_per_step(path, label, name, state[name], steps)[rows])
                else:
                    parts[key].append(np.full(k, np.nan))
    except (TypeError, ValueError, IndexError) as exc:
        if isinstance(exc, TrajectoryError):
            raise
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise TrajectoryError(path, f"track {label}: unreadable state ({msg})") from None

    if not parts["id"]:
        raise TrajectoryError(path, "no track of the scenario has a valid step")
    cat = {k: np.concatenate(v) for k, v in parts.items() if v and len(v) == len(parts["id"])}
    vid, step, codes = cat["id"], cat["step"], cat["type"]
    heading = cat["th"]
    for key, what in (("th", "heading"), ("vx", "velocity"), ("vy", "velocity")):
        if key in cat and np.isinf(cat[key]).any():
            i = int(np.flatnonzero(np.isinf(cat[key]))[0])
            raise TrajectoryError(
                path, f"track {labels[int(vid[i])]} step {int(step[i])}: {what} is not finite"
            )
    if np.isnan(heading).all():
        heading_out: FloatArray | None = None
    else:
        heading_out = heading
    if no_heading:
        warnings.append(f"{no_heading} track(s) without heading: headings derived from the motion")
    vx = cat.get("vx") if has_velocity else None
    vy = cat.get("vy") if has_velocity else None
    if vx is not None and vy is not None and (np.isnan(vx).any() or np.isnan(vy).any()):
        vx = vy = None
        warnings.append("velocity not finite at some valid steps: speeds derived from the motion")
    if not has_velocity:
        warnings.append("track(s) without velocity: speeds derived from the motion")
    length, width = cat["l"], cat["w"]
    lacking = ~(np.isfinite(length) & (length > 0) & np.isfinite(width) & (width > 0))
    if lacking.any():
        dl, dw, _text = typed_default_sizes(codes, codes.size, default_size_m)
        length, width = np.where(lacking, dl, length), np.where(lacking, dw, width)
        warnings.append(
            f"{np.unique(vid[lacking]).size} track(s) without a positive length/width: "
            "per-type sizes assumed (socialrow.metrics.road_users.DEFAULT_SIZE_M)"
        )
    ts = meta.get("ts") if isinstance(meta, Mapping) else None
    columns = {
        "vehicle_id": "tracks",
        "frame": "step",
        "x": "state.position",
        "y": "state.position",
        "heading": "state.heading",
        "vx": "state.velocity",
        "vy": "state.velocity",
    }
    rate: float | None = None
    if ts is not None:
        times = np.asarray(ts, dtype=np.float64).reshape(-1)
        if steps_all is not None and times.size < steps_all:
            raise TrajectoryError(
                path,
                f"metadata.ts has {times.size} times but tracks have {steps_all} steps",
                column="metadata.ts",
            )
        if not np.isfinite(times).all():
            raise TrajectoryError(path, "metadata.ts holds a time that is not finite")
        t_s = times[step.astype(np.int64)]
        origin = float(times.min()) if times.size else 0.0
        t_s = t_s - origin
        columns["time"] = "metadata.ts"
    else:
        rate = frame_rate_hz or SCENARIONET_FRAME_RATE_HZ
        t_s = step / rate
        origin = 0.0
        if frame_rate_hz is None:
            warnings.append(f"no metadata.ts: frame rate assumed {rate:g} Hz; {FRAME_RATE_HINT}")
    raw = RawTable(
        columns=columns,
        all_columns=["tracks", "map_features", "metadata"],
        member_labels=[path],
        member_starts=np.zeros(1, dtype=np.int64),
        id_labels=labels,
        num_rows=int(vid.size),
    )
    p = Prepared(
        raw,
        "scenarionet",
        vid,
        cat["x"],
        cat["y"],
        length,
        width,
        np.full(vid.size, -1, dtype=np.int64),
        frame=step,
        t_s=t_s,
        heading_rad=heading_out,
        vx_mps=vx,
        vy_mps=vy,
        frame_rate_hz=rate,
        frame_rate_assumed=rate is not None and frame_rate_hz is None,
        time_origin_s=origin,
        agent_type=codes,
    )
    p.lane_map = lanes_from_map_features(path, scenario.get("map_features"), notes)
    p.notes += notes
    p.warnings += warnings
    return p


def _first_id(value: Any) -> str | None:
    """The first neighbour's id: ``[id, …]``, ``[{"feature_id": id, …}, …]`` or an id."""
    if value is None:
        return None
    if isinstance(value, Mapping):
        v = value.get("feature_id", value.get("id"))
        return None if v is None else str(v)
    if isinstance(value, str | int | np.integer):
        return str(value)
    seq = list(value) if isinstance(value, list | tuple | np.ndarray) else []
    return _first_id(seq[0]) if seq else None


def _ids(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str | int | np.integer):
        return [str(value)]
    out = []
    for v in list(value):
        one = _first_id(v)
        if one is not None:
            out.append(one)
    return out


def _width(value: Any) -> float:
    """A lane's mean width from a scalar or per-point widths (``(P, 2)``: half-widths to the
    left and right boundary) [m], else :data:`DEFAULT_LANE_WIDTH_M`."""
    if value is None:
        return DEFAULT_LANE_WIDTH_M
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return DEFAULT_LANE_WIDTH_M
    if arr.ndim == 2 and arr.shape[1] == 2:
        arr = arr.sum(axis=1)
    w = float(np.nanmean(arr)) if arr.size and np.isfinite(arr).any() else np.nan
    return w if np.isfinite(w) and w > 0 else DEFAULT_LANE_WIDTH_M


def lanes_from_map_features(path: str, features: Any, notes: list[str]) -> LaneMap | None:
    """The lane map of a scenario's ``map_features`` (``None`` where it has no lane).

    Args:
        path: the scenario file (for messages and ``LaneMap.source``).
        features: ``{id: {"type", "polyline", "exit_lanes", …}}``.
        notes: receives one line on what was read.
    """
    if not isinstance(features, Mapping):
        return None
    ids: list[str] = []
    lines: list[FloatArray] = []
    widths: list[float] = []
    succ: list[list[str]] = []
    left: list[str | None] = []
    right: list[str | None] = []
    skipped = 0
    for fid, feat in features.items():
        if not isinstance(feat, Mapping) or not str(feat.get("type", "")).upper().startswith(
            "LANE"
        ):
            continue
        try:
            line = np.asarray(feat.get("polyline"), dtype=np.float64)
        except (TypeError, ValueError):
            skipped += 1
            continue
        if line.ndim != 2 or line.shape[0] < 2 or line.shape[1] < 2:
            skipped += 1
            continue
        line = line[:, :2]
        if not np.isfinite(line).all() or not (np.hypot(*np.diff(line, axis=0).T) > 0).any():
            skipped += 1
            continue
        ids.append(str(fid))
        lines.append(line)
        widths.append(_width(feat.get("width")))
        succ.append(_ids(feat.get("exit_lanes")))
        left.append(_first_id(feat.get("left_neighbor")))
        right.append(_first_id(feat.get("right_neighbor")))
    if not ids:
        return None
    note = f"lane map: {len(ids)} lanes from map_features"
    if skipped:
        note += f" ({skipped} lane(s) without a usable polyline skipped)"
    notes.append(note)
    return LaneMap.from_lanes(
        ids,
        lines,
        np.asarray(widths),
        successors=succ,
        left=left,
        right=right,
        source=path,
        notes=(note,),
    )
