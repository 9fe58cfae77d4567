"""The lanes, leaders and lane changes of a recording, by the best means its data allows.

=============  ===========================================================================
lane source    when (``lanes="auto"``) and how
=============  ===========================================================================
``data``       the recording has lane ids (highD ``laneId``, NGSIM ``Lane_ID`` …): leaders
               are the nearest vehicle ahead in the same lane (along the direction group)
``map``        the recording has a lane map (CommonRoad lanelets, a lanelet2 ``.osm`` or an
               Argoverse 2 map beside it, ``map=``): every row is matched to a map lane along
               its vehicle's path (:mod:`socialrow.metrics.map_matching`); leaders along
               the lane and the lanes the follower drives next; lane changes are moves
               between adjacent lanes
``clustered``  no lanes, no map, and no vehicle turns
               (:func:`~socialrow.metrics.path_lanes.is_straight`): lanes from lateral
               offsets in heading-aligned frames (:mod:`socialrow.metrics.lanes`)
``paths``      no lanes, no map, and vehicles turn: leaders and lane changes from the tracks
               themselves (:mod:`socialrow.metrics.path_lanes`)
=============  ===========================================================================

``lanes="data" | "map" | "cluster" | "paths"`` forces one (and fails where the recording
lacks what it needs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.kernels import lane_leaders as _frame_lane_leaders
from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.lanes import RoadFrames, cluster_lanes, road_frames
from socialrow.metrics.map_kernels import frame_path_leaders
from socialrow.metrics.map_matching import MatchedLanes, match_lanes
from socialrow.metrics.path_lanes import PathLanes, is_straight, path_lanes
from socialrow.metrics.readers import Trajectories, TrajectoryError
from socialrow.metrics.road_users import ROAD_USER_TYPES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

LANE_MODES = ("auto", "data", "map", "cluster", "paths")
"""What ``lanes=`` (``socialrow score --lanes``) accepts."""
PEDESTRIAN = ROAD_USER_TYPES.index("pedestrian")
MOTOR = np.array([ROAD_USER_TYPES.index(t) for t in ("car", "truck", "bus", "motorcycle")])
MIN_ON_MAP_SHARE = 0.5
"""A map on whose lanes fewer of the moving rows lie is not the recording's map."""


@dataclass(frozen=True)
class RecordingLanes:
    """Lanes and leaders of every row of a recording (module docstring), in row order.

    Attributes:
        frames: the direction groups and heading-aligned coordinates (density, stretch).
        lane: ``(R,)`` the lane reported and counted in ``num_lanes`` (data ids, clustered
            ids, map lane indices; -1 where unknown, everywhere for ``paths``).
        recorder_lane: ``(R,)`` what the recorder counts lane changes of (``lane`` itself,
            or the number of lane changes so far for ``map`` and ``paths``).
        s_m: ``(R,)`` longitudinal coordinate along the lane or group [m].
        leader: ``(R,)`` row of the leader (same frame), -1 for none.
        gap_m: ``(R,)`` bumper gap to it [m], inf for none.
        changing: ``(R,)`` the row is changing lanes (priority rule 2; all False for
            ``data`` and ``clustered`` lanes, where no map carries rules to judge by).
        priority: ``(R,)`` priority level of the row's lane (-1 unknown).
        source: ``data``, ``lanelets``, ``map``, ``clustered`` or ``paths``.
        matched: the map matching, for ``map``.
        paths: the track paths, for ``paths``.
    """

    frames: RoadFrames
    lane: IntArray
    recorder_lane: IntArray
    s_m: FloatArray
    leader: IntArray
    gap_m: FloatArray
    changing: BoolArray
    priority: IntArray
    source: str
    matched: MatchedLanes | None = None
    paths: PathLanes | None = None


def frame_index_of_starts(starts: IntArray) -> IntArray:
    """``(R,)`` index (0 … F−1) of each row's frame, from ``Trajectories.frame_starts()``."""
    return np.repeat(np.arange(starts.size - 1, dtype=np.int64), np.diff(starts))


def frame_index(tr: Trajectories) -> IntArray:
    """``(R,)`` index (0 … F−1) of each row's frame."""
    return frame_index_of_starts(tr.frame_starts())


def _types(tr: Trajectories) -> IntArray:
    codes = getattr(tr, "agent_type", None)
    return np.zeros(tr.num_rows, np.int64) if codes is None else np.asarray(codes, np.int64)


