"""The compiled kernels of the batched path give the NumPy functions' results, bit for bit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from socialrow.metrics import kernels
from socialrow.metrics.arow import ArowConfig
from socialrow.metrics.batch import FrameBatch, _geometry
from socialrow.metrics.geometry import _corners
from socialrow.metrics.overlap import (
    _bounds,
    _candidate_pairs_grouped,
    _overlap_area_ccw,
    _penetration_depth_ccw,
    _prepare,
)
from socialrow.metrics.violations import _overlapping_pairs, _owner_rows


def _rectangles(rng: np.random.Generator, n: int, quantized: bool, offset_m: float) -> np.ndarray:
    """Random rectangles; quantized ones share edges and corners exactly."""
    x, y = rng.uniform(-5, 5, n), rng.uniform(-3, 3, n)
    length, width = rng.uniform(0.5, 6, n), rng.uniform(0.5, 3, n)
    if quantized:
        heading = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2, 0.3, -2.0], n)
        x, y = np.round(2 * x) / 2, np.round(2 * y) / 2
        length, width = np.round(2 * length) / 2 + 0.5, np.round(2 * width) / 2 + 0.5
    else:
        heading = rng.uniform(-np.pi, np.pi, n)
    return _corners(x + offset_m, y, heading, length, width)


def _near_lines(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Pairs whose corners lie about ``_ON_LINE_M`` from the other's edges: the snap test's
    undecided band (where the kernel computes the hypot)."""
    b = _rectangles(rng, n, True, 0.0)
    a = b.copy()
    shift = rng.uniform(0.2, 3.0, (n, 1, 2)) * 1e-9 * rng.choice([-1.0, 1.0], (n, 1, 2))
    a += shift * rng.uniform(1.0, 6.0, (n, 1, 1))
    a[::3] = np.roll(a[::3], 1, axis=1)  # other corner orders
    return a, b


