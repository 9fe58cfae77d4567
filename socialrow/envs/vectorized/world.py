"""B highway worlds stepping at once: highway-env's ``Road.act(); Road.step(dt)`` on arrays.

:class:`BatchedWorld` holds a :class:`~socialrow.envs.vectorized.state.WorldState` of B worlds
and advances all of them by one step of ``dt_s``:

1. **act** (``Road.act``): every alive NPC runs ``IDMVehicle.act`` — the MOBIL abort rule while
   a lane change is in progress, else a MOBIL decision for both side lanes once its timer
   exceeds ``LANE_CHANGE_DELAY``, then ``steering_control`` to its target lane and the IDM
   acceleration on its lane (the lower of that and the target lane's while changing), clipped
   to ±``ACC_MAX``; every alive agent runs ``AgentVehicle.act`` (its maneuver sets the target
   lane, its control adds a heading offset and sets the acceleration, see
   :mod:`socialrow.envs.vehicles`). Decisions are made on the state before the step, as in
   highway-env, where positions only change in ``step``; the one order dependence (the abort
   rule reads the target lanes of vehicles that acted earlier in the list) is resolved in list
   order.
2. **step** (``Road.step``): ``IDMVehicle.step`` (timer) and ``Vehicle.step`` (bicycle model)
   of every vehicle, then the pairwise collision test (:mod:`.collisions`).
3. **recycle** (:func:`socialrow.envs.traffic.recycle`): NPCs that left the stretch of
   ``stretch_m`` centred on the mean x of the alive agents re-enter at its other end in the
   first lane with a free gap, in list order.

Worlds are spawned with socialrow's own :func:`socialrow.envs.traffic.spawn` on a highway-env
``Road`` (built, read into the arrays, dropped), so a world reset with the generator of
``HighwayParallelEnv.reset(seed)`` starts from the very same vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.traffic import MIN_RECYCLE_GAP_M, spawn
from socialrow.envs.vectorized import idm
from socialrow.envs.vectorized.collisions import (
    candidate_pairs,
    polygons_intersecting,
    rectangle_polygons,
)
from socialrow.envs.vectorized.kinematics import (
    LANE_HEADING,
    LENGTH_M,
    MIN_SPEED_MPS,
    WIDTH_M,
    bicycle_step,
    closest_lane,
    steering_control,
)
from socialrow.envs.vectorized.neighbours import flat_neighbour_table, lane_members, neighbour_table
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray, WorldState
from socialrow.envs.vehicles import (
    ACCELERATION_BOUND_MPS2,
    LANE_CHANGE_APPROACH_MPS,
    MANEUVER_KEEP,
    MANEUVER_LEFT,
    STEERING_BOUND_RAD,
    AgentVehicle,
)

LANE_LENGTH_M = 1e5
"""Length of the straight road's lanes, as socialrow's highway engine builds them [m]."""
LANE_WIDTH_M = float(StraightLane.DEFAULT_WIDTH)
"""Lane width of ``RoadNetwork.straight_road_network`` [m]."""
AGENT_MIN_SPEED_MPS = float(AgentVehicle.MIN_SPEED)
"""``MIN_SPEED`` of socialrow's agents [m/s]."""
DIAGONAL_M = float(np.sqrt(LENGTH_M**2 + WIDTH_M**2))
"""Vehicle diagonal, the radius term of highway-env's collision pre-check [m]."""


def make_network(config: EnvConfig) -> RoadNetwork:
    """The highway-env road network of socialrow's highway scenario."""
    return RoadNetwork.straight_road_network(
        config.lanes_count, length=LANE_LENGTH_M, speed_limit=config.speed_limit_mps
    )


