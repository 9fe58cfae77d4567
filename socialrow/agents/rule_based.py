"""Rule-based agents: IDM car-following with MOBIL lane changes, emitting the hierarchical action.

Both agents read only their observation (Table I rows, see :mod:`socialrow.envs.observation`)
and the live ``info`` (lane index, the road's lane count and lane width, whether a lane change
is in progress). They use highway-env's ``IDMVehicle`` formulas and defaults (IDM: a = 3 m/s²,
b = 5 m/s², δ = 4, d₀ = 10 m centre to centre, T = 1.5 s; MOBIL: gain threshold 0.2 m/s², safe
braking 2 m/s², a decision every 1 s); written against the observation rather than
highway-env's vehicle objects because an agent sees the world only through its observation.

* ``idm`` — polite (MOBIL politeness 0.5): weighs the braking it imposes on others.
* ``aggressive`` — short headway (T = 0.6 s, d₀ = 7 m), politeness 0, accepts any gain and
  any braking it imposes, decides every 0.5 s: it cuts in.

On the conflict scenarios (``info["scenario_index"] > 0``: merge, intersection, roundabout,
town) the road is not one straight frame, so both follow the leader along their route
(``info["leader_distance_m"]``, ``info["leader_speed_mps"]``: the env's lane-graph leader,
across lane boundaries) instead of the observation's rows, consider MOBIL lane changes only on
straight lanes, and steer along their route as highway-env's ``ControlledVehicle`` does. ``idm``
yields as highway-env's ``RegulatedRoad`` makes its vehicles yield: while the road's rules make
it yield (``info["must_yield"]``: a conflicting vehicle with priority within 3 s) its desired
speed is 0, so it brakes to a stop before the conflict. ``aggressive`` does not yield.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from highway_env.road.lane import StraightLane
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.agents.base import Action, make_action

LENGTH_M = 5.0
"""Assumed length of observed vehicles [m] (highway-env's ``Vehicle.LENGTH``)."""


@dataclass(frozen=True)
class IDMParameters:
    """IDM + MOBIL parameters (units in brackets)."""

    comfort_acc_mps2: float = IDMVehicle.COMFORT_ACC_MAX
    """IDM maximum acceleration a [m/s²]."""
    comfort_dec_mps2: float = -IDMVehicle.COMFORT_ACC_MIN
    """IDM comfortable deceleration b [m/s²]."""
    delta: float = IDMVehicle.DELTA
    """IDM free-road exponent δ."""
    distance_wanted_m: float = IDMVehicle.DISTANCE_WANTED
    """IDM jam distance d₀, centre to centre [m]."""
    time_wanted_s: float = IDMVehicle.TIME_WANTED
    """IDM desired time gap T [s]."""
    politeness: float = 0.5
    """MOBIL politeness p in [0, 1]."""
    min_gain_mps2: float = IDMVehicle.LANE_CHANGE_MIN_ACC_GAIN
    """MOBIL acceleration-gain threshold [m/s²]."""
    max_braking_imposed_mps2: float = IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED
    """MOBIL safety criterion: the new follower must not brake harder than this [m/s²]."""
    decision_period_s: float = IDMVehicle.LANE_CHANGE_DELAY
    """Time between lane-change decisions [s]."""
    lane_width_m: float = float(StraightLane.DEFAULT_WIDTH)
    """Lane width, to tell which lane an observed vehicle is in, when the ``info`` carries none
    [m] (the env's ``info["lane_width_m"]`` is used whenever it is there)."""
    dt_s: float = 0.1
    """Decision step of the env [s]."""


class IDMAgent:
    """IDM longitudinal control plus MOBIL lane changes (polite by default)."""

    default_parameters = IDMParameters()
    yields = True
    """Whether it yields where the road's rules say so (``info["must_yield"]``)."""

    def __init__(
        self,
        desired_speed_mps: float | None = None,
        desired_speed_range_mps: tuple[float, float] = (10.0, 18.0),
        **parameters: Any,
    ) -> None:
        """
        Args:
            desired_speed_mps: IDM desired speed [m/s]; None draws one per episode from
                ``desired_speed_range_mps`` with the reset seed.
            desired_speed_range_mps: range of the drawn desired speed [m/s].
            **parameters: any :class:`IDMParameters` field.
        """
        self.params = replace(self.default_parameters, **parameters)
        self._fixed_speed = desired_speed_mps
        self._speed_range = desired_speed_range_mps
        self.desired_speed_mps = desired_speed_mps or float(np.mean(desired_speed_range_mps))
        self._timer = 0.0

    def reset(self, seed: int | None = None) -> None:
        rng = np.random.default_rng(seed)
        if self._fixed_speed is None:
            self.desired_speed_mps = float(rng.uniform(*self._speed_range))
        self._timer = float(rng.uniform(0.0, self.params.decision_period_s))

    # --------------------------------------------------------------- IDM on observed rows
    def _idm(self, v: float, v0: float, gap_dist: float | None, v_front: float | None) -> float:
        """IDM acceleration for speed v [m/s], desired speed v0, centre distance to the leader."""
        p = self.params
        acc = p.comfort_acc_mps2 * (1.0 - (max(v, 0.0) / max(v0, 1e-3)) ** p.delta)
        if gap_dist is not None and v_front is not None:
            dv = v - v_front
            d_star = (
                p.distance_wanted_m
                + v * p.time_wanted_s
                + v * dv / (2.0 * np.sqrt(p.comfort_acc_mps2 * p.comfort_dec_mps2))
            )
            acc -= p.comfort_acc_mps2 * (d_star / max(gap_dist, 1e-3)) ** 2
        return float(acc)

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        if int(info.get("scenario_index", 0)) > 0:
            return self._act_on_route(np.asarray(observation, dtype=np.float64), info)
        p = self.params
        obs = np.asarray(observation, dtype=np.float64)
        ego_y, ego_v = obs[0, 2], obs[0, 3]
        rows = obs[1:][obs[1:, 0] > 0.5]
        lane_width_m = float(info.get("lane_width_m", p.lane_width_m))
        lane = int(info.get("lane_index", round(ego_y / lane_width_m)))
        lanes_count = int(info.get("lanes_count", lane + 1))
        # lane of each observed vehicle from its absolute lateral position
        other_lane = np.rint((ego_y + rows[:, 2]) / lane_width_m).astype(int)
        dx, vx = rows[:, 1], rows[:, 3]

        def neighbours(lane_id: int) -> tuple[int | None, int | None]:
            in_lane = np.flatnonzero(other_lane == lane_id)
            ahead = in_lane[dx[in_lane] >= 0]
            behind = in_lane[dx[in_lane] < 0]
            front = int(ahead[np.argmin(dx[ahead])]) if len(ahead) else None
            rear = int(behind[np.argmax(dx[behind])]) if len(behind) else None
            return front, rear

        front, rear = neighbours(lane)
        accel = self._idm(
            ego_v,
            self.desired_speed_mps,
            dx[front] if front is not None else None,
            vx[front] if front is not None else None,
        )
        maneuver = 1
        self._timer += p.dt_s
        changing = bool(info.get("target_lane_index", lane) != lane)
        if not changing and self._timer >= p.decision_period_s and abs(ego_v) >= 1.0:
            self._timer = 0.0
            best_gain = -np.inf
            for direction, target in ((0, lane - 1), (2, lane + 1)):
                if not 0 <= target < lanes_count:
                    continue
                gain = self._mobil(ego_v, dx, vx, front, rear, neighbours(target))
                if gain is not None and gain >= p.min_gain_mps2 and gain > best_gain:
                    best_gain, maneuver = gain, direction
        if changing:
            # while changing, also respect the leader in the target lane (as highway-env does)
            t_front, _ = neighbours(int(info["target_lane_index"]))
            if t_front is not None:
                accel = min(
                    accel, self._idm(ego_v, self.desired_speed_mps, dx[t_front], vx[t_front])
                )
        return make_action(maneuver, 0.0, float(np.clip(accel, -5.0, 5.0)))

    def _act_on_route(self, obs: np.ndarray, info: dict[str, Any]) -> Action:
        """The conflict scenarios' driving (module docstring): IDM behind the route's leader,
        a stop while yielding, MOBIL on straight lanes only."""
        ego_v = float(info.get("speed_mps", obs[0, 3] if obs.size else 0.0))
        distance = float(info.get("leader_distance_m", np.inf))
        leader = np.isfinite(distance)
        desired = 0.0 if (self.yields and bool(info.get("must_yield", False))) else None
        accel = self._idm(
            ego_v,
            self.desired_speed_mps if desired is None else 1e-3,
            distance if leader else None,
            float(info.get("leader_speed_mps", 0.0)) if leader else None,
        )
        if bool(info.get("lane_straight", False)) and int(info.get("lanes_count", 1)) > 1:
            lane_action = self._highway_maneuver(obs, info)
        else:
            lane_action = 1
        return make_action(lane_action, 0.0, float(np.clip(accel, -5.0, 5.0)))

    def _highway_maneuver(self, obs: np.ndarray, info: dict[str, Any]) -> int:
        """The maneuver the straight-road logic of :meth:`act` would pick (MOBIL)."""
        highway_info = {**info, "scenario_index": 0}
        action = self.act(obs, highway_info)
        return int(np.asarray(action["maneuver"]).reshape(()))

    def _mobil(
        self,
        ego_v: float,
        dx: np.ndarray,
        vx: np.ndarray,
        old_front: int | None,
        old_rear: int | None,
        new: tuple[int | None, int | None],
    ) -> float | None:
        """MOBIL incentive of a change into a lane with neighbours ``new``; None if unsafe."""
        p = self.params
        new_front, new_rear = new

        def acc_of(idx: int | None, front_dist: float | None, front_v: float | None) -> float:
            if idx is None:
                return 0.0
            v = vx[idx]
            return self._idm(v, max(v, 1e-3), front_dist, front_v)

        # the new follower, before and after the change
        if new_rear is not None:
            if dx[new_rear] > -LENGTH_M:  # side by side: no room
                return None
            nf_a = acc_of(
                new_rear,
                dx[new_front] - dx[new_rear] if new_front is not None else None,
                vx[new_front] if new_front is not None else None,
            )
            nf_pred = acc_of(new_rear, -dx[new_rear], ego_v)
            if nf_pred < -p.max_braking_imposed_mps2:
                return None
        else:
            nf_a = nf_pred = 0.0
        if new_front is not None and dx[new_front] < LENGTH_M:
            return None
        self_pred = self._idm(
            ego_v,
            self.desired_speed_mps,
            dx[new_front] if new_front is not None else None,
            vx[new_front] if new_front is not None else None,
        )
        self_now = self._idm(
            ego_v,
            self.desired_speed_mps,
            dx[old_front] if old_front is not None else None,
            vx[old_front] if old_front is not None else None,
        )
        if old_rear is not None:
            of_a = acc_of(old_rear, -dx[old_rear], ego_v)
            of_pred = acc_of(
                old_rear,
                dx[old_front] - dx[old_rear] if old_front is not None else None,
                vx[old_front] if old_front is not None else None,
            )
        else:
            of_a = of_pred = 0.0
        return float(self_pred - self_now + p.politeness * (nf_pred - nf_a + of_pred - of_a))


class AggressiveAgent(IDMAgent):
    """Short headway, MOBIL politeness 0, no safety criterion: cuts in and tailgates; does not
    yield at conflicts."""

    yields = False

    default_parameters = IDMParameters(
        distance_wanted_m=7.0,
        time_wanted_s=0.6,
        politeness=0.0,
        min_gain_mps2=0.0,
        max_braking_imposed_mps2=float("inf"),
        decision_period_s=0.5,
    )

    def __init__(self, desired_speed_mps: float | None = 20.0, **kwargs: Any) -> None:
        super().__init__(desired_speed_mps=desired_speed_mps, **kwargs)
