"""The A_ROW layer of all B worlds in one pass per step, equal to the per-world layer.

``VectorEnv(..., metrics=True)`` used to run the episode layer's metrics
(:class:`~socialrow.envs.episode.RoadMetrics`: the
:class:`~socialrow.metrics.violations.ViolationTracker` and the
:class:`~socialrow.metrics.recorder.EpisodeRecorder`) world by world in Python: ~250 µs per
world and step, six times the cost of the worlds' physics. :class:`BatchedRowLayer` does the
same work for every world at once, with a fixed number of NumPy calls per step:

* the A_ROW boxes and footprints of every vehicle of every world (one
  :func:`~socialrow.metrics.arow._arow_geometry` call);
* the overlapping (owner, intruder) pairs of every world (one
  :func:`~socialrow.metrics.kernels.frame_overlaps` call with the worlds as its frames, so
  that only vehicles of one world are paired), their areas and SAT depths;
* the events: each pair is matched against the active events by the key (world, owner id,
  intruder id); a new one is attributed by :func:`~socialrow.metrics.violations._attribute_pairs`
  from the previous step's geometry of the same two vehicles (kept per world and slot: a
  vehicle keeps its slot, a recycled one gets a new id), active events whose pair no longer
  overlaps end at the world's time;
* r_d (eq. 12) of each agent with :func:`~socialrow.metrics.rewards.row_reward`'s operations
  on its own overlaps, in the per-world order; the violation counts;
* one sample per agent into the recorder's accumulators with the batched recorder's compiled
  pass (:func:`~socialrow.metrics.kernels.record_samples`, tested bit for bit against
  :class:`~socialrow.metrics.recorder.EpisodeRecorder`), one frame per sample since every
  world keeps its own clock.

**Equivalence.** Per world everything is what the per-world layer computes — the same events
(pairs, kinds, responsible vehicles, start and end times, peak areas and depths) in the same
order, the same r_d, counts, boxes and :class:`~socialrow.metrics.recorder.EpisodeMetrics` —
bit for bit: every number comes from the same functions on the same operands, and within a
world the pairs are taken in the per-world tracker's order (by owner id, then intruder id).
``tests/envs/vectorized/test_row_layer.py`` checks it on random worlds with lane changes,
violations and collisions, event for event.

Scope: the highway's worlds (no priorities, no crossing paths, the lane as the path). The
event machinery (:class:`_EventLayer`: geometry, overlaps, matching, attribution, previous
step, compaction), r_d (:func:`_row_rewards`) and the episode metrics
(:func:`_episode_metrics`) are shared with the lane-graph worlds' layer
(:mod:`~socialrow.envs.vectorized.network_row_layer`), which adds priorities, paths and PET.
"""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from socialrow.envs.vectorized.kinematics import LENGTH_M, WIDTH_M
from socialrow.envs.vectorized.world import BatchedWorld
from socialrow.metrics.arow import ArowBoxes, ArowConfig, _arow_geometry
from socialrow.metrics.batch import _KERNEL_STATE
from socialrow.metrics.batch import _STATE as _RECORDER_STATE
from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.kernels import frame_overlaps, record_samples
from socialrow.metrics.overlap import DEGENERATE_AREA_M2
from socialrow.metrics.recorder import _MAX_GAP_STEPS, SHORT_THW_S, EpisodeMetrics
from socialrow.metrics.rewards import RewardWeights, row_reward
from socialrow.metrics.violations import ViolationEvent, _attribute_pairs, _EventTable

_ID_BITS = 21
"""Bits of a metrics id in an event key ``(world, owner id, intruder id)``."""
_ID_LIMIT = 1 << _ID_BITS


class _Events(_EventTable):
    """The per-world tracker's event table with each event's world and episode."""

    _COLUMNS: ClassVar[dict[str, type]] = {
        **_EventTable._COLUMNS,
        "world": np.int64,
        "episode": np.int64,
    }

    def keep(self, rows: IntArray) -> None:
        """Keeps only ``rows`` (in that order)."""
        for arr in self.col.values():
            arr[: rows.shape[0]] = arr[rows]
        self.size = int(rows.shape[0])