def spawn_world(config: EnvConfig, rng: np.random.Generator) -> tuple[WorldState, IntArray]:
    """One freshly spawned world, drawn exactly as ``HighwayParallelEnv.reset`` draws it.

    Args:
        config: the environment configuration.
        rng: the world's generator (advanced as the highway engine advances it).

    Returns:
        ``(state, agent_slots)``: a one-world state (``B = 1``, ``N = total_vehicles``) with
        metrics ids 0…N−1 in list order, and the ``(n_agents,)`` slots of ``vehicle_0 …``.
    """
    road = Road(
        network=make_network(config), np_random=np.random.RandomState(int(rng.integers(2**31 - 1)))
    )
    agents, _ = spawn(road, config, rng, config.stretch_m)
    vehicles = road.vehicles
    n = len(vehicles)
    state = WorldState.empty(1, n)
    for k, v in enumerate(vehicles):
        state.x[0, k], state.y[0, k] = float(v.position[0]), float(v.position[1])
        state.heading[0, k] = float(v.heading)
        state.speed[0, k] = float(v.speed)
        state.lane[0, k] = int(v.lane_index[2])
        state.target_lane[0, k] = int(v.target_lane_index[2])
        state.target_speed[0, k] = float(v.target_speed)
        state.delta[0, k] = float(getattr(v, "DELTA", IDMVehicle.DELTA))
        state.timer[0, k] = float(getattr(v, "timer", 0.0))
        state.is_agent[0, k] = isinstance(v, AgentVehicle)
    state.alive[0] = True
    state.ids[0] = np.arange(n)
    index = {id(v): k for k, v in enumerate(vehicles)}
    return state, np.array([index[id(a)] for a in agents], dtype=np.int64)


_TWO_SQRT_AB = 2 * np.sqrt(-idm.COMFORT_ACC_MAX * idm.COMFORT_ACC_MIN)
"""``2·√(a_c·b_c)`` of IDM's desired gap [m/s²]."""


@dataclass(frozen=True)
class _Kinematics:
    """Flat ``(B·N,)`` views and per-step products of the state used by IDM/MOBIL."""

    x: FloatArray
    heading: FloatArray
    speed: FloatArray
    target_speed: FloatArray
    delta: FloatArray
    cos: FloatArray
    sin: FloatArray
    vx: FloatArray
    vy: FloatArray


