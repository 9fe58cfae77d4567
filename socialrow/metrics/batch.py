"""Batched scoring of recordings: many frames per NumPy call, the per-step results exactly.

A simulated episode steps one frame at a time and is scored by
:class:`~socialrow.metrics.violations.ViolationTracker` and
:class:`~socialrow.metrics.recorder.EpisodeRecorder`. A recording is known in full, so
:func:`~socialrow.metrics.scoring.score_trajectories` feeds it to the two classes here in
:class:`FrameBatch` es of many consecutive frames (rows sorted by frame, then vehicle id) and
each batch costs a fixed number of NumPy calls, whatever its number of frames:

* :class:`BatchViolationTracker` builds the A_ROW boxes and footprints of every row of the
  batch at once, finds the overlapping pairs of all its frames with their exact areas and SAT
  depths in one compiled loop (:func:`~socialrow.metrics.kernels.frame_overlaps`: the per-step
  broad phase's bounding-box test, then the per-step overlap kernels' arithmetic pair by
  pair), and turns the overlapping (owner, intruder, frame) triples into events
  by run-length encoding each pair's consecutive frames; events still open at the batch's last
  frame are carried into the next batch. A new event is attributed from the pair's geometry at
  the previous frame (the batch keeps the previous batch's last frame for its first one).
* :class:`BatchEpisodeRecorder` finds every frame's same-lane leaders in one compiled pass
  (:func:`~socialrow.metrics.kernels.lane_leaders`: rows by lane, then ``s``) and
  accumulates each vehicle's sums, minima and lane changes in one compiled pass over the rows
  (:func:`~socialrow.metrics.kernels.record_samples`), carrying each vehicle's last sample
  across batches.

**Equivalence.** For the same frames (per step: one frame's rows in the same order) both give
what the per-step classes give: the same events — pairs, kinds, responsible ids, start and end
times, peak areas and depths — and the same per-vehicle metrics, **bit for bit**, because every
number comes from the same operations on the same operands. Some formulas are shared with the
per-step classes (:func:`~socialrow.metrics.violations._attribute_pairs`); the others are
restated in a faster layout with the same arithmetic, operation for operation, and tested bit
for bit against the originals: :func:`_geometry` (``arow._arow_boxes`` and
``geometry._corners``), :func:`_frame_lane_leaders` (``headway._lane_leaders``), and the
compiled loops of :mod:`~socialrow.metrics.kernels` (the overlap kernels
``overlap._overlap_area_ccw`` and ``overlap._penetration_depth_ccw``; the recorder's
``_increments``, ``_time_headway`` and ``_time_to_collision``). Every reduction is either
exact in any order (maxima, minima, integer counts) or a sum accumulated sample after sample
in time order, as the per-step recorder does; the broad phase keeps the pairs whose bounding
boxes overlap or touch, the per-step test (and any pair it could add or miss by rounding has
a zero exact area anyway). ``tests/metrics/test_batch.py`` checks all this on random
recordings, with batches of one frame up to whole recordings, and on the real samples.

Inputs are trusted: the readers have validated them (finite values, positive sizes, unique
(vehicle, frame) rows, sorted rows), so nothing is checked again here except that time moves
forward from one batch to the next. Memory is proportional to the batch.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.arow import ArowBoxes, ArowConfig, _arow_geometry
from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.kernels import (
    assign_slots,
    counting_argsort,
    frame_overlaps,
    lane_leaders,
    record_samples,
    rows_in_frame,
)
from socialrow.metrics.overlap import DEGENERATE_AREA_M2, Bounds
from socialrow.metrics.recorder import (
    _MAX_GAP_STEPS,
    SHORT_THW_S,
    EpisodeMetrics,
)
from socialrow.metrics.recorder import _STATE as _RECORDER_STATE
from socialrow.metrics.snapshot import IdIndex
from socialrow.metrics.violations import (
    ViolationEvent,
    _attribute_pairs,
    _EventTable,
)


class FrameBatch(NamedTuple):
    """``F`` consecutive frames of a recording: ``R`` rows sorted by frame, then vehicle id.

    The per-row arrays are ``(R,)``; frame ``f`` holds rows ``starts[f]:starts[f + 1]``.
    """

    t_s: FloatArray
    """``(F,)`` time of each frame [s], strictly increasing."""
    starts: IntArray
    """``(F + 1,)`` first row of each frame, then ``R``; ``starts[0] == 0``."""
    ids: IntArray
    """Vehicle ids, unique within a frame and ascending."""
    x: FloatArray
    """Vehicle centre x [m]."""
    y: FloatArray
    """Vehicle centre y [m]."""
    heading: FloatArray
    """Heading [rad]."""
    speed: FloatArray
    """Speed [m/s]."""
    length: FloatArray
    """Vehicle length [m], > 0."""
    width: FloatArray
    """Vehicle width [m], > 0."""
    lane: IntArray
    """Lane id, negative = unknown."""
    s: FloatArray
    """Longitudinal coordinate of the centre along the road [m]."""
    density: FloatArray
    """Road density ρ of A_ROW [vehicles/km, all lanes], >= 0."""

    @property
    def num_frames(self) -> int:
        """F."""
        return int(self.t_s.shape[0])

    @property
    def num_rows(self) -> int:
        """R."""
        return int(self.ids.shape[0])

    def frame_index(self) -> IntArray:
        """``(R,)`` frame (0 … F−1) of each row."""
        return np.repeat(np.arange(self.num_frames, dtype=np.int64), np.diff(self.starts))

    def frames(self, first: int, stop: int) -> FrameBatch:
        """The frames ``first … stop − 1`` (views, not copies)."""
        a, b = int(self.starts[first]), int(self.starts[stop])
        rows = slice(a, b)
        return FrameBatch(
            self.t_s[first:stop],
            self.starts[first : stop + 1] - a,
            *(getattr(self, f)[rows] for f in _ROW_FIELDS),
        )


_ROW_FIELDS = FrameBatch._fields[2:]


def _copy(batch: FrameBatch) -> FrameBatch:
    """A batch that owns its arrays (so a kept frame does not pin a whole recording)."""
    return FrameBatch._make(np.array(a, copy=True) for a in batch)


def _join(first: FrameBatch, second: FrameBatch) -> FrameBatch:
    """The frames of ``first`` followed by those of ``second``."""
    return FrameBatch(
        np.concatenate([first.t_s, second.t_s]),
        np.concatenate([first.starts[:-1], second.starts + first.num_rows]),
        *(np.concatenate([getattr(first, f), getattr(second, f)]) for f in _ROW_FIELDS),
    )


CosSin = tuple[FloatArray, FloatArray]
"""``(np.cos(heading), np.sin(heading))`` of some rows, each ``(R,)``."""


class _Geometry(NamedTuple):
    """The A_ROW boxes and footprints of a batch's rows, with their bounding boxes."""

    boxes: ArowBoxes
    box_bounds: Bounds
    footprints: FloatArray
    footprint_bounds: Bounds


