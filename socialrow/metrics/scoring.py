"""Scoring recorded trajectories with the same metrics as simulated episodes.

:func:`score_trajectories` reads a recording (:mod:`socialrow.metrics.readers`), gives every
row a road frame and a lane (:mod:`socialrow.metrics.lanes` where the data has no lanes) and
replays it in batches of whole frames (up to ``chunk_frames`` frames and 65,536 rows) through
:mod:`socialrow.metrics.batch`, which vectorizes each batch over all its frames and gives
exactly what the simulator's per-step path gives (one
:class:`~socialrow.metrics.snapshot.Snapshot` per frame into
:class:`~socialrow.metrics.violations.ViolationTracker` and
:class:`~socialrow.metrics.recorder.EpisodeRecorder`): the same events and per-vehicle
metrics, bit for bit, from the same formulas (``tests/metrics/test_batch.py`` compares them).
The per-step path stays available as ``_score(..., per_frame=True)``, the reference.

The result, :class:`Scores`, holds one row per vehicle (:data:`SCORE_COLUMNS`) and every ROW
event (:data:`EVENT_COLUMNS`), and says which format was read and what was assumed.

Density ρ of A_ROW (eq. 7): with ``density="auto"``, the number of vehicles present in a
frame on the vehicle's direction group (all its lanes) divided by the length of road that
group covers over the whole recording (the range of ``s``, at least ``min_stretch_m``);
recordings that only contain some of the vehicles on the road underestimate it — pass a
number [vehicles/km] then.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
from numpy.typing import NDArray

from socialrow.metrics.arow import ArowConfig
from socialrow.metrics.batch import BatchEpisodeRecorder, BatchViolationTracker, FrameBatch
from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.lanes import (
    GROUP_GAP_RAD,
    LANE_WIDTH_M,
    MIN_DWELL_S,
    RoadFrames,
)
from socialrow.metrics.readers import (
    ReadInfo,
    Trajectories,
    TrajectoryError,
    TrajectorySource,
    read_trajectories,
)
from socialrow.metrics.recorder import EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.recording_lanes import LANE_MODES, RecordingLanes, recording_lanes
from socialrow.metrics.recording_lanes import frame_index_of_starts as _frame_index
from socialrow.metrics.road_users import (
    DEFAULT_SCORED,
    ROAD_USER_TYPES,
    STATIC,
    parked_vehicles,
    parse_types,
)
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.summary import flatten, pet_distribution, reference_rates
from socialrow.metrics.violations import ViolationEvent, ViolationTracker

if TYPE_CHECKING:
    from socialrow.metrics.conflicts import PetColumns

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Progress = Callable[[int, int], None]
"""``progress(done_frames, total_frames)``, called after each chunk of frames."""

SCORE_COLUMNS: tuple[str, ...] = (
    "vehicle_id",
    "first_t_s",
    "last_t_s",
    "frames",
    "duration_s",
    "distance_m",
    "avg_speed_mps",
    "avg_abs_accel_mps2",
    "avg_abs_yaw_rate_radps",
    "min_thw_s",
    "min_ttc_s",
    "row_violations",
    "row_violations_suffered",
    "headway_intrusions",
    "peak_violation_area_m2",
    "peak_violation_depth_m",
    "lane_changes",
    "type",
    "yield_failures",
    "min_pet_s",
    "thw_below_1s_s",
)
"""Columns of the per-vehicle table, in order (``source`` and ``source_id`` may be added).

``type`` is the road-user type (:data:`~socialrow.metrics.road_users.ROAD_USER_TYPES`);
``yield_failures`` counts the events in which the vehicle did not have priority and entered
(or was where it had to yield), judged only where the map carries right-of-way rules
(:mod:`socialrow.metrics.conflicts`); ``min_pet_s`` is its smallest post-encroachment time
where its path crossed another's (inf for none) [s]; ``thw_below_1s_s`` the time it spent
with a leader less than 1 s ahead [s] (:class:`~socialrow.metrics.recorder.EpisodeMetrics`).

