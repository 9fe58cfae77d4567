"""CommonRoad XML scenarios, read with the optional ``commonroad-io`` package.

Every dynamic obstacle with a trajectory prediction becomes one vehicle: its initial state and
each state of its trajectory give position (centre), orientation, velocity and the time step;
``scenario.dt`` is the frame period. The shape gives the size (a rectangle's length and width,
a circle's diameter, a polygon's extent in its own frame). Uncertain values (intervals) are
replaced by their centre.

Lanes come from the lanelet network: a position's lanelet is the one containing it (the one
best aligned with the heading where lanelets overlap), and lanelets chained by
successor/predecessor links form one lane, so driving on into the next lanelet is not a lane
change while moving to an adjacent lanelet is. Positions outside every lanelet get lane -1.

``commonroad-io`` prints notes about old file versions; they are swallowed (the library never
prints). Install it with ``pip install 'socialrow[commonroad]'``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings
from typing import Any

import numpy as np

from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.formats import Prepared


def _value(v: Any) -> float:
    """A float from an exact value or the centre of an interval."""
    if hasattr(v, "start") and hasattr(v, "end"):
        return 0.5 * (float(v.start) + float(v.end))
    return float(v)


def _position(p: Any) -> tuple[float, float]:
    if hasattr(p, "center"):  # an uncertain position given as a shape
        p = p.center
    arr = np.asarray(p, dtype=np.float64).reshape(-1)
    return float(arr[0]), float(arr[1])


def _shape_size(shape: Any) -> tuple[float, float]:
    """(length, width) of a CommonRoad shape in its own frame [m]."""
    if hasattr(shape, "length") and hasattr(shape, "width"):
        return float(shape.length), float(shape.width)
    if hasattr(shape, "radius"):
        d = 2.0 * float(shape.radius)
        return d, d
    if hasattr(shape, "vertices"):
        v = np.asarray(shape.vertices, dtype=np.float64)
        return float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1]))
    if hasattr(shape, "shapes"):
        sizes = [_shape_size(s) for s in shape.shapes]
        return max(s[0] for s in sizes), max(s[1] for s in sizes)
    raise ValueError(f"unsupported shape {type(shape).__name__}")


def _lane_components(network: Any) -> dict[int, int]:
    """Lanelet id → lane id: connected components of successor/predecessor links."""
    parent: dict[int, int] = {}

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    ids = sorted(int(la.lanelet_id) for la in network.lanelets)
    for i in ids:
        parent[i] = i
    for la in network.lanelets:
        for nxt in list(la.successor or []) + list(la.predecessor or []):
            if int(nxt) in parent:
                ra, rb = find(int(la.lanelet_id)), find(int(nxt))
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    roots = sorted({find(i) for i in ids})
    number = {r: k for k, r in enumerate(roots)}
    return {i: number[find(i)] for i in ids}


def _lanelet_direction(lanelet: Any, point: tuple[float, float]) -> float:
    """Direction of a lanelet's centre line near a point [rad]."""
    cv = np.asarray(lanelet.center_vertices, dtype=np.float64)
    if cv.shape[0] < 2:
        return 0.0
    d = np.hypot(cv[:, 0] - point[0], cv[:, 1] - point[1])
    k = int(np.clip(np.argmin(d), 0, cv.shape[0] - 2))
    seg = cv[k + 1] - cv[k]
    return float(np.arctan2(seg[1], seg[0]))


