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

The road is the highway engine's (:func:`socialrow.envs.highway.make_network`): ``lanes_count``
straight lanes of ``lane_width_m`` along +x, lane ``l``'s centre line at ``y = l · lane_width_m``,
all :data:`~socialrow.envs.highway.ROAD_LENGTH_M` long. The kernels take the lane count, width
and length from :class:`BatchedWorld` (read from the configuration), never from a constant.
"""

from __future__ import annotations

import operator

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import Road
from highway_env.vehicle.behavior import IDMVehicle

from socialrow.envs.config import EnvConfig
from socialrow.envs.scenarios.highway import ROAD_LENGTH_M, make_network
from socialrow.envs.traffic import MIN_RECYCLE_GAP_M, spawn
from socialrow.envs.vectorized import kernels
from socialrow.envs.vectorized.kinematics import (
    LENGTH_M,
    MAX_STEERING_ANGLE,
    MIN_SPEED_MPS,
    WIDTH_M,
    steering_angles,
)
from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray, WorldState
from socialrow.envs.vehicles import (
    ACCELERATION_BOUND_MPS2,
    MANEUVER_KEEP,
    STEERING_BOUND_RAD,
    AgentVehicle,
)

AGENT_MIN_SPEED_MPS = float(AgentVehicle.MIN_SPEED)
"""``MIN_SPEED`` of socialrow's agents [m/s]."""
_VEHICLE_LENGTH = float(AbstractLane.VEHICLE_LENGTH)
DIAGONAL_M = float(np.sqrt(LENGTH_M**2 + WIDTH_M**2))
"""Vehicle diagonal, the radius term of highway-env's collision pre-check [m]."""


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
        lanes_count: lanes of the road (``config.lanes_count``).
        lane_width_m: lane width (``config.lane_width_m``) [m]; lane ``l``'s centre is at
            ``y = l · lane_width_m``.
        lane_length_m: length of the lanes (:data:`~socialrow.envs.highway.ROAD_LENGTH_M`) [m].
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
                f"BatchedWorld holds highway worlds, not {config.scenario!r} (the network "
                "scenarios run on graph_world.GraphWorld)"
            )
        config.check_engine("vectorized")
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be at least 1, got {num_worlds}")
        self.config = config
        self.num_worlds = num_worlds
        self.lanes_count = config.lanes_count
        self.lane_width_m = float(config.lane_width_m)
        self.lane_length_m = ROAD_LENGTH_M
        self.state = WorldState.empty(num_worlds, config.total_vehicles)
        self.agent_slots = np.zeros((num_worlds, config.n_agents), dtype=np.int64)
        self.maneuver = np.full((num_worlds, config.n_agents), MANEUVER_KEEP, dtype=np.int64)
        self.steering_offset_rad = np.zeros((num_worlds, config.n_agents))
        self.acceleration_mps2 = np.zeros((num_worlds, config.n_agents))
        self.next_id = np.zeros(num_worlds, dtype=np.int64)
        self._views: tuple[tuple[np.ndarray, ...], dict[str, np.ndarray]] | None = None
        self._agent_flat_of: tuple[tuple[bytes, int], IntArray] | None = None
        self._lane_preference = np.array(
            [
                sorted(range(self.lanes_count), key=lambda i: (abs(i - p), i))
                for p in range(self.lanes_count)
            ],
            dtype=np.int64,
        )
        """Recycling's lane order by preferred lane, ``(L, L)``: nearest first, ties to the
        lower id."""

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
        _clip_into(self.steering_offset_rad, steering_offset_rad, STEERING_BOUND_RAD)
        _clip_into(self.acceleration_mps2, acceleration_mps2, ACCELERATION_BOUND_MPS2)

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
        f = self._flat()
        if kernels.max_alive_x(f["x"], f["alive"]) > self.lane_length_m - _VEHICLE_LENGTH / 2:
            raise RuntimeError(
                f"a vehicle reached the end of the {self.lane_length_m / 1000:g} km road; "
                "reset the world (shorter duration_s)"
            )
        self.act()
        self.physics_step()
        return self.recycle()

    def act(self) -> None:
        """``Road.act()`` of every world: the NPCs' IDM/MOBIL and the agents' commands.

        The decisions run as compiled loops (:mod:`.kernels`); the ``power``, ``arcsin``,
        ``arctan`` and ``tan`` between them are NumPy's, as highway-env computes them.
        """
        s = self.state
        n_worlds, n = s.shape
        f = self._flat()
        agents = self._agent_flat()
        front, rear, target, trig, base, cand, cand_lane, req_base, req_exp = kernels.plan(
            f["x"], f["y"], f["heading"], f["speed"], f["lane"], f["target_lane"],
            f["target_speed"], f["delta"], f["timer"], f["alive"], f["is_agent"],
            f["crashed"], agents, self.maneuver.ravel(), n_worlds,
            self.lanes_count, self.lane_width_m, self.lane_length_m, self.config.speed_limit_mps,
        )  # fmt: skip
        offset = np.empty(n_worlds * n)
        mode = kernels.decide(
            f["x"], f["speed"], f["heading"], f["lane"], f["target_lane"], target, f["alive"],
            f["is_agent"], f["crashed"], offset, f["acceleration"], agents,
            self.steering_offset_rad.ravel(), self.acceleration_mps2.ravel(), front, rear,
            trig, cand, cand_lane, np.power(req_base, req_exp), np.power(base, f["delta"]),
            n_worlds,
        )  # fmt: skip
        f["target_lane"][:] = target
        # steering_control's angle of every slot (its trigonometry NumPy's), then its clip and
        # the choice by mode in one compiled loop
        angle = steering_angles(f["y"], f["heading"], f["speed"], target, self.lane_width_m, offset)
        kernels.apply_steering(mode, angle, MAX_STEERING_ANGLE, f["steering"])

    def physics_step(self) -> None:
        """``Road.step(dt)``: timers, the bicycle model and the collision test."""
        s = self.state
        f = self._flat()
        # Vehicle.clip_actions zeroes a crashed vehicle's steering; the slip angle is NumPy's
        beta = np.arctan(1 / 2 * np.tan(np.where(f["crashed"], 0.0, f["steering"])))
        kernels.advance(
            f["x"], f["y"], f["heading"], f["speed"], f["lane"], f["steering"],
            f["acceleration"], beta, f["timer"], f["crashed"], s.impact.reshape(-1, 2),
            f["has_impact"], f["alive"], f["is_agent"], s.shape[0], self.lanes_count,
            self.lane_width_m, self.lane_length_m, self.config.dt_s, MIN_SPEED_MPS,
            AGENT_MIN_SPEED_MPS,
            DIAGONAL_M,
        )  # fmt: skip

    def recycle(self) -> BoolArray:
        """:func:`socialrow.envs.traffic.recycle` of every world (list order kept).

        Returns:
            ``(B, N)`` mask of the moved vehicles.
        """
        s = self.state
        moved: BoolArray = kernels.recycle(
            s.x, s.y, s.heading, s.lane, s.target_lane, s.crashed, s.alive, s.is_agent, s.ids,
            self.next_id, self.agent_slots, self.config.stretch_m, MIN_RECYCLE_GAP_M,
            self.lane_width_m, self._lane_preference,
        )  # fmt: skip
        return moved

    def neighbours(self) -> tuple[IntArray, IntArray]:
        """``(front, rear)``: ``(B, N, L)`` slots of the vehicle ahead / behind every vehicle in
        every lane (-1 for none), as ``Road.neighbour_vehicles`` finds them."""
        s = self.state
        n_worlds, n = s.shape
        f = self._flat()
        out = []
        for table in kernels.neighbour_tables(
            f["x"], f["y"], f["alive"], n_worlds, self.lanes_count, self.lane_width_m,
            self.lane_length_m,
        ):  # fmt: skip
            slots = np.where(table >= 0, table % n, -1)
            out.append(np.ascontiguousarray(slots.T).reshape(n_worlds, n, self.lanes_count))
        return out[0], out[1]

    def mobil(self, side: int) -> BoolArray:
        """``IDMVehicle.mobil(lane + side)`` of every vehicle as the deciding one, ``(B, N)``.

        Only the model's verdict: the lane's existence, reachability, the timer and the speed
        condition of ``change_lane_policy`` are checked by :meth:`act` (False here for a lane
        outside the road).

        Args:
            side: -1 (lane to the left, id − 1) or +1.
        """
        s = self.state
        f = self._flat()
        front, rear, trig, base = self._tables()
        rows = np.arange(s.x.size)
        lane_c = np.clip(f["lane"] + side, 0, self.lanes_count - 1)
        req_base, req_exp = kernels.mobil_operands(f["lane"], f["delta"], rear, base, rows, lane_c)
        out = kernels.mobil_verdicts(
            f["x"], f["speed"], f["lane"], front, rear, trig, rows, lane_c,
            np.power(req_base, req_exp),
        )  # fmt: skip
        valid = (f["lane"] + side >= 0) & (f["lane"] + side < self.lanes_count)
        result: BoolArray = (out & valid).reshape(s.shape)
        return result

    def idm(self, lane: IntArray | None = None) -> FloatArray:
        """``IDMVehicle.acceleration(self, *road.neighbour_vehicles(self, lane))`` of every
        vehicle behind its leader in ``lane`` (default: its own lane), unclipped, ``(B, N)``
        [m/s²]."""
        s = self.state
        f = self._flat()
        front, _, trig, base = self._tables()
        rows = np.arange(s.x.size)
        lanes = (s.lane if lane is None else lane).ravel()
        accel = kernels.idm_accelerations(
            f["x"], f["speed"], trig, rows, front[lanes, rows], np.power(base, f["delta"])
        )
        out: FloatArray = accel.reshape(s.shape)
        return out

    # ------------------------------------------------------------------ internals
    def _flat(self) -> dict[str, np.ndarray]:
        """:func:`_flat_views` of the state, rebuilt only when an array was replaced."""
        # one attrgetter call and a C-level identity test: this runs three times a step, and
        # the Python loop over the 15 fields cost more than some of the kernels
        sources = _kernel_arrays(self.state)
        cached = self._views
        if cached is None or not all(map(operator.is_, sources, cached[0])):
            self._views = cached = (sources, _flat_views(self.state))
        return cached[1]

    def _agent_flat(self) -> IntArray:
        """Flat index ``b·N + slot`` of every agent, ``(B·A,)`` in (world, agent) order (kept
        while ``agent_slots`` holds the same slots: the kernels only read it)."""
        n = self.state.shape[1]
        key = (self.agent_slots.tobytes(), n)
        cached = self._agent_flat_of
        if cached is None or cached[0] != key:
            flat: IntArray = (self.agent_slots + np.arange(self.num_worlds)[:, None] * n).ravel()
            self._agent_flat_of = cached = (key, flat)
        return cached[1]

    def _tables(self) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
        """Neighbour tables, ``trig`` and ``power`` bases (see :func:`.kernels.plan`)."""
        s = self.state
        f = self._flat()
        front, rear = kernels.neighbour_tables(
            f["x"], f["y"], f["alive"], s.shape[0], self.lanes_count, self.lane_width_m,
            self.lane_length_m,
        )  # fmt: skip
        trig, base = kernels.trig_and_base(
            f["heading"], f["speed"], f["target_speed"], self.config.speed_limit_mps
        )
        return front, rear, trig, base


