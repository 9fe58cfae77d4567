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
from socialrow.envs.vectorized.neighbours import lane_members, neighbour_table, pick_lane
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
        """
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
        lanes = self.lanes_count
        alive = s.alive
        npc = alive & ~s.is_agent & ~s.crashed
        front_tab, rear_tab = self.neighbours()
        target_pre = s.target_lane.copy()
        target = s.target_lane.copy()

        # ---- agents: AgentVehicle.act; a lane change in progress is committed
        bw = np.arange(self.num_worlds)[:, None]
        slots = self.agent_slots
        agent_alive = alive[bw, slots]
        agent_ok = agent_alive & ~s.crashed[bw, slots]
        lane_a = s.lane[bw, slots]
        target_now = target[bw, slots]
        lateral = s.y[bw, slots] - target_now * LANE_WIDTH_M
        lateral_speed = s.speed[bw, slots] * np.sin(s.heading[bw, slots] - LANE_HEADING)
        approach = np.where(lateral > 0, -lateral_speed, lateral_speed)
        in_progress = (target_now != lane_a) | (approach > LANE_CHANGE_APPROACH_MPS)
        change = agent_ok & (self.maneuver != MANEUVER_KEEP) & ~in_progress
        wanted = lane_a + np.where(self.maneuver == MANEUVER_LEFT, -1, 1)
        change &= (wanted >= 0) & (wanted < lanes)
        change &= self._reachable(s.x[bw, slots], s.y[bw, slots], wanted)
        target_a = np.where(change, wanted, target[bw, slots])
        target[bw, slots] = np.where(agent_alive, target_a, target[bw, slots])

        # ---- NPCs: IDMVehicle.change_lane_policy, MOBIL branch
        in_change = npc & (s.lane != target_pre)
        decide = npc & ~in_change & (idm.LANE_CHANGE_DELAY < s.timer)
        s.timer = np.where(decide, 0.0, s.timer)
        own_front = pick_lane(front_tab, s.lane)
        for side in (-1, 1):  # highway-env's side_lanes order; the later accepted lane wins
            lane_c = s.lane + side
            ok = decide & (lane_c >= 0) & (lane_c < lanes) & ~(np.abs(s.speed) < 1)
            ok &= self._reachable(s.x, s.y, lane_c)
            if ok.any():
                accepted = self.mobil(side, (front_tab, rear_tab))
                target = np.where(ok & accepted, lane_c, target)

        # ---- NPCs: abort a lane change when someone else is already changing into that lane
        if in_change.any():
            target = self._abort_rule(in_change, target_pre, target)
        s.target_lane = target

        # ---- controls
        steer_npc = steering_control(s.y, s.heading, s.speed, target, LANE_WIDTH_M)
        accel_npc = self._accel(s.delta, ego=None, front=own_front)
        changing = s.lane != target
        if changing.any():
            target_front = pick_lane(front_tab, target)
            accel_npc = np.where(
                changing,
                np.minimum(accel_npc, self._accel(s.delta, ego=None, front=target_front)),
                accel_npc,
            )
        accel_npc = np.clip(accel_npc, -idm.ACC_MAX, idm.ACC_MAX)
        s.steering = np.where(npc, steer_npc, s.steering)
        s.acceleration = np.where(npc, accel_npc, s.acceleration)

        ya, ha, va = s.y[bw, slots], s.heading[bw, slots], s.speed[bw, slots]
        steer_a = steering_control(
            ya, ha, va, target[bw, slots], LANE_WIDTH_M, self.steering_offset_rad
        )
        crashed_a = s.crashed[bw, slots]
        steer_a = np.where(crashed_a, 0.0, steer_a)
        accel_a = np.where(crashed_a, 0.0, self.acceleration_mps2)
        s.steering[bw, slots] = np.where(agent_alive, steer_a, s.steering[bw, slots])
        s.acceleration[bw, slots] = np.where(agent_alive, accel_a, s.acceleration[bw, slots])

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
        s.x = np.where(alive, x, s.x)
        s.y = np.where(alive, y, s.y)
        s.heading = np.where(alive, heading, s.heading)
        s.speed = np.where(alive, speed, s.speed)
        s.crashed = np.where(alive, crashed, s.crashed)
        s.has_impact = s.has_impact & ~alive
        s.lane = np.where(
            alive,
            closest_lane(s.x, s.y, s.heading, self.lanes_count, LANE_WIDTH_M, LANE_LENGTH_M),
            s.lane,
        )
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
        centre = np.divide(ax.sum(axis=1), n_live, out=np.zeros(self.num_worlds), where=n_live > 0)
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
                for lane_id in sorted(
                    range(self.lanes_count), key=lambda i: (abs(i - preferred), i)
                ):
                    in_lane = present & (lane_ids == lane_id)
                    if np.all(np.abs(xs[in_lane] - new_x) >= MIN_RECYCLE_GAP_M):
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

    def mobil(self, side: int, tables: tuple[IntArray, IntArray] | None = None) -> BoolArray:
        """``IDMVehicle.mobil(lane + side)`` of every vehicle as the deciding one, ``(B, N)``.

        Only the model's verdict: the lane's existence, reachability, the timer and the speed
        condition of ``change_lane_policy`` are checked by :meth:`act`.

        Args:
            side: -1 (lane to the left, id − 1) or +1.
            tables: :meth:`neighbours` if already computed.
        """
        s = self.state
        front_tab, rear_tab = tables if tables is not None else self.neighbours()
        lane_c = s.lane + side
        own_front, own_rear = pick_lane(front_tab, s.lane), pick_lane(rear_tab, s.lane)
        new_front, new_rear = pick_lane(front_tab, lane_c), pick_lane(rear_tab, lane_c)
        return idm.mobil_accepts(
            self_new=self._accel(s.delta, ego=None, front=new_front),
            self_old=self._accel(s.delta, ego=None, front=own_front),
            new_follower_old=self._accel(s.delta, ego=new_rear, front=new_front),
            new_follower_new=self._accel(s.delta, ego=new_rear, front=None),
            old_follower_old=self._accel(s.delta, ego=own_rear, front=None),
            old_follower_new=self._accel(s.delta, ego=own_rear, front=own_front),
        )

    def idm(self, lane: IntArray | None = None) -> FloatArray:
        """``IDMVehicle.acceleration(self, *road.neighbour_vehicles(self, lane))`` of every
        vehicle behind its leader in ``lane`` (default: its own lane), unclipped, ``(B, N)``
        [m/s²]."""
        s = self.state
        front_tab, _ = self.neighbours()
        front = pick_lane(front_tab, s.lane if lane is None else lane)
        return self._accel(s.delta, ego=None, front=front)

    # ------------------------------------------------------------------ internals
    def _reachable(self, x: FloatArray, y: FloatArray, lane: IntArray) -> BoolArray:
        """``lane.is_reachable_from(position)``: within two lane widths and along the lane."""
        lateral = y - lane * LANE_WIDTH_M
        out: BoolArray = (np.abs(lateral) <= 2 * LANE_WIDTH_M) & (
            (0 <= x) & (x < LANE_LENGTH_M + AbstractLane.VEHICLE_LENGTH)
        )
        return out

    def _accel(
        self, delta: FloatArray, *, ego: IntArray | None, front: IntArray | None
    ) -> FloatArray:
        """IDM acceleration, with the deciding vehicle's δ, of ``ego`` behind ``front``.

        ``ego=None`` is the deciding vehicle itself, ``front=None`` the deciding vehicle as the
        leader; otherwise slots (``-1`` = none) per deciding vehicle, ``(B, N)``.
        """
        s = self.state
        bw = np.arange(self.num_worlds)[:, None]

        def take(values: FloatArray, who: IntArray | None) -> FloatArray:
            if who is None:
                return values
            out: FloatArray = values[bw, np.maximum(who, 0)]
            return out

        ego_x, front_x = take(s.x, ego), take(s.x, front)
        return idm.idm_acceleration(
            take(s.speed, ego),
            take(s.target_speed, ego),
            take(s.heading, ego),
            delta,
            self.config.speed_limit_mps,
            ego_present=True if ego is None else ego >= 0,
            front_present=True if front is None else front >= 0,
            front_gap_m=front_x - ego_x,
            front_speed=take(s.speed, front),
            front_heading=take(s.heading, front),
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
        poly_i = rectangle_polygons(s.x[w, i], s.y[w, i], s.heading[w, i], LENGTH_M, WIDTH_M)
        poly_j = rectangle_polygons(s.x[w, j], s.y[w, j], s.heading[w, j], LENGTH_M, WIDTH_M)

        def displacement(k: IntArray) -> FloatArray:
            v = s.speed[w, k]
            return np.stack([v * np.cos(s.heading[w, k]), v * np.sin(s.heading[w, k])], axis=1) * dt

        intersecting, will, translation = polygons_intersecting(
            poly_i, poly_j, displacement(i), displacement(j)
        )
        for p in np.nonzero(will)[0].tolist():  # list order: later pairs overwrite
            s.impact[w[p], i[p]] = translation[p] / 2
            s.impact[w[p], j[p]] = -translation[p] / 2
            s.has_impact[w[p], i[p]] = s.has_impact[w[p], j[p]] = True
        s.crashed[w[intersecting], i[intersecting]] = True
        s.crashed[w[intersecting], j[intersecting]] = True
