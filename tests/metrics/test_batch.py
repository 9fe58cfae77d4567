"""The batched multi-frame path equals the per-frame path, bit for bit.

The reference is the simulator's path: one ``Snapshot`` per frame through ``ViolationTracker``
and ``EpisodeRecorder`` (``scoring._score(..., per_frame=True)``). The batched path
(``socialrow.metrics.batch``, what ``score_trajectories`` uses) must give the same events
(pairs, kinds, responsible ids, start/end times, peak areas and depths) and the same
per-vehicle table, every float with the same bits, for any split of the frames into batches:
single frames, a few rows, frames cut by row limits, whole recordings.
"""

from __future__ import annotations

import itertools
import struct
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from socialrow.metrics import ArowConfig, Snapshot, ViolationTracker
from socialrow.metrics.arow import _arow_boxes
from socialrow.metrics.batch import (
    BatchEpisodeRecorder,
    BatchViolationTracker,
    FrameBatch,
    _frame_lane_leaders,
    _geometry,
)
from socialrow.metrics.geometry import _corners
from socialrow.metrics.headway import _lane_leaders
from socialrow.metrics.overlap import _bounds
from socialrow.metrics.readers import Trajectories, read_trajectories
from socialrow.metrics.readers.canonical import CANONICAL_COLUMNS
from socialrow.metrics.recorder import EpisodeRecorder
from socialrow.metrics.scoring import ScoreOptions, Scores, _score

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
DT = 0.1


# ---------------------------------------------------------------------- comparison


def _bits(value: Any) -> Any:
    """Floats by their bits (so 0.0 != -0.0 and NaN == NaN), other values as they are."""
    if isinstance(value, float):
        return struct.pack("<d", value)
    return value


def assert_same_scores(ref: Scores, got: Scores) -> None:
    assert len(got.events) == len(ref.events)
    for e_ref, e_got in zip(ref.events, got.events, strict=True):
        for f in fields(e_ref):
            a, b = getattr(e_ref, f.name), getattr(e_got, f.name)
            assert _bits(a) == _bits(b), (f.name, e_ref, e_got)
    assert got.vehicles.column_names == ref.vehicles.column_names
    for name in ref.vehicles.column_names:
        a = ref.vehicles.column(name).to_numpy(zero_copy_only=False)
        b = got.vehicles.column(name).to_numpy(zero_copy_only=False)
        assert a.dtype == b.dtype, name
        if a.dtype == object:  # text ids
            assert a.tolist() == b.tolist(), name
        else:
            assert a.tobytes() == b.tobytes(), name
    assert (got.density_veh_km, got.num_lanes) == (ref.density_veh_km, ref.num_lanes)


def check_batched(tr: Trajectories, options: ScoreOptions, splits: list[tuple[int, int]]) -> Scores:
    """The per-frame scores of ``tr`` and the batched ones for each ``(chunk_frames,
    max_batch_rows)`` split agree; returns the reference."""
    ref = _score(tr, options, None, per_frame=True)
    for chunk_frames, max_rows in splits:
        opts = replace(options, chunk_frames=chunk_frames)
        assert_same_scores(ref, _score(tr, opts, None, max_batch_rows=max_rows))
    return ref


# ---------------------------------------------------------------------- random recordings


