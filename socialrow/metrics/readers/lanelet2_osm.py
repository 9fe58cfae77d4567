"""lanelet2 maps (OSM XML, as the INTERACTION dataset ships them) as a :class:`LaneMap`.

Two readers give the same map:

* with the optional ``lanelet2`` package (``pip install 'socialrow[lanelet2]'``; 1.2.3
  installs from a wheel on Linux x86-64), :func:`read_lanelet2_osm` loads the file with
  ``lanelet2.io.loadRobust`` and the INTERACTION devkit's projection,
  ``UtmProjector(Origin(0, 0))`` — lanelet2 then checks the map and aligns every lanelet's
  bounds (both readers give the same lanes, tested where lanelet2 is installed);
* without it (CI does not install it; platforms without a wheel), :func:`read_osm_xml`
  parses the XML itself: nodes, ways and ``lanelet``/``regulatory_element`` relations,
  with the same projection (:func:`utm_local`, UTM zone of the origin, minus the origin's
  UTM coordinates) and the same bound alignment. Nodes that all carry ``local_x`` and
  ``local_y`` tags (maps exported in local metres) use those instead.

What becomes of the lanelets (both readers):

* **Direction.** A lanelet's right bound is turned to run like its left one (ends nearest
  each other); the pair is then the driving direction in which the left bound lies on the
  left. ``one_way=no`` lanelets become two directed lanes, the second ``"<id>:inv"``
  (bounds swapped and reversed).
* **Centre line and width**: :func:`~socialrow.metrics.lane_map.centerline_from_bounds`.
* **Successors.** lanelet2 has no successor tag: lane B follows lane A when A's bounds end
  on the nodes where B's start (the last left and right node of A are the first of B).
* **Neighbours.** B is A's left neighbour when A's left bound is B's right bound (the same
  way) and the two drive the same way; likewise to the right. Opposite lanes sharing a
  way are not neighbours.
* **Priorities** from ``regulatory_element`` relations: ``right_of_way`` elements put their
  ``yield`` lanelets at level 0 and their ``right_of_way`` lanelets at level 2, every other
  lane at 1 (:data:`BASE_LEVEL`); an intersection connector that no element names takes
  the level of the lane it leaves (elements often name the approaches). An
  ``all_way_stop`` element leaves all its approaches (its ``yield`` lanelets) at one level
  — nobody has priority by lane there, the first to stop goes first — and says so in the
  notes. ``has_rules`` is True when the map has any such element (``traffic_sign`` stop
  lines alone carry no order).
* **Intersection connectors**: lanes whose centre line crosses another lane's at an angle
  (a conflict zone of :func:`~socialrow.metrics.pet.crossing_zones`, which leaves out
  touching ends and near-parallel lanes). lanelet2 maps mark no intersection area, and an
  approach lane ends at the stop line before any crossing, so this is where lanes conflict.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.lane_map import LaneMap, centerline_from_bounds, polyline_length, resample
from socialrow.metrics.readers.errors import TrajectoryError

FloatArray = NDArray[np.float64]

BASE_LEVEL = 1
"""Priority level of a lane no ``right_of_way`` element names."""
YIELD_LEVEL = 0
"""Level of a ``right_of_way`` element's ``yield`` lanelets."""
RIGHT_OF_WAY_LEVEL = 2
"""Level of a ``right_of_way`` element's ``right_of_way`` lanelets."""

# WGS 84 and UTM constants.
_A = 6378137.0
_F = 1.0 / 298.257223563
_K0 = 0.9996
_N = _F / (2.0 - _F)
_RECT = _A / (1.0 + _N) * (1.0 + _N**2 / 4.0 + _N**4 / 64.0)
_ALPHA = (
    _N / 2.0 - 2.0 * _N**2 / 3.0 + 5.0 * _N**3 / 16.0 + 41.0 * _N**4 / 180.0,
    13.0 * _N**2 / 48.0 - 3.0 * _N**3 / 5.0 + 557.0 * _N**4 / 1440.0,
    61.0 * _N**3 / 240.0 - 103.0 * _N**4 / 140.0,
    49561.0 * _N**4 / 161280.0,
)


