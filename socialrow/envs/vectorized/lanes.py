"""highway-env's lanes and lane graph as arrays, with compiled lane methods.

:class:`LaneArrays` numbers the lanes of a highway-env ``RoadNetwork`` ``0 … L−1`` in
``network.graph`` iteration order (from node, to node, lane id — the order of
``RoadNetwork.lanes_list`` and of ``get_closest_lane_index``'s scan) and holds every parameter
of highway-env 1.12's lane formulas as one row per lane, plus the lane graph (roads, nodes,
successor roads, side lanes, the connected lanes of ``Road.neighbour_vehicles``).

The compiled functions take :attr:`LaneArrays.tables` (a :class:`LaneTables` named tuple of
arrays, which numba accepts as one argument) and a lane code, and transcribe highway-env's
formulas (``highway_env.road.lane``, ``highway_env.road.road``):

==========================  ==================================================================
:func:`position`            ``lane.position(s, r)``
:func:`local_coordinates`   ``lane.local_coordinates(position)``
:func:`heading_at`          ``lane.heading_at(s)``
:func:`width_at`            ``lane.width_at(s)``
:func:`on_lane`             ``lane.on_lane(position, margin=m)``: ``|r| ≤ w/2 + m`` and
                            ``−VEHICLE_LENGTH ≤ s < length + VEHICLE_LENGTH``
:func:`is_reachable_from`   ``lane.is_reachable_from(position)`` (``forbidden`` lanes never)
:func:`after_end`           ``lane.after_end(position)``: ``s > length − VEHICLE_LENGTH/2``
:func:`distance`            ``lane.distance(position)`` (L1: ``|r|`` plus the overshoot of
                            ``s`` beyond ``[0, length]``)
:func:`distance_with_heading`  ``lane.distance_with_heading(position, heading)`` (weight 1)
:func:`closest_lane`        ``RoadNetwork.get_closest_lane_index(position, heading)``: the
                            *first* lane (code order) of least ``distance_with_heading``
                            (``distance`` when ``use_heading`` is False, heading ``None``)
:func:`next_lane`           ``RoadNetwork.next_lane(current, route, position)``
==========================  ==================================================================

Each has a ``…_many`` array version (one loop over points, a lane code per point) and
:class:`LaneArrays` has NumPy-facing wrappers of those.

Lane kinds: :data:`STRAIGHT` (``StraightLane``), :data:`SINE` (``SineLane``) and
:data:`CIRCULAR` (``CircularLane``), the classes socialrow's scenario networks use.
``PolyLane``/``PolyLaneFixedWidth`` (splines) are refused by :meth:`LaneArrays.from_network`.

Routes. highway-env's ``vehicle.route`` is a list of ``(from, to, id)`` whose ``id`` may be
``None``; :meth:`LaneArrays.encode_route` turns it into road codes and ids (−1 for ``None``),
and :func:`next_lane` reads it from a head pointer (the first element not yet consumed)
instead of popping it: it returns the new head. Covered: every branch of ``next_lane`` —
route head on the current road dropped, route continuing at the current road's end (same
lane count: the route's id or, for ``None``, the current id; otherwise the closest lane of the
route's road to the projected position, the route's id ignored as highway-env does), route
not continuing there or exhausted (the next road of least distance over ``graph[to]``, first
minimum), and a dead end (no road leaves ``to``: the current lane is kept). Not covered:
highway-env's ``logger.warning`` for a route that does not continue, and a route road missing
from the network (a ``KeyError`` in highway-env, refused by :meth:`~LaneArrays.encode_route`).

What ``next_lane`` needs of the graph: the roads leaving the current lane's ``to`` node in
``graph`` order (:attr:`LaneTables.node_graph`, also per lane as
:attr:`LaneTables.successor_roads`), their lane counts (an equal count keeps the lane id) and
their lanes' geometry (otherwise the lane nearest the current lane's end, ``distance``).
Despite its ``np_random`` argument, highway-env 1.12's ``next_lane`` draws nothing: without a
route it takes the next road whose chosen lane is *closest*, deterministically.

Floats. The formulas are evaluated in highway-env's order of operations; ``np.dot`` of
``StraightLane.local_coordinates`` (BLAS, possibly one fused multiply-add), NumPy's own
``arctan2`` of ``CircularLane`` (it differs from libm's by an ulp for some inputs) and
``np.linalg.norm`` may round differently from the plain products and ``math.atan2`` here, so
results agree with highway-env to ~1e-12 m, not bit for bit (the tests use 1e-9). A decision
that sits exactly on a boundary within that rounding (two lanes equally close where lanes meet
at a node, a vehicle at the same point as the querying one but found on a connected lane) may
go the other way.

Why hand-written loops: numba, because no maintained library evaluates highway-env's lane
geometry (three lane kinds, its coordinate conventions and tie rules) over arrays of points,
and per-point NumPy calls cost microseconds each.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, SineLane, StraightLane
from highway_env.road.road import RoadNetwork
from numba import njit

from socialrow.envs.vectorized.state import BoolArray, FloatArray, IntArray

STRAIGHT = 0
"""Lane kind of ``StraightLane``."""
SINE = 1
"""Lane kind of ``SineLane``."""
CIRCULAR = 2
"""Lane kind of ``CircularLane``."""
VEHICLE_LENGTH_M = float(AbstractLane.VEHICLE_LENGTH)
"""``AbstractLane.VEHICLE_LENGTH`` of ``on_lane``/``after_end``/``is_reachable_from`` [m]."""
HEADING_WEIGHT = 1.0
"""``heading_weight`` of ``get_closest_lane_index``'s ``distance_with_heading`` [m/rad]."""