class _Advanced(NamedTuple):
    """One step's pairs of the advanced worlds, sorted by (world, owner id, intruder id)."""

    pw: IntArray
    """``(K,)`` each pair's world."""
    ia: IntArray
    """``(K,)`` the owner's row of the step's flat rows."""
    ib: IntArray
    """``(K,)`` the intruder's row."""
    owner: IntArray
    """``(K,)`` owner ids."""
    intruder: IntArray
    """``(K,)`` intruder ids."""
    area: FloatArray
    """``(K,)`` overlap areas [m²]."""
    depth: FloatArray
    """``(K,)`` SAT penetration depths [m]."""
    rows: IntArray
    """``(K,)`` each pair's event row."""
    new: IntArray
    """Indices (into the K pairs) of the events started at this step."""
    headway_new: NDArray[np.bool_]
    """Their attribution: True for a headway intrusion."""
    ended_rows: IntArray
    """Event rows of the active events of the advanced worlds that ended at this step."""
    delta: FloatArray
    """``(K,)`` change of the overlap area since the previous step [m²]."""
    age: FloatArray
    """``(K,)`` time since each event started [s]."""
    headway_rows: NDArray[np.bool_]
    """``(K,)`` whether each pair's event is a headway intrusion."""


class _EventLayer:
    """What the batched A_ROW layers share: the events of every world in one table, matched by
    the key (world, owner id, intruder id), the A_ROW geometry and overlaps of all worlds in one
    pass, and the previous step's state per world and slot for the attribution of new events
    (module docstring).

    Args:
        b_count: B, the worlds.
        n: slots per world.
        arow: how A_ROW boxes are built.
    """

    def __init__(self, b_count: int, n: int, arow: ArowConfig) -> None:
        self.arow = arow
        self.episode = np.zeros(b_count, dtype=np.int64)
        """Each world's episode counter (events of earlier episodes are dropped)."""
        self._events = self._new_events()
        self._act_key = np.zeros(0, dtype=np.int64)  # sorted keys of the active events
        self._act_row = np.zeros(0, dtype=np.int64)  # their event rows
        self.compact_events = 4096
        """Events kept before those of finished episodes are dropped (at a world's reset)."""
        # the previous step's state per world and slot (its boxes are rebuilt, bit for bit,
        # for the few pairs that need them: the attribution of new events)
        self._prev_id = np.full((b_count, n), -1, dtype=np.int64)
        self._prev_state = np.zeros((6, b_count, n))  # x, y, heading, speed, length, width
        self._prev_state[4], self._prev_state[5] = LENGTH_M, WIDTH_M
        self._prev_density = np.zeros(b_count)

    def _new_events(self) -> _Events:
        """An empty event table (subclasses add columns)."""
        return _Events()

    def _forget_world(self, b: int) -> None:
        """A new episode of world ``b``: drop its active events and its previous step."""
        self.episode[b] += 1
        world_of = self._act_key >> (2 * _ID_BITS)
        keep = world_of != b
        self._act_key, self._act_row = self._act_key[keep], self._act_row[keep]
        self._prev_id[b] = -1

    def events(self, b: int) -> tuple[ViolationEvent, ...]:
        """World ``b``'s events of its current episode, finished and active, in start order
        (``ViolationTracker.events`` of the per-world layer)."""
        c, size = self._events.col, self._events.size
        rows = np.flatnonzero((c["world"][:size] == b) & (c["episode"][:size] == self.episode[b]))
        return tuple(self._events.frozen(r) for r in rows.tolist())

    def _geometry(
        self,
        x: FloatArray,
        y: FloatArray,
        th: FloatArray,
        v: FloatArray,
        length: FloatArray,
        width: FloatArray,
        density: FloatArray,
    ) -> tuple[ArowBoxes, FloatArray, FloatArray, FloatArray]:
        """``_arow_geometry`` of the rows (the per-world tracker's call): boxes, their bounds,
        footprints and theirs; positions [m], headings [rad], speeds [m/s], sizes [m],
        densities [veh/km]."""
        return _arow_geometry(
            x, y, th, v, length, width, density, self.arow, (np.cos(th), np.sin(th))
        )

    @staticmethod
    def _pairs(
        starts: IntArray,
        b_of: IntArray,
        ids: IntArray,
        boxes: ArowBoxes,
        box_bounds: FloatArray,
        fps: FloatArray,
        fp_bounds: FloatArray,
    ) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
        """The overlapping (owner, intruder) rows of every world, their areas [m²] and SAT
        depths [m]: one ``frame_overlaps`` call with the worlds (rows grouped by world,
        ``starts``) as its frames."""
        return frame_overlaps(
            starts,
            0,
            (b_of << _ID_BITS) | ids,  # unique over the worlds: no frame reuses another's order
            boxes.length_m * boxes.width_m > DEGENERATE_AREA_M2,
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
            1e-6,  # ViolationTracker's default min_overlap_m2
        )

    def _advance_events(
        self,
        worlds: NDArray[np.bool_],
        t_s: FloatArray,
        b_of: IntArray,
        slot: IntArray,
        ids: IntArray,
        boxes: ArowBoxes,
        fps: FloatArray,
        ia: IntArray,
        ib: IntArray,
        area: FloatArray,
        depth: FloatArray,
    ) -> _Advanced | None:
        """``ViolationTracker._advance`` of every world: match, end, start, attribute, peaks,
        and the new active set; None when nothing is active nor new (nothing changes)."""
        act_key, act_row = self._act_key, self._act_row
        stepping = worlds[act_key >> (2 * _ID_BITS)]  # active events of the advanced worlds
        if ia.shape[0] == 0 and not stepping.any():
            return None
        pw = b_of[ia]
        owner, intruder = ids[ia], ids[ib]
        order = np.lexsort((intruder, owner, pw))  # per world: by owner id, then intruder id
        ia, ib, pw, owner, intruder = ia[order], ib[order], pw[order], owner[order], intruder[order]
        area, depth = area[order], depth[order]
        key = (pw << (2 * _ID_BITS)) | (owner << _ID_BITS) | intruder
        k, n_act = key.shape[0], act_key.shape[0]
        if n_act and k:
            pos = np.minimum(np.searchsorted(act_key, key), n_act - 1)
            found = act_key[pos] == key
        else:
            pos, found = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=bool)
        rows = np.empty(k, dtype=np.int64)
        rows[found] = act_row[pos[found]]
        matched = np.zeros(n_act, dtype=bool)
        matched[pos[found]] = True
        ended = stepping & ~matched
        col = self._events.col
        ended_rows = act_row[ended]
        col["end"][ended_rows] = t_s[col["world"][ended_rows]]
        t_pair = t_s[pw]
        new = np.flatnonzero(~found)
        headway_new = np.zeros(0, dtype=bool)
        if new.size:
            na, nb, nw = ia[new], ib[new], pw[new]
            seen = (self._prev_id[nw, slot[na]] == owner[new]) & (
                self._prev_id[nw, slot[nb]] == intruder[new]
            )
            headway_new = _attribute_pairs(
                boxes, fps, na, nb, self._previous(nw, slot[na], slot[nb], seen)
            )
            started = self._events.append(owner[new], intruder[new], headway_new, t_pair[new])
            col = self._events.col  # grown
            col["world"][started], col["episode"][started] = nw, self.episode[nw]
            rows[new] = started
        delta = area - col["last_area"][rows]
        age = t_pair - col["start"][rows]
        col["last_area"][rows] = area
        col["peak_area"][rows] = np.maximum(col["peak_area"][rows], area)
        col["peak_depth"][rows] = np.maximum(col["peak_depth"][rows], depth)
        headway_rows = col["headway"][rows]
        # the new active set: this step's pairs and the other worlds' active events
        keep_key = np.concatenate([key, act_key[~stepping]])
        keep_row = np.concatenate([rows, act_row[~stepping]])
        by_key = np.argsort(keep_key)
        self._act_key, self._act_row = keep_key[by_key], keep_row[by_key]
        return _Advanced(
            pw, ia, ib, owner, intruder, area, depth, rows, new, headway_new, ended_rows,
            delta, age, headway_rows,
        )  # fmt: skip

    def _keep_previous(
        self,
        worlds: NDArray[np.bool_],
        b_of: IntArray,
        slot: IntArray,
        ids: IntArray,
        state: tuple[FloatArray, ...],
        density: FloatArray,
    ) -> None:
        """This step's rows of the advanced worlds (``state``: x, y, heading, speed, length,
        width of each row), for the next step's attribution; ``density`` ``(B,)`` [veh/km]."""
        self._prev_id[worlds] = -1
        self._prev_id[b_of, slot] = ids
        for k, arr in enumerate(state):
            self._prev_state[k][b_of, slot] = arr
        self._prev_density[worlds] = density[worlds]

    def _previous(
        self, b: IntArray, owner_slot: IntArray, intruder_slot: IntArray, seen: NDArray[np.bool_]
    ) -> tuple[ArowBoxes, FloatArray, IntArray, IntArray, NDArray[np.bool_]]:
        """``_attribute_pairs``' previous-step operand for pairs of worlds ``b``: the boxes
        and footprints the previous step built for the owners and intruders (the same
        ``_arow_geometry`` on the same state), rows ``0…K−1`` owners and ``K…2K−1``
        intruders."""
        k = b.shape[0]
        bb = np.concatenate([b, b])
        ss = np.concatenate([owner_slot, intruder_slot])
        x, y, th, v, length, width = (arr[bb, ss] for arr in self._prev_state)
        boxes, _, fps, _ = self._geometry(x, y, th, v, length, width, self._prev_density[bb])
        return boxes, fps, np.arange(k), np.arange(k, 2 * k), seen

    def _compact(self) -> IntArray:
        """Drop the events of finished episodes (the active ones keep their order); returns
        each old row's new row (−1 for a dropped one)."""
        c, size = self._events.col, self._events.size
        current = c["episode"][:size] == self.episode[c["world"][:size]]
        kept = np.flatnonzero(current)
        new_row = np.full(size, -1, dtype=np.int64)
        new_row[kept] = np.arange(kept.shape[0])
        self._events.keep(kept)
        self._act_row = new_row[self._act_row]
        return new_row