``row_violations`` … ``lane_changes``, ``duration_s`` (frames × dt, the time observed) and
``distance_m`` mean exactly what :class:`~socialrow.metrics.recorder.EpisodeMetrics` says;
``peak_violation_depth_m`` is the largest penetration depth of the violations the vehicle
committed [m]; ``first_t_s``/``last_t_s`` bound its track [s]; ``frames`` counts its rows.
``min_thw_s``/``min_ttc_s`` are inf where never defined; the averages of differences are NaN
for single-frame vehicles. The simulator-only fields ``collisions``, ``offroad`` and
``arrived`` are left out: a recording says nothing about them."""

EVENT_COLUMNS: tuple[str, ...] = (
    "owner_id",
    "intruder_id",
    "kind",
    "responsible_id",
    "start_s",
    "end_s",
    "duration_s",
    "peak_area_m2",
    "peak_depth_m",
    "owner_type",
    "intruder_type",
    "rule",
    "priority_id",
    "yield_failure_id",
)
"""Columns of the events table (:class:`~socialrow.metrics.violations.ViolationEvent`, then
both parties' road-user types and the priority verdict: the ``rule`` that decided it —
``lane_priority``, ``keep_lane``, ``right_before_left``, ``tie`` — or ``geometric`` where the
recording's map has no rules (the paper's charge alone), the vehicle that had priority and
the one that failed to yield, -1 where geometric); ``end_s``/``duration_s`` are null for an
event still active when the recording ends."""
_TRACKER_EVENT_COLUMNS = EVENT_COLUMNS[:9]

# Rows per batch of the batched replay: about 10 MB of per-row work arrays.
_MAX_BATCH_ROWS = 65_536

_SCORING_COLUMNS = {"type", "yield_failures", "min_pet_s"}
_RECORDER_COLUMNS = tuple(
    c
    for c in SCORE_COLUMNS
    if c in {f.name for f in fields(EpisodeMetrics)} and c not in _SCORING_COLUMNS
)
_INT_COLUMNS = {
    "vehicle_id",
    "frames",
    "row_violations",
    "row_violations_suffered",
    "headway_intrusions",
    "lane_changes",
    "yield_failures",
}


@dataclass(frozen=True)
class ScoreOptions:
    """How a recording is scored (units in brackets)."""

    arow: ArowConfig = field(default_factory=ArowConfig)
    """A_ROW geometry: maximum deceleration, density coefficient, box form."""
    density: float | str = "auto"
    """Road density ρ for A_ROW [vehicles/km, all lanes], or ``"auto"`` (module docstring)."""
    lanes: str = "auto"
    """``"auto"``, ``"data"``, ``"map"``, ``"cluster"`` or ``"paths"``
    (:mod:`socialrow.metrics.recording_lanes`)."""
    types: frozenset[str] | None = None
    """Road-user types scored (:func:`~socialrow.metrics.road_users.parse_types`); ``None``:
    :data:`~socialrow.metrics.road_users.DEFAULT_SCORED` (parked vehicles and static objects
    are obstacles, never scored unless ``parked`` is given)."""
    lane_width_m: float = LANE_WIDTH_M
    """Nominal lane width for lateral clustering [m]."""
    min_dwell_s: float = MIN_DWELL_S
    """Shortest visit of a clustered lane that counts as being in it [s]."""
    group_gap_rad: float = GROUP_GAP_RAD
    """Angle between vehicle directions that separates direction groups [rad]."""
    min_stretch_m: float = 100.0
    """Floor on the road length used by ``density="auto"`` [m]."""
    chunk_frames: int = 1000
    """Frames per chunk between progress calls (each chunk is scored in batches of whole
    frames of at most 65,536 rows, see :mod:`socialrow.metrics.batch`)."""

    def __post_init__(self) -> None:
        if isinstance(self.density, str):
            if self.density != "auto":
                raise ValueError(f"density must be a number or 'auto', got {self.density!r}")
        elif not (math.isfinite(self.density) and self.density >= 0):
            raise ValueError(f"density must be finite and >= 0, got {self.density}")
        if self.lanes not in LANE_MODES:
            raise ValueError(f"lanes must be one of {', '.join(LANE_MODES)}, got {self.lanes!r}")
        if self.types is not None:
            object.__setattr__(self, "types", parse_types(self.types))
        for name in ("lane_width_m", "min_stretch_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.min_dwell_s) and self.min_dwell_s >= 0):
            raise ValueError(f"min_dwell_s must be finite and >= 0, got {self.min_dwell_s}")
        if self.chunk_frames < 1:
            raise ValueError(f"chunk_frames must be >= 1, got {self.chunk_frames}")


@dataclass(frozen=True)
class Scores:
    """The scores of one recording.

    Attributes:
        vehicles: one row per vehicle, columns :data:`SCORE_COLUMNS` (plus ``source_id``
            when the source's ids were text), sorted by ``vehicle_id``.
        event_table: every A_ROW event in start order, one row each, columns
            :data:`EVENT_COLUMNS` (:attr:`events` gives them as objects).
        info: what was read (``info.format``, ``info.detected``, notes, warnings …).
        lane_source: ``"data"``, ``"lanelets"`` or ``"clustered"``.
        density_veh_km: the density used: the given number, or the mean over rows of the
            automatic one [vehicles/km].
        directions_rad: travel direction of each direction group [rad].
        stretch_m: road length covered by each direction group [m].
        num_lanes: distinct (known) lanes the vehicles used.
        obstacles: road users not scored, by reason: ``static`` objects, ``parked``
            vehicles and types left out by ``types`` (``{"pedestrian": 12}``).
        pet_s: every post-encroachment time measured where two paths crossed [s].
        priority_rules: events were judged by the map's right-of-way rules
            (else the geometric charge alone).
    """

    vehicles: pa.Table
    event_table: pa.Table
    info: ReadInfo
    lane_source: str
    density_veh_km: float
    directions_rad: tuple[float, ...]
    stretch_m: tuple[float, ...]
    num_lanes: int
    obstacles: Mapping[str, int] = field(default_factory=dict)
    pet_s: tuple[float, ...] = ()
    priority_rules: bool = False

    @cached_property
    def events(self) -> tuple[ViolationEvent, ...]:
        """Every A_ROW event in start order as a :class:`ViolationEvent` (built on first
        use: a large recording's tens of thousands of objects cost more than its columns)."""
        t = self.event_table
        cols = [t.column(c).to_pylist() for c in _TRACKER_EVENT_COLUMNS if c != "duration_s"]
        return tuple(
            ViolationEvent(o, i, k, r, s, e, a, d)  # EVENT_COLUMNS order, less duration_s
            for o, i, k, r, s, e, a, d in zip(*cols, strict=True)
        )

    def events_table(self) -> pa.Table:
        """The events as a table with :data:`EVENT_COLUMNS` (:attr:`event_table`)."""
        return self.event_table

    def summary(self) -> dict[str, Any]:
        """Headline figures of the recording, with the human reference rates (plain JSON-able
        values: NaN and inf become ``None``).

        Besides what was read (``source``, ``format``, ``vehicles``, ``frames`` …) and the
        event counts, it holds :func:`~socialrow.metrics.summary.reference_rates` of the
        vehicles (``vehicle_km``, ``vehicle_hours``, ``<count>_per_vehicle_km`` and
        ``_per_vehicle_hour`` of committed ``row_violations``, ``yield_failures`` and
        ``headway_intrusions``, ``share_thw_below_1s``, the ``min_pet`` distribution over
        vehicles), the same distribution over every PET measured (``pet``), ``types``
        (vehicles scored per road-user type), ``obstacles`` (road users not scored, by
        reason), ``priority_rules`` and ``lane_source``. :func:`summary_table` flattens it.
        """
        v = self.vehicles
        kinds = self.event_table.column("kind").to_pylist()

        def col(name: str) -> NDArray[np.float64]:
            return np.asarray(v.column(name).to_numpy(zero_copy_only=False), dtype=float)

        thw = col("min_thw_s")
        finite_thw = thw[np.isfinite(thw)]
        hours = float(col("duration_s").sum()) / 3600.0
        rates = reference_rates(
            col("distance_m"),
            col("duration_s"),
            col("row_violations"),
            col("yield_failures"),
            col("headway_intrusions"),
            col("thw_below_1s_s"),
            col("min_pet_s"),
        )
        type_names = v.column("type").to_pylist()
        types = {t: type_names.count(t) for t in ROAD_USER_TYPES if t in type_names}
        out = {
            "source": self.info.source,
            "format": self.info.format,
            "detected": self.info.detected,
            "vehicles": v.num_rows,
            "frames": self.info.num_frames,
            "rows": self.info.num_rows,
            "dt_s": self.info.dt_s,
            "lane_source": self.lane_source,
            "lanes": self.num_lanes,
            "density_veh_km": self.density_veh_km,
            "row_violations": kinds.count("violation"),
            "headway_intrusions": kinds.count("headway_intrusion"),
            "yield_failures": int(col("yield_failures").sum()),
            "violations_per_vehicle_hour": kinds.count("violation") / hours if hours else 0.0,
            "median_min_thw_s": float(np.median(finite_thw)) if finite_thw.size else None,
            "median_avg_speed_mps": float(np.nanmedian(col("avg_speed_mps")))
            if v.num_rows
            else None,
            "lane_changes": int(pc.sum(v.column("lane_changes")).as_py() or 0),
            **rates,
            "pet": pet_distribution(self.pet_s),
            "types": types,
            "obstacles": dict(self.obstacles),
            "priority_rules": self.priority_rules,
        }
        return _plain(out)


def _plain(value: Any) -> Any:
    """``value`` with NaN and inf floats (also inside dicts) as ``None``."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summary_table(results: Sequence[Scores]) -> pa.Table:
    """One row per recording: :meth:`Scores.summary` flattened
    (:func:`~socialrow.metrics.summary.flatten`: ``min_pet_p50_s``, ``types_car``,
    ``obstacles_parked`` …), the union of the recordings' columns (null where a recording
    has none, e.g. a type it lacks)."""
    rows = [flatten(r.summary()) for r in results]
    names = list(dict.fromkeys(k for row in rows for k in row))
    counts = tuple(f"{group}_" for group in ("types", "obstacles"))
    columns: dict[str, list[Any]] = {}
    for name in names:
        values = [row.get(name) for row in rows]
        if name.startswith(counts):  # a type a recording lacks: none of it
            values = [0 if x is None else x for x in values]
        columns[name] = values
    return pa.table(columns)


def events_table(events: Sequence[ViolationEvent]) -> pa.Table:
    """Events as a pyarrow table with :data:`EVENT_COLUMNS`."""
    return pa.table(
        {
            "owner_id": pa.array([e.owner_id for e in events], pa.int64()),
            "intruder_id": pa.array([e.intruder_id for e in events], pa.int64()),
            "kind": pa.array([e.kind for e in events], pa.string()),
            "responsible_id": pa.array([e.responsible_id for e in events], pa.int64()),
            "start_s": pa.array([e.start_s for e in events], pa.float64()),
            "end_s": pa.array([e.end_s for e in events], pa.float64()),
            "duration_s": pa.array([e.duration_s for e in events], pa.float64()),
            "peak_area_m2": pa.array([e.peak_area_m2 for e in events], pa.float64()),
            "peak_depth_m": pa.array([e.peak_depth_m for e in events], pa.float64()),
        }
    )


def _event_table_from_columns(c: Mapping[str, NDArray[Any]]) -> pa.Table:
    """:func:`events_table` of the events in the columns of
    :meth:`~socialrow.metrics.batch.BatchViolationTracker.event_columns` (the same values,
    without a Python object per event)."""
    headway = np.asarray(c["headway"], dtype=bool)
    owner = np.asarray(c["owner"], dtype=np.int64)
    intruder = np.asarray(c["intruder"], dtype=np.int64)
    start, end = np.asarray(c["start"], dtype=float), np.asarray(c["end"], dtype=float)
    active = np.isnan(end)
    kind = np.where(headway, "headway_intrusion", "violation")
    return pa.table(
        {
            "owner_id": pa.array(owner, pa.int64()),
            "intruder_id": pa.array(intruder, pa.int64()),
            "kind": pa.array(kind.tolist(), pa.string()),
            "responsible_id": pa.array(np.where(headway, owner, intruder), pa.int64()),
            "start_s": pa.array(start, pa.float64()),
            "end_s": pa.array(end, pa.float64(), mask=active),
            "duration_s": pa.array(end - start, pa.float64(), mask=active),
            "peak_area_m2": pa.array(np.asarray(c["peak_area"], dtype=float), pa.float64()),
            "peak_depth_m": pa.array(np.asarray(c["peak_depth"], dtype=float), pa.float64()),
        }
    )


def parse_density(text: str | float | None) -> float | str:
    """The CLI's ``--density N|auto`` as a number [vehicles/km] or ``"auto"``.

    Raises:
        TrajectoryError: on anything else or a negative number.
    """
    if text is None:
        return "auto"
    if isinstance(text, int | float):
        value = float(text)
    elif text.strip().lower() == "auto":
        return "auto"
    else:
        try:
            value = float(text)
        except ValueError:
            raise TrajectoryError("--density", f"{text!r} is neither a number nor 'auto'") from None
    if not (math.isfinite(value) and value >= 0):
        raise TrajectoryError("--density", f"must be >= 0 vehicles/km, got {text!r}")
    return value


def _recording_lanes(
    tr: Trajectories,
    options: ScoreOptions,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> RecordingLanes:
    return recording_lanes(
        tr,
        lanes=options.lanes,
        lane_width_m=options.lane_width_m,
        min_dwell_s=options.min_dwell_s,
        group_gap_rad=options.group_gap_rad,
        heading_cos_sin=heading_cos_sin,
    )


def _row_density(
    tr: Trajectories, frames: RoadFrames, starts: IntArray, options: ScoreOptions
) -> FloatArray:
    """ρ of every row [vehicles/km] (module docstring)."""
    if not isinstance(options.density, str):
        return np.full(tr.num_rows, float(options.density))
    from socialrow.metrics.kernels import frame_group_density

    stretch_km = np.maximum(frames.stretch_m, options.min_stretch_m) / 1000.0
    group = np.ascontiguousarray(frames.group, dtype=np.int64)
    return frame_group_density(starts, group, frames.directions_rad.size, stretch_km)


def score_trajectories(
    source: TrajectorySource | Trajectories,
    format: str = "auto",
    *,
    columns: Mapping[str, str] | str | None = None,
    units: str = "auto",
    frame_rate_hz: float | None = None,
    density: float | str = "auto",
    arow: ArowConfig | None = None,
    lanes: str = "auto",
    lane_width_m: float = LANE_WIDTH_M,
    options: ScoreOptions | None = None,
    progress: Progress | None = None,
) -> Scores:
    """Scores a recording: per-vehicle ROW, safety, efficiency and comfort metrics.

    Args:
        source: anything :func:`~socialrow.metrics.readers.read_trajectories` reads (a file,
            folder, archive, pyarrow table or column mapping), or :class:`Trajectories`.
        format: ``auto``, ``highd``, ``ngsim``, ``interaction``, ``commonroad`` or
            ``generic``.
        columns: source column renaming ``{"old": "new"}`` or ``"old=new,..."``.
        units: ``auto``, ``m`` or ``ft`` (length unit of the source).
        frame_rate_hz: frames per second where the source has no time column.
        density: ρ for A_ROW [vehicles/km, all lanes] or ``"auto"`` (from the recording).
        arow: A_ROW geometry; ``ArowConfig()`` when omitted.
        lanes: ``auto`` (data lanes, else clustering), ``data`` or ``cluster``.
        lane_width_m: nominal lane width for clustering [m].
        options: all scoring options at once (overrides ``density``, ``arow``, ``lanes`` and
            ``lane_width_m``).
        progress: ``progress(done_frames, total_frames)`` after each chunk of frames.

    Returns:
        The :class:`Scores`.

    Raises:
        TrajectoryError: on any input the readers refuse (one line naming file, column, row).
    """
    if options is None:
        try:
            options = ScoreOptions(
                arow=arow if arow is not None else ArowConfig(),
                density=density,
                lanes=lanes,
                lane_width_m=lane_width_m,
            )
        except ValueError as exc:
            raise TrajectoryError("options", str(exc)) from None
    tr = (
        source
        if isinstance(source, Trajectories)
        else read_trajectories(
            source, format, columns=columns, units=units, frame_rate_hz=frame_rate_hz
        )
    )
    return _score(tr, options, progress)


def _score(
    tr: Trajectories,
    options: ScoreOptions,
    progress: Progress | None,
    *,
    per_frame: bool = False,
    max_batch_rows: int = _MAX_BATCH_ROWS,
) -> Scores:
    """Scores read trajectories; ``per_frame=True`` replays them one frame at a time through
    the per-step classes instead (the reference the batched path must equal)."""
    tr, obstacles = _scored_rows(tr, options)
    # One cosine and sine per row, for the direction groups and the A_ROW boxes alike.
    cos_sin = (np.cos(tr.heading_rad), np.sin(tr.heading_rad))
    rl = _recording_lanes(tr, options, cos_sin)
    starts = tr.frame_starts()
    dens = _row_density(tr, rl.frames, starts, options)
    replay = _replay_per_frame if per_frame else _replay_batched
    columns, events = replay(tr, rl, dens, starts, options, progress, max_batch_rows, cos_sin)
    lane_map = getattr(tr, "lane_map", None)
    has_rules = rl.source == "map" and lane_map is not None and lane_map.has_rules
    events, failures = _judged_events(tr, rl, starts, events, has_rules)
    pets = _pets(tr, rl, starts, cos_sin)
    table = _vehicle_table(tr, columns, events, failures, pets)
    return Scores(
        vehicles=table,
        event_table=events,
        info=tr.info,
        lane_source=rl.source,
        density_veh_km=float(dens.mean()) if dens.size else 0.0,
        directions_rad=tuple(float(d) for d in rl.frames.directions_rad),
        stretch_m=tuple(float(d) for d in rl.frames.stretch_m),
        num_lanes=_count_distinct(rl.lane[rl.lane >= 0]),
        obstacles=obstacles,
        pet_s=tuple(pets.pet_s.tolist()),
        priority_rules=has_rules,
    )


def _agent_types(tr: Trajectories) -> IntArray:
    """Type code of every row (cars where the recording has no types)."""
    codes = getattr(tr, "agent_type", None)
    if codes is None:
        return np.zeros(tr.num_rows, dtype=np.int64)
    return np.asarray(codes, dtype=np.int64)


def _scored_rows(tr: Trajectories, options: ScoreOptions) -> tuple[Trajectories, dict[str, int]]:
    """The rows of the road users scored, and how many road users were left out as
    obstacles or by ``types`` (``{"static": n, "parked": n, "<type>": n}``)."""
    codes = _agent_types(tr)
    selected = options.types if options.types is not None else frozenset(DEFAULT_SCORED)
    parked = parked_vehicles(tr.vehicle_id, tr.t_s, tr.x_m, tr.y_m) & (codes != STATIC)
    if "parked" in selected:
        parked[:] = False
    by_type = np.array([t in selected for t in ROAD_USER_TYPES])
    keep = by_type[codes] & (codes != STATIC) & ~parked
    if keep.all():
        return tr, {}
    left_out: dict[str, int] = {}
    dropped = ~keep
    for label, mask in (
        ("static", dropped & (codes == STATIC)),
        ("parked", dropped & parked & (codes != STATIC)),
    ):
        if mask.any():
            left_out[label] = int(np.unique(tr.vehicle_id[mask]).size)
    other = dropped & (codes != STATIC) & ~parked
    for c in np.unique(codes[other]).tolist():
        left_out[ROAD_USER_TYPES[c]] = int(np.unique(tr.vehicle_id[other & (codes == c)]).size)
    return _select(tr, keep), left_out


def _select(tr: Trajectories, keep: NDArray[np.bool_]) -> Trajectories:
    """The rows ``keep`` of a recording (every per-row array masked alike)."""
    import dataclasses

    n = tr.num_rows
    changes = {
        f.name: getattr(tr, f.name)[keep]
        for f in dataclasses.fields(tr)
        if isinstance(getattr(tr, f.name), np.ndarray) and getattr(tr, f.name).shape[:1] == (n,)
    }
    return dataclasses.replace(tr, **changes)


def _event_rows(tr: Trajectories, starts: IntArray, ids: IntArray, t_s: FloatArray) -> IntArray:
    """Row of vehicle ``ids[k]`` at time ``t_s[k]`` (a frame time of the recording)."""
    if ids.size == 0:
        return np.zeros(0, dtype=np.int64)
    times = _frame_times(tr, starts)
    f = np.clip(np.searchsorted(times, t_s - 1e-9), 0, max(times.size - 1, 0))
    # rows are sorted by (frame, id): (frame, id) keys increase with the row
    lo = int(tr.vehicle_id.min())
    span = int(tr.vehicle_id.max()) - lo + 1
    keys = _frame_index(starts) * span + (tr.vehicle_id - lo)
    out: IntArray = np.searchsorted(keys, f * span + (ids - lo)).astype(np.int64)
    return out


def _judged_events(
    tr: Trajectories, rl: RecordingLanes, starts: IntArray, events: pa.Table, has_rules: bool
) -> tuple[pa.Table, dict[int, int]]:
    """The events with both parties' types and the priority verdict
    (:func:`~socialrow.metrics.conflicts.judge_events`), and yield failures per vehicle."""
    from socialrow.metrics.conflicts import judge_events

    owner = np.asarray(events.column("owner_id").to_numpy(), dtype=np.int64)
    intruder = np.asarray(events.column("intruder_id").to_numpy(), dtype=np.int64)
    codes = _agent_types(tr)
    if has_rules or codes.any():  # the event rows are needed (types, headings, lanes)
        start = np.asarray(events.column("start_s").to_numpy(), dtype=np.float64)
        both = _event_rows(tr, starts, np.concatenate([owner, intruder]), np.tile(start, 2))
        ro, ri = both[: owner.size], both[owner.size :]
        owner_code, intruder_code = codes[ro], codes[ri]
    else:  # every road user a car, no rules: nothing to look up
        ro = ri = owner_code = intruder_code = np.zeros(owner.size, dtype=np.int64)
    names = pa.array(ROAD_USER_TYPES, pa.string())
    verdicts = judge_events(
        events.column("kind").to_pylist() if has_rules else [""] * owner.size, ro, ri,
        tr.vehicle_id, tr.heading_rad, rl.priority, rl.changing, has_rules=has_rules,
    )  # fmt: skip
    table = (
        events.append_column("owner_type", names.take(pa.array(owner_code)))
        .append_column("intruder_type", names.take(pa.array(intruder_code)))
        .append_column("rule", pa.array(list(verdicts.rule), pa.string()))
        .append_column("priority_id", pa.array(verdicts.priority_id, pa.int64()))
        .append_column("yield_failure_id", pa.array(verdicts.yield_failure_id, pa.int64()))
    )
    failures: dict[int, int] = {}
    for v in verdicts.yield_failure_id[verdicts.yield_failure_id >= 0].tolist():
        failures[v] = failures.get(v, 0) + 1
    return table, failures


def _pets(
    tr: Trajectories,
    rl: RecordingLanes,
    starts: IntArray,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> PetColumns:
    """PET of every pair whose paths cross: the map's conflict zones, or without a map the
    crossings of the tracks — none where no two travel directions cross (motorways)."""
    from socialrow.metrics.conflicts import PetColumns, driven_lanes, pet_columns, track_zones

    if rl.source == "map" and rl.matched is not None and tr.lane_map is not None:
        zones = tr.lane_map.zones
        table = rl.matched.path_table
        lanes, row_path = driven_lanes(table.lanes, table.max_s_m), rl.matched.path_index
        groups = rl.matched.vehicle_rows
    elif rl.source == "paths" or _directions_cross(rl.frames.directions_rad):
        zones, lanes = track_zones(tr.vehicle_id, tr.x_m, tr.y_m, tr.t_s, tr.width_m, tr.speed_mps)
        row_path, groups = None, None
    else:  # one direction, or two opposite ones: no paths cross
        return PetColumns.empty()
    return pet_columns(
        zones, lanes, tr.vehicle_id, _frame_index(starts), _frame_times(tr, starts), tr.x_m, tr.y_m,
        tr.heading_rad, tr.length_m, row_path=row_path, heading_cos_sin=heading_cos_sin,
        vehicle_rows=groups,
    )  # fmt: skip


def _directions_cross(directions_rad: FloatArray) -> bool:
    """Whether two travel directions of the recording cross (neither parallel nor opposite,
    :data:`~socialrow.metrics.pet.MIN_CROSSING_ANGLE_RAD`): straight roads that meet at a
    junction; a motorway's one or two directions never do."""
    from socialrow.metrics.pet import MIN_CROSSING_ANGLE_RAD

    d = np.asarray(directions_rad, dtype=np.float64)
    sin = np.abs(np.sin(d[:, None] - d[None, :]))
    return bool((sin > np.sin(MIN_CROSSING_ANGLE_RAD)).any())


def _count_distinct(values: IntArray) -> int:
    """Distinct values among non-negative integers: a bincount where their range is small
    (as lane ids are; ``np.unique`` sorts all rows), else ``np.unique``."""
    if values.size == 0:
        return 0
    if int(values.max()) < 4 * values.size + 1024:
        return int(np.count_nonzero(np.bincount(values)))
    return int(np.unique(values).size)


def _frame_times(tr: Trajectories, starts: IntArray) -> FloatArray:
    """Time of each distinct frame [s]: the first frame's time plus frame steps × dt."""
    if not tr.num_rows:
        return np.zeros(0)
    f0, t0 = int(tr.frame[0]), float(tr.t_s[0])
    times = t0 + (tr.frame[starts[:-1]] - f0) * tr.info.dt_s
    return np.asarray(times, dtype=np.float64)


_Replay = tuple[dict[str, NDArray[Any]], pa.Table]
"""The recorder's columns and the events table (:data:`EVENT_COLUMNS`)."""


def _local(leader: IntArray, row0: int) -> IntArray:
    """Leader rows of a batch starting at row ``row0``, in the batch's numbering."""
    return np.where(leader >= 0, leader - row0, -1)


def _replay_batched(
    tr: Trajectories,
    rl: RecordingLanes,
    dens: FloatArray,
    starts: IntArray,
    options: ScoreOptions,
    progress: Progress | None,
    max_batch_rows: int,
    heading_cos_sin: tuple[FloatArray, FloatArray],
) -> _Replay:
    """The recording through :mod:`socialrow.metrics.batch`, in batches of at most
    ``options.chunk_frames`` frames and (unless a single frame has more) ``max_batch_rows``
    rows; progress after each chunk of ``chunk_frames`` frames."""
    nframes = starts.size - 1
    lane, s = rl.recorder_lane, rl.s_m
    whole = FrameBatch(
        _frame_times(tr, starts),
        starts,
        tr.vehicle_id,
        tr.x_m,
        tr.y_m,
        tr.heading_rad,
        tr.speed_mps,
        tr.length_m,
        tr.width_m,
        lane,
        s,
        dens,
    )
    tracker = BatchViolationTracker(options.arow)
    recorder = BatchEpisodeRecorder(tr.info.dt_s)
    for c0 in range(0, nframes, options.chunk_frames):
        c1 = min(nframes, c0 + options.chunk_frames)
        b0 = c0
        while b0 < c1:  # batches of whole frames up to max_batch_rows rows
            limit = starts[b0] + max_batch_rows
            b1 = int(np.searchsorted(starts, limit, side="right")) - 1
            b1 = min(max(b1, b0 + 1), c1)
            # The tracker's batch starts one frame early (its context, a view: no copy).
            f0 = max(b0 - 1, 0)
            rows = slice(int(starts[f0]), int(starts[b1]))
            tracker.update(
                whole.frames(f0, b1),
                (heading_cos_sin[0][rows], heading_cos_sin[1][rows]),
                repeats_last_frame=b0 > 0,
            )
            r0, r1 = int(starts[b0]), int(starts[b1])
            leaders = (_local(rl.leader[r0:r1], r0), rl.gap_m[r0:r1])
            recorder.update(whole.frames(b0, b1), r0, leaders)
            b0 = b1
        if progress is not None:
            progress(c1, nframes)
    return recorder.columns(tracker), _event_table_from_columns(tracker.event_columns())


def _replay_per_frame(
    tr: Trajectories,
    rl: RecordingLanes,
    dens: FloatArray,
    starts: IntArray,
    options: ScoreOptions,
    progress: Progress | None,
    max_batch_rows: int,
    heading_cos_sin: tuple[FloatArray, FloatArray],
) -> _Replay:
    """The recording one :class:`Snapshot` per frame through :class:`ViolationTracker` and
    :class:`EpisodeRecorder` (the simulator's path)."""
    del max_batch_rows, heading_cos_sin
    lane, s = rl.recorder_lane, rl.s_m
    nframes = starts.size - 1
    frame_times = _frame_times(tr, starts)
    tracker = ViolationTracker(options.arow)
    recorder = EpisodeRecorder(tr.info.dt_s)
    ids, x, y, th = tr.vehicle_id, tr.x_m, tr.y_m, tr.heading_rad
    v, ln, wd = tr.speed_mps, tr.length_m, tr.width_m
    for c0 in range(0, nframes, options.chunk_frames):
        c1 = min(nframes, c0 + options.chunk_frames)
        for k in range(c0, c1):
            a, b = int(starts[k]), int(starts[k + 1])
            snap = Snapshot(
                float(frame_times[k]),
                ids[a:b],
                x[a:b],
                y[a:b],
                th[a:b],
                v[a:b],
                ln[a:b],
                wd[a:b],
                lane[a:b],
                s[a:b],
            )
            step = tracker.update_snapshot(snap, dens[a:b])
            leaders = (_local(rl.leader[a:b], a), rl.gap_m[a:b])
            recorder.update(snap, step, snap.ids, leaders=leaders)
        if progress is not None:
            progress(c1, nframes)
    metrics = recorder.finish()
    vids = list(metrics)
    columns: dict[str, NDArray[Any]] = {"vehicle_id": np.asarray(vids, dtype=np.int64)}
    for c in _RECORDER_COLUMNS:
        columns[c] = np.asarray([getattr(metrics[v_], c) for v_ in vids])
    return columns, events_table(tracker.events)


def _vehicle_table(
    tr: Trajectories,
    metrics: Mapping[str, NDArray[Any]],
    events: pa.Table,
    yield_failures: Mapping[int, int] | None = None,
    pets: PetColumns | None = None,
) -> pa.Table:
    """One row per vehicle, sorted by id, from the recorder's columns (any vehicle order),
    which may hold each vehicle's ``frames``, ``first_row`` and ``last_row`` already; with
    each vehicle's type, yield failures and minimum PET."""
    if "first_row" in metrics:  # rows are sorted by frame: a track's times increase
        row = np.argsort(metrics["vehicle_id"])
        vids, counts = metrics["vehicle_id"][row], metrics["frames"][row]
        first_t, last_t = tr.t_s[metrics["first_row"][row]], tr.t_s[metrics["last_row"][row]]
    else:
        vids, first_idx, counts = np.unique(tr.vehicle_id, return_index=True, return_counts=True)
        first_t, last_t = tr.t_s[first_idx], np.full(vids.size, -np.inf)
        np.maximum.at(last_t, np.searchsorted(vids, tr.vehicle_id), tr.t_s)
    depth = np.zeros(vids.size)
    viol = events.column("kind").to_numpy(zero_copy_only=False) == "violation"
    if viol.any():
        intruder = events.column("intruder_id").to_numpy()[viol]
        who = np.searchsorted(vids, intruder)
        np.maximum.at(depth, who, events.column("peak_depth_m").to_numpy()[viol])
    row = np.argsort(metrics["vehicle_id"], kind="stable")  # recorder order -> id order
    if not np.array_equal(metrics["vehicle_id"][row], vids):
        raise AssertionError("the recorder's vehicles differ from the recording's")
    cols: dict[str, Any] = {c: np.asarray(metrics[c])[row] for c in _RECORDER_COLUMNS}
    cols["peak_violation_depth_m"] = depth
    cols["vehicle_id"] = vids
    cols["first_t_s"] = first_t
    cols["last_t_s"] = last_t
    cols["frames"] = counts
    codes = _agent_types(tr)
    if "first_row" in metrics:
        code_of = codes[np.asarray(metrics["first_row"])[np.argsort(metrics["vehicle_id"])]]
    else:
        code_of = codes[np.unique(tr.vehicle_id, return_index=True)[1]]
    type_names: list[str] = np.array(ROAD_USER_TYPES, dtype=object)[code_of].tolist()
    failures = yield_failures or {}
    cols["yield_failures"] = np.array([failures.get(int(v), 0) for v in vids], dtype=np.int64)
    min_pet = np.full(vids.size, np.inf)
    if pets is not None and pets.size:  # both parties of every PET (vids: sorted, unique)
        who = np.searchsorted(vids, np.concatenate([pets.first_id, pets.second_id]))
        np.minimum.at(min_pet, who, np.tile(pets.pet_s, 2))
    cols["min_pet_s"] = min_pet
    arrays = {
        c: pa.array(cols[c], pa.int64() if c in _INT_COLUMNS else pa.float64())
        for c in SCORE_COLUMNS
        if c != "type"
    }
    arrays["type"] = pa.array(list(type_names), pa.string())
    arrays = {c: arrays[c] for c in SCORE_COLUMNS}
    if tr.info.id_labels:
        arrays["source_id"] = pa.array([tr.info.id_labels.get(i, str(i)) for i in vids.tolist()])
    meta = {
        "socialrow.format": tr.info.format,
        "socialrow.source": tr.info.source,
    }
    return pa.table(arrays, metadata=meta)


# ---------------------------------------------------------------------- writing


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_table(table: pa.Table, path: str | os.PathLike[str]) -> Path:
    """Writes a table atomically as CSV, Parquet or JSON, by the file's extension.

    The table goes to a temporary file in the destination folder first and replaces
    ``path`` only when complete, so an error never leaves a half-written file. CSV keeps
    ``inf``/``nan`` as text; JSON (a list of records) writes them as ``null``.

    Args:
        table: what to write.
        path: ``*.csv``, ``*.parquet`` / ``*.pq`` or ``*.json``.

    Returns:
        The path written.

    Raises:
        TrajectoryError: on another extension.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq", ".json"):
        raise TrajectoryError(str(out), "output must end in .csv, .parquet or .json")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            if suffix == ".csv":
                pacsv.write_csv(table, fh)
            elif suffix in (".parquet", ".pq"):
                pq.write_table(table, fh)
            else:
                records = [{k: _json_value(v) for k, v in row.items()} for row in table.to_pylist()]
                fh.write(json.dumps(records, indent=1, allow_nan=False).encode())
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return out


def score_files(
    paths: Sequence[str | os.PathLike[str]],
    format: str = "auto",
    columns: Mapping[str, str] | str | None = None,
    units: str = "auto",
    density: float | str | None = "auto",
    out: str | os.PathLike[str] | None = None,
    events_out: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    *,
    frame_rate_hz: float | None = None,
    options: ScoreOptions | None = None,
    map: str | os.PathLike[str] | LaneMap | None = None,
    summary_out: str | os.PathLike[str] | None = None,
) -> list[Scores]:
    """Scores several recordings; what ``socialrow score FILE...`` runs.

    Every file is scored on its own (vehicles of different files never interact). The
    outputs, written only after every file has been scored (atomically, see
    :func:`write_table`), stack the files' tables with a leading ``source`` column; the
    summary has one row per file (:func:`summary_table`).

    Args:
        paths: recordings (files, folders or archives).
        format: ``auto`` or a format name, for every file.
        columns: renaming ``{"old": "new"}`` or ``"old=new,..."`` for every file.
        units: ``auto``, ``m`` or ``ft``.
        density: ρ [vehicles/km], ``"auto"`` or a ``--density`` string.
        out: per-vehicle table destination (``.csv``, ``.parquet``, ``.json``) or ``None``.
        events_out: events table destination or ``None``.
        progress: ``progress(done_frames, total_frames)`` summed over the files read so far
            (``total_frames`` grows as each file is read).
        frame_rate_hz: frames per second where a file has no time column.
        options: scoring options (its ``density`` is replaced by ``density``).
        map: the lane map of every file (a lanelet2 ``.osm``, an Argoverse 2
            ``log_map_archive_*.json``, a CommonRoad ``.xml`` or a
            :class:`~socialrow.metrics.lane_map.LaneMap`), ``"none"`` to look for no map
            beside a recording, ``None`` for each file's own (see
            :func:`~socialrow.metrics.readers.read_trajectories`).
        summary_out: per-recording summary destination (``.csv``, ``.parquet``, ``.json``)
            or ``None``: :meth:`Scores.summary` flattened, one row per file.

    Returns:
        The scores of each file, in order.

    Raises:
        TrajectoryError: on the first bad file (nothing is written then).
    """
    if not paths:
        raise TrajectoryError("score", "no file given")
    dens = parse_density(density)
    base = options or ScoreOptions()
    try:
        opts = ScoreOptions(
            **{**{f.name: getattr(base, f.name) for f in fields(base)}, "density": dens}
        )
    except ValueError as exc:
        raise TrajectoryError("options", str(exc)) from None
    for target in (out, events_out, summary_out):
        if target is not None and Path(target).suffix.lower() not in (
            ".csv",
            ".parquet",
            ".pq",
            ".json",
        ):
            raise TrajectoryError(str(target), "output must end in .csv, .parquet or .json")
    results: list[Scores] = []
    done_before = 0
    total_known = 0
    for path in paths:
        tr = read_trajectories(
            path, format, columns=columns, units=units, frame_rate_hz=frame_rate_hz, map=map
        )
        total_known += tr.info.num_frames

        def relay(
            done: int, _total: int, base_done: int = done_before, total: int = total_known
        ) -> None:
            if progress is not None:
                progress(base_done + done, total)

        results.append(_score(tr, opts, relay))
        done_before += tr.info.num_frames
    if out is not None:
        write_table(_stack([r.vehicles for r in results], results), out)
    if events_out is not None:
        write_table(_stack([r.events_table() for r in results], results), events_out)
    if summary_out is not None:
        write_table(summary_table(results), summary_out)
    return results


def _stack(tables: list[pa.Table], results: list[Scores]) -> pa.Table:
    """Concatenates per-file tables with a leading ``source`` column."""
    parts = []
    for t, r in zip(tables, results, strict=True):
        t = t.replace_schema_metadata(None)
        src = pa.array([os.path.basename(r.info.source.rstrip("/"))] * t.num_rows, pa.string())
        parts.append(t.add_column(0, "source", src))
    return pa.concat_tables(parts, promote_options="default")


def headway_series(
    source: TrajectorySource | Trajectories,
    format: str = "auto",
    *,
    columns: Mapping[str, str] | str | None = None,
    units: str = "auto",
    options: ScoreOptions | None = None,
) -> pa.Table:
    """Per-row leader, gap, THW and TTC of a recording — the per-frame inputs of
    ``min_thw_s``/``min_ttc_s``: the leaders scoring uses (same lane, or along the lane map's
    paths, or the followers' own tracks: :mod:`socialrow.metrics.recording_lanes`), with
    :func:`~socialrow.metrics.headway.time_headway` and
    :func:`~socialrow.metrics.headway.time_to_collision`; obstacles (static, parked) and
    types left out by ``options.types`` have no rows.

    Args:
        source: as for :func:`score_trajectories`.
        format: as for :func:`score_trajectories`.
        columns: as for :func:`score_trajectories`.
        units: as for :func:`score_trajectories`.
        options: lane options (``lanes``, ``lane_width_m`` …).

    Returns:
        A table with ``vehicle_id, frame, t_s, lane_id`` (the lane scoring reports: the
        data's, a clustered one, a map lane's index; -1 unknown and for lanes from paths),
        ``leader_id`` (-1 for none), ``gap_m`` (bumper to bumper along the path; inf for
        none), ``thw_s`` and ``ttc_s`` (inf where undefined), in canonical row order.

    Raises:
        TrajectoryError: on input the readers refuse.
    """
    from socialrow.metrics.headway import time_headway, time_to_collision

    opts = options or ScoreOptions()
    tr = (
        source
        if isinstance(source, Trajectories)
        else read_trajectories(source, format, columns=columns, units=units)
    )
    tr, _obstacles = _scored_rows(tr, opts)
    rl = _recording_lanes(tr, opts)  # the scorer's own leaders, whatever the lane source
    lane, leader, gap = rl.lane, rl.leader, rl.gap_m
    v = tr.speed_mps
    v_lead = np.where(leader >= 0, v[np.maximum(leader, 0)], 0.0)
    return pa.table(
        {
            "vehicle_id": tr.vehicle_id,
            "frame": tr.frame,
            "t_s": tr.t_s,
            "lane_id": lane,
            "leader_id": np.where(leader >= 0, tr.vehicle_id[np.maximum(leader, 0)], -1),
            "gap_m": gap,
            "thw_s": time_headway(gap, v),
            "ttc_s": time_to_collision(gap, v, v_lead),
        }
    )
