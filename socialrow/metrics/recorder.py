"""Per-episode accumulation of the per-step metrics into one row per vehicle (Tables IV–VI).

:class:`EpisodeRecorder` is fed one :class:`~socialrow.metrics.snapshot.Snapshot` and the
matching :class:`~socialrow.metrics.violations.StepViolations` per step, and accumulates, for
the tracked vehicle ids, everything :class:`EpisodeMetrics` reports. All per-step work is
vectorized over the tracked vehicles.

* THW and TTC come from :func:`~socialrow.metrics.headway.lane_leaders` on the snapshot's
  ``lane`` and ``s`` (the leader may be an untracked vehicle): THW = bumper gap ÷ own speed,
  TTC = gap ÷ closing speed; their minima are ``inf`` when never defined. Every sample with a
  leader and THW < :data:`SHORT_THW_S` adds ``dt`` to ``thw_below_1s_s``.
* Accelerations are backward differences of the speed, yaw rates wrapped differences of the
  heading, both between consecutive samples of a vehicle at most 1.5 steps apart.
* Lane changes count changes of the known lane id (negative = unknown, skipped).
* ROW counts are taken from the ``started`` events of each
  :class:`~socialrow.metrics.violations.StepViolations`, so they equal
  :meth:`ViolationTracker.counts <socialrow.metrics.violations.ViolationTracker.counts>` when
  every step of the tracker is passed on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.geometry import FloatArray, IntArray, _as_int_vector
from socialrow.metrics.headway import _lane_leaders, _time_headway, _time_to_collision
from socialrow.metrics.kernels import STEP_SAMPLE_COLUMNS, step_samples
from socialrow.metrics.kinematics import wrap_angle
from socialrow.metrics.snapshot import IdIndex, Snapshot
from socialrow.metrics.violations import StepViolations

# Consecutive samples of a vehicle further apart than this many steps are not differenced
# (accelerations and yaw rates restart after a gap in a recorded track).
_MAX_GAP_STEPS = 1.5

SHORT_THW_S = 1.0
"""Time headway below which a vehicle follows too closely, for ``thw_below_1s_s`` [s]."""


@dataclass(frozen=True)
class EpisodeMetrics:
    """One vehicle's metrics over one episode (or one recorded track).

    The field names are a public contract: CSV/JSON columns and table headers use them as
    they are. ``min_thw_s`` and ``min_ttc_s`` are ``inf`` when never defined and the averages
    of differences are ``nan`` for a vehicle seen at one step only; :meth:`as_dict` keeps these
    floats as they are, writers turn them into their format's null or string.
    """

    avg_speed_mps: float
    """Mean speed over the samples [m/s]."""
    avg_abs_accel_mps2: float
    """Mean |Δspeed/Δt| over consecutive samples [m/s²]."""
    avg_abs_yaw_rate_radps: float
    """Mean |wrapped Δheading/Δt| over consecutive samples [rad/s]."""
    min_thw_s: float
    """Minimum time headway: bumper gap to the same-lane leader ÷ own speed [s]."""
    row_violations: int
    """ROW violations committed (violation events as intruder)."""
    row_violations_suffered: int
    """ROW violations suffered (violation events as owner)."""
    headway_intrusions: int
    """Headway intrusions (closing onto a same-lane leader; events as owner)."""
    peak_violation_area_m2: float
    """Largest overlap area of the committed violations [m²] (0 without any)."""
    lane_changes: int
    """Completed lane changes (changes of the known lane id)."""
    min_ttc_s: float
    """Minimum time to collision with the same-lane leader [s]."""
    collisions: int
    """1 if the vehicle crashed during the episode, else 0."""
    offroad: int
    """1 if the vehicle left the road (or drove in a wrong lane), else 0."""
    arrived: int
    """1 if the vehicle arrived at its destination, else 0."""
    duration_s: float
    """Time observed: number of samples × dt [s]."""
    distance_m: float
    """Path length: sum of the displacements between consecutive samples [m]."""
    yield_failures: int = 0
    """Yield failures: events where this vehicle had to yield by the road's rules and did not
    (:mod:`socialrow.metrics.priority`); 0 where the road has no priorities."""
    min_pet_s: float = float("inf")
    """Minimum post-encroachment time with a vehicle whose path crosses its own [s] (inf
    when never measured)."""
    thw_below_1s_s: float = 0.0
    """Time with a leader and a time headway below :data:`SHORT_THW_S` (1 s): samples ×
    dt, as ``duration_s`` [s]."""

    def as_dict(self) -> dict[str, float | int]:
        """The fields as a plain dict in declaration order (floats may be inf or nan)."""
        return asdict(self)


EPISODE_METRICS_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeMetrics))
"""The column names of :class:`EpisodeMetrics`, in order."""

# Per-slot accumulators: name -> (dtype, initial value).
_STATE: dict[str, tuple[type, float]] = {
    "n": (np.int64, 0),
    "sum_speed": (np.float64, 0.0),
    "n_diff": (np.int64, 0),
    "sum_abs_accel": (np.float64, 0.0),
    "sum_abs_yaw": (np.float64, 0.0),
    "min_thw": (np.float64, np.inf),
    "min_ttc": (np.float64, np.inf),
    "n_short_thw": (np.int64, 0),
    "lane_changes": (np.int64, 0),
    "last_lane": (np.int64, -1),
    "distance": (np.float64, 0.0),
    "last_t": (np.float64, np.nan),
    "last_speed": (np.float64, 0.0),
    "last_heading": (np.float64, 0.0),
    "last_x": (np.float64, 0.0),
    "last_y": (np.float64, 0.0),
    "collided": (np.bool_, 0),
    "offroad": (np.bool_, 0),
}


_SAMPLE: dict[str, int] = {name: k for k, name in enumerate(STEP_SAMPLE_COLUMNS)}
"""Columns of a buffered sample of :class:`EpisodeRecorder`."""
_FLUSH_SAMPLES = 4096
"""Buffered samples that trigger accumulation."""
_COLUMN: dict[str, int] = {name: c for c, name in enumerate(_STATE)}
"""Column of each accumulator in :class:`EpisodeRecorder`'s matrix."""
_INITIAL = np.array([float(init) for _, init in _STATE.values()])
"""Initial accumulator row."""


