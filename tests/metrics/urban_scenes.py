"""Hand-made urban recordings with known answers: a four-way intersection's lane map and
vehicles driving given lane sequences at given speeds (used by the tests and by
``bench/score_speed.py``).

Coordinates are y-up (as recordings are); traffic keeps right. The junction is centred at the
origin; every arm has ``lanes`` lanes per direction of ``LANE_W`` metres (lane 0 next to the
centre line, the leftmost), incoming lanes end and outgoing lanes start ``BOX`` metres from
the centre, and connectors (straight on from every lane, right turns from the rightmost lane,
left turns from lane 0) join them inside the box.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from socialrow.metrics.lane_map import LaneMap

LANE_W = 3.5
BOX = 12.0
ARM = 80.0
DT = 0.1
HEADINGS = {"E": 0.0, "N": np.pi / 2, "W": np.pi, "S": -np.pi / 2}
"""Direction of travel of a vehicle *leaving* towards that side."""


def _rot(th: float) -> np.ndarray:
    return np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


def _arc(p0: np.ndarray, h0: float, p1: np.ndarray, h1: float, n: int = 24) -> np.ndarray:
    """A cubic Bézier from p0 (heading h0) to p1 (heading h1)."""
    d = np.hypot(*(p1 - p0)) * 0.55
    c0 = p0 + d * np.array([np.cos(h0), np.sin(h0)])
    c1 = p1 - d * np.array([np.cos(h1), np.sin(h1)])
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t**2 * c1 + t**3 * p1


def intersection_map(lanes: int = 1, *, priority_road: str | None = None) -> LaneMap:
    """The four-way junction (module docstring). Lane ids: ``in_<side>_<k>`` (approaching
    from ``side``, lane k = 0 leftmost), ``out_<side>_<k>`` (leaving towards ``side``),
    ``<from><to>_<k>`` connectors. ``priority_road``: ``"EW"`` gives the east-west road
    priority (its lanes level 1, the others 0); ``None``: no rules."""
    ids: list[str] = []
    lines: list[np.ndarray] = []
    approach = {"W": "E", "E": "W", "S": "N", "N": "S"}  # from side -> heading side
    for side, to in approach.items():
        th = HEADINGS[to]
        rot = _rot(th)
        for k in range(lanes):
            off = -(k + 0.5) * LANE_W  # right of the heading
            a = rot @ np.array([-ARM - BOX, off])
            b = rot @ np.array([-BOX, off])
            ids.append(f"in_{side}_{k}")
            lines.append(np.linspace(a, b, 9))
        th_out = HEADINGS[side]
        rot_o = _rot(th_out)
        for k in range(lanes):
            off = -(k + 0.5) * LANE_W
            a = rot_o @ np.array([BOX, off])
            b = rot_o @ np.array([BOX + ARM, off])
            ids.append(f"out_{side}_{k}")
            lines.append(np.linspace(a, b, 9))
    index = {i: n for n, i in enumerate(ids)}
    succ = [[] for _ in ids]
    left = [None] * len(ids)
    right = [None] * len(ids)
    for side in approach:
        for k in range(lanes - 1):  # lane 0 is next to the centre line: the leftmost
            for kind in ("in", "out"):
                right[index[f"{kind}_{side}_{k}"]] = f"{kind}_{side}_{k + 1}"
                left[index[f"{kind}_{side}_{k + 1}"]] = f"{kind}_{side}_{k}"
    turns = {
        "W": {"straight": "E", "right": "S", "left": "N"},
        "E": {"straight": "W", "right": "N", "left": "S"},
        "S": {"straight": "N", "right": "E", "left": "W"},
        "N": {"straight": "S", "right": "W", "left": "E"},
    }
    for frm, moves in turns.items():
        for move, to in moves.items():
            ks = range(lanes) if move == "straight" else [lanes - 1 if move == "right" else 0]
            for k in ks:
                a_line = lines[index[f"in_{frm}_{k}"]]
                b_line = lines[index[f"out_{to}_{k}"]]
                h0 = HEADINGS[approach[frm]]
                h1 = HEADINGS[to]
                if move == "straight":
                    conn = np.linspace(a_line[-1], b_line[0], 9)
                else:
                    conn = _arc(a_line[-1], h0, b_line[0], h1)
                cid = f"{frm}{to}_{k}"
                ids.append(cid)
                lines.append(conn)
                succ.append([f"out_{to}_{k}"])
                left.append(None)
                right.append(None)
                succ[index[f"in_{frm}_{k}"]].append(cid)
    n = len(ids)
    inter = [not (i.startswith("in_") or i.startswith("out_")) for i in ids]
    priority = None
    if priority_road is not None:
        major = set(priority_road)

        def level(i: str) -> int:
            if i.startswith("in_") or i.startswith("out_"):
                return 1 if i.split("_")[1] in major else 0
            return 1 if i[0] in major else 0

        priority = [level(i) for i in ids]
    return LaneMap.from_lanes(
        ids, lines, LANE_W, successors=succ[:n], left=left, right=right,
        priority=priority, intersection=inter, source="<intersection>",
    )  # fmt: skip


def route(frm: str, to: str, k: int = 0) -> list[str]:
    """Lane ids of a drive from side ``frm`` to side ``to`` on lane k."""
    return [f"in_{frm}_{k}", f"{frm}{to}_{k}", f"out_{to}_{k}"]


@dataclass
class Drive:
    """A vehicle driving lane ids ``lanes`` from ``s0`` [m] along them, with speed profile
    ``speed(t)`` [m/s] from time ``t0`` [s] for ``duration`` [s]."""

    vid: int
    lanes: list[str]
    s0: float
    t0: float
    duration: float
    speed: float | list[tuple[float, float]] = 10.0
    length: float = 4.5
    width: float = 1.8
    agent_type: str = "car"
    lateral: float | list[tuple[float, float]] = 0.0
    """Offset to the left of the lane centre [m], or ``(t, offset)`` points from ``t0``."""


def _polyline(lane_map: LaneMap, lane_ids: list[str]) -> np.ndarray:
    index = {i: n for n, i in enumerate(lane_map.lane_ids)}
    parts = [lane_map.centerlines[index[i]] for i in lane_ids]
    pts = [parts[0]] + [
        p[1:] if np.allclose(p[0], q[-1]) else p for q, p in itertools.pairwise(parts)
    ]
    return np.concatenate(pts)


def _speed_at(profile: float | list[tuple[float, float]], t: np.ndarray) -> np.ndarray:
    if isinstance(profile, int | float):
        return np.full(t.shape, float(profile))
    ts, vs = zip(*profile, strict=True)
    return np.interp(t, ts, vs)


def drive_rows(lane_map: LaneMap, d: Drive) -> dict[str, np.ndarray]:
    """The rows of one :class:`Drive` (positions by arc length along its lanes)."""
    line = _polyline(lane_map, d.lanes)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
    steps = round(d.duration / DT) + 1
    t = d.t0 + DT * np.arange(steps)
    v = _speed_at(d.speed, t - d.t0)
    s = d.s0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    s = np.minimum(s, cum[-1])
    x = np.interp(s, cum, line[:, 0])
    y = np.interp(s, cum, line[:, 1])
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, line.shape[0] - 2)
    dirv = line[seg + 1] - line[seg]
    th = np.arctan2(dirv[:, 1], dirv[:, 0])
    lat = _speed_at(d.lateral, t - d.t0)
    x = x - lat * np.sin(th)
    y = y + lat * np.cos(th)
    frame = np.round(t / DT).astype(np.int64)
    n = t.size
    return {
        "vehicle_id": np.full(n, d.vid),
        "frame": frame,
        "t_s": frame * DT,
        "x_m": x,
        "y_m": y,
        "heading_rad": th,
        "speed_mps": v,
        "length_m": np.full(n, d.length),
        "width_m": np.full(n, d.width),
        "agent_type": np.array([d.agent_type] * n, dtype=object),
    }


def recording(lane_map: LaneMap, drives: list[Drive], angle_rad: float = 0.0) -> pa.Table:
    """A generic-format table of the drives (rotated by ``angle_rad`` about the origin)."""
    parts = [drive_rows(lane_map, d) for d in drives]
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    if angle_rad:
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        x, y = cols["x_m"], cols["y_m"]
        cols["x_m"], cols["y_m"] = c * x - s * y, s * x + c * y
        cols["heading_rad"] = np.angle(np.exp(1j * (cols["heading_rad"] + angle_rad)))
    out = {k: (pa.array(v.tolist()) if v.dtype == object else pa.array(v)) for k, v in cols.items()}
    return pa.table(out)


def av2_map_json(lane_map: LaneMap) -> dict[str, object]:
    """The map as an Argoverse 2 ``log_map_archive_*.json`` object (boundaries at half the
    lane width to either side of each centre line)."""
    segs: dict[str, object] = {}
    for k, sid in enumerate(lane_map.lane_ids):
        c = lane_map.centerlines[k]
        d = np.gradient(c, axis=0)
        nrm = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.hypot(d[:, 0], d[:, 1])[:, None]
        half = 0.5 * float(lane_map.widths_m[k])

        def pts(a: np.ndarray) -> list[dict[str, float]]:
            return [{"x": float(x), "y": float(y), "z": 0.0} for x, y in a]

        segs[sid] = {
            "id": sid,
            "is_intersection": bool(lane_map.intersection[k]),
            "lane_type": "VEHICLE",
            "left_lane_boundary": pts(c + half * nrm),
            "right_lane_boundary": pts(c - half * nrm),
            "left_mark_type": "DASHED_WHITE",
            "right_mark_type": "SOLID_WHITE",
            "left_neighbor_id": lane_map.lane_ids[lane_map.left[k]]
            if lane_map.left[k] >= 0
            else None,
            "right_neighbor_id": lane_map.lane_ids[lane_map.right[k]]
            if lane_map.right[k] >= 0
            else None,
            "predecessors": [lane_map.lane_ids[p] for p in lane_map.predecessors[k]],
            "successors": [lane_map.lane_ids[s] for s in lane_map.successors[k]],
        }
    return {"lane_segments": segs, "drivable_areas": {}, "pedestrian_crossings": {}}


ROUTES_2_LANES: tuple[tuple[str, str, int], ...] = tuple(
    (frm, to, k)
    for frm, to, k in [
        *((f, t, k) for f, t in (("W", "E"), ("E", "W"), ("S", "N"), ("N", "S")) for k in (0, 1)),
        ("W", "N", 0), ("E", "S", 0), ("S", "W", 0), ("N", "E", 0),
        ("W", "S", 1), ("E", "N", 1), ("S", "E", 1), ("N", "W", 1),
    ]
)  # fmt: skip
"""Every route of :func:`intersection_map` with 2 lanes: straight on from both lanes, left
turns from lane 0, right turns from lane 1."""


def busy_junction(rows: int, per_frame: int = 40, seed: int = 0) -> tuple[LaneMap, pa.Table]:
    """A 2-lane four-way junction with about ``per_frame`` vehicles in every frame driving
    random routes at 7-13 m/s (positions on their lanes, as :func:`drive_rows`), ``rows``
    rows sorted by frame then vehicle — traffic for timing, not a physical simulation
    (vehicles pass through one another at the crossings)."""
    rng = np.random.default_rng(seed)
    m = intersection_map(2)
    length = 2 * ARM + 2 * BOX + 10.0
    life_s = length / 10.0
    rate = per_frame / life_s  # vehicles entering per second
    drives: list[Drive] = []
    total, vid, t0 = 0, 0, 0.0
    while total < rows:
        frm, to, k = ROUTES_2_LANES[int(rng.integers(len(ROUTES_2_LANES)))]
        speed = float(rng.uniform(7.0, 13.0))
        dur = round((2 * ARM + 2 * BOX - 5.0) / speed, 1)
        drives.append(Drive(vid, route(frm, to, k), 0.0, round(t0, 1), dur, speed))
        total += round(dur / DT) + 1
        vid += 1
        t0 += float(rng.exponential(1.0 / rate))
    table = recording(m, drives)
    order = np.lexsort((np.asarray(table["vehicle_id"]), np.asarray(table["frame"])))
    table = table.take(pa.array(order)).drop_columns(["agent_type"])
    return m, table.slice(0, rows)


def write_av2(folder: Path, lane_map: LaneMap, drives: list[Drive]) -> Path:
    """The drives as an Argoverse 2 scenario (``scenario_hand.parquet``, 10 Hz, no sizes:
    Argoverse 2 has none) with the map beside it (``log_map_archive_hand.json``)."""
    import json

    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    parts = [drive_rows(lane_map, d) for d in drives]
    c = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    n = c["vehicle_id"].size
    av2_type = {"car": "vehicle", "bicycle": "cyclist", "pedestrian": "pedestrian"}
    table = pa.table(
        {
            "observed": np.ones(n, dtype=bool),
            "track_id": [str(v) for v in c["vehicle_id"].tolist()],
            "object_type": [av2_type[t] for t in c["agent_type"].tolist()],
            "object_category": np.full(n, 2),
            "timestep": c["frame"],
            "position_x": c["x_m"],
            "position_y": c["y_m"],
            "heading": c["heading_rad"],
            "velocity_x": c["speed_mps"] * np.cos(c["heading_rad"]),
            "velocity_y": c["speed_mps"] * np.sin(c["heading_rad"]),
            "scenario_id": ["hand"] * n,
            "start_timestamp": np.zeros(n, dtype=np.int64),
            "end_timestamp": np.zeros(n, dtype=np.int64),
            "num_timestamps": np.full(n, int(c["frame"].max()) + 1),
            "focal_track_id": [str(drives[0].vid)] * n,
            "city": ["PIT"] * n,
        }
    )
    path = folder / "scenario_hand.parquet"
    pq.write_table(table, path)
    (folder / "log_map_archive_hand.json").write_text(json.dumps(av2_map_json(lane_map)))
    return path


def write_scenarionet(path: Path, lane_map: LaneMap, drives: list[Drive]) -> Path:
    """The drives as a ScenarioNet pickle (tracks on one clock, ``valid`` where a drive has
    a row) with the map's lanes as ``map_features`` (centre lines, successors, neighbours)."""
    import pickle

    parts = [drive_rows(lane_map, d) for d in drives]
    frames = np.unique(np.concatenate([p["frame"] for p in parts]))
    f0, steps = int(frames.min()), int(frames.max() - frames.min()) + 1
    kind = {"car": "VEHICLE", "bicycle": "CYCLIST", "pedestrian": "PEDESTRIAN"}
    tracks: dict[str, object] = {}
    for d, p in zip(drives, parts, strict=True):
        k = p["frame"] - f0
        pos = np.zeros((steps, 3))
        head, vel = np.zeros(steps), np.zeros((steps, 2))
        valid = np.zeros(steps, dtype=bool)
        pos[k, 0], pos[k, 1], head[k] = p["x_m"], p["y_m"], p["heading_rad"]
        vel[k, 0] = p["speed_mps"] * np.cos(p["heading_rad"])
        vel[k, 1] = p["speed_mps"] * np.sin(p["heading_rad"])
        valid[k] = True
        tracks[str(d.vid)] = {
            "type": kind[d.agent_type],
            "state": {
                "position": pos,
                "heading": head,
                "velocity": vel,
                "length": np.full((steps, 1), d.length),
                "width": np.full((steps, 1), d.width),
                "height": np.full((steps, 1), 1.5),
                "valid": valid,
            },
            "metadata": {"object_id": str(d.vid)},
        }
    features: dict[str, object] = {}
    for k, sid in enumerate(lane_map.lane_ids):

        def ids(lanes: tuple[int, ...] | list[int]) -> list[str]:
            return [lane_map.lane_ids[i] for i in lanes]

        features[sid] = {
            "type": "LANE_SURFACE_STREET",
            "polyline": np.column_stack(
                [lane_map.centerlines[k], np.zeros(len(lane_map.centerlines[k]))]
            ),
            "entry_lanes": ids(lane_map.predecessors[k]),
            "exit_lanes": ids(lane_map.successors[k]),
            "left_neighbor": [{"feature_id": lane_map.lane_ids[lane_map.left[k]]}]
            if lane_map.left[k] >= 0
            else [],
            "right_neighbor": [{"feature_id": lane_map.lane_ids[lane_map.right[k]]}]
            if lane_map.right[k] >= 0
            else [],
        }
    scenario = {
        "id": "hand",
        "version": "hand-made",
        "length": steps,
        "tracks": tracks,
        "map_features": features,
        "dynamic_map_states": {},
        "metadata": {"ts": np.round((frames.min() + np.arange(steps)) * DT, 6), "dataset": "hand"},
    }
    path.write_bytes(pickle.dumps(scenario))
    return path