def _episode_metrics(
    r: dict[str, Any],
    counts: IntArray,
    dt_s: float,
    arrived: bool,
    yield_failures: int = 0,
    min_pet_s: float = float("inf"),
) -> EpisodeMetrics:
    """``EpisodeRecorder.finish``'s :class:`EpisodeMetrics` of one vehicle from its batched
    accumulators ``r`` (the recorder's state, ``peak_area`` [m²], ``collided``, ``offroad``),
    its ``counts`` (committed, suffered, headway intrusions), the step ``dt_s`` [s], and the
    yield failures and minimum PET [s] that ``RoadMetrics.finish`` adds."""
    n, n_diff = int(r["n"]), int(r["n_diff"])
    committed, suffered, headway = (int(c) for c in counts[:3])
    return EpisodeMetrics(
        avg_speed_mps=float(r["sum_speed"]) / n,
        avg_abs_accel_mps2=float(r["sum_abs_accel"]) / n_diff if n_diff else float("nan"),
        avg_abs_yaw_rate_radps=float(r["sum_abs_yaw"]) / n_diff if n_diff else float("nan"),
        min_thw_s=float(r["min_thw"]),
        row_violations=committed,
        row_violations_suffered=suffered,
        headway_intrusions=headway,
        peak_violation_area_m2=float(r["peak_area"]),
        lane_changes=int(r["lane_changes"]),
        min_ttc_s=float(r["min_ttc"]),
        collisions=int(bool(r["collided"])),
        offroad=int(bool(r["offroad"])),
        arrived=int(bool(arrived)),
        duration_s=n * dt_s,
        distance_m=float(r["distance"]),
        yield_failures=yield_failures,
        min_pet_s=min_pet_s,
        thw_below_1s_s=int(r["n_short_thw"]) * dt_s,
    )