@st.composite
def recordings(draw: st.DrawFn) -> dict[str, np.ndarray]:
    """Highway-like recordings made to produce events: vehicles entering and leaving, gaps in
    tracks and in the recording, lane changes (cut-ins), fast followers (tailgating),
    standstill (degenerate boxes), quantized positions (exact ties and touching edges),
    given or derived headings, data lanes with unknown (-1) entries, rotated scenes."""
    n_veh = draw(st.integers(1, 8))
    n_frames = draw(st.integers(2, 50))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    quantize = draw(st.booleans())
    heading_mode = draw(st.sampled_from(["motion", "given", "zero"]))
    lane_mode = draw(st.sampled_from(["none", "data", "data_unknown"]))
    angle = draw(st.sampled_from([0.0, 0.0, np.pi / 2, 0.7, -2.5]))
    cols: dict[str, list[Any]] = {
        k: [] for k in ("vehicle_id", "frame", "x_m", "y_m", "speed_mps", "length_m", "width_m")
    }
    heads: list[float] = []
    lanes: list[int] = []
    for vid in range(n_veh):
        first = int(rng.integers(0, n_frames - 1))
        last = int(rng.integers(first + 1, n_frames + 1))
        frames = np.arange(first, last)
        if frames.size > 5 and rng.uniform() < 0.3:  # a gap in the track
            cut = int(rng.integers(1, frames.size - 3))
            frames = np.delete(frames, np.arange(cut, cut + int(rng.integers(1, 3))))
        k = frames - first
        v0, acc = rng.uniform(0.0, 30.0), rng.uniform(-4.0, 4.0)
        if rng.uniform() < 0.15:
            v0, acc = 0.0, 0.0  # standing: a zero-length box
        v = np.maximum(v0 + acc * k * DT, 0.0)
        x = rng.uniform(0.0, 6.0 * n_veh + 10.0) + np.concatenate([[0.0], np.cumsum(v[:-1] * DT)])
        lane0 = int(rng.integers(0, 2))
        lane1 = int(np.clip(lane0 + rng.choice([-1, 1, 1]), 0, 1))
        start, span = rng.uniform(0, max(k.size, 1)), rng.uniform(3, 15)
        frac = np.clip((k - start) / span, 0.0, 1.0)
        y = 3.7 * (lane0 + (lane1 - lane0) * frac) + rng.normal(0.0, 0.05, k.size)
        if quantize:
            x, y = np.round(x * 4) / 4, np.round(y * 4) / 4
        lane = np.where(frac < 0.5, lane0, lane1)
        if lane_mode == "data_unknown":
            lane = np.where(rng.uniform(size=k.size) < 0.2, -1, lane)
        heading = np.arctan2(np.gradient(y) if y.size > 1 else 0 * y, np.maximum(v, 1.0) * DT)
        cols["vehicle_id"] += [vid + 10] * k.size
        cols["frame"] += frames.tolist()
        cols["x_m"] += x.tolist()
        cols["y_m"] += y.tolist()
        cols["speed_mps"] += v.tolist()
        cols["length_m"] += [round(rng.uniform(3.5, 5.5), 1)] * k.size
        cols["width_m"] += [round(rng.uniform(1.6, 2.2), 1)] * k.size
        heads += (heading if heading_mode == "given" else 0.0 * heading).tolist()
        lanes += lane.tolist()
    out = {k: np.asarray(v) for k, v in cols.items()}
    # whole frames missing from the recording (unless that empties it: a reader error)
    if draw(st.booleans()) and (out["frame"] != n_frames // 2).any():
        out = {k: v[out["frame"] != n_frames // 2] for k, v in out.items()}
        heads = [h for h, f in zip(heads, cols["frame"], strict=True) if f != n_frames // 2]
        lanes = [ln for ln, f in zip(lanes, cols["frame"], strict=True) if f != n_frames // 2]
    c, s = np.cos(angle), np.sin(angle)
    out["x_m"], out["y_m"] = c * out["x_m"] - s * out["y_m"], s * out["x_m"] + c * out["y_m"]
    out["t_s"] = out["frame"] * DT
    if heading_mode != "motion":
        out["heading_rad"] = np.asarray(heads) + angle
    if lane_mode != "none":
        out["lane_id"] = np.asarray(lanes, dtype=np.int64)
    return out


options_strategy = st.builds(
    ScoreOptions,
    arow=st.builds(
        ArowConfig,
        form=st.sampled_from(["oriented", "axis_aligned"]),
        min_length_m=st.sampled_from([0.0, 2.0]),
        k_rho_km=st.sampled_from([0.0, 0.01]),
    ),
    density=st.sampled_from(["auto", 0.0, 80.0]),
)


@given(
    rec=recordings(),
    options=options_strategy,
    chunk=st.integers(1, 6),
    rows=st.integers(1, 40),
)
def test_random_recordings_batched_equals_per_frame(
    rec: dict[str, np.ndarray], options: ScoreOptions, chunk: int, rows: int
) -> None:
    tr = read_trajectories(rec)
    check_batched(tr, options, [(chunk, rows), (10**6, 10**9)])


def test_random_recordings_produce_every_kind_of_event() -> None:
    """The generator reaches what the equality test must cover: both kinds of event, events
    across batch boundaries and events still open at the end."""
    kinds: set[str] = set()
    open_end = long = 0
    rng = np.random.default_rng(7)
    for _ in range(8):
        rec = _seeded_recording(rng)
        sc = check_batched(read_trajectories(rec), ScoreOptions(), [(2, 7)])
        kinds |= {e.kind for e in sc.events}
        open_end += sum(e.end_s is None for e in sc.events)
        long += sum(e.duration_s is not None and e.duration_s > 0.25 for e in sc.events)
    assert kinds == {"violation", "headway_intrusion"}
    assert open_end > 0 and long > 0


def _seeded_recording(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A dense 3-lane scene with cut-ins and tailgaters (no hypothesis: a fixed sample)."""
    rows: dict[str, list[float]] = {
        k: [] for k in ("vehicle_id", "frame", "t_s", "x_m", "y_m", "speed_mps")
    }
    n_frames = 60
    for vid in range(8):
        first = int(rng.integers(0, 20))
        k = np.arange(n_frames - first)
        v = rng.uniform(8.0, 25.0) + rng.uniform(-2, 2) * k * DT
        x = rng.uniform(0.0, 80.0) + np.concatenate([[0.0], np.cumsum(v[:-1] * DT)])
        lane0 = int(rng.integers(0, 3))
        lane1 = int(np.clip(lane0 + rng.choice([-1, 1]), 0, 2))
        y = 3.7 * (lane0 + (lane1 - lane0) * np.clip((k - 10) / 10.0, 0, 1))
        rows["vehicle_id"] += [vid] * k.size
        rows["frame"] += (first + k).tolist()
        rows["t_s"] += ((first + k) * DT).tolist()
        rows["x_m"] += x.tolist()
        rows["y_m"] += y.tolist()
        rows["speed_mps"] += np.abs(v).tolist()
    return {k: np.asarray(v) for k, v in rows.items()}


# ---------------------------------------------------------------------- the classes directly


@st.composite
def scenes(draw: st.DrawFn) -> list[Snapshot]:
    """Raw snapshots (no reader): ids coming and going, exact ties of ``s`` and positions,
    headings exactly 0 (parallel edges), unknown lanes, zero speeds, irregular times."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_frames = draw(st.integers(1, 30))
    pool = draw(st.integers(1, 9))
    tie = draw(st.booleans())
    snaps = []
    t = 0.0
    for _ in range(n_frames):
        ids = np.flatnonzero(rng.uniform(size=pool) < 0.8) * 3 + 1
        n = ids.size
        x = rng.uniform(0, 30, n)
        y = rng.choice([0.0, 1.0, 3.7], n) + (0 if tie else rng.normal(0, 0.2, n))
        if tie:
            x = np.round(x / 2) * 2
        heading = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.normal(0, 0.3, n))
        speed = np.where(rng.uniform(size=n) < 0.2, 0.0, rng.uniform(0, 25, n))
        lane = np.where(rng.uniform(size=n) < 0.2, -1, np.round(y / 3.7)).astype(np.int64)
        snaps.append(
            Snapshot(t, ids, x, y, heading, speed, 4.5, rng.choice([1.8, 2.0], n), lane, x)
        )
        t += float(rng.choice([0.1, 0.1, 0.2, 0.35]))
    return snaps


def _batch(snaps: list[Snapshot], density: list[np.ndarray]) -> FrameBatch:
    sizes = [s.n for s in snaps]
    cat = {
        f: np.concatenate([getattr(s, f) for s in snaps])
        for f in ("ids", "x", "y", "heading", "speed", "length", "width", "lane", "s")
    }
    return FrameBatch(
        np.array([s.t_s for s in snaps]),
        np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        **cat,
        density=np.concatenate(density),
    )


@given(snaps=scenes(), cut=st.integers(1, 5), config=options_strategy.map(lambda o: o.arow))
def test_classes_batched_equal_per_step(
    snaps: list[Snapshot], cut: int, config: ArowConfig
) -> None:
    density = [np.full(s.n, 10.0 * s.n) for s in snaps]
    tracker, recorder = ViolationTracker(config), EpisodeRecorder(DT)
    for snap, dens in zip(snaps, density, strict=True):
        recorder.update(snap, tracker.update_snapshot(snap, dens), snap.ids)
    whole = _batch(snaps, density)
    b_tracker, b_recorder = BatchViolationTracker(config), BatchEpisodeRecorder(DT)
    for k in range(0, whole.num_frames, cut):
        part = whole.frames(k, min(k + cut, whole.num_frames))
        b_tracker.update(part)
        b_recorder.update(part)
    assert [tuple(map(_bits, vars(e).values())) for e in b_tracker.events] == [
        tuple(map(_bits, vars(e).values())) for e in tracker.events
    ]
    ref, got = recorder.finish(), b_recorder.finish(b_tracker)
    assert list(got) == list(ref)  # same vehicles, same order of first sight
    for vid, m in ref.items():
        assert tuple(map(_bits, m.as_dict().values())) == tuple(
            map(_bits, got[vid].as_dict().values())
        ), vid
    ids = whole.ids
    for a, b in zip(b_tracker.count_arrays(ids), tracker.count_arrays(ids), strict=True):
        assert np.array_equal(a, b)


def test_time_below_one_second_headway_batched_equals_per_step() -> None:
    """A follower 8 m behind a leader at 10 m/s (THW 0.8 s) for 3 s, then 20 m (2 s) for
    1 s: both recorders give 3.0 s (30 samples × dt) with the same bits, in any batches."""
    snaps = []
    for k in range(40):
        gap = 8.0 if k < 30 else 20.0
        x = np.array([95.0 + k - gap, 100.0 + k, 300.0 + k])
        snaps.append(
            Snapshot(k * DT, [1, 2, 3], x, [0.0, 0.0, 4.0], 0.0, [10.0, 10.0, 10.0], 5.0, 2.0,
                     [0, 0, 1], x)
        )  # fmt: skip
    recorder = EpisodeRecorder(DT)
    for snap in snaps:
        recorder.update(snap, None, snap.ids)
    ref = recorder.finish()
    whole = _batch(snaps, [np.zeros(3)] * len(snaps))
    for cut in (1, 7, 40):
        b_recorder = BatchEpisodeRecorder(DT)
        for k in range(0, whole.num_frames, cut):
            b_recorder.update(whole.frames(k, min(k + cut, whole.num_frames)))
        got = b_recorder.finish()
        assert [_bits(got[v].thw_below_1s_s) for v in (1, 2, 3)] == [
            _bits(ref[v].thw_below_1s_s) for v in (1, 2, 3)
        ]
    assert ref[1].thw_below_1s_s == pytest.approx(3.0)
    assert ref[2].thw_below_1s_s == ref[3].thw_below_1s_s == 0.0


@given(snaps=scenes())
def test_random_scenes_spend_time_below_one_second_headway(snaps: list[Snapshot]) -> None:
    """The random scenes compared above do exercise the short-headway count: its time never
    exceeds the time observed, and equals dt × the per-step short samples."""
    recorder = EpisodeRecorder(DT)
    expected: dict[int, int] = {}
    for snap in snaps:
        recorder.update(snap, None, snap.ids)
        leader, gap = _lane_leaders(snap.lane, snap.s, snap.length)
        with np.errstate(divide="ignore", invalid="ignore"):
            thw = np.where(snap.speed > 0, np.maximum(gap, 0.0) / snap.speed, np.inf)
        for vid in snap.ids[(leader >= 0) & (thw < 1.0)].tolist():
            expected[vid] = expected.get(vid, 0) + 1
    for vid, m in recorder.finish().items():
        assert m.thw_below_1s_s == expected.get(vid, 0) * DT
        assert m.thw_below_1s_s <= m.duration_s


def test_batches_must_move_forward_in_time() -> None:
    snap = Snapshot(1.0, [1], [0.0], [0.0], [0.0], [10.0], 4.5, 1.8, [0], [0.0])
    batch = _batch([snap], [np.zeros(1)])
    tracker, recorder = BatchViolationTracker(), BatchEpisodeRecorder(DT)
    tracker.update(batch)
    recorder.update(batch)
    with pytest.raises(ValueError, match="increase"):
        tracker.update(batch)
    with pytest.raises(ValueError, match="increase"):
        recorder.update(batch)
    later = _batch(
        [Snapshot(2.0, [1], [0.0], [0.0], [0.0], [10.0], 4.5, 1.8, [0], [0.0])], [np.zeros(1)]
    )
    with pytest.raises(ValueError, match="last frame"):  # a repeated frame must be the last one
        tracker.update(later, repeats_last_frame=True)
    with pytest.raises(ValueError, match="last frame"):
        BatchViolationTracker().update(batch, repeats_last_frame=True)
    with pytest.raises(ValueError, match="min_overlap_m2"):
        BatchViolationTracker(min_overlap_m2=-1.0)
    with pytest.raises(ValueError, match="dt_s"):
        BatchEpisodeRecorder(0.0)


# ---------------------------------------------------------------------- shared formulas


@given(seed=st.integers(0, 2**32 - 1), config=options_strategy.map(lambda o: o.arow))
def test_geometry_is_bit_identical_to_the_per_step_helpers(seed: int, config: ArowConfig) -> None:
    rng = np.random.default_rng(seed)
    n = 200
    x, y = rng.uniform(-6e5, 6e5, n), rng.uniform(-5e6, 5e6, n)
    heading = np.where(rng.uniform(size=n) < 0.3, rng.choice([0.0, np.pi, -np.pi / 2], n), 0.0)
    heading = heading + np.where(heading == 0, rng.uniform(-7, 7, n), 0.0)
    speed = np.where(rng.uniform(size=n) < 0.2, 0.0, rng.uniform(0, 40, n))
    length, width = rng.uniform(0.5, 20, n), rng.uniform(0.5, 3, n)
    dens = rng.uniform(0, 200, n)
    batch = FrameBatch(
        np.zeros(1), np.array([0, n]), np.arange(n), x, y, heading, speed, length, width,
        np.zeros(n, dtype=np.int64), x, dens,
    )  # fmt: skip
    geo = _geometry(batch, config)
    ref = _arow_boxes(x, y, heading, speed, length, width, dens, config)
    for got_field, ref_field in zip(geo.boxes, ref, strict=True):
        assert got_field.tobytes() == ref_field.tobytes()
    assert geo.footprints.tobytes() == _corners(x, y, heading, length, width).tobytes()
    for got_b, ref_b in zip(geo.box_bounds, _bounds(ref.corners), strict=True):
        assert np.array_equal(got_b, ref_b)
    for got_b, ref_b in zip(geo.footprint_bounds, _bounds(geo.footprints), strict=True):
        assert np.array_equal(got_b, ref_b)


@given(seed=st.integers(0, 2**32 - 1), ties=st.booleans())
def test_frame_lane_leaders_equal_lane_leaders_per_frame(seed: int, ties: bool) -> None:
    rng = np.random.default_rng(seed)
    sizes = rng.integers(0, 12, rng.integers(1, 8))
    fidx = np.repeat(np.arange(sizes.size), sizes)
    n = fidx.size
    lane = rng.integers(-1, 4, n)
    s = rng.integers(0, 6, n).astype(float) if ties else rng.uniform(0, 100, n)
    length = rng.uniform(3, 6, n)
    leader, gap = _frame_lane_leaders(fidx, lane, s, length)
    starts = np.concatenate([[0], np.cumsum(sizes)])
    for a, b in itertools.pairwise(starts):
        ref_leader, ref_gap = _lane_leaders(lane[a:b], s[a:b], length[a:b])
        assert np.array_equal(np.where(ref_leader >= 0, ref_leader + a, -1), leader[a:b])
        assert ref_gap.tobytes() == gap[a:b].tobytes()


@pytest.mark.parametrize("ids", ["dense", "shifting", "sparse_later", "sparse"])
def test_recorder_slots_are_the_order_of_first_sight(ids: str) -> None:
    """The dense id table (grown downwards and upwards across batches, negative ids) and the
    binary-search path it falls back to give every vehicle its slot by first sight."""
    rng = np.random.default_rng(5)
    batches = []
    for k in range(6):
        if ids == "dense":
            b = rng.integers(0, 300, 200)
        elif ids == "shifting":
            b = rng.integers(-50 * k, 100 + 400 * k, 200)
        elif ids == "sparse_later":
            b = rng.integers(0, 300, 200) if k < 3 else rng.integers(-(2**40), 2**40, 200)
        else:
            b = rng.integers(-(2**62), 2**62, 200)
        batches.append(b.astype(np.int64))
    recorder = BatchEpisodeRecorder(0.1)
    first_sight: dict[int, int] = {}
    for b in batches:
        got = recorder._slots(b)
        want = [first_sight.setdefault(int(i), len(first_sight)) for i in b]
        assert got.tolist() == want
    assert recorder._index.ids.tolist() == list(first_sight)
    assert (recorder._slot_table is None) == (ids in ("sparse_later", "sparse"))


# ---------------------------------------------------------------------- real recordings


def _first_frames(tr: Trajectories, frames: int) -> Trajectories:
    """The rows of the recording's first ``frames`` frames."""
    starts = tr.frame_starts()
    end = int(starts[min(frames, starts.size - 1)])
    cut = {c: getattr(tr, c)[:end] for c in CANONICAL_COLUMNS}
    return replace(tr, **cut)


@pytest.mark.parametrize("name", ["ngsim_i80_pairs_cut.parquet", "ngsim_us101_cut.tar.gz"])
def test_committed_samples_batched_equals_per_frame(name: str) -> None:
    tr = read_trajectories(DATA / name)
    ref = check_batched(tr, ScoreOptions(), [(1000, 65_536), (7, 100), (1, 10**9)])
    assert ref.events  # the samples hold events of both paths to compare


def _shared_recordings() -> list[Path]:
    if not SHARED.is_dir():
        return []
    keep = (".csv", ".parquet", ".tar.gz")
    return sorted(p for p in SHARED.glob("*/*") if p.name.endswith(keep))


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
@pytest.mark.parametrize("path", _shared_recordings(), ids=lambda p: p.name)
def test_shared_recordings_batched_equals_per_frame(path: Path) -> None:
    """Every real recording beside the checkout, cut to its first 1,200 frames (the
    per-frame reference takes about 1 ms a frame)."""
    tr = _first_frames(read_trajectories(path), 1200)
    check_batched(tr, ScoreOptions(), [(1000, 65_536), (5, 50)])
    check_batched(tr, ScoreOptions(density=100.0, arow=ArowConfig(min_length_m=1.0)), [(64, 512)])


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/data is absent")
def test_shared_commonroad_batched_equals_per_frame() -> None:
    pytest.importorskip("commonroad")
    for path in sorted(SHARED.glob("commonroad-ngsim/*.xml")):
        check_batched(read_trajectories(path), ScoreOptions(), [(1000, 65_536), (3, 10)])


@pytest.mark.parametrize("span", [1, 7, 3000, (1 << 16) - 1, 1 << 16, 90_000, 1 << 40])
def test_stable_argsort_is_numpys_stable_argsort(span: int) -> None:
    """The counting-sort path gives the very permutation of the 64-bit merge sort (ties
    included), and so does the fallback for wide spans."""
    from socialrow.metrics.batch import stable_argsort

    rng = np.random.default_rng(span)
    for n in (0, 1, 2, 50, 5000):
        values = rng.integers(-5, span - 5, n, endpoint=True).astype(np.int64)
        if n > 1:
            values[: n // 2] = np.sort(values[: n // 2])  # runs and ties, like vehicle slots
        np.testing.assert_array_equal(stable_argsort(values), np.argsort(values, kind="stable"))
