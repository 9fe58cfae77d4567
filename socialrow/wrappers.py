"""A_ROW compliance for highway-env's own environments, as a gymnasium wrapper.

``RowCompliance(env)`` works on any environment whose ``env.unwrapped`` is a highway-env
``AbstractEnv`` (``highway-v0``, ``highway-fast-v0``, ``merge-v0``, ``intersection-v0``,
``roundabout-v0``, ``racetrack-v0``, their multi-agent configurations, subclasses). After
``reset`` and every ``step`` it takes one snapshot of all vehicles on ``env.unwrapped.road``
and feeds socialrow's metrics layer with it — the same :class:`ViolationTracker` and
:class:`EpisodeRecorder` as socialrow's own envs — and adds to ``info``:

* ``info["row"]``: a tuple with one dict per controlled vehicle
  (``env.unwrapped.controlled_vehicles`` order) with the keys :data:`ROW_INFO_KEYS`:
  its A_ROW box (``(4, 2)`` world corners [m]) and length [m], the violation events committed
  and suffered and the headway intrusions so far (geometric charge, the paper's), the yield
  failures so far (priority charge, :mod:`socialrow.metrics.priority`), THW and TTC [s] to the
  leader along its lane and the lanes its route takes next (THW ``None`` without a leader, TTC
  also while not closing in), the latest and smallest PET [s] with a vehicle whose path
  crosses its own (:mod:`socialrow.metrics.pet`: conflict zones where two lanes cross, not
  where they merge; ``None`` before any), and its r_d term (eq. 12) of this step;
* at the end of an episode (``terminated`` or ``truncated``) ``info["episode_metrics"]``: a
  tuple with one dict per controlled vehicle, the fields of
  :class:`~socialrow.metrics.recorder.EpisodeMetrics` plus ``yield_failures`` and
  ``min_pet_s`` (inf when never measured, like ``min_thw_s``).

With ``reward_weight > 0`` the wrapper adds ``reward_weight · r_d`` to the env's reward: the sum
over the controlled vehicles for a scalar reward, per vehicle for a tuple/list of rewards
(multi-agent). At ``reward_weight = 0`` the reward is passed on untouched. The wrapper never
changes observations, terminations or the env's random generators: it only reads the road.

Road coordinates: a vehicle's lane is highway-env's ``lane_index = (from, to, id)``; the metrics'
lane id is ``id`` (its position across the road, so that following a route onto the next road
is not a lane change) and ``s`` its longitudinal coordinate on that lane. Leaders are searched
along the vehicle's *path*: its lane, then up to ``path_lanes − 1`` next lanes, following its
``route`` where it has one, the only way on where there is one, else the path stops; on the
next road it keeps its lane id when that road has as many lanes, else takes the lane starting
nearest its current lane's end (highway-env's rule, without its random pick).

Example:
    >>> env = RowCompliance(gymnasium.make("highway-fast-v0"), reward_weight=0.1)
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(1)
    >>> info["row"][0]["row_violations"]
    0
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from socialrow.metrics.arow import ArowConfig, local_density
from socialrow.metrics.geometry import FloatArray, IntArray
from socialrow.metrics.headway import path_leaders, time_headway, time_to_collision
from socialrow.metrics.pet import ConflictZones, PetTracker, crossing_zones, zone_gaps
from socialrow.metrics.priority import Attribution, owner_has_priority, paths_cross
from socialrow.metrics.recorder import EpisodeRecorder
from socialrow.metrics.rewards import RewardWeights, row_rewards
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import StepViolations, ViolationTracker

ROW_INFO_KEYS: tuple[str, ...] = (
    "vehicle_id",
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
    "r_d",
)
"""Keys of each controlled vehicle's dict in ``info["row"]``."""

_SAMPLE_STEP_M = 1.0  # spacing of the centre-line samples of the conflict-zone search [m]


@dataclasses.dataclass(frozen=True)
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