def _geometry(
    batch: FrameBatch, config: ArowConfig, heading_cos_sin: CosSin | None = None
) -> _Geometry:
    """A_ROW boxes and footprints of every row: :func:`~socialrow.metrics.arow._arow_boxes`
    and :func:`~socialrow.metrics.geometry._corners`, bit for bit (tested), sharing one cosine
    and sine per row (``heading_cos_sin``: ``np.cos`` and ``np.sin`` of ``batch.heading``
    where the caller has them): :func:`~socialrow.metrics.arow._arow_geometry`, the per-step
    tracker's geometry too."""
    heading = batch.heading
    c, s = heading_cos_sin if heading_cos_sin is not None else (np.cos(heading), np.sin(heading))
    boxes, box_bounds, fps, fp_bounds = _arow_geometry(
        batch.x, batch.y, heading, batch.speed, batch.length, batch.width, batch.density,
        config, (c, s),
    )  # fmt: skip
    return _Geometry(
        boxes,
        (box_bounds[0], box_bounds[1], box_bounds[2], box_bounds[3]),
        fps,
        (fp_bounds[0], fp_bounds[1], fp_bounds[2], fp_bounds[3]),
    )


def _frame_lane_leaders(
    fidx: IntArray, lane: IntArray, s: FloatArray, length: FloatArray
) -> tuple[IntArray, FloatArray]:
    """:func:`~socialrow.metrics.headway._lane_leaders` of every frame at once: the same
    leaders and the same gap arithmetic (tested bit for bit), with lanes of different frames
    kept apart.

    ``_lane_leaders`` orders rows by ``np.lexsort((s, lane))``, stable; the compiled
    :func:`~socialrow.metrics.kernels.lane_leaders` gives each frame that order with a
    counting sort by lane and an insertion sort by ``s`` per lane (was a sort of the whole
    batch's ``s`` and of ``(frame, lane, rank, row)`` keys, ~5 ms per 100k rows).
    """
    return lane_leaders(fidx, lane, s, length)