def _utm(lat_deg: NDArray[np.float64], lon_deg: NDArray[np.float64], lon0_deg: float) -> FloatArray:
    """Transverse Mercator (Krüger series, 4th order: < 1 mm in a zone) about ``lon0_deg``,
    without false easting/northing: ``(N, 2)`` easting, northing [m]."""
    phi = np.radians(lat_deg)
    lam = np.radians(lon_deg - lon0_deg)
    e2n = 2.0 * math.sqrt(_N) / (1.0 + _N)
    t = np.sinh(np.arctanh(np.sin(phi)) - e2n * np.arctanh(e2n * np.sin(phi)))
    xi = np.arctan2(t, np.cos(lam))
    eta = np.arctanh(np.sin(lam) / np.sqrt(1.0 + t * t))
    east, north = eta.copy(), xi.copy()
    for j, a in enumerate(_ALPHA, start=1):
        east += a * np.cos(2 * j * xi) * np.sinh(2 * j * eta)
        north += a * np.sin(2 * j * xi) * np.cosh(2 * j * eta)
    return np.stack([_K0 * _RECT * east, _K0 * _RECT * north], axis=1)


def utm_local(
    lat_deg: Sequence[float] | FloatArray,
    lon_deg: Sequence[float] | FloatArray,
    origin: tuple[float, float] = (0.0, 0.0),
) -> FloatArray:
    """Local metres of lat/lon as lanelet2's ``UtmProjector(Origin(lat0, lon0))`` gives them:
    UTM coordinates in the origin's zone minus the origin's UTM coordinates.

    Args:
        lat_deg: ``(N,)`` latitudes [deg].
        lon_deg: ``(N,)`` longitudes [deg].
        origin: ``(lat0, lon0)`` [deg]; INTERACTION maps use ``(0, 0)``.

    Returns:
        ``(N, 2)`` x (east), y (north) [m].
    """
    zone = math.floor((origin[1] + 180.0) / 6.0) % 60 + 1
    lon0 = -183.0 + 6.0 * zone
    pts = _utm(np.asarray(lat_deg, np.float64), np.asarray(lon_deg, np.float64), lon0)
    ref = _utm(np.array([origin[0]]), np.array([origin[1]]), lon0)
    return pts - ref


@dataclass(frozen=True)
class RawLanelet:
    """A lanelet as the file gives it, before directions are settled.

    Attributes:
        lanelet_id: the relation's id.
        left: ``(P, 2)`` left bound [m] in its way's order.
        left_nodes: the node ids of ``left``.
        left_way: the left bound's way id.
        right: ``(Q, 2)`` right bound [m].
        right_nodes: the node ids of ``right``.
        right_way: the right bound's way id.
        one_way: False for ``one_way=no`` (a two-way lanelet).
    """

    lanelet_id: str
    left: FloatArray
    left_nodes: tuple[int, ...]
    left_way: int
    right: FloatArray
    right_nodes: tuple[int, ...]
    right_way: int
    one_way: bool = True


@dataclass(frozen=True)
class RawRule:
    """A regulatory element: its subtype and the lanelets of its ``right_of_way`` and
    ``yield`` roles."""

    subtype: str
    right_of_way: tuple[str, ...]
    yield_to: tuple[str, ...]


@dataclass(frozen=True)
class _Lane:
    lane_id: str
    left: FloatArray
    left_nodes: tuple[int, ...]
    left_way: int
    right: FloatArray
    right_nodes: tuple[int, ...]
    right_way: int
    lanelet_id: str


def _directed(ll: RawLanelet) -> list[_Lane]:
    """The directed lane(s) of a lanelet (module docstring, Direction)."""
    left, ln = ll.left, ll.left_nodes
    right, rn = ll.right, ll.right_nodes
    same = np.hypot(*(left[0] - right[0])) + np.hypot(*(left[-1] - right[-1]))
    flip = np.hypot(*(left[0] - right[-1])) + np.hypot(*(left[-1] - right[0]))
    if flip < same:
        right, rn = right[::-1], rn[::-1]
    n = max(2, int(np.ceil(max(polyline_length(left), polyline_length(right)))) + 1)
    a, b = resample(left, n), resample(right, n)
    d = np.gradient(0.5 * (a + b), axis=0)  # centre-line direction at each point
    side = d[:, 0] * (a - b)[:, 1] - d[:, 1] * (a - b)[:, 0]  # > 0: left bound on the left
    if side.sum() < 0:  # the left bound lies on the right: drive the other way
        left, ln, right, rn = left[::-1], ln[::-1], right[::-1], rn[::-1]
    lanes = [_Lane(ll.lanelet_id, left, ln, ll.left_way, right, rn, ll.right_way, ll.lanelet_id)]
    if not ll.one_way:
        back = (right[::-1], rn[::-1], ll.right_way, left[::-1], ln[::-1], ll.left_way)
        lanes.append(_Lane(f"{ll.lanelet_id}:inv", *back, ll.lanelet_id))
    return lanes