def read_commonroad(path: str) -> Prepared:
    """Reads a CommonRoad XML scenario's dynamic obstacles.

    Args:
        path: the ``.xml`` file.

    Returns:
        The prepared recording (lanes from the lanelet network).

    Raises:
        TrajectoryError: when ``commonroad-io`` is missing, the file does not parse, or it has
            no dynamic obstacle with a trajectory.
    """
    try:
        from commonroad.common.file_reader import CommonRoadFileReader
    except ImportError:
        raise TrajectoryError(
            path,
            "reading CommonRoad XML needs the optional package commonroad-io: "
            "pip install 'socialrow[commonroad]'",
        ) from None
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            logging.disable(logging.WARNING)
            try:
                scenario, _problems = CommonRoadFileReader(path).open()
            finally:
                logging.disable(logging.NOTSET)
    except Exception as exc:  # commonroad-io raises many kinds on malformed files
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrajectoryError(path, f"cannot read the CommonRoad scenario ({msg})") from None

    dt = float(scenario.dt)
    rows: dict[str, list[float]] = {k: [] for k in ("id", "step", "x", "y", "th", "v", "l", "w")}
    skipped: list[int] = []
    for obs in scenario.dynamic_obstacles:
        traj = getattr(obs.prediction, "trajectory", None)
        if traj is None:
            skipped.append(int(obs.obstacle_id))
            continue
        try:
            length, width = _shape_size(obs.obstacle_shape)
        except ValueError as exc:
            raise TrajectoryError(path, f"obstacle {obs.obstacle_id}: {exc}") from None
        for st in [obs.initial_state, *traj.state_list]:
            try:
                x, y = _position(st.position)
                step = st.time_step
                if hasattr(step, "start"):
                    raise TrajectoryError(
                        path, f"obstacle {obs.obstacle_id}: uncertain time step {step}"
                    )
                rows["id"].append(float(obs.obstacle_id))
                rows["step"].append(float(step))
                rows["x"].append(x)
                rows["y"].append(y)
                rows["th"].append(_value(st.orientation))
                rows["v"].append(abs(_value(st.velocity)))
                rows["l"].append(length)
                rows["w"].append(width)
            except AttributeError as exc:
                raise TrajectoryError(
                    path,
                    f"obstacle {obs.obstacle_id} time step "
                    f"{getattr(st, 'time_step', '?')}: state lacks {exc.name or exc}",
                ) from None
    if not rows["id"]:
        raise TrajectoryError(path, "no dynamic obstacle with a trajectory in the scenario")
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in rows.items()}
    for key, what in (
        ("x", "position"),
        ("y", "position"),
        ("th", "orientation"),
        ("v", "velocity"),
    ):
        bad = np.flatnonzero(~np.isfinite(arr[key]))
        if bad.size:
            i = int(bad[0])
            raise TrajectoryError(
                path,
                f"obstacle {int(arr['id'][i])} time step {int(arr['step'][i])}: "
                f"{what} is not finite",
            )
    for key in ("l", "w"):
        bad = np.flatnonzero(arr[key] <= 0)
        if bad.size:
            raise TrajectoryError(path, f"obstacle {int(arr['id'][bad[0]])}: size must be > 0")

    lane = _lanes_from_lanelets(scenario.lanelet_network, arr["x"], arr["y"], arr["th"])
    n = arr["id"].shape[0]
    raw = RawTable(
        columns={
            "vehicle_id": "obstacle id",
            "frame": "time_step",
            "x": "position",
            "y": "position",
            "heading": "orientation",
            "speed": "velocity",
        },
        all_columns=["obstacle id", "time_step", "position", "orientation", "velocity", "shape"],
        member_labels=[path],
        member_starts=np.zeros(1, dtype=np.int64),
        num_rows=n,
    )
    p = Prepared(
        raw,
        "commonroad",
        arr["id"].astype(np.int64),
        arr["x"],
        arr["y"],
        arr["l"],
        arr["w"],
        lane,
        frame=arr["step"],
        t_s=arr["step"] * dt,
        heading_rad=arr["th"],
        speed_mps=arr["v"],
        frame_rate_hz=1.0 / dt,
    )
    p.notes.append("lanes from the lanelet network (successor chains)")
    if skipped:
        p.warnings.append(f"{len(skipped)} dynamic obstacle(s) without a trajectory skipped")
    if (lane < 0).any():
        p.warnings.append(f"{int((lane < 0).sum())} position(s) outside every lanelet: lane -1")
    return p


def _lanes_from_lanelets(network: Any, x: np.ndarray, y: np.ndarray, th: np.ndarray) -> np.ndarray:
    comp = _lane_components(network)
    points = [np.array([a, b]) for a, b in zip(x, y, strict=True)]
    found = network.find_lanelet_by_position(points)
    lane = np.full(x.shape[0], -1, dtype=np.int64)
    for i, ids in enumerate(found):
        if not ids:
            continue
        if len(ids) == 1:
            best = int(ids[0])
        else:
            pt = (float(x[i]), float(y[i]))
            errs = [
                abs(
                    np.angle(
                        np.exp(1j * (th[i] - _lanelet_direction(network.find_lanelet_by_id(j), pt)))
                    )
                )
                for j in ids
            ]
            best = int(ids[int(np.argmin(errs))])
        lane[i] = comp.get(best, -1)
    return lane
