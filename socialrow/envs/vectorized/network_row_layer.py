"""The metrics layer of all B lane-graph worlds in one pass per step, equal to the per-world layer.

:class:`~.network_vector.NetworkVectorEnv` ran each world's metrics layer
(:class:`~socialrow.envs.episode.RoadMetrics`) world by world. :class:`NetworkRowLayer` does its
work for every world at once, with a fixed number of NumPy calls (and two compiled passes) per
step, on the frames the worlds' episodes built (:func:`~.graph_frame.lane_frame`, list order):

* the A_ROW boxes, overlaps, events and their attribution of every world: the highway layer's
  shared machinery (:class:`~.row_layer._EventLayer`: one ``_arow_geometry`` call, one
  ``frame_overlaps`` call with the worlds as frames, events matched by the key (world, owner
  id, intruder id), attribution from the previous step's geometry kept per world and slot);
* the priority verdicts of the started events (``RoadMetrics._judge_priority``): every
  violation and every headway intrusion between crossing paths (``paths_cross``) is judged by
  one ``owner_has_priority`` / ``priority_rules`` call, with each vehicle's lane-change state
  at the previous step kept per world and slot; the
  :class:`~socialrow.envs.episode.PriorityRecord` s, yield failures and (priority charge)
  exempted violations follow, and the step's rows of judged events are re-charged to the
  vehicle without priority (kept with the event, as the per-world ``_charged`` map);
* counts per (world, vehicle id): committed, suffered, headway intrusions, yield failures;
* r_d (eq. 12) of every agent from the rows charged to it, in the per-world order;
* the leaders along the paths (``path_leaders``: one compiled pass over all frames), the
  lane-change keys (``RoadMetrics._lane_change_keys``, kept per world and slot), and the
  recorder's sample of every live agent (the batched recorder's compiled pass
  :func:`~socialrow.metrics.kernels.record_samples`, as the highway layer);
* PET's inputs: the zone gaps of all vehicles on the same conflict zones in one
  ``zone_gaps`` call and the zone side of each vehicle's path.

Each world's episode layer reads its results through :class:`BatchedRoadMetrics`, a
:class:`~socialrow.envs.episode.RoadMetrics` whose tracker, recorder, priority step, counts,
r_d and finish are the layer's; only the :class:`~socialrow.metrics.pet.PetTracker` (its
zone entries and exits) and THW/TTC from the leaders still run per world.

**Equivalence.** Per world everything equals what the per-world layer computes — the same
events (pairs, kinds, responsible vehicles, start and end times, peak areas and depths) in the
same order, the same priority records, yield failures, step violations, boxes, leaders, r_d,
counts, PETs and :class:`~socialrow.metrics.recorder.EpisodeMetrics` — bit for bit: every
number comes from the same functions (or the same IEEE operations in the same order) on the
same operands, and within a world pairs are taken in the per-world tracker's order (owner id,
then intruder id). ``tests/envs/vectorized/test_network_row_layer.py`` checks it on random
merge, intersection and roundabout worlds with crossings, merges and collisions.

Scope: network scenarios (paths of ``path_lanes > 1`` lanes, unique road names).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.envs.episode import PriorityRecord, RoadMetrics, leader_headways, zone_sides
from socialrow.envs.lane_graph import LaneFrame
from socialrow.envs.vectorized.graph_world import GraphWorld
from socialrow.envs.vectorized.lanes import ROAD
from socialrow.envs.vectorized.row_layer import (
    _ID_BITS,
    _ID_LIMIT,
    _Advanced,
    _episode_metrics,
    _EventLayer,
    _Events,
    _row_rewards,
)
from socialrow.metrics.arow import ArowBoxes
from socialrow.metrics.batch import _KERNEL_STATE
from socialrow.metrics.batch import _STATE as _RECORDER_STATE
from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.kernels import record_samples
from socialrow.metrics.map_kernels import frame_path_leaders
from socialrow.metrics.pet import ConflictZones, PetTracker, zone_gaps
from socialrow.metrics.priority import RULES, owner_has_priority, paths_cross, priority_rules
from socialrow.metrics.recorder import _MAX_GAP_STEPS, SHORT_THW_S, EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.rewards import RewardWeights
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import (
    StepViolations,
    ViolationEvent,
    ViolationTracker,
    _no_violations,
)

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig

_COMMITTED, _SUFFERED, _HEADWAY, _FAILURES, _EXEMPT = range(5)
"""Columns of the per-(world, id) counts."""


class _JudgedEvents(_Events):
    """The event table with each event's priority verdict (``charged``: the vehicle without
    priority, −1 for an event that was not judged)."""

    _COLUMNS: ClassVar[dict[str, type]] = {**_Events._COLUMNS, "charged": np.int64}

    def append(
        self,
        owner: IntArray,
        intruder: IntArray,
        headway: NDArray[np.bool_],
        t: float | FloatArray,
    ) -> IntArray:
        """:meth:`_EventTable.append`, not judged yet."""
        rows = super().append(owner, intruder, headway, t)
        self.col["charged"][rows] = -1
        return rows


class NetworkRowLayer(_EventLayer):
    """The metrics layer of every world of a :class:`GraphWorld` (module docstring).

    Call :meth:`reset_world` when a world starts an episode, then :meth:`update` once per step
    (and at time 0) with the frames of the worlds to advance, before their episodes read their
    results through :meth:`view` (:class:`BatchedRoadMetrics`); :meth:`finish` closes an
    agent's episode.

    Args:
        world: the worlds (one network).
        config: the env configuration (a network scenario).
        priorities: whether the road defines priorities (judge every event).
    """

    def __init__(self, world: GraphWorld, config: EnvConfig, *, priorities: bool) -> None:
        b_count, n = world.state.shape
        super().__init__(b_count, n, config.arow)
        if len(set(world.lanes.roads)) != len(world.lanes.roads):
            raise ValueError("the network's roads must be unique (frame roads compare by code)")
        self.world = world
        self.config = config
        self.dt_s = float(config.dt_s)
        self.road_km = config.road_length_m / 1000.0
        self.priorities = bool(priorities)
        mode = config.arow.attribution
        self.attribution = (
            ("priority" if self.priorities else "geometric") if mode == "auto" else mode
        )
        """``"geometric"`` or ``"priority"``, as :class:`~socialrow.envs.episode.Episode`."""
        a = config.n_agents
        self.fresh = np.zeros(b_count, dtype=bool)
        """Worlds whose results of the last :meth:`update` are not read yet."""
        self.records: list[list[PriorityRecord]] = [[] for _ in range(b_count)]
        """Each world's priority records of its episode, in start order."""
        self._counts = np.zeros((b_count, 64, 5), dtype=np.int64)  # by (world, id)
        self._agent_of = np.full((b_count, n), -1, dtype=np.int64)
        self._agent_id = np.full((b_count, a), -1, dtype=np.int64)
        self._agent_index: list[dict[int, int]] = [{} for _ in range(b_count)]
        self._prev_changing = np.zeros((3, b_count, n), dtype=np.int64)  # changing, lane, road
        self._lane_key = np.zeros((4, b_count, n), dtype=np.int64)  # id, road, lane, key
        self._lane_key[0] = -1
        self._r_d = np.zeros((b_count, a))
        self._t_s = np.zeros(b_count)
        self._step: list[StepViolations] = [_no_violations(0.0)] * b_count
        self._boxes: list[ArowBoxes | None] = [None] * b_count
        self._ids: list[IntArray] = [np.zeros(0, dtype=np.int64)] * b_count
        self._keys: list[IntArray] = [np.zeros(0, dtype=np.int64)] * b_count
        self._zones: list[ConflictZones | None] = [None] * b_count
        self._known_zones: list[ConflictZones] = []
        self._zone_group = np.full(b_count, -1, dtype=np.int64)
        """Each world's zones as an index into the distinct zones seen (−1: none)."""
        self.live = np.zeros((b_count, a), dtype=bool)
        """Agents whose episode is running (tracked by the recorder)."""
        self._agent_slot = np.zeros((b_count, a), dtype=np.int64)
        self._acc: dict[str, NDArray[Any]] = {
            name: np.full(b_count * a, init, dtype=dtype)
            for name, (dtype, init) in _RECORDER_STATE.items()
        }
        """The batched recorder's accumulators of every agent (slot ``b · A + a``)."""
        self._flags = {name: np.zeros((b_count, a)) for name in ("collided", "offroad")}
        self._peak_area = np.zeros((b_count, a))
        """The largest overlap area of each agent's committed violations [m²]."""
        self._leaders: list[tuple[IntArray, FloatArray] | None] = [None] * b_count
        self._pet_inputs: list[tuple[FloatArray, FloatArray, IntArray] | None] = [None] * b_count

    def _new_events(self) -> _Events:
        return _JudgedEvents()

    # ------------------------------------------------------------------ lifecycle
    def reset_world(self, b: int, agent_slots: IntArray) -> None:
        """Start world ``b``'s episode (after it is spawned): forget its events, previous
        step, counts and records; ``agent_slots`` ``(A,)`` are its agents' slots in agent
        order."""
        self._forget_world(b)
        self.fresh[b] = False
        self.records[b] = []
        self._counts[b] = 0
        self._agent_of[b] = -1
        self._agent_of[b, agent_slots] = np.arange(agent_slots.shape[0])
        self._agent_id[b] = self.world.state.ids[b, agent_slots]
        self._agent_index[b] = {int(v): a for a, v in enumerate(self._agent_id[b].tolist())}
        self._agent_slot[b] = agent_slots
        self.live[b] = True
        a = self.config.n_agents
        for name, (_, init) in _RECORDER_STATE.items():
            self._acc[name][b * a : (b + 1) * a] = init
        for flag in self._flags.values():
            flag[b] = 0.0
        self._peak_area[b] = 0.0
        self._r_d[b] = 0.0
        self._step[b], self._boxes[b] = _no_violations(0.0), None
        self._ids[b] = np.zeros(0, dtype=np.int64)
        self._leaders[b] = self._pet_inputs[b] = None
        self._lane_key[0, b] = -1
        if self._events.size > self.compact_events:
            self._compact()

    def view(self, b: int, zones: ConflictZones | None) -> BatchedRoadMetrics:
        """World ``b``'s :class:`BatchedRoadMetrics` (after :meth:`reset_world`); ``zones``
        are the conflict zones of its road (PET)."""
        mine = zones if zones is not None and zones.lanes.shape[0] else None
        self._zones[b] = mine
        self._zone_group[b] = -1
        if mine is not None:  # the same zones as another road seen: one group
            known = [k for k, z in enumerate(self._known_zones) if _same_zones(mine, z)]
            if not known:
                self._known_zones.append(mine)
            self._zone_group[b] = known[0] if known else len(self._known_zones) - 1
        return BatchedRoadMetrics(self, b, zones)

    def update(
        self,
        worlds: NDArray[np.bool_],
        frames: Sequence[tuple[LaneFrame, IntArray] | None],
        t_s: FloatArray,
        offroad: NDArray[np.bool_],
    ) -> None:
        """One step of the worlds ``worlds`` (the others are left as they are).

        Args:
            worlds: ``(B,)`` the worlds to advance.
            frames: per world, its frame and each frame row's slot (``lane_frame``), or None
                for a world not advanced.
            t_s: ``(B,)`` each world's time since its reset [s].
            offroad: ``(B, A)`` whether each live agent is off the road now (``on_road``).
        """
        s = self.world.state
        b_count = s.shape[0]
        ws = np.flatnonzero(worlds)
        parts: list[tuple[LaneFrame, IntArray]] = []
        for b in ws.tolist():
            part = frames[b]
            assert part is not None, f"world {b} is advanced without a frame"
            parts.append(part)
        sizes = np.array([p[1].shape[0] for p in parts], dtype=np.int64)
        b_of = np.repeat(ws, sizes)
        slot = _concat([p[1] for p in parts], np.int64)
        ids = s.ids[b_of, slot]
        if ids.size and int(ids.max()) >= _ID_LIMIT:
            raise OverflowError(f"metrics ids must stay below {_ID_LIMIT} per episode")
        if ids.size and int(ids.max()) >= self._counts.shape[1]:
            cap = max(2 * self._counts.shape[1], int(ids.max()) + 1)
            grown = np.zeros((b_count, cap, 5), dtype=np.int64)
            grown[:, : self._counts.shape[1]] = self._counts
            self._counts = grown

        def column(name: str, dtype: Any) -> NDArray[Any]:
            return _concat([getattr(p[0], name) for p in parts], dtype)

        fields = ("x", "y", "heading", "speed", "length", "width")
        state = tuple(column(k, np.float64) for k in fields)
        th = state[2]
        density = np.zeros(b_count)
        density[ws] = sizes / self.road_km  # len(slots) / (road_length_m / 1000), per world
        starts = np.concatenate(([0], np.cumsum(sizes)))
        x, y, _, v, ln, wd = state
        boxes, box_bounds, fps, fp_bounds = self._geometry(x, y, th, v, ln, wd, density[b_of])
        ia, ib, area, depth = self._pairs(starts, b_of, ids, boxes, box_bounds, fps, fp_bounds)

        # changing at the previous step, or a lane change completed since, counts too
        lane = column("lane", np.int64)
        road = self.world.lanes.tables.lane_graph[s.lane[b_of, slot], ROAD].astype(np.int64)
        frame_changing = column("changing", np.bool_)
        prev = self._prev_changing[:, b_of, slot]
        seen = self._prev_id[b_of, slot] == ids
        changing = frame_changing | (
            seen & ((prev[0] != 0) | ((prev[2] == road) & (prev[1] != lane)))
        )
        # lane changes so far of each vehicle (RoadMetrics._lane_change_keys)
        known = self._lane_key[0][b_of, slot] == ids
        last = self._lane_key[:, b_of, slot]
        keys = np.where(known, last[3] + ((last[1] == road) & (last[2] != lane)), 0)
        for k, arr in enumerate((ids, road, lane, keys)):
            self._lane_key[k][b_of, slot] = arr
        adv = self._advance_events(worlds, t_s, b_of, slot, ids, boxes, fps, ia, ib, area, depth)
        r_d = np.zeros_like(self._r_d)
        if adv is not None:
            priority = column("priority", np.int64)
            responsible = self._judge(adv, t_s, th, priority, changing)
            self._charge(adv, slot, responsible, r_d)
            self._serve(ws, t_s, adv, responsible)
            # the committed violations' peak area (EpisodeRecorder._count_events)
            committed = ~adv.headway_rows
            at = self._agent_of[adv.pw, slot[adv.ib]]
            hit = committed & (at >= 0)
            hit[hit] = self._agent_id[adv.pw[hit], at[hit]] == adv.intruder[hit]
            if hit.any():
                np.maximum.at(self._peak_area, (adv.pw[hit], at[hit]), adv.area[hit])
        else:
            for b in ws.tolist():
                self._step[b] = _no_violations(float(t_s[b]))
        self._r_d[ws] = r_d[ws]
        for k, b in enumerate(ws.tolist()):
            lo, hi = int(starts[k]), int(starts[k + 1])
            self._boxes[b] = ArowBoxes(*(f[lo:hi] for f in boxes))
            self._ids[b] = ids[lo:hi]
            self._keys[b] = keys[lo:hi]
        self._t_s[ws] = t_s[ws]
        self.fresh[ws] = True
        leader, gap = self._paths(ws, parts, state)
        self._record(worlds, t_s, starts, b_of, slot, state, keys, leader, gap, offroad)
        self._keep_previous(worlds, b_of, slot, ids, state, density)
        for k, arr in enumerate((frame_changing, lane, road)):
            self._prev_changing[k][b_of, slot] = arr

    def _paths(
        self, ws: IntArray, parts: list[tuple[LaneFrame, IntArray]], state: tuple[FloatArray, ...]
    ) -> tuple[IntArray, FloatArray]:
        """Leaders along the paths (``path_leaders``) and PET's zone gaps and sides
        (``RoadMetrics._update_pet``) of the advanced worlds, all at once: the frames' paths
        padded to one width (no lane −1, offset 0, no limit inf: what ``lane_frame`` pads a
        frame with) for one :func:`~socialrow.metrics.map_kernels.frame_path_leaders` pass,
        the rows of the worlds on the first world's zones in one ``zone_gaps`` call. Returns
        every row's leader (row of its frame, −1 for none) and gap [m]."""
        if not parts:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        sizes = np.array([p[0].s.shape[0] for p in parts], dtype=np.int64)
        h = max(p[0].path_codes.shape[1] for p in parts)
        starts = np.concatenate(([0], np.cumsum(sizes)))
        rows = int(starts[-1])
        codes = np.full((rows, h), -1, dtype=np.int64)
        offsets = np.zeros((rows, h))
        max_s = np.full((rows, h), np.inf)
        for k, (frame, _) in enumerate(parts):
            r0, r1, hk = int(starts[k]), int(starts[k + 1]), frame.path_codes.shape[1]
            codes[r0:r1, :hk] = frame.path_codes
            offsets[r0:r1, :hk] = frame.path_offsets
            max_s[r0:r1, :hk] = frame.path_max_s
        s = _concat([p[0].s for p in parts], np.float64)
        length = state[4]
        # the scorer's compiled path_leaders (one table row per frame row; lane −1: none)
        path_index = np.where(codes[:, 0] >= 0, np.arange(rows), -1)
        leader, gap = frame_path_leaders(starts, path_index, codes, offsets, max_s, s, length)
        first = np.repeat(starts[:-1], sizes)  # each row's frame start: rows within the frame
        leader = np.where(leader >= 0, leader - first, -1)
        reference = self._zones[int(ws[0])]
        group = self._zone_group[ws]
        same = (group >= 0) & (group == group[0])
        if reference is not None and same.any():
            mine = np.repeat(same, sizes)
            x, y, th = state[0][mine], state[1][mine], state[2][mine]
            entry, exit_ = zone_gaps(x, y, th, length[mine], reference.corners)
            # the lanes the vehicle will drive (not those diverging from them)
            side = zone_sides(codes[mine], max_s[mine], reference.lanes)
        at = 0
        for k, b in enumerate(ws.tolist()):
            r0, r1 = int(starts[k]), int(starts[k + 1])
            self._leaders[b] = (leader[r0:r1], gap[r0:r1])
            self._pet_inputs[b] = None
            if same[k]:
                n = r1 - r0
                self._pet_inputs[b] = (entry[at : at + n], exit_[at : at + n], side[at : at + n])
                at += n
        return leader, gap

    def _record(
        self,
        worlds: NDArray[np.bool_],
        t_s: FloatArray,
        starts: IntArray,
        b_of: IntArray,
        slot: IntArray,
        state: tuple[FloatArray, ...],
        keys: IntArray,
        leader: IntArray,
        gap: FloatArray,
        offroad: NDArray[np.bool_],
    ) -> None:
        """``EpisodeRecorder.update`` of every live agent of ``worlds``: one sample each, its
        lane the lane-change count, its leader along the path."""
        b_count, n = self.world.state.shape
        bw, aw = np.nonzero(self.live & worlds[:, None])
        if bw.size == 0:
            return
        row_of = np.full((b_count, n), -1, dtype=np.int64)
        row_of[b_of, slot] = np.arange(b_of.shape[0])
        r = row_of[bw, self._agent_slot[bw, aw]]
        if (r < 0).any():
            raise RuntimeError("a live agent is missing from its world's frame")
        lead = leader[r]
        first = np.repeat(starts[:-1], np.diff(starts))  # each row's frame start
        speed = state[3]
        lead_speed = np.where(lead >= 0, speed[np.maximum(lead, 0) + first[r]], 0.0)
        record_samples(
            t_s[bw],
            np.arange(bw.shape[0] + 1),  # one frame per sample: each world has its own time
            bw * self.config.n_agents + aw,
            state[0][r],
            state[1][r],
            speed[r],
            state[2][r],
            keys[r],
            gap[r],
            lead_speed,
            0,
            _MAX_GAP_STEPS * self.dt_s,
            SHORT_THW_S,
            *(self._acc[name] for name in _KERNEL_STATE),
        )
        flags = self._flags
        crashed = self.world.state.crashed[bw, self._agent_slot[bw, aw]]
        flags["collided"][bw, aw] = np.maximum(flags["collided"][bw, aw], crashed)
        flags["offroad"][bw, aw] = np.maximum(flags["offroad"][bw, aw], offroad[bw, aw])

    def finish(self, b: int, vid: int, arrived: bool, min_pet_s: float) -> EpisodeMetrics:
        """Close the agent ``vid`` of world ``b``: its :class:`EpisodeMetrics` (as
        ``RoadMetrics.finish``: with its yield failures, its minimum PET [s] and, under the
        priority charge, without its exempted violations)."""
        a = self._agent_index[b][int(vid)]
        self.live[b, a] = False
        return self.metrics_of(b, vid, arrived, min_pet_s)

    def metrics_of(self, b: int, vid: int, arrived: bool, min_pet_s: float) -> EpisodeMetrics:
        """The :class:`EpisodeMetrics` so far of the agent ``vid`` of world ``b`` (see
        :meth:`finish`)."""
        a = self._agent_index[b][int(vid)]
        r = {name: arr[b * self.config.n_agents + a] for name, arr in self._acc.items()}
        r.update(peak_area=self._peak_area[b, a], **{k: f[b, a] for k, f in self._flags.items()})
        c = self.counts(b, [vid])[0].copy()
        if self.attribution == "priority":
            c[_COMMITTED] -= c[_EXEMPT]
        return _episode_metrics(r, c, self.dt_s, arrived, int(c[_FAILURES]), min_pet_s)

    # ------------------------------------------------------------------ per-world reads
    def agent_ids(self, b: int) -> IntArray:
        """World ``b``'s agent ids of its episode, in agent order."""
        return self._agent_id[b]

    def lane_keys(self, b: int) -> IntArray:
        """World ``b``'s lane-change counts of the last update, per frame row (what
        ``RoadMetrics._lane_change_keys`` gives the recorder as lane ids)."""
        return self._keys[b]

    def leaders(self, b: int) -> tuple[IntArray, FloatArray] | None:
        """World ``b``'s leaders along the paths and bumper gaps [m] of the last update
        (``path_leaders`` on its frame), None before any."""
        return self._leaders[b]

    def pet_inputs(self, b: int) -> tuple[FloatArray, FloatArray, IntArray] | None:
        """World ``b``'s entry and exit gaps [m] and sides of the last update (what
        ``RoadMetrics._update_pet`` feeds ``PetTracker.update``), None where not computed."""
        return self._pet_inputs[b]

    def take(self, b: int, t_s: float, ids: IntArray) -> StepViolations:
        """World ``b``'s step violations of the last :meth:`update` (once per update).

        Raises:
            RuntimeError: when the world was not updated for this frame (time ``t_s`` [s],
                vehicles ``ids``).
        """
        if not self.fresh[b] or self._t_s[b] != t_s or not np.array_equal(self._ids[b], ids):
            raise RuntimeError(f"world {b} was not updated for the frame at t={t_s} s")
        self.fresh[b] = False
        return self._step[b]

    def boxes(self, b: int) -> ArowBoxes | None:
        """World ``b``'s A_ROW boxes of the last update (frame order), None before any."""
        return self._boxes[b]

    def ids(self, b: int) -> IntArray | None:
        """World ``b``'s vehicle ids of the last update (frame order), None before any."""
        return self._ids[b] if self._boxes[b] is not None else None

    def active(self, b: int) -> tuple[ViolationEvent, ...]:
        """World ``b``'s active events, in start order."""
        rows = np.sort(self._act_row[(self._act_key >> (2 * _ID_BITS)) == b])
        return tuple(self._events.frozen(r) for r in rows.tolist())

    def counts(self, b: int, ids: ArrayLike) -> NDArray[np.int64]:
        """``(N, 5)`` committed, suffered, headway intrusions, yield failures and exempted
        violations of the vehicles ``ids`` of world ``b`` (zeros for ids never seen)."""
        q = np.asarray(ids, dtype=np.int64)
        out = np.zeros((q.shape[0], 5), dtype=np.int64)
        known = (q >= 0) & (q < self._counts.shape[1])
        out[known] = self._counts[b, q[known]]
        return out

    def row_rewards(self, b: int, ids: Sequence[int]) -> FloatArray:
        """r_d (eq. 12) of the last update of world ``b``'s agents ``ids``."""
        index = self._agent_index[b]
        return self._r_d[b, [index[int(v)] for v in ids]]

    # ------------------------------------------------------------------ internals
    def _judge(
        self,
        adv: _Advanced,
        t_s: FloatArray,
        th: FloatArray,
        priority: IntArray,
        changing: NDArray[np.bool_],
    ) -> IntArray:
        """``RoadMetrics._judge_priority`` of every world: the verdicts of the started events,
        their records, yield failures and exemptions; returns each row's responsible id under
        the layer's charge."""
        col = self._events.col
        responsible: IntArray = np.where(adv.headway_rows, adv.owner, adv.intruder)
        new = adv.new
        if self.priorities and new.size:
            na, nb, hw = adv.ia[new], adv.ib[new], adv.headway_new
            judged = ~hw | paths_cross(th[na], th[nb])
            j, i = na[judged], nb[judged]
            args = (priority[j], priority[i], changing[j], changing[i], th[j], th[i])
            owner_first = owner_has_priority(*args)
            rules = priority_rules(*args)
            owner, intruder = adv.owner[new][judged], adv.intruder[new][judged]
            holder = np.where(owner_first, owner, intruder)
            charged = np.where(owner_first, intruder, owner)
            world = adv.pw[new][judged]
            col["charged"][adv.rows[new][judged]] = charged
            np.add.at(self._counts[:, :, _FAILURES], (world, charged), 1)
            exempt = ~hw[judged] & (charged == owner)
            np.add.at(self._counts[:, :, _EXEMPT], (world[exempt], intruder[exempt]), 1)
            kinds = np.where(hw[judged], "headway_intrusion", "violation")
            for k, w, o, n, h, c, r in zip(
                kinds.tolist(),
                world.tolist(),
                owner.tolist(),
                intruder.tolist(),
                holder.tolist(),
                charged.tolist(),
                rules.tolist(),
                strict=True,
            ):
                self.records[w].append(PriorityRecord(k, o, n, float(t_s[w]), h, c, RULES[r]))
        if new.size:  # the tracker's counts
            nw, hw = adv.pw[new], adv.headway_new
            owner, intruder = adv.owner[new], adv.intruder[new]
            np.add.at(self._counts[:, :, _COMMITTED], (nw[~hw], intruder[~hw]), 1)
            np.add.at(self._counts[:, :, _SUFFERED], (nw[~hw], owner[~hw]), 1)
            np.add.at(self._counts[:, :, _HEADWAY], (nw[hw], owner[hw]), 1)
        if self.attribution == "priority":
            charged_rows = col["charged"][adv.rows]
            responsible = np.where(charged_rows >= 0, charged_rows, responsible)
        return responsible

    def _charge(
        self, adv: _Advanced, slot: IntArray, responsible: IntArray, r_d: FloatArray
    ) -> None:
        """r_d of the agents from the rows charged to them (``RoadMetrics.row_rewards``)."""
        pw = adv.pw
        at = np.where(responsible == adv.owner, slot[adv.ia], slot[adv.ib])
        agent = self._agent_of[pw, at]
        mine = agent >= 0
        mine[mine] = self._agent_id[pw[mine], agent[mine]] == responsible[mine]
        rows = np.flatnonzero(mine)
        if rows.size:
            _row_rewards(
                pw[rows],
                agent[rows],
                self.config.n_agents,
                adv.delta[rows],
                adv.age[rows],
                self.config.reward,
                r_d,
            )

    def _serve(self, ws: IntArray, t_s: FloatArray, adv: _Advanced, responsible: IntArray) -> None:
        """Each advanced world's :class:`StepViolations` (as its tracker returns it, after
        the priority step)."""
        table = self._events
        pw = adv.pw
        lo, hi = np.searchsorted(pw, ws, "left"), np.searchsorted(pw, ws, "right")
        new_w = pw[adv.new]
        new_rows = adv.rows[adv.new]
        s_lo, s_hi = np.searchsorted(new_w, ws, "left"), np.searchsorted(new_w, ws, "right")
        ended = np.sort(adv.ended_rows)
        ended_w = table.col["world"][ended]
        by_world = np.argsort(ended_w, kind="stable")
        ended, ended_w = ended[by_world], ended_w[by_world]
        e_lo, e_hi = np.searchsorted(ended_w, ws, "left"), np.searchsorted(ended_w, ws, "right")
        kind = np.where(adv.headway_rows, "headway_intrusion", "violation")
        for k, b in enumerate(ws.tolist()):
            t = float(t_s[b])
            a, z = int(lo[k]), int(hi[k])
            if a == z and s_lo[k] == s_hi[k] and e_lo[k] == e_hi[k]:
                self._step[b] = _no_violations(t)
                continue
            self._step[b] = StepViolations(
                t_s=t,
                owner_id=adv.owner[a:z],
                intruder_id=adv.intruder[a:z],
                kind=kind[a:z],
                responsible_id=responsible[a:z],
                area_m2=adv.area[a:z],
                depth_m=adv.depth[a:z],
                delta_area_m2=adv.delta[a:z],
                age_s=adv.age[a:z],
                started=tuple(table.frozen(r) for r in new_rows[s_lo[k] : s_hi[k]].tolist()),
                ended=tuple(table.frozen(r) for r in ended[e_lo[k] : e_hi[k]].tolist()),
            )