def _match_road_users(
    tr: Trajectories,
    lane_map: LaneMap,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> tuple[MatchedLanes, BoolArray]:
    """The map matching of the rows of road users that drive on lanes (pedestrians do not:
    they get no lane, lead nobody and follow nobody), scattered into the recording's rows."""
    codes = _types(tr)
    on_road = codes != PEDESTRIAN
    if on_road.all():
        m = match_lanes(
            lane_map, tr.vehicle_id, tr.t_s, tr.x_m, tr.y_m, tr.heading_rad,
            heading_cos_sin=heading_cos_sin,
        )  # fmt: skip
        return m, on_road
    idx = np.flatnonzero(on_road)
    sub = match_lanes(
        lane_map, tr.vehicle_id[idx], tr.t_s[idx], tr.x_m[idx], tr.y_m[idx], tr.heading_rad[idx]
    )
    n = tr.num_rows

    def spread(values: NDArray[Any], fill: Any) -> NDArray[Any]:
        out = np.full(n, fill, dtype=values.dtype)
        out[idx] = values
        return out

    m = MatchedLanes(
        spread(sub.lane, -1), spread(sub.s_m, 0.0), spread(sub.lateral_m, 0.0),
        spread(sub.path_index, -1), sub.path_table, spread(sub.change_key, 0),
        spread(sub.changing, False), spread(sub.priority, -1), sub.on_map_share,
    )  # fmt: skip
    return m, on_road


def recording_lanes(
    tr: Trajectories,
    *,
    lanes: str = "auto",
    lane_width_m: float,
    min_dwell_s: float,
    group_gap_rad: float,
    heading_cos_sin: tuple[FloatArray, FloatArray] | None = None,
) -> RecordingLanes:
    """The lanes and leaders of ``tr`` (module docstring).

    Raises:
        TrajectoryError: a forced mode the recording cannot give, or a map on which fewer
            than :data:`MIN_ON_MAP_SHARE` of the moving rows lie.
    """
    if lanes not in LANE_MODES:
        raise TrajectoryError("--lanes", f"must be one of {', '.join(LANE_MODES)}, got {lanes!r}")
    frames = road_frames(
        tr.vehicle_id,
        tr.x_m,
        tr.y_m,
        tr.heading_rad,
        tr.speed_mps,
        group_gap_rad=group_gap_rad,
        heading_cos_sin=heading_cos_sin,
    )
    lane_map = getattr(tr, "lane_map", None)
    has_lanes = bool((tr.lane_id >= 0).any())
    src = tr.info.source
    if lanes == "data" and not has_lanes:
        raise TrajectoryError(src, "lanes='data' but the recording has no lane ids")
    if lanes == "map" and lane_map is None:
        raise TrajectoryError(src, "lanes='map' but the recording has no map (give map=)")
    mode = lanes
    if mode == "auto":
        if has_lanes:
            mode = "data"
        elif lane_map is not None:
            mode = "map"
        elif is_straight(tr.vehicle_id, tr.heading_rad, tr.speed_mps, dt_s=tr.info.dt_s):
            mode = "cluster"
        else:
            mode = "paths"
    no_prio = np.full(tr.num_rows, -1, dtype=np.int64)
    if mode in ("data", "cluster"):
        if mode == "data":
            lane, source = tr.lane_id, tr.info.lane_source
        else:
            lane = cluster_lanes(
                frames,
                tr.vehicle_id,
                lane_width_m=lane_width_m,
                min_dwell_s=min_dwell_s,
                dt_s=tr.info.dt_s,
            )
            source = "clustered"
        leader, gap = _frame_lane_leaders(frame_index(tr), lane, frames.s_m, tr.length_m)
        # no map, no rules: nothing judges priority here, so nobody needs "changing"
        not_judged = np.zeros(tr.num_rows, dtype=bool)
        return RecordingLanes(
            frames, lane, lane, frames.s_m, leader, gap, not_judged, no_prio, source
        )  # fmt: skip
    if mode == "map":
        assert lane_map is not None
        m, on_road = _match_road_users(tr, lane_map, heading_cos_sin)
        # the check counts motor vehicles only: cyclists and pedestrians keep off lanes
        moving = (tr.speed_mps >= 1.0) & on_road & np.isin(_types(tr), MOTOR)
        share = float((m.lane[moving] >= 0).mean()) if moving.any() else 1.0
        if share < MIN_ON_MAP_SHARE:
            raise TrajectoryError(
                lane_map.source,
                f"the map does not match the recording {src}: only {share:.0%} of its moving "
                f"rows lie on the map's lanes (another place, or another coordinate frame?)",
            )
        table = m.path_table
        leader, gap = frame_path_leaders(
            tr.frame_starts(), m.path_index, table.lanes, table.offsets_m, table.max_s_m,
            m.s_m, tr.length_m,
        )  # fmt: skip
        return RecordingLanes(
            frames, m.lane, m.change_key, m.s_m, leader, gap, m.changing, m.priority, "map",
            matched=m,
        )  # fmt: skip
    p = path_lanes(
        tr.vehicle_id, tr.frame, tr.t_s, tr.x_m, tr.y_m, tr.heading_rad, tr.speed_mps,
        tr.length_m, lane_change_min_m=0.6 * lane_width_m,
    )  # fmt: skip
    unknown = np.full(tr.num_rows, -1, dtype=np.int64)
    return RecordingLanes(
        frames, unknown, p.change_key, p.arc_m, p.leader, p.gap_m, p.changing, no_prio, "paths",
        paths=p,
    )  # fmt: skip
