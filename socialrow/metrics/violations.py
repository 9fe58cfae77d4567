"""Right-of-way violation events: who entered whose A_ROW, and who is responsible.

Call :meth:`ViolationTracker.update` once per time step with every vehicle's state. The
tracker builds every vehicle's A_ROW box (:mod:`socialrow.metrics.arow`) and footprint, finds
each pair (owner j, intruder i ≠ j) where i's footprint overlaps j's box, and turns those
overlaps into *events*.

Rules:

* **Events, not steps.** An event of the ordered pair (j, i) starts at the first step at which
  the overlap area exceeds ``min_overlap_m2`` and ends at the first later step at which it does
  not (``end_s`` is that step's time), or when either vehicle disappears from the scene. One
  overlap lasting many steps is one event; a new overlap after a gap is a new event.
* **Attribution at the start step**, from the previous step's geometry expressed in j's
  previous box frame (``s`` along the box axis from its origin, ``n`` to the left, see
  :class:`~socialrow.metrics.arow.ArowBoxes`). Let ``lat`` be the separation of i's previous
  footprint from the box's lateral band ``|n| ≤ ω_j/2`` and ``lon`` its separation from the
  box's longitudinal extent ``0 ≤ s ≤ L_j`` (both 0 when the projections overlap):

  - only ``lat > 0``: i came in across the lateral sides (cut-in, merge, crossing) → kind
    ``"violation"``, committed by i (responsible), suffered by j;
  - only ``lon > 0``: i was already in j's band (same lane, ahead) and j closed the gap from
    behind or its box grew → kind ``"headway_intrusion"``, charged to j (responsible);
  - both ``> 0``: the axis whose separation closed last decides. With the signed separations
    ``d`` (negative = penetration) at the previous and current step, the gap on each axis
    closes at the fraction ``d_prev / (d_prev − d_now)`` of the step (separation ÷ closing
    speed); the larger fraction wins, lateral on a tie;
  - no previous step for i or j (first frame, a vehicle that just appeared), or neither
    separation > 0 at the previous step: use the current geometry: i's centre inside j's
    lateral band → ``"headway_intrusion"``, else ``"violation"``.

  Separations and ties use a tolerance of 1e-9 m (resp. 1e-9) so that the rounding noise of a
  rotated scene cannot flip a decision.
* **Severity**: each event keeps its peak overlap area [m²] and peak SAT penetration depth [m]
  (:func:`~socialrow.metrics.overlap.penetration_depth`).
* **Counts** per vehicle id: ``committed`` = "violation" events as intruder, ``suffered`` =
  "violation" events as owner, ``headway_intrusions`` = "headway_intrusion" events as owner.
  Hence Σ committed = Σ suffered.

With the default oriented boxes everything is measured in heading-aligned frames, so counts are
invariant under a rigid motion of the whole scene and under a relabelling of the ids.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.arow import ArowBoxes, ArowConfig, _arow_geometry
from socialrow.metrics.geometry import (
    FloatArray,
    IntArray,
    _as_int_vector,
    _as_vector,
    _to_frame,
)
from socialrow.metrics.kernels import frame_overlaps
from socialrow.metrics.overlap import (
    DEGENERATE_AREA_M2,
    _overlap_area_ccw,
    _penetration_depth_ccw,
)
from socialrow.metrics.snapshot import IdIndex, Snapshot

ViolationKind = Literal["violation", "headway_intrusion"]

_SEPARATION_TOL_M = 1e-9
_TIE_TOL = 1e-9


_NO_IDS = np.zeros(0, dtype=np.int64)


@dataclass(frozen=True)
class ViolationEvent:
    """One entry of vehicle ``intruder_id``'s footprint into vehicle ``owner_id``'s A_ROW."""

    owner_id: int
    """Vehicle j whose A_ROW is entered."""
    intruder_id: int
    """Vehicle i whose footprint enters."""
    kind: ViolationKind
    """``"violation"`` (i entered across the box's lateral sides) or ``"headway_intrusion"``
    (j closed the gap onto i from behind)."""
    responsible_id: int
    """The intruder for a violation, the owner for a headway intrusion."""
    start_s: float
    """Time of the first step with overlap [s]."""
    end_s: float | None
    """Time of the first step without overlap [s]; ``None`` while the event is active."""
    peak_area_m2: float
    """Largest overlap area so far [m²]."""
    peak_depth_m: float
    """Largest SAT penetration depth so far [m]."""

    @property
    def duration_s(self) -> float | None:
        """``end_s − start_s`` [s], ``None`` while active."""
        return None if self.end_s is None else self.end_s - self.start_s


@dataclass(frozen=True)
class StepViolations:
    """The overlaps active at one step (``K`` pairs) and the events that started or ended.

    Rows are sorted by ``(owner_id, intruder_id)``. For the reward of vehicle ``v`` use the
    rows with ``responsible_id == v`` (see :func:`socialrow.metrics.rewards.row_reward`).
    """

    t_s: float
    """Time of the step [s]."""
    owner_id: IntArray
    """``(K,)`` owner j of each active pair."""
    intruder_id: IntArray
    """``(K,)`` intruder i of each active pair."""
    kind: NDArray[np.str_]
    """``(K,)`` ``"violation"`` or ``"headway_intrusion"``."""
    responsible_id: IntArray
    """``(K,)`` the vehicle charged with each pair."""
    area_m2: FloatArray
    """``(K,)`` overlap area [m²]."""
    depth_m: FloatArray
    """``(K,)`` SAT penetration depth [m]."""
    delta_area_m2: FloatArray
    """``(K,)`` change of the overlap area since the previous step [m²]; at the start step the
    whole area."""
    age_s: FloatArray
    """``(K,)`` time since the event started [s] (0 at its start step)."""
    started: tuple[ViolationEvent, ...]
    """Events that started at this step."""
    ended: tuple[ViolationEvent, ...]
    """Events that ended at this step (their ``end_s`` is ``t_s``)."""

    def __len__(self) -> int:
        return int(self.owner_id.shape[0])

    def responsible_mask(self, vehicle_id: int) -> NDArray[np.bool_]:
        """``(K,)`` mask of the pairs charged to ``vehicle_id``."""
        return self.responsible_id == vehicle_id


_EMPTY_INT = np.zeros(0, dtype=np.int64)
_EMPTY_FLOAT = np.zeros(0, dtype=np.float64)
_EMPTY_KIND = np.zeros(0, dtype="<U17")
for _array in (_EMPTY_INT, _EMPTY_FLOAT, _EMPTY_KIND):
    _array.flags.writeable = False


def _no_violations(t_s: float) -> StepViolations:
    """A step without any overlap and without events (read-only empty arrays)."""
    return StepViolations(
        t_s=t_s,
        owner_id=_EMPTY_INT,
        intruder_id=_EMPTY_INT,
        kind=_EMPTY_KIND,
        responsible_id=_EMPTY_INT,
        area_m2=_EMPTY_FLOAT,
        depth_m=_EMPTY_FLOAT,
        delta_area_m2=_EMPTY_FLOAT,
        age_s=_EMPTY_FLOAT,
        started=(),
        ended=(),
    )


def _box_rows(boxes: ArowBoxes, rows: IntArray) -> ArowBoxes:
    """The boxes of the given rows."""
    return ArowBoxes(*(field[rows] for field in boxes))


def _signed_gaps(corners: FloatArray, box: ArowBoxes) -> tuple[FloatArray, FloatArray]:
    """Signed separations of footprints from boxes, per box axis (negative = penetration).

    Args:
        corners: ``(K, 4, 2)`` footprints [m].
        box: ``K`` boxes, row k paired with footprint k.

    Returns:
        ``(lon, lat)``: ``(K,)`` separations [m] of the footprint's projection from the box
        extent ``[0, length]`` along the box axis and from the band ``[-width/2, width/2]``
        across it.
    """
    local = _to_frame(corners, box.origin, box.axis_heading)
    s, n = local[..., 0], local[..., 1]
    lon = np.maximum(s.min(axis=1) - box.length_m, -s.max(axis=1))
    half = 0.5 * box.width_m
    lat = np.maximum(n.min(axis=1) - half, -half - n.max(axis=1))
    return lon, lat


class _Frame:
    """One step's geometry, kept for attribution at the next step."""

    __slots__ = ("_order", "_sorted_ids", "boxes", "codes", "footprints", "ids")

    def __init__(
        self, ids: IntArray, codes: IntArray, boxes: ArowBoxes, footprints: FloatArray
    ) -> None:
        self.ids = ids
        self.codes = codes
        self.boxes = boxes
        self.footprints = footprints
        # sorted on the first lookup: only a step that starts events looks up the step before
        self._order: IntArray | None = None
        self._sorted_ids: IntArray = ids

    def lookup(self, query: IntArray) -> tuple[IntArray, NDArray[np.bool_]]:
        """Row of each queried id in this frame, and whether it was present."""
        if self.ids.size == 0:
            return np.zeros(query.shape, dtype=np.int64), np.zeros(query.shape, dtype=bool)
        if self._order is None:
            self._order = np.argsort(self.ids, kind="stable")
            self._sorted_ids = self.ids[self._order]
        pos = np.minimum(np.searchsorted(self._sorted_ids, query), self._sorted_ids.size - 1)
        return self._order[pos], self._sorted_ids[pos] == query


class _EventTable:
    """All events as growable columns, one row per event (vectorized updates)."""

    _COLUMNS: ClassVar[dict[str, type]] = {
        "owner": np.int64,
        "intruder": np.int64,
        "headway": np.bool_,
        "start": np.float64,
        "end": np.float64,
        "peak_area": np.float64,
        "peak_depth": np.float64,
        "last_area": np.float64,
    }

    def __init__(self) -> None:
        self.size = 0
        self.col: dict[str, NDArray[Any]] = {
            k: np.zeros(64, dtype=d) for k, d in self._COLUMNS.items()
        }

    def append(
        self,
        owner: IntArray,
        intruder: IntArray,
        headway: NDArray[np.bool_],
        t: float | FloatArray,
    ) -> IntArray:
        """Adds active events starting at ``t`` (one time, or one per event) with zero area;
        returns their rows."""
        k = owner.shape[0]
        if self.size + k > self.col["owner"].shape[0]:
            cap = max(2 * self.col["owner"].shape[0], self.size + k)
            for name, arr in self.col.items():
                grown = np.zeros(cap, dtype=arr.dtype)
                grown[: self.size] = arr[: self.size]
                self.col[name] = grown
        rows = np.arange(self.size, self.size + k)
        c = self.col
        c["owner"][rows], c["intruder"][rows], c["headway"][rows] = owner, intruder, headway
        c["start"][rows], c["end"][rows] = t, np.nan
        c["peak_area"][rows] = c["peak_depth"][rows] = c["last_area"][rows] = 0.0
        self.size += k
        return rows

    def frozen(self, row: int) -> ViolationEvent:
        """The event of one row as a :class:`ViolationEvent`."""
        c = self.col
        owner, intruder = int(c["owner"][row]), int(c["intruder"][row])
        headway = bool(c["headway"][row])
        end = float(c["end"][row])
        return ViolationEvent(
            owner_id=owner,
            intruder_id=intruder,
            kind="headway_intrusion" if headway else "violation",
            responsible_id=owner if headway else intruder,
            start_s=float(c["start"][row]),
            end_s=None if np.isnan(end) else end,
            peak_area_m2=float(c["peak_area"][row]),
            peak_depth_m=float(c["peak_depth"][row]),
        )


class ViolationTracker:
    """Tracks A_ROW overlaps over time as attributed violation events.

    Args:
        config: how boxes are built; ``ArowConfig()`` when omitted.
        min_overlap_m2: overlap area [m²] above which a footprint is inside a box; the
            default (1 mm²) only absorbs rounding noise of touching shapes.

    Example:
        >>> tracker = ViolationTracker()
        >>> step = tracker.update(0.0, ids, x, y, heading, speed, length, width, 100.0)
        >>> tracker.counts(ids[0])
        {'committed': 0, 'suffered': 0, 'headway_intrusions': 0}
    """

    def __init__(self, config: ArowConfig | None = None, *, min_overlap_m2: float = 1e-6):
        if not (np.isfinite(min_overlap_m2) and min_overlap_m2 >= 0):
            raise ValueError(f"min_overlap_m2 must be finite and >= 0, got {min_overlap_m2}")
        self.config = config if config is not None else ArowConfig()
        self.min_overlap_m2 = float(min_overlap_m2)
        self.reset()

    def reset(self) -> None:
        """Forgets all events, counts and the previous step."""
        self._index = IdIndex()
        self._table = _EventTable()
        self._counts = np.zeros((0, 3), dtype=np.int64)  # by id index: committed, suffered, hw
        self._act_key = np.zeros(0, dtype=np.int64)  # sorted pair keys of the active events
        self._act_row = np.zeros(0, dtype=np.int64)  # their event rows
        self._prev: _Frame | None = None
        self._t_s: float | None = None
        self._events_cache: tuple[ViolationEvent, ...] | None = None

    # ------------------------------------------------------------------ queries
    @property
    def events(self) -> tuple[ViolationEvent, ...]:
        """All events so far, finished and active, in start order."""
        if self._events_cache is None:
            self._events_cache = tuple(self._table.frozen(r) for r in range(self._table.size))
        return self._events_cache

    @property
    def active(self) -> tuple[ViolationEvent, ...]:
        """The active events (one per overlapping (owner, intruder) pair), in start order."""
        return tuple(self._table.frozen(r) for r in np.sort(self._act_row).tolist())

    @property
    def boxes(self) -> ArowBoxes | None:
        """The A_ROW boxes of the last step (rows follow its ``ids``), ``None`` before any."""
        return None if self._prev is None else self._prev.boxes

    @property
    def ids(self) -> IntArray | None:
        """The vehicle ids of the last step, ``None`` before any."""
        return None if self._prev is None else self._prev.ids

    def counts(self, vehicle_id: int) -> dict[str, int]:
        """Cumulative counts of one vehicle (zeros for an id never seen).

        Returns:
            ``{"committed": …, "suffered": …, "headway_intrusions": …}``.
        """
        committed, suffered, headway = self.count_arrays(np.array([int(vehicle_id)]))
        return {
            "committed": int(committed[0]),
            "suffered": int(suffered[0]),
            "headway_intrusions": int(headway[0]),
        }

    def count_arrays(self, ids: ArrayLike) -> tuple[IntArray, IntArray, IntArray]:
        """Cumulative counts of many vehicles (zeros for ids never seen).

        Args:
            ids: ``(N,)`` vehicle ids.

        Returns:
            ``(committed, suffered, headway_intrusions)``, each ``(N,)`` int64.
        """
        index, found = self._index.find(_as_int_vector("ids", ids))
        out = np.zeros((index.shape[0], 3), dtype=np.int64)
        out[found] = self._counts[index[found]]
        return out[:, 0], out[:, 1], out[:, 2]

    # ------------------------------------------------------------------ update
    def update_snapshot(self, snapshot: Snapshot, density_veh_km: ArrayLike) -> StepViolations:
        """:meth:`update` from a :class:`~socialrow.metrics.snapshot.Snapshot` (already
        validated, so only the density is checked)."""
        return self._update(
            snapshot.t_s,
            snapshot.ids,
            snapshot.x,
            snapshot.y,
            snapshot.heading,
            snapshot.speed,
            snapshot.length,
            snapshot.width,
            np.full(snapshot.n, float(density_veh_km))
            if isinstance(density_veh_km, float) and 0.0 <= density_veh_km < np.inf
            else _as_vector("density_veh_km", density_veh_km, snapshot.n, min_value=0.0),
        )

    def update(
        self,
        t_s: float,
        ids: ArrayLike,
        x: ArrayLike,
        y: ArrayLike,
        heading: ArrayLike,
        speed: ArrayLike,
        length: ArrayLike,
        width: ArrayLike,
        density_veh_km: ArrayLike,
    ) -> StepViolations:
        """Advances the tracker by one step.

        Args:
            t_s: time of the step [s], strictly increasing between calls.
            ids: ``(N,)`` unique integer vehicle ids.
            x: ``(N,)`` vehicle centre x [m].
            y: ``(N,)`` vehicle centre y [m].
            heading: ``(N,)`` heading [rad].
            speed: ``(N,)`` speed [m/s].
            length: ``(N,)`` (or scalar) vehicle length [m], > 0.
            width: ``(N,)`` (or scalar) vehicle width [m], > 0.
            density_veh_km: road density [vehicles/km, all lanes], scalar or ``(N,)``.

        Returns:
            This step's overlaps and started/ended events.

        Raises:
            ValueError: on bad shapes, NaN/inf, duplicate ids or a non-increasing time.
        """
        vid = _as_int_vector("ids", ids)
        n = vid.shape[0]
        if n > 1 and np.unique(vid).size != n:
            raise ValueError("ids must be unique within a step")
        return self._update(
            float(t_s),
            vid,
            _as_vector("x", x, n),
            _as_vector("y", y, n),
            _as_vector("heading", heading, n),
            _as_vector("speed", speed, n),
            _as_vector("length", length, n, strictly_positive=True),
            _as_vector("width", width, n, strictly_positive=True),
            _as_vector("density_veh_km", density_veh_km, n, min_value=0.0),
        )

    def _update(
        self,
        t: float,
        vid: IntArray,
        xs: FloatArray,
        ys: FloatArray,
        th: FloatArray,
        sp: FloatArray,
        ln: FloatArray,
        wd: FloatArray,
        rho: FloatArray,
    ) -> StepViolations:
        """:meth:`update` on validated arrays."""
        if not np.isfinite(t):
            raise ValueError(f"t_s must be finite, got {t}")
        if self._t_s is not None and t <= self._t_s:
            raise ValueError(f"t_s must increase between updates: {t} after {self._t_s}")
        codes = self._index.add(vid)
        if len(self._index) > self._counts.shape[0]:
            grown = np.zeros((max(len(self._index), 2 * self._counts.shape[0]), 3), np.int64)
            grown[: self._counts.shape[0]] = self._counts
            self._counts = grown
        cos_sin = (np.cos(th), np.sin(th))  # shared by the boxes and the footprints
        boxes, box_bounds, fps, fp_bounds = _arow_geometry(
            xs, ys, th, sp, ln, wd, rho, self.config, cos_sin
        )
        frame = _Frame(vid, codes, boxes, fps)
        ia, ib, area, depth = self._overlaps(boxes, fps, box_bounds, fp_bounds)
        step = self._advance(t, frame, ia, ib, area, depth)
        self._prev = frame
        self._t_s = t
        return step

    def _overlaps(
        self, boxes: ArowBoxes, fps: FloatArray, box_bounds: FloatArray, fp_bounds: FloatArray
    ) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
        """Owner rows, intruder rows, areas and depths of the overlapping pairs: the batched
        tracker's compiled frame pass (:func:`~socialrow.metrics.kernels.frame_overlaps`) on
        this one frame — the same pairs, areas and depths as :func:`_overlapping_pairs` on
        the bounding-box candidates, in one call instead of ~40 NumPy calls per step.

        Args:
            boxes: this step's A_ROW boxes; ``fps`` ``(N, 4, 2)`` the footprints [m].
            box_bounds: ``(4, N)`` the boxes' x_min, x_max, y_min, y_max [m]; ``fp_bounds``
                the footprints'.
        """
        owner = boxes.length_m * boxes.width_m > DEGENERATE_AREA_M2
        ia, ib, area, depth = frame_overlaps(
            np.array([0, fps.shape[0]], dtype=np.int64),
            0,
            _NO_IDS,  # one frame: no previous frame's order to reuse, ids never read
            owner,
            boxes.corners,
            fps,
            box_bounds[0],
            box_bounds[1],
            box_bounds[2],
            box_bounds[3],
            fp_bounds[0],
            fp_bounds[1],
            fp_bounds[2],
            fp_bounds[3],
            self.min_overlap_m2,
        )
        return ia, ib, area, depth

    def _advance(
        self,
        t: float,
        frame: _Frame,
        ia: IntArray,
        ib: IntArray,
        area: FloatArray,
        depth: FloatArray,
    ) -> StepViolations:
        """Matches this step's overlaps with the active events; starts and ends events."""
        if ia.shape[0] == 0 and self._act_key.shape[0] == 0:
            return _no_violations(t)  # nothing active, nothing new: the common quiet step
        owner, intruder = frame.ids[ia], frame.ids[ib]
        order = np.lexsort((intruder, owner))
        ia, ib, owner, intruder = ia[order], ib[order], owner[order], intruder[order]
        area, depth = area[order], depth[order]
        key = (frame.codes[ia] << 31) | frame.codes[ib]
        k = key.shape[0]
        n_act = self._act_key.shape[0]
        if n_act and k:
            pos = np.minimum(np.searchsorted(self._act_key, key), n_act - 1)
            found = self._act_key[pos] == key
        else:
            pos, found = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=bool)
        rows = np.empty(k, dtype=np.int64)
        rows[found] = self._act_row[pos[found]]
        matched = np.zeros(n_act, dtype=bool)
        matched[pos[found]] = True
        ended_rows = self._act_row[~matched]

        table, col = self._table, self._table.col
        col["end"][ended_rows] = t
        new = np.nonzero(~found)[0]
        started_rows = np.zeros(0, dtype=np.int64)
        if new.size:
            headway = self._attribute(frame, ia[new], ib[new])
            started_rows = table.append(owner[new], intruder[new], headway, t)
            rows[new] = started_rows
            oc, ic = frame.codes[ia[new]], frame.codes[ib[new]]
            np.add.at(self._counts[:, 0], ic[~headway], 1)
            np.add.at(self._counts[:, 1], oc[~headway], 1)
            np.add.at(self._counts[:, 2], oc[headway], 1)

        delta = area - col["last_area"][rows]
        age = t - col["start"][rows]
        col["last_area"][rows] = area
        col["peak_area"][rows] = np.maximum(col["peak_area"][rows], area)
        col["peak_depth"][rows] = np.maximum(col["peak_depth"][rows], depth)
        headway_rows = col["headway"][rows]

        by_key = np.argsort(key)
        self._act_key, self._act_row = key[by_key], rows[by_key]
        self._events_cache = None
        return StepViolations(
            t_s=t,
            owner_id=owner,
            intruder_id=intruder,
            kind=np.where(headway_rows, "headway_intrusion", "violation"),
            responsible_id=np.where(headway_rows, owner, intruder),
            area_m2=area,
            depth_m=depth,
            delta_area_m2=delta,
            age_s=age,
            started=tuple(table.frozen(r) for r in started_rows.tolist()),
            ended=tuple(table.frozen(r) for r in np.sort(ended_rows).tolist()),
        )

    def _attribute(self, frame: _Frame, ia: IntArray, ib: IntArray) -> NDArray[np.bool_]:
        """For new overlaps (owner rows ``ia``, intruder rows ``ib`` of ``frame``): True where
        the event is a headway intrusion, False where it is a violation (module rules)."""
        prev = self._prev
        if prev is None:
            return _attribute_pairs(frame.boxes, frame.footprints, ia, ib)
        ja, found_a = prev.lookup(frame.ids[ia])
        jb, found_b = prev.lookup(frame.ids[ib])
        return _attribute_pairs(
            frame.boxes,
            frame.footprints,
            ia,
            ib,
            (prev.boxes, prev.footprints, ja, jb, found_a & found_b),
        )


