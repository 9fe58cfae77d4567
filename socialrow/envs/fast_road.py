"""A drop-in, exact and faster replacement for highway-env's ``Road``.

:class:`FastRoad` subclasses :class:`highway_env.road.road.Road` and keeps its world and its
behaviour *bit for bit* — the same neighbours are found, the same collisions handled, the same
floats computed, so the same trajectories follow — while removing the quadratic Python work and
the per-call NumPy overhead of the stock road:

* **Neighbour search.** Stock ``Road.neighbour_vehicles`` calls ``lane.local_coordinates`` and
  ``lane.on_lane`` for every vehicle on every query (1–6 queries per vehicle and step: O(N²)).
  Here positions are snapshotted once per ``act()`` phase (they only change in ``step()``); per
  queried lane the local coordinates of all vehicles are computed at once (``np.vecdot``, see
  *Exactness*), with the ``on_lane(margin=1)`` membership and the sorted positions, and a query
  is a binary search (``bisect`` on a list: a scalar ``np.searchsorted`` costs ≈1 µs of dispatch)
  that keeps the stock tie rules — front: the *last* vehicle in ``vehicles + objects`` order
  among equal ``s``, rear: the *first* — the ``Landmark`` skip and the 1.12 connected-lane
  offsets (first matching lane wins).
* **Collisions.** Stock ``Road.step`` calls ``handle_collisions`` for all N²/2 pairs. Here a
  vectorised bounding-circle broad phase (the stock spherical pre-check, with slack) and a
  separating-axis narrow phase (no effect unless the rectangles, one swept by the relative
  displacement, overlap on all four axes, with slack) leave only the pairs the stock code could
  act on; those are handled by the stock ``handle_collisions`` in the stock order.
* **Nearest lane** (``RoadNetwork.get_closest_lane_index``, every ``Vehicle.step``): plain-float
  distances to straight lanes, certified against rounding, in :class:`FastRoadNetwork`.
* **Vehicle decisions and kinematics.** ``act()`` runs vehicles whose class is exactly
  ``IDMVehicle``, ``MDPVehicle`` or ``ControlledVehicle`` through transcriptions of their stock
  ``act`` (IDM, MOBIL, steering and speed control) that read coordinates, directions and
  velocities from the snapshot and clip with ``min``/``max`` instead of ``np.clip`` (3 µs per
  scalar call); ``step()`` moves exactly ``Vehicle``/``ControlledVehicle``/``MDPVehicle``/
  ``IDMVehicle`` with scalar arithmetic instead of 2-element arrays. Every NumPy function of the
  stock code (``np.power``, ``np.arcsin``, ``np.dot`` …) is still called on the same values; any
  other vehicle class runs its own ``act``/``step``.

Exactness. ``StraightLane.local_coordinates`` uses ``np.dot`` on 2-vectors, which reaches BLAS
``ddot``; current x86 kernels round it once with a fused multiply-add, so ``x·u + y·v`` in NumPy
is *not* bit-equal to it (≈13 % of random positions differ by an ulp). ``np.vecdot`` over rows
calls the same ``ddot`` per row; :func:`_vecdot_exact` checks that once on this install, and only
then are the snapshot's coordinates used in arithmetic (IDM gaps, steering), otherwise the lane
is asked. Decisions (neighbours, lane membership, nearest lane, collision candidates) are also
*certified*: a fast value decides only when no alternative lies within its rounding bound
(``1e-12 × (1 + |Δx| + |Δy| + |offset|)`` m, ≥ 10⁴ times the worst 2-term rounding); otherwise
(never seen in traffic: it takes two vehicles within ~1e-8 m) the few candidates are
re-evaluated with the stock lane methods and the stock comparison loop. The parity test
(``tests/envs/test_fast_road_parity.py``) checks positions, headings, speeds and lanes of every
vehicle at every step against stock highway-env for exact equality.

Cache. The snapshot is taken at the start of ``act()`` (and lazily by a query after an
invalidation), keyed on an epoch counter plus the identity and length of ``vehicles`` and
``objects``; ``act()`` and ``step()`` bump the epoch, and a query also re-snapshots when the
querying vehicle moved since. Code that moves *other* vehicles between ``act()``/``step()`` and a
neighbour query (teleporting, recycling, editing ``position`` in place) must call
:meth:`FastRoad.invalidate`; vehicles' ``act`` must not move vehicles (none in highway-env
does). The network caches its lane table: call :meth:`FastRoadNetwork.invalidate` after editing
``graph`` directly (``add_lane`` does it).

highway-env internals this module depends on — verified on 1.12.1 by the parity test; written
against the API that 1.10–1.12 share (1.10/1.11 lack the connected-lanes option, which is then
ignored as by the stock road); on any other release run the parity test first:

* ``Road``: constructor arguments and attributes ``network``, ``vehicles``, ``objects``,
  ``np_random``, ``record_history``, ``neighbour_vehicles_connected_lanes``; the algorithms of
  ``neighbour_vehicles``, ``act`` and ``step`` (all ``Vehicle.step``, then for ``i`` ascending
  ``handle_collisions`` with ``vehicles[i+1:]``, then with ``objects``);
* ``RoadNetwork``: ``graph``, ``get_lane``, ``side_lanes``, ``next_lane`` and the algorithm of
  ``get_closest_lane_index`` (first minimum of ``distance_with_heading`` in ``graph`` order);
* ``RoadObject``: ``position``, ``heading``, ``speed``, ``diagonal``, ``LENGTH``, ``WIDTH``,
  ``direction``, ``velocity``, ``lane``, ``lane_distance_to``, ``handle_collisions`` and the
  pre-check and polygon test of ``_is_colliding`` (classes overriding ``handle_collisions``,
  ``_is_colliding``, ``polygon``, ``direction`` or ``velocity`` get every pair);
* ``Vehicle.step``/``clip_actions``/``on_state_update``; ``ControlledVehicle.act(None)``,
  ``follow_road``, ``steering_control``, ``speed_control``; ``IDMVehicle.act``, ``step``,
  ``acceleration``, ``desired_gap``, ``change_lane_policy``, ``mobil`` and their class
  parameters (read from the instance, as the stock code does);
* ``StraightLane``: ``start``, ``direction``, ``direction_lateral``, ``length``, ``width``,
  ``heading``, ``forbidden``, ``VEHICLE_LENGTH`` and the formulas of ``local_coordinates``,
  ``on_lane``, ``after_end``, ``is_reachable_from``, ``distance_with_heading``/``local_angle``;
  other lane types (and subclasses overriding these) are asked through their own methods;
* ``AbstractEnv._reset`` calling ``_create_road`` (for :class:`FastHighwayEnv`,
  :func:`use_fast_road`).

Usage:

>>> from socialrow.envs.fast_road import FastHighwayEnv
>>> env = FastHighwayEnv(config={"vehicles_count": 50})
>>> obs, info = env.reset(seed=0)  # the traffic and trajectories of HighwayEnv, faster
"""

from __future__ import annotations

import inspect
import math
import types
import warnings
from bisect import bisect_left, bisect_right
from collections.abc import Sequence
from typing import Any

import numpy as np
from highway_env import utils
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.lane import AbstractLane, StraightLane
from highway_env.road.road import LaneIndex, Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle, MDPVehicle
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, RoadObject

__all__ = [
    "SUPPORTED_HIGHWAY_ENV",
    "FastHighwayEnv",
    "FastRoad",
    "FastRoadNetwork",
    "use_fast_road",
]

SUPPORTED_HIGHWAY_ENV = (">=1.10", "<1.13")
"""highway-env releases whose ``Road`` behaviour this module reproduces."""

_REL_TOL = 1e-12
"""Relative rounding bound of the vectorised coordinates [m per m of |Δx| + |Δy|]."""

_SMALL_TABLE = 24
"""Up to this many snapshot rows a lane's neighbour table is built with Python floats."""

_SMALL_COLLISIONS = 24
"""Up to this many vehicles and objects the collision phases run on Python floats."""

_COLLISION_TOL = 1e-9
"""Slack of the collision broad phase [m]; rounding of ``np.linalg.norm`` is ≲ 1e-11 m."""

_SAT_TOL = 1e-6
"""Slack of the collision narrow phase [m]; the stock polygon projections round at ≲ 1e-10 m."""

_CONNECTED_LANES = (
    "neighbour_vehicles_connected_lanes" in inspect.signature(Road.__init__).parameters
)
"""Whether the installed ``Road.neighbour_vehicles`` knows the connected-lanes option (1.12+)."""


def _check_version() -> None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = (int(p) for p in version("highway-env").split(".")[:2])
    except (PackageNotFoundError, ValueError):  # pragma: no cover - source checkouts
        return
    if not (1, 10) <= (major, minor) < (1, 13):  # pragma: no cover - depends on the install
        warnings.warn(
            f"socialrow.envs.fast_road reproduces highway-env {SUPPORTED_HIGHWAY_ENV}, "
            f"found {major}.{minor}; run tests/envs/test_fast_road_parity.py",
            stacklevel=3,
        )


