"""Road-user types of recordings: what each dataset calls them, their sizes, which are scored.

Every reader maps the dataset's own type names (highD/inD ``class``, INTERACTION's
``agent_type``, CommonRoad obstacle types, Argoverse 2 ``object_type``, ScenarioNet ``type``)
onto :data:`ROAD_USER_TYPES` with :func:`type_code`; a name not in :data:`TYPE_ALIASES` is
refused (a one-line :class:`~socialrow.metrics.readers.TrajectoryError`), never guessed.

=============  ==========================  ======================================
type           scored by default           size where the data has none [m]
=============  ==========================  ======================================
``car``        yes                         5.0 x 2.0 (as for motorway recordings)
``truck``      yes                         12.0 x 2.5
``bus``        yes                         12.0 x 2.5
``motorcycle`` yes                         2.2 x 0.8
``bicycle``    yes (own size, own type)    1.8 x 0.6
``pedestrian`` yes (own size, own type)    0.6 x 0.6
``other``      no (``--types other``)      2.0 x 1.0
``static``     never: an obstacle          1.0 x 1.0
=============  ==========================  ======================================

A moving road user that never moves in the recording (a parked car) is reported as parked
(:func:`parked_vehicles`) and, like ``static`` objects, is not scored unless ``parked`` is in
``--types``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numba import njit
from numpy.typing import NDArray

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

ROAD_USER_TYPES: tuple[str, ...] = (
    "car",
    "truck",
    "bus",
    "motorcycle",
    "bicycle",
    "pedestrian",
    "other",
    "static",
)
"""The road-user types, in code order (``type_code("car") == 0``)."""
CAR = 0
"""Code of ``car``, the type of every road user of a recording without types."""
STATIC = ROAD_USER_TYPES.index("static")
VULNERABLE: frozenset[str] = frozenset({"bicycle", "pedestrian"})
"""Types scored with their own size and reported apart from motor vehicles."""
DEFAULT_SCORED: tuple[str, ...] = ("car", "truck", "bus", "motorcycle", "bicycle", "pedestrian")
"""The types ``socialrow score`` scores without ``--types``."""
SELECTABLE: tuple[str, ...] = (*ROAD_USER_TYPES[:-1], "parked")
"""What ``--types`` accepts: every type but ``static`` (always an obstacle), and ``parked``."""

DEFAULT_SIZE_M: dict[str, tuple[float, float]] = {
    "car": (5.0, 2.0),
    "truck": (12.0, 2.5),
    "bus": (12.0, 2.5),
    "motorcycle": (2.2, 0.8),
    "bicycle": (1.8, 0.6),
    "pedestrian": (0.6, 0.6),
    "other": (2.0, 1.0),
    "static": (1.0, 1.0),
}
"""(length, width) assumed per type where a recording has no size [m] (Argoverse 2 has none;
inD gives pedestrians 0): typical values, not measured ones."""

PARKED_MAX_DISPLACEMENT_M = 0.5
PARKED_MIN_SPAN_S = 5.0
"""A road user seen for less than this is never judged parked [s]."""
"""A road user whose centre never gets further than this from where it was first seen is
parked [m]."""

TYPE_ALIASES: dict[str, str] = {
    # generic / highD / inD / rounD / exiD (``class``)
    "car": "car",
    "van": "car",
    "taxi": "car",
    "vehicle": "car",
    "passenger_car": "car",
    "truck": "truck",
    "trailer": "truck",
    "truck_bus": "truck",
    "priorityvehicle": "car",
    "bus": "bus",
    "motorcycle": "motorcycle",
    "motorcyclist": "motorcycle",
    "motorbike": "motorcycle",
    "bicycle": "bicycle",
    "cyclist": "bicycle",
    "bike": "bicycle",
    "pedestrian": "pedestrian",
    "person": "pedestrian",
    # INTERACTION's pedestrian file does not separate the two
    "pedestrian/bicycle": "bicycle",
    # CommonRoad ObstacleType values
    "parkedvehicle": "static",
    "constructionzone": "static",
    "roadboundary": "static",
    "building": "static",
    "pillar": "static",
    "median_strip": "static",
    "train": "other",
    "unknown": "other",
    # Argoverse 2 object_type
    "static": "static",
    "background": "static",
    "construction": "static",
    "riderless_bicycle": "static",
    # ScenarioNet / Waymo
    "traffic_cone": "static",
    "traffic_barrier": "static",
    "other": "other",
    "unset": "other",
}
"""Dataset type names (lower case, spaces as ``_``) → :data:`ROAD_USER_TYPES`."""


def normalize_type_name(name: str) -> str:
    """The lookup key of a dataset's type name: stripped, lower case, spaces as ``_``, a
    ``type_`` prefix (Waymo's ``TYPE_VEHICLE``) dropped."""
    key = str(name).strip().lower().replace(" ", "_").replace("-", "_")
    return key.removeprefix("type_")


def type_code(name: str) -> int | None:
    """The code (index into :data:`ROAD_USER_TYPES`) of a dataset's type name, ``None`` for a
    name socialrow does not know."""
    mapped = TYPE_ALIASES.get(normalize_type_name(name))
    return None if mapped is None else ROAD_USER_TYPES.index(mapped)


def type_codes(names: Iterable[str]) -> tuple[IntArray, str | None]:
    """Codes of many type names, and the first unknown name (``None`` when all are known).

    Unknown names get code -1. The names are looked up once each (a column of 10⁶ rows holds
    a handful of distinct names)."""
    arr = np.asarray(list(names), dtype=object)
    uniq, inverse = np.unique(arr.astype(str), return_inverse=True)
    codes = np.array([-1 if (c := type_code(u)) is None else c for u in uniq], dtype=np.int64)
    out = codes[inverse.reshape(-1)]
    bad = next((str(u) for u, c in zip(uniq, codes, strict=True) if c < 0), None)
    return out, bad


def default_sizes(codes: IntArray) -> tuple[FloatArray, FloatArray]:
    """(length, width) per row from its type code (:data:`DEFAULT_SIZE_M`) [m]."""
    table = np.array([DEFAULT_SIZE_M[t] for t in ROAD_USER_TYPES], dtype=np.float64)
    c = np.asarray(codes, dtype=np.int64)
    return table[c, 0], table[c, 1]


def parse_types(text: str | Iterable[str] | None) -> frozenset[str]:
    """``--types car,truck,parked`` as a set of :data:`SELECTABLE` names (``None``: the
    default, :data:`DEFAULT_SCORED`).

    Raises:
        ValueError: on an empty selection or a name not in :data:`SELECTABLE`.
    """
    if text is None:
        return frozenset(DEFAULT_SCORED)
    items = text.split(",") if isinstance(text, str) else list(text)
    names = {normalize_type_name(t) for t in items if str(t).strip()}
    if not names:
        raise ValueError(f"no road-user type given; choose from {', '.join(SELECTABLE)}")
    unknown = sorted(names - set(SELECTABLE))
    if unknown:
        raise ValueError(
            f"unknown road-user type {unknown[0]!r}; choose from {', '.join(SELECTABLE)}"
        )
    return frozenset(names)


@njit(cache=True)
def _parked(
    code: IntArray,
    t: FloatArray,
    x: FloatArray,
    y: FloatArray,
    size: int,
    reach: float,
    span: float,
) -> NDArray[np.bool_]:
    """One pass over the rows (each id's rows in time order): first position, farthest
    distance from it and time span per id code; the rows of the parked ids."""
    fx = np.full(size, np.nan)
    fy = np.zeros(size)
    t0 = np.zeros(size)
    t1 = np.zeros(size)
    far = np.zeros(size)
    for r in range(code.shape[0]):
        k = code[r]
        if fx[k] != fx[k]:
            fx[k], fy[k], t0[k], t1[k] = x[r], y[r], t[r], t[r]
            continue
        d = math.hypot(x[r] - fx[k], y[r] - fy[k])
        if d > far[k]:
            far[k] = d
        if t[r] > t1[k]:
            t1[k] = t[r]
    out = np.zeros(code.shape[0], dtype=np.bool_)
    for r in range(code.shape[0]):
        k = code[r]
        out[r] = far[k] <= reach and t1[k] - t0[k] >= span
    return out


def parked_vehicles(
    vehicle_id: IntArray, t_s: FloatArray, x_m: FloatArray, y_m: FloatArray
) -> NDArray[np.bool_]:
    """Per row, whether its road user is parked: seen for at least
    :data:`PARKED_MIN_SPAN_S` and its centre within :data:`PARKED_MAX_DISPLACEMENT_M` of its
    first position all that time (a vehicle seen briefly is not judged).

    Args:
        vehicle_id: ``(R,)`` ids, rows of one id in time order.
        t_s: ``(R,)`` times [s].
        x_m: ``(R,)`` centre x [m]; ``y_m``: centre y [m].
    """
    vid = np.asarray(vehicle_id, dtype=np.int64)
    if vid.size == 0:
        return np.zeros(0, dtype=bool)
    lo = int(vid.min())
    if int(vid.max()) - lo < 4 * vid.size + (1 << 16):
        code = vid - lo
    else:  # sparse ids: dense codes
        code = np.unique(vid, return_inverse=True)[1].reshape(-1).astype(np.int64)
    out: NDArray[np.bool_] = _parked(
        code, np.ascontiguousarray(t_s, dtype=np.float64),
        np.ascontiguousarray(x_m, dtype=np.float64), np.ascontiguousarray(y_m, dtype=np.float64),
        int(code.max()) + 1, PARKED_MAX_DISPLACEMENT_M, PARKED_MIN_SPAN_S,
    )  # fmt: skip
    return out