def _row_rewards(
    b: IntArray,
    a: IntArray,
    n_agents: int,
    delta: FloatArray,
    age: FloatArray,
    w: RewardWeights,
    r_d: FloatArray,
) -> None:
    """r_d (eq. 12) of agents ``a`` of worlds ``b`` from their overlaps (rows in the
    per-world order) into ``r_d`` ``(B, A)``, as ``row_reward`` on each agent's rows:
    ``−ω_d · np.sum(terms)``; ``delta`` [m²], ``age`` [s].

    ``np.sum`` of one term is the term and of two their sum, so agents with one or two
    overlaps (nearly all) are summed here at once; three or more go through
    ``row_reward`` itself (NumPy's pairwise summation rounds differently from a running
    sum there).
    """
    terms = delta * (1.0 + np.exp(-w.beta_per_s * age))
    key = b * n_agents + a
    order = np.argsort(key, kind="stable")
    key, terms = key[order], terms[order]
    first = np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1])))
    size = np.diff(np.append(first, key.shape[0]))
    total = terms[first].copy()
    two = size == 2
    total[two] = total[two] + terms[first[two] + 1]
    values = -w.row * total
    for g in np.flatnonzero(size > 2).tolist():
        rows = order[first[g] : first[g] + size[g]]
        values[g] = row_reward(delta[rows], age[rows], w)
    r_d.reshape(-1)[key[first]] = values