LaneIndex = tuple[str, str, int]
"""highway-env lane index ``(from node, to node, lane id)``."""


# columns of LaneTables.geometry (float) and LaneTables.lane_graph (int)
START_X, START_Y, END_X, END_Y = 0, 1, 2, 3
DIRECTION_X, DIRECTION_Y, LATERAL_X, LATERAL_Y = 4, 5, 6, 7
HEADING, LENGTH, WIDTH, AMPLITUDE, PULSATION, PHASE = 8, 9, 10, 11, 12, 13
CENTER_X, CENTER_Y, RADIUS, START_PHASE, END_PHASE, CLOCKWISE = 14, 15, 16, 17, 18, 19
SPEED_LIMIT = 20
BOX_X_LO, BOX_X_HI, BOX_Y_LO, BOX_Y_HI = 21, 22, 23, 24
GEOMETRY_COLUMNS = 25
ROAD, LANE_ID, FROM_NODE, TO_NODE, PRIORITY, FORBIDDEN, LEFT_LINE, RIGHT_LINE = range(8)
LANE_GRAPH_COLUMNS = 8
# columns of LaneTables.road_graph and LaneTables.node_graph
FIRST_LANE, LANE_COUNT, ROAD_FROM, ROAD_TO = 0, 1, 2, 3
FIRST_ROAD, ROAD_COUNT = 0, 1


class LaneTables(NamedTuple):
    """The arrays of :class:`LaneArrays`, as one argument of the compiled functions.

    ``L`` lanes, ``R`` roads (``(from, to)`` node pairs), ``M`` nodes. Few wide arrays rather
    than one per parameter: numba compiles a function of a named tuple of 30 arrays several
    times slower. :class:`LaneArrays` reads the columns by name.
    """

    kind: IntArray
    """``(L,)`` :data:`STRAIGHT`, :data:`SINE` or :data:`CIRCULAR`."""
    geometry: FloatArray
    """``(L, GEOMETRY_COLUMNS)`` the lane formulas' parameters (columns :data:`START_X` …
    :data:`SPEED_LIMIT`; NaN where a kind has no such parameter), then a box holding the
    centre line (:data:`BOX_X_LO` … :data:`BOX_Y_HI` [m], :func:`closest_lane`'s bound)."""
    lane_graph: IntArray
    """``(L, LANE_GRAPH_COLUMNS)`` road code, lane id, from and to node codes, priority,
    forbidden (0/1), left and right ``LineType``."""
    road_graph: IntArray
    """``(R, 4)`` first lane code (a road's lanes have consecutive codes), lane count, from
    and to node codes."""
    node_graph: IntArray
    """``(M, 2)`` first road code leaving each node (consecutive), number of roads leaving it
    (``len(graph[node])``, 0 for a node no road leaves)."""
    successor_roads: IntArray
    """``(L, S)`` the roads ``graph[to]`` after each lane's road, in graph order, −1 padded:
    the roads ``RoadNetwork.next_lane`` chooses among."""
    side_lanes: IntArray
    """``(L, 2)`` ``RoadNetwork.side_lanes``: lane id − 1 and lane id + 1 of the same road
    (highway-env's list order), −1 where there is none."""
    connected_lanes: IntArray
    """``(L, K)`` the lanes ``Road.neighbour_vehicles`` also searches with
    ``neighbour_vehicles_connected_lanes`` (after the lane itself, in its order: the same-id
    lane, else lane 0, of each road leaving ``to``, then of each road entering ``from``), −1
    padded."""
    connected_offset: FloatArray
    """``(L, K)`` offsets added to the longitudinal coordinate on each connected lane [m]: the
    queried lane's length for the next lanes, minus the previous lane's own length before."""


class _Column:
    """A read-only view of columns of one of :class:`LaneTables`' arrays."""

    def __init__(self, table: str, columns: int | slice, doc: str, dtype: type | None = None):
        self.table, self.columns, self.__doc__, self.dtype = table, columns, doc, dtype

    def __get__(self, owner: LaneArrays | None, cls: type | None = None) -> np.ndarray:
        if owner is None:
            return self  # type: ignore[return-value]
        view: np.ndarray = getattr(owner.tables, self.table)[:, self.columns]
        return view if self.dtype is None else view.astype(self.dtype)