def stable_argsort(values: IntArray) -> IntArray:
    """``np.argsort(values, kind="stable")`` of integers, the same permutation, faster.

    Values spanning little (at most 4 per value, or 2¹⁶) take a counting sort
    (:func:`~socialrow.metrics.kernels.counting_argsort`: same order, same ties), linear
    where NumPy's stable sort merges runs of 64-bit keys: ~10× faster on a batch's vehicle
    slots, several times on a recording's ids.
    """
    n = values.shape[0]
    if n > 1:
        lo, hi = int(values.min()), int(values.max())
        if hi - lo < 4 * n + (1 << 16):
            return counting_argsort(np.ascontiguousarray(values, dtype=np.int64), lo, hi - lo + 1)
    return np.argsort(values, kind="stable")


def _rows_in_frame(
    ids: IntArray, starts: IntArray, frame: IntArray, query: IntArray
) -> tuple[IntArray, NDArray[np.bool_]]:
    """Row of vehicle ``query[k]`` in frame ``frame[k]`` (ids ascending within each frame),
    by a binary search vectorized over the queries; and whether it is there."""
    lo = starts[frame].copy()
    end = starts[frame + 1]
    hi = end.copy()
    last = max(ids.shape[0] - 1, 0)
    while True:
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) >> 1
        less = ids[np.minimum(mid, last)] < query
        lo = np.where(active & less, mid + 1, lo)
        hi = np.where(active & ~less, mid, hi)
    found = (lo < end) & (ids[np.minimum(lo, last)] == query)
    return lo, found


def _pair_order(owner: IntArray, intruder: IntArray) -> IntArray:
    """``np.lexsort((k, intruder, owner))`` of pairs listed in frame order (``k``
    non-decreasing, each (owner, intruder) at most once per frame): a stable sort by
    (owner, intruder) gives that permutation, here one sort of a combined key where the ids'
    range allows (else a two-key lexsort)."""
    if owner.size == 0:
        return np.zeros(0, dtype=np.int64)
    lo = min(int(owner.min()), int(intruder.min()))
    span = max(int(owner.max()), int(intruder.max())) - lo + 1
    if span < 1 << 31:
        return stable_argsort((owner - lo) * span + (intruder - lo))
    return np.lexsort((intruder, owner))  # pragma: no cover - ids spread over 2^31