def _increments(
    dt: FloatArray,
    dx: FloatArray,
    dy: FloatArray,
    dv: FloatArray,
    dheading: FloatArray,
    max_gap_s: float,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """What one sample adds to its vehicle's sums, from the changes since its previous sample
    (shared by :class:`EpisodeRecorder` and :mod:`socialrow.metrics.batch`).

    Args:
        dt: ``(K,)`` time since the previous sample [s]; NaN where there is none.
        dx: ``(K,)`` change of x since then [m] (any value where there is none).
        dy: ``(K,)`` change of y [m].
        dv: ``(K,)`` change of speed [m/s].
        dheading: ``(K,)`` change of heading [rad], unwrapped.
        max_gap_s: samples further apart than this are not differenced [s].

    Returns:
        ``(distance, abs_accel, abs_yaw_rate, differenced)``: the displacement [m] (0 without
        a previous sample), |Δv/Δt| [m/s²] and |wrapped Δθ/Δt| [rad/s] (0 where not
        differenced), and whether the sample was differenced, each ``(K,)``.
    """
    seen = ~np.isnan(dt)
    step = np.where(seen, np.hypot(dx, dy), 0.0)
    diff = seen & (dt <= max_gap_s)
    dt = np.where(diff, dt, 1.0)
    accel = np.abs(dv) / dt
    yaw = np.abs(wrap_angle(dheading)) / dt
    return step, np.where(diff, accel, 0.0), np.where(diff, yaw, 0.0), diff


def _short_headway(gap: FloatArray, thw: FloatArray) -> NDArray[np.bool_]:
    """Whether each sample has a leader (a finite ``gap`` [m]) less than :data:`SHORT_THW_S`
    ahead (``thw`` [s])."""
    short: NDArray[np.bool_] = np.isfinite(gap) & (thw < SHORT_THW_S)
    return short


def _lane_changed(lane: IntArray, last_lane: IntArray) -> NDArray[np.bool_]:
    """Whether a sample in ``lane`` completes a change from the last known ``last_lane``
    (negative = unknown, never a change)."""
    changed: NDArray[np.bool_] = (lane >= 0) & (last_lane >= 0) & (lane != last_lane)
    return changed


class EpisodeRecorder:
    """Accumulates per-step metrics of the tracked vehicles over one episode.

    Args:
        dt_s: nominal step [s], > 0: each sample counts ``dt_s`` towards ``duration_s``, and
            samples of a vehicle more than 1.5 steps apart are not differenced.

    Example:
        >>> rec = EpisodeRecorder(0.1)
        >>> for snap in snapshots:
        ...     rec.update(snap, tracker.update_snapshot(snap, 100.0), agent_ids)
        >>> rows = [m.as_dict() for m in rec.finish(arrived={0: True}).values()]
    """

    def __init__(self, dt_s: float) -> None:
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
        self.dt_s = float(dt_s)
        self._index = IdIndex()  # vehicle id -> slot of the accumulators
        # One row of accumulators per slot, columns _COLUMN (counts and flags stored as exact
        # floats): a step gathers and scatters the tracked rows once instead of per column.
        self._acc = np.zeros((0, len(_STATE)))
        self._pending: list[FloatArray] = []  # (K, len(_SAMPLE)) samples per step, not yet added
        self._pending_samples = 0
        self._committed: dict[int, int] = {}
        self._suffered: dict[int, int] = {}
        self._headway: dict[int, int] = {}
        self._peak_area: dict[int, float] = {}
        self._t_s: float | None = None

    def _slots(self, ids: IntArray) -> IntArray:
        """Slots of ids, creating (and growing the accumulators for) unseen ids."""
        slots = self._index.add(ids)
        capacity = self._acc.shape[0]
        if len(self._index) > capacity:
            grow = max(len(self._index), 2 * capacity) - capacity
            self._acc = np.concatenate([self._acc, np.tile(_INITIAL, (grow, 1))])
        return slots

    def _flag(self, key: str, flags: Mapping[int, bool] | None) -> None:
        """Sets a sticky boolean for the ids flagged True that have a slot."""
        if not flags or not any(flags.values()):
            return
        ids = np.fromiter((int(k) for k, v in flags.items() if v), dtype=np.int64)
        if ids.size:
            slots, found = self._index.find(ids)
            self._acc[slots[found], _COLUMN[key]] = 1.0

    # ------------------------------------------------------------------ update
    def update(
        self,
        snapshot: Snapshot,
        violations: StepViolations | None,
        track_ids: Sequence[int] | ArrayLike,
        crashed: Mapping[int, bool] | None = None,
        offroad: Mapping[int, bool] | None = None,
        leaders: tuple[IntArray, FloatArray] | None = None,
    ) -> None:
        """Accumulates one step.

        Args:
            snapshot: every vehicle at this step (leaders may be untracked vehicles).
            violations: the tracker's result for this same step (``None`` to skip ROW
                metrics). Event counts and peaks are kept for every id involved and reported
                for the tracked ones.
            track_ids: ids to summarise; ids absent from the snapshot are skipped this step.
            crashed: ``{id: True}`` for vehicles that crashed at this step (sticky).
            offroad: ``{id: True}`` for vehicles off the road / in a wrong lane (sticky).
            leaders: ``lane_leaders(snapshot.lane, snapshot.s, snapshot.length)`` when the
                caller has it already (it is computed here otherwise).

        Raises:
            ValueError: on a non-increasing time or a ``violations`` of another step.
        """
        t = snapshot.t_s
        if self._t_s is not None and t <= self._t_s:
            raise ValueError(f"snapshot times must increase: {t} after {self._t_s}")
        if violations is not None and violations.t_s != t:
            raise ValueError(f"violations are for t={violations.t_s}, snapshot for t={t}")
        self._t_s = t
        tids = _as_int_vector("track_ids", np.asarray(track_ids).reshape(-1))
        self._accumulate(snapshot, tids, leaders)
        if violations is not None:
            self._count_events(violations)
        self._flag("collided", crashed)
        self._flag("offroad", offroad)

    def _accumulate(
        self, snap: Snapshot, tids: IntArray, leaders: tuple[IntArray, FloatArray] | None = None
    ) -> None:
        """Buffers the samples of the tracked vehicles present in ``snap`` (see :meth:`_flush`);
        ``tids`` may repeat ids and come in any order (each is sampled once)."""
        if snap.n == 0 or tids.size == 0:
            return
        leader, gap = leaders or _lane_leaders(snap.lane, snap.s, snap.length)
        present, sample = step_samples(
            snap.ids, tids, snap.t_s, snap.x, snap.y, snap.speed, snap.heading, snap.lane,
            gap, leader,
        )  # fmt: skip
        if present.size == 0:
            return
        sample[:, _SAMPLE["slot"]] = self._slots(present)
        self._pending.append(sample)
        self._pending_samples += present.size
        if self._pending_samples >= _FLUSH_SAMPLES:
            self._flush()

    def _flush(self) -> None:
        """Accumulates the buffered samples: kinematics, headways and lanes.

        Samples are buffered as they come (one small gather per step) and accumulated here
        for many steps at once. Every per-sample value is the one a step-by-step update would
        compute, and sums run per vehicle in time order (``np.add.at`` is unbuffered), so the
        totals are the same floats as adding one step at a time.
        """
        if not self._pending:
            return
        data = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
        self._pending, self._pending_samples = [], 0
        col = _SAMPLE
        by_slot = np.argsort(data[:, col["slot"]], kind="stable")  # per vehicle, time order
        data = data[by_slot]
        slot = data[:, col["slot"]].astype(np.int64)
        n = slot.size
        first = np.ones(n, dtype=bool)
        first[1:] = slot[1:] != slot[:-1]
        acc, c = self._acc, _COLUMN
        state = acc[slot[first]]  # (V, F) before this flush, one row per vehicle present

        def previous(name: str, column: str) -> FloatArray:
            out = np.empty(n)
            out[1:] = data[:-1, col[name]]
            out[first] = state[:, c[column]]
            return out

        t, x, y = data[:, col["t"]], data[:, col["x"]], data[:, col["y"]]
        v, heading = data[:, col["speed"]], data[:, col["heading"]]
        g, v_lead = data[:, col["gap"]], data[:, col["lead_speed"]]
        step, accel, yaw, diff = _increments(
            t - previous("t", "last_t"),
            x - previous("x", "last_x"),
            y - previous("y", "last_y"),
            v - previous("speed", "last_speed"),
            heading - previous("heading", "last_heading"),
            _MAX_GAP_STEPS * self.dt_s,
        )
        # last known lane before each sample: the latest lane >= 0 earlier in the vehicle's
        # samples, else the one kept from before this flush
        lane = data[:, col["lane"]].astype(np.int64)
        known = np.where(lane >= 0, np.arange(n), -1)
        start = np.maximum.accumulate(np.where(first, np.arange(n), 0))
        seen = np.maximum.accumulate(known)
        before = np.empty(n, dtype=np.int64)
        before[0] = -1
        before[1:] = seen[:-1]
        state_lane = np.repeat(
            state[:, c["last_lane"]].astype(np.int64), np.diff(np.append(np.flatnonzero(first), n))
        )
        last_lane = np.where(before >= start, lane[np.maximum(before, 0)], state_lane)

        thw = _time_headway(g, v)
        np.minimum.at(acc[:, c["min_thw"]], slot, thw)
        np.minimum.at(acc[:, c["min_ttc"]], slot, _time_to_collision(g, v, v_lead))
        for column, values in (
            ("n_short_thw", _short_headway(g, thw)),
            ("distance", step),
            ("sum_abs_accel", accel),
            ("sum_abs_yaw", yaw),
            ("n_diff", diff),
            ("lane_changes", _lane_changed(lane, last_lane)),
            ("n", np.ones(n)),
            ("sum_speed", v),
        ):
            np.add.at(acc[:, c[column]], slot, values)
        last = np.append(first[1:], True)  # each vehicle's latest sample
        end_slot = slot[last]
        for column, name in (
            ("last_t", "t"),
            ("last_speed", "speed"),
            ("last_heading", "heading"),
            ("last_x", "x"),
            ("last_y", "y"),
        ):
            acc[end_slot, c[column]] = data[last, col[name]]
        final_known = seen[last]
        acc[end_slot, c["last_lane"]] = np.where(
            final_known >= start[last], lane[np.maximum(final_known, 0)], state_lane[last]
        )

    def _count_events(self, step: StepViolations) -> None:
        """Counts started events and keeps committed violations' peak areas."""
        if not step.started and len(step) == 0:
            return
        for ev in step.started:
            if ev.kind == "violation":
                self._committed[ev.intruder_id] = self._committed.get(ev.intruder_id, 0) + 1
                self._suffered[ev.owner_id] = self._suffered.get(ev.owner_id, 0) + 1
            else:
                self._headway[ev.owner_id] = self._headway.get(ev.owner_id, 0) + 1
        rows = np.nonzero(step.kind == "violation")[0]
        for i, a in zip(step.intruder_id[rows].tolist(), step.area_m2[rows].tolist(), strict=True):
            if a > self._peak_area.get(i, 0.0):
                self._peak_area[i] = a

    # ------------------------------------------------------------------ results
    def finish(self, arrived: Mapping[int, bool] | None = None) -> dict[int, EpisodeMetrics]:
        """The metrics of every tracked vehicle seen at least once, in order of first sight.

        Args:
            arrived: ``{id: True}`` for vehicles that reached their destination.

        Returns:
            ``{vehicle_id: EpisodeMetrics}``.
        """
        self._flush()
        st = {name: self._acc[:, col] for name, col in _COLUMN.items()}
        arrived = arrived or {}
        out: dict[int, EpisodeMetrics] = {}
        for slot, vid in enumerate(self._index.ids.tolist()):
            n = int(st["n"][slot])
            if n == 0:
                continue
            n_diff = int(st["n_diff"][slot])
            out[vid] = EpisodeMetrics(
                avg_speed_mps=float(st["sum_speed"][slot]) / n,
                avg_abs_accel_mps2=float(st["sum_abs_accel"][slot]) / n_diff
                if n_diff
                else float("nan"),
                avg_abs_yaw_rate_radps=float(st["sum_abs_yaw"][slot]) / n_diff
                if n_diff
                else float("nan"),
                min_thw_s=float(st["min_thw"][slot]),
                row_violations=self._committed.get(vid, 0),
                row_violations_suffered=self._suffered.get(vid, 0),
                headway_intrusions=self._headway.get(vid, 0),
                peak_violation_area_m2=self._peak_area.get(vid, 0.0),
                lane_changes=int(st["lane_changes"][slot]),
                min_ttc_s=float(st["min_ttc"][slot]),
                collisions=int(bool(st["collided"][slot])),
                offroad=int(bool(st["offroad"][slot])),
                arrived=int(bool(arrived.get(vid, False))),
                duration_s=n * self.dt_s,
                distance_m=float(st["distance"][slot]),
                thw_below_1s_s=int(st["n_short_thw"][slot]) * self.dt_s,
            )
        return out
