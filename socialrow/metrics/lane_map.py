"""The lane map of a recorded scene: lanes as centre lines with successors, neighbours and
priorities — what a recording's map says about where vehicles may drive and who goes first.

Readers build one from the map a format carries (CommonRoad lanelets, lanelet2/INTERACTION
OSM, Argoverse 2 ``log_map_archive_*.json``, ScenarioNet ``map_features``);
:mod:`socialrow.metrics.map_matching` puts every recorded row on one of its lanes along the
vehicle's own path. Lanes are *directed*: a centre line runs in driving order, and a
two-way road is two lanes.

Priorities (``priority``, higher goes first) are the map's rules where it has them
(``has_rules``): a lane whose approach has a yield or stop sign (or is a lanelet2
``right_of_way`` element's ``yield`` lanelet) is below the lanes it must yield to. Maps
without rules give every lane the same level, and the verdict of an event falls to the
next rules of :mod:`socialrow.metrics.priority`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.pet import ConflictZones, crossing_zones

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

DEFAULT_LANE_WIDTH_M = 3.5
"""Width of a lane whose map gives none [m]."""
SIDE_BY_SIDE_MIN_M = 6.0
"""Two unlinked lanes beside each other for this long are neighbours [m]."""
SIDE_BY_SIDE_SLACK = 0.3
"""Tolerance on the distance of neighbouring centre lines, as a share of the wider lane."""
SIDE_BY_SIDE_MAX_RAD = np.radians(20.0)
"""Largest heading difference of neighbouring lanes [rad]."""


def polyline_length(points: ArrayLike) -> float:
    """Length of a polyline ``(P, 2)`` [m]."""
    p = np.asarray(points, dtype=np.float64)
    return float(np.hypot(*np.diff(p[:, :2], axis=0).T).sum()) if p.shape[0] > 1 else 0.0


def resample(points: ArrayLike, n: int) -> FloatArray:
    """``n`` points evenly spaced by arc length along a polyline ``(P, 2)``, ends included."""
    p = np.asarray(points, dtype=np.float64)[:, :2]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    if cum[-1] <= 0.0:
        return np.repeat(p[:1], n, axis=0)
    at = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(at, cum, p[:, 0]), np.interp(at, cum, p[:, 1])], axis=1)


def centerline_from_bounds(left: ArrayLike, right: ArrayLike) -> tuple[FloatArray, float]:
    """A lane's centre line and mean width from its left and right boundaries.

    Both boundaries are resampled to the same number of points by arc length (at least one
    per metre of the longer one, at least 2) and averaged point by point — the boundaries
    must run in the same (driving) direction.

    Args:
        left: ``(P, 2)`` left boundary [m] (a third column, z, is ignored).
        right: ``(Q, 2)`` right boundary [m].

    Returns:
        ``(centre (N, 2) [m], mean width [m])``.
    """
    lt = np.asarray(left, dtype=np.float64)[:, :2]
    rt = np.asarray(right, dtype=np.float64)[:, :2]
    n = max(2, int(np.ceil(max(polyline_length(lt), polyline_length(rt)))) + 1)
    a, b = resample(lt, n), resample(rt, n)
    return 0.5 * (a + b), float(np.hypot(*(a - b).T).mean())


@dataclass(frozen=True, eq=False)
class LaneMap:
    """Directed lanes of a scene (module docstring). ``L`` lanes, indexed ``0 … L−1``.

    Attributes:
        lane_ids: ``(L,)`` the map's own id of each lane (text).
        centerlines: ``L`` arrays ``(P, 2)``, the centre line in driving order [m], P >= 2.
        widths_m: ``(L,)`` mean lane width [m], > 0.
        successors: per lane, the lanes a vehicle may drive onto at its end.
        left: ``(L,)`` the adjacent lane to the left driving the same way, -1 for none.
        right: ``(L,)`` the adjacent lane to the right, -1 for none.
        priority: ``(L,)`` priority level (higher goes first).
        has_rules: whether ``priority`` carries the map's right-of-way rules.
        intersection: ``(L,)`` the lane is a connector inside an intersection.
        source: the file the map was read from.
        notes: what the reader did (one line each).
    """

    lane_ids: tuple[str, ...]
    centerlines: tuple[FloatArray, ...]
    widths_m: FloatArray
    successors: tuple[tuple[int, ...], ...]
    left: IntArray
    right: IntArray
    priority: IntArray
    has_rules: bool = False
    intersection: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    source: str = "<map>"
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.lane_ids)
        if n == 0:
            raise ValueError(f"{self.source}: the map has no lanes")
        if len(self.centerlines) != n or len(self.successors) != n:
            raise ValueError(f"{self.source}: centerlines and successors need one entry per lane")
        lines = tuple(
            np.ascontiguousarray(np.asarray(c, np.float64)[:, :2]) for c in self.centerlines
        )
        for k, c in enumerate(lines):
            if c.shape[0] < 2 or not np.isfinite(c).all():
                raise ValueError(f"{self.source}: lane {self.lane_ids[k]} needs >= 2 finite points")
            if polyline_length(c) <= 0.0:
                raise ValueError(f"{self.source}: lane {self.lane_ids[k]} has length 0")
        object.__setattr__(self, "centerlines", lines)
        for name, dtype in (("widths_m", np.float64), ("left", np.int64), ("right", np.int64)):
            arr = np.asarray(getattr(self, name), dtype=dtype).reshape(-1)
            if arr.shape != (n,):
                raise ValueError(f"{self.source}: {name} must have one value per lane")
            object.__setattr__(self, name, arr)
        pr = np.asarray(self.priority, dtype=np.int64).reshape(-1)
        if pr.shape != (n,):
            raise ValueError(f"{self.source}: priority must have one value per lane")
        object.__setattr__(self, "priority", pr)
        inter = np.asarray(self.intersection, dtype=bool).reshape(-1)
        if inter.size == 0:
            inter = np.zeros(n, dtype=bool)
        if inter.shape != (n,):
            raise ValueError(f"{self.source}: intersection must have one value per lane")
        object.__setattr__(self, "intersection", inter)
        if not (np.isfinite(self.widths_m).all() and (self.widths_m > 0).all()):
            raise ValueError(f"{self.source}: lane widths must be finite and > 0")
        for name in ("left", "right"):
            arr = getattr(self, name)
            if ((arr < -1) | (arr >= n)).any():
                raise ValueError(f"{self.source}: {name} refers to a lane that is not in the map")
        succ = tuple(tuple(int(s) for s in ss) for ss in self.successors)
        if any(s < 0 or s >= n for ss in succ for s in ss):
            raise ValueError(f"{self.source}: a successor refers to a lane that is not in the map")
        object.__setattr__(self, "successors", succ)

    @property
    def num_lanes(self) -> int:
        """L."""
        return len(self.lane_ids)

    @cached_property
    def lengths_m(self) -> FloatArray:
        """``(L,)`` centre-line length of each lane [m]."""
        return np.array([polyline_length(c) for c in self.centerlines])

    @cached_property
    def predecessors(self) -> tuple[tuple[int, ...], ...]:
        """Per lane, the lanes it succeeds."""
        pred: list[list[int]] = [[] for _ in range(self.num_lanes)]
        for a, ss in enumerate(self.successors):
            for b in ss:
                pred[b].append(a)
        return tuple(tuple(p) for p in pred)

    @cached_property
    def successor_matrix(self) -> BoolArray:
        """``(L, L)``: ``[a, b]`` where b is a successor of a."""
        m = np.zeros((self.num_lanes, self.num_lanes), dtype=bool)
        for a, ss in enumerate(self.successors):
            m[a, list(ss)] = True
        return m

    @cached_property
    def adjacent_matrix(self) -> BoolArray:
        """``(L, L)``: ``[a, b]`` where b is a's left or right neighbour (either way round):
        the map's own links, and lanes the map leaves unlinked that run beside each other
        (:meth:`side_by_side`; maps cut from recordings often lack some links)."""
        m = np.zeros((self.num_lanes, self.num_lanes), dtype=bool)
        rows = np.arange(self.num_lanes)
        for side in (self.left, self.right):
            has = side >= 0
            m[rows[has], side[has]] = True
            m[side[has], rows[has]] = True
        return m | self.side_by_side

    @cached_property
    def side_by_side(self) -> BoolArray:
        """``(L, L)`` pairs of lanes, neither succeeding the other, that run beside each other
        in the same direction for at least :data:`SIDE_BY_SIDE_MIN_M`: points of one lie at
        half the sum of the two widths (± :data:`SIDE_BY_SIDE_SLACK` of the wider) from the
        other's centre line, headings within :data:`SIDE_BY_SIDE_MAX_RAD`."""
        from socialrow.metrics.map_kernels import beside_lanes

        lo = np.array([c.min(axis=0) for c in self.centerlines]) - self.widths_m[:, None] * 1.5
        hi = np.array([c.max(axis=0) for c in self.centerlines]) + self.widths_m[:, None] * 1.5
        starts, units, lengths = [], [], []
        samples, directions = [], []
        for k, line in enumerate(self.centerlines):
            seg = np.diff(line, axis=0)
            seg_len = np.hypot(seg[:, 0], seg[:, 1])
            keep = seg_len > 1e-9
            starts.append(line[:-1][keep])
            units.append(seg[keep] / seg_len[keep][:, None])
            lengths.append(seg_len[keep])
            pts = resample(line, max(2, int(self.lengths_m[k] // 1.0) + 1))
            dir_b = np.gradient(pts, axis=0)
            dir_b /= np.maximum(np.hypot(dir_b[:, 0], dir_b[:, 1]), 1e-12)[:, None]
            samples.append(pts)
            directions.append(dir_b)

        def csr(parts: list[FloatArray]) -> IntArray:
            return np.concatenate([[0], np.cumsum([len(p) for p in parts])]).astype(np.int64)

        return beside_lanes(
            np.ascontiguousarray(np.concatenate(starts)),
            np.ascontiguousarray(np.concatenate(units)),
            np.concatenate(lengths),
            csr(lengths),
            np.ascontiguousarray(np.concatenate(samples)),
            np.ascontiguousarray(np.concatenate(directions)),
            csr(samples),
            np.ascontiguousarray(self.widths_m, dtype=np.float64),
            np.ascontiguousarray(self.lengths_m, dtype=np.float64),
            np.ascontiguousarray(self.successor_matrix),
            lo,
            hi,
            SIDE_BY_SIDE_SLACK,
            float(np.cos(SIDE_BY_SIDE_MAX_RAD)),
            SIDE_BY_SIDE_MIN_M,
        )

    def shared_start_m(self, a: int, b: int, tolerance_m: float = 0.5) -> float:
        """How far lane ``b`` runs from its start within ``tolerance_m`` of lane ``a``'s
        centre line [m] (the shared first metres of two lanes leaving one node: a vehicle
        there is ahead of a vehicle bound for either)."""
        key = (a, b)
        cache = self.__dict__.setdefault("_shared_start", {})
        if key not in cache:
            pts = resample(self.centerlines[b], max(2, int(np.ceil(self.lengths_m[b])) + 1))
            line = self.centerlines[a]
            seg = np.diff(line, axis=0)
            seg_len2 = np.maximum((seg**2).sum(axis=1), 1e-18)
            rel = pts[:, None, :] - line[None, :-1, :]
            u = np.clip((rel * seg[None]).sum(axis=2) / seg_len2, 0.0, 1.0)
            d = np.hypot(*(rel - u[..., None] * seg[None]).transpose(2, 0, 1)).min(axis=1)
            away = np.flatnonzero(d > tolerance_m)
            step = self.lengths_m[b] / (pts.shape[0] - 1)
            cache[key] = float(self.lengths_m[b] if away.size == 0 else away[0] * step)
        return float(cache[key])

    @cached_property
    def zones(self) -> ConflictZones:
        """The conflict zones where lanes cross (:func:`~socialrow.metrics.pet.crossing_zones`)."""
        return crossing_zones(self.centerlines, self.widths_m)

    @cached_property
    def bounds(self) -> tuple[FloatArray, FloatArray]:
        """``((2,), (2,))`` lower-left and upper-right corner of all lanes [m]."""
        pts = np.concatenate(self.centerlines)
        pad = float(self.widths_m.max())
        return pts.min(axis=0) - pad, pts.max(axis=0) + pad

    @classmethod
    def from_lanes(
        cls,
        lane_ids: Sequence[str],
        centerlines: Sequence[ArrayLike],
        widths_m: ArrayLike | float = DEFAULT_LANE_WIDTH_M,
        *,
        successors: Sequence[Sequence[str]] | None = None,
        left: Sequence[str | None] | None = None,
        right: Sequence[str | None] | None = None,
        priority: ArrayLike | None = None,
        intersection: ArrayLike | None = None,
        source: str = "<map>",
        notes: Sequence[str] = (),
    ) -> LaneMap:
        """A map from lanes named by the map's own ids; links to ids not in the map are
        dropped (a map cut out of a larger one refers to lanes beyond its edge).

        Args:
            lane_ids: ``L`` distinct ids.
            centerlines: ``L`` centre lines ``(P, 2)`` in driving order [m].
            widths_m: ``(L,)`` or one width [m].
            successors: per lane, the ids of its successors.
            left: per lane, the id of its left neighbour driving the same way (or ``None``).
            right: likewise to the right.
            priority: ``(L,)`` levels; ``None``: the same for all, ``has_rules=False``.
            intersection: ``(L,)`` bool, lane inside an intersection.
            source: file name for messages.
            notes: what the reader did.
        """
        ids = [str(i) for i in lane_ids]
        if len(set(ids)) != len(ids):
            dup = next(i for i in ids if ids.count(i) > 1)
            raise ValueError(f"{source}: lane id {dup} appears twice")
        index = {i: k for k, i in enumerate(ids)}
        n = len(ids)

        def link(values: Sequence[str | None] | None) -> IntArray:
            if values is None:
                return np.full(n, -1, dtype=np.int64)
            return np.array([index.get(str(v), -1) if v is not None else -1 for v in values])

        succ = tuple(
            tuple(index[str(s)] for s in (ss or ()) if str(s) in index)
            for ss in (successors or [()] * n)
        )
        widths = np.broadcast_to(np.asarray(widths_m, dtype=np.float64), (n,)).copy()
        rules = priority is not None
        pr = np.zeros(n, dtype=np.int64) if priority is None else np.asarray(priority, np.int64)
        inter = np.zeros(n, dtype=bool) if intersection is None else np.asarray(intersection, bool)
        return cls(
            tuple(ids),
            tuple(np.asarray(c, dtype=np.float64) for c in centerlines),
            widths,
            succ,
            link(left),
            link(right),
            pr,
            has_rules=rules,
            intersection=inter,
            source=source,
            notes=tuple(notes),
        )

    def transformed(self, angle_rad: float, shift_m: tuple[float, float] = (0.0, 0.0)) -> LaneMap:
        """The same map rotated by ``angle_rad`` about the origin, then shifted [m] (for
        checking that scores do not depend on the frame)."""
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        rot = np.array([[c, -s], [s, c]])
        lines = tuple(p @ rot.T + np.asarray(shift_m) for p in self.centerlines)
        return LaneMap(
            self.lane_ids, lines, self.widths_m, self.successors, self.left, self.right,
            self.priority, has_rules=self.has_rules, intersection=self.intersection,
            source=self.source, notes=self.notes,
        )  # fmt: skip