_check_version()


_SQRT: dict[float, np.float64] = {}
"""``np.sqrt`` of the IDM comfort products seen so far (a handful of constants)."""


def _clip(x: Any, low: float, high: float) -> np.float64:
    """``np.clip`` of a scalar, without its ≈3 µs dispatch: ``min(max(x, low), high)``."""
    return np.float64(min(max(x, low), high))


def _kinematic_step(vehicle: Vehicle, dt: float) -> None:
    """``Vehicle.step(dt)`` with scalar arithmetic instead of 2-element arrays (same floats).

    Args:
        vehicle: a vehicle whose class does not override ``step``.
        dt: time step [s].
    """
    vehicle.clip_actions()
    action = vehicle.action
    delta_f = action["steering"]
    beta = np.arctan(1 / 2 * np.tan(delta_f))
    speed = vehicle.speed
    heading = vehicle.heading
    position = vehicle.position
    # position += speed * [cos, sin](heading + beta) * dt, element by element as NumPy does
    x = position[0] + speed * np.cos(heading + beta) * dt
    y = position[1] + speed * np.sin(heading + beta) * dt
    position[0] = x
    position[1] = y
    if vehicle.impact is not None:
        vehicle.position += vehicle.impact
        vehicle.crashed = True
        vehicle.impact = None
    vehicle.heading += speed * np.sin(beta) / (vehicle.LENGTH / 2) * dt
    vehicle.speed += action["acceleration"] * dt
    vehicle.on_state_update()


def _kinematic_steps(vehicles: Sequence[Vehicle], dt: float) -> None:
    """:func:`_kinematic_step` of several vehicles, each ufunc called once on all of them.

    A vehicle's step reads and writes only its own state, so the order does not matter; the
    per-element arithmetic is that of :func:`_kinematic_step` (see :func:`_batched_ufuncs_exact`).
    """
    n = len(vehicles)
    steering = np.empty(n)
    heading = np.empty(n)
    for k, vehicle in enumerate(vehicles):
        vehicle.clip_actions()
        steering[k] = vehicle.action["steering"]
        heading[k] = vehicle.heading
    beta = np.arctan(1 / 2 * np.tan(steering))
    cos_course = np.cos(heading + beta)
    sin_course = np.sin(heading + beta)
    sin_beta = np.sin(beta)
    for k, vehicle in enumerate(vehicles):
        speed = vehicle.speed
        position = vehicle.position
        x = position[0] + speed * cos_course[k] * dt
        y = position[1] + speed * sin_course[k] * dt
        position[0] = x
        position[1] = y
        if vehicle.impact is not None:
            vehicle.position += vehicle.impact
            vehicle.crashed = True
            vehicle.impact = None
        vehicle.heading += speed * sin_beta[k] / (vehicle.LENGTH / 2) * dt
        vehicle.speed += vehicle.action["acceleration"] * dt
    # Vehicle.on_state_update, with the nearest lanes of the road's vehicles in one batch.
    lanes: list[LaneIndex | None] = [None] * n
    road = vehicles[0].road
    if road is not None and isinstance(road.network, FastRoadNetwork):
        mine = [k for k, v in enumerate(vehicles) if v.road is road]
        found = road.network.closest_lane_indices(
            np.array([vehicles[k].position for k in mine], dtype=np.float64).reshape(-1, 2),
            np.array([vehicles[k].heading for k in mine], dtype=np.float64),
        )
        for k, lane_index in zip(mine, found, strict=True):
            lanes[k] = lane_index
    for vehicle, lane_index in zip(vehicles, lanes, strict=True):
        if lane_index is None or not vehicle.road:
            vehicle.on_state_update()
            continue
        vehicle.lane_index = lane_index
        vehicle.lane = vehicle.road.network.get_lane(lane_index)
        if vehicle.road.record_history:
            vehicle.history.appendleft(vehicle.create_from(vehicle))


_PLAIN_KINEMATICS: dict[type, bool] = {}


def _plain_kinematics(cls: type) -> bool:
    """Whether ``cls`` moves with the stock ``Vehicle.step`` (``IDMVehicle``'s timer aside)."""
    known = _PLAIN_KINEMATICS.get(cls)
    if known is None:
        known = cls in (IDMVehicle, MDPVehicle, ControlledVehicle, Vehicle) or (
            issubclass(cls, Vehicle)
            and getattr(cls, "step", None) is Vehicle.step
            and getattr(cls, "clip_actions", None) is Vehicle.clip_actions
            and getattr(cls, "on_state_update", None) is Vehicle.on_state_update
        )
        _PLAIN_KINEMATICS[cls] = known
    return known


def _is_plain_straight(lane: AbstractLane) -> bool:
    """Whether ``lane`` uses ``StraightLane``'s own coordinate, width and distance formulas."""
    cls = type(lane)
    return (
        isinstance(lane, StraightLane)
        and cls.local_coordinates is StraightLane.local_coordinates
        and cls.width_at is StraightLane.width_at
        and cls.heading_at is StraightLane.heading_at
        and cls.on_lane is AbstractLane.on_lane
        and cls.distance_with_heading is AbstractLane.distance_with_heading
        and cls.distance is AbstractLane.distance
        and cls.local_angle is AbstractLane.local_angle
    )


_STOCK_MOTION_CLASSES: dict[type, bool] = {}


def _stock_motion(cls: type) -> bool:
    """Whether ``cls`` has the stock ``direction`` and ``velocity`` properties."""
    known = _STOCK_MOTION_CLASSES.get(cls)
    if known is None:
        velocity = getattr(cls, "velocity", None)
        known = getattr(cls, "direction", None) is RoadObject.direction and (
            velocity is RoadObject.velocity or velocity is Vehicle.velocity
        )
        _STOCK_MOTION_CLASSES[cls] = known
    return known


_STOCK_COLLISION_CLASSES: dict[type, bool] = {}


def _stock_collisions(obj: RoadObject) -> bool:
    """Whether ``obj.handle_collisions`` is the stock one, with its spherical pre-check."""
    cls = type(obj)
    known = _STOCK_COLLISION_CLASSES.get(cls)
    if known is None:
        known = (
            getattr(cls, "handle_collisions", None) is RoadObject.handle_collisions
            and getattr(cls, "_is_colliding", None) is RoadObject._is_colliding
        )
        _STOCK_COLLISION_CLASSES[cls] = known
    return known


_STOCK_SHAPE_CLASSES: dict[type, bool] = {}


def _stock_shape(obj: RoadObject) -> bool:
    """Whether ``obj`` is the stock rectangle: stock ``polygon``, ``direction``, ``velocity``."""
    cls = type(obj)
    known = _STOCK_SHAPE_CLASSES.get(cls)
    if known is None:
        known = (
            getattr(cls, "polygon", None) is RoadObject.polygon
            and getattr(cls, "direction", None) is RoadObject.direction
            and getattr(cls, "velocity", None) in (RoadObject.velocity, Vehicle.velocity)
        )
        _STOCK_SHAPE_CLASSES[cls] = known
    return known


_VECDOT_EXACT: bool | None = None


_BATCHED_EXACT: bool | None = None


def _batched_ufuncs_exact() -> bool:
    """Whether the ufuncs of the IDM/steering/kinematics formulas give, on an array, exactly
    what they give on each element alone (as the stock code calls them), on this install.

    NumPy's SIMD kernels (e.g. AVX-512 ``power``/``arcsin``, which differ from libm by an ulp)
    run the same per-element code for one element and for many; checked once on random
    inputs, and the batched paths are used only when it holds.
    """
    global _BATCHED_EXACT
    if _BATCHED_EXACT is None:
        rng = np.random.default_rng(2024)
        x = rng.uniform(-1.0, 1.0, 257)
        base = rng.uniform(0.0, 3.0, 257)
        angle = rng.uniform(-4.0, 4.0, 257)
        checks = (
            (np.arcsin, (x,)),
            (np.arctan, (angle,)),
            (np.tan, (x,)),
            (np.cos, (angle,)),
            (np.sin, (angle,)),
            (np.power, (base, 4.0)),
            (np.power, (x, 2)),
        )
        exact = True
        for func, args in checks:
            batched = func(*args)
            single = [func(float(v), *args[1:]) for v in args[0].tolist()]
            exact &= bool(np.array_equal(batched, np.array(single), equal_nan=True))
        _BATCHED_EXACT = exact
    return _BATCHED_EXACT


def _vecdot_exact() -> bool:
    """Whether ``np.vecdot`` over rows is bit-equal to ``np.dot`` of each row, on this install.

    Both reach the same BLAS ``ddot`` (NumPy's ``DOUBLE_dot``); checked once on random
    positions and directions, so the exact paths never depend on that being true.
    """
    global _VECDOT_EXACT
    if _VECDOT_EXACT is None:
        vecdot = getattr(np, "vecdot", None)  # NumPy >= 2.0
        exact = callable(vecdot)
        if callable(vecdot):
            rng = np.random.default_rng(12345)
            rows = rng.uniform(-1e5, 1e5, (256, 2)) * rng.choice([1e-3, 1.0], (256, 1))
            for angle in rng.uniform(-np.pi, np.pi, 4):
                unit = np.array([np.cos(angle), np.sin(angle)])
                reference = np.array([np.dot(row, unit) for row in rows])
                if not np.array_equal(vecdot(rows, unit), reference):
                    exact = False
                    break
        _VECDOT_EXACT = exact
    return _VECDOT_EXACT


