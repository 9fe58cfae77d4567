"""The episode layer: observation, SCE reward, A_ROW tracking, recording, termination and infos.

Written once, against lane-graph coordinates (:class:`~socialrow.envs.lane_graph.LaneFrame`:
lane id across the road, ``s`` along the lane, the path of lanes ahead, the lane's priority),
and used by every scenario and by both engines: ``HighwayParallelEnv`` feeds it one frame of
highway-env's vehicles per step, the vectorized engine's ``WorldEpisode`` one frame of its
arrays. Per step, :meth:`Episode.observe` runs the metrics layer on the frame — the A_ROW
boxes and violation events (:class:`~socialrow.metrics.violations.ViolationTracker`), the rule
verdict of each event where the road defines priorities (:mod:`socialrow.metrics.priority`),
post-encroachment times where paths cross (:mod:`socialrow.metrics.pet`), THW and TTC to the
leader along the path, the :class:`~socialrow.metrics.recorder.EpisodeRecorder` — and
:meth:`Episode.outputs` turns it into the agents' observations (Table I), SCE rewards
(eq. 9–13), terminations and ``infos``.

Attribution (``ArowConfig.attribution``): ``geometric`` charges the vehicle that entered the
other's box (the paper); ``priority`` charges the vehicle without priority: an entry by a
vehicle that had priority into the box of one that had to yield is the yielding vehicle's
*yield failure*, not the intruder's violation. ``auto`` is ``priority`` where the road defines
priorities and ``geometric`` elsewhere; on a road without priorities both agree.

Where the road has priorities every violation event (and every headway intrusion between
crossing paths) is judged: its rule (:data:`socialrow.metrics.priority.RULES`) and who had
priority are kept in :attr:`RoadMetrics.priority_records`, and the vehicle without priority
gets a **yield failure** — an intruder that entered without priority (it also committed the
violation) or an owner that had to yield and was entered by the vehicle with priority (it
approached too fast; under the priority charge the entrant committed nothing). Yield failures
are counted under either charge; ``row_violations`` and r_d follow the chosen one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from socialrow.envs.episode_kernels import (
    agent_leader_columns,
    frame_kinematics,
    lane_leader_headways,
    leader_headway_columns,
    sce_terms,
)
from socialrow.envs.lane_graph import LaneFrame
from socialrow.envs.observation import build_observations
from socialrow.metrics.arow import ArowBoxes, ArowConfig
from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.headway import lane_leaders
from socialrow.metrics.map_kernels import frame_path_leaders
from socialrow.metrics.pet import ConflictZones, PetTracker, zone_gaps
from socialrow.metrics.priority import RULES, owner_has_priority, paths_cross, priority_rules
from socialrow.metrics.recorder import EpisodeMetrics, EpisodeRecorder
from socialrow.metrics.rewards import (
    RewardWeights,
    comfort_reward,
    row_reward,
    running_speed_reward,
    safety_reward,
    terminal_rewards,
)
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import StepViolations, ViolationTracker, _no_violations

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig

IntentionModel = Callable[[Snapshot], np.ndarray]
"""Maps a snapshot of N vehicles to (N, 3) probabilities of (left, keep, right)."""

TERM_NAMES = {"speed": "r_v", "comfort": "r_c", "safety": "r_s", "row": "r_d", "terminal": "r_t"}
"""Info keys of the SCE reward terms (paper eq. 9–13)."""

INFO_KEYS: tuple[str, ...] = (
    "arow_box",
    "arow_length_m",
    "row_violations",
    "row_violations_suffered",
    "headway_intrusions",
    "yield_failures",
    "thw_s",
    "ttc_s",
    "pet_s",
    "min_pet_s",
    "leader_distance_m",
    "leader_speed_mps",
    "must_yield",
    "lane_index",
    "target_lane_index",
    "lanes_count",
    "lane_width_m",
    "lane_straight",
    "scenario_index",
    "speed_mps",
    "progress_m",
    "crashed",
    "offroad",
    "arrived",
    "r_v",
    "r_c",
    "r_s",
    "r_d",
    "r_t",
)
"""Keys of every ``infos[agent]``, all numeric (see :meth:`Episode.outputs`)."""


@dataclass(frozen=True)
class PriorityRecord:
    """Who had priority in one event (started at ``start_s``): a violation, or a headway
    intrusion between crossing paths."""

    kind: str
    """The event's geometric kind, ``"violation"`` or ``"headway_intrusion"``."""
    owner_id: int
    """Vehicle j whose A_ROW was entered."""
    intruder_id: int
    """Vehicle i that entered it (charged with a violation under geometric attribution)."""
    start_s: float
    """Time of the event's first step [s]."""
    priority_id: int
    """The vehicle that had priority."""
    yield_failure_id: int
    """The vehicle without priority (charged under priority attribution)."""
    rule: str
    """The rule that decided it (:data:`socialrow.metrics.priority.RULES`)."""