class BatchViolationTracker:
    """:class:`~socialrow.metrics.violations.ViolationTracker` over batches of frames.

    Feeding it a recording's frames in batches of any sizes gives the events the per-step
    tracker gives when fed the same frames one at a time (module docstring).

    Args:
        config: how boxes are built; ``ArowConfig()`` when omitted.
        min_overlap_m2: overlap area [m²] above which a footprint is inside a box.
    """

    def __init__(self, config: ArowConfig | None = None, *, min_overlap_m2: float = 1e-6):
        if not (np.isfinite(min_overlap_m2) and min_overlap_m2 >= 0):
            raise ValueError(f"min_overlap_m2 must be finite and >= 0, got {min_overlap_m2}")
        self.config = config if config is not None else ArowConfig()
        self.min_overlap_m2 = float(min_overlap_m2)
        self._index = IdIndex()  # ids of vehicles in events -> codes of the pair keys
        self._table = _EventTable()
        self._open_key = np.zeros(0, dtype=np.int64)  # sorted pair keys of the open events
        self._open_row = np.zeros(0, dtype=np.int64)  # their event rows
        self._prev: FrameBatch | None = None  # the last frame seen, for attribution
        self._prev_cos_sin: CosSin = (np.zeros(0), np.zeros(0))  # its headings' cos, sin
        self._events_cache: tuple[ViolationEvent, ...] | None = None

    # ------------------------------------------------------------------ queries
    @property
    def events(self) -> tuple[ViolationEvent, ...]:
        """All events so far, finished and open, in start order (as the per-step tracker)."""
        if self._events_cache is None:
            self._events_cache = tuple(self._table.frozen(r) for r in range(self._table.size))
        return self._events_cache

    def event_columns(self) -> dict[str, NDArray[Any]]:
        """The events as columns ``owner, intruder, headway, start, end`` (NaN while open),
        ``peak_area, peak_depth``, each ``(E,)``, in start order."""
        n = self._table.size
        return {k: v[:n].copy() for k, v in self._table.col.items() if k != "last_area"}

    def count_arrays(self, ids: IntArray) -> tuple[IntArray, IntArray, IntArray]:
        """``(committed, suffered, headway_intrusions)`` of each of ``ids`` (zeros for ids in
        no event), each ``(N,)`` int64."""
        c = self.event_columns()
        hw = c["headway"]
        query = np.asarray(ids, dtype=np.int64)

        def count(who: IntArray) -> IntArray:
            if who.size == 0:
                return np.zeros(query.shape[0], dtype=np.int64)
            uniq, n = np.unique(who, return_counts=True)
            pos = np.minimum(np.searchsorted(uniq, query), uniq.size - 1)
            return np.where(uniq[pos] == query, n[pos], 0).astype(np.int64)

        return count(c["intruder"][~hw]), count(c["owner"][~hw]), count(c["owner"][hw])

    # ------------------------------------------------------------------ update
    def update(
        self,
        batch: FrameBatch,
        heading_cos_sin: CosSin | None = None,
        *,
        repeats_last_frame: bool = False,
    ) -> None:
        """Advances the tracker by the batch's frames.

        Args:
            batch: the next frames.
            heading_cos_sin: ``np.cos`` and ``np.sin`` of ``batch.heading`` where the caller
                has them already (the same bits; computed here otherwise).
            repeats_last_frame: the batch's first frame is the previous update's last frame
                again (the same rows), context only: the tracker then keeps no copy of it to
                join (a replay of one recording passes overlapping views).

        Raises:
            ValueError: when the batch starts no later than the last frame seen, or repeats
                a frame that is not the last one seen.
        """
        prev = self._prev
        if repeats_last_frame:
            if prev is None or batch.num_frames < 1 or batch.t_s[0] != prev.t_s[-1]:
                raise ValueError("repeats_last_frame: the batch must start with the last frame")
            if batch.num_frames == 1:
                return
        elif batch.num_frames == 0:
            return
        first_new = 1 if repeats_last_frame else 0
        if prev is not None and not batch.t_s[first_new] > prev.t_s[-1]:
            raise ValueError(f"t_s must increase: {batch.t_s[first_new]} after {prev.t_s[-1]}")
        if heading_cos_sin is None:
            heading_cos_sin = (np.cos(batch.heading), np.sin(batch.heading))
        # The previous frame goes first: its geometry attributes events starting at frame 0.
        work, cos_sin = batch, heading_cos_sin
        if prev is not None and not repeats_last_frame:
            work = _join(prev, batch)
            cos_sin = (
                np.concatenate([self._prev_cos_sin[0], heading_cos_sin[0]]),
                np.concatenate([self._prev_cos_sin[1], heading_cos_sin[1]]),
            )
        base = 0 if prev is None else 1  # frame of work holding the batch's first frame
        fidx = work.frame_index()
        geo = _geometry(work, self.config, cos_sin)
        boxes, fps = geo.boxes, geo.footprints
        # The previous frame (before frame `base`) is context only: no pairs in it.
        ia, ib, area, depth = frame_overlaps(
            work.starts,
            base,
            work.ids,
            boxes.length_m * boxes.width_m > DEGENERATE_AREA_M2,  # boxes that can be entered
            boxes.corners,
            fps,
            *geo.box_bounds,
            *geo.footprint_bounds,
            self.min_overlap_m2,
        )
        self._events(work, fidx, base, boxes, fps, ia, ib, area, depth)
        self._prev = _copy(batch.frames(batch.num_frames - 1, batch.num_frames))
        last = int(batch.starts[-2])
        self._prev_cos_sin = (heading_cos_sin[0][last:].copy(), heading_cos_sin[1][last:].copy())
        self._events_cache = None

    def _events(
        self,
        work: FrameBatch,
        fidx: IntArray,
        base: int,
        boxes: ArowBoxes,
        fps: FloatArray,
        ia: IntArray,
        ib: IntArray,
        area: FloatArray,
        depth: FloatArray,
    ) -> None:
        """Run-length encodes each pair's overlapping frames into events (module docstring)."""
        table, col = self._table, self._table.col
        last_frame = work.num_frames - 1
        if ia.size == 0:
            if self._open_row.size:  # nothing overlaps at the batch's first frame
                col["end"][self._open_row] = work.t_s[base]
                self._open_key = self._open_row = np.zeros(0, dtype=np.int64)
            return
        owner, intruder, k = work.ids[ia], work.ids[ib], fidx[ia]
        order = _pair_order(owner, intruder)
        owner, intruder, k = owner[order], intruder[order], k[order]
        ia, ib, area, depth = ia[order], ib[order], area[order], depth[order]
        brk = np.ones(k.shape[0], dtype=bool)
        brk[1:] = (
            (owner[1:] != owner[:-1]) | (intruder[1:] != intruder[:-1]) | (k[1:] != k[:-1] + 1)
        )
        first = np.flatnonzero(brk)
        last = np.append(first[1:] - 1, k.shape[0] - 1)
        r_owner, r_intruder, k0, k1 = owner[first], intruder[first], k[first], k[last]
        peak_area = np.maximum.reduceat(area, first)
        peak_depth = np.maximum.reduceat(depth, first)
        ids = np.unique(np.concatenate([r_owner, r_intruder]))
        self._index.add(ids[~self._index.find(ids)[1]])
        key = (self._index.find(r_owner)[0] << 31) | self._index.find(r_intruder)[0]

        # Runs continuing an event open at the previous frame; open events not continued end.
        cont = np.zeros(first.shape[0], dtype=bool)
        rows = np.empty(first.shape[0], dtype=np.int64)
        n_open = self._open_key.shape[0]
        if n_open:
            pos = np.minimum(np.searchsorted(self._open_key, key), n_open - 1)
            cont = (k0 == base) & (self._open_key[pos] == key)
            rows[cont] = self._open_row[pos[cont]]
            matched = np.zeros(n_open, dtype=bool)
            matched[pos[cont]] = True
            col["end"][self._open_row[~matched]] = work.t_s[base]

        new = np.flatnonzero(~cont)
        if new.size:
            new = new[np.lexsort((r_intruder[new], r_owner[new], k0[new]))]  # start order
            kn = k0[new]
            oa, ob = ia[first[new]], ib[first[new]]
            has_prev = kn > 0
            prev_frame = np.maximum(kn - 1, 0)
            # compiled binary searches (_rows_in_frame's ~15 NumPy calls per step of its
            # vectorized search cost a batch as much as its pairs' attribution)
            row_ids = np.ascontiguousarray(work.ids, dtype=np.int64)
            ja, fa = rows_in_frame(row_ids, work.starts, prev_frame, row_ids[oa])
            jb, fb = rows_in_frame(row_ids, work.starts, prev_frame, row_ids[ob])
            headway = _attribute_pairs(boxes, fps, oa, ob, (boxes, fps, ja, jb, has_prev & fa & fb))
            rows[new] = table.append(r_owner[new], r_intruder[new], headway, work.t_s[kn])

        col["peak_area"][rows] = np.maximum(col["peak_area"][rows], peak_area)
        col["peak_depth"][rows] = np.maximum(col["peak_depth"][rows], peak_depth)
        ends = k1 < last_frame
        col["end"][rows[ends]] = work.t_s[k1[ends] + 1]
        open_key, open_row = key[~ends], rows[~ends]
        by_key = np.argsort(open_key)
        self._open_key, self._open_row = open_key[by_key], open_row[by_key]