class RowCompliance(gymnasium.Wrapper[Any, Any, Any, Any]):
    """Adds socialrow's A_ROW compliance metrics (and optionally r_d) to a highway-env env.

    Args:
        env: an env whose ``unwrapped`` is a highway-env ``AbstractEnv``.
        reward_weight: weight of r_d (eq. 12) added to the env's reward, >= 0; 0 leaves the
            reward untouched.
        attribution: who r_d charges for a violation: ``"geometric"`` (the intruder, the
            paper) or ``"priority"`` (the vehicle without priority). Both counts are reported.
        arow: how A_ROW boxes are built; ``ArowConfig()`` when omitted.
        weights: ω_d and β of r_d; ``RewardWeights()`` when omitted.
        density_veh_km: road density ρ of eq. (7) [vehicles/km]; ``None`` estimates it per
            vehicle from the vehicles within ``density_radius_m``
            (:func:`~socialrow.metrics.arow.local_density`).
        density_radius_m: radius of that estimate [m], > 0.
        path_lanes: lanes in a vehicle's path for the leader search (its own included), >= 1.

    Raises:
        TypeError: when ``env.unwrapped`` is not a highway-env ``AbstractEnv``.
        ValueError: on out-of-range parameters.
    """

    def __init__(
        self,
        env: gymnasium.Env[Any, Any],
        reward_weight: float = 0.0,
        attribution: Attribution = "geometric",
        *,
        arow: ArowConfig | None = None,
        weights: RewardWeights | None = None,
        density_veh_km: float | None = None,
        density_radius_m: float = 250.0,
        path_lanes: int = 3,
    ) -> None:
        if not isinstance(env.unwrapped, AbstractEnv):
            raise TypeError(
                f"RowCompliance needs a highway-env env (AbstractEnv), got "
                f"{type(env.unwrapped).__name__}"
            )
        if not (math.isfinite(reward_weight) and reward_weight >= 0):
            raise ValueError(f"reward_weight must be finite and >= 0, got {reward_weight}")
        if attribution not in ("geometric", "priority"):
            raise ValueError(f"attribution must be 'geometric' or 'priority', got {attribution!r}")
        if density_veh_km is not None and not (
            math.isfinite(density_veh_km) and density_veh_km >= 0
        ):
            raise ValueError(f"density_veh_km must be finite and >= 0, got {density_veh_km}")
        if not (math.isfinite(density_radius_m) and density_radius_m > 0):
            raise ValueError(f"density_radius_m must be finite and > 0, got {density_radius_m}")
        if path_lanes < 1:
            raise ValueError(f"path_lanes must be >= 1, got {path_lanes}")
        super().__init__(env)
        self.reward_weight = float(reward_weight)
        self.attribution: Attribution = attribution
        self.arow = arow if arow is not None else ArowConfig()
        self.weights = weights if weights is not None else RewardWeights()
        self.density_veh_km = density_veh_km
        self.density_radius_m = float(density_radius_m)
        self.path_lanes = int(path_lanes)
        self.priority_records: list[PriorityRecord] = []
        """Who had priority in each violation event of the episode, in start order."""
        self.episode_metrics: tuple[dict[str, Any], ...] = ()
        """The last finished episode's summaries, one per controlled vehicle."""
        self._network: RoadNetwork | None = None
        self._lanes: dict[LaneIndex, int] = {}  # lane index -> lane code
        self._zones = crossing_zones([], [])
        self._start_episode()

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Resets the env and the metrics; ``info["row"]`` describes the first step."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._start_episode()
        rows = self._observe()
        return obs, {**info, "row": rows}

    def step(self, action: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Steps the env, then the metrics; adds ``info["row"]`` (and ``episode_metrics``)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        rows = self._observe()
        out = {**info, "row": rows}
        if self.reward_weight > 0.0:
            reward = self._add_row_reward(reward, [r["r_d"] for r in rows])
        if bool(np.any(terminated)) or bool(np.any(truncated)):
            self.episode_metrics = self._finish()
            out["episode_metrics"] = self.episode_metrics
        return obs, reward, terminated, truncated, out

    @property
    def tracker(self) -> ViolationTracker:
        """The episode's violation tracker (every vehicle's counts and events, NPCs included)."""
        return self._tracker

    def vehicle_id(self, vehicle: Vehicle) -> int:
        """The metrics id of a vehicle object this episode (``info["row"][k]["vehicle_id"]``)."""
        return self._id(vehicle)

    def restart_metrics(self) -> tuple[dict[str, Any], ...]:
        """Starts the episode's metrics afresh from the road as it is now.

        For scenes set up by hand after ``reset`` (vehicles placed on ``env.unwrapped.road``):
        forgets what was recorded and reads the road as the episode's first step.

        Returns:
            The new ``info["row"]``.
        """
        self._start_episode()
        return self._observe()

    # ------------------------------------------------------------------ internals
    @property
    def _road(self) -> Road:
        road: Road = self.env.unwrapped.road  # type: ignore[attr-defined]
        return road

    def _start_episode(self) -> None:
        """Fresh tracker, recorder and PET state for a new episode."""
        unwrapped: Any = self.env.unwrapped
        self._dt_s = 1.0 / float(unwrapped.config["policy_frequency"])
        self._tracker = ViolationTracker(self.arow)
        self._recorder = EpisodeRecorder(self._dt_s)
        self._vehicle_ids: dict[int, tuple[Vehicle, int]] = {}  # id(vehicle) -> (vehicle, id)
        self._prev_state: dict[int, tuple[bool, int, tuple[str, str]]] = {}
        self._charged: dict[tuple[int, int], int] = {}  # active (owner, intruder) -> charged
        self._yield_failures: dict[int, int] = {}
        self.priority_records = []
        road = getattr(unwrapped, "road", None)
        network = road.network if road is not None else None
        if network is not None and network is not self._network:
            self._network = network
            self._lanes = {}
            lanes: list[AbstractLane] = []
            for _from, tos in network.graph.items():
                for _to, lane_list in tos.items():
                    for k, lane in enumerate(lane_list):
                        self._lanes[(_from, _to, k)] = len(lanes)
                        lanes.append(lane)
            self._zones = _conflict_zones(lanes)
        self._pet = PetTracker(self._zones.lanes.shape[0])

    def _id(self, vehicle: Vehicle) -> int:
        """A stable integer id per vehicle object for this episode (order of first sight)."""
        entry = self._vehicle_ids.get(id(vehicle))
        if entry is None or entry[0] is not vehicle:
            entry = (vehicle, len(self._vehicle_ids))
            self._vehicle_ids[id(vehicle)] = entry
        return entry[1]

    def _controlled(self) -> list[Vehicle]:
        unwrapped: Any = self.env.unwrapped
        return list(unwrapped.controlled_vehicles)

    def _observe(self) -> tuple[dict[str, Any], ...]:
        """One snapshot of every vehicle, fed to the metrics; the controlled vehicles' rows."""
        unwrapped: Any = self.env.unwrapped
        road = self._road
        network = road.network
        controlled = self._controlled()
        vehicles = list(road.vehicles)
        vehicles += [c for c in controlled if all(c is not v for v in vehicles)]
        n = len(vehicles)
        ids = np.array([self._id(v) for v in vehicles], dtype=np.int64)
        table = np.zeros((n, 9))
        lane_index: list[LaneIndex] = []
        changing = np.zeros(n, dtype=bool)
        path_codes = np.full((n, self.path_lanes), -1, dtype=np.int64)
        path_offsets = np.zeros((n, self.path_lanes))
        for k, v in enumerate(vehicles):
            index = v.lane_index
            lane = network.get_lane(index)
            s = float(lane.local_coordinates(v.position)[0])
            table[k] = (
                v.position[0], v.position[1], v.heading, v.speed, v.LENGTH, v.WIDTH,
                index[2], s, getattr(lane, "priority", 0),
            )  # fmt: skip
            lane_index.append(index)
            target = getattr(v, "target_lane_index", None)
            changing[k] = target is not None and target[:2] == index[:2] and target[2] != index[2]
            codes, offsets = self._path(v, index, lane)
            path_codes[k, : len(codes)] = codes
            path_offsets[k, : len(offsets)] = offsets
        x, y, heading, speed = table[:, 0], table[:, 1], table[:, 2], table[:, 3]
        length, width = table[:, 4], table[:, 5]
        lane_id, s_m = table[:, 6].astype(np.int64), table[:, 7]
        priority = table[:, 8].astype(np.int64)
        # changing at the previous step, or a lane change completed since, counts too
        changing_now = changing.copy()
        for k, vid in enumerate(ids.tolist()):
            prev = self._prev_state.get(vid)
            if prev is not None and (
                prev[0] or (prev[2] == lane_index[k][:2] and prev[1] != lane_id[k])
            ):
                changing[k] = True
        t_s = float(unwrapped.time)
        snapshot = Snapshot(
            t_s, ids=ids, x=x, y=y, heading=heading, speed=speed, length=length, width=width,
            lane=lane_id, s=s_m,
        )  # fmt: skip
        density = (
            np.full(n, float(self.density_veh_km))
            if self.density_veh_km is not None
            else local_density(x, y, self.density_radius_m)
        )
        step = self._tracker.update_snapshot(snapshot, density)
        step = self._judge_priority(step, ids, priority, changing, heading)
        own_code = path_codes[:, 0]
        leader, gap = path_leaders(path_codes, path_offsets, own_code, s_m, length)
        controlled_ids = [self._id(c) for c in controlled]
        self._recorder.update(
            snapshot,
            step,
            controlled_ids,
            crashed={self._id(c): bool(c.crashed) for c in controlled},
            offroad={self._id(c): not bool(c.on_road) for c in controlled},
            leaders=(leader, gap),
        )
        thw = time_headway(gap, speed)
        lead_speed = np.where(leader >= 0, speed[np.maximum(leader, 0)], 0.0)
        ttc = time_to_collision(gap, speed, lead_speed)
        self._update_pet(t_s, ids, x, y, heading, length, path_codes)
        rd = row_rewards(step, controlled_ids, self.weights)
        self._prev_state = {
            vid: (bool(changing_now[k]), int(lane_id[k]), lane_index[k][:2])
            for k, vid in enumerate(ids.tolist())
        }
        boxes = self._tracker.boxes
        assert boxes is not None
        committed, suffered, headway = self._tracker.count_arrays(controlled_ids)
        row_of = {vid: k for k, vid in enumerate(ids.tolist())}
        rows = []
        for c, vid in enumerate(controlled_ids):
            k = row_of[vid]
            min_pet = self._pet.min_pet(vid)
            rows.append(
                {
                    "vehicle_id": vid,
                    "arow_box": boxes.corners[k].copy(),
                    "arow_length_m": float(boxes.length_m[k]),
                    "row_violations": int(committed[c]),
                    "row_violations_suffered": int(suffered[c]),
                    "headway_intrusions": int(headway[c]),
                    "yield_failures": self._yield_failures.get(vid, 0),
                    "thw_s": _finite_or_none(thw[k]),
                    "ttc_s": _finite_or_none(ttc[k]),
                    "pet_s": self._pet.last_pet(vid),
                    "min_pet_s": _finite_or_none(min_pet),
                    "r_d": float(rd[c]),
                }
            )
        return tuple(rows)

    def _path(
        self, vehicle: Vehicle, index: LaneIndex, lane: AbstractLane
    ) -> tuple[list[int], list[float]]:
        """Lane codes of the vehicle's path and where each lane starts along it [m]."""
        network = self._road.network
        code = self._lanes.get(index)
        if code is None:  # a lane the network did not have at reset: no path
            return [-1], [0.0]
        codes, offsets = [code], [0.0]
        route: Sequence[LaneIndex] = getattr(vehicle, "route", None) or ()
        current, end = index, float(lane.length)
        while len(codes) < self.path_lanes:
            nxt = _next_lane(network, current, route)
            if nxt is None or nxt not in self._lanes:
                break
            codes.append(self._lanes[nxt])
            offsets.append(end)
            end += float(network.get_lane(nxt).length)
            current = nxt
        return codes, offsets

    def _judge_priority(
        self,
        step: StepViolations,
        ids: IntArray,
        priority: IntArray,
        changing: np.ndarray,
        heading: FloatArray,
    ) -> StepViolations:
        """Records who had priority in each started violation (and headway intrusion between
        crossing paths, :mod:`socialrow.metrics.priority`); charges yield failures; under
        priority attribution re-charges the step's rows of those events (for r_d)."""
        for ev in step.ended:
            self._charged.pop((ev.owner_id, ev.intruder_id), None)
        row_of = {vid: k for k, vid in enumerate(ids.tolist())}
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
            owner_first = owner_has_priority(
                priority[j], priority[i], changing[j], changing[i], heading[j], heading[i]
            )
            for ev, first in zip(started, owner_first.tolist(), strict=True):
                holder, charged = (
                    (ev.owner_id, ev.intruder_id) if first else (ev.intruder_id, ev.owner_id)
                )
                self.priority_records.append(
                    PriorityRecord(
                        ev.kind, ev.owner_id, ev.intruder_id, ev.start_s, holder, charged
                    )
                )
                self._yield_failures[charged] = self._yield_failures.get(charged, 0) + 1
                self._charged[(ev.owner_id, ev.intruder_id)] = charged
        if self.attribution == "geometric" or len(step) == 0:
            return step
        responsible = step.responsible_id.copy()
        for r in range(len(step)):
            key = (int(step.owner_id[r]), int(step.intruder_id[r]))
            responsible[r] = self._charged.get(key, int(responsible[r]))
        return dataclasses.replace(step, responsible_id=responsible)

    def _update_pet(
        self,
        t_s: float,
        ids: IntArray,
        x: FloatArray,
        y: FloatArray,
        heading: FloatArray,
        length: FloatArray,
        path_codes: IntArray,
    ) -> None:
        """Feeds the PET tracker: zone gaps and which zone lane each vehicle's path takes."""
        zones = self._zones
        z = zones.lanes.shape[0]
        if z == 0:
            return
        entry, exit_ = zone_gaps(x, y, heading, length, zones.corners)
        on_a = (path_codes[:, :, None] == zones.lanes[None, None, :, 0]).any(axis=1)
        on_b = (path_codes[:, :, None] == zones.lanes[None, None, :, 1]).any(axis=1)
        side = np.where(on_a, 0, np.where(on_b, 1, -1))
        self._pet.update(t_s, ids, entry, exit_, side)

    def _finish(self) -> tuple[dict[str, Any], ...]:
        """The episode summaries of the controlled vehicles."""
        unwrapped: Any = self.env.unwrapped
        controlled = self._controlled()
        has_arrived = getattr(unwrapped, "has_arrived", None)
        arrived = {
            self._id(c): bool(has_arrived(c)) if callable(has_arrived) else False
            for c in controlled
        }
        metrics = self._recorder.finish(arrived=arrived)
        out = []
        for c in controlled:
            vid = self._id(c)
            row: dict[str, Any] = {"vehicle_id": vid, **metrics[vid].as_dict()}
            row["yield_failures"] = self._yield_failures.get(vid, 0)
            row["min_pet_s"] = self._pet.min_pet(vid)
            out.append(row)
        return tuple(out)

    def _add_row_reward(self, reward: Any, rd: list[float]) -> Any:
        """The env's reward plus ``reward_weight · r_d``: summed for a scalar, per vehicle for
        a tuple/list/array."""
        w = self.reward_weight
        if isinstance(reward, tuple | list):
            return type(reward)(float(r) + w * d for r, d in zip(reward, rd, strict=True))
        if isinstance(reward, np.ndarray) and reward.ndim == 1:
            return reward + w * np.asarray(rd)
        scalar: SupportsFloat = reward
        return float(scalar) + w * float(sum(rd))


def _next_lane(
    network: RoadNetwork, current: LaneIndex, route: Sequence[LaneIndex]
) -> LaneIndex | None:
    """The lane a vehicle drives after ``current`` (module docstring), ``None`` if unknown.

    Unlike ``RoadNetwork.next_lane`` it neither pops the route nor draws a random road.
    """
    _from, _to, _id = current
    successors = network.graph.get(_to, {})
    next_to: str | None = None
    next_id: int | None = None
    for step in route:
        if step[0] == _to and step[:2] != current[:2]:
            next_to, next_id = step[1], step[2]
            break
    if next_to is None:
        if len(successors) != 1:
            return None
        next_to = next(iter(successors))
    lanes = successors.get(next_to)
    if not lanes:
        return None
    if next_id is not None and 0 <= next_id < len(lanes):
        return (_to, next_to, next_id)
    if len(lanes) == len(network.graph[_from][_to]):
        return (_to, next_to, _id)
    here = network.get_lane(current)
    end = here.position(here.length, 0.0)
    nearest = min(
        range(len(lanes)), key=lambda k: float(np.hypot(*(lanes[k].position(0.0, 0.0) - end)))
    )
    return (_to, next_to, nearest)


def _conflict_zones(lanes: Sequence[AbstractLane]) -> ConflictZones:
    """The conflict zones of a highway-env lane list (rows of ``lanes`` index the zones)."""
    lines = []
    widths = []
    for lane in lanes:
        straight = isinstance(lane, StraightLane)
        count = 2 if straight else max(2, math.ceil(float(lane.length) / _SAMPLE_STEP_M) + 1)
        s = np.linspace(0.0, float(lane.length), count)
        lines.append(np.array([lane.position(float(v), 0.0) for v in s]))
        widths.append(float(lane.width_at(0.0)))
    return crossing_zones(lines, widths)


def _finite_or_none(value: float) -> float | None:
    """``value`` as a float, ``None`` when it is inf (undefined)."""
    v = float(value)
    return v if math.isfinite(v) else None


__all__ = ["ROW_INFO_KEYS", "PriorityRecord", "RowCompliance"]
