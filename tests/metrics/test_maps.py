"""Map readers: lanelet2/INTERACTION OSM, Argoverse 2 map JSON, CommonRoad lanelet networks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers.av2_map import read_av2_map
from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.lanelet2_osm import (
    RIGHT_OF_WAY_LEVEL,
    YIELD_LEVEL,
    read_lanelet2_osm,
    read_osm_xml,
    utm_local,
)
from socialrow.metrics.readers.maps import read_map

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
INTERACTION = SHARED / "interaction-intersection"
INTERACTION_MAP = INTERACTION / "I_5_INTERACTION_USA__DR_USA_Intersection_EP0.tactics2d.osm"
CENTRE = np.array([200.0, 150.0])  # where the hand-made intersections lie [m]
H, L, W = 7.0, 30.0, 3.5  # half size of the box, arm length, lane width [m]


# ---------------------------------------------------------------------- helpers
def latlon_of(x: float, y: float) -> tuple[float, float]:
    """lat/lon [deg] that :func:`utm_local` maps to (x, y) [m] (a few fixed-point steps)."""
    lat, lon = y / 110574.0, x / 111320.0
    for _ in range(6):
        got = utm_local([lat], [lon])[0]
        lat += (y - got[1]) / 110574.0
        lon += (x - got[0]) / 111320.0
    return lat, lon


class OsmWriter:
    """Builds a lanelet2 OSM file from local coordinates [m] around :data:`CENTRE`."""

    def __init__(self) -> None:
        self.nodes: dict[tuple[float, float], int] = {}
        self.ways: list[tuple[int, list[int], str]] = []
        self.relations: list[str] = []
        self.next_id = 1000

    def _id(self) -> int:
        self.next_id += 1
        return self.next_id

    def node(self, x: float, y: float) -> int:
        key = (round(x, 6), round(y, 6))
        if key not in self.nodes:
            self.nodes[key] = self._id()
        return self.nodes[key]

    def way(self, points: list[tuple[float, float]], kind: str = "line_thin") -> int:
        wid = self._id()
        self.ways.append((wid, [self.node(*p) for p in points], kind))
        return wid

    def lanelet(self, left: int, right: int, lanelet_id: int, *, one_way: bool = True) -> int:
        self.relations.append(
            f"<relation id='{lanelet_id}'>"
            f"<member type='way' ref='{left}' role='left'/>"
            f"<member type='way' ref='{right}' role='right'/>"
            "<tag k='type' v='lanelet'/><tag k='subtype' v='road'/>"
            f"<tag k='location' v='urban'/><tag k='one_way' v='{'yes' if one_way else 'no'}'/>"
            "</relation>"
        )
        return lanelet_id

    def right_of_way(self, priority: list[int], yields: list[int], ref_lines: list[int]) -> None:
        members = "".join(
            f"<member type='relation' ref='{i}' role='right_of_way'/>" for i in priority
        )
        members += "".join(f"<member type='relation' ref='{i}' role='yield'/>" for i in yields)
        members += "".join(f"<member type='way' ref='{i}' role='ref_line'/>" for i in ref_lines)
        self.relations.append(
            f"<relation id='{self._id()}'>{members}"
            "<tag k='type' v='regulatory_element'/><tag k='subtype' v='right_of_way'/>"
            "</relation>"
        )

    def write(self, path: Path) -> Path:
        out = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6'>"]
        for (x, y), nid in self.nodes.items():
            lat, lon = latlon_of(CENTRE[0] + x, CENTRE[1] + y)
            out.append(f"<node id='{nid}' lat='{lat:.12f}' lon='{lon:.12f}'/>")
        for wid, refs, kind in self.ways:
            nds = "".join(f"<nd ref='{r}'/>" for r in refs)
            out.append(f"<way id='{wid}'>{nds}<tag k='type' v='{kind}'/></way>")
        out += [*self.relations, "</osm>"]
        path.write_text("\n".join(out))
        return path


def four_way_osm(path: Path) -> Path:
    """A 4-way intersection, right-hand traffic, one lane each way and a second eastbound
    lane on the west arm turning right; the east-west road has priority.

    Lanelets: 100 EB_in, 101 EB_in2, 102 WB_out (west arm); 110 EB_out, 111 WB_in (east);
    120 NB_in, 121 SB_out (south); 130 NB_out, 131 SB_in (north); 140 EB_x, 141 WB_x,
    142 NB_x, 143 SB_x (straight through), 144 the right turn EB_in2 → SB_out. Every way
    runs towards +x or +y, so half the lanelets drive against their ways' order.
    """
    o = OsmWriter()
    a, b = -H - L, -H
    w0 = o.way([(a, 0), (-H - L / 2, 0), (b, 0)], "line_thin")
    ws = o.way([(a, -W), (b, -W)])
    ws2 = o.way([(a, -2 * W), (b, -2 * W)], "curbstone")
    wn = o.way([(a, W), (b, W)], "curbstone")
    e0 = o.way([(H, 0), (H + L, 0)])
    es = o.way([(H, -W), (H + L, -W)], "curbstone")
    en = o.way([(H, W), (H + L, W)], "curbstone")
    s0 = o.way([(0, a), (0, b)])
    se = o.way([(W, a), (W, b)], "curbstone")
    sw = o.way([(-W, a), (-W, b)], "curbstone")
    n0 = o.way([(0, H), (0, H + L)])
    ne = o.way([(W, H), (W, H + L)], "curbstone")
    nw = o.way([(-W, H), (-W, H + L)], "curbstone")
    o.lanelet(w0, ws, 100)
    o.lanelet(ws, ws2, 101)
    o.lanelet(w0, wn, 102)
    o.lanelet(e0, es, 110)
    o.lanelet(e0, en, 111)
    o.lanelet(s0, se, 120)
    o.lanelet(s0, sw, 121)
    o.lanelet(n0, ne, 130)
    o.lanelet(n0, nw, 131)
    cx = o.way([(-H, 0), (H, 0)], "virtual")
    o.lanelet(cx, o.way([(-H, -W), (H, -W)], "virtual"), 140)
    o.lanelet(cx, o.way([(H, W), (-H, W)], "virtual"), 141)
    cy = o.way([(0, -H), (0, H)], "virtual")
    o.lanelet(cy, o.way([(W, -H), (W, H)], "virtual"), 142)
    o.lanelet(cy, o.way([(-W, H), (-W, -H)], "virtual"), 143)
    o.lanelet(
        o.way([(-H, -W), (-W, -W), (0, -H)], "virtual"),
        o.way([(-H, -2 * W), (-W, -H)], "virtual"),
        144,
    )
    stop_s = o.way([(0, -H), (W, -H)], "stop_line")
    stop_n = o.way([(0, H), (-W, H)], "stop_line")
    o.right_of_way([100, 111], [120, 131], [stop_s, stop_n])
    return o.write(path)


def lane(m: LaneMap, lane_id: str | int) -> int:
    return m.lane_ids.index(str(lane_id))


def heading(m: LaneMap, lane_id: str | int) -> np.ndarray:
    c = m.centerlines[lane(m, lane_id)]
    d = c[-1] - c[0]
    return d / np.hypot(*d)


def succ_ids(m: LaneMap, lane_id: str | int) -> set[str]:
    return {m.lane_ids[s] for s in m.successors[lane(m, lane_id)]}


def on_lane_share(m: LaneMap, xy: np.ndarray) -> float:
    """Share of points ``(N, 2)`` [m] within half a lane width of some lane's centre line."""
    on = np.zeros(xy.shape[0], dtype=bool)
    for c, w in zip(m.centerlines, m.widths_m, strict=True):
        a, d = c[:-1], np.diff(c, axis=0)  # (S, 2)
        rel = xy[:, None, :] - a[None]  # (N, S, 2)
        t = np.clip((rel * d[None]).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0.0, 1.0)
        dist = np.hypot(*(rel - t[..., None] * d[None]).transpose(2, 0, 1)).min(axis=1)
        on |= dist <= 0.5 * w
    return float(on.mean())