def _clip_into(out: FloatArray, value: FloatArray, bound: float) -> None:
    """``out[...] = np.clip(value, -bound, bound)``; a float64 array of ``out``'s shape goes
    through ``np.clip``'s own two operations (``minimum(maximum(…))``) into ``out``, without
    its Python-level wrapper (twice a step)."""
    if type(value) is np.ndarray and value.dtype == np.float64 and value.shape == out.shape:
        np.minimum(np.maximum(value, -bound), bound, out=out)
    else:
        out[...] = np.clip(value, -bound, bound)


def _flat_views(state: WorldState) -> dict[str, np.ndarray]:
    """Flat ``(B·N,)`` views of the ``(B, N)`` state arrays the kernels read and write in place.

    Raises:
        ValueError: for an array that is not C-contiguous (a flat copy would lose the writes).
    """
    out = {}
    for name in _KERNEL_FIELDS:
        array = getattr(state, name)
        if not array.flags.c_contiguous:
            raise ValueError(f"WorldState.{name} must be C-contiguous")
        out[name] = array.reshape(-1)
    return out


_KERNEL_FIELDS = (
    "x", "y", "heading", "speed", "lane", "target_lane", "target_speed", "delta", "timer",
    "steering", "acceleration", "crashed", "has_impact", "alive", "is_agent",
)  # fmt: skip
_kernel_arrays = operator.attrgetter(*_KERNEL_FIELDS)
"""The state's ``_KERNEL_FIELDS`` arrays, as one tuple."""