class _LayerTracker(ViolationTracker):
    """World ``b``'s :class:`ViolationTracker` as read from a :class:`NetworkRowLayer`."""

    def __init__(self, layer: NetworkRowLayer, b: int) -> None:  # no per-world state
        self.layer = layer
        self.b = b
        self.config = layer.arow
        self.min_overlap_m2 = 1e-6

    def reset(self) -> None:
        """Nothing to forget: the layer starts the world's episode (``reset_world``)."""

    @property
    def events(self) -> tuple[ViolationEvent, ...]:
        """All events of the world's episode, finished and active, in start order."""
        return self.layer.events(self.b)

    @property
    def active(self) -> tuple[ViolationEvent, ...]:
        """The world's active events, in start order."""
        return self.layer.active(self.b)

    @property
    def boxes(self) -> ArowBoxes | None:
        """The A_ROW boxes of the last step (frame order), None before any."""
        return self.layer.boxes(self.b)

    @property
    def ids(self) -> IntArray | None:
        """The vehicle ids of the last step, None before any."""
        return self.layer.ids(self.b)

    def count_arrays(self, ids: ArrayLike) -> tuple[IntArray, IntArray, IntArray]:
        """Committed, suffered and headway intrusions of the vehicles ``ids`` (the tracker's
        geometric counts)."""
        c = self.layer.counts(self.b, ids)
        return c[:, _COMMITTED], c[:, _SUFFERED], c[:, _HEADWAY]

    def update_snapshot(self, snapshot: Snapshot, density_veh_km: ArrayLike) -> StepViolations:
        """The layer's result for this frame (already judged and re-charged)."""
        return self.layer.take(self.b, snapshot.t_s, snapshot.ids)

    def update(self, *args: Any, **kwargs: Any) -> StepViolations:
        """Not available: the layer advances every world at once (:meth:`update_snapshot`)."""
        raise RuntimeError("a batched world's tracker is advanced by its NetworkRowLayer")


