"""CommonRoad XML scenarios, read with the optional ``commonroad-io`` package.

Every dynamic obstacle with a trajectory prediction becomes one road user: its initial state
and each state of its trajectory give position (centre), orientation, velocity and the time
step; ``scenario.dt`` is the frame period. The shape gives the size (a rectangle's length and
width, a circle's diameter, a polygon's extent in its own frame). Uncertain values
(intervals) are replaced by their centre. ``obstacle_type`` gives the road-user type
(:mod:`socialrow.metrics.road_users`: ``parkedVehicle`` is ``static``, ``taxi`` a car …).

The lanelet network becomes the recording's lane map (``Prepared.lane_map``,
:func:`lane_map_from_network`); rows carry no lane id (-1): lanes come from the map, matched
along each vehicle's path (:mod:`socialrow.metrics.map_matching`), so that lanelets that
cross at an intersection stay different lanes. (Earlier versions joined lanelets chained by
successor links into one lane id, which merged every approach of an intersection into one
lane.)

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

from socialrow.metrics.lane_map import DEFAULT_LANE_WIDTH_M, LaneMap
from socialrow.metrics.readers.columns import RawTable
from socialrow.metrics.readers.errors import TrajectoryError
from socialrow.metrics.readers.formats import Prepared
from socialrow.metrics.road_users import type_codes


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


YIELD_SIGNS = frozenset({"YIELD", "STOP"})
"""Traffic-sign element names (any country's ``TrafficSignID…`` enum) that make a lanelet
yield."""
PRIORITY_SIGNS = frozenset({"PRIORITY", "RIGHT_OF_WAY", "PRIORITY_OVER_ONCOMING"})
"""Sign names that give a lanelet priority."""
ALL_WAY_STOP_SIGNS = frozenset({"STOP_4_WAY", "ALL_WAY_STOP"})
"""Sign names of an all-way stop: every approach at one level."""
YIELD_LEVEL, BASE_LEVEL, PRIORITY_LEVEL = 0, 1, 2
"""Priority levels of yielding, unsigned and priority lanelets."""


def _open_scenario(path: str) -> Any:
    """The scenario of a CommonRoad file, commonroad-io's prints and warnings swallowed."""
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
    return scenario


def _ids(values: Any) -> list[int]:
    return [int(v) for v in (values or ())]


def _sign_names(network: Any, lanelet: Any) -> set[str]:
    """The element names (``YIELD``, ``MAX_SPEED`` …) of the signs on a lanelet."""
    names: set[str] = set()
    for sid in lanelet.traffic_signs or ():
        sign = network.find_traffic_sign_by_id(sid)
        for el in getattr(sign, "traffic_sign_elements", None) or ():
            names.add(str(getattr(el.traffic_sign_element_id, "name", "")).upper())
    return names


def _incomings(network: Any) -> list[tuple[list[int], list[int]]]:
    """``(incoming lanelets, lanelets leaving it inside the intersection)`` of every incoming
    of every intersection (commonroad-io's ``outgoing_*``, formerly ``successors_*``)."""
    out = []
    for inter in network.intersections or ():
        for inc in inter.incomings or ():
            conn: list[int] = []
            for side in ("right", "straight", "left"):
                for name in (f"outgoing_{side}", f"successors_{side}"):
                    conn += _ids(getattr(inc, name, None))
            out.append((_ids(inc.incoming_lanelets), sorted(set(conn))))
    return out


def lane_map_from_network(network: Any, *, source: str = "<lanelet network>") -> LaneMap:
    """The lane map of a CommonRoad lanelet network: one directed lane per lanelet.

    * centre line ``center_vertices``, width the mean distance of ``left_vertices`` and
      ``right_vertices``;
    * successors as given; left/right neighbours only where ``adj_left_same_direction`` /
      ``adj_right_same_direction``;
    * ``intersection``: the lanelets leaving an intersection's incomings (``outgoing_left``,
      ``outgoing_straight``, ``outgoing_right``); a network without intersections marks the
      lanelets whose centre line crosses another's, as lanelet2 maps do;
    * priorities from traffic signs: a lanelet with a yield or stop sign (:data:`YIELD_SIGNS`)
      is at level 0, one with a priority sign (:data:`PRIORITY_SIGNS`) at 2, others at 1; a
      sign on an incoming lanelet applies to its whole incoming and the lanelets leaving it.
      All-way stop signs give one level to all; without any of these signs (speed limits,
      traffic lights only) the map has no rules (``has_rules`` False). Signals decide by
      phase, not by lane, and ``isLeftOf`` only orders incomings pairwise — neither gives a
      lane level, and :mod:`socialrow.metrics.priority` handles such events by its next rules.

    Args:
        network: ``scenario.lanelet_network``.
        source: the file, for messages.

    Raises:
        TrajectoryError: without lanelets.
    """
    lanelets = sorted(network.lanelets, key=lambda la: int(la.lanelet_id))
    if not lanelets:
        raise TrajectoryError(source, "the lanelet network has no lanelets")
    ids = [str(int(la.lanelet_id)) for la in lanelets]
    index = {int(la.lanelet_id): k for k, la in enumerate(lanelets)}
    centres = [np.asarray(la.center_vertices, np.float64)[:, :2] for la in lanelets]
    widths = np.array(
        [
            float(
                np.hypot(
                    *(
                        np.asarray(la.left_vertices, np.float64)[:, :2]
                        - np.asarray(la.right_vertices, np.float64)[:, :2]
                    ).T
                ).mean()
            )
            for la in lanelets
        ]
    )
    widths = np.where(np.isfinite(widths) & (widths > 0), widths, DEFAULT_LANE_WIDTH_M)
    successors = [[str(s) for s in _ids(la.successor)] for la in lanelets]
    left = [
        str(int(la.adj_left)) if la.adj_left is not None and la.adj_left_same_direction else None
        for la in lanelets
    ]
    right = [
        str(int(la.adj_right)) if la.adj_right is not None and la.adj_right_same_direction else None
        for la in lanelets
    ]
    notes: list[str] = []
    incomings = _incomings(network)
    inter = np.zeros(len(lanelets), dtype=bool)
    for _, conn in incomings:
        inter[[index[c] for c in conn if c in index]] = True
    if incomings:
        notes.append(f"{int(inter.sum())} lanelet(s) leave an intersection's incomings")
    names = [_sign_names(network, la) for la in lanelets]
    level = np.full(len(lanelets), BASE_LEVEL, dtype=np.int64)
    for k, nm in enumerate(names):
        if nm & YIELD_SIGNS:
            level[k] = YIELD_LEVEL
        elif nm & PRIORITY_SIGNS:
            level[k] = PRIORITY_LEVEL
    for inc, conn in incomings:
        members = [index[i] for i in inc + conn if i in index]
        signed = [int(level[index[i]]) for i in inc if i in index and level[index[i]] != BASE_LEVEL]
        if signed:
            level[members] = min(signed)
    all_way = any(nm & ALL_WAY_STOP_SIGNS for nm in names)
    ruled = bool((level != BASE_LEVEL).any())
    if ruled:
        notes.append(
            f"priorities from traffic signs: {int((level == YIELD_LEVEL).sum())} yielding, "
            f"{int((level == PRIORITY_LEVEL).sum())} priority lanelet(s)"
        )
    elif all_way:
        notes.append("all-way stop: every approach at one priority level (nobody by lane)")
    else:
        seen = sorted(set().union(*names)) if names else []
        notes.append(
            "no yield, stop or priority sign: no priorities by lane"
            + (f" (signs: {', '.join(seen)})" if seen else "")
        )
    lights = len(getattr(network, "traffic_lights", None) or ())
    if lights:
        notes.append(f"{lights} traffic light(s): they order traffic by phase, not read")
    priority = level if (ruled or all_way) else None
    plain = LaneMap.from_lanes(
        ids, centres, widths, successors=successors, left=left, right=right,
        priority=priority, intersection=inter, source=source,
    )  # fmt: skip
    if not incomings:
        inter = np.zeros(len(lanelets), dtype=bool)
        inter[plain.zones.lanes.reshape(-1)] = True
        notes.append(
            f"no intersection in the network: {int(inter.sum())} lanelet(s) that cross "
            "another marked as intersection connectors"
        )
    return LaneMap.from_lanes(
        ids, centres, widths, successors=successors, left=left, right=right,
        priority=priority, intersection=inter, source=source, notes=notes,
    )  # fmt: skip


def read_commonroad_map(path: str) -> LaneMap:
    """The lane map of a CommonRoad scenario's lanelet network (:func:`lane_map_from_network`).

    Raises:
        TrajectoryError: when ``commonroad-io`` is missing, the file does not parse, or it has
            no lanelets.
    """
    return lane_map_from_network(_open_scenario(path).lanelet_network, source=path)


def read_commonroad(path: str) -> Prepared:
    """Reads a CommonRoad XML scenario's dynamic obstacles and its lanelet network.

    Args:
        path: the ``.xml`` file.

    Returns:
        The prepared recording: lane ids -1, ``lane_map`` from the lanelets (module
        docstring), ``agent_type`` from the obstacle types.

    Raises:
        TrajectoryError: when ``commonroad-io`` is missing, the file does not parse, it has
            no dynamic obstacle with a trajectory, or an obstacle type is unknown.
    """
    scenario = _open_scenario(path)
    dt = float(scenario.dt)
    rows: dict[str, list[float]] = {k: [] for k in ("id", "step", "x", "y", "th", "v", "l", "w")}
    kinds: list[str] = []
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
        kind = str(getattr(obs.obstacle_type, "value", obs.obstacle_type))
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
                kinds.append(kind)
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
    codes, unknown = type_codes(kinds)
    if unknown is not None:
        raise TrajectoryError(path, f"unknown obstacle type {unknown!r}")

    n = arr["id"].shape[0]
    raw = RawTable(
        columns={
            "vehicle_id": "obstacle id",
            "frame": "time_step",
            "x": "position",
            "y": "position",
            "heading": "orientation",
            "speed": "velocity",
            "agent_type": "obstacle type",
        },
        all_columns=[
            "obstacle id", "time_step", "position", "orientation", "velocity", "shape",
            "obstacle type",
        ],
        member_labels=[path],
        member_starts=np.zeros(1, dtype=np.int64),
        num_rows=n,
    )  # fmt: skip
    p = Prepared(
        raw,
        "commonroad",
        arr["id"].astype(np.int64),
        arr["x"],
        arr["y"],
        arr["l"],
        arr["w"],
        np.full(n, -1, dtype=np.int64),
        frame=arr["step"],
        t_s=arr["step"] * dt,
        heading_rad=arr["th"],
        speed_mps=arr["v"],
        frame_rate_hz=1.0 / dt,
        agent_type=codes,
        lane_map=lane_map_from_network(scenario.lanelet_network, source=path),
    )
    p.notes.append("lanes from the map (matched along each vehicle's path)")
    if skipped:
        p.warnings.append(f"{len(skipped)} dynamic obstacle(s) without a trajectory skipped")
    return p