# ---------------------------------------------------------------------------------------- network
class _NetworkTable:
    """Lane table of a network, in ``graph`` order.

    Attributes:
        indexes: every lane index.
        straight: per lane ``(start x, start y, direction x, y, lateral x, y, length, heading)``
            [m, rad] when every lane is a plain ``StraightLane``, else ``None``.
        extent: max of ``|start x| + |start y| + length`` over the lanes [m].
    """

    __slots__ = ("extent", "indexes", "straight")

    def __init__(
        self, indexes: list[LaneIndex], straight: list[tuple[float, ...]] | None, extent: float
    ) -> None:
        self.indexes = indexes
        self.straight = straight
        self.extent = extent


class FastRoadNetwork(RoadNetwork):
    """A ``RoadNetwork`` whose ``get_closest_lane_index`` is fast on straight lanes.

    The answer is the stock one (the first lane of minimal ``distance_with_heading``, in
    ``graph`` order); distances to plain ``StraightLane`` s are computed with Python floats and
    used only when the best lane beats every other by more than their rounding bounds, otherwise
    the stock method decides. Other lane types always use their own ``distance_with_heading``.
    """

    def __init__(self) -> None:
        super().__init__()
        self._lane_table: _NetworkTable | None = None

    @classmethod
    def wrap(cls, network: RoadNetwork) -> FastRoadNetwork:
        """A ``FastRoadNetwork`` sharing ``network.graph`` (the same dict, not a copy).

        Args:
            network: any road network; returned unchanged if already a ``FastRoadNetwork``.
        """
        if isinstance(network, FastRoadNetwork):
            return network
        fast = cls()
        fast.__dict__.update(network.__dict__)
        fast._lane_table = None
        return fast

    def invalidate(self) -> None:
        """Forget the cached lane table (call after editing ``graph`` directly)."""
        self._lane_table = None

    def add_lane(self, _from: str, _to: str, lane: AbstractLane) -> None:
        """Add a lane (see ``RoadNetwork.add_lane``) and invalidate the lane table."""
        super().add_lane(_from, _to, lane)
        self._lane_table = None

    def _build_lane_table(self) -> _NetworkTable:
        indexes: list[LaneIndex] = []
        straight: list[tuple[float, ...]] = []
        others: list[AbstractLane] = []
        extent = 0.0
        for _from, to_dict in self.graph.items():
            for _to, lanes in to_dict.items():
                for _id, lane in enumerate(lanes):
                    indexes.append((_from, _to, _id))
                    if _is_plain_straight(lane):
                        row = (
                            float(lane.start[0]),
                            float(lane.start[1]),
                            float(lane.direction[0]),
                            float(lane.direction[1]),
                            float(lane.direction_lateral[0]),
                            float(lane.direction_lateral[1]),
                            float(lane.length),
                            float(lane.heading),
                        )
                        straight.append(row)
                        extent = max(extent, abs(row[0]) + abs(row[1]) + row[6])
                    else:
                        others.append(lane)
        table = _NetworkTable(indexes, straight if not others else None, extent)
        self._lane_table = table
        return table

    def closest_lane_indices(
        self, positions: np.ndarray, headings: np.ndarray
    ) -> list[LaneIndex | None]:
        """:meth:`get_closest_lane_index` of many ``(position, heading)`` at once.

        The per-element arithmetic and certification of the scalar method on ``(K, L)``
        arrays; ``None`` where the scalar method would ask the stock code (near ties, NaN,
        non-straight networks): the caller asks :meth:`get_closest_lane_index` for those.

        Args:
            positions: ``(K, 2)`` world positions [m].
            headings: ``(K,)`` heading angles [rad].
        """
        table = self._lane_table if self._lane_table is not None else self._build_lane_table()
        k = positions.shape[0]
        if not table.straight or len(table.straight) < 2 or k == 0:
            return [None] * k
        lanes = np.array(table.straight, dtype=np.float64)  # (L, 8)
        sx, sy, dx, dy, lx, ly, length, lane_heading = (lanes[:, c] for c in range(8))
        x, y = positions[:, 0:1], positions[:, 1:2]
        ex = x - sx
        ey = y - sy
        along = ex * dx + ey * dy
        d = (
            np.abs(ex * lx + ey * ly)
            + np.maximum(along - length, 0.0)
            + np.maximum(0.0 - along, 0.0)
        )
        pi, tau = np.pi, 2 * np.pi
        d = d + np.abs(((headings[:, None] - lane_heading + pi) % tau) - pi)
        best = np.argmin(d, axis=1)
        two = np.sort(d, axis=1)[:, :2]
        d_best, d_second = two[:, 0], two[:, 1]
        b0 = 4 * _REL_TOL * (1.0 + np.abs(positions[:, 0]) + np.abs(positions[:, 1]) + table.extent)
        certified = (d_second - d_best > 2 * b0 + 4 * _REL_TOL * (d_best + d_second)) & ~np.isnan(
            d
        ).any(axis=1)
        indexes = table.indexes
        return [
            indexes[b] if ok else None
            for b, ok in zip(best.tolist(), certified.tolist(), strict=True)
        ]

    def get_closest_lane_index(
        self, position: np.ndarray, heading: float | None = None
    ) -> LaneIndex:
        """The index of the lane closest to a world position (as ``RoadNetwork``).

        Args:
            position: world position, shape (2,) [m].
            heading: heading angle [rad], or ``None`` to ignore headings.

        Returns:
            ``(from, to, id)`` of the closest lane; ties go to the first lane in ``graph`` order.
        """
        table = self._lane_table if self._lane_table is not None else self._build_lane_table()
        lanes = table.straight
        if not lanes or len(lanes) < 2:  # other lane types, or nothing to choose from
            return super().get_closest_lane_index(position, heading)
        x = float(position[0])
        y = float(position[1])
        h = None if heading is None else float(heading)
        pi, tau = np.pi, 2 * np.pi
        last_heading = angle = float("nan")
        best = 0
        d_best = d_second = float("inf")
        for k, (sx, sy, dx, dy, lx, ly, length, lane_heading) in enumerate(lanes):
            ex = x - sx
            ey = y - sy
            s = ex * dx + ey * dy
            d = abs(ex * lx + ey * ly) + max(s - length, 0.0) + max(0.0 - s, 0.0)
            if h is not None:
                if lane_heading != last_heading:
                    last_heading = lane_heading
                    angle = abs(((h - lane_heading + pi) % tau) - pi)
                d += angle
            if d != d:  # NaN: np.argmin would pick it, let the stock code do so
                return super().get_closest_lane_index(position, heading)
            if d < d_best:
                d_second = d_best
                d_best = d
                best = k
            elif d < d_second:
                d_second = d
        # |fast − stock| ≤ b0 + c·d for every lane (rounding of two 2-term dots and four sums)
        b0 = 4 * _REL_TOL * (1.0 + abs(x) + abs(y) + table.extent)
        if d_second - d_best > 2 * b0 + 4 * _REL_TOL * (d_best + d_second):
            return table.indexes[best]
        return super().get_closest_lane_index(position, heading)  # near tie: stock decides


# ------------------------------------------------------------------------------------------- road
class _LaneCoords:
    """Local coordinates of every snapshot row on one lane.

    Attributes:
        s, lat: longitudinal and lateral coordinates, shape (K,) [m].
        s_list, r_list: the same as Python floats.
        exact: whether they equal ``lane.local_coordinates`` bit for bit.
        delta: bound on ``|value - stock value|`` [m] (0 when computed by the lane itself).
    """

    __slots__ = ("delta", "exact", "lat", "r_list", "s", "s_list")

    def __init__(self, lane: AbstractLane, positions: np.ndarray) -> None:
        n = positions.shape[0]
        if _is_plain_straight(lane) and n:
            diff = np.ascontiguousarray(positions - lane.start)
            direction = np.ascontiguousarray(lane.direction, dtype=np.float64)
            lateral = np.ascontiguousarray(lane.direction_lateral, dtype=np.float64)
            self.exact = _vecdot_exact()
            if self.exact:  # the very BLAS dot of StraightLane.local_coordinates
                self.s = np.vecdot(diff, direction)
                self.lat = np.vecdot(diff, lateral)
            else:
                self.s = diff[:, 0] * direction[0] + diff[:, 1] * direction[1]
                self.lat = diff[:, 0] * lateral[0] + diff[:, 1] * lateral[1]
            self.delta = _REL_TOL * (1.0 + float(np.max(np.abs(diff).sum(axis=1))))
            if not np.isfinite(self.delta):
                self.delta = np.inf  # NaN positions: every decision goes to the stock code
        else:
            pairs = [lane.local_coordinates(p) for p in positions]
            self.s = np.array([p[0] for p in pairs], dtype=np.float64)
            self.lat = np.array([p[1] for p in pairs], dtype=np.float64)
            self.exact = True
            self.delta = 0.0
        self.s_list = self.s.tolist()
        self.r_list = self.lat.tolist()