# ---------------------------------------------------------------------- lanelet2 OSM
def test_utm_local_matches_lanelet2_projection() -> None:
    """A node of the INTERACTION map, as lanelet2's UtmProjector(Origin(0, 0)) puts it."""
    got = utm_local([0.00884570148], [0.00927236958])[0]
    np.testing.assert_allclose(got, [1033.2076494112844, 979.0582715795357], atol=1e-6)
    np.testing.assert_allclose(utm_local([0.0], [0.0])[0], [0.0, 0.0], atol=1e-9)


def test_hand_made_four_way_osm(tmp_path: Path) -> None:
    m = read_osm_xml(str(four_way_osm(tmp_path / "x.osm")))
    assert m.num_lanes == 14
    expect = {
        "100": (1, 0), "101": (1, 0), "102": (-1, 0), "110": (1, 0), "111": (-1, 0),
        "120": (0, 1), "121": (0, -1), "130": (0, 1), "131": (0, -1),
        "140": (1, 0), "141": (-1, 0), "142": (0, 1), "143": (0, -1),
    }  # fmt: skip
    for lid, d in expect.items():
        np.testing.assert_allclose(heading(m, lid), d, atol=1e-6, err_msg=lid)
    # centre lines lie between the bounds, on the right-hand side of the road
    np.testing.assert_allclose(m.centerlines[lane(m, "100")][:, 1], CENTRE[1] - W / 2, atol=1e-6)
    np.testing.assert_allclose(m.centerlines[lane(m, "111")][:, 1], CENTRE[1] + W / 2, atol=1e-6)
    np.testing.assert_allclose(m.centerlines[lane(m, "100")][0, 0], CENTRE[0] - H - L, atol=1e-6)
    straight = [lane(m, i) for i in expect]
    np.testing.assert_allclose(m.widths_m[straight], W, atol=1e-6)
    assert abs(m.widths_m[lane(m, "144")] - W) < 0.2  # the turn's bounds differ in length
    assert succ_ids(m, "100") == {"140"} and succ_ids(m, "140") == {"110"}
    assert succ_ids(m, "111") == {"141"} and succ_ids(m, "141") == {"102"}
    assert succ_ids(m, "120") == {"142"} and succ_ids(m, "142") == {"130"}
    assert succ_ids(m, "131") == {"143"} and succ_ids(m, "143") == {"121"}
    assert succ_ids(m, "101") == {"144"} and succ_ids(m, "144") == {"121"}
    assert succ_ids(m, "110") == set() and succ_ids(m, "102") == set()
    # neighbours drive the same way; the opposite lane across the centre line is none
    assert m.right[lane(m, "100")] == lane(m, "101") and m.left[lane(m, "101")] == lane(m, "100")
    assert m.left[lane(m, "100")] == -1 and m.left[lane(m, "102")] == -1
    assert m.left[lane(m, "140")] == -1 and m.left[lane(m, "141")] == -1
    assert (m.left >= 0).sum() == 1 and (m.right >= 0).sum() == 1
    # the four straight connectors cross each other; approaches and exits cross nothing
    inter = {m.lane_ids[k] for k in np.flatnonzero(m.intersection)}
    assert inter == {"140", "141", "142", "143"}
    # priorities: the east-west road first, also inside the intersection
    assert m.has_rules
    pr = dict(zip(m.lane_ids, m.priority.tolist(), strict=True))
    for lid in ("100", "111", "140", "141"):
        assert pr[lid] == RIGHT_OF_WAY_LEVEL, lid
    for lid in ("120", "131", "142", "143"):
        assert pr[lid] == YIELD_LEVEL, lid
    assert pr["101"] == pr["144"] == pr["110"] == 1
    assert pr["142"] < pr["140"]
    assert any("right_of_way" in n for n in m.notes)


