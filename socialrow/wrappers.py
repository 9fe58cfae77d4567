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

import math
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.episode import PriorityRecord, RoadMetrics
from socialrow.envs.lane_graph import LaneGraph
from socialrow.metrics.arow import ArowConfig, local_density
from socialrow.metrics.priority import Attribution
from socialrow.metrics.rewards import RewardWeights
from socialrow.metrics.snapshot import Snapshot
from socialrow.metrics.violations import ViolationTracker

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
        self.episode_metrics: tuple[dict[str, Any], ...] = ()
        """The last finished episode's summaries, one per controlled vehicle."""
        self._network: RoadNetwork | None = None
        self._graph: LaneGraph | None = None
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
        return self._metrics.tracker

    @property
    def priority_records(self) -> list[PriorityRecord]:
        """Who had priority in each judged event of the episode (its rule too), in start
        order."""
        return self._metrics.priority_records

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
        """Fresh metrics (tracker, recorder, priorities, PET) for a new episode."""
        unwrapped: Any = self.env.unwrapped
        self._dt_s = 1.0 / float(unwrapped.config["policy_frequency"])
        self._vehicle_ids: dict[int, tuple[Vehicle, int]] = {}  # id(vehicle) -> (vehicle, id)
        road = getattr(unwrapped, "road", None)
        network = road.network if road is not None else None
        if network is not None and network is not self._network:
            self._network = network
            self._graph = LaneGraph(network, path_lanes=self.path_lanes)
        self._metrics = RoadMetrics(
            self.arow,
            self._dt_s,
            priorities=True,
            zones=self._graph.zones if self._graph is not None else None,
            attribution=self.attribution,
        )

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
        """One frame of every vehicle, fed to the metrics; the controlled vehicles' rows."""
        unwrapped: Any = self.env.unwrapped
        road = self._road
        if self._graph is None or self._graph.network is not road.network:
            self._start_episode()  # a road the wrapper has not seen yet
        assert self._graph is not None
        controlled = self._controlled()
        vehicles = list(road.vehicles)
        vehicles += [c for c in controlled if all(c is not v for v in vehicles)]
        ids = np.array([self._id(v) for v in vehicles], dtype=np.int64)
        frame = self._graph.frame(vehicles)
        t_s = float(unwrapped.time)
        snapshot = Snapshot(
            t_s, ids=ids, x=frame.x, y=frame.y, heading=frame.heading, speed=frame.speed,
            length=frame.length, width=frame.width, lane=frame.lane, s=frame.s,
        )  # fmt: skip
        density = (
            np.full(ids.shape[0], float(self.density_veh_km))
            if self.density_veh_km is not None
            else local_density(frame.x, frame.y, self.density_radius_m)
        )
        controlled_ids = [self._id(c) for c in controlled]
        out = self._metrics.observe(
            snapshot,
            frame,
            density,
            controlled_ids,
            crashed={self._id(c): bool(c.crashed) for c in controlled},
            offroad={self._id(c): not bool(c.on_road) for c in controlled},
        )
        rd = self._metrics.row_rewards(out["violations"], controlled_ids, self.weights)
        boxes = out["boxes"]
        assert boxes is not None
        committed, suffered, headway, failures = self._metrics.counts(np.array(controlled_ids))
        row_of = {vid: k for k, vid in enumerate(ids.tolist())}
        pet = self._metrics.pet
        rows = []
        for c, vid in enumerate(controlled_ids):
            k = row_of[vid]
            rows.append(
                {
                    "vehicle_id": vid,
                    "arow_box": boxes.corners[k].copy(),
                    "arow_length_m": float(boxes.length_m[k]),
                    "row_violations": int(committed[c]),
                    "row_violations_suffered": int(suffered[c]),
                    "headway_intrusions": int(headway[c]),
                    "yield_failures": int(failures[c]),
                    "thw_s": _finite_or_none(out["thw"][k]),
                    "ttc_s": _finite_or_none(out["ttc"][k]),
                    "pet_s": pet.last_pet(vid),
                    "min_pet_s": _finite_or_none(pet.min_pet(vid)),
                    "r_d": float(rd[c]),
                }
            )
        return tuple(rows)

    def _finish(self) -> tuple[dict[str, Any], ...]:
        """The episode summaries of the controlled vehicles."""
        unwrapped: Any = self.env.unwrapped
        controlled = self._controlled()
        has_arrived = getattr(unwrapped, "has_arrived", None)
        arrived = {
            self._id(c): bool(has_arrived(c)) if callable(has_arrived) else False
            for c in controlled
        }
        metrics = self._metrics.finish(arrived)
        return tuple(
            {"vehicle_id": self._id(c), **metrics[self._id(c)].as_dict()} for c in controlled
        )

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


def _finite_or_none(value: float) -> float | None:
    """``value`` as a float, ``None`` when it is inf (undefined)."""
    v = float(value)
    return v if math.isfinite(v) else None


__all__ = ["ROW_INFO_KEYS", "PriorityRecord", "RowCompliance"]