class _LaneTable:
    """Neighbour-search data of one queried lane for one snapshot.

    Attributes:
        query_s: longitudinal coordinate on the queried lane of every snapshot row [m].
        values: sorted longitudinal coordinates of the vehicles on the lane (connected-lane
            offsets added) [m].
        members: the vehicles/objects of ``values``, same order.
        rows: their snapshot rows (= order in ``vehicles + objects``), same order.
        lanes: index into ``search`` of the lane each member matched, same order.
        search: ``(lane, offset [m])`` pairs searched, as the stock ``lanes_offsets``.
        tol: certification margin ``2δ`` [m]; 0 when every value is exact.
    """

    __slots__ = ("lanes", "members", "query_s", "rows", "search", "tol", "values")

    def __init__(
        self,
        query_s: list[float],
        values: list[float],
        members: list[RoadObject],
        rows: list[int],
        lanes: list[int],
        search: list[tuple[AbstractLane, float]],
        tol: float,
    ) -> None:
        self.query_s = query_s
        self.values = values
        self.members = members
        self.rows = rows
        self.lanes = lanes
        self.search = search
        self.tol = tol


class FastRoad(Road):
    """highway-env's ``Road``, bit-identical and without its quadratic work.

    Cached neighbour search, collision broad and narrow phases, and scalar transcriptions of the
    stock vehicles' ``act``/``step`` (see the module docstring). Same constructor as ``Road``;
    ``network`` is wrapped in a :class:`FastRoadNetwork` sharing its graph. Call
    :meth:`invalidate` after moving vehicles outside ``act()``/``step()``.
    """

    def __init__(
        self,
        network: RoadNetwork | None = None,
        vehicles: list[Any] | None = None,
        road_objects: list[RoadObject] | None = None,
        np_random: np.random.RandomState | None = None,
        record_history: bool = False,
        neighbour_vehicles_connected_lanes: bool = False,
    ) -> None:
        super().__init__(network, vehicles, road_objects, np_random, record_history)
        if network is not None:
            self.network = FastRoadNetwork.wrap(network)
        self.neighbour_vehicles_connected_lanes = neighbour_vehicles_connected_lanes
        self._epoch = 0
        self._snap_key: tuple[int, ...] | None = None
        self._objs: list[RoadObject] = []
        self._row_of: dict[int, int] = {}
        self._xs: list[float] = []
        self._ys: list[float] = []
        self._positions = np.zeros((0, 2))
        self._tables: dict[tuple[Any, bool], _LaneTable] = {}
        self._coords_of: dict[int, _LaneCoords] = {}
        self._motion: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._motion_rows: tuple[np.ndarray, np.ndarray] | None = None
        self._controlled: list[ControlledVehicle] | None = None

    @classmethod
    def from_road(cls, road: Road) -> FastRoad:
        """A ``FastRoad`` over the same network, vehicle list, objects and RNG as ``road``.

        Args:
            road: a plain ``highway_env.road.road.Road`` (subclasses such as
                ``RegulatedRoad`` add behaviour that FastRoad would drop, and are refused).

        Raises:
            TypeError: if ``road`` is not exactly a ``Road`` or a ``FastRoad``.
        """
        if isinstance(road, FastRoad):
            return road
        if type(road) is not Road:
            raise TypeError(f"FastRoad can only replace a plain Road, not {type(road).__name__}")
        fast = cls(
            network=road.network,
            road_objects=None,
            np_random=road.np_random,
            record_history=road.record_history,
            neighbour_vehicles_connected_lanes=getattr(
                road, "neighbour_vehicles_connected_lanes", False
            ),
        )
        fast.vehicles = road.vehicles  # same list objects: appends stay visible
        fast.objects = road.objects
        for obj in [*road.vehicles, *road.objects]:
            if getattr(obj, "road", None) is road:
                obj.road = fast
        return fast

    # ------------------------------------------------------------------------------ cache
    def invalidate(self) -> None:
        """Drop the position snapshot; the next neighbour query rebuilds it.

        Call after moving, adding or removing vehicles or objects outside ``act()``/``step()``
        (teleporting, recycling, in-place edits of ``position``) when neighbours are queried
        before the next ``act()``. ``act()`` and ``step()`` invalidate by themselves.
        """
        self._epoch += 1
        self._snap_key = None

    def _key(self) -> tuple[int, ...]:
        return (
            self._epoch,
            id(self.vehicles),
            len(self.vehicles),
            id(self.objects),
            len(self.objects),
        )

    def _snapshot(self) -> None:
        objs = [o for o in self.vehicles + self.objects if not isinstance(o, Landmark)]
        positions = np.array([o.position for o in objs], dtype=np.float64).reshape(-1, 2)
        self._objs = objs
        self._row_of = {id(o): k for k, o in enumerate(objs)}
        self._positions = np.ascontiguousarray(positions)
        self._xs = positions[:, 0].tolist()
        self._ys = positions[:, 1].tolist()
        self._tables = {}
        self._coords_of = {}
        self._motion = {}
        self._motion_rows = None
        self._controlled = None
        self._snap_key = self._key()

    def _lane_arrays(self, lane: AbstractLane) -> _LaneCoords:
        """Local coordinates of every snapshot row on ``lane`` (cached per snapshot)."""
        coords = self._coords_of.get(id(lane))
        if coords is None:
            coords = _LaneCoords(lane, self._positions)
            self._coords_of[id(lane)] = coords
        return coords

    def _coords(self, lane: AbstractLane, obj: RoadObject) -> tuple[float, float]:
        """``lane.local_coordinates(obj.position)``, bit-equal, from the snapshot when possible."""
        row = self._row_of.get(id(obj))
        if row is not None:
            coords = self._coords_of.get(id(lane))
            if coords is None:
                coords = self._lane_arrays(lane)
            if coords.exact:
                return coords.s_list[row], coords.r_list[row]
        return lane.local_coordinates(obj.position)

    def _search_lanes(
        self, lane: AbstractLane, lane_index: LaneIndex, connected: bool
    ) -> list[tuple[AbstractLane, float]]:
        """The stock ``lanes_offsets`` of ``Road.neighbour_vehicles`` (1.12)."""
        lanes_offsets: list[tuple[AbstractLane, float]] = [(lane, 0)]
        if connected:
            _from, _to, _id = lane_index
            for next_lanes in self.network.graph.get(_to, {}).values():
                if _id < len(next_lanes):
                    lanes_offsets.append((next_lanes[_id], lane.length))
                elif next_lanes:
                    lanes_offsets.append((next_lanes[0], lane.length))
            for to_dict in self.network.graph.values():
                if _from in to_dict:
                    prev_lanes = to_dict[_from]
                    if _id < len(prev_lanes):
                        prev_lane = prev_lanes[_id]
                    elif prev_lanes:
                        prev_lane = prev_lanes[0]
                    else:
                        continue
                    lanes_offsets.append((prev_lane, -prev_lane.length))
        return lanes_offsets

    @staticmethod
    def _exact_match(
        position: np.ndarray, search: list[tuple[AbstractLane, float]]
    ) -> tuple[float, int] | None:
        """Stock membership of one position: ``(s + offset, lane k)`` of the first lane it is on."""
        for k, (search_lane, offset) in enumerate(search):
            s_v, lat_v = search_lane.local_coordinates(position)
            if not search_lane.on_lane(position, s_v, lat_v, margin=1):
                continue
            s_v += offset
            return s_v, k
        return None

    def _build_table(
        self, lane: AbstractLane, lane_index: LaneIndex, connected: bool
    ) -> _LaneTable:
        search = self._search_lanes(lane, lane_index, connected)
        positions = self._positions
        n = positions.shape[0]
        if n <= _SMALL_TABLE:
            table = self._build_small_table(search)
            if table is not None:
                return table
        status = np.zeros((len(search), n), dtype=np.int8)  # 0 off, 1 on, 2 undecided
        values = np.zeros((len(search), n))
        delta = 0.0
        query_s: list[float] = []
        for k, (search_lane, offset) in enumerate(search):
            coords = self._lane_arrays(search_lane)
            if k == 0:
                query_s = coords.s_list
            if not n:
                continue
            if _is_plain_straight(search_lane):
                d = coords.delta + _REL_TOL * abs(offset)
                s, lat = coords.s, np.abs(coords.lat)
                half = search_lane.width / 2 + 1  # on_lane(margin=1)
                lo = -search_lane.VEHICLE_LENGTH
                hi = search_lane.length + search_lane.VEHICLE_LENGTH
                on = (lat <= half - d) & (s >= lo + d) & (s < hi - d)
                off = (lat > half + d) | (s < lo - d) | (s >= hi + d)
                status[k] = np.where(on, 1, np.where(off, 0, 2))
                delta = max(delta, d)
            else:
                for row in range(n):
                    status[k, row] = bool(
                        search_lane.on_lane(
                            positions[row], coords.s_list[row], coords.r_list[row], margin=1
                        )
                    )
            values[k] = coords.s + offset
        first = (status != 0).argmax(axis=0)
        first_status = status[first, np.arange(n)]
        rows_on = np.flatnonzero(first_status == 1)
        member_s = values[first[rows_on], rows_on].tolist()
        rows = rows_on.tolist()
        lanes = first[rows_on].tolist()
        for row in np.flatnonzero(first_status == 2).tolist():
            match = self._exact_match(positions[row], search)
            if match is not None:
                member_s.append(float(match[0]))
                rows.append(row)
                lanes.append(match[1])
        order = np.lexsort(
            (np.asarray(rows, dtype=np.int64), np.asarray(member_s, dtype=np.float64))
        ).tolist()
        return self._sorted_table(query_s, member_s, rows, lanes, order, search, delta)

    def _sorted_table(
        self,
        query_s: list[float],
        member_s: list[float],
        rows: list[int],
        lanes: list[int],
        order: list[int],
        search: list[tuple[AbstractLane, float]],
        delta: float,
    ) -> _LaneTable:
        """The lane table of the members in ``order`` (by ``s``, then snapshot row)."""
        sorted_rows = [rows[k] for k in order]
        return _LaneTable(
            query_s=query_s,
            values=[member_s[k] for k in order],
            members=[self._objs[r] for r in sorted_rows],
            rows=sorted_rows,
            lanes=[lanes[k] for k in order],
            search=search,
            tol=2.0 * delta,
        )

    def _build_small_table(self, search: list[tuple[AbstractLane, float]]) -> _LaneTable | None:
        """:meth:`_build_table` with Python floats, for a few vehicles (≈40 NumPy dispatches
        of ≈1 µs each cost more than the per-row work). Same comparisons on the same values,
        so the same table; ``None`` (use the array path) on NaN coordinates."""
        positions = self._positions
        n = positions.shape[0]
        status = [[0] * n for _ in search]  # 0 off, 1 on, 2 undecided
        values: list[list[float]] = []
        delta = 0.0
        query_s: list[float] = []
        for k, (search_lane, offset) in enumerate(search):
            coords = self._lane_arrays(search_lane)
            s_list, r_list = coords.s_list, coords.r_list
            if k == 0:
                query_s = s_list
            row_status = status[k]
            if _is_plain_straight(search_lane):
                d = coords.delta + _REL_TOL * abs(offset)
                half = search_lane.width / 2 + 1  # on_lane(margin=1)
                lo = -search_lane.VEHICLE_LENGTH
                hi = search_lane.length + search_lane.VEHICLE_LENGTH
                on_lat, off_lat = half - d, half + d
                on_lo, on_hi, off_lo, off_hi = lo + d, hi - d, lo - d, hi + d
                for row in range(n):
                    s_v, lat = s_list[row], abs(r_list[row])
                    if lat <= on_lat and s_v >= on_lo and s_v < on_hi:
                        row_status[row] = 1
                    elif not (lat > off_lat or s_v < off_lo or s_v >= off_hi):
                        row_status[row] = 2
                delta = max(delta, d)
            else:
                for row in range(n):
                    on = search_lane.on_lane(positions[row], s_list[row], r_list[row], margin=1)
                    row_status[row] = int(bool(on))
            values.append([s_v + offset for s_v in s_list])
        member_s: list[float] = []
        rows: list[int] = []
        lanes: list[int] = []
        n_search = len(search)
        for row in range(n):
            for k in range(n_search):
                first_status = status[k][row]
                if first_status == 1:
                    member_s.append(values[k][row])
                    rows.append(row)
                    lanes.append(k)
                elif first_status == 2:  # the stock loop decides this one
                    match = self._exact_match(positions[row], search)
                    if match is not None:
                        member_s.append(float(match[0]))
                        rows.append(row)
                        lanes.append(match[1])
                if first_status:
                    break
        if any(v != v for v in member_s):
            return None
        order = sorted(range(len(rows)), key=lambda i: (member_s[i], rows[i]))
        return self._sorted_table(query_s, member_s, rows, lanes, order, search, delta)

    # -------------------------------------------------------------------------- neighbours
    def neighbour_vehicles(
        self, vehicle: RoadObject, lane_index: LaneIndex | None = None
    ) -> tuple[RoadObject | None, RoadObject | None]:
        """The preceding and following vehicles of ``vehicle`` on a lane (as ``Road``).

        Args:
            vehicle: the vehicle whose neighbours are searched (need not be on the road).
            lane_index: the lane to search, ``vehicle.lane_index`` by default; the vehicle is
                projected on it.

        Returns:
            ``(front, rear)``, each ``None`` when there is none; identical to the stock answer.
        """
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        lane = self.network.get_lane(lane_index)
        if self._snap_key != self._key():
            self._snapshot()
        row = self._row_of.get(id(vehicle))
        if row is not None:
            pos = vehicle.position
            if pos[0] != self._xs[row] or pos[1] != self._ys[row]:  # moved without invalidate
                self._snapshot()
                row = self._row_of.get(id(vehicle))
        connected = bool(self.neighbour_vehicles_connected_lanes) and _CONNECTED_LANES
        try:
            key = (lane_index, connected)
            table = self._tables.get(key)
        except TypeError:  # unhashable lane index: stock path
            return super().neighbour_vehicles(vehicle, lane_index)
        if table is None:
            table = self._build_table(lane, lane_index, connected)
            self._tables[key] = table
        if row is not None:
            s = table.query_s[row]
        else:
            s = lane.local_coordinates(vehicle.position)[0]
        if s != s or table.tol == np.inf:  # NaN coordinates: stock path
            return super().neighbour_vehicles(vehicle, lane_index)
        return self._front(table, lane, vehicle, s), self._rear(table, lane, vehicle, s)

    def _front(
        self, table: _LaneTable, lane: AbstractLane, vehicle: RoadObject, s: float
    ) -> RoadObject | None:
        """Stock front: min ``s_v`` with ``s <= s_v``, the last in list order among ties."""
        values, members, tol = table.values, table.members, table.tol
        n = len(values)
        k = bisect_left(values, s - tol)
        candidates: list[int] = []
        s_next: float | None = None
        while k < n:
            value = values[k]
            if s_next is not None and value > s_next + tol:
                break
            if members[k] is not vehicle:
                candidates.append(k)
                if s_next is None and value >= s + tol:
                    s_next = value
            k += 1
        if not candidates:
            return None
        if len(candidates) == 1 and s_next is not None:
            return members[candidates[0]]
        s_exact, exact = self._exact_values(table, lane, vehicle, candidates)
        s_front = v_front = None
        for s_v, v in exact:
            if s_exact <= s_v and (s_front is None or s_v <= s_front):
                s_front, v_front = s_v, v
        return v_front

    def _rear(
        self, table: _LaneTable, lane: AbstractLane, vehicle: RoadObject, s: float
    ) -> RoadObject | None:
        """Stock rear: max ``s_v`` with ``s_v < s``, the first in list order among ties."""
        values, members, tol = table.values, table.members, table.tol
        k = bisect_right(values, s + tol) - 1
        candidates: list[int] = []
        s_prev: float | None = None
        while k >= 0:
            value = values[k]
            if s_prev is not None and value < s_prev - tol:
                break
            if members[k] is not vehicle:
                candidates.append(k)
                if s_prev is None and value < s - tol:
                    s_prev = value
            k -= 1
        if not candidates:
            return None
        if len(candidates) == 1 and s_prev is not None:
            return members[candidates[0]]
        s_exact, exact = self._exact_values(table, lane, vehicle, candidates)
        s_rear = v_rear = None
        for s_v, v in exact:
            if s_v < s_exact and (s_rear is None or s_v > s_rear):
                s_rear, v_rear = s_v, v
        return v_rear

    @staticmethod
    def _exact_values(
        table: _LaneTable, lane: AbstractLane, vehicle: RoadObject, candidates: Sequence[int]
    ) -> tuple[float, list[tuple[float, RoadObject]]]:
        """Stock ``s`` of ``vehicle`` and stock ``s_v`` of candidates, in list order."""
        s = lane.local_coordinates(vehicle.position)[0]
        exact = []
        for k in sorted(candidates, key=table.rows.__getitem__):
            member = table.members[k]
            search_lane, offset = table.search[table.lanes[k]]
            s_v = search_lane.local_coordinates(member.position)[0]
            s_v += offset
            exact.append((s_v, member))
        return s, exact

    # ----------------------------------------------------------------------------- dynamics
    def act(self) -> None:
        """Decide the actions of every vehicle (as ``Road.act``), on a fresh snapshot.

        Vehicles whose class is exactly ``IDMVehicle`` run :meth:`_idm_act`, exactly
        ``MDPVehicle``/``ControlledVehicle`` :meth:`_controlled_act`: transcriptions of their
        stock ``act()`` that read coordinates, directions and velocities from the snapshot and
        clip with ``min``/``max`` instead of ``np.clip``; every other vehicle runs its own
        ``act()``, in list order as the stock road. Vehicles' ``act`` must not move vehicles
        (none does in highway-env).
        """
        self.invalidate()
        self._snapshot()
        batched = _batched_ufuncs_exact()
        pending: list[tuple[IDMVehicle, Any, Any, bool]] = []
        for vehicle in self.vehicles:
            cls = type(vehicle)
            if cls is IDMVehicle and vehicle.road is self:
                if batched:
                    self._idm_decide(vehicle, pending)
                else:
                    self._idm_act(vehicle)
            elif (cls is MDPVehicle or cls is ControlledVehicle) and vehicle.road is self:
                self._controlled_act(vehicle)
            else:
                vehicle.act()
        if pending:
            self._idm_controls(pending)

    def _controlled_act(self, v: ControlledVehicle) -> None:
        """``MDPVehicle.act()`` / ``ControlledVehicle.act()`` without a new high-level action."""
        self._follow_road(v)
        action = {
            "steering": self._steering_control(v, v.target_lane_index),
            "acceleration": v.speed_control(v.target_speed),
        }
        action["steering"] = _clip(action["steering"], -v.MAX_STEERING_ANGLE, v.MAX_STEERING_ANGLE)
        v.action = action  # Vehicle.act(self, action)

    # IDMVehicle.act, transcribed. Each helper names the stock method it reproduces; ``v`` is
    # the deciding vehicle (stock ``self``), whose parameters (DELTA, COMFORT_ACC_MAX, …) are
    # used even when the ego of an acceleration is another vehicle, as in the stock code.
    def _idm_act(self, v: IDMVehicle) -> None:
        """``IDMVehicle.act()``."""
        if v.crashed:
            return
        action: dict[str, Any] = {}
        self._follow_road(v)
        if v.enable_lane_change:
            self._change_lane_policy(v)
        steering = self._steering_control(v, v.target_lane_index)
        action["steering"] = _clip(steering, -v.MAX_STEERING_ANGLE, v.MAX_STEERING_ANGLE)
        front_vehicle, _ = self.neighbour_vehicles(v, v.lane_index)
        action["acceleration"] = self._acceleration(v, v, front_vehicle)
        if v.lane_index != v.target_lane_index:
            front_vehicle, _ = self.neighbour_vehicles(v, v.target_lane_index)
            target_idm_acceleration = self._acceleration(v, v, front_vehicle)
            action["acceleration"] = min(action["acceleration"], target_idm_acceleration)
        action["acceleration"] = _clip(action["acceleration"], -v.ACC_MAX, v.ACC_MAX)
        v.action = action  # Vehicle.act(self, action)

    def _idm_decide(self, v: IDMVehicle, pending: list[tuple[IDMVehicle, Any, Any, bool]]) -> None:
        """The decisions of ``IDMVehicle.act()`` (road following, lane change, front vehicles).

        They run in list order, as the stock loop (a lane change reads the targets other
        vehicles chose before it); the steering and acceleration *values*, which depend only
        on the snapshot and on the vehicle's own decision, follow in :meth:`_idm_controls`.
        """
        if v.crashed:
            return
        self._follow_road(v)
        if v.enable_lane_change:
            self._change_lane_policy(v)
        front_vehicle, _ = self.neighbour_vehicles(v, v.lane_index)
        target_front = None
        changing = v.lane_index != v.target_lane_index
        if changing:
            target_front, _ = self.neighbour_vehicles(v, v.target_lane_index)
        pending.append((v, front_vehicle, target_front, changing))

    def _idm_controls(self, pending: Sequence[tuple[IDMVehicle, Any, Any, bool]]) -> None:
        """``IDMVehicle.act()``'s steering and acceleration for every decided vehicle at once.

        The stock formulas element by element (``steering_control``; ``acceleration`` for the
        front vehicle of the current lane and, during a lane change, of the target lane), with
        each NumPy ufunc called once on the arrays of all vehicles instead of once per
        vehicle: ~6 scalar ufunc dispatches of ≈1 µs per vehicle become ~12 per road.
        """
        n = len(pending)
        # Steering: the scalar part of steering_control, then its ufuncs on arrays.
        future_heading = np.empty(n)
        asin_arg = np.empty(n)
        speed = np.empty(n)
        heading = np.empty(n)
        half_length = np.empty(n)
        kp_heading = np.empty(n)
        max_steering = np.empty(n)
        for k, (v, _, _, _) in enumerate(pending):
            target_lane = self.network.get_lane(v.target_lane_index)
            lane_s, lane_lat = self._coords(target_lane, v)
            future_heading[k] = target_lane.heading_at(lane_s + v.speed * v.TAU_PURSUIT)
            asin_arg[k] = _clip(-v.KP_LATERAL * lane_lat / utils.not_zero(v.speed), -1, 1)
            speed[k] = utils.not_zero(v.speed)
            heading[k] = v.heading
            half_length[k] = v.LENGTH / 2
            kp_heading[k] = v.KP_HEADING
            max_steering[k] = v.MAX_STEERING_ANGLE
        quarter = np.pi / 4
        heading_ref = future_heading + np.minimum(
            np.maximum(np.arcsin(asin_arg), -quarter), quarter
        )
        heading_rate = kp_heading * utils.wrap_to_pi(heading_ref - heading)
        slip = np.arcsin(np.minimum(np.maximum(half_length / speed * heading_rate, -1), 1))
        steering = np.minimum(np.maximum(np.arctan(2 * np.tan(slip)), -max_steering), max_steering)

        # Acceleration: one row per (vehicle, front vehicle) pair, current lane then target.
        pairs: list[tuple[IDMVehicle, Any]] = [(v, front) for v, front, _, _ in pending]
        pairs += [(v, front) for v, _, front, changing in pending if changing]
        m = len(pairs)
        free_base = np.empty(m)
        delta = np.empty(m)
        comfort = np.empty(m)
        gap_ratio = np.zeros(m)
        has_front = np.zeros(m, dtype=bool)
        # desired_gap on arrays for the pairs whose rows are in the snapshot: (k, ego, front)
        gap_rows: list[tuple[int, int, int]] = []
        gap_terms = np.empty((m, 4))  # d0, speed, tau, sqrt(ab) per pair
        distance = np.empty(m)
        exact_dot = _vecdot_exact()
        for k, (v, front) in enumerate(pairs):
            target_speed = getattr(v, "target_speed", 0)
            if v.lane and v.lane.speed_limit is not None:
                target_speed = _clip(target_speed, 0, v.lane.speed_limit)
            free_base[k] = max(v.speed, 0) / abs(utils.not_zero(target_speed))
            delta[k] = v.DELTA
            comfort[k] = v.COMFORT_ACC_MAX
            if front:
                has_front[k] = True
                d = self._lane_distance(v, front)
                ego_row = self._row_of.get(id(v))
                front_row = self._row_of.get(id(front))
                if (
                    exact_dot
                    and ego_row is not None
                    and front_row is not None
                    and _stock_motion(type(front))
                ):
                    gap_rows.append((k, ego_row, front_row))
                    distance[k] = d
                    gap_terms[k] = (v.DISTANCE_WANTED, v.speed, v.TIME_WANTED, self._root(v))
                else:
                    gap_ratio[k] = self._desired_gap(v, v, front) / utils.not_zero(d)
        if gap_rows:
            rows = np.array(gap_rows, dtype=np.int64)
            k_rows, ego_rows, front_rows = rows[:, 0], rows[:, 1], rows[:, 2]
            directions, velocities = self._all_motion()
            dv = np.vecdot(velocities[ego_rows] - velocities[front_rows], directions[ego_rows])
            d0, ego_speed, tau, root = gap_terms[k_rows].T
            gap = d0 + ego_speed * tau + ego_speed * dv / (2 * root)
            dist = distance[k_rows]  # utils.not_zero, element by element:
            safe = np.where(np.abs(dist) > 1e-2, dist, np.where(dist >= 0, 1e-2, -1e-2))
            gap_ratio[k_rows] = gap / safe
        acceleration = comfort * (1 - np.power(free_base, delta))
        interaction = comfort * np.power(gap_ratio, 2)
        acceleration = np.where(has_front, acceleration - interaction, acceleration)

        target_row = n
        for k, (v, _, _, changing) in enumerate(pending):
            value = acceleration[k]
            if changing:
                value = min(value, acceleration[target_row])
                target_row += 1
            v.action = {  # Vehicle.act(self, action)
                "steering": _clip(float(steering[k]), -v.MAX_STEERING_ANGLE, v.MAX_STEERING_ANGLE),
                "acceleration": _clip(value, -v.ACC_MAX, v.ACC_MAX),
            }

    def _follow_road(self, v: ControlledVehicle) -> None:
        """``ControlledVehicle.follow_road()``."""
        lane = self.network.get_lane(v.target_lane_index)
        if type(lane).after_end is AbstractLane.after_end:
            after_end = self._coords(lane, v)[0] > lane.length - lane.VEHICLE_LENGTH / 2
        else:
            after_end = lane.after_end(v.position)
        if after_end:
            v.target_lane_index = self.network.next_lane(
                v.target_lane_index, route=v.route, position=v.position, np_random=self.np_random
            )

    def _steering_control(self, v: ControlledVehicle, target_lane_index: LaneIndex) -> float:
        """``ControlledVehicle.steering_control(target_lane_index)`` [rad]."""
        target_lane = self.network.get_lane(target_lane_index)
        lane_coords = self._coords(target_lane, v)
        lane_next_coords = lane_coords[0] + v.speed * v.TAU_PURSUIT
        lane_future_heading = target_lane.heading_at(lane_next_coords)
        lateral_speed_command = -v.KP_LATERAL * lane_coords[1]
        heading_command = np.arcsin(_clip(lateral_speed_command / utils.not_zero(v.speed), -1, 1))
        heading_ref = lane_future_heading + _clip(heading_command, -np.pi / 4, np.pi / 4)
        heading_rate_command = v.KP_HEADING * utils.wrap_to_pi(heading_ref - v.heading)
        slip_angle = np.arcsin(
            _clip(v.LENGTH / 2 / utils.not_zero(v.speed) * heading_rate_command, -1, 1)
        )
        steering_angle = np.arctan(2 * np.tan(slip_angle))
        steering_angle = _clip(steering_angle, -v.MAX_STEERING_ANGLE, v.MAX_STEERING_ANGLE)
        return float(steering_angle)

    def _acceleration(self, v: IDMVehicle, ego: Any, front_vehicle: Any) -> float:
        """``v.acceleration(ego_vehicle=ego, front_vehicle=front_vehicle)`` [m/s²]."""
        if not ego or not isinstance(ego, Vehicle):
            return 0
        ego_target_speed = getattr(ego, "target_speed", 0)
        if ego.lane and ego.lane.speed_limit is not None:
            ego_target_speed = _clip(ego_target_speed, 0, ego.lane.speed_limit)
        acceleration = v.COMFORT_ACC_MAX * (
            1
            - np.power(
                max(ego.speed, 0) / abs(utils.not_zero(ego_target_speed)),
                v.DELTA,
            )
        )
        if front_vehicle:
            d = self._lane_distance(ego, front_vehicle)
            acceleration -= v.COMFORT_ACC_MAX * np.power(
                self._desired_gap(v, ego, front_vehicle) / utils.not_zero(d), 2
            )
        return acceleration

    def _lane_distance(self, ego: RoadObject, other: RoadObject) -> float:
        """``ego.lane_distance_to(other)`` [m]."""
        if type(ego).lane_distance_to is not RoadObject.lane_distance_to:
            return ego.lane_distance_to(other)
        if not other:
            return np.nan
        lane = ego.lane
        return self._coords(lane, other)[0] - self._coords(lane, ego)[0]

    def _motion_of(self, obj: RoadObject) -> tuple[np.ndarray, np.ndarray]:
        """``(obj.direction, obj.velocity)``, computed once per snapshot."""
        key = id(obj)
        motion = self._motion.get(key)
        if motion is None:
            row = self._row_of.get(key)
            if row is not None and _stock_motion(type(obj)) and _batched_ufuncs_exact():
                directions, velocities = self._all_motion()
                motion = (directions[row], velocities[row])
            else:
                motion = (obj.direction, obj.velocity)
            if row is not None:  # alive in the snapshot: its id cannot be reused
                self._motion[key] = motion
        return motion

    def _all_motion(self) -> tuple[np.ndarray, np.ndarray]:
        """Stock ``direction`` and ``velocity`` of every snapshot row, (K, 2) each, computed
        with one ``cos``/``sin`` call (rows of classes overriding them are not to be used)."""
        if self._motion_rows is None:
            heading = np.array([o.heading for o in self._objs], dtype=np.float64)
            speed = np.array([o.speed for o in self._objs], dtype=np.float64)
            directions = np.stack([np.cos(heading), np.sin(heading)], axis=1)
            self._motion_rows = (directions, speed[:, None] * directions)
        return self._motion_rows

    @staticmethod
    def _root(v: IDMVehicle) -> np.float64:
        """``np.sqrt(-COMFORT_ACC_MAX · COMFORT_ACC_MIN)`` of ``v`` (cached per value)."""
        ab = -v.COMFORT_ACC_MAX * v.COMFORT_ACC_MIN
        root = _SQRT.get(ab)
        if root is None:
            root = _SQRT[ab] = np.sqrt(ab)
        return root

    def _desired_gap(self, v: IDMVehicle, ego: Any, front_vehicle: Any) -> float:
        """``v.desired_gap(ego, front_vehicle)`` (projected) [m]."""
        d0 = v.DISTANCE_WANTED
        tau = v.TIME_WANTED
        ab = -v.COMFORT_ACC_MAX * v.COMFORT_ACC_MIN
        ego_direction, ego_velocity = self._motion_of(ego)
        dv = np.dot(ego_velocity - self._motion_of(front_vehicle)[1], ego_direction)
        root = _SQRT.get(ab)
        if root is None:
            root = _SQRT[ab] = np.sqrt(ab)
        return d0 + ego.speed * tau + ego.speed * dv / (2 * root)

    def _controlled_vehicles(self) -> list[ControlledVehicle]:
        """The ``ControlledVehicle`` s of ``vehicles``, in order (cached per snapshot)."""
        if self._controlled is None:
            self._controlled = [w for w in self.vehicles if isinstance(w, ControlledVehicle)]
        return self._controlled

    def _change_lane_policy(self, v: IDMVehicle) -> None:
        """``IDMVehicle.change_lane_policy()``."""
        if v.lane_index != v.target_lane_index:
            if v.lane_index[:2] == v.target_lane_index[:2]:
                target = v.target_lane_index
                for w in self._controlled_vehicles():
                    if w is not v and w.lane_index != target and w.target_lane_index == target:
                        d = self._lane_distance(v, w)
                        d_star = self._desired_gap(v, v, w)
                        if 0 < d < d_star:
                            v.target_lane_index = v.lane_index
                            break
            return
        if not utils.do_every(v.LANE_CHANGE_DELAY, v.timer):
            return
        v.timer = 0
        for lane_index in self.network.side_lanes(v.lane_index):
            if not self._is_reachable(self.network.get_lane(lane_index), v):
                continue
            if np.abs(v.speed) < 1:
                continue
            if self._mobil(v, lane_index):
                v.target_lane_index = lane_index

    def _is_reachable(self, lane: AbstractLane, v: RoadObject) -> bool:
        """``lane.is_reachable_from(v.position)``."""
        if type(lane).is_reachable_from is not AbstractLane.is_reachable_from:
            return lane.is_reachable_from(v.position)
        if lane.forbidden:
            return False
        longitudinal, lateral = self._coords(lane, v)
        return bool(
            np.abs(lateral) <= 2 * lane.width_at(longitudinal)
            and 0 <= longitudinal < lane.length + lane.VEHICLE_LENGTH
        )

    def _mobil(self, v: IDMVehicle, lane_index: LaneIndex) -> bool:
        """``IDMVehicle.mobil(lane_index)``."""
        new_preceding, new_following = self.neighbour_vehicles(v, lane_index)
        new_following_a = self._acceleration(v, new_following, new_preceding)
        new_following_pred_a = self._acceleration(v, new_following, v)
        if new_following_pred_a < -v.LANE_CHANGE_MAX_BRAKING_IMPOSED:
            return False
        old_preceding, old_following = self.neighbour_vehicles(v)
        self_pred_a = self._acceleration(v, v, new_preceding)
        if v.route and v.route[0][2] is not None:
            if np.sign(lane_index[2] - v.target_lane_index[2]) != np.sign(
                v.route[0][2] - v.target_lane_index[2]
            ):
                return False
            elif self_pred_a < -v.LANE_CHANGE_MAX_BRAKING_IMPOSED:
                return False
        else:
            self_a = self._acceleration(v, v, old_preceding)
            old_following_a = self._acceleration(v, old_following, v)
            old_following_pred_a = self._acceleration(v, old_following, old_preceding)
            jerk = (
                self_pred_a
                - self_a
                + v.POLITENESS
                * (new_following_pred_a - new_following_a + old_following_pred_a - old_following_a)
            )
            if jerk < v.LANE_CHANGE_MIN_ACC_GAIN:
                return False
        return True

    def step(self, dt: float) -> None:
        """Step every vehicle, then handle collisions of broad-phase candidates (as ``Road``).

        Args:
            dt: time step [s].
        """
        vehicles = self.vehicles
        batched = _batched_ufuncs_exact()
        plain: list[Vehicle] = []
        for vehicle in vehicles:
            cls = type(vehicle)
            if cls is IDMVehicle:
                vehicle.timer += dt  # IDMVehicle.step
            elif not _plain_kinematics(cls):
                vehicle.step(dt)
                continue
            if batched:
                plain.append(vehicle)
            else:
                _kinematic_step(vehicle, dt)
        if plain:
            _kinematic_steps(plain, dt)
        self.invalidate()
        self._collisions(vehicles, self.objects, dt)

    @staticmethod
    def _collisions(vehicles: list[Any], objects: list[RoadObject], dt: float) -> None:
        """Call ``handle_collisions`` for every pair that can have an effect, in stock order.

        Broad phase: the stock spherical pre-check of ``RoadObject._is_colliding`` rejects a
        pair (i, j) when ``‖p_j − p_i‖ > (diag_i + diag_j)/2 + speed_i·dt``; narrow phase: the
        stock polygon test (``utils.are_polygons_intersecting``) has no effect either when the
        two rectangles, the first swept by the relative displacement, are separated along one
        of their four axes. Both are evaluated vectorised with a slack (``_COLLISION_TOL``, and
        ``_SAT_TOL`` for the narrow phase) so that only pairs the stock code provably leaves
        untouched are skipped. Vehicles overriding the collision methods keep every pair.
        """
        n = len(vehicles)
        if n == 0:
            return
        everything = vehicles + objects
        if len(everything) <= _SMALL_COLLISIONS:
            FastRoad._collisions_small(vehicles, everything, dt)
            return
        pos = np.array([o.position for o in everything], dtype=np.float64).reshape(-1, 2)
        diag = np.array([o.diagonal for o in everything], dtype=np.float64)
        speed_all = np.array([o.speed for o in everything], dtype=np.float64)
        px, py = pos[:, 0], pos[:, 1]
        reach = diag[:n] / 2 + speed_all[:n] * dt + _COLLISION_TOL  # own part of the radius
        dist = np.hypot(px[None, :] - px[:n, None], py[None, :] - py[:n, None]) * (1 - 1e-12)
        near = ~(dist > reach[:, None] + diag[None, :] / 2)  # NaN stays near
        near[:, :n] &= np.triu(np.ones((n, n), dtype=bool), k=1)
        full = np.array([not _stock_collisions(v) for v in vehicles])
        if full.any():
            near[full, :n] = np.triu(np.ones((n, n), dtype=bool), k=1)[full]
            near[full, n:] = True
        first, second = np.nonzero(near)  # row-major: i, then vehicles j > i, then objects
        if first.size == 0:
            return
        shaped = np.array([_stock_shape(o) for o in everything])
        testable = shaped[first] & shaped[second] & ~full[first]
        if testable.any():
            skip = np.zeros(first.size, dtype=bool)
            heading = np.array([o.heading for o in everything], dtype=np.float64)
            length = np.array([o.LENGTH for o in everything], dtype=np.float64)
            width = np.array([o.WIDTH for o in everything], dtype=np.float64)
            a, b = first[testable], second[testable]
            cos_h, sin_h = np.cos(heading), np.sin(heading)
            disp = (speed_all * dt)[:, None] * np.stack([cos_h, sin_h], axis=1)
            rel = disp[a] - disp[b]  # displacement of a relative to b [m]
            centre = pos[b] - pos[a]
            separated = np.zeros(a.size, dtype=bool)
            for owner in (a, b):
                for ex, ey in ((cos_h[owner], sin_h[owner]), (-sin_h[owner], cos_h[owner])):
                    half_a = 0.5 * (
                        length[a] * np.abs(cos_h[a] * ex + sin_h[a] * ey)
                        + width[a] * np.abs(-sin_h[a] * ex + cos_h[a] * ey)
                    )
                    half_b = 0.5 * (
                        length[b] * np.abs(cos_h[b] * ex + sin_h[b] * ey)
                        + width[b] * np.abs(-sin_h[b] * ex + cos_h[b] * ey)
                    )
                    c = centre[:, 0] * ex + centre[:, 1] * ey  # b's centre seen from a
                    v = rel[:, 0] * ex + rel[:, 1] * ey
                    gap = np.maximum(
                        (c - half_b) - (half_a + np.maximum(v, 0.0)),
                        (-half_a + np.minimum(v, 0.0)) - (c + half_b),
                    )
                    separated |= gap > _SAT_TOL
            skip[np.flatnonzero(testable)] = separated
            first, second = first[~skip], second[~skip]
        for i, j in zip(first.tolist(), second.tolist(), strict=True):
            everything[i].handle_collisions(everything[j], dt)

    @staticmethod
    def _collisions_small(vehicles: list[Any], everything: list[Any], dt: float) -> None:
        """:meth:`_collisions` with Python floats for a few objects (its ≈70 NumPy calls cost
        more than the pairs): the same broad and narrow phase with the same slack, so the same
        pairs reach the stock ``handle_collisions``, in the same order."""
        n, m = len(vehicles), len(everything)
        px = [float(o.position[0]) for o in everything]
        py = [float(o.position[1]) for o in everything]
        diag = [float(o.diagonal) for o in everything]
        speed = [float(o.speed) for o in everything]
        heading = [float(o.heading) for o in everything]
        shaped = [_stock_shape(o) for o in everything]
        cos_h = [math.cos(h) for h in heading]
        sin_h = [math.sin(h) for h in heading]
        pairs: list[tuple[int, int]] = []
        for i in range(n):
            if not _stock_collisions(vehicles[i]):  # every pair, as the stock road
                pairs += [(i, j) for j in range(i + 1, m)]
                continue
            reach = diag[i] / 2 + speed[i] * dt + _COLLISION_TOL
            for j in range(i + 1, m):
                dist = math.hypot(px[j] - px[i], py[j] - py[i]) * (1 - 1e-12)
                if dist > reach + diag[j] / 2:  # NaN stays near
                    continue
                if (
                    shaped[i]
                    and shaped[j]
                    and _separated(
                        everything[i], everything[j], px, py, speed, cos_h, sin_h, i, j, dt
                    )
                ):
                    continue
                pairs.append((i, j))
        for i, j in pairs:
            everything[i].handle_collisions(everything[j], dt)