def _id_key(lanelet_id: str) -> tuple[int, int, str]:
    """Sorts ids by number where they are numbers (lanelet2's order), else by text."""
    text = lanelet_id.lstrip("-")
    return (0, int(lanelet_id), "") if text.isdigit() else (1, 0, lanelet_id)


def build_lane_map(
    lanelets: Sequence[RawLanelet],
    rules: Sequence[RawRule],
    *,
    source: str,
    notes: Sequence[str] = (),
) -> LaneMap:
    """The lane map of parsed lanelets and regulatory elements (module docstring).

    Args:
        lanelets: the ``lanelet`` relations.
        rules: the ``regulatory_element`` relations.
        source: the file, for messages.
        notes: what the parser did.

    Raises:
        TrajectoryError: when there is no lanelet.
    """
    if not lanelets:
        raise TrajectoryError(source, "no lanelet relation in the map")
    ordered_lanelets = sorted(lanelets, key=lambda ll: _id_key(ll.lanelet_id))
    lanes = [lane for ll in ordered_lanelets for lane in _directed(ll)]
    centres, widths = zip(*(centerline_from_bounds(la.left, la.right) for la in lanes), strict=True)
    ids = [la.lane_id for la in lanes]
    starts: dict[tuple[int, int], list[str]] = {}
    for la in lanes:
        starts.setdefault((la.left_nodes[0], la.right_nodes[0]), []).append(la.lane_id)
    successors = [
        [s for s in starts.get((la.left_nodes[-1], la.right_nodes[-1]), []) if s != la.lane_id]
        for la in lanes
    ]
    by_right: dict[int, list[int]] = {}
    by_left: dict[int, list[int]] = {}
    for k, la in enumerate(lanes):
        by_right.setdefault(la.right_way, []).append(k)
        by_left.setdefault(la.left_way, []).append(k)

    def heading(k: int) -> FloatArray:
        c = centres[k]
        return c[-1] - c[0]

    def neighbour(k: int, table: dict[int, list[int]], way: int) -> str | None:
        for j in table.get(way, []):
            if j != k and float(heading(k) @ heading(j)) > 0:
                return ids[j]
        return None

    left = [neighbour(k, by_right, la.left_way) for k, la in enumerate(lanes)]
    right = [neighbour(k, by_left, la.right_way) for k, la in enumerate(lanes)]

    out_notes = list(notes)
    plain = LaneMap.from_lanes(
        ids, centres, np.asarray(widths), successors=successors, left=left, right=right,
        source=source,
    )  # fmt: skip
    inter = np.zeros(len(lanes), dtype=bool)
    inter[plain.zones.lanes.reshape(-1)] = True
    out_notes.append(f"{int(inter.sum())} lane(s) cross another: intersection connectors")
    priority: NDArray[np.int64] | None = None
    ordered = [r for r in rules if r.subtype in ("right_of_way", "all_way_stop")]
    if ordered:
        priority = np.full(len(lanes), BASE_LEVEL, dtype=np.int64)
        named = np.zeros(len(lanes), dtype=bool)  # the level is an element's
        of: dict[str, list[int]] = {}  # lanelet id → its directed lanes
        for k, la in enumerate(lanes):
            of.setdefault(la.lanelet_id, []).append(k)
        for r in ordered:
            if r.subtype == "all_way_stop":
                out_notes.append(
                    f"all-way stop: its {len(r.yield_to)} approaches share one priority level "
                    "(nobody has priority by lane; the first to stop goes first)"
                )
                continue
            for role, level in ((r.right_of_way, RIGHT_OF_WAY_LEVEL), (r.yield_to, YIELD_LEVEL)):
                for lid in role:
                    priority[of.get(lid, [])] = level
                    named[of.get(lid, [])] = True
        _pass_on(priority, named, inter, plain.successors)
        n_row = sum(r.subtype == "right_of_way" for r in ordered)
        if n_row:
            out_notes.append(
                f"{n_row} right_of_way element(s): yield lanes at level {YIELD_LEVEL}, "
                f"right-of-way lanes at {RIGHT_OF_WAY_LEVEL}, others at {BASE_LEVEL}; "
                "connectors take the level of the lane they leave"
            )
    else:
        out_notes.append("no right_of_way or all_way_stop element: no priorities by lane")
    return LaneMap.from_lanes(
        ids, centres, np.asarray(widths), successors=successors, left=left, right=right,
        priority=priority, intersection=inter, source=source, notes=out_notes,
    )  # fmt: skip