def write_ind(folder: Path, lane_map: LaneMap, drives: list[Drive]) -> Path:
    """The drives as an inD recording (``00_tracks.csv`` with heading in degrees,
    ``00_tracksMeta.csv`` with the class, ``00_recordingMeta.csv`` at 10 Hz); inD has no map
    in these files, so lanes come from the paths."""
    folder.mkdir(parents=True, exist_ok=True)
    head = ("recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,"
            "xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,"
            "lonAcceleration,latAcceleration")  # fmt: skip
    lines, meta = (
        [head],
        ["recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class"],
    )
    for d in drives:
        p = drive_rows(lane_map, d)
        for k in range(p["frame"].size):
            th = float(p["heading_rad"][k])
            v = float(p["speed_mps"][k])
            lines.append(
                f"0,{d.vid},{int(p['frame'][k])},{k},{float(p['x_m'][k])!r},{float(p['y_m'][k])!r},"
                f"{float(np.degrees(th) % 360.0)!r},{d.width},{d.length},{float(v * np.cos(th))!r},"
                f"{float(v * np.sin(th))!r},0,0,{v!r},0,0,0"
            )
        meta.append(
            f"0,{d.vid},{int(p['frame'][0])},{int(p['frame'][-1])},{p['frame'].size},"
            f"{d.width},{d.length},{d.agent_type}"
        )
    (folder / "00_tracks.csv").write_text("\n".join(lines) + "\n")
    (folder / "00_tracksMeta.csv").write_text("\n".join(meta) + "\n")
    (folder / "00_recordingMeta.csv").write_text("recordingId,locationId,frameRate\n0,1,10\n")
    return folder / "00_tracks.csv"