class BatchedWorld:
    """B independent highway worlds of one configuration (see the module docstring).

    Args:
        config: environment configuration (lanes, speed limit, stretch, dt, density …).
        num_worlds: B.

    Attributes:
        state: the :class:`WorldState` ``(B, N)`` with ``N = config.total_vehicles``.
        agent_slots: ``(B, A)`` slot of agent ``vehicle_a`` in each world.
        maneuver: ``(B, A)`` the agents' held maneuvers (0 left, 1 keep, 2 right).
        steering_offset_rad: ``(B, A)`` their heading offsets [rad].
        acceleration_mps2: ``(B, A)`` their acceleration commands [m/s²].
        next_id: ``(B,)`` next metrics id of each world.
    """

    def __init__(self, config: EnvConfig, num_worlds: int) -> None:
        if config.scenario != "highway":
            raise ValueError(
                f"the vectorized engine runs the highway scenario, not {config.scenario!r}"
            )
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be at least 1, got {num_worlds}")
        self.config = config
        self.num_worlds = num_worlds
        self.lanes_count = config.lanes_count
        self.state = WorldState.empty(num_worlds, config.total_vehicles)
        self.agent_slots = np.zeros((num_worlds, config.n_agents), dtype=np.int64)
        self.maneuver = np.full((num_worlds, config.n_agents), MANEUVER_KEEP, dtype=np.int64)
        self.steering_offset_rad = np.zeros((num_worlds, config.n_agents))
        self.acceleration_mps2 = np.zeros((num_worlds, config.n_agents))
        self.next_id = np.zeros(num_worlds, dtype=np.int64)
        self._lane_preference = [
            sorted(range(self.lanes_count), key=lambda i: (abs(i - p), i))
            for p in range(self.lanes_count)
        ]
        """Recycling's lane order by preferred lane: nearest first, ties to the lower id."""

    # ------------------------------------------------------------------ reset
    def reset_world(self, b: int, rng: np.random.Generator) -> None:
        """Spawn world ``b`` afresh from ``rng`` (see :func:`spawn_world`)."""
        fresh, slots = spawn_world(self.config, rng)
        self.state.set_world(b, fresh)
        self.agent_slots[b] = slots
        self.maneuver[b] = MANEUVER_KEEP
        self.steering_offset_rad[b] = 0.0
        self.acceleration_mps2[b] = 0.0
        self.next_id[b] = fresh.shape[1]

    # ------------------------------------------------------------------ commands
    def command(
        self, maneuver: IntArray, steering_offset_rad: FloatArray, acceleration_mps2: FloatArray
    ) -> None:
        """Store the agents' decisions (``AgentVehicle.command``), ``(B, A)`` each.

        The controls are clipped to the action bounds; they take effect at the next step.
        """
        self.maneuver[...] = maneuver
        self.steering_offset_rad[...] = np.clip(
            steering_offset_rad, -STEERING_BOUND_RAD, STEERING_BOUND_RAD
        )
        self.acceleration_mps2[...] = np.clip(
            acceleration_mps2, -ACCELERATION_BOUND_MPS2, ACCELERATION_BOUND_MPS2
        )

    # ------------------------------------------------------------------ step
    def step(self) -> BoolArray:
        """Advance every world by ``dt_s``: act, step, collisions, recycling.

        Returns:
            ``(B, N)`` mask of the vehicles recycled at this step (their metrics ids are
            renewed here).

        Raises:
            RuntimeError: when a vehicle reaches the end of the 100 km road, where
                highway-env's ``follow_road`` would switch lanes (not modelled here).
        """
        s = self.state
        if np.where(s.alive, s.x, -np.inf).max() > LANE_LENGTH_M - AbstractLane.VEHICLE_LENGTH / 2:
            raise RuntimeError(
                f"a vehicle reached the end of the {LANE_LENGTH_M / 1000:g} km road; "
                "reset the world (shorter duration_s)"
            )
        self.act()
        self.physics_step()
        moved = self.recycle()
        if moved.any():
            b, k = np.nonzero(moved)
            for world, slot in zip(b.tolist(), k.tolist(), strict=True):
                self.state.ids[world, slot] = self.next_id[world]
                self.next_id[world] += 1
        return moved

    def act(self) -> None:
        """``Road.act()`` of every world: the NPCs' IDM/MOBIL and the agents' commands."""
        s = self.state
        n_worlds, n = s.shape
        lanes = self.lanes_count
        alive = s.alive
        npc = (alive & ~s.is_agent & ~s.crashed).ravel()
        front, rear = self._flat_neighbours()
        kin = self._kinematics()
        lane = s.lane.ravel()
        target_pre = s.target_lane.ravel().copy()
        target = target_pre.copy()

        # ---- agents: AgentVehicle.act; a lane change in progress is committed
        bw = np.arange(n_worlds)[:, None]
        agent_flat = (self.agent_slots + bw * n).ravel()
        agent_alive = alive.ravel()[agent_flat]
        agent_ok = agent_alive & ~s.crashed.ravel()[agent_flat]
        lane_a = lane[agent_flat]
        target_now = target[agent_flat]
        y_a = s.y.ravel()[agent_flat]
        lateral = y_a - target_now * LANE_WIDTH_M
        lateral_speed = kin.speed[agent_flat] * np.sin(kin.heading[agent_flat] - LANE_HEADING)
        approach = np.where(lateral > 0, -lateral_speed, lateral_speed)
        in_progress = (target_now != lane_a) | (approach > LANE_CHANGE_APPROACH_MPS)
        maneuver = self.maneuver.ravel()
        wanted = lane_a + np.where(maneuver == MANEUVER_LEFT, -1, 1)
        change = agent_ok & (maneuver != MANEUVER_KEEP) & ~in_progress
        change &= (wanted >= 0) & (wanted < lanes)
        change &= self._reachable(kin.x[agent_flat], y_a, wanted)
        target[agent_flat] = np.where(change, wanted, target_now)

        # ---- NPCs: IDMVehicle.change_lane_policy, MOBIL branch
        in_change = npc & (lane != target_pre)
        decide = npc & ~in_change & (idm.LANE_CHANGE_DELAY < s.timer.ravel())
        rows = np.arange(n_worlds * n)
        own_front = front[lane, rows]
        if decide.any():
            s.timer[decide.reshape(n_worlds, n)] = 0.0
            own_rear = rear[lane, rows]
            y = s.y.ravel()
            speed_ok = ~(np.abs(kin.speed) < 1)
            picks, lanes_c = [], []
            for side in (-1, 1):  # highway-env's side_lanes order
                lane_c = lane + side
                ok = decide & (lane_c >= 0) & (lane_c < lanes) & speed_ok
                ok &= self._reachable(kin.x, y, lane_c)
                picks.append(np.nonzero(ok)[0])
                lanes_c.append(lane_c[picks[-1]])
            d = np.concatenate(picks)
            if d.size:
                lc = np.concatenate(lanes_c)
                accepted = self._mobil_flat(kin, d, lc, front, rear, own_front[d], own_rear[d])
                # left candidates come first: an accepted right lane overwrites (last wins)
                target[d[accepted]] = lc[accepted]

        # ---- NPCs: abort a lane change when someone else is already changing into that lane
        if in_change.any():
            target = self._abort_rule(
                in_change.reshape(n_worlds, n),
                target_pre.reshape(n_worlds, n),
                target.reshape(n_worlds, n),
            ).ravel()
        s.target_lane = target.reshape(n_worlds, n)

        # ---- controls
        steering = s.steering.ravel().copy()
        acceleration = s.acceleration.ravel().copy()
        m = np.nonzero(npc)[0]
        if m.size:
            steering[m] = steering_control(
                s.y.ravel()[m], kin.heading[m], kin.speed[m], target[m], LANE_WIDTH_M
            )
            changing = lane[m] != target[m]
            c = m[changing]
            both = self._accel_flat(
                kin,
                kin.delta[np.concatenate([m, c])],
                np.concatenate([m, c]),
                np.concatenate([own_front[m], front[target[c], c]]),
            )
            accel = both[: m.size]
            accel[changing] = np.minimum(accel[changing], both[m.size :])
            acceleration[m] = np.minimum(np.maximum(accel, -idm.ACC_MAX), idm.ACC_MAX)
        steer_a = steering_control(
            y_a,
            kin.heading[agent_flat],
            kin.speed[agent_flat],
            target[agent_flat],
            LANE_WIDTH_M,
            self.steering_offset_rad.ravel(),
        )
        crashed_a = s.crashed.ravel()[agent_flat]
        steer_a = np.where(crashed_a, 0.0, steer_a)
        accel_a = np.where(crashed_a, 0.0, self.acceleration_mps2.ravel())
        live = agent_flat[agent_alive]
        steering[live] = steer_a[agent_alive]
        acceleration[live] = accel_a[agent_alive]
        s.steering = steering.reshape(n_worlds, n)
        s.acceleration = acceleration.reshape(n_worlds, n)

    def physics_step(self) -> None:
        """``Road.step(dt)``: timers, the bicycle model and the collision test."""
        s = self.state
        dt = self.config.dt_s
        alive = s.alive
        s.timer = np.where(alive & ~s.is_agent, s.timer + dt, s.timer)
        # AgentVehicle.step: braking stops an agent, it never reverses
        agent = alive & s.is_agent
        floor = agent & ~s.crashed
        s.acceleration = np.where(floor, np.maximum(s.acceleration, -s.speed / dt), s.acceleration)
        min_speed = np.where(s.is_agent, AGENT_MIN_SPEED_MPS, MIN_SPEED_MPS)
        x, y, heading, speed, crashed = bicycle_step(
            s.x,
            s.y,
            s.heading,
            s.speed,
            s.steering,
            s.acceleration,
            s.crashed,
            s.impact,
            s.has_impact,
            dt,
            min_speed,
        )
        speed = np.where(agent & (speed < 0.0), 0.0, speed)
        lane = closest_lane(x, y, heading, self.lanes_count, LANE_WIDTH_M, LANE_LENGTH_M)
        if alive.all():
            s.x, s.y, s.heading, s.speed, s.crashed, s.lane = x, y, heading, speed, crashed, lane
            s.has_impact = np.zeros_like(s.has_impact)
        else:  # dead slots keep their last state
            s.x = np.where(alive, x, s.x)
            s.y = np.where(alive, y, s.y)
            s.heading = np.where(alive, heading, s.heading)
            s.speed = np.where(alive, speed, s.speed)
            s.crashed = np.where(alive, crashed, s.crashed)
            s.has_impact = s.has_impact & ~alive
            s.lane = np.where(alive, lane, s.lane)
        self._collide()

    def recycle(self) -> BoolArray:
        """:func:`socialrow.envs.traffic.recycle` of every world (list order kept).

        Returns:
            ``(B, N)`` mask of the moved vehicles.
        """
        s = self.state
        cfg = self.config
        half = cfg.stretch_m / 2
        bw = np.arange(self.num_worlds)[:, None]
        agent_alive = s.alive[bw, self.agent_slots]
        n_live = agent_alive.sum(axis=1)
        ax = np.where(agent_alive, s.x[bw, self.agent_slots], 0.0)
        if self.agent_slots.shape[1] < 8:
            # the highway engine's sum(x of live agents) / count: under 8 terms NumPy also sums
            # in order, and the zeros of finished agents change nothing
            centre = np.divide(
                ax.sum(axis=1), n_live, out=np.zeros(self.num_worlds), where=n_live > 0
            )
        else:  # NumPy would sum pairwise: Python's left-to-right sum of the live agents
            centre = np.array(
                [
                    sum(float(v) for v in row[live]) / int(live.sum()) if live.any() else 0.0
                    for row, live in zip(ax, agent_alive, strict=True)
                ]
            )
        candidates = s.alive & ~s.is_agent & ~s.crashed & (n_live > 0)[:, None]
        below = s.x < (centre - half)[:, None]
        above = s.x > (centre + half)[:, None]
        candidates &= below | above
        moved = np.zeros_like(candidates)
        if not candidates.any():
            return moved
        for b in np.nonzero(candidates.any(axis=1))[0].tolist():
            present = s.alive[b]
            xs = s.x[b].copy()
            lane_ids = s.lane[b].copy()
            for k in np.nonzero(candidates[b])[0].tolist():
                x = xs[k]
                new_x = x + cfg.stretch_m if x < centre[b] - half else x - cfg.stretch_m
                preferred = int(lane_ids[k])
                # the lanes holding a vehicle within the gap of new_x: one test for all lanes
                # instead of traffic.recycle's one per lane (the same verdicts)
                near = present & ~(np.abs(xs - new_x) >= MIN_RECYCLE_GAP_M)
                blocked = set(lane_ids[near].tolist()) if near.any() else set()
                for lane_id in self._lane_preference[preferred]:
                    if lane_id not in blocked:
                        s.x[b, k], s.y[b, k] = new_x, lane_id * LANE_WIDTH_M
                        s.heading[b, k] = 0.0
                        s.lane[b, k] = s.target_lane[b, k] = lane_id
                        xs[k], lane_ids[k] = new_x, lane_id
                        moved[b, k] = True
                        break
        return moved

    def neighbours(self) -> tuple[IntArray, IntArray]:
        """``(front, rear)``: ``(B, N, L)`` slots of the vehicle ahead / behind every vehicle in
        every lane (-1 for none), as ``Road.neighbour_vehicles`` finds them."""
        s = self.state
        members = lane_members(s.x, s.y, s.alive, self.lanes_count, LANE_WIDTH_M, LANE_LENGTH_M)
        return neighbour_table(s.x, s.alive, members)

    def mobil(self, side: int) -> BoolArray:
        """``IDMVehicle.mobil(lane + side)`` of every vehicle as the deciding one, ``(B, N)``.

        Only the model's verdict: the lane's existence, reachability, the timer and the speed
        condition of ``change_lane_policy`` are checked by :meth:`act` (False here for a lane
        outside the road).

        Args:
            side: -1 (lane to the left, id − 1) or +1.
        """
        s = self.state
        front, rear = self._flat_neighbours()
        kin = self._kinematics()
        rows = np.arange(s.x.size)
        lane = s.lane.ravel()
        lane_c = np.clip(lane + side, 0, self.lanes_count - 1)
        out = self._mobil_flat(kin, rows, lane_c, front, rear, front[lane, rows], rear[lane, rows])
        valid = (lane + side >= 0) & (lane + side < self.lanes_count)
        result: BoolArray = (out & valid).reshape(s.shape)
        return result

    def idm(self, lane: IntArray | None = None) -> FloatArray:
        """``IDMVehicle.acceleration(self, *road.neighbour_vehicles(self, lane))`` of every
        vehicle behind its leader in ``lane`` (default: its own lane), unclipped, ``(B, N)``
        [m/s²]."""
        s = self.state
        front, _ = self._flat_neighbours()
        kin = self._kinematics()
        rows = np.arange(s.x.size)
        lanes = (s.lane if lane is None else lane).ravel()
        accel = self._accel_flat(kin, kin.delta, rows, front[lanes, rows])
        out: FloatArray = accel.reshape(s.shape)
        return out

    # ------------------------------------------------------------------ internals
    def _reachable(self, x: FloatArray, y: FloatArray, lane: IntArray) -> BoolArray:
        """``lane.is_reachable_from(position)``: within two lane widths and along the lane."""
        lateral = y - lane * LANE_WIDTH_M
        out: BoolArray = (np.abs(lateral) <= 2 * LANE_WIDTH_M) & (
            (0 <= x) & (x < LANE_LENGTH_M + AbstractLane.VEHICLE_LENGTH)
        )
        return out

    def _flat_neighbours(self) -> tuple[IntArray, IntArray]:
        """:meth:`neighbours` as flat indices ``b·N + slot`` (-1 for none), lanes first:
        ``(L, B·N)``."""
        s = self.state
        members = lane_members(s.x, s.y, s.alive, self.lanes_count, LANE_WIDTH_M, LANE_LENGTH_M)
        return flat_neighbour_table(s.x, s.alive, members)

    def _kinematics(self) -> _Kinematics:
        s = self.state
        heading = s.heading.ravel()
        speed = s.speed.ravel()
        cos, sin = np.cos(heading), np.sin(heading)
        return _Kinematics(
            x=s.x.ravel(),
            heading=heading,
            speed=speed,
            target_speed=s.target_speed.ravel(),
            delta=s.delta.ravel(),
            cos=cos,
            sin=sin,
            vx=speed * cos,
            vy=speed * sin,
        )

    def _accel_flat(
        self, kin: _Kinematics, delta: FloatArray, ego: IntArray, front: IntArray
    ) -> FloatArray:
        """``IDMVehicle.acceleration(ego, front)`` with exponents ``delta`` (the deciding
        vehicles'), for flat vehicle indices ``ego`` and ``front`` (-1 = none), ``(M,)``.

        The same formula as :func:`.idm.idm_acceleration`, on precomputed velocities.
        """
        e, f = np.maximum(ego, 0), np.maximum(front, 0)
        v = kin.speed[e]
        v0 = np.minimum(np.maximum(kin.target_speed[e], 0), self.config.speed_limit_mps)
        free = idm.COMFORT_ACC_MAX * (
            1 - np.power(np.maximum(v, 0) / np.abs(idm.not_zero(v0)), delta)
        )
        dv = (kin.vx[e] - kin.vx[f]) * kin.cos[e] + (kin.vy[e] - kin.vy[f]) * kin.sin[e]
        d_star = idm.DISTANCE_WANTED + v * idm.TIME_WANTED + v * dv / _TWO_SQRT_AB
        gap = kin.x[f] - kin.x[e]
        interaction = idm.COMFORT_ACC_MAX * np.power(d_star / idm.not_zero(gap), 2)
        out: FloatArray = np.where(ego >= 0, np.where(front >= 0, free - interaction, free), 0.0)
        return out

    def _mobil_flat(
        self,
        kin: _Kinematics,
        d: IntArray,
        lane_c: IntArray,
        front: IntArray,
        rear: IntArray,
        own_front: IntArray,
        own_rear: IntArray,
    ) -> BoolArray:
        """MOBIL verdicts of the deciding vehicles ``d`` (flat indices) for lanes ``lane_c``."""
        new_front, new_rear = front[lane_c, d], rear[lane_c, d]
        # the six IDM accelerations of IDMVehicle.mobil in one vectorized call
        egos = np.concatenate([d, d, new_rear, new_rear, own_rear, own_rear])
        fronts = np.concatenate([new_front, own_front, new_front, d, d, own_front])
        a = self._accel_flat(kin, np.tile(kin.delta[d], 6), egos, fronts).reshape(6, d.size)
        return idm.mobil_accepts(
            self_new=a[0],
            self_old=a[1],
            new_follower_old=a[2],
            new_follower_new=a[3],
            old_follower_old=a[4],
            old_follower_new=a[5],
        )

    def _abort_rule(self, in_change: BoolArray, target_pre: IntArray, target: IntArray) -> IntArray:
        """``change_lane_policy``'s abort: a vehicle changing into lane T returns to its lane if
        another vehicle ``v`` not in T but targeting T is ahead of it within its desired gap
        (``0 < x_v − x < d*``). ``v``'s target is the one after its own ``act`` if ``v`` acted
        earlier in the list, else the one before — resolved by iterating to the fixed point
        (the dependence runs along the list order, so it terminates).
        """
        s = self.state
        w, i = np.nonzero(in_change)
        n = s.x.shape[1]
        tgt_i = target_pre[w, i][:, None]  # (C, 1), T
        xj, sj, hj = s.x[w], s.speed[w], s.heading[w]  # (C, N)
        d = xj - s.x[w, i][:, None]
        d_star = idm.desired_gap(s.speed[w, i][:, None], s.heading[w, i][:, None], sj, hj)
        j = np.arange(n)[None, :]
        base = s.alive[w] & (j != i[:, None]) & (s.lane[w] != tgt_i) & (0 < d) & (d < d_star)
        earlier = j < i[:, None]
        current = target.copy()
        for _ in range(n + 1):
            seen = np.where(earlier, current[w], target_pre[w])
            abort = (base & (seen == tgt_i)).any(axis=1)
            updated = target.copy()
            updated[w[abort], i[abort]] = s.lane[w[abort], i[abort]]
            if np.array_equal(updated, current):
                break
            current = updated
        return current

    def _collide(self) -> None:
        """``handle_collisions`` over all pairs, in list order."""
        s = self.state
        dt = self.config.dt_s
        w, i, j = candidate_pairs(s.x, s.y, s.speed, s.alive, DIAGONAL_M, dt)
        if w.size == 0:
            return
        n = s.shape[1]
        k = w.size
        ends = np.concatenate([w * n + i, w * n + j])  # both vehicles of every pair, one gather
        heading, speed = s.heading.ravel()[ends], s.speed.ravel()[ends]
        polygons = rectangle_polygons(
            s.x.ravel()[ends], s.y.ravel()[ends], heading, LENGTH_M, WIDTH_M
        )
        # RoadObject.velocity * dt: speed · (cos ψ, sin ψ), then · dt
        displacement = np.stack([speed * np.cos(heading), speed * np.sin(heading)], axis=1) * dt
        intersecting, will, translation = polygons_intersecting(
            polygons[:k], polygons[k:], displacement[:k], displacement[k:]
        )
        for p in np.nonzero(will)[0].tolist():  # list order: later pairs overwrite
            s.impact[w[p], i[p]] = translation[p] / 2
            s.impact[w[p], j[p]] = -translation[p] / 2
            s.has_impact[w[p], i[p]] = s.has_impact[w[p], j[p]] = True
        s.crashed[w[intersecting], i[intersecting]] = True
        s.crashed[w[intersecting], j[intersecting]] = True