def _owner_rows(boxes: ArowBoxes) -> IntArray:
    """Rows whose box is not degenerate (only those can be entered)."""
    return np.nonzero(boxes.length_m * boxes.width_m > DEGENERATE_AREA_M2)[0]


def _overlapping_pairs(
    box_corners: FloatArray, fps: FloatArray, ia: IntArray, ib: IntArray, min_overlap_m2: float
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """The candidate pairs (box ``ia`` entered by footprint ``ib``) whose overlap area exceeds
    ``min_overlap_m2``, with their areas [m²] and SAT depths [m]; shared by the per-step
    tracker and the batched path (:mod:`socialrow.metrics.batch`).

    Args:
        box_corners: ``(N, 4, 2)`` A_ROW boxes [m], counter-clockwise.
        fps: ``(M, 4, 2)`` footprints [m], counter-clockwise.
        ia: ``(P,)`` box rows of the candidate pairs (non-degenerate boxes only).
        ib: ``(P,)`` footprint rows of the candidate pairs.
        min_overlap_m2: threshold on the area [m²].

    Returns:
        ``(ia, ib, area, depth)`` of the overlapping pairs, in the order given.
    """
    if ia.size == 0:
        empty = np.zeros(0)
        return ia, ib, empty, empty.copy()
    qa, qb = box_corners[ia], fps[ib]
    area = _overlap_area_ccw(qa, qb)
    hit = area > min_overlap_m2
    if not hit.all():
        ia, ib, area, qa, qb = ia[hit], ib[hit], area[hit], qa[hit], qb[hit]
    depth = _penetration_depth_ccw(qa, qb) if ia.size else area.copy()
    return ia, ib, area, depth


def _attribute_pairs(
    box: ArowBoxes,
    fps: FloatArray,
    ia: IntArray,
    ib: IntArray,
    previous: tuple[ArowBoxes, FloatArray, IntArray, IntArray, NDArray[np.bool_]] | None = None,
) -> NDArray[np.bool_]:
    """Attribution of new overlaps (module rules): True for a headway intrusion, False for a
    violation. Shared by the per-step tracker and the batched path.

    Args:
        box: the boxes at the start step (rows ``ia`` are the owners).
        fps: ``(N, 4, 2)`` footprints at the start step (rows ``ib`` are the intruders).
        ia: ``(K,)`` owner rows.
        ib: ``(K,)`` intruder rows.
        previous: ``(boxes, footprints, ja, jb, seen)`` of the previous step: the owner's and
            intruder's rows there and whether both were present; ``None`` without one.

    Returns:
        ``(K,)`` bool.
    """
    # Current-geometry rule: intruder centre inside the owner's lateral band.
    centre = 0.5 * (fps[ib, 0] + fps[ib, 2])
    n_centre = _to_frame(centre, box.origin[ia], box.axis_heading[ia])[:, 1]
    headway = np.abs(n_centre) <= 0.5 * box.width_m[ia] + _SEPARATION_TOL_M
    if previous is None:
        return headway
    pb, pfps, ja, jb, seen = previous
    if not seen.any():
        return headway
    ja, jb = ja[seen], jb[seen]
    lon_p, lat_p = _signed_gaps(pfps[jb], _box_rows(pb, ja))
    lon_n, lat_n = _signed_gaps(fps[ib[seen]], _box_rows(box, ia[seen]))
    lat_out = lat_p > _SEPARATION_TOL_M
    lon_out = lon_p > _SEPARATION_TOL_M
    with np.errstate(divide="ignore", invalid="ignore"):
        f_lat = np.where(lat_out, lat_p / (lat_p - np.minimum(lat_n, 0.0)), 0.0)
        f_lon = np.where(lon_out, lon_p / (lon_p - np.minimum(lon_n, 0.0)), 0.0)
    decided = np.where(lat_out & lon_out, f_lon > f_lat + _TIE_TOL, lon_out)
    sub = headway[seen]
    headway[seen] = np.where(lat_out | lon_out, decided, sub)
    return headway