def _pass_on(
    priority: NDArray[np.int64],
    named: NDArray[np.bool_],
    inter: NDArray[np.bool_],
    successors: Sequence[Sequence[int]],
) -> None:
    """Gives intersection connectors that no element names the level of the lane they leave
    (the lowest where they leave several), in place: a vehicle that approached on a yield
    lane still yields inside the intersection."""
    changed = True
    while changed:
        changed = False
        for a, succ in enumerate(successors):
            if priority[a] == BASE_LEVEL and not named[a]:
                continue
            for s in succ:
                if (
                    inter[s]
                    and not named[s]
                    and (priority[s] == BASE_LEVEL or priority[a] < priority[s])
                ):
                    if priority[s] != priority[a]:
                        priority[s] = priority[a]
                        changed = True


def _tags(el: ET.Element) -> dict[str, str]:
    return {t.get("k", ""): t.get("v", "") for t in el.findall("tag")}


def parse_osm_xml(path: str) -> tuple[list[RawLanelet], list[RawRule], list[str]]:
    """Lanelets and regulatory elements of a lanelet2 OSM file, without lanelet2.

    Args:
        path: the ``.osm`` file.

    Returns:
        ``(lanelets, rules, notes)``.

    Raises:
        TrajectoryError: when the file is not OSM XML, or a lanelet lacks a bound.
    """
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise TrajectoryError(path, f"cannot read the OSM XML ({exc})") from None
    if root.tag != "osm":
        raise TrajectoryError(path, f"not an OSM file (root element <{root.tag}>)")
    nodes = root.findall("node")
    node_ids = [int(n.get("id", "0")) for n in nodes]
    tags = [_tags(n) for n in nodes]
    notes: list[str] = []
    try:
        if nodes and all("local_x" in t and "local_y" in t for t in tags):
            xy = np.array([[float(t["local_x"]), float(t["local_y"])] for t in tags])
            notes.append("node positions from their local_x/local_y tags")
        else:
            lat = np.array([float(n.get("lat", "nan")) for n in nodes])
            lon = np.array([float(n.get("lon", "nan")) for n in nodes])
            xy = utm_local(lat, lon) if nodes else np.zeros((0, 2))
            notes.append("node positions projected as UtmProjector(Origin(0, 0)) (INTERACTION)")
    except ValueError as exc:
        raise TrajectoryError(path, f"a node has a bad coordinate ({exc})") from None
    if not np.isfinite(xy).all():
        raise TrajectoryError(path, "a node lacks lat/lon")
    where = {i: k for k, i in enumerate(node_ids)}
    ways: dict[int, tuple[int, ...]] = {}
    for w in root.findall("way"):
        ways[int(w.get("id", "0"))] = tuple(int(nd.get("ref", "0")) for nd in w.findall("nd"))

    def bound(rel_id: str, way_id: int, role: str) -> tuple[FloatArray, tuple[int, ...]]:
        refs = ways.get(way_id)
        if refs is None or len(refs) < 2 or any(r not in where for r in refs):
            raise TrajectoryError(path, f"lanelet {rel_id}: {role} way {way_id} is missing")
        return xy[[where[r] for r in refs]], refs

    lanelets: list[RawLanelet] = []
    rules: list[RawRule] = []
    for rel in root.findall("relation"):
        t = _tags(rel)
        rid = rel.get("id", "?")
        members = [(m.get("type"), m.get("role"), m.get("ref", "")) for m in rel.findall("member")]
        if t.get("type") == "lanelet":
            lw = [int(r) for ty, ro, r in members if ty == "way" and ro == "left"]
            rw = [int(r) for ty, ro, r in members if ty == "way" and ro == "right"]
            if len(lw) != 1 or len(rw) != 1:
                raise TrajectoryError(path, f"lanelet {rid}: needs one left and one right way")
            lp, ln = bound(rid, lw[0], "left")
            rp, rn = bound(rid, rw[0], "right")
            lanelets.append(
                RawLanelet(rid, lp, ln, lw[0], rp, rn, rw[0], t.get("one_way", "yes") != "no")
            )
        elif t.get("type") == "regulatory_element":
            rules.append(
                RawRule(
                    t.get("subtype", ""),
                    tuple(r for ty, ro, r in members if ty == "relation" and ro == "right_of_way"),
                    tuple(r for ty, ro, r in members if ty == "relation" and ro == "yield"),
                )
            )
    return lanelets, rules, notes


