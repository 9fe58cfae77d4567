"""Reading a scene's lane map from the file formats that carry one.

==============================  ==============================================================
file                            reader
==============================  ==============================================================
``*.osm``                       lanelet2 / INTERACTION OSM
                                (:mod:`~socialrow.metrics.readers.lanelet2_osm`)
``*.json`` with lane_segments   Argoverse 2 ``log_map_archive_*.json``
                                (:mod:`~socialrow.metrics.readers.av2_map`)
``*.xml`` (CommonRoad)          the scenario's lanelet network
                                (:func:`~socialrow.metrics.readers.commonroad.read_commonroad_map`,
                                needs ``socialrow[commonroad]``)
==============================  ==============================================================
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from socialrow.metrics.lane_map import LaneMap
from socialrow.metrics.readers.errors import TrajectoryError

MAP_SUFFIXES = (".osm", ".json", ".xml")
"""The file name endings :func:`read_map` reads."""


def read_map(path: str | os.PathLike[str]) -> LaneMap:
    """The lane map of a map file, by its kind (module table).

    Args:
        path: an ``.osm``, ``.json`` or CommonRoad ``.xml`` file.

    Returns:
        The directed lanes, with successors, neighbours, priorities and intersection flags
        as the file gives them (``notes`` says what was read and assumed).

    Raises:
        TrajectoryError: on a missing file, an unknown kind, or a file its reader refuses
            (a one-line reason).
    """
    p = Path(path)
    label = str(path)
    if not p.is_file():
        raise TrajectoryError(label, "no such map file")
    suffix = p.suffix.lower()
    if suffix == ".osm":
        from socialrow.metrics.readers.lanelet2_osm import read_lanelet2_osm

        return read_lanelet2_osm(label)
    if suffix == ".json":
        try:
            with open(p, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise TrajectoryError(label, f"cannot read the JSON map ({msg})") from None
        if isinstance(data, dict) and "lane_segments" in data:
            from socialrow.metrics.readers.av2_map import lane_map_from_av2

            return lane_map_from_av2(data, source=label)
        raise TrajectoryError(
            label, "a JSON map needs lane_segments (an Argoverse 2 log_map_archive_*.json)"
        )
    if suffix == ".xml":
        with open(p, "rb") as fh:
            head = fh.read(4096)
        if b"<osm" in head:
            from socialrow.metrics.readers.lanelet2_osm import read_lanelet2_osm

            return read_lanelet2_osm(label)
        if b"<commonRoad" not in head:
            raise TrajectoryError(label, "an XML map must be a CommonRoad scenario or OSM")
        from socialrow.metrics.readers.commonroad import read_commonroad_map

        return read_commonroad_map(label)
    raise TrajectoryError(
        label, f"unknown map file {p.suffix or '(no suffix)'!r}; read: {', '.join(MAP_SUFFIXES)}"
    )