def _short_boxes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A_ROW boxes of nearly standing vehicles (1 nm to 1 m long, some edges below the depth
    estimate's 1e-6 m cut) against footprints around them."""
    x, y = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    length = 10.0 ** rng.uniform(-9, 0, n)
    a = _corners(x, y, rng.uniform(-np.pi, np.pi, n), length, rng.uniform(1.5, 2.5, n))
    b = _corners(
        x + rng.uniform(-1, 1, n),
        y,
        rng.uniform(-0.3, 0.3, n),
        rng.uniform(3, 5, n),
        np.full(n, 1.8),
    )
    return a, b


@pytest.mark.parametrize(
    "case",
    ["random", "quantized", "far_from_origin", "quantized_far", "near_lines", "short_edges"],
)
def test_pair_kernels_equal_numpy(case: str) -> None:
    rng = np.random.default_rng(7)
    n = 20_000
    if case == "near_lines":
        a, b = _near_lines(rng, n)
    elif case == "short_edges":
        a, b = _short_boxes(rng, n)
    else:
        quantized, offset = "quantized" in case, (1e6 if "far" in case else 0.0)
        a, b = _rectangles(rng, n, quantized, offset), _rectangles(rng, n, quantized, offset)
    a, b, ok = _prepare(a, b)
    a, b = np.ascontiguousarray(a[ok]), np.ascontiguousarray(b[ok])
    w = np.empty(kernels._SCRATCH)
    area = np.array([kernels.quad_overlap_area(a[k], b[k], w) for k in range(a.shape[0])])
    depth = np.array([kernels.quad_penetration_depth(a[k], b[k], w) for k in range(a.shape[0])])
    assert (area > 0).any()
    assert area.tobytes() == _overlap_area_ccw(a, b).tobytes()
    assert depth.tobytes() == _penetration_depth_ccw(a, b).tobytes()


def _assert_frame_overlaps_equal_numpy(
    starts: np.ndarray,
    ids: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    rng: np.random.Generator,
) -> None:
    """frame_overlaps of a batch (frame 0 context only) against the NumPy broad phase and
    narrow phase, pair for pair, bit for bit."""
    r = int(starts[-1])
    batch = FrameBatch(
        0.1 * np.arange(starts.size - 1),
        starts,
        ids.astype(np.int64),
        x,
        y,
        heading,
        speed,
        rng.uniform(4, 5, r),
        rng.uniform(1.7, 2, r),
        np.zeros(r, dtype=np.int64),
        x,
        np.full(r, 30.0),
    )
    geo = _geometry(batch, ArowConfig())
    boxes, fps = geo.boxes, geo.footprints
    first = 1  # frame 0 is context only
    got = kernels.frame_overlaps(
        starts,
        first,
        batch.ids,
        boxes.length_m * boxes.width_m > 1e-12,
        boxes.corners,
        fps,
        *geo.box_bounds,
        *geo.footprint_bounds,
        1e-6,
    )
    h = int(starts[first])
    fidx = batch.frame_index()
    owners = _owner_rows(boxes)
    owners = owners[owners >= h]
    ia, ib = _candidate_pairs_grouped(
        tuple(v[owners] for v in geo.box_bounds),  # type: ignore[arg-type]
        fidx[owners],
        tuple(v[h:] for v in geo.footprint_bounds),  # type: ignore[arg-type]
        fidx[h:],
    )
    ia, ib = owners[ia], ib + h
    keep = ia != ib
    ref = _overlapping_pairs(boxes.corners, fps, ia[keep], ib[keep], 1e-6)
    assert ref[0].size > 0
    by_ref, by_got = np.lexsort((ref[1], ref[0])), np.lexsort((got[1], got[0]))
    for a_ref, a_got in zip(ref, got, strict=True):
        assert a_ref[by_ref].tobytes() == a_got[by_got].tobytes()
    assert np.all(np.diff(fidx[got[0]]) >= 0)  # frame after frame
    assert np.array_equal(_bounds(fps)[0], geo.footprint_bounds[0])


@pytest.mark.parametrize("per_frame", [3, 20, 60])
@pytest.mark.parametrize("seed", [0, 1])
def test_frame_overlaps_equal_the_numpy_broad_and_narrow_phase(per_frame: int, seed: int) -> None:
    """Every frame's overlapping pairs: dense frames and swept ones, standing vehicles
    (degenerate boxes), quantized positions (touching shapes), other vehicles every frame."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, per_frame + 1, 40)
    counts[:2] = [0, 1]
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    r = int(starts[-1])
    x = np.round(rng.uniform(0, 8.0 * per_frame, r), 1)
    y = 3.5 * rng.integers(0, 3, r) + np.round(rng.normal(0, 0.4, r), 1)
    heading = np.where(rng.uniform(size=r) < 0.2, rng.normal(0, 0.2, r), 0.0)
    speed = np.where(rng.uniform(size=r) < 0.1, 0.0, rng.uniform(0, 30, r))
    ids = np.concatenate(
        [np.sort(rng.choice(10 * per_frame + 1, c, replace=False)) for c in counts]
    )
    _assert_frame_overlaps_equal_numpy(starts, ids, x, y, heading, speed, rng)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frame_overlaps_equal_numpy_on_moving_traffic(seed: int) -> None:
    """The same vehicles frame after frame (each frame's sweep starts from the previous
    frame's order), overtaking one another, with frames where a vehicle leaves and another
    enters (same count, other ids: no reuse), and a road that turns from x to y (the sweep's
    axis changes)."""
    rng = np.random.default_rng(seed)
    n_veh, n_frames = 40, 30
    x0 = rng.uniform(0, 400, n_veh)
    v = rng.uniform(5, 35, n_veh)  # fast ones overtake slow ones within a few frames
    lane_y = 3.5 * rng.integers(0, 4, n_veh)
    ids_all = np.arange(n_veh) * 3 + 7
    rows = []
    for f in range(n_frames):
        present = np.ones(n_veh, dtype=bool)
        if f % 7 == 3:  # one vehicle swapped for another: same count, other ids
            present[f % n_veh] = False
        keep = np.flatnonzero(present)
        ids = ids_all[keep] if f % 7 != 3 else np.append(ids_all[keep], 1000 + f)
        s = x0[keep] + v[keep] * 0.5 * f
        if ids.size > keep.size:
            s = np.append(s, 50.0)
        lat = (lane_y[keep] if ids.size == keep.size else np.append(lane_y[keep], 0.0)) + (
            rng.normal(0, 0.3, ids.size)
        )
        order = np.argsort(ids)
        turn = f >= 20  # the last frames run along y
        rows.append((ids[order], (lat if turn else s)[order], (s if turn else lat)[order], turn))
    counts = np.array([r[0].size for r in rows])
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    ids = np.concatenate([r[0] for r in rows])
    x = np.concatenate([r[1] for r in rows])
    y = np.concatenate([r[2] for r in rows])
    heading = np.concatenate([np.full(r[0].size, np.pi / 2 if r[3] else 0.0) for r in rows])
    speed = rng.uniform(5, 30, ids.size)
    _assert_frame_overlaps_equal_numpy(starts, ids, x, y, heading, speed, rng)


@pytest.mark.parametrize("lanes", ["few", "sparse_ids", "one_crowded_lane"])
def test_lane_leaders_equal_lane_leaders_per_frame(lanes: str) -> None:
    """The counting-sort and merge-sort branches (sparse lane ids, buckets of more than 32
    rows), ties in ``s`` and signed zeros: the leaders and gaps of ``_lane_leaders``."""
    from socialrow.metrics.headway import _lane_leaders

    rng = np.random.default_rng(3)
    sizes = rng.integers(0, 200, 30)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    fidx = np.repeat(np.arange(sizes.size), sizes)
    n = fidx.size
    if lanes == "few":
        lane = rng.integers(-1, 5, n)
    elif lanes == "sparse_ids":
        lane = np.where(rng.uniform(size=n) < 0.1, -1, 3000 + 1000 * rng.integers(0, 6, n))
    else:
        lane = np.where(rng.uniform(size=n) < 0.9, 2, rng.integers(-1, 4, n))
    s = rng.integers(-3, 12, n).astype(float)
    s[s == 0] = np.where(rng.uniform(size=int((s == 0).sum())) < 0.5, -0.0, 0.0)
    s[::2] += rng.uniform(0, 1, s[::2].size)
    length = rng.uniform(3, 6, n)
    leader, gap = kernels.lane_leaders(fidx, lane, s, length)
    for a, b in itertools.pairwise(starts):
        ref_leader, ref_gap = _lane_leaders(lane[a:b], s[a:b], length[a:b])
        assert np.array_equal(np.where(ref_leader >= 0, ref_leader + a, -1), leader[a:b])
        assert ref_gap.tobytes() == gap[a:b].tobytes()


@pytest.mark.parametrize("k", [1, 5])
def test_motion_window_equals_the_numpy_central_difference(k: int) -> None:
    """The readers' window ``max(r − k, start) … min(r + k, end − 1)`` within each vehicle
    (single-row vehicles included), the differences and ``np.hypot``, bit for bit."""
    from socialrow.metrics.readers.canonical import _segments

    rng = np.random.default_rng(k)
    vid = np.repeat(np.arange(40), rng.integers(1, 30, 40))
    n = vid.size
    x, y = rng.normal(0, 50, n), rng.normal(0, 5, n)
    t = np.cumsum(rng.uniform(0.05, 0.2, n))
    start, end = _segments(vid)
    ar = np.arange(n)
    lo, hi = np.maximum(ar - k, start), np.minimum(ar + k, end - 1)
    ref = (x[hi] - x[lo], y[hi] - y[lo], t[hi] - t[lo])
    dx, dy, dt, disp, single = kernels.motion_window(vid, x, y, t, k)
    for got, want in zip((dx, dy, dt, disp), (*ref, np.hypot(ref[0], ref[1])), strict=True):
        assert got.tobytes() == want.tobytes()
    assert np.array_equal(single, (end - start) == 1)


@pytest.mark.parametrize("n", [0, 1, 7, 1000, 20_001])
def test_heading_histogram_and_near_direction_equal_numpy(n: int) -> None:
    """The direction groups' two passes against the NumPy expressions they replace (the
    weighted bincount of 5° bins from ``ref``, and the wrapped-difference test), bit for bit,
    with headings beyond ±π and on the bin and wrap edges."""
    rng = np.random.default_rng(n)
    wraps = [np.pi, -np.pi, 0.0, -0.0, 2 * np.pi, -2 * np.pi, 3 * np.pi, 1e-300, -1e-300]
    cuts = [6.28, -6.28, np.nextafter(6.28, 0), np.nextafter(-6.28, 0), 6.2832, -6.2832]
    edges = np.array([*wraps, *cuts])  # wrap points, and the kernel's ±6.28 fast-path cuts
    heading = np.concatenate([rng.uniform(-10.0, 10.0, n), edges])
    weight = rng.uniform(0.1, 30.0, heading.size)
    width = 2 * np.pi / 72
    for ref in (0.3, -2.0, np.pi, 0.0):
        rel = heading - ref
        rel -= 2 * np.pi * np.floor(rel / (2 * np.pi))
        idx = np.clip((rel / width).astype(np.int64), 0, 71)
        expected = np.bincount(idx, weights=weight, minlength=72)
        assert np.array_equal(kernels.heading_histogram(heading, weight, ref, width, 72), expected)
        d = heading - ref
        near = np.abs(d - 2 * np.pi * np.round(d / (2 * np.pi))) <= 0.4
        assert np.array_equal(kernels.near_direction(heading, ref, 0.4), near)


@pytest.mark.parametrize("n", [1, 9, 5000])
def test_offset_histogram_and_count_below_equal_numpy(n: int) -> None:
    """The lane clustering's histogram and boundary count against ``np.bincount`` and
    ``np.searchsorted`` (values on the bounds and the last bin's edge included)."""
    rng = np.random.default_rng(n)
    offsets = np.concatenate([rng.uniform(-2.0, 12.0, n), [-2.0, 12.0, 3.7, 7.4]])
    lo, nbins = float(offsets.min()), int(np.ceil((offsets.max() - offsets.min()) / 0.1)) + 1
    idx = np.minimum(((offsets - lo) / 0.1).astype(np.int64), nbins - 1)
    expected = np.bincount(idx, minlength=nbins).astype(np.float64)
    assert np.array_equal(kernels.offset_histogram(offsets, lo, 0.1, nbins), expected)
    for bounds in (np.zeros(0), np.array([3.7]), np.array([1.85, 3.7, 7.4, 9.0])):
        got = kernels.count_below(offsets, bounds, 5)
        assert np.array_equal(got, 5 + np.searchsorted(bounds, offsets))


def test_counting_argsort_is_numpys_stable_argsort() -> None:
    rng = np.random.default_rng(3)
    for n, span in ((0, 1), (1, 1), (7, 3), (1000, 50), (100_000, 20_000)):
        values = rng.integers(10, 10 + span, n).astype(np.int64)
        got = kernels.counting_argsort(values, 10, span)
        assert np.array_equal(got, np.argsort(values, kind="stable"))


def _frame_ordered(tracks: dict[int, list[int]], first: dict[int, int]) -> tuple[np.ndarray, ...]:
    """Rows (vehicle, lane) in frame order from per-vehicle lane sequences starting at
    ``first[vehicle]``."""
    rows = [(first[v] + t, v, ln) for v, seq in tracks.items() for t, ln in enumerate(seq)]
    rows.sort()
    return (
        np.array([r[1] for r in rows], dtype=np.int64),
        np.array([r[2] for r in rows], dtype=np.int64),
    )


def test_smooth_visits_by_hand() -> None:
    from socialrow.metrics.lanes import _smooth_visits

    tracks = {
        5: [0, 0, 0, 1, 0, 0, 0],  # a one-row visit to lane 1: back to 0
        9: [1, 0, 0, 0, 2, 2, 2],  # a short start takes the first long visit after it
        2: [3, 4, 3],  # no visit long enough: kept as it is
    }
    vid, lane = _frame_ordered(tracks, {5: 0, 9: 2, 2: 1})
    out = _smooth_visits(lane, vid, 2)
    got = {v: out[vid == v].tolist() for v in tracks}
    assert got == {5: [0] * 7, 9: [0, 0, 0, 0, 2, 2, 2], 2: [3, 4, 3]}
    assert _smooth_visits(lane, vid, 1) is lane


@pytest.mark.parametrize("seed", range(6))
def test_smooth_visits_compiled_equals_numpy(seed: int) -> None:
    """The compiled sequential lane smoothing against the NumPy one (sort by vehicle, runs):
    vehicles entering at different frames, visits of 1-8 rows, repeated lanes."""
    from socialrow.metrics.lanes import _smooth_visits

    rng = np.random.default_rng(seed)
    tracks, first = {}, {}
    for v in rng.choice(10_000, int(rng.integers(1, 40)), replace=False).tolist():
        seq = np.repeat(rng.integers(0, 4, 12), rng.integers(1, 9, 12))[: int(rng.integers(1, 80))]
        tracks[v], first[v] = seq.tolist(), int(rng.integers(0, 50))
    vid, lane = _frame_ordered(tracks, first)
    for min_rows in (2, 3, 5, 10, 100):
        want = _smooth_visits(lane, vid, min_rows, compiled=False)
        assert np.array_equal(_smooth_visits(lane, vid, min_rows), want)


def test_frame_group_density_and_along_across_equal_numpy() -> None:
    rng = np.random.default_rng(11)
    counts = rng.integers(0, 30, 200)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n, groups = int(starts[-1]), 3
    group = rng.integers(0, groups, n).astype(np.int64)
    stretch_km = rng.uniform(0.1, 2.0, groups)
    frame_index = np.repeat(np.arange(counts.size), counts)
    key = frame_index * groups + group
    want = np.bincount(key, minlength=counts.size * groups).astype(np.float64)[key]
    want = want / stretch_km[group]
    got = kernels.frame_group_density(starts, group, groups, stretch_km)
    assert got.tobytes() == want.tobytes()
    x, y = rng.uniform(-1e5, 1e5, n), rng.uniform(-50, 50, n)
    heading = rng.uniform(-np.pi, np.pi, groups)
    for c, s in (
        (np.cos(heading[:1]), np.sin(heading[:1])),
        (np.cos(heading[group]), np.sin(heading[group])),
    ):
        along, across = kernels.along_across(x, y, c, s)
        assert along.tobytes() == (x * c + y * s).tobytes()
        assert across.tobytes() == (-x * s + y * c).tobytes()


def test_nearest_direction_equals_the_numpy_passes() -> None:
    from socialrow.metrics.kernels import nearest_direction

    rng = np.random.default_rng(3)
    th = rng.uniform(-10, 10, 50_000)
    th[:6] = [np.pi, -np.pi, 0.0, np.pi / 2, -np.pi / 2, 1.4]  # ties and wrap-arounds
    directions = np.array([0.1, 1.7, -3.0, 2.9, 1.4 + np.pi])
    best = np.full(th.size, np.inf)
    want = np.zeros(th.size, dtype=np.int64)
    for k, d in enumerate(directions):
        dist = np.abs(np.mod(th - d + np.pi, 2 * np.pi) - np.pi)
        closer = dist < best
        want[closer] = k
        best = np.where(closer, dist, best)
    np.testing.assert_array_equal(nearest_direction(th, directions), want)


@pytest.mark.parametrize("g", [1, 2, 5])
def test_direction_frames_equals_the_separate_passes(g: int) -> None:
    """One pass gives nearest_direction's groups, along_across with the gathered group
    cos/sin, and the masked max - min of each group's along, bit for bit."""
    rng = np.random.default_rng(g)
    n = 20_000
    th = rng.uniform(-10, 10, n)
    th[: n // 2] = rng.uniform(-np.pi, np.pi, n // 2)  # headings as the readers give them
    th[:8] = [np.pi, -np.pi, 0.0, np.pi / 2, -np.pi / 2, 1.4, np.nextafter(np.pi, 0), 1e-300]
    x, y = rng.uniform(-1e5, 1e5, n), rng.uniform(-50, 50, n)
    directions = np.array([0.1, 1.7, -3.0, 2.9, 1.4 + np.pi])[:g]
    if g == 5:  # a group no row is nearest to
        directions[4] = directions[3] + 1e-9
    cos_d, sin_d = np.cos(directions), np.sin(directions)
    group, along, across, stretch = kernels.direction_frames(th, x, y, directions, cos_d, sin_d)
    want_group = kernels.nearest_direction(th, directions) if g > 1 else np.zeros(n, np.int64)
    np.testing.assert_array_equal(group, want_group)
    c, s = (cos_d, sin_d) if g == 1 else (cos_d[group], sin_d[group])
    want_along, want_across = kernels.along_across(x, y, c, s)
    assert along.tobytes() == want_along.tobytes()
    assert across.tobytes() == want_across.tobytes()
    for k in range(g):
        s_k = want_along[group == k]
        want = float(s_k.max()) - float(s_k.min()) if s_k.size else 0.0
        assert stretch[k] == want


def test_mod_two_pi_is_python_float_modulo() -> None:
    from numba import njit

    mod = njit(lambda v: kernels._mod_two_pi(v))
    two_pi = 2 * np.pi
    rng = np.random.default_rng(8)
    values = np.concatenate(
        [
            rng.uniform(-3 * np.pi, 5 * np.pi, 20_000),
            [0.0, -0.0, two_pi, -two_pi, 2 * two_pi, np.nextafter(two_pi, 0), 1e-300, -1e-300],
            [np.nextafter(2 * two_pi, 0), np.nextafter(-two_pi, 0), 3 * np.pi, -np.pi],
        ]
    )
    for v in values.tolist():
        assert abs(mod(v)) == abs(v % two_pi), v


def test_rows_in_frame_equals_the_vectorized_search() -> None:
    from socialrow.metrics.batch import _rows_in_frame

    rng = np.random.default_rng(5)
    counts = rng.integers(0, 12, 300)
    counts[:3] = 0  # empty frames first
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    ids = np.concatenate([np.sort(rng.choice(40, c, replace=False)) for c in counts])
    ids = ids.astype(np.int64)
    frame = rng.integers(0, counts.size, 5000).astype(np.int64)
    query = rng.integers(-2, 42, 5000).astype(np.int64)
    want_row, want_found = _rows_in_frame(ids, starts, frame, query)
    got_row, got_found = kernels.rows_in_frame(ids, starts, frame, query)
    np.testing.assert_array_equal(got_found, want_found)
    np.testing.assert_array_equal(got_row[want_found], want_row[want_found])
    np.testing.assert_array_equal(got_row, want_row)


@pytest.mark.parametrize("seed", range(6))
def test_step_samples_equal_the_numpy_gather(seed: int) -> None:
    """The recorder's per-step gather against the NumPy statements it replaced: tracked ids
    absent from the step, repeated, unsorted; vehicles without a leader; empty steps."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 40))
    ids = rng.permutation(200)[:n].astype(np.int64)
    tids = rng.choice(np.r_[ids, rng.integers(200, 260, 5)], size=int(rng.integers(1, 12)))
    x, y, speed, heading, gap = (rng.normal(size=n) for _ in range(5))
    lane = rng.integers(-1, 4, n).astype(np.int64)
    leader = rng.integers(-1, max(n, 1), n).astype(np.int64) if n else np.zeros(0, np.int64)
    present, sample = kernels.step_samples(ids, tids, 2.5, x, y, speed, heading, lane, gap, leader)
    want = np.unique(tids)
    if n:
        order = np.argsort(ids)
        pos = np.minimum(np.searchsorted(ids[order], want), n - 1)
        found = ids[order][pos] == want
        rows = order[pos[found]]
    else:
        found, rows = np.zeros(want.size, dtype=bool), np.zeros(0, dtype=np.int64)
    assert np.array_equal(present, want[found])
    lead = leader[rows]
    columns = dict(zip(kernels.STEP_SAMPLE_COLUMNS, sample.T, strict=True))
    assert sample.shape == (rows.size, len(kernels.STEP_SAMPLE_COLUMNS))
    for name, values in (("x", x), ("y", y), ("speed", speed), ("heading", heading)):
        assert columns[name].tobytes() == values[rows].tobytes()
    assert np.array_equal(columns["lane"], lane[rows]) and np.all(columns["t"] == 2.5)
    assert columns["gap"].tobytes() == gap[rows].tobytes()
    assert np.array_equal(columns["lead_speed"], np.where(lead >= 0, speed[lead], 0.0))


@pytest.mark.parametrize("seed", range(6))
def test_zone_transitions_equal_the_numpy_statements(seed: int) -> None:
    """PetTracker's per-step matching against the NumPy statements it replaced: vehicles that
    come and go, gaps crossing zero both ways, vehicles on neither side."""
    rng = np.random.default_rng(seed)
    p, n, z = (int(v) for v in rng.integers(0, 30, 3))
    prev_ids = rng.permutation(60)[:p].astype(np.int64)
    ids = rng.permutation(np.r_[rng.choice(prev_ids, min(p, n), replace=False), 60 + np.arange(n)])
    ids = ids[:n].astype(np.int64)
    e0, x0 = rng.normal(size=(p, z)), rng.normal(size=(p, z))
    entry, exit_ = rng.normal(size=(n, z)), rng.normal(size=(n, z))
    side = rng.integers(-1, 2, (n, z)).astype(np.int64)
    got = kernels.zone_transitions(prev_ids, ids, e0, x0, entry, exit_, side)
    sorter = np.argsort(prev_ids, kind="stable")
    ordered = prev_ids[sorter]
    pos = np.minimum(np.searchsorted(ordered, ids), max(ordered.size - 1, 0))
    seen = ordered[pos] == ids if ordered.size else np.zeros(n, dtype=bool)
    now = np.flatnonzero(seen)
    was = sorter[pos[now]]
    left = (x0[was] > 0.0) & (exit_[now] <= 0.0)
    came = (e0[was] > 0.0) & (entry[now] <= 0.0) & (side[now] >= 0)
    lr, lz = np.nonzero(left)
    cr, cz = np.nonzero(came)
    want = (now[lr], was[lr], lz, now[cr], was[cr], cz, np.setdiff1d(prev_ids, ids))
    assert all(np.array_equal(a, b) for a, b in zip(got[:6], want[:6], strict=True))
    assert np.array_equal(np.sort(got[6]), want[6])
    if now.size * z > 20:  # the case is not vacuous: zones were entered and left
        assert lr.size and cr.size
