"""Post-encroachment time (PET) of vehicles whose paths cross.

Leaders, THW and TTC (:mod:`socialrow.metrics.headway`) run along a lane and its successors;
crossing paths get PET instead: the time between one vehicle leaving a **conflict zone** and
the other entering it (0 when both are in it at once).

* :func:`crossing_zones` finds the conflict zones of a lane map: wherever two lane centre lines
  (polylines) cross at more than ``min_angle_rad`` from parallel, away from their ends (so that
  lanes continuing one another, merging or diverging do not count), the zone is the
  parallelogram in which the two lane bands overlap.
* :func:`zone_gaps` measures, along each vehicle's heading, how far its front still is from
  entering each zone and its rear from leaving it.
* :func:`crossing_time` interpolates the time at which such a gap reaches 0 between two
  samples, so that PET is not quantised to the step.
* :class:`PetTracker` accumulates entries and exits over an episode and reports every PET.

Every measure is taken in heading-aligned frames, so PET is invariant under a rigid motion of
the scene.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from socialrow.metrics.geometry import FloatArray, IntArray, _as_int_vector, _as_vector

MIN_CROSSING_ANGLE_RAD = np.radians(20.0)
"""Smallest angle from parallel (or opposite) at which two paths — lane centre lines here,
headings in :mod:`socialrow.metrics.priority` — count as crossing [rad]."""
END_MARGIN_M = 0.5
"""Crossings closer than this to either lane's start or end are connections, not conflicts [m]."""
PET_HORIZON_S = 10.0
"""An entry more than this long after the other path's last exit yields no PET [s]."""


class ConflictZones(NamedTuple):
    """Z conflict zones between pairs of crossing lanes."""

    corners: FloatArray
    """``(Z, 4, 2)`` parallelogram corners [m], counter-clockwise."""
    lanes: IntArray
    """``(Z, 2)`` the indices (into the lanes given) of the two crossing lanes, ``a < b``."""
    point: FloatArray
    """``(Z, 2)`` where the centre lines cross [m]."""