class BatchedRowLayer(_EventLayer):
    """The A_ROW metrics of every world of a :class:`BatchedWorld` (module docstring).

    Call :meth:`reset_world` after a world is spawned, then :meth:`update` once for the
    spawned worlds (time 0) and once per step for every world with live agents, and
    :meth:`finish` for the agents whose episode ends.

    Args:
        world: the batched world (highway).
    """

    def __init__(self, world: BatchedWorld) -> None:
        self.world = world
        cfg = world.config
        b_count, n = world.state.shape
        super().__init__(b_count, n, cfg.arow)
        a = cfg.n_agents
        self.config = cfg
        self.road_km = cfg.road_length_m / 1000.0
        self.live = np.zeros((b_count, a), dtype=bool)
        """Agents whose episode is running."""
        self.counts = np.zeros((b_count, a, 3), dtype=np.int64)
        """Committed violations, suffered ones and headway intrusions of each agent."""
        self._acc: dict[str, NDArray[Any]] = {
            name: np.full(b_count * a, init, dtype=dtype)
            for name, (dtype, init) in _RECORDER_STATE.items()
        }
        """The batched recorder's accumulators of every agent (slot ``b · A + a``)."""
        self._flags = {name: np.zeros((b_count, a)) for name in ("collided", "offroad")}
        self._peak_area = np.zeros((b_count, a))
        """The largest overlap area of each agent's committed violations [m²]."""
        self._agent_of = np.full((b_count, n), -1, dtype=np.int64)

    # ------------------------------------------------------------------ lifecycle
    def reset_world(self, b: int) -> None:
        """Start world ``b``'s episode: forget its events, previous step and accumulators."""
        self._forget_world(b)
        self.live[b] = True
        self.counts[b] = 0
        a = self.config.n_agents
        for name, (_, init) in _RECORDER_STATE.items():
            self._acc[name][b * a : (b + 1) * a] = init
        for flag in self._flags.values():
            flag[b] = 0.0
        self._peak_area[b] = 0.0
        self._agent_of[b] = -1
        self._agent_of[b, self.world.agent_slots[b]] = np.arange(self.config.n_agents)
        if self._events.size > self.compact_events:
            self._compact()

    def update(
        self,
        worlds: NDArray[np.bool_],
        t_s: FloatArray,
        gap_m: FloatArray,
        lead_speed_mps: FloatArray,
        offroad: NDArray[np.bool_],
    ) -> dict[str, Any]:
        """One step of the worlds ``worlds`` (the others are left as they are).

        Args:
            worlds: ``(B,)`` the worlds to advance.
            t_s: ``(B,)`` each world's time since its reset [s].
            gap_m: ``(B, N)`` bumper gap of every slot to its same-lane leader [m] (inf
                without), as ``lane_leaders``.
            lead_speed_mps: ``(B, N)`` the leader's speed [m/s] (0 without).
            offroad: ``(B, A)`` whether each agent is off the road now.

        Returns:
            ``(B, A)`` arrays of the live agents of ``worlds`` (zeros elsewhere): ``r_d``,
            ``counts`` ``(B, A, 3)``, ``arow_box`` ``(B, A, 4, 2)`` float32 and
            ``arow_length_m``.
        """
        s = self.world.state
        b_count, n = s.shape
        cfg = self.config
        alive = s.alive & worlds[:, None]
        flat = np.flatnonzero(alive.ravel())
        b_of, slot = flat // n, flat % n
        ids = s.ids.ravel()[flat]
        if ids.size and int(ids.max()) >= _ID_LIMIT:
            raise OverflowError(f"metrics ids must stay below {_ID_LIMIT} per episode")
        per_world = np.bincount(b_of, minlength=b_count)
        density = per_world / self.road_km  # n / (road_length_m / 1000) of each world
        rows = flat.shape[0]
        state = (
            s.x.ravel()[flat],
            s.y.ravel()[flat],
            s.heading.ravel()[flat],
            s.speed.ravel()[flat],
            np.full(rows, LENGTH_M),
            np.full(rows, WIDTH_M),
        )
        boxes, box_bounds, fps, fp_bounds = self._geometry(*state, density[b_of])
        starts = np.concatenate(([0], np.cumsum(per_world[worlds])))
        ia, ib, area, depth = self._pairs(starts, b_of, ids, boxes, box_bounds, fps, fp_bounds)
        r_d = np.zeros((b_count, cfg.n_agents))
        self._advance(worlds, t_s, b_of, slot, ids, boxes, fps, ia, ib, area, depth, r_d)
        self._record(worlds, t_s, gap_m, lead_speed_mps, offroad)
        self._keep_previous(worlds, b_of, slot, ids, state, density)

        row_of = np.full(b_count * n, -1, dtype=np.int64)
        row_of[flat] = np.arange(rows)
        bw = np.arange(b_count)[:, None]
        agent_rows = row_of.reshape(b_count, n)[bw, self.world.agent_slots]
        shown = (agent_rows >= 0) & self.live & worlds[:, None]
        k = np.where(shown, agent_rows, 0)
        arow_box = np.where(shown[..., None, None], boxes.corners[k] if rows else 0.0, 0.0).astype(
            np.float32
        )
        arow_length = np.where(shown, boxes.length_m[k] if rows else 0.0, 0.0)
        return {
            "r_d": r_d,
            "counts": np.where(shown[..., None], self.counts, 0),
            "arow_box": arow_box,
            "arow_length_m": arow_length,
        }

    def finish(self, b: int, a: int, arrived: bool) -> EpisodeMetrics:
        """Close agent ``a`` of world ``b``: its :class:`EpisodeMetrics` (as
        ``RoadMetrics.finish``: no yield failures and no PET on the highway)."""
        self.live[b, a] = False
        r = {name: arr[b * self.config.n_agents + a] for name, arr in self._acc.items()}
        r.update(peak_area=self._peak_area[b, a], **{k: f[b, a] for k, f in self._flags.items()})
        return _episode_metrics(r, self.counts[b, a], self.config.dt_s, arrived)

    # ------------------------------------------------------------------ internals
    def _advance(
        self,
        worlds: NDArray[np.bool_],
        t_s: FloatArray,
        b_of: IntArray,
        slot: IntArray,
        ids: IntArray,
        boxes: ArowBoxes,
        fps: FloatArray,
        ia: IntArray,
        ib: IntArray,
        area: FloatArray,
        depth: FloatArray,
        r_d: FloatArray,
    ) -> None:
        """``ViolationTracker._advance`` of every world (:meth:`_advance_events`), the agents'
        counts, and r_d of the agents responsible for this step's overlaps."""
        adv = self._advance_events(worlds, t_s, b_of, slot, ids, boxes, fps, ia, ib, area, depth)
        if adv is None:
            return
        pw, ia, ib = adv.pw, adv.ia, adv.ib
        new = adv.new
        if new.size:
            nw, headway = pw[new], adv.headway_new
            owner_agent = self._agent_of[nw, slot[ia[new]]]
            intruder_agent = self._agent_of[nw, slot[ib[new]]]
            for column, agent, where in (
                (0, intruder_agent, ~headway),  # committed
                (1, owner_agent, ~headway),  # suffered
                (2, owner_agent, headway),  # headway intrusions
            ):
                hit = where & (agent >= 0)
                np.add.at(self.counts[:, :, column], (nw[hit], agent[hit]), 1)
        headway_rows, area = adv.headway_rows, adv.area

        # the committed violations' peak area (EpisodeRecorder._count_events)
        intruder_agent = self._agent_of[pw, slot[ib]]
        hit = ~headway_rows & (intruder_agent >= 0)
        if hit.any():
            np.maximum.at(self._peak_area, (pw[hit], intruder_agent[hit]), area[hit])
        # r_d of each agent from its own overlaps, in the per-world order
        responsible = np.where(headway_rows, self._agent_of[pw, slot[ia]], intruder_agent)
        charged = np.flatnonzero(responsible >= 0)
        if charged.size:
            _row_rewards(
                pw[charged],
                responsible[charged],
                self.config.n_agents,
                adv.delta[charged],
                adv.age[charged],
                self.config.reward,
                r_d,
            )

    def _record(
        self,
        worlds: NDArray[np.bool_],
        t_s: FloatArray,
        gap_m: FloatArray,
        lead_speed_mps: FloatArray,
        offroad: NDArray[np.bool_],
    ) -> None:
        """``EpisodeRecorder.update`` of every live agent of ``worlds``: one sample each."""
        s = self.world.state
        bw, aw = np.nonzero(self.live & worlds[:, None])
        if bw.size == 0:
            return
        k = self.world.agent_slots[bw, aw]
        g = gap_m[bw, k]
        record_samples(
            t_s[bw],
            np.arange(bw.shape[0] + 1),  # one frame per sample: each world has its own time
            bw * self.config.n_agents + aw,
            s.x[bw, k],
            s.y[bw, k],
            s.speed[bw, k],
            s.heading[bw, k],
            s.lane[bw, k],
            g,
            lead_speed_mps[bw, k],
            0,
            _MAX_GAP_STEPS * self.config.dt_s,
            SHORT_THW_S,
            *(self._acc[name] for name in _KERNEL_STATE),
        )
        flags = self._flags
        flags["collided"][bw, aw] = np.maximum(flags["collided"][bw, aw], s.crashed[bw, k])
        flags["offroad"][bw, aw] = np.maximum(flags["offroad"][bw, aw], offroad[bw, aw])


__all__ = ["BatchedRowLayer"]