def test_two_way_lanelet_is_two_lanes(tmp_path: Path) -> None:
    o = OsmWriter()
    left = o.way([(0, W / 2), (20, W / 2)])
    right = o.way([(0, -W / 2), (20, -W / 2)])
    o.lanelet(left, right, 7, one_way=False)
    m = read_map(o.write(tmp_path / "two.osm"))
    assert m.lane_ids == ("7", "7:inv")
    np.testing.assert_allclose(heading(m, "7"), (1, 0), atol=1e-6)
    np.testing.assert_allclose(heading(m, "7:inv"), (-1, 0), atol=1e-6)
    assert m.successors == ((), ()) and (m.left == -1).all() and (m.right == -1).all()
    assert not m.has_rules and (m.priority == m.priority[0]).all()


def test_osm_reader_equals_lanelet2(tmp_path: Path) -> None:
    """Where the lanelet2 package is installed, both readers give the same map; lanelet2's
    routing graph finds the same successors."""
    lanelet2 = pytest.importorskip("lanelet2")
    paths = [four_way_osm(tmp_path / "x.osm")]
    if INTERACTION_MAP.is_file():
        paths.append(INTERACTION_MAP)
    for path in paths:
        a = read_lanelet2_osm(str(path), use_lanelet2=False)
        b = read_lanelet2_osm(str(path), use_lanelet2=True)
        assert a.lane_ids == b.lane_ids and a.successors == b.successors
        for ca, cb in zip(a.centerlines, b.centerlines, strict=True):
            np.testing.assert_allclose(ca, cb, atol=1e-6)
        for name in ("left", "right", "priority", "intersection"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        assert b.notes[0].startswith("read with lanelet2")
        from lanelet2.projection import UtmProjector

        lmap = lanelet2.io.load(str(path), UtmProjector(lanelet2.io.Origin(0.0, 0.0)))
        rules = lanelet2.traffic_rules.create(
            lanelet2.traffic_rules.Locations.Germany, lanelet2.traffic_rules.Participants.Vehicle
        )
        graph = lanelet2.routing.RoutingGraph(lmap, rules)
        for ll in lmap.laneletLayer:
            assert {str(f.id) for f in graph.following(ll)} == succ_ids(a, ll.id), ll.id


@pytest.mark.skipif(not INTERACTION_MAP.is_file(), reason="shared/data is absent")
def test_interaction_map_fits_its_recording() -> None:
    """The all-way-stop intersection: 59 one-way lanelets; > 90% of the vehicle rows lie
    within a lane's band (centre line ± width/2) in the projection of the devkit."""
    m = read_osm_xml(str(INTERACTION_MAP))
    assert m.num_lanes == 59
    assert sum(len(s) for s in m.successors) >= 59 and (m.left >= 0).any()
    assert 10 <= int(m.intersection.sum()) < 40
    assert m.has_rules and any("all-way stop" in n for n in m.notes)
    assert 3.0 < float(np.median(m.widths_m)) < 4.5 and m.widths_m.max() < 6.0  # tapers too
    rows = np.loadtxt(
        INTERACTION / "vehicle_tracks_000.csv", delimiter=",", skiprows=1, usecols=(4, 5)
    )
    assert on_lane_share(m, rows) > 0.9
    # the all-way stop's four approaches share one level
    approaches = [lane(m, i) for i in ("30028", "30048", "30041", "30046")]
    assert len(set(m.priority[approaches].tolist())) == 1
    assert read_map(INTERACTION_MAP).num_lanes == 59


# ---------------------------------------------------------------------- Argoverse 2
def _bounds(centre: np.ndarray) -> tuple[list[dict[str, float]], list[dict[str, float]]]:
    t = np.gradient(centre, axis=0)
    t /= np.hypot(*t.T)[:, None]
    normal = np.stack([-t[:, 1], t[:, 0]], axis=1)  # to the left

    def pts(p: np.ndarray) -> list[dict[str, float]]:
        return [{"x": float(x), "y": float(y), "z": 0.0} for x, y in p]

    return pts(centre + normal * W / 2), pts(centre - normal * W / 2)


def av2_four_way(path: Path) -> dict[str, Any]:
    """An Argoverse 2 ``log_map_archive_*.json`` of a 4-way intersection (right-hand
    traffic): per arm an incoming and an outgoing lane (ids ``<arm>in``/``<arm>out`` as
    numbers), a second incoming lane on the west arm, and from each incoming a straight, a
    left and a right connector (``is_intersection``). The west incoming names the opposite
    lane as its left neighbour, as Argoverse 2 does; the reader must drop it."""
    arms = {"1": (-1.0, 0.0), "2": (1.0, 0.0), "3": (0.0, -1.0), "4": (0.0, 1.0)}
    segs: dict[str, dict[str, Any]] = {}

    def add(sid: str, centre: np.ndarray, inter: bool) -> None:
        lb, rb = _bounds(centre)
        segs[sid] = {
            "id": int(sid), "is_intersection": inter, "lane_type": "VEHICLE",
            "left_lane_boundary": lb, "right_lane_boundary": rb,
            "left_mark_type": "NONE", "right_mark_type": "NONE",
            "left_neighbor_id": None, "right_neighbor_id": None,
            "predecessors": [], "successors": [],
        }  # fmt: skip

    def right_of(t: np.ndarray) -> np.ndarray:
        return np.array([t[1], -t[0]])

    ends: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for arm, dv in arms.items():
        d = np.array(dv)
        t_in, t_out = -d, d
        p0 = (H + L) * d + right_of(t_in) * W / 2
        p1 = H * d + right_of(t_in) * W / 2
        add(f"{arm}0", np.linspace(p0, p1, 7), False)
        q0 = H * d + right_of(t_out) * W / 2
        add(f"{arm}1", np.linspace(q0, (H + L) * d + right_of(t_out) * W / 2, 7), False)
        ends[arm] = (p1, q0)
    add("12", np.linspace((-H - L, -1.5 * W), (-H, -1.5 * W), 7), False)  # 2nd lane, west
    for a, da in arms.items():
        for b, db in arms.items():
            if a == b:
                continue
            p, q = ends[a][0], ends[b][1]
            t_in, t_out = -np.array(da), np.array(db)
            s = np.linspace(0.0, 1.0, 15)[:, None]
            if abs(float(t_in @ t_out) - 1.0) < 1e-9:
                centre = p + s * (q - p)
            else:  # a quadratic Bézier curve through the corner of the two lanes
                m = np.linalg.solve(np.stack([t_in, -t_out], axis=1), q - p)
                corner = p + m[0] * t_in
                centre = (1 - s) ** 2 * p + 2 * s * (1 - s) * corner + s**2 * q
            sid = f"{a}{b}9"
            add(sid, centre, True)
            segs[f"{a}0"]["successors"].append(int(sid))
            segs[sid]["predecessors"].append(int(f"{a}0"))
            segs[sid]["successors"].append(int(f"{b}1"))
            segs[f"{b}1"]["predecessors"].append(int(sid))
    segs["10"]["left_neighbor_id"] = 11  # the opposite lane, as Argoverse 2 names it
    segs["10"]["right_neighbor_id"] = 12
    segs["12"]["left_neighbor_id"] = 10
    segs["10"]["successors"].append(999)  # a lane beyond the archive's edge
    data = {"lane_segments": segs, "drivable_areas": {}, "pedestrian_crossings": {}}
    path.write_text(json.dumps(data))
    return data


def test_av2_map_json(tmp_path: Path) -> None:
    path = tmp_path / "log_map_archive_0001.json"
    av2_four_way(path)
    m = read_map(path)
    assert m == m and m.num_lanes == 4 * 2 + 1 + 12
    assert not m.has_rules and (m.priority == 0).all()
    inter = {m.lane_ids[k] for k in np.flatnonzero(m.intersection)}
    assert inter == {f"{a}{b}9" for a in "1234" for b in "1234" if a != b}
    assert succ_ids(m, "10") == {"129", "139", "149"}  # 999 is not in the archive
    assert succ_ids(m, "139") == {"31"} and succ_ids(m, "12") == set()
    assert m.left[lane(m, "10")] == -1  # the opposite lane is no neighbour
    assert m.right[lane(m, "10")] == lane(m, "12") and m.left[lane(m, "12")] == lane(m, "10")
    assert any("neighbour link" in n for n in m.notes)
    np.testing.assert_allclose(m.centerlines[lane(m, "10")][0], (-H - L, -W / 2), atol=1e-9)
    np.testing.assert_allclose(heading(m, "10"), (1, 0), atol=1e-9)
    np.testing.assert_allclose(heading(m, "21"), (1, 0), atol=1e-9)
    straight = [lane(m, i) for i in ("10", "11", "20", "21", "129", "219", "349", "439")]
    np.testing.assert_allclose(m.widths_m[straight], W, atol=1e-6)
    assert np.all(np.abs(m.widths_m - W) < 0.5)  # turns: bounds resampled by arc length
    # a connector starts where its incoming lane ends and ends where its exit starts
    for a, b in (("10", "139"), ("139", "31")):
        np.testing.assert_allclose(
            m.centerlines[lane(m, a)][-1], m.centerlines[lane(m, b)][0], atol=1e-9
        )
    assert read_av2_map(str(path)).lane_ids == m.lane_ids


# ---------------------------------------------------------------------- bad input
def _one_line_error(path: Path, match: str) -> None:
    with pytest.raises(TrajectoryError, match=match) as err:
        read_map(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_bad_map_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty.osm"
    empty.write_text("<?xml version='1.0'?><osm version='0.6'><node id='1' lat='0' lon='0'/></osm>")
    _one_line_error(empty, "no lanelet")
    broken = tmp_path / "broken.osm"
    broken.write_text("<osm><node id='1'")
    _one_line_error(broken, "cannot read the OSM XML")
    other = tmp_path / "other.osm"
    other.write_text("<gpx/>")
    _one_line_error(other, "not an OSM file")
    no_way = tmp_path / "noway.osm"
    no_way.write_text(
        "<osm><relation id='5'><member type='way' ref='9' role='left'/>"
        "<member type='way' ref='8' role='right'/><tag k='type' v='lanelet'/></relation></osm>"
    )
    _one_line_error(no_way, "lanelet 5: left way 9 is missing")
    js = tmp_path / "map.json"
    js.write_text(json.dumps({"drivable_areas": {}}))
    _one_line_error(js, "lane_segments")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text("{")
    _one_line_error(bad_json, "cannot read the JSON map")
    seg = tmp_path / "seg.json"
    seg.write_text(json.dumps({"lane_segments": {"1": {"left_lane_boundary": [{"x": 0}]}}}))
    _one_line_error(seg, "lane segment 1: left_lane_boundary")
    txt = tmp_path / "map.txt"
    txt.write_text("lanes")
    _one_line_error(txt, "unknown map file")
    xml = tmp_path / "map.xml"
    xml.write_text("<svg/>")
    _one_line_error(xml, "CommonRoad scenario or OSM")
    _one_line_error(tmp_path / "missing.osm", "no such map file")


# ---------------------------------------------------------------------- CommonRoad
@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
@pytest.mark.parametrize(
    ("name", "lanelets"), [("USA_Lanker-1_1_T-1.xml", 91), ("USA_Peach-4_8_T-1.xml", 79)]
)
def test_commonroad_urban_maps(name: str, lanelets: int) -> None:
    """Every lanelet is a lane of its own: lanelets that cross at the intersection are
    different lanes, even where successor links chain them (the old reader's single lane)."""
    pytest.importorskip("commonroad")
    from socialrow.metrics.readers.commonroad import read_commonroad

    path = SHARED / "commonroad-ngsim" / name
    m = read_map(path)
    assert m.num_lanes == lanelets and len(set(m.lane_ids)) == lanelets
    assert sum(len(s) for s in m.successors) > lanelets // 2
    assert (m.left >= 0).any() and (m.right >= 0).any()
    pairs = m.zones.lanes
    assert pairs.shape[0] > 0 and (pairs[:, 0] != pairs[:, 1]).all()
    assert m.intersection.any() and not m.intersection.all()
    assert not m.has_rules  # NGSIM scenes carry speed limits (and signals), no yield signs
    assert any("no yield, stop or priority sign" in n for n in m.notes)
    # crossing lanes that successor links join (one lane before) are two lanes here
    chained = _chains(m)
    assert any(chained[a] == chained[b] for a, b in pairs)
    # neighbours drive the same way
    for k in np.flatnonzero(m.left >= 0):
        j = int(m.left[k])
        assert float(_dir(m, k) @ _dir(m, j)) > 0
    p = read_commonroad(str(path))
    assert p.lane_map is not None and p.lane_map.num_lanes == lanelets
    assert (p.lane_id == -1).all() and p.agent_type is not None and (p.agent_type == 0).all()
    assert p.notes == ["lanes from the map (matched along each vehicle's path)"]


def _dir(m: LaneMap, k: int) -> np.ndarray:
    c = m.centerlines[k]
    return c[-1] - c[0]


def _chains(m: LaneMap) -> list[int]:
    """Connected components of successor links (what the old reader used as lane ids)."""
    root = list(range(m.num_lanes))

    def find(a: int) -> int:
        while root[a] != a:
            a = root[a]
        return a

    for a, ss in enumerate(m.successors):
        for s in ss:
            root[find(a)] = find(s)
    return [find(a) for a in range(m.num_lanes)]


def test_commonroad_obstacle_types_are_known() -> None:
    """Every CommonRoad obstacle type maps onto a road-user type; parked vehicles are
    static."""
    pytest.importorskip("commonroad")
    from commonroad.scenario.obstacle import ObstacleType

    from socialrow.metrics.road_users import ROAD_USER_TYPES, type_codes

    codes, unknown = type_codes([t.value for t in ObstacleType])
    assert unknown is None
    named = dict(zip([t.value for t in ObstacleType], codes.tolist(), strict=True))
    assert ROAD_USER_TYPES[named["parkedVehicle"]] == "static"
    assert ROAD_USER_TYPES[named["taxi"]] == "car"


def _cr_lanelet(
    lanelet_id: int, start: tuple[float, float], end: tuple[float, float], **kw: Any
) -> Any:
    """A straight CommonRoad lanelet of width :data:`W` from ``start`` to ``end`` [m]."""
    from commonroad.scenario.lanelet import Lanelet

    centre = np.linspace(start, end, 5)
    t = (np.asarray(end) - np.asarray(start)) / np.hypot(*np.subtract(end, start))
    left = np.array([-t[1], t[0]]) * W / 2
    return Lanelet(centre + left, centre, centre - left, lanelet_id, **kw)


def test_commonroad_yield_sign_ranks_its_incoming_below() -> None:
    """A crossing of an east-west road and a northbound approach with a yield sign: the
    approach and the connector leaving it rank below the east-west lanes; neighbours only
    where they drive the same way; intersection flags from the intersection's incomings."""
    pytest.importorskip("commonroad")
    from commonroad.scenario.intersection import IncomingGroup, Intersection
    from commonroad.scenario.lanelet import LaneletNetwork
    from commonroad.scenario.traffic_sign import (
        TrafficSign,
        TrafficSignElement,
        TrafficSignIDGermany,
    )

    from socialrow.metrics.readers.commonroad import lane_map_from_network

    y1, y7 = -W / 2, -1.5 * W
    lanelets = [
        _cr_lanelet(1, (-40, y1), (-H, y1), successor=[5], adjacent_right=7,
                    adjacent_right_same_direction=True, adjacent_left=8,
                    adjacent_left_same_direction=False),
        _cr_lanelet(7, (-40, y7), (-H, y7), adjacent_left=1, adjacent_left_same_direction=True),
        _cr_lanelet(8, (-H, W / 2), (-40, W / 2), adjacent_left=1,
                    adjacent_left_same_direction=False),
        _cr_lanelet(5, (-H, y1), (H, y1), predecessor=[1], successor=[2]),
        _cr_lanelet(2, (H, y1), (40, y1), predecessor=[5]),
        _cr_lanelet(3, (W / 2, -40), (W / 2, -H), successor=[6], traffic_signs={100}),
        _cr_lanelet(6, (W / 2, -H), (W / 2, H), predecessor=[3], successor=[4]),
        _cr_lanelet(4, (W / 2, H), (W / 2, 40), predecessor=[6]),
    ]  # fmt: skip
    net = LaneletNetwork.create_from_lanelet_list(lanelets)
    sign = TrafficSign(
        100, [TrafficSignElement(TrafficSignIDGermany.YIELD, [])], {3}, np.array([W, -H - 1.0])
    )
    net.add_traffic_sign(sign, {3})
    net.add_intersection(
        Intersection(
            50,
            [
                IncomingGroup(51, incoming_lanelets={1, 7}, outgoing_straight={5}),
                IncomingGroup(52, incoming_lanelets={3}, outgoing_straight={6}),
            ],
        )
    )
    m = lane_map_from_network(net, source="synthetic")
    pr = dict(zip(m.lane_ids, m.priority.tolist(), strict=True))
    assert m.has_rules and pr["3"] == pr["6"] == 0
    assert pr["1"] == pr["5"] == pr["7"] == pr["2"] == 1
    inter = {m.lane_ids[k] for k in np.flatnonzero(m.intersection)}
    assert inter == {"5", "6"}
    assert m.right[lane(m, "1")] == lane(m, "7") and m.left[lane(m, "7")] == lane(m, "1")
    assert m.left[lane(m, "1")] == -1 and m.left[lane(m, "8")] == -1
    assert succ_ids(m, "1") == {"5"} and succ_ids(m, "3") == {"6"}
    np.testing.assert_allclose(m.widths_m, W)
    assert any("1 yielding" in n or "2 yielding" in n for n in m.notes)