@dataclass(frozen=True)
class AgentStatus:
    """What the engine knows of its live agents this step, ``(A,)`` arrays in agent order."""

    crashed: np.ndarray
    offroad: np.ndarray
    arrived: np.ndarray
    progress_m: FloatArray
    """Distance along the route since reset [m] (the ego row's x)."""
    lateral_m: FloatArray
    """Lateral position across the road [m] (the ego row's y)."""
    lane_index: IntArray
    target_lane_index: IntArray
    lanes_count: IntArray
    lane_width_m: FloatArray
    lane_straight: np.ndarray
    speed_mps: FloatArray
    must_yield: np.ndarray
    """Whether the road's rules make the agent yield now (highway-env ``RegulatedRoad``)."""


class RoadMetrics:
    """The metrics layer on lane-graph frames, for every vehicle on the road (module docstring).

    Shared by :class:`Episode` (socialrow's envs) and :class:`socialrow.wrappers.RowCompliance`
    (highway-env's own envs): A_ROW boxes and violation events, the rule verdict of each event
    where the road has priorities, yield failures, PET where paths cross, leaders along the
    path, and the :class:`EpisodeRecorder` of the tracked vehicles.

    Args:
        arow: how A_ROW boxes are built.
        dt_s: the step [s].
        priorities: whether to judge every event's priority (:mod:`socialrow.metrics.priority`).
        zones: the conflict zones of the road's lanes (PET); ``None`` or empty for none.
        attribution: ``"geometric"`` or ``"priority"`` (module docstring).
    """

    def __init__(
        self,
        arow: ArowConfig,
        dt_s: float,
        *,
        priorities: bool,
        zones: ConflictZones | None,
        attribution: str,
    ) -> None:
        if attribution not in ("geometric", "priority"):
            raise ValueError(f"attribution must be 'geometric' or 'priority', got {attribution!r}")
        self.arow = arow
        self.dt_s = float(dt_s)
        self.priorities = bool(priorities)
        self.zones = zones if zones is not None and zones.lanes.shape[0] else None
        self.attribution = attribution
        self.start()

    def start(self) -> None:
        """Forget everything: a new episode."""
        self.tracker = ViolationTracker(self.arow)
        self.recorder = EpisodeRecorder(self.dt_s)
        self.pet = PetTracker(self.zones.lanes.shape[0] if self.zones is not None else 0)
        self.priority_records: list[PriorityRecord] = []
        """Who had priority in each judged event, in start order."""
        self._prev_changing: dict[int, tuple[bool, int, tuple[str, str]]] = {}
        self._charged: dict[tuple[int, int], int] = {}  # active (owner, intruder) -> charged
        self._yield_failures: dict[int, int] = {}
        self._exempt: dict[int, int] = {}  # violations not committed under priority charge
        self._lane_keys: dict[int, tuple[tuple[str, str], int, int]] = {}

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
        """One step: the tracker, the priority verdicts, the leaders, the recorder and PET.

        Args:
            snapshot: the frame's vehicles as a :class:`Snapshot` (ids, time).
            frame: the same vehicles in lane-graph coordinates.
            density_veh_km: ρ of eq. (7) [veh/km], one value or one per vehicle.
            tracked: metrics ids whose episode is recorded.
            crashed: metrics id -> crashed (tracked vehicles).
            offroad: metrics id -> off the road (tracked vehicles).
            headways: also THW and TTC to the leaders (the recorder needs only the leaders).

        Returns:
            ``violations`` (this step's, under the chosen charge), ``boxes``, ``leader``,
            ``gap`` (bumper gap along the path [m]), and with ``headways`` ``thw`` and ``ttc``
            [s], all in frame order.
        """
        ids, speed = snapshot.ids, frame.speed
        violations: StepViolations = self.tracker.update_snapshot(snapshot, density_veh_km)
        if self.priorities:
            violations = self._judge_priority(violations, ids, frame)
        recorded = snapshot
        thw = ttc = None
        if frame.path_codes.shape[1] == 1 and headways:
            # a road of single-lane paths (the highway): leaders, THW and TTC in one compiled
            # pass, the same numbers as frame_leaders and leader_headways
            leader, gap, thw, ttc = lane_leader_headways(
                frame.path_codes[:, 0], frame.s, frame.length, speed
            )
        else:
            leader, gap = frame_leaders(frame)
        if frame.path_codes.shape[1] > 1:
            # a lane graph: only moves between lanes of one road are lane changes
            # (the snapshot's arrays are valid already: no second validation of them)
            recorded = Snapshot.trusted(
                snapshot.t_s, ids=snapshot.ids, x=snapshot.x, y=snapshot.y,
                heading=snapshot.heading, speed=snapshot.speed, length=snapshot.length,
                width=snapshot.width, lane=self._lane_change_keys(ids, frame), s=snapshot.s,
            )  # fmt: skip
        self.recorder.update(
            recorded, violations, tracked, crashed=crashed, offroad=offroad, leaders=(leader, gap)
        )
        if self.zones is not None:
            self._update_pet(snapshot.t_s, ids, frame)
        out = {"violations": violations, "boxes": self.tracker.boxes, "leader": leader, "gap": gap}
        if headways:
            if thw is None:
                thw, ttc = leader_headways(leader, gap, speed)
            out["thw"], out["ttc"] = thw, ttc
        return out

    def counts(self, ids: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """Committed violations (under the chosen charge), suffered ones, headway intrusions
        and yield failures so far of the vehicles ``ids``."""
        committed, suffered, headway = self.tracker.count_arrays(ids)
        if self.attribution == "priority" and self._exempt:
            committed = committed - np.array([self._exempt.get(int(v), 0) for v in ids])
        if self._yield_failures:
            failures = np.array([self._yield_failures.get(int(v), 0) for v in ids], dtype=np.int64)
        else:  # none judged yet (always, on the highway)
            failures = np.zeros(ids.shape[0], dtype=np.int64)
        return committed, suffered, headway, failures

    def finish(self, arrived: dict[int, bool]) -> dict[int, EpisodeMetrics]:
        """The :class:`EpisodeMetrics` of the vehicles in ``arrived`` (id -> arrived), with
        their yield failures, minimum PET and (priority charge) committed violations."""
        metrics = self.recorder.finish(arrived=arrived)
        out = {}
        for vid in arrived:
            m = metrics[vid]
            exempt = self._exempt.get(vid, 0) if self.attribution == "priority" else 0
            out[vid] = dataclasses.replace(
                m,
                row_violations=m.row_violations - exempt,
                yield_failures=self._yield_failures.get(vid, 0),
                min_pet_s=float(self.pet.min_pet(vid)),
            )
        return out

    def row_rewards(
        self, violations: StepViolations, ids: list[int], w: RewardWeights
    ) -> FloatArray:
        """r_d (eq. 12) of the vehicles ``ids`` from this step's violations."""
        r_d = np.zeros(len(ids))
        if len(violations):
            for i, vid in enumerate(ids):
                mask = violations.responsible_mask(vid)
                r_d[i] = row_reward(violations.delta_area_m2[mask], violations.age_s[mask], w)
        return r_d

    def _lane_change_keys(self, ids: IntArray, frame: LaneFrame) -> IntArray:
        """Per vehicle, the number of lane changes so far — a move to another lane id on the
        same road ``(from, to)``; following the route onto the next road (a turn, a ramp
        joining, entering a roundabout) is none — as the recorder's lane ids, so that it
        counts exactly those moves."""
        seen = self._lane_keys
        keys: list[int] = []
        # one dict lookup per vehicle, in row order (a repeated id sees its earlier row's
        # entry); the columns as Python scalars at once rather than one NumPy read per row
        for vid, road, lane in zip(ids.tolist(), frame.road, frame.lane.tolist(), strict=True):
            prev = seen.get(vid)
            key = 0 if prev is None else prev[2] + (prev[0] == road and prev[1] != lane)
            seen[vid] = (road, lane, key)
            keys.append(key)
        return np.array(keys, dtype=np.int64)

    def _judge_priority(
        self, step: StepViolations, ids: IntArray, frame: LaneFrame
    ) -> StepViolations:
        """Judge who had priority in each started violation (and headway intrusion between
        crossing paths); count yield failures; under the priority charge re-charge the step's
        rows of those events (for r_d)."""
        heading = frame.heading
        # changing at the previous step, or a lane change completed since, counts too
        changing = frame.changing.copy()
        # the columns as Python scalars at once (the same values as a NumPy read per row)
        id_list, lanes, now = ids.tolist(), frame.lane.tolist(), frame.changing.tolist()
        previous = self._prev_changing
        for k, (vid, road, lane) in enumerate(zip(id_list, frame.road, lanes, strict=True)):
            prev = previous.get(vid)
            if prev is not None and (prev[0] or (prev[2] == road and prev[1] != lane)):
                changing[k] = True
        self._prev_changing = {
            vid: (bool(c), int(lane), road)
            for vid, c, lane, road in zip(id_list, now, lanes, frame.road, strict=True)
        }
        for ev in step.ended:
            self._charged.pop((ev.owner_id, ev.intruder_id), None)
        row_of = {vid: k for k, vid in enumerate(id_list)}
        started = [
            ev
            for ev in step.started
            if ev.kind == "violation"
            or bool(
                paths_cross(heading[[row_of[ev.owner_id]]], heading[[row_of[ev.intruder_id]]])[0]
            )
        ]
        if started:
            j = np.array([row_of[ev.owner_id] for ev in started], dtype=np.int64)
            i = np.array([row_of[ev.intruder_id] for ev in started], dtype=np.int64)
            args = (
                frame.priority[j], frame.priority[i], changing[j], changing[i], heading[j],
                heading[i],
            )  # fmt: skip
            owner_first = owner_has_priority(*args)
            rules = priority_rules(*args)
            for ev, first, rule in zip(started, owner_first.tolist(), rules.tolist(), strict=True):
                holder, charged = (
                    (ev.owner_id, ev.intruder_id) if first else (ev.intruder_id, ev.owner_id)
                )
                self.priority_records.append(
                    PriorityRecord(
                        ev.kind, ev.owner_id, ev.intruder_id, ev.start_s, holder, charged,
                        RULES[rule],
                    )
                )  # fmt: skip
                self._yield_failures[charged] = self._yield_failures.get(charged, 0) + 1
                if ev.kind == "violation" and charged == ev.owner_id:
                    self._exempt[ev.intruder_id] = self._exempt.get(ev.intruder_id, 0) + 1
                self._charged[(ev.owner_id, ev.intruder_id)] = charged
        if self.attribution == "geometric" or len(step) == 0:
            return step
        responsible = step.responsible_id.copy()
        for r in range(len(step)):
            key = (int(step.owner_id[r]), int(step.intruder_id[r]))
            responsible[r] = self._charged.get(key, int(responsible[r]))
        return dataclasses.replace(step, responsible_id=responsible)

    def _update_pet(self, t_s: float, ids: IntArray, frame: LaneFrame) -> None:
        """Feed the PET tracker: zone gaps and which zone lane each vehicle's path takes."""
        zones = self.zones
        assert zones is not None
        entry, exit_ = zone_gaps(frame.x, frame.y, frame.heading, frame.length, zones.corners)
        side = zone_sides(frame.path_codes, frame.path_max_s, zones.lanes)
        self.pet.update(t_s, ids, entry, exit_, side)


@njit(cache=True)
def zone_sides(path_codes: IntArray, path_max_s: FloatArray, zone_lanes: IntArray) -> IntArray:
    """Which of each conflict zone's two lanes each vehicle will drive: ``(N, Z)`` 0 (lane
    ``a``), 1 (lane ``b``, not ``a``) or −1 (neither), from the lanes of its path it drives
    (``path_max_s`` inf; a lane diverging from the path has a finite limit [m] and counts as
    −1, as does padding) and ``zone_lanes`` ``(Z, 2)``.

    The NumPy formulation (``np.where(np.isinf(max_s), codes, -1)`` compared with each zone's
    lanes over an ``(N, W, Z)`` temporary) element by element: the same integer tests, without
    the temporaries (two ~10 µs broadcasts a step)."""
    rows, width = path_codes.shape
    zones = zone_lanes.shape[0]
    side = np.empty((rows, zones), np.int64)
    for r in range(rows):
        for z in range(zones):
            on_a = False
            on_b = False
            for j in range(width):
                driven = path_codes[r, j] if np.isinf(path_max_s[r, j]) else -1
                on_a = on_a or driven == zone_lanes[z, 0]
                on_b = on_b or driven == zone_lanes[z, 1]
            side[r, z] = 0 if on_a else (1 if on_b else -1)
    return side


class LeanRoadMetrics(RoadMetrics):
    """:class:`RoadMetrics` without the A_ROW layer (``vector_env(..., metrics=False)``): the
    leaders along each path and THW/TTC to them — what the observation's reward and infos need
    — but no A_ROW boxes (zero boxes), no violation events (r_d = 0, counts 0), no priority
    verdicts, no PET (inf) and no episode recorder (:meth:`finish` returns no metrics)."""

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
        """:meth:`RoadMetrics.observe`'s keys: no violations, zero boxes, the leaders and (with
        ``headways``) THW and TTC."""
        n = snapshot.ids.shape[0]
        leader, gap = frame_leaders(frame)
        zeros = np.zeros(n)
        boxes = ArowBoxes(np.zeros((n, 4, 2)), np.zeros((n, 2)), zeros, zeros, zeros, zeros)
        out = {"violations": _no_violations(snapshot.t_s), "boxes": boxes, "leader": leader}
        out["gap"] = gap
        if headways:
            out["thw"], out["ttc"] = leader_headways(leader, gap, frame.speed)
        return out

    def counts(self, ids: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """Zero counts: no violation is tracked and no priority judged (what
        :meth:`RoadMetrics.counts` reads off the untouched tracker, without its id search)."""
        n = np.shape(ids)[0]
        return (
            np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64),
            np.zeros(n, dtype=np.int64),
        )

    def finish(self, arrived: dict[int, bool]) -> dict[int, EpisodeMetrics]:
        """No episode metrics (nothing was recorded)."""
        return {}


def frame_leaders(frame: LaneFrame) -> tuple[IntArray, FloatArray]:
    """The leader of every vehicle of ``frame`` and the bumper gap to it along the path [m]:
    the same lane's on a road of single-lane paths (the highway), else along each vehicle's
    path on the lane graph — :func:`~socialrow.metrics.headway.path_leaders`, through its
    compiled equal (:func:`~socialrow.metrics.map_kernels.frame_path_leaders`, tested against
    it; no lane appears twice in a frame's path)."""
    codes = frame.path_codes
    if codes.shape[1] == 1:
        return lane_leaders(codes[:, 0], frame.s, frame.length, check=False)
    n = codes.shape[0]
    return frame_path_leaders(
        np.array([0, n], dtype=np.int64),
        np.where(codes[:, 0] >= 0, np.arange(n), -1),  # lane −1: no leader, leads nobody
        codes,
        frame.path_offsets,
        frame.path_max_s,
        frame.s,
        frame.length,
    )


def leader_headways(
    leader: IntArray, gap: FloatArray, speed: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """THW and TTC [s] of every vehicle to its leader (row ``leader``, -1 for none; bumper
    ``gap`` [m]; ``speed`` [m/s] of every vehicle): inf where there is none.

    :func:`~socialrow.metrics.headway.time_headway` and
    :func:`~socialrow.metrics.headway.time_to_collision` (with the leader's speed, inf without
    a leader) in one compiled pass (:func:`~.episode_kernels.leader_headway_columns`): the
    NumPy formulation was ~10 calls a step, mostly call overhead at a few dozen vehicles."""
    return leader_headway_columns(
        np.asarray(leader, dtype=np.int64),
        np.asarray(gap, dtype=np.float64),
        np.asarray(speed, dtype=np.float64),
    )


class Episode:
    """Episode state of one world's agents (module docstring).

    Args:
        config: the env's configuration.
        agent_names: ``vehicle_0 …``.
        priorities: whether the road defines priorities (judge every event's rule).
        zones: the conflict zones of the road's lanes (PET), or an empty set.
        scenario_index: the scenario's index in ``SCENARIOS`` (an ``infos`` key).
    """

    def __init__(
        self,
        config: EnvConfig,
        agent_names: list[str],
        *,
        priorities: bool = False,
        zones: ConflictZones | None = None,
        scenario_index: int = 0,
    ) -> None:
        self.config = config
        self.possible_agents = list(agent_names)
        self.priorities = bool(priorities)
        self.zones = zones
        self.scenario_index = int(scenario_index)
        mode = config.arow.attribution
        self.attribution = (
            ("priority" if self.priorities else "geometric") if mode == "auto" else mode
        )
        self.intention: IntentionModel | None = None
        self.agents: list[str] = []
        self.agent_id: dict[str, int] = {}
        self._agent_cache: tuple[tuple[str, ...], dict[str, int], IntArray, IntArray] | None
        self._agent_cache = None
        self.episode_metrics: dict[str, EpisodeMetrics] = {}
        self.last: dict[str, Any] = {}
        self.metrics = RoadMetrics(
            config.arow,
            config.dt_s,
            priorities=self.priorities,
            zones=zones,
            attribution=self.attribution,
        )

    @property
    def tracker(self) -> ViolationTracker:
        """The episode's violation tracker (every vehicle's events, NPCs included)."""
        return self.metrics.tracker

    @property
    def recorder(self) -> EpisodeRecorder:
        """The episode's recorder."""
        return self.metrics.recorder

    @property
    def pet(self) -> PetTracker:
        """The episode's PET tracker."""
        return self.metrics.pet

    @property
    def priority_records(self) -> list[PriorityRecord]:
        """Who had priority in each judged event of the episode, in start order."""
        return self.metrics.priority_records

    # ------------------------------------------------------------------ lifecycle
    def start(self, agent_ids: dict[str, int]) -> None:
        """A new episode of the agents with these metrics ids (``possible_agents`` order)."""
        self.agents = list(self.possible_agents)
        self.agent_id = dict(agent_ids)
        self._agent_cache = None
        self.steps = 0
        self.metrics.start()
        self._speed_weighted = np.zeros(len(self.possible_agents))
        self._prev_accel = np.zeros(len(self.possible_agents))
        self._prev_velocity: tuple[IntArray, FloatArray] = (np.zeros(0, np.int64), np.zeros((0, 2)))
        self.episode_metrics = {}

    def observe(
        self,
        t_s: float,
        ids: IntArray,
        frame: LaneFrame,
        density_veh_km: float,
        crashed: dict[int, bool],
        offroad: dict[int, bool],
        kinematics: bool = True,
    ) -> dict[str, Any]:
        """Run the metrics layer on one frame of the road's vehicles (after a reset or step).

        Args:
            t_s: time since reset [s].
            ids: ``(N,)`` metrics ids of the frame's vehicles.
            frame: the vehicles in lane-graph coordinates.
            density_veh_km: the live density ρ of eq. (7) [veh/km].
            crashed: metrics id -> crashed, of the live agents.
            offroad: metrics id -> off the road, of the live agents.
            kinematics: also the velocities, accelerations and row lookup the observation,
                the reward and the infos need; False when only the metrics layer is wanted
                (the vectorized engine's batched path computes those for all worlds).

        Returns:
            The step's state (snapshot, kinematics, violations, boxes, THW, TTC, …).
        """
        cfg = self.config
        n = ids.shape[0]
        heading, speed = frame.heading, frame.speed
        snapshot = Snapshot.trusted(  # arrays built by the engine: float64/int64, finite
            t_s,
            ids=ids,
            x=frame.x,
            y=frame.y,
            heading=heading,
            speed=speed,
            length=frame.length,
            width=frame.width,
            lane=frame.lane,
            s=frame.s,
        )
        tracked = [self.agent_id[a] for a in self.agents]
        if not kinematics:
            metrics = self.metrics.observe(
                snapshot, frame, density_veh_km, tracked, crashed, offroad, headways=False
            )
            self.last = {"snapshot": snapshot, **metrics}
            return self.last
        # velocities, accelerations from the previous step's velocity of the same id (0 for
        # new ids) and their component along the heading: one compiled pass (the NumPy
        # formulation was ~15 calls, mostly call overhead at a few dozen vehicles); cos and
        # sin stay NumPy's
        prev_ids, prev_velocity = self._prev_velocity
        position, velocity, acceleration, accel_long, by_id = frame_kinematics(
            ids, frame.x, frame.y, speed, np.cos(heading), np.sin(heading), prev_ids,
            prev_velocity, float(cfg.dt_s),
        )  # fmt: skip
        if by_id is None:  # repeated ids: NumPy's own order of them
            order = np.argsort(ids)
            by_id = (ids[order], velocity[order])
        self._prev_velocity = by_id
        metrics = self.metrics.observe(snapshot, frame, density_veh_km, tracked, crashed, offroad)
        self.last = {
            "snapshot": snapshot,
            "position": position,
            "velocity": velocity,
            "acceleration": acceleration,
            "accel_long": accel_long,
            "row_of": dict(zip(ids.tolist(), range(n), strict=True)),
            **metrics,
        }
        return self.last

    def counts(self, ids: IntArray) -> tuple[IntArray, IntArray, IntArray, IntArray]:
        """Committed violations (under the episode's charge), suffered ones, headway
        intrusions and yield failures so far of the vehicles ``ids``."""
        return self.metrics.counts(ids)

    def reward_terms(
        self, state: dict[str, Any], status: AgentStatus
    ) -> tuple[dict[str, FloatArray], FloatArray]:
        """The SCE terms (eq. 9–13) of the live agents, ``(A,)`` each, and their sum.

        With the very operations of :class:`~socialrow.metrics.rewards.SpeedTerm` and
        :func:`~socialrow.metrics.rewards.sce_reward`, for all agents at once.
        """
        w = self.config.reward
        idx = self._agent_index()
        rows = self._rows(state)
        accel = state["accel_long"][rows]
        speed, weighted = state["snapshot"].speed[rows], self._speed_weighted[idx]
        prev_accel, ttc = self._prev_accel[idx], state["ttc"][rows]
        r_d = self.row_rewards(state["violations"])
        # the five terms and their sum in one compiled pass (in NumPy, ~25 calls a step);
        # where comfort_reward or safety_reward would reject an operand (not ok), the NumPy
        # formulation runs instead and raises their error
        r_v, weighted, r_c, r_s, r_t, total, ok = sce_terms(
            speed, weighted, self.steps - 1, accel, prev_accel, ttc, r_d,
            np.asarray(status.arrived, dtype=np.bool_), np.asarray(status.crashed, dtype=np.bool_),
            np.asarray(status.offroad, dtype=np.bool_), float(self.config.dt_s),
            w.v_ref_mps, w.speed, w.comfort, w.safety, w.ttc_threshold_s,
            w.terminal * w.collision, w.terminal * w.offroad, w.terminal * w.arrived,
        )  # fmt: skip
        if not ok:  # the NumPy formulation, in its order: raises where it raised
            r_v, self._speed_weighted[idx] = running_speed_reward(
                speed, self._speed_weighted[idx], self.steps - 1, w
            )
            r_c = comfort_reward(accel, prev_accel, self.config.dt_s, w)
            r_s = safety_reward(ttc, w)
            r_t = terminal_rewards(status.arrived, status.crashed, status.offroad, w)
            total = 0 + r_v + r_c + r_s + r_d + r_t  # sum(parts.values()), sce_reward's order
        else:
            self._speed_weighted[idx] = weighted
        self._prev_accel[idx] = accel
        return {"r_v": r_v, "r_c": r_c, "r_s": r_s, "r_d": r_d, "r_t": r_t}, total

    def outputs(
        self, state: dict[str, Any], status: AgentStatus
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Observations, rewards, terminations, truncations and infos of a step (the
        PettingZoo ``step`` return), for the live agents of :meth:`observe`'s frame."""
        self.steps += 1
        terms, total = self.reward_terms(state, status)
        done = np.asarray(status.crashed | status.offroad | status.arrived, dtype=bool)
        infos = self.infos(state, status, terms)
        rewards, terminations, truncations = {}, {}, {}
        out_of_time = self.steps >= self.config.max_steps  # a property: read once a step
        for agent, reward, terminated in zip(
            self.agents, total.tolist(), done.tolist(), strict=True
        ):
            rewards[agent] = reward
            terminations[agent] = terminated
            truncations[agent] = out_of_time and not terminated
        observations = self.observations(state, status)
        return observations, rewards, terminations, truncations, infos

    def infos(
        self,
        state: dict[str, Any],
        status: AgentStatus,
        terms: dict[str, FloatArray] | None = None,
    ) -> dict[str, dict[str, Any]]:
        """``infos`` of the live agents (keys :data:`INFO_KEYS`; zero reward terms when
        ``terms`` is None, as after a reset)."""
        rows = self._rows(state)
        ids = self._agent_ids()
        committed, suffered, headway, failures = self.counts(ids)
        boxes = state["boxes"]
        snapshot = state["snapshot"]
        # the columns read at the agents' rows and their leaders' in one compiled pass
        box_length, thw, ttc, leader_distance, leader_speed = agent_leader_columns(
            rows, state["leader"], state["gap"], snapshot.length, snapshot.speed, state["thw"],
            state["ttc"], boxes.length_m,
        ).tolist()  # fmt: skip
        pet = self.pet
        if pet.measurements:
            pets = [(_inf_if_none(pet.last_pet(v)), pet.min_pet(v)) for v in ids.tolist()]
            last_pet, min_pet = [p[0] for p in pets], [float(p[1]) for p in pets]
        else:  # no crossing paths measured yet (always, on the highway)
            last_pet = min_pet = [float("inf")] * ids.shape[0]
        # one column per key, converted to Python scalars at once (.tolist()): the same
        # values and types as float()/int()/bool() per agent and key, without ~120 calls
        columns: dict[str, list[Any]] = {
            "arow_length_m": box_length,
            "row_violations": committed.tolist(),
            "row_violations_suffered": suffered.tolist(),
            "headway_intrusions": headway.tolist(),
            "yield_failures": failures.tolist(),
            "thw_s": thw,
            "ttc_s": ttc,
            "pet_s": last_pet,
            "min_pet_s": min_pet,
            "leader_distance_m": leader_distance,
            "leader_speed_mps": leader_speed,
            "must_yield": np.asarray(status.must_yield, dtype=bool).tolist(),
            "lane_index": np.asarray(status.lane_index, dtype=np.int64).tolist(),
            "target_lane_index": np.asarray(status.target_lane_index, dtype=np.int64).tolist(),
            "lanes_count": np.asarray(status.lanes_count, dtype=np.int64).tolist(),
            "lane_width_m": np.asarray(status.lane_width_m, dtype=np.float64).tolist(),
            "lane_straight": np.asarray(status.lane_straight, dtype=bool).tolist(),
            "scenario_index": [self.scenario_index] * ids.shape[0],
            "speed_mps": np.asarray(status.speed_mps, dtype=np.float64).tolist(),
            "progress_m": np.asarray(status.progress_m, dtype=np.float64).tolist(),
            "crashed": np.asarray(status.crashed, dtype=bool).tolist(),
            "offroad": np.asarray(status.offroad, dtype=bool).tolist(),
            "arrived": np.asarray(status.arrived, dtype=bool).tolist(),
        }
        for key in ("r_v", "r_c", "r_s", "r_d", "r_t"):
            term = terms[key] if terms is not None else np.zeros(ids.shape[0])
            columns[key] = np.asarray(term, np.float64).tolist()
        corners = boxes.corners[rows].astype(np.float32)
        keys = ("arow_box", *columns)
        # one row of values per agent (zip transposes the columns), then one dict per agent
        rows_of_values = zip(corners, *columns.values(), strict=True)
        return {
            agent: dict(zip(keys, values, strict=True))
            for agent, values in zip(self.agents, rows_of_values, strict=True)
        }

    def observations(self, state: dict[str, Any], status: AgentStatus) -> dict[str, np.ndarray]:
        """The Table I observation of every live agent."""
        cfg = self.config
        intention = self.intention(state["snapshot"]) if self.intention is not None else None
        obs = build_observations(
            self._rows(state),
            state["position"],
            state["velocity"],
            state["acceleration"],
            status.progress_m,
            intention,
            cfg.observed_vehicles,
            cfg.observation_range_m,
            ego_lateral_m=None if self.scenario_index == 0 else status.lateral_m,
        )
        return {a: obs[i] for i, a in enumerate(self.agents)}

    def finish(self, arrived: dict[str, bool]) -> list[str]:
        """Close the episodes of the agents in ``arrived`` (agent -> whether it arrived):
        their :class:`EpisodeMetrics` go to :attr:`episode_metrics`; they leave
        :attr:`agents`. Returns the finished agents."""
        if not arrived:
            return []
        metrics = self.metrics.finish({self.agent_id[a]: v for a, v in arrived.items()})
        for agent in arrived:
            if self.agent_id[agent] in metrics:  # a lean layer records none
                self.episode_metrics[agent] = metrics[self.agent_id[agent]]
        self.agents = [a for a in self.agents if a not in arrived]
        return list(arrived)

    def row_rewards(self, violations: StepViolations) -> FloatArray:
        """r_d (eq. 12) of every live agent from this step's violations (episode's charge)."""
        ids = self._agent_ids().tolist()
        return self.metrics.row_rewards(violations, ids, self.config.reward)

    # ------------------------------------------------------------------ internals
    def _agent_index(self) -> IntArray:
        """The live agents' indices in ``possible_agents``."""
        return self._agent_arrays()[0]

    def _agent_ids(self) -> IntArray:
        """The live agents' metrics ids."""
        return self._agent_arrays()[1]

    def _agent_arrays(self) -> tuple[IntArray, IntArray]:
        """``(index, ids)`` of the live agents, kept until the agents (or their ids) change:
        the reward and the infos ask for them every step."""
        agents = tuple(self.agents)
        hit = self._agent_cache
        if hit is None or hit[0] != agents or hit[1] is not self.agent_id:
            index = np.array([self.possible_agents.index(a) for a in agents], dtype=np.int64)
            ids = np.array([self.agent_id[a] for a in agents], dtype=np.int64)
            # read only: the callers index with them, and a write would corrupt the cache
            index.flags.writeable = ids.flags.writeable = False
            hit = self._agent_cache = (agents, self.agent_id, index, ids)
        return hit[2], hit[3]

    def _rows(self, state: dict[str, Any]) -> IntArray:
        """The frame rows of the live agents (kept in ``state`` for the agents it was built
        for: the reward, the infos and the observation of a step ask for the same rows)."""
        agents = tuple(self.agents)
        hit = state.get("_agent_rows")
        if hit is not None and hit[0] == agents:
            rows: IntArray = hit[1]
            return rows
        row_of = state["row_of"]
        rows = np.array([row_of[self.agent_id[a]] for a in agents], dtype=np.int64)
        state["_agent_rows"] = (agents, rows)
        return rows


def _inf_if_none(value: float | None) -> float:
    return float("inf") if value is None else float(value)


__all__ = [
    "INFO_KEYS",
    "TERM_NAMES",
    "AgentStatus",
    "Episode",
    "IntentionModel",
    "LeanRoadMetrics",
    "PriorityRecord",
    "RoadMetrics",
    "frame_leaders",
    "leader_headways",
    "zone_sides",
]