def _segments_cross(
    a: FloatArray, b: FloatArray
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Proper crossings of the segments of two polylines.

    Args:
        a: ``(P, 2)`` polyline [m]; ``b``: ``(Q, 2)``.

    Returns:
        ``(i, j, u, v)``: segment ``a[i]→a[i+1]`` crosses ``b[j]→b[j+1]`` at the fractions
        ``u`` and ``v`` of the two segments, each ``(C,)``.
    """
    pa, da = a[:-1], np.diff(a, axis=0)  # (P-1, 2)
    pb, db = b[:-1], np.diff(b, axis=0)
    denom = da[:, None, 0] * db[None, :, 1] - da[:, None, 1] * db[None, :, 0]  # (P-1, Q-1)
    rx = pb[None, :, 0] - pa[:, None, 0]
    ry = pb[None, :, 1] - pa[:, None, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = (rx * db[None, :, 1] - ry * db[None, :, 0]) / denom
        v = (rx * da[:, None, 1] - ry * da[:, None, 0]) / denom
    hit = (denom != 0) & (u >= 0) & (u < 1) & (v >= 0) & (v < 1)
    i, j = np.nonzero(hit)
    return i.astype(np.int64), j.astype(np.int64), u[i, j], v[i, j]


def crossing_zones(
    centerlines: Sequence[ArrayLike],
    widths_m: ArrayLike,
    *,
    min_angle_rad: float = MIN_CROSSING_ANGLE_RAD,
    end_margin_m: float = END_MARGIN_M,
) -> ConflictZones:
    """The conflict zones of a lane map.

    Args:
        centerlines: M polylines, lane ``m`` an array ``(P_m, 2)`` of centre-line points [m]
            in driving order, ``P_m >= 2``.
        widths_m: ``(M,)`` (or scalar) lane widths [m], > 0.
        min_angle_rad: crossings at a smaller angle from parallel are not conflicts [rad].
        end_margin_m: crossings within this distance of a lane's ends are not conflicts [m].

    Returns:
        The zones, sorted by lane pair then position along the first lane. For lane directions
        ``u_a``, ``u_b`` at the crossing point P, angle φ between them and widths ``w_a``,
        ``w_b``, the zone is ``{P + α u_a + β u_b : |α| ≤ w_b / (2 sin φ), |β| ≤ w_a / (2 sin φ)}``.

    Raises:
        ValueError: on bad shapes, NaN/inf or non-positive widths.
    """
    lines = [np.asarray(c, dtype=np.float64) for c in centerlines]
    for m, line in enumerate(lines):
        if line.ndim != 2 or line.shape[1] != 2 or line.shape[0] < 2:
            raise ValueError(f"centerlines[{m}] must have shape (P, 2) with P >= 2")
        if not np.isfinite(line).all():
            raise ValueError(f"centerlines[{m}] must be finite")
    widths = _as_vector("widths_m", widths_m, len(lines), strictly_positive=True)
    cum = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(c, axis=0).T))]) for c in lines]
    lo = np.array([c.min(axis=0) for c in lines]).reshape(-1, 2)
    hi = np.array([c.max(axis=0) for c in lines]).reshape(-1, 2)
    sin_min = np.sin(min_angle_rad)
    corners: list[FloatArray] = []
    pairs: list[tuple[int, int]] = []
    points: list[FloatArray] = []
    for a in range(len(lines)):
        for b in range(a + 1, len(lines)):
            if (lo[a] > hi[b]).any() or (lo[b] > hi[a]).any():
                continue
            i, j, u, v = _segments_cross(lines[a], lines[b])
            for k in range(i.shape[0]):
                seg_a = lines[a][i[k] + 1] - lines[a][i[k]]
                seg_b = lines[b][j[k] + 1] - lines[b][j[k]]
                sa = cum[a][i[k]] + u[k] * np.hypot(*seg_a)
                sb = cum[b][j[k]] + v[k] * np.hypot(*seg_b)
                if min(sa, cum[a][-1] - sa, sb, cum[b][-1] - sb) < end_margin_m:
                    continue
                ua, ub = seg_a / np.hypot(*seg_a), seg_b / np.hypot(*seg_b)
                sin_phi = abs(ua[0] * ub[1] - ua[1] * ub[0])
                if sin_phi < sin_min:
                    continue
                p = lines[a][i[k]] + u[k] * seg_a
                if any(
                    q == (a, b) and np.hypot(*(pt - p)) < 1.0
                    for q, pt in zip(pairs, points, strict=True)
                ):
                    continue  # the same crossing found on two neighbouring segments
                alpha = 0.5 * widths[b] / sin_phi
                beta = 0.5 * widths[a] / sin_phi
                quad = np.array(
                    [
                        p + sx * alpha * ua + sy * beta * ub
                        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
                    ]
                )
                angle = np.arctan2(quad[:, 1] - p[1], quad[:, 0] - p[0])
                corners.append(quad[np.argsort(angle)])
                pairs.append((a, b))
                points.append(p)
    return ConflictZones(
        np.array(corners, dtype=np.float64).reshape(-1, 4, 2),
        np.array(pairs, dtype=np.int64).reshape(-1, 2),
        np.array(points, dtype=np.float64).reshape(-1, 2),
    )


def _plain_vectors(*arrays: object) -> bool:
    """Whether every argument is a C-contiguous 1-D float64 array, all of one length."""
    first = arrays[0]
    if not isinstance(first, np.ndarray):
        return False
    n = first.shape
    return all(
        isinstance(a, np.ndarray)
        and a.dtype == np.float64
        and a.ndim == 1
        and a.shape == n
        and a.flags.c_contiguous
        for a in arrays
    )


def _plain_zones(zones: object, n: int) -> bool:
    """Whether ``zones`` is a C-contiguous ``(Z, 4, 2)`` float64 array (``n`` > 0 vehicles)."""
    return (
        n > 0
        and isinstance(zones, np.ndarray)
        and zones.dtype == np.float64
        and zones.ndim == 3
        and zones.shape[1:] == (4, 2)
        and zones.flags.c_contiguous
    )


def zone_gaps(
    x: ArrayLike,
    y: ArrayLike,
    heading: ArrayLike,
    length: ArrayLike,
    zones: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """How far each vehicle still has to drive, along its heading, to enter and leave each zone.

    With ``[z_min, z_max]`` the zone's extent along the vehicle's heading, measured from its
    centre, and L its length: ``entry = z_min − L/2`` (the front reaches the zone at 0) and
    ``exit = z_max + L/2`` (the rear leaves it at 0). The vehicle is in the zone's stretch of
    its path while ``entry < 0 < exit``.

    Args:
        x: ``(N,)`` centre x [m]; ``y``: ``(N,)`` centre y [m].
        heading: ``(N,)`` heading [rad].
        length: ``(N,)`` (or scalar) vehicle length [m], > 0.
        zones: ``(Z, 4, 2)`` zone corners [m].

    Returns:
        ``(entry, exit)``, each ``(N, Z)`` [m].
    """
    from socialrow.metrics.kernels import (  # compiled: imported when needed
        zone_gap_columns,
        zone_inputs_valid,
    )

    arrays = np.asarray(x), np.asarray(y), np.asarray(heading), np.asarray(length)
    q = np.asarray(zones)
    if (
        _plain_vectors(*arrays)
        and _plain_zones(q, arrays[0].shape[0])
        and zone_inputs_valid(*arrays, q)
    ):  # the arrays a simulator step passes: one compiled check instead of five
        xa, ya, tha, lna = arrays
        return zone_gap_columns(xa, ya, np.cos(tha), np.sin(tha), lna, q)
    n = arrays[0].reshape(-1).shape[0]
    xs, ys = _as_vector("x", x, n), _as_vector("y", y, n)
    th = _as_vector("heading", heading, n)
    ln = _as_vector("length", length, n, strictly_positive=True)
    q = np.asarray(zones, dtype=np.float64).reshape(-1, 4, 2)
    if not np.isfinite(q).all():
        raise ValueError("zones must be finite")
    # the corners' coordinates along each vehicle's heading, their least and largest
    return zone_gap_columns(xs, ys, np.cos(th), np.sin(th), ln, np.ascontiguousarray(q))


def crossing_time(
    t_prev_s: float, gap_prev_m: ArrayLike, t_s: float, gap_m: ArrayLike
) -> FloatArray:
    """When a gap that was positive at ``t_prev_s`` reached 0, by linear interpolation.

    Args:
        t_prev_s: time of the earlier sample [s]; ``t_s``: of the later one [s], > ``t_prev_s``.
        gap_prev_m: ``(K,)`` gaps at ``t_prev_s`` [m], > 0.
        gap_m: ``(K,)`` gaps at ``t_s`` [m], <= 0.

    Returns:
        ``(K,)`` times in ``(t_prev_s, t_s]`` [s].
    """
    g0 = np.asarray(gap_prev_m, dtype=np.float64)
    g1 = np.asarray(gap_m, dtype=np.float64)
    out: FloatArray = t_prev_s + (t_s - t_prev_s) * g0 / (g0 - g1)
    return out


@dataclass(frozen=True)
class PetMeasurement:
    """One PET: vehicle ``first_id`` left zone ``zone`` before ``second_id`` entered it."""

    zone: int
    """Row of the zone in the tracker's :class:`ConflictZones`."""
    first_id: int
    """The vehicle that passed first."""
    second_id: int
    """The vehicle that entered after it."""
    pet_s: float
    """Entry of the second minus exit of the first [s], >= 0 (0 while both are inside)."""
    t_s: float
    """Time of the step at which the second vehicle entered [s]."""


class PetTracker:
    """Entries into and exits from conflict zones over an episode, and the PETs they give.

    Call :meth:`update` once per step. A vehicle *enters* zone z between two steps when its
    entry gap (:func:`zone_gaps`) turns from > 0 to <= 0 while it drives on one of the zone's
    two lanes (``side`` 0 or 1), and *leaves* it when its exit gap does the same; both times
    are interpolated (:func:`crossing_time`). An entry from one side gives the PET against the
    vehicle that last left from the other side (within ``horizon_s``), or 0 if a vehicle from
    the other side is still inside. Vehicles first seen inside a zone are not measured.

    Args:
        n_zones: number of zones Z.
        horizon_s: longest PET reported [s], > 0.
    """

    def __init__(self, n_zones: int, *, horizon_s: float = PET_HORIZON_S) -> None:
        if n_zones < 0:
            raise ValueError(f"n_zones must be >= 0, got {n_zones}")
        if not (np.isfinite(horizon_s) and horizon_s > 0):
            raise ValueError(f"horizon_s must be finite and > 0, got {horizon_s}")
        self.n_zones = int(n_zones)
        self.horizon_s = float(horizon_s)
        self.measurements: list[PetMeasurement] = []
        self._prev: tuple[float, IntArray, FloatArray, FloatArray] | None = None
        self._inside: list[dict[int, int]] = [{} for _ in range(self.n_zones)]  # id -> side
        self._last_exit: list[list[tuple[float, int] | None]] = [
            [None, None] for _ in range(self.n_zones)
        ]

    def update(
        self,
        t_s: float,
        ids: ArrayLike,
        entry_m: ArrayLike,
        exit_m: ArrayLike,
        side: ArrayLike,
    ) -> list[PetMeasurement]:
        """Advances by one step.

        Args:
            t_s: time [s], increasing between calls.
            ids: ``(N,)`` unique vehicle ids.
            entry_m: ``(N, Z)`` entry gaps [m] (:func:`zone_gaps`).
            exit_m: ``(N, Z)`` exit gaps [m].
            side: ``(N, Z)`` int: 0 or 1 where the vehicle drives on (or towards) the zone's
                first or second lane, -1 where on neither.

        Returns:
            The PETs measured at this step (also appended to :attr:`measurements`).
        """
        vid = _as_int_vector("ids", ids)
        n, z = vid.shape[0], self.n_zones
        entry = np.asarray(entry_m, dtype=np.float64).reshape(n, z)
        exit_ = np.asarray(exit_m, dtype=np.float64).reshape(n, z)
        sd = np.asarray(side, dtype=np.int64).reshape(n, z)
        t = float(t_s)
        new: list[PetMeasurement] = []
        prev = self._prev
        if prev is not None and z:
            t0, prev_ids, e0, x0 = prev
            from socialrow.metrics.kernels import zone_transitions  # compiled: when needed

            # this step's row, the previous step's row and the zone of each exit and entry
            # (ordered by row, then zone), and the ids gone since the previous step
            lv, lw, lz, cv, cw, cz, gone_ids = zone_transitions(
                prev_ids, vid, e0, x0, entry, exit_, sd
            )
            for i, j, zz in zip(lv.tolist(), lw.tolist(), lz.tolist(), strict=True):
                v = int(vid[i])
                s = self._inside[zz].pop(v, None)
                if s is not None:
                    t_out = float(crossing_time(t0, x0[j, zz], t, exit_[i, zz]))
                    last = self._last_exit[zz][s]
                    if last is None or t_out >= last[0]:
                        self._last_exit[zz][s] = (t_out, v)
            for i, j, zz in zip(cv.tolist(), cw.tolist(), cz.tolist(), strict=True):
                v, s = int(vid[i]), int(sd[i, zz])
                t_in = float(crossing_time(t0, e0[j, zz], t, entry[i, zz]))
                others = [o for o, os in self._inside[zz].items() if os != s and o != v]
                last = self._last_exit[zz][1 - s]
                if others:
                    new.append(PetMeasurement(zz, others[0], v, 0.0, t))
                elif last is not None and last[1] != v and t_in - last[0] <= self.horizon_s:
                    new.append(PetMeasurement(zz, last[1], v, max(t_in - last[0], 0.0), t))
                if exit_[i, zz] > 0.0:
                    self._inside[zz][v] = s
            # vehicles that left the scene: every id inside a zone was present at the
            # previous step (it is dropped when it is not), so only those gone since need
            # looking up
            if gone_ids.size:
                gone = set(gone_ids.tolist())
                for inside in self._inside:
                    for v in gone.intersection(inside):
                        del inside[v]
        self._prev = (t, vid.copy(), entry, exit_)
        self.measurements.extend(new)
        return new

    def min_pet(self, vehicle_id: int) -> float:
        """Smallest PET involving ``vehicle_id`` so far [s] (inf without any)."""
        values = [m.pet_s for m in self.measurements if vehicle_id in (m.first_id, m.second_id)]
        return min(values, default=float("inf"))

    def last_pet(self, vehicle_id: int) -> float | None:
        """The latest PET involving ``vehicle_id`` [s], ``None`` without any."""
        for m in reversed(self.measurements):
            if vehicle_id in (m.first_id, m.second_id):
                return m.pet_s
        return None


def pet_of_tracks(
    t_s: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    heading: ArrayLike,
    length: ArrayLike,
    zone: ArrayLike,
) -> FloatArray:
    """PETs of two vehicles crossing one zone, from their tracks (a :class:`PetTracker` run).

    Args:
        t_s: ``(T,)`` increasing sample times [s].
        x: ``(T, 2)`` centre x of the two vehicles [m]; ``y``, ``heading`` likewise [m, rad].
        length: ``(2,)`` vehicle lengths [m].
        zone: ``(4, 2)`` the zone's corners [m]; vehicle 0 drives on its first lane, 1 on the
            second.

    Returns:
        ``(P,)`` the PETs measured [s] (usually one).
    """
    t = _as_vector("t_s", t_s)
    xs = np.asarray(x, dtype=np.float64).reshape(t.shape[0], 2)
    ys = np.asarray(y, dtype=np.float64).reshape(t.shape[0], 2)
    th = np.asarray(heading, dtype=np.float64).reshape(t.shape[0], 2)
    q = np.asarray(zone, dtype=np.float64).reshape(1, 4, 2)
    tracker = PetTracker(1)
    side = np.array([[0], [1]])
    for k in range(t.shape[0]):
        entry, exit_ = zone_gaps(xs[k], ys[k], th[k], length, q)
        tracker.update(float(t[k]), [0, 1], entry, exit_, side)
    return np.array([m.pet_s for m in tracker.measurements], dtype=np.float64)