@dataclass(frozen=True, eq=False)
class LaneArrays:
    """Every lane of a highway-env ``RoadNetwork`` as arrays (see the module docstring).

    Build with :meth:`from_network`. The arrays are read-only; :attr:`tables` passes them to
    the compiled functions; the per-lane parameters read by name (``lanes.radius``).
    """

    tables: LaneTables
    """The arrays (see :class:`LaneTables` for each array's shape and unit)."""
    lane_index: tuple[LaneIndex, ...]
    """``lane_index[code]`` → highway-env ``(from, to, id)``."""
    index_of: dict[LaneIndex, int]
    """``index_of[(from, to, id)]`` → lane code."""
    nodes: tuple[str, ...]
    """Node names by node code (first appearance in graph order, as from or to node)."""
    roads: tuple[tuple[str, str], ...]
    """``(from, to)`` of each road code, graph order."""
    road_of: dict[tuple[str, str], int]
    """``road_of[(from, to)]`` → road code."""

    start = _Column("geometry", slice(START_X, START_Y + 1), "``(L, 2)`` straight/sine start [m].")
    end = _Column("geometry", slice(END_X, END_Y + 1), "``(L, 2)`` straight/sine end [m].")
    direction = _Column(
        "geometry", slice(DIRECTION_X, DIRECTION_Y + 1), "``(L, 2)`` unit vector start → end."
    )
    direction_lateral = _Column(
        "geometry", slice(LATERAL_X, LATERAL_Y + 1), "``(L, 2)`` ``direction`` turned +90°."
    )
    heading = _Column("geometry", HEADING, "``(L,)`` straight/sine axis heading [rad].")
    length = _Column("geometry", LENGTH, "``(L,)`` length [m] (a sine lane's axis).")
    width = _Column("geometry", WIDTH, "``(L,)`` width [m].")
    amplitude = _Column("geometry", AMPLITUDE, "``(L,)`` sine amplitude [m].")
    pulsation = _Column("geometry", PULSATION, "``(L,)`` sine pulsation [rad/m].")
    phase = _Column("geometry", PHASE, "``(L,)`` sine initial phase [rad].")
    center = _Column("geometry", slice(CENTER_X, CENTER_Y + 1), "``(L, 2)`` circle centre [m].")
    radius = _Column("geometry", RADIUS, "``(L,)`` circle radius [m].")
    start_phase = _Column("geometry", START_PHASE, "``(L,)`` circle start phase [rad].")
    end_phase = _Column("geometry", END_PHASE, "``(L,)`` circle end phase [rad].")
    clockwise_sign = _Column(
        "geometry", CLOCKWISE, "``(L,)`` circle ``direction``: +1 clockwise, −1 otherwise."
    )
    speed_limit = _Column("geometry", SPEED_LIMIT, "``(L,)`` speed limit [m/s].")
    lane_road = _Column("lane_graph", ROAD, "``(L,)`` road code of each lane.")
    lane_id = _Column("lane_graph", LANE_ID, "``(L,)`` lane id within its road.")
    lane_from = _Column("lane_graph", FROM_NODE, "``(L,)`` node code the lane starts at.")
    lane_to = _Column("lane_graph", TO_NODE, "``(L,)`` node code the lane ends at.")
    priority = _Column("lane_graph", PRIORITY, "``(L,)`` right-of-way priority.")
    forbidden = _Column("lane_graph", FORBIDDEN, "``(L,)`` lane change forbidden.", np.bool_)
    line_types = _Column(
        "lane_graph", slice(LEFT_LINE, RIGHT_LINE + 1), "``(L, 2)`` side ``LineType``s."
    )
    road_first_lane = _Column("road_graph", FIRST_LANE, "``(R,)`` lane 0 of each road.")
    road_lane_count = _Column("road_graph", LANE_COUNT, "``(R,)`` lanes of each road.")
    road_from = _Column("road_graph", ROAD_FROM, "``(R,)`` node a road starts at.")
    road_to = _Column("road_graph", ROAD_TO, "``(R,)`` node a road ends at.")
    node_first_road = _Column("node_graph", FIRST_ROAD, "``(M,)`` first road leaving a node.")
    node_road_count = _Column("node_graph", ROAD_COUNT, "``(M,)`` roads leaving a node.")

    @property
    def kind(self) -> IntArray:
        """``(L,)`` lane kinds."""
        return self.tables.kind

    @property
    def successor_roads(self) -> IntArray:
        """``(L, S)`` :attr:`LaneTables.successor_roads`."""
        return self.tables.successor_roads

    @property
    def side_lanes(self) -> IntArray:
        """``(L, 2)`` :attr:`LaneTables.side_lanes`."""
        return self.tables.side_lanes

    @property
    def connected_lanes(self) -> IntArray:
        """``(L, K)`` :attr:`LaneTables.connected_lanes`."""
        return self.tables.connected_lanes

    @property
    def connected_offset(self) -> FloatArray:
        """``(L, K)`` :attr:`LaneTables.connected_offset` [m]."""
        return self.tables.connected_offset

    @property
    def count(self) -> int:
        """Number of lanes L."""
        return len(self.lane_index)

    @classmethod
    def from_network(cls, network: RoadNetwork) -> LaneArrays:
        """Number and tabulate the lanes of ``network`` (``graph`` iteration order).

        Raises:
            TypeError: for a lane class other than ``StraightLane``, ``SineLane`` and
                ``CircularLane`` (subclasses included: they may override the formulas).
        """
        graph = network.graph
        lane_index: list[LaneIndex] = []
        lanes: list[AbstractLane] = []
        roads: list[tuple[str, str]] = []
        nodes: dict[str, int] = {}
        for _from, to_dict in graph.items():
            nodes.setdefault(_from, len(nodes))
            for _to, road_lanes in to_dict.items():
                nodes.setdefault(_to, len(nodes))
                roads.append((_from, _to))
                for _id, lane in enumerate(road_lanes):
                    if type(lane) not in (StraightLane, SineLane, CircularLane):
                        raise TypeError(f"lane {(_from, _to, _id)} is a {type(lane).__name__}")
                    lane_index.append((_from, _to, _id))
                    lanes.append(lane)
        count = len(lanes)
        road_of = {road: r for r, road in enumerate(roads)}
        index_of = {index: code for code, index in enumerate(lane_index)}

        kind = np.empty(count, np.int64)
        geometry = np.full((count, GEOMETRY_COLUMNS), np.nan)
        lane_graph = np.empty((count, LANE_GRAPH_COLUMNS), np.int64)
        for code, lane in enumerate(lanes):
            g = geometry[code]
            g[LENGTH], g[WIDTH] = lane.length, lane.width
            g[SPEED_LIMIT] = lane.speed_limit
            _from, _to, _id = lane_index[code]
            left, right = (int(t) for t in lane.line_types)
            road, priority, forbidden = road_of[(_from, _to)], int(lane.priority), lane.forbidden
            lane_graph[code] = (
                road,
                _id,
                nodes[_from],
                nodes[_to],
                priority,
                forbidden,
                left,
                right,
            )
            if isinstance(lane, CircularLane):
                kind[code] = CIRCULAR
                g[CENTER_X], g[CENTER_Y] = lane.center
                g[RADIUS], g[CLOCKWISE] = lane.radius, lane.direction
                g[START_PHASE], g[END_PHASE] = lane.start_phase, lane.end_phase
                # the whole circle's box holds the arc
                g[BOX_X_LO], g[BOX_X_HI] = g[CENTER_X] - g[RADIUS], g[CENTER_X] + g[RADIUS]
                g[BOX_Y_LO], g[BOX_Y_HI] = g[CENTER_Y] - g[RADIUS], g[CENTER_Y] + g[RADIUS]
                continue
            assert isinstance(lane, StraightLane)
            kind[code] = SINE if isinstance(lane, SineLane) else STRAIGHT
            g[START_X], g[START_Y] = lane.start
            g[END_X], g[END_Y] = lane.end
            g[DIRECTION_X], g[DIRECTION_Y] = lane.direction
            g[LATERAL_X], g[LATERAL_Y] = lane.direction_lateral
            g[HEADING] = lane.heading
            # the segment's box, widened by a sine lane's amplitude on every side
            reach = abs(lane.amplitude) if isinstance(lane, SineLane) else 0.0
            g[BOX_X_LO], g[BOX_X_HI] = (
                min(g[START_X], g[END_X]) - reach,
                max(g[START_X], g[END_X]) + reach,
            )
            g[BOX_Y_LO], g[BOX_Y_HI] = (
                min(g[START_Y], g[END_Y]) - reach,
                max(g[START_Y], g[END_Y]) + reach,
            )
            if isinstance(lane, SineLane):
                g[AMPLITUDE], g[PULSATION], g[PHASE] = lane.amplitude, lane.pulsation, lane.phase

        road_graph = np.array(
            [(index_of[(f, t, 0)], len(graph[f][t]), nodes[f], nodes[t]) for f, t in roads],
            np.int64,
        ).reshape(len(roads), 4)
        node_graph = np.zeros((len(nodes), 2), np.int64)
        node_graph[:, FIRST_ROAD] = -1
        for r, (f, _) in enumerate(roads):
            if node_graph[nodes[f], ROAD_COUNT] == 0:
                node_graph[nodes[f], FIRST_ROAD] = r
            node_graph[nodes[f], ROAD_COUNT] += 1

        successors = [[road_of[(t, n)] for n in graph.get(t, {})] for _, t, _ in lane_index]
        side = [
            (
                index_of[(f, t, i - 1)] if i > 0 else -1,
                index_of[(f, t, i + 1)] if i < len(graph[f][t]) - 1 else -1,
            )
            for f, t, i in lane_index
        ]
        connected: list[list[tuple[int, float]]] = []
        for code, (f, t, i) in enumerate(lane_index):
            # Road.neighbour_vehicles' lanes_offsets (1.12) after the lane itself
            found: list[tuple[int, float]] = []
            for n, next_lanes in graph.get(t, {}).items():
                if next_lanes:
                    j = i if i < len(next_lanes) else 0
                    found.append((index_of[(t, n, j)], float(geometry[code, LENGTH])))
            for p, to_dict in graph.items():
                if to_dict.get(f):
                    prev_lanes = to_dict[f]
                    j = i if i < len(prev_lanes) else 0
                    found.append((index_of[(p, f, j)], -float(prev_lanes[j].length)))
            connected.append(found)
        tables = LaneTables(
            kind=kind,
            geometry=geometry,
            lane_graph=lane_graph,
            road_graph=road_graph,
            node_graph=node_graph,
            successor_roads=_padded(successors, np.int64),
            side_lanes=np.array(side, np.int64).reshape(count, 2),
            connected_lanes=_padded([[c for c, _ in row] for row in connected], np.int64),
            connected_offset=_padded([[o for _, o in row] for row in connected], np.float64),
        )
        for array in tables:
            array.setflags(write=False)
        return cls(
            tables=tables,
            lane_index=tuple(lane_index),
            index_of=index_of,
            nodes=tuple(nodes),
            roads=tuple(roads),
            road_of=road_of,
        )

    # --- routes ---------------------------------------------------------------------------

    def encode_route(
        self, route: Sequence[tuple[str, str, int | None]] | None, size: int | None = None
    ) -> tuple[IntArray, IntArray, int]:
        """A highway-env ``vehicle.route`` as ``(roads, ids, length)`` for :func:`next_lane`.

        Args:
            route: ``(from, to, id)`` entries, ``id`` possibly ``None``; ``None`` or ``[]`` for
                no route.
            size: pad the arrays to this many entries (default: the route's length, at least 1).

        Returns:
            ``roads`` and ``ids`` int64 arrays (``ids`` −1 for ``None``; padding −1) and the
            route's length.

        Raises:
            KeyError: for a road the network does not have.
            ValueError: for a route longer than ``size``.
        """
        entries = list(route or [])
        size = max(len(entries), 1) if size is None else size
        if len(entries) > size:
            raise ValueError(f"route of {len(entries)} entries does not fit in {size}")
        roads = np.full(size, -1, np.int64)
        ids = np.full(size, -1, np.int64)
        for k, (f, t, i) in enumerate(entries):
            roads[k] = self.road_of[(f, t)]
            ids[k] = -1 if i is None else int(i)
        return roads, ids, len(entries)

    # --- NumPy-facing wrappers of the array kernels ---------------------------------------

    def codes(self, indices: Iterable[LaneIndex]) -> IntArray:
        """Lane codes of highway-env lane indices."""
        return np.array([self.index_of[(i[0], i[1], int(i[2]))] for i in indices], np.int64)

    def position(
        self, code: IntArray, s: FloatArray, r: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``lane.position(s, r)`` of each point: world ``(x, y)`` [m] (broadcast inputs)."""
        c, a, b = _flat(code, s, r)
        x, y = position_many(self.tables, c, a, b)
        return x.reshape(np.shape(a)), y.reshape(np.shape(a))

    def local_coordinates(
        self, code: IntArray, x: FloatArray, y: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """``lane.local_coordinates((x, y))``: ``(s, r)`` [m] of each point."""
        c, a, b = _flat(code, x, y)
        s, r = local_coordinates_many(self.tables, c, a, b)
        return s.reshape(np.shape(a)), r.reshape(np.shape(a))

    def heading_at(self, code: IntArray, s: FloatArray) -> FloatArray:
        """``lane.heading_at(s)`` [rad]."""
        c, a = _flat(code, s)
        out: FloatArray = heading_at_many(self.tables, c, a).reshape(np.shape(a))
        return out

    def width_at(self, code: IntArray, s: FloatArray) -> FloatArray:
        """``lane.width_at(s)`` [m]."""
        c, a = _flat(code, s)
        out: FloatArray = width_at_many(self.tables, c, a).reshape(np.shape(a))
        return out

    def on_lane(
        self, code: IntArray, x: FloatArray, y: FloatArray, margin: float = 0.0
    ) -> BoolArray:
        """``lane.on_lane((x, y), margin=margin)``."""
        c, a, b = _flat(code, x, y)
        out: BoolArray = on_lane_many(self.tables, c, a, b, margin).reshape(np.shape(a))
        return out

    def is_reachable_from(self, code: IntArray, x: FloatArray, y: FloatArray) -> BoolArray:
        """``lane.is_reachable_from((x, y))``."""
        c, a, b = _flat(code, x, y)
        out: BoolArray = is_reachable_from_many(self.tables, c, a, b).reshape(np.shape(a))
        return out

    def after_end(self, code: IntArray, x: FloatArray, y: FloatArray) -> BoolArray:
        """``lane.after_end((x, y))``."""
        c, a, b = _flat(code, x, y)
        out: BoolArray = after_end_many(self.tables, c, a, b).reshape(np.shape(a))
        return out

    def distance(self, code: IntArray, x: FloatArray, y: FloatArray) -> FloatArray:
        """``lane.distance((x, y))`` [m]."""
        c, a, b = _flat(code, x, y)
        out: FloatArray = distance_many(self.tables, c, a, b).reshape(np.shape(a))
        return out

    def distance_with_heading(
        self, code: IntArray, x: FloatArray, y: FloatArray, heading: FloatArray
    ) -> FloatArray:
        """``lane.distance_with_heading((x, y), heading)`` [m, + rad · 1 m/rad]."""
        c, a, b, h = _flat(code, x, y, heading)
        out: FloatArray = distance_with_heading_many(self.tables, c, a, b, h).reshape(np.shape(a))
        return out

    def closest_lane(
        self,
        x: FloatArray,
        y: FloatArray,
        heading: FloatArray | None = None,
        hint: IntArray | None = None,
    ) -> IntArray:
        """``RoadNetwork.get_closest_lane_index((x, y), heading)`` as lane codes; ``hint``:
        a lane code per point to start the search from (−1: none; the answer is the same)."""
        a, b = (np.ravel(np.asarray(v, np.float64)) for v in np.broadcast_arrays(x, y))
        h = np.zeros_like(a) if heading is None else np.ravel(np.broadcast_to(heading, a.shape))
        start = np.full(a.shape, -1) if hint is None else np.ravel(np.broadcast_to(hint, a.shape))
        out: IntArray = closest_lane_many(
            self.tables, a, b, np.asarray(h, np.float64), heading is not None,
            np.asarray(start, np.int64),
        )  # fmt: skip
        return out.reshape(np.shape(np.broadcast_arrays(x, y)[0]))


def _padded(rows: Sequence[Sequence[float]], dtype: type) -> np.ndarray:
    """Ragged rows as a ``(len(rows), max(1, longest row))`` array, −1 padded."""
    out: np.ndarray = np.full((len(rows), max([len(row) for row in rows] + [1])), -1, dtype)
    for k, row in enumerate(rows):
        out[k, : len(row)] = row
    return out


def _flat(code: IntArray, *values: FloatArray) -> tuple[np.ndarray, ...]:
    """Broadcast ``code`` and ``values``; flat int64 codes and float64 values."""
    arrays = np.broadcast_arrays(np.asarray(code), *(np.asarray(v) for v in values))
    floats = (np.ravel(a).astype(np.float64) for a in arrays[1:])
    return (np.ravel(arrays[0]).astype(np.int64), *floats)


# --- compiled lane methods ------------------------------------------------------------------


@njit(cache=True)
def wrap_to_pi(angle: float) -> float:
    """``utils.wrap_to_pi``: ``((angle + π) mod 2π) − π`` [rad] (Python's float ``%``)."""
    return ((angle + np.pi) % (2 * np.pi)) - np.pi


@njit(cache=True)
def position(t: LaneTables, code: int, s: float, r: float) -> tuple[float, float]:
    """``lane.position(s, r)``: world ``(x, y)`` [m] of lane coordinates ``s``, ``r`` [m]."""
    g = t.geometry
    k = t.kind[code]
    if k == CIRCULAR:
        sign, radius = g[code, CLOCKWISE], g[code, RADIUS]
        phi = sign * s / radius + g[code, START_PHASE]
        factor = radius - r * sign
        return g[code, CENTER_X] + factor * math.cos(phi), g[code, CENTER_Y] + factor * math.sin(
            phi
        )
    if k == SINE:
        r = r + g[code, AMPLITUDE] * math.sin(g[code, PULSATION] * s + g[code, PHASE])
    x = g[code, START_X] + s * g[code, DIRECTION_X] + r * g[code, LATERAL_X]
    y = g[code, START_Y] + s * g[code, DIRECTION_Y] + r * g[code, LATERAL_Y]
    return x, y


# inlined by numba into its callers: a call that passes the LaneTables struct costs ~0.1 µs,
# more than the formula; inlining it (and on_lane_at) makes the neighbour scan ~10× faster
@njit(cache=True, inline="always")
def local_coordinates(t: LaneTables, code: int, x: float, y: float) -> tuple[float, float]:
    """``lane.local_coordinates((x, y))``: longitudinal ``s`` and lateral ``r`` [m].

    A circular lane's ``s`` is the arc length of the angle from ``start_phase``, wrapped to
    ``start_phase ± π`` (so points behind the start get ``s < 0``), ``r`` is positive toward
    the centre for an anticlockwise lane (``direction · (radius − |p − centre|)``).
    """
    g = t.geometry
    k = t.kind[code]
    if k == CIRCULAR:
        dx, dy = x - g[code, CENTER_X], y - g[code, CENTER_Y]
        start = g[code, START_PHASE]
        phi = start + wrap_to_pi(math.atan2(dy, dx) - start)
        distance_to_centre = math.sqrt(dx * dx + dy * dy)
        sign, radius = g[code, CLOCKWISE], g[code, RADIUS]
        return sign * (phi - start) * radius, sign * (radius - distance_to_centre)
    dx, dy = x - g[code, START_X], y - g[code, START_Y]
    s = dx * g[code, DIRECTION_X] + dy * g[code, DIRECTION_Y]
    r = dx * g[code, LATERAL_X] + dy * g[code, LATERAL_Y]
    if k == SINE:
        r = r - g[code, AMPLITUDE] * math.sin(g[code, PULSATION] * s + g[code, PHASE])
    return s, r


@njit(cache=True)
def heading_at(t: LaneTables, code: int, s: float) -> float:
    """``lane.heading_at(s)``: heading of the centre line at ``s`` [m], [rad] (not wrapped)."""
    g = t.geometry
    k = t.kind[code]
    if k == CIRCULAR:
        sign = g[code, CLOCKWISE]
        phi = sign * s / g[code, RADIUS] + g[code, START_PHASE]
        return phi + np.pi / 2 * sign
    if k == SINE:
        pulsation = g[code, PULSATION]
        slope = g[code, AMPLITUDE] * pulsation * math.cos(pulsation * s + g[code, PHASE])
        return g[code, HEADING] + math.atan(slope)
    return g[code, HEADING]


@njit(cache=True)
def width_at(t: LaneTables, code: int, s: float) -> float:
    """``lane.width_at(s)`` [m] (constant for the three kinds)."""
    return t.geometry[code, WIDTH]


@njit(cache=True)
def on_lane(t: LaneTables, code: int, x: float, y: float, margin: float) -> bool:
    """``lane.on_lane((x, y), margin=margin)``: ``|r| ≤ width/2 + margin`` [m] and
    ``−VEHICLE_LENGTH ≤ s < length + VEHICLE_LENGTH``."""
    s, r = local_coordinates(t, code, x, y)
    return on_lane_at(t, code, s, r, margin)


@njit(cache=True, inline="always")
def on_lane_at(t: LaneTables, code: int, s: float, r: float, margin: float) -> bool:
    """``lane.on_lane(position, s, r, margin)`` with the lane coordinates known [m]."""
    return abs(r) <= width_at(t, code, s) / 2 + margin and (
        -VEHICLE_LENGTH_M <= s and s < t.geometry[code, LENGTH] + VEHICLE_LENGTH_M
    )


@njit(cache=True)
def is_reachable_from(t: LaneTables, code: int, x: float, y: float) -> bool:
    """``lane.is_reachable_from((x, y))``: not forbidden, ``|r| ≤ 2·width`` and
    ``0 ≤ s < length + VEHICLE_LENGTH`` [m]."""
    if t.lane_graph[code, FORBIDDEN]:
        return False
    s, r = local_coordinates(t, code, x, y)
    return abs(r) <= 2 * width_at(t, code, s) and (
        0 <= s and s < t.geometry[code, LENGTH] + VEHICLE_LENGTH_M
    )


@njit(cache=True)
def after_end(t: LaneTables, code: int, x: float, y: float) -> bool:
    """``lane.after_end((x, y))``: ``s > length − VEHICLE_LENGTH/2`` [m]."""
    s, _ = local_coordinates(t, code, x, y)
    return s > t.geometry[code, LENGTH] - VEHICLE_LENGTH_M / 2


@njit(cache=True)
def _overshoot(s: float, length: float) -> float:
    """``max(s − length, 0) + max(0 − s, 0)`` [m]."""
    past = s - length
    before = 0 - s
    return (past if past > 0 else 0.0) + (before if before > 0 else 0.0)


@njit(cache=True)
def distance(t: LaneTables, code: int, x: float, y: float) -> float:
    """``lane.distance((x, y))``: ``|r| + max(s − length, 0) + max(−s, 0)`` [m]."""
    s, r = local_coordinates(t, code, x, y)
    return abs(r) + _overshoot(s, t.geometry[code, LENGTH])


@njit(cache=True)
def distance_with_heading(t: LaneTables, code: int, x: float, y: float, heading: float) -> float:
    """``lane.distance_with_heading((x, y), heading)``: :func:`distance` plus
    ``|wrap_to_pi(heading − heading_at(s))|`` (weight 1 m/rad)."""
    s, r = local_coordinates(t, code, x, y)
    angle = abs(wrap_to_pi(heading - heading_at(t, code, s)))
    return abs(r) + _overshoot(s, t.geometry[code, LENGTH]) + HEADING_WEIGHT * angle


BOUND_SLACK_M = 1e-6
"""Margin of :func:`closest_lane`'s bound [m]: far above the rounding of the bound and of a
lane's distance (~1e-12 m at road coordinates), so a lane skipped is a lane not chosen."""


@njit(cache=True, inline="always")
def box_distance(t: LaneTables, code: int, x: float, y: float) -> float:
    """Euclidean distance from ``(x, y)`` to lane ``code``'s box [m] (0 inside it).

    A lower bound of :func:`distance` (so of :func:`distance_with_heading`): ``|r|`` plus the
    overshoot of ``s`` is the length of a path from the point to the centre line (across to
    it, then along it: an arc is longer than its chord), at least the straight distance to
    the line, which lies in the box (a sine lane's box widened by the amplitude, the most its
    ``r`` differs from the straight one's). So a point farther than ``width/2 + margin +
    VEHICLE_LENGTH`` (plus :data:`BOUND_SLACK_M`) is not :func:`on_lane_at` either.
    """
    g = t.geometry
    dx = max(g[code, BOX_X_LO] - x, x - g[code, BOX_X_HI], 0.0)
    dy = max(g[code, BOX_Y_LO] - y, y - g[code, BOX_Y_HI], 0.0)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def closest_lane(
    t: LaneTables, x: float, y: float, heading: float, use_heading: bool, hint: int = -1
) -> int:
    """``RoadNetwork.get_closest_lane_index((x, y), heading)``: the first lane code of least
    :func:`distance_with_heading` (:func:`distance` if not ``use_heading``), as ``np.argmin``.

    A lane whose box is farther than a distance already known cannot be the first minimum
    and is skipped (:func:`box_distance`): on a junction most lanes are, and their
    coordinates (``atan2``, two ``fmod`` on a circular lane) were most of a vehicle's step.
    ``hint`` (a lane code, −1 for none; e.g. the lane the vehicle was on) gives a distance
    to start from: only the lanes skipped change, not the answer.
    """
    limit = np.inf
    if hint >= 0:
        if use_heading:
            limit = distance_with_heading(t, hint, x, y, heading)
        else:
            limit = distance(t, hint, x, y)
    best, best_distance = -1, np.inf
    for code in range(t.kind.size):  # graph order: argmin's first minimum
        bound = box_distance(t, code, x, y) - BOUND_SLACK_M
        if bound > limit or (best >= 0 and bound > best_distance):
            continue
        if use_heading:
            d = distance_with_heading(t, code, x, y, heading)
        else:
            d = distance(t, code, x, y)
        if best < 0 or d < best_distance:
            best, best_distance = code, d
    return best


@njit(cache=True)
def _next_lane_given_road(
    t: LaneTables, current: int, road: int, next_id: int, px: float, py: float
) -> tuple[int, float]:
    """``RoadNetwork.next_lane_given_next_road``: ``(lane code on road, distance)``; ``next_id``
    −1 for ``None``. Same lane count: ``next_id`` or the current id; else the closest lane of
    ``road`` to ``(px, py)`` (first minimum, the route's id ignored)."""
    first, count = t.road_graph[road, FIRST_LANE], t.road_graph[road, LANE_COUNT]
    if t.road_graph[t.lane_graph[current, ROAD], LANE_COUNT] == count:
        chosen = first + (t.lane_graph[current, LANE_ID] if next_id < 0 else next_id)
    else:
        chosen, best = first, distance(t, first, px, py)
        for j in range(1, count):  # min(range, key=distance): first minimum
            d = distance(t, first + j, px, py)
            if d < best:
                chosen, best = first + j, d
    return chosen, distance(t, chosen, px, py)


@njit(cache=True)
def next_lane(
    t: LaneTables,
    current: int,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: int,
    head: int,
    x: float,
    y: float,
) -> tuple[int, int]:
    """``RoadNetwork.next_lane(current, route, (x, y))`` (see the module docstring).

    Args:
        t: the lane tables.
        current: code of the current (target) lane.
        route_roads: road codes of the route (:meth:`LaneArrays.encode_route`).
        route_ids: lane ids of the route, −1 for ``None``.
        route_length: number of valid route entries.
        head: index of the route's first entry not yet consumed (highway-env's ``route[0]``).
        x: vehicle x [m].
        y: vehicle y [m].

    Returns:
        ``(next lane code, new head)``: highway-env's returned index, and the head after its
        ``route.pop(0)`` (advanced by one when the route's head was the current road).
    """
    road_now = t.lane_graph[current, ROAD]
    to_node = t.lane_graph[current, TO_NODE]
    next_road, next_id = -1, -1
    if head < route_length:
        if route_roads[head] == road_now:  # we just finished the first step of the route
            head += 1
        if head < route_length and t.road_graph[route_roads[head], ROAD_FROM] == to_node:
            next_road, next_id = route_roads[head], route_ids[head]
    s, _ = local_coordinates(t, current, x, y)
    px, py = position(t, current, s, 0.0)
    if next_road < 0:
        count = t.node_graph[to_node, ROAD_COUNT]
        if count == 0:  # graph[_to] raises KeyError: keep the current lane
            return current, head
        first = t.node_graph[to_node, FIRST_ROAD]
        chosen, best = _next_lane_given_road(t, current, first, -1, px, py)
        for k in range(1, count):  # min(lanes_dists, key=distance): first minimum
            lane, d = _next_lane_given_road(t, current, first + k, -1, px, py)
            if d < best:
                chosen, best = lane, d
        return chosen, head
    chosen, _ = _next_lane_given_road(t, current, next_road, next_id, px, py)
    return chosen, head


# --- array versions -------------------------------------------------------------------------


@njit(cache=True)
def position_many(
    t: LaneTables, code: IntArray, s: FloatArray, r: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`position` of each point ``(code[i], s[i], r[i])``: ``(x, y)`` ``(P,)`` [m]."""
    x, y = np.empty(s.size), np.empty(s.size)
    for i in range(s.size):  # one lane formula per point: a hand loop (module docstring)
        x[i], y[i] = position(t, code[i], s[i], r[i])
    return x, y


@njit(cache=True)
def local_coordinates_many(
    t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`local_coordinates` of each point: ``(s, r)`` ``(P,)`` [m]."""
    s, r = np.empty(x.size), np.empty(x.size)
    for i in range(x.size):  # hand loop: see the module docstring
        s[i], r[i] = local_coordinates(t, code[i], x[i], y[i])
    return s, r


@njit(cache=True)
def heading_at_many(t: LaneTables, code: IntArray, s: FloatArray) -> FloatArray:
    """:func:`heading_at` of each point ``(P,)`` [rad]."""
    out = np.empty(s.size)
    for i in range(s.size):  # hand loop: see the module docstring
        out[i] = heading_at(t, code[i], s[i])
    return out


@njit(cache=True)
def width_at_many(t: LaneTables, code: IntArray, s: FloatArray) -> FloatArray:
    """:func:`width_at` of each point ``(P,)`` [m]."""
    out = np.empty(s.size)
    for i in range(s.size):  # hand loop: see the module docstring
        out[i] = width_at(t, code[i], s[i])
    return out


@njit(cache=True)
def on_lane_many(
    t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray, margin: float
) -> BoolArray:
    """:func:`on_lane` of each point ``(P,)``."""
    out = np.empty(x.size, np.bool_)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = on_lane(t, code[i], x[i], y[i], margin)
    return out


@njit(cache=True)
def is_reachable_from_many(
    t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray
) -> BoolArray:
    """:func:`is_reachable_from` of each point ``(P,)``."""
    out = np.empty(x.size, np.bool_)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = is_reachable_from(t, code[i], x[i], y[i])
    return out


@njit(cache=True)
def after_end_many(t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray) -> BoolArray:
    """:func:`after_end` of each point ``(P,)``."""
    out = np.empty(x.size, np.bool_)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = after_end(t, code[i], x[i], y[i])
    return out


@njit(cache=True)
def distance_many(t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """:func:`distance` of each point ``(P,)`` [m]."""
    out = np.empty(x.size)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = distance(t, code[i], x[i], y[i])
    return out


@njit(cache=True)
def distance_with_heading_many(
    t: LaneTables, code: IntArray, x: FloatArray, y: FloatArray, heading: FloatArray
) -> FloatArray:
    """:func:`distance_with_heading` of each point ``(P,)``."""
    out = np.empty(x.size)
    for i in range(x.size):  # hand loop: see the module docstring
        out[i] = distance_with_heading(t, code[i], x[i], y[i], heading[i])
    return out


@njit(cache=True)
def closest_lane_many(
    t: LaneTables,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    use_heading: bool,
    hint: IntArray,
) -> IntArray:
    """:func:`closest_lane` of each point ``(P,)`` (lane codes; ``hint`` ``(P,)``, −1: none)."""
    out = np.empty(x.size, np.int64)
    for i in range(x.size):  # an L-lane scan per point: a hand loop (module docstring)
        out[i] = closest_lane(t, x[i], y[i], heading[i], use_heading, hint[i])
    return out


@njit(cache=True)
def next_lane_many(
    t: LaneTables,
    current: IntArray,
    route_roads: IntArray,
    route_ids: IntArray,
    route_length: IntArray,
    head: IntArray,
    x: FloatArray,
    y: FloatArray,
) -> tuple[IntArray, IntArray]:
    """:func:`next_lane` of each vehicle ``i`` (route ``route_roads[i, :route_length[i]]``):
    ``(next lane codes, new heads)`` ``(P,)``."""
    out = np.empty(current.size, np.int64)
    new_head = np.empty(current.size, np.int64)
    for i in range(current.size):  # hand loop: see the module docstring
        out[i], new_head[i] = next_lane(
            t, current[i], route_roads[i], route_ids[i], route_length[i], head[i], x[i], y[i]
        )
    return out, new_head


__all__ = [
    "CIRCULAR",
    "SINE",
    "STRAIGHT",
    "VEHICLE_LENGTH_M",
    "LaneArrays",
    "LaneTables",
    "after_end",
    "after_end_many",
    "closest_lane",
    "closest_lane_many",
    "distance",
    "distance_many",
    "distance_with_heading",
    "distance_with_heading_many",
    "heading_at",
    "heading_at_many",
    "is_reachable_from",
    "is_reachable_from_many",
    "local_coordinates",
    "local_coordinates_many",
    "next_lane",
    "next_lane_many",
    "on_lane",
    "on_lane_at",
    "on_lane_many",
    "position",
    "position_many",
    "width_at",
    "width_at_many",
    "wrap_to_pi",
]