# Per-slot accumulators of the batched recorder: name -> (dtype, initial value): those of
# EpisodeRecorder without its simulator-only flags, plus the recording rows each vehicle spans.
_STATE: dict[str, tuple[type, float]] = {
    **{k: v for k, v in _RECORDER_STATE.items() if k not in ("collided", "offroad")},
    "first_row": (np.int64, -1),
    "last_row": (np.int64, -1),
}


# The accumulators in the order kernels.record_samples takes them.
_KERNEL_STATE = (
    "n",
    "n_diff",
    "sum_speed",
    "sum_abs_accel",
    "sum_abs_yaw",
    "distance",
    "min_thw",
    "min_ttc",
    "n_short_thw",
    "lane_changes",
    "last_lane",
    "last_t",
    "last_speed",
    "last_heading",
    "last_x",
    "last_y",
    "first_row",
    "last_row",
)
assert set(_KERNEL_STATE) == set(_STATE)


class BatchEpisodeRecorder:
    """:class:`~socialrow.metrics.recorder.EpisodeRecorder` over batches of frames, tracking
    every vehicle of the recording (module docstring).

    Args:
        dt_s: nominal step [s], > 0 (see :class:`~socialrow.metrics.recorder.EpisodeRecorder`).
    """

    def __init__(self, dt_s: float) -> None:
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.dt_s = float(dt_s)
        self._index = IdIndex()  # vehicle id -> slot, in order of first sight
        # id -> slot as a dense table (slot of id lo + k at k, -1 unseen); None once too sparse
        self._slot_table: IntArray | None = np.zeros(0, dtype=np.int64)
        self._slot_lo = 0
        self._rows_seen = 0
        self._state: dict[str, NDArray[Any]] = {
            k: np.full(0, v, dtype=d) for k, (d, v) in _STATE.items()
        }
        self._t_s: float | None = None

    def _slots(self, ids: IntArray) -> IntArray:
        """Slots of the rows' ids; unseen ids get the next slots in order of first row.

        While the ids span little (recordings' integer ids do: at most 2²⁰ or 8 per row seen),
        through a dense id → slot table in one compiled pass
        (:func:`~socialrow.metrics.kernels.assign_slots`); else (for good) by binary search
        and a sort of the unseen ids. Both give the same slots."""
        if ids.shape[0] == 0:
            return np.zeros(0, dtype=np.int64)
        self._rows_seen += ids.shape[0]
        table = self._slot_table
        if table is not None:
            lo, hi = int(ids.min()), int(ids.max())
            if table.shape[0]:
                lo = min(lo, self._slot_lo)
                hi = max(hi, self._slot_lo + table.shape[0] - 1)
            if hi - lo >= max(1 << 20, 8 * self._rows_seen):
                table = self._slot_table = None
            elif hi - lo + 1 > table.shape[0]:  # grow the table to cover the batch's ids
                grown = np.full(hi - lo + 1, -1, dtype=np.int64)
                at = self._slot_lo - lo
                grown[at : at + table.shape[0]] = table
                table, self._slot_table, self._slot_lo = grown, grown, lo
        if table is not None:
            slots, new = assign_slots(ids, table, self._slot_lo, len(self._index))
            if new.size:
                self._index.add(new)
        else:
            slots, found = self._index.find(ids)
            if not found.all():
                new, first_row = np.unique(ids[~found], return_index=True)
                self._index.add(new[np.argsort(first_row, kind="stable")])
                slots = self._index.find(ids)[0]
        size, capacity = len(self._index), self._state["n"].shape[0]
        if size > capacity:
            grow = max(size, 2 * capacity) - capacity
            for key, (dtype, init) in _STATE.items():
                self._state[key] = np.concatenate(
                    [self._state[key], np.full(grow, init, dtype=dtype)]
                )
        return slots

    def update(
        self,
        batch: FrameBatch,
        row0: int = 0,
        leaders: tuple[IntArray, FloatArray] | None = None,
    ) -> None:
        """Accumulates the batch's frames (every vehicle in them is tracked).

        Args:
            batch: the next frames.
            row0: index of the batch's first row in the whole recording (for
                :meth:`columns`' ``first_row`` and ``last_row``).
            leaders: ``(leader row within the batch or -1, gap [m])`` of every row where the
                caller has them (leaders along lane-map paths); otherwise the same-lane
                leaders of ``batch.lane`` and ``batch.s``.

        Raises:
            ValueError: when the batch starts no later than the last frame seen.
        """
        if batch.num_frames == 0:
            return
        if self._t_s is not None and not batch.t_s[0] > self._t_s:
            raise ValueError(f"snapshot times must increase: {batch.t_s[0]} after {self._t_s}")
        self._t_s = float(batch.t_s[-1])
        n = batch.num_rows
        if n == 0:
            return
        st = self._state
        fidx = batch.frame_index()
        slot = self._slots(batch.ids)
        v = batch.speed
        if leaders is None:
            leader, gap = _frame_lane_leaders(fidx, batch.lane, batch.s, batch.length)
        else:
            leader, gap = leaders
        record_samples(
            batch.t_s,
            batch.starts,
            slot,
            batch.x,
            batch.y,
            v,
            batch.heading,
            batch.lane,
            gap,
            np.where(leader >= 0, v[leader], 0.0),
            row0,
            _MAX_GAP_STEPS * self.dt_s,
            SHORT_THW_S,
            *(st[k] for k in _KERNEL_STATE),
        )

    # ------------------------------------------------------------------ results
    def columns(self, tracker: BatchViolationTracker | None = None) -> dict[str, NDArray[Any]]:
        """Every vehicle's metrics as columns, in order of first sight.

        Args:
            tracker: the tracker fed the same batches, for the ROW columns (zeros without).

        Returns:
            ``{"vehicle_id": …}`` and one ``(V,)`` array per field of
            :class:`~socialrow.metrics.recorder.EpisodeMetrics` (``collisions``, ``offroad``
            and ``arrived`` are 0: a recording says nothing about them), then ``frames``
            (samples of each vehicle), ``first_row`` and ``last_row`` (its first and last
            row in the recording, counted from the ``row0`` of the updates).
        """
        st = self._state
        size = len(self._index)
        ids = self._index.ids.copy()
        n = st["n"][:size]
        n_diff = st["n_diff"][:size]
        with np.errstate(divide="ignore", invalid="ignore"):
            accel = np.where(n_diff > 0, st["sum_abs_accel"][:size] / n_diff, np.nan)
            yaw = np.where(n_diff > 0, st["sum_abs_yaw"][:size] / n_diff, np.nan)
            speed = st["sum_speed"][:size] / n
        zeros = np.zeros(size, dtype=np.int64)
        committed = suffered = headway = zeros
        peak = np.zeros(size)
        if tracker is not None:
            committed, suffered, headway = tracker.count_arrays(ids)
            ev = tracker.event_columns()
            viol = ~ev["headway"]
            if viol.any():
                pos = np.searchsorted(np.sort(ids), ev["intruder"][viol])
                by_id = np.argsort(ids)
                slot = by_id[np.minimum(pos, size - 1)]
                found = ids[slot] == ev["intruder"][viol]
                np.maximum.at(peak, slot[found], ev["peak_area"][viol][found])
        return {
            "vehicle_id": ids,
            "avg_speed_mps": speed,
            "avg_abs_accel_mps2": accel,
            "avg_abs_yaw_rate_radps": yaw,
            "min_thw_s": st["min_thw"][:size].copy(),
            "row_violations": committed,
            "row_violations_suffered": suffered,
            "headway_intrusions": headway,
            "peak_violation_area_m2": peak,
            "lane_changes": st["lane_changes"][:size].copy(),
            "min_ttc_s": st["min_ttc"][:size].copy(),
            "collisions": zeros,
            "offroad": zeros,
            "arrived": zeros,
            "duration_s": n * self.dt_s,
            "distance_m": st["distance"][:size].copy(),
            "thw_below_1s_s": st["n_short_thw"][:size] * self.dt_s,
            "frames": n.copy(),
            "first_row": st["first_row"][:size].copy(),
            "last_row": st["last_row"][:size].copy(),
        }

    def finish(self, tracker: BatchViolationTracker | None = None) -> dict[int, EpisodeMetrics]:
        """The metrics of every vehicle seen, in order of first sight, as
        :meth:`EpisodeRecorder.finish <socialrow.metrics.recorder.EpisodeRecorder.finish>`
        gives them.

        Args:
            tracker: the tracker fed the same batches, for the ROW fields.

        Returns:
            ``{vehicle_id: EpisodeMetrics}``.
        """
        cols = self.columns(tracker)
        # yield failures and PET need a road's rules and conflict zones: their defaults here
        # (``columns`` has no such keys)
        names = [f.name for f in fields(EpisodeMetrics) if f.name in cols]
        values = [cols[c].tolist() for c in names]
        return {
            vid: EpisodeMetrics(**dict(zip(names, row, strict=True)))
            for vid, *row in zip(cols["vehicle_id"].tolist(), *values, strict=True)
        }