def _parse_lanelet2(path: str) -> tuple[list[RawLanelet], list[RawRule], list[str]]:
    """Like :func:`parse_osm_xml`, with the ``lanelet2`` package (ImportError without it)."""
    import lanelet2
    from lanelet2.projection import UtmProjector

    lmap, errors = lanelet2.io.loadRobust(path, UtmProjector(lanelet2.io.Origin(0.0, 0.0)))
    notes = ["read with lanelet2, UtmProjector(Origin(0, 0)) (INTERACTION)"]
    if errors:
        notes.append(f"lanelet2: {len(errors)} loading issue(s), first: {errors[0]}")

    def pts(ls: object) -> tuple[FloatArray, tuple[int, ...]]:
        points = list(ls)  # type: ignore[call-overload]
        return np.array([[p.x, p.y] for p in points]), tuple(int(p.id) for p in points)

    lanelets = []
    for ll in lmap.laneletLayer:
        lp, ln = pts(ll.leftBound)
        rp, rn = pts(ll.rightBound)
        one_way = ll.attributes["one_way"] != "no" if "one_way" in ll.attributes else True
        lanelets.append(
            RawLanelet(
                str(ll.id), lp, ln, int(ll.leftBound.id), rp, rn, int(ll.rightBound.id), one_way
            )
        )
    rules = []
    for re in lmap.regulatoryElementLayer:
        params = re.parameters
        roles = {
            name: tuple(str(x.id) for x in params[name])
            for name in ("right_of_way", "yield")
            if name in set(params.keys())
        }
        subtype = re.attributes["subtype"] if "subtype" in re.attributes else ""
        rules.append(RawRule(subtype, roles.get("right_of_way", ()), roles.get("yield", ())))
    return lanelets, rules, notes


def read_osm_xml(path: str) -> LaneMap:
    """The lane map of a lanelet2 OSM file, parsed without lanelet2 (module docstring).

    Raises:
        TrajectoryError: on a file that is not OSM, or without lanelets.
    """
    lanelets, rules, notes = parse_osm_xml(path)
    return build_lane_map(lanelets, rules, source=path, notes=notes)


def read_lanelet2_osm(path: str, *, use_lanelet2: bool | None = None) -> LaneMap:
    """The lane map of a lanelet2 OSM file (module docstring).

    Args:
        path: the ``.osm`` file.
        use_lanelet2: ``True``: with the ``lanelet2`` package (an error without it);
            ``False``: the XML reader; ``None``: lanelet2 where it is installed.

    Raises:
        TrajectoryError: on a file that is not OSM, or without lanelets.
    """
    if use_lanelet2 is False:
        return read_osm_xml(path)
    try:
        import lanelet2  # noqa: F401
    except ImportError:
        if use_lanelet2:
            raise TrajectoryError(
                path, "use_lanelet2=True needs the optional package lanelet2: "
                "pip install 'socialrow[lanelet2]'",
            ) from None  # fmt: skip
        return read_osm_xml(path)
    parse_osm_xml(path)  # the same checks and messages as without lanelet2
    try:
        lanelets, rules, notes = _parse_lanelet2(path)
    except Exception as exc:  # lanelet2 raises its own kinds on files it cannot read
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrajectoryError(path, f"lanelet2 cannot read the map ({msg})") from None
    return build_lane_map(lanelets, rules, source=path, notes=notes)