def _separated(
    a_obj: Any,
    b_obj: Any,
    px: list[float],
    py: list[float],
    speed: list[float],
    cos_h: list[float],
    sin_h: list[float],
    a: int,
    b: int,
    dt: float,
) -> bool:
    """The narrow phase of :meth:`FastRoad._collisions` for one pair, with Python floats:
    rectangle ``a`` swept by its displacement relative to ``b`` is separated from ``b`` by
    more than ``_SAT_TOL`` along one of the four axes."""
    len_a, wid_a, len_b, wid_b = a_obj.LENGTH, a_obj.WIDTH, b_obj.LENGTH, b_obj.WIDTH
    rel_x = speed[a] * dt * cos_h[a] - speed[b] * dt * cos_h[b]
    rel_y = speed[a] * dt * sin_h[a] - speed[b] * dt * sin_h[b]
    cx, cy = px[b] - px[a], py[b] - py[a]
    for owner in (a, b):
        for ex, ey in ((cos_h[owner], sin_h[owner]), (-sin_h[owner], cos_h[owner])):
            half_a = 0.5 * (
                len_a * abs(cos_h[a] * ex + sin_h[a] * ey)
                + wid_a * abs(-sin_h[a] * ex + cos_h[a] * ey)
            )
            half_b = 0.5 * (
                len_b * abs(cos_h[b] * ex + sin_h[b] * ey)
                + wid_b * abs(-sin_h[b] * ex + cos_h[b] * ey)
            )
            c = cx * ex + cy * ey
            v = rel_x * ex + rel_y * ey
            gap = max(
                (c - half_b) - (half_a + max(v, 0.0)),
                (-half_a + min(v, 0.0)) - (c + half_b),
            )
            if gap > _SAT_TOL:
                return True
    return False


# -------------------------------------------------------------------------------------- envs
class FastHighwayEnv(HighwayEnv):
    """``HighwayEnv`` on a :class:`FastRoad`: same seeds, same traffic, same trajectories."""

    road: Road

    def _create_road(self) -> None:
        super()._create_road()
        self.road = FastRoad.from_road(self.road)


def use_fast_road(env: Any) -> AbstractEnv:
    """Make a highway-env environment build a :class:`FastRoad` from now on.

    Wraps the instance's ``_create_road`` (no class or global is patched), so every following
    ``reset()`` runs on a ``FastRoad``; a road that already exists is converted in place.

    Args:
        env: a highway-env ``AbstractEnv`` or a gymnasium wrapper of one, whose
            ``_create_road`` builds a plain ``Road`` (highway, merge, exit, …).

    Returns:
        The unwrapped environment.
    """
    base: AbstractEnv = env.unwrapped
    if not getattr(base, "_fast_road", False):
        original = base._create_road

        def _create_road(self: AbstractEnv) -> None:
            original()
            self.road = FastRoad.from_road(self.road)

        base._create_road = types.MethodType(_create_road, base)
        base._fast_road = True
    if getattr(base, "road", None) is not None:
        base.road = FastRoad.from_road(base.road)
    return base
