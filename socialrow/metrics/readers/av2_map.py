"""Argoverse 2 map archives (``log_map_archive_<id>.json``) as a :class:`LaneMap`.

The archive's ``lane_segments`` map a segment id to ``{id, is_intersection, lane_type,
left_lane_boundary: [{x, y, z}], right_lane_boundary, left_mark_type, right_mark_type,
left_neighbor_id, right_neighbor_id, predecessors, successors}``, in the city frame [m]
that the log's ``scenario_*.parquet`` positions use. Every segment is one directed lane:

* centre line and width from its two boundaries
  (:func:`~socialrow.metrics.lane_map.centerline_from_bounds`; Argoverse 2 boundaries both
  run in the driving direction);
* ``successors`` as given (links to segments outside the archive are dropped);
* ``left_neighbor_id``/``right_neighbor_id`` only where the neighbour drives the same way
  (its centre line points within 90° of the segment's): Argoverse 2 also names the
  opposite lane across a centre line as a neighbour;
* ``intersection`` from ``is_intersection``;
* no priorities: Argoverse 2 maps carry no right-of-way rules (``has_rules`` False).

``drivable_areas`` and ``pedestrian_crossings`` are not read.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from socialrow.metrics.lane_map import LaneMap, centerline_from_bounds
from socialrow.metrics.readers.errors import TrajectoryError

FloatArray = NDArray[np.float64]


def _boundary(path: str, seg_id: str, seg: dict[str, Any], key: str) -> FloatArray:
    pts = seg.get(key)
    if not isinstance(pts, list) or len(pts) < 2:
        raise TrajectoryError(path, f"lane segment {seg_id}: {key} needs >= 2 points")
    try:
        arr = np.array([[float(p["x"]), float(p["y"])] for p in pts], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise TrajectoryError(path, f"lane segment {seg_id}: {key} needs x and y") from None
    if not np.isfinite(arr).all():
        raise TrajectoryError(path, f"lane segment {seg_id}: {key} is not finite")
    return arr


def lane_map_from_av2(data: dict[str, Any], *, source: str = "<av2 map>") -> LaneMap:
    """The lane map of a parsed Argoverse 2 map archive (module docstring).

    Args:
        data: the archive's JSON object.
        source: the file, for messages.

    Raises:
        TrajectoryError: without ``lane_segments``, or on a segment without boundaries.
    """
    segs = data.get("lane_segments") if isinstance(data, dict) else None
    if not isinstance(segs, dict) or not segs:
        raise TrajectoryError(source, "no lane_segments in the Argoverse 2 map")
    ids = [str(k) for k in segs]
    centres: list[FloatArray] = []
    widths: list[float] = []
    for sid in ids:
        seg = segs[sid]
        if not isinstance(seg, dict):
            raise TrajectoryError(source, f"lane segment {sid} is not an object")
        c, w = centerline_from_bounds(
            _boundary(source, sid, seg, "left_lane_boundary"),
            _boundary(source, sid, seg, "right_lane_boundary"),
        )
        centres.append(c)
        widths.append(w)
    index = {sid: k for k, sid in enumerate(ids)}
    heading = np.array([c[-1] - c[0] for c in centres])

    def same_way(k: int, other: Any) -> str | None:
        if other is None or str(other) not in index:
            return None
        j = index[str(other)]
        return str(other) if float(heading[k] @ heading[j]) > 0 else None

    left = [same_way(k, segs[sid].get("left_neighbor_id")) for k, sid in enumerate(ids)]
    right = [same_way(k, segs[sid].get("right_neighbor_id")) for k, sid in enumerate(ids)]
    successors = [[str(s) for s in segs[sid].get("successors") or []] for sid in ids]
    inter = np.array([bool(segs[sid].get("is_intersection", False)) for sid in ids])
    dropped = sum(
        segs[sid].get(key) is not None and side[k] is None
        for k, sid in enumerate(ids)
        for key, side in (("left_neighbor_id", left), ("right_neighbor_id", right))
    )
    notes = ["Argoverse 2 lane segments: no right-of-way rules"]
    if dropped:
        notes.append(f"{dropped} neighbour link(s) to opposite or missing lanes dropped")
    return LaneMap.from_lanes(
        ids, centres, np.asarray(widths), successors=successors, left=left, right=right,
        intersection=inter, source=source, notes=notes,
    )  # fmt: skip


def read_av2_map(path: str) -> LaneMap:
    """Reads an Argoverse 2 ``log_map_archive_*.json`` (module docstring).

    Args:
        path: the JSON file.

    Raises:
        TrajectoryError: when the file is not JSON or has no ``lane_segments``.
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise TrajectoryError(path, f"cannot read the JSON map ({msg})") from None
    return lane_map_from_av2(data, source=path)