class _LayerRecorder(EpisodeRecorder):
    """World ``b``'s :class:`EpisodeRecorder` as read from a :class:`NetworkRowLayer` (its
    agents' accumulators; the layer samples them at every update)."""

    def __init__(self, layer: NetworkRowLayer, b: int) -> None:  # no per-world state
        self.layer = layer
        self.b = b
        self.dt_s = layer.dt_s

    def update(self, *args: Any, **kwargs: Any) -> None:
        """Not available: the layer samples every world at once."""
        raise RuntimeError("a batched world's recorder is fed by its NetworkRowLayer")

    def finish(self, arrived: Mapping[int, bool] | None = None) -> dict[int, EpisodeMetrics]:
        """The metrics so far of the world's agents (ids in ascending order, as the per-world
        recorder first sees them), as ``RoadMetrics.finish`` completes them but without PET
        (inf)."""
        arrived = arrived or {}
        ids = sorted(int(v) for v in self.layer.agent_ids(self.b))
        return {
            vid: self.layer.metrics_of(self.b, vid, bool(arrived.get(vid, False)), np.inf)
            for vid in ids
        }


class BatchedRoadMetrics(RoadMetrics):
    """World ``b``'s :class:`RoadMetrics` backed by a :class:`NetworkRowLayer` (module
    docstring): the tracker, the priority verdicts, the counts, r_d, the leaders, the recorder
    and PET's inputs are the layer's; the PET tracker and THW/TTC run on the world's frame as
    in ``RoadMetrics``. ``tracked``, ``crashed`` and ``offroad`` of :meth:`observe` are the
    layer's live agents, their state and the ``offroad`` it was updated with.

    Args:
        layer: the batched layer.
        b: the world.
        zones: the conflict zones of the road's lanes (PET).
    """

    def __init__(self, layer: NetworkRowLayer, b: int, zones: ConflictZones | None) -> None:
        self.layer = layer
        self.b = b
        super().__init__(
            layer.arow,
            layer.dt_s,
            priorities=layer.priorities,
            zones=zones,
            attribution=layer.attribution,
        )

    def start(self) -> None:
        """A new episode (the layer's world is reset by ``NetworkRowLayer.reset_world``)."""
        self.tracker = _LayerTracker(self.layer, self.b)
        self.recorder = _LayerRecorder(self.layer, self.b)
        self.pet = PetTracker(self.zones.lanes.shape[0] if self.zones is not None else 0)
        self.priority_records = self.layer.records[self.b]
        self._prev_changing = {}
        self._charged = {}
        self._yield_failures = {}
        self._exempt = {}
        self._lane_keys = {}

    def observe(
        self,
        snapshot: Snapshot,
        frame: LaneFrame,
        density_veh_km: float | FloatArray,
        tracked: list[int],
        crashed: dict[int, bool],
        offroad: dict[int, bool],
        headways: bool = True,
    ) -> dict[str, Any]:
        """``RoadMetrics.observe`` with the layer's tracker, priority verdicts, leaders,
        lane-change keys, recorder and PET inputs; the PET tracker runs here."""
        ids, speed = snapshot.ids, frame.speed
        violations = self.tracker.update_snapshot(snapshot, density_veh_km)
        if frame.path_codes.shape[1] == 1:
            raise ValueError("the batched layer follows paths of lanes (path_lanes > 1)")
        leaders = self.layer.leaders(self.b)
        assert leaders is not None
        leader, gap = leaders
        if self.zones is not None:
            pet = self.layer.pet_inputs(self.b)
            if pet is None:
                self._update_pet(snapshot.t_s, ids, frame)
            else:
                self.pet.update(snapshot.t_s, ids, *pet)
        out = {"violations": violations, "boxes": self.tracker.boxes, "leader": leader, "gap": gap}
        if headways:
            out["thw"], out["ttc"] = leader_headways(leader, gap, speed)
        return out

    def counts(self, ids: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """``RoadMetrics.counts`` from the layer."""
        c = self.layer.counts(self.b, ids)
        committed = c[:, _COMMITTED]
        if self.attribution == "priority":
            committed = committed - c[:, _EXEMPT]
        return committed, c[:, _SUFFERED], c[:, _HEADWAY], c[:, _FAILURES]

    def finish(self, arrived: dict[int, bool]) -> dict[int, EpisodeMetrics]:
        """``RoadMetrics.finish`` from the layer (the agents leave its recorder)."""
        return {
            vid: self.layer.finish(self.b, vid, done, float(self.pet.min_pet(vid)))
            for vid, done in arrived.items()
        }

    def row_rewards(
        self, violations: StepViolations, ids: list[int], w: RewardWeights
    ) -> FloatArray:
        """r_d (eq. 12) of the vehicles ``ids`` (agents), computed by the layer."""
        if w != self.layer.config.reward:
            raise ValueError("the layer's r_d uses the env's reward weights")
        return self.layer.row_rewards(self.b, ids)

    def _judge_priority(
        self, step: StepViolations, ids: IntArray, frame: LaneFrame
    ) -> StepViolations:
        """Judged (and re-charged) by the layer already."""
        return step


def _same_zones(zones: ConflictZones | None, reference: ConflictZones) -> bool:
    """Whether two roads' conflict zones are the same (corners and lane pairs)."""
    return zones is not None and (
        zones is reference
        or (
            np.array_equal(zones.corners, reference.corners)
            and np.array_equal(zones.lanes, reference.lanes)
        )
    )


def _concat(arrays: list[NDArray[Any]], dtype: Any) -> NDArray[Any]:
    """``np.concatenate`` that also takes no arrays."""
    return np.concatenate(arrays).astype(dtype, copy=False) if arrays else np.zeros(0, dtype)


__all__ = ["BatchedRoadMetrics", "NetworkRowLayer"]
