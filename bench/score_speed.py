"""How fast ``score_trajectories`` scores recordings, against reading the same CSV with pyarrow.

Generates highway traffic (4 lanes, one direction, a fixed number of vehicles per frame,
rows sorted by vehicle like highD's tracks files) and writes it in two formats
(``--formats``): a generic CSV of the 8 columns scoring needs (``generic``), and highD's own
three files (``highd``: ``01_tracks.csv`` with all 25 of highD's columns, of which scoring reads
9, beside ``01_tracksMeta.csv`` and ``01_recordingMeta.csv``, :func:`write_highd`). For each
format and size, in a fresh process (so that peak memory is its own):

* ``read``: ``pyarrow.csv.read_csv`` of the whole (tracks) file (all columns, all cores),
* ``load``: socialrow's reader (batches, checks, sorting, derived heading) alone,
* ``score``: ``score_trajectories`` end to end (reading included),

each process first reading and scoring the file's first 2,000 rows untimed (one-time import
and thread-pool costs would otherwise land on the first measurement),

and prints rows/s, µs per row, the ratio score/read and the peak resident memory.

Then the same for a busy four-way junction with its lane map (:func:`write_junction`,
``--junction-sizes``, 100k and 1M rows): the whole ``score_trajectories`` call per core
(process CPU time), map loading, map matching, path leaders and PET included. Every size
up to 1M rows is measured ``--repeat`` times (7; each time in a fresh process; 10M rows
``--repeat-large``, 3) and each time is the fastest of those runs: on a shared machine one cold
pyarrow read of the same file varied 0.3-0.9 s of CPU at 1M rows (and 2.9-10 s at 10M), which
alone moved a single run's ratio from 2x to 6x.
Ratios are
measured in one run on one machine; absolute numbers are for that machine only. Each step is
timed in wall time and in the process's CPU time (all its threads: pyarrow reads with every
core), and the ratio is given for both: on a machine shared with other jobs the CPU time is
the steadier one (a busy machine stretches wall time, not the work done).

    python bench/score_speed.py            # 10k, 100k, 1M, 10M rows
    python bench/score_speed.py --quick    # stops at 1M
    python bench/score_speed.py --formats highd    # highD's files only
    python bench/score_speed.py --default-malloc   # without socialrow score's malloc setting
    python bench/score_speed.py --repeat 3         # best of 3 runs per size (10M: --repeat-large)
    python bench/score_speed.py --sizes 100000 --junction-sizes 1000000   # the junction row
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

DT_S = 0.1
LIFE_FRAMES = 300  # each vehicle is seen for 30 s


def generate(rows: int, per_frame: int, seed: int = 0) -> pa.Table:
    """Highway traffic with about ``per_frame`` vehicles in every frame, ``rows`` rows.

    Vehicles enter at x = 0 every ``LIFE_FRAMES / per_frame`` frames on lanes 0-3 in turn at
    22-28 m/s, drift ±0.2 m laterally, and one in five changes lane once; faster vehicles
    catch up with slower ones, which gives headway intrusions and some cut-ins.
    """
    rng = np.random.default_rng(seed)
    n_veh = max(1, -(-rows // LIFE_FRAMES))
    entry = (np.arange(n_veh) * LIFE_FRAMES // per_frame).astype(np.int64)
    lane0 = np.arange(n_veh) % 4
    change = rng.uniform(size=n_veh) < 0.2
    lane1 = np.where(change, np.clip(lane0 + rng.choice([-1, 1], n_veh), 0, 3), lane0)
    speed = rng.uniform(22.0, 28.0, n_veh)
    k = np.tile(np.arange(LIFE_FRAMES), n_veh)
    vid = np.repeat(np.arange(n_veh), LIFE_FRAMES)
    t_life = k * DT_S
    frac = np.clip((t_life - 10.0) / 3.0, 0.0, 1.0)  # lane change between 10 s and 13 s
    y = 3.7 * (lane0[vid] + (lane1[vid] - lane0[vid]) * frac) + rng.normal(0, 0.1, k.size)
    v = speed[vid] + 0.5 * np.sin(t_life / 3.0 + vid)
    x = speed[vid] * t_life - 1.5 * np.cos(t_life / 3.0 + vid) + 1.5 * np.cos(vid)
    frame = entry[vid] + k
    table = pa.table(
        {
            "vehicle_id": vid,
            "frame": frame,
            "t_s": np.round(frame * DT_S, 3),
            "x_m": np.round(x, 3),
            "y_m": np.round(y, 3),
            "speed_mps": np.round(v, 3),
            "length_m": np.repeat(np.round(rng.uniform(4.0, 5.5, n_veh), 2), LIFE_FRAMES),
            "width_m": np.repeat(np.round(rng.uniform(1.7, 2.0, n_veh), 2), LIFE_FRAMES),
        }
    )
    return table.slice(0, rows)


HIGHD_TRACKS_COLUMNS = (
    "frame", "id", "x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration",
    "yAcceleration", "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc",
    "precedingXVelocity", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
    "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)  # fmt: skip
"""The 25 columns of highD's ``NN_tracks.csv``, in its order."""

_HIGHD_WINDOW = 5  # frames each side of the central difference for yVelocity (1 s at 10 Hz)


def _neighbour_ids(
    frame: np.ndarray, lane: np.ndarray, x: np.ndarray, length: np.ndarray, vid: np.ndarray,
    dlane: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """highD's ``(preceding, alongside, following)`` ids (1-based, 0 for none) of every row in
    lane ``lane + dlane`` of the same frame: the nearest vehicle ahead and behind along x, and
    the one alongside where the two footprints overlap along x."""
    group = frame * 8 + lane  # 4 lanes: (frame, lane) groups in frame order
    key = group * 1e4 + x  # x < 1e4 m: one sortable key per (frame, lane, x)
    order = np.argsort(key, kind="stable")
    skey, sgroup, sx = key[order], group[order], x[order]
    want = group + dlane
    pos = np.searchsorted(skey, want * 1e4 + x)
    if dlane == 0:  # the row itself sits at pos: ahead is the next one
        pos = pos + 1
    ahead = np.minimum(pos, order.size - 1)
    behind = np.maximum(pos - 1 - (dlane == 0), 0)
    has_ahead = (pos < order.size) & (sgroup[ahead] == want)
    has_behind = (pos - 1 - (dlane == 0) >= 0) & (sgroup[behind] == want)
    out = []
    for has, k in ((has_ahead, ahead), (has_behind, behind)):
        j = order[k]
        side = has & (np.abs(sx[k] - x) < 0.5 * (length[j] + length))
        out.append((np.where(has & ~side, vid[j] + 1, 0), np.where(side, vid[j] + 1, 0)))
    (prec, side_a), (foll, side_b) = out
    return prec, np.maximum(side_a, side_b), foll


def highd_tables(traffic: pa.Table) -> tuple[pa.Table, pa.Table, pa.Table]:
    """:func:`generate`'s traffic as highD's three files: ``NN_tracks.csv`` with all 25
    columns (bounding-box corner positions, velocities, accelerations, headways and the eight
    neighbour ids, as highD defines them), ``NN_tracksMeta.csv`` (sizes, frames, class,
    direction) and ``NN_recordingMeta.csv`` (``frameRate`` 10 Hz).

    A real highD row carries ~25 numbers of which scoring reads 9, so the read it is compared
    with parses ~3× the bytes of the generic CSV's 8 columns (:func:`generate`)."""
    vid, frame = traffic["vehicle_id"].to_numpy(), traffic["frame"].to_numpy()
    x, y = traffic["x_m"].to_numpy(), traffic["y_m"].to_numpy()
    v, length = traffic["speed_mps"].to_numpy(), traffic["length_m"].to_numpy()
    width = traffic["width_m"].to_numpy()
    n = vid.size
    # yVelocity: central difference within each vehicle over ±1 s (highD's are smooth)
    k = np.arange(n)
    first = np.r_[0, np.flatnonzero(vid[1:] != vid[:-1]) + 1]
    start = np.repeat(first, np.diff(np.r_[first, n]))
    end = np.repeat(np.r_[first[1:], n] - 1, np.diff(np.r_[first, n]))
    lo, hi = np.maximum(k - _HIGHD_WINDOW, start), np.minimum(k + _HIGHD_WINDOW, end)
    span = np.maximum(hi - lo, 1) * DT_S
    vy = (y[hi] - y[lo]) / span
    ax = (v[hi] - v[lo]) / span
    ay = (vy[hi] - vy[lo]) / span
    lane = np.clip(np.round(y / 3.7).astype(np.int64), 0, 3)
    prec, _, foll = _neighbour_ids(frame, lane, x, length, vid, 0)
    left = _neighbour_ids(frame, lane, x, length, vid, -1)
    right = _neighbour_ids(frame, lane, x, length, vid, 1)
    lead = np.where(prec > 0, prec - 1, 0)
    # the leader's row in the same frame: rows are by vehicle, then frame
    lead_row = np.clip(first[lead] + (frame - frame[first[lead]]), 0, n - 1)
    pv = np.where(prec > 0, v[lead_row], 0.0)
    dhw = np.where(prec > 0, x[lead_row] - x, 0.0)
    gap = dhw - 0.5 * (length + length[lead_row])
    thw = np.where(prec > 0, dhw / v, 0.0)
    closing = v - pv
    ttc = np.where((prec > 0) & (closing > 0), gap / np.where(closing > 0, closing, 1.0), 0.0)
    r2 = lambda a: np.round(a, 2)  # noqa: E731 - highD's two decimals
    columns = (
        frame + 1, vid + 1, r2(x - 0.5 * length), r2(y - 0.5 * width), length, width,
        r2(v), r2(vy), r2(ax), r2(ay), r2(400.0 - x % 400.0), r2(x % 400.0), r2(dhw), r2(thw),
        r2(ttc), r2(pv), prec, foll, *left, *right, lane + 2,
    )  # fmt: skip
    tracks = pa.table(dict(zip(HIGHD_TRACKS_COLUMNS, columns, strict=True)))
    ids = vid[first]
    meta = pa.table(
        {
            "id": ids + 1,
            "width": length[first],
            "height": width[first],
            "initialFrame": frame[first] + 1,
            "finalFrame": frame[np.r_[first[1:], n] - 1] + 1,
            "numFrames": np.diff(np.r_[first, n]),
            "class": pa.array(["Car"] * ids.size),
            "drivingDirection": np.full(ids.size, 2),
            "traveledDistance": r2(x[np.r_[first[1:], n] - 1] - x[first]),
            "minXVelocity": r2(np.minimum.reduceat(v, first)),
            "maxXVelocity": r2(np.maximum.reduceat(v, first)),
            "meanXVelocity": r2(np.add.reduceat(v, first) / np.diff(np.r_[first, n])),
        }
    )
    recording = pa.table({"id": [1], "frameRate": [round(1.0 / DT_S)], "locationId": [1]})
    return tracks, meta, recording


def write_highd(folder: Path, rows: int, per_frame: int) -> Path:
    """``rows`` of :func:`generate`'s traffic as a highD recording in ``folder``
    (``01_tracks.csv`` and its two meta files); returns the tracks file."""
    folder.mkdir(parents=True, exist_ok=True)
    tracks, meta, recording = highd_tables(generate(rows, per_frame))
    pacsv.write_csv(tracks, folder / "01_tracks.csv")
    pacsv.write_csv(meta, folder / "01_tracksMeta.csv")
    pacsv.write_csv(recording, folder / "01_recordingMeta.csv")
    return folder / "01_tracks.csv"


def write_junction(folder: Path, rows: int, per_frame: int = 40) -> Path:
    """A busy four-way junction (``tests/metrics/urban_scenes.busy_junction``: 2 lanes per
    direction, about ``per_frame`` vehicles per frame on 16 routes) as a generic Parquet
    table with its lane map beside it as an Argoverse 2 ``log_map_archive_*.json``, which
    the reader finds and loads: scoring then matches every row to the map, finds leaders
    along lanes and successors, PET at the 64 conflict zones."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "metrics"))
    from urban_scenes import av2_map_json, busy_junction

    folder.mkdir(parents=True)
    lane_map, table = busy_junction(rows, per_frame)
    path = folder / "junction.parquet"
    pq.write_table(table, path)
    (folder / "log_map_archive_bench.json").write_text(json.dumps(av2_map_json(lane_map)))
    return path


def peak_rss_mib() -> float:
    """This process's peak resident memory [MiB]: Linux's ``VmHWM``, the high-water mark of
    its own address space. ``ru_maxrss`` survives ``exec``: a measuring process started by a
    parent that had just generated a 10M-row table reported the parent's 1.2 GiB as its own."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def warm_up(path: str) -> None:
    """Reads and scores the first rows of ``path`` once, untimed, so that one-time costs
    (lazy imports such as scipy's, pyarrow's thread pool) are not charged to the first size.
    A highD tracks file's warm-up copy gets its meta files beside it, as the file has."""
    from socialrow.metrics.scoring import score_trajectories

    source = Path(path)
    extra: list[Path] = []
    if path.endswith(".parquet"):  # a junction recording: its first 2,000 rows, same map
        small = source.with_suffix(".warmup.parquet")
        pq.write_table(pq.read_table(path).slice(0, 2000), small)
        pq.read_table(small)
    else:
        highd = source.name.endswith("_tracks.csv")
        small = source.with_name("00_tracks.csv") if highd else source.with_suffix(".warmup.csv")
        with open(path, encoding="utf-8") as src, open(small, "w", encoding="utf-8") as dst:
            dst.writelines(line for _, line in zip(range(2001), src, strict=False))
        for kind in ("tracksMeta", "recordingMeta") if highd else ():
            extra.append(small.with_name(f"00_{kind}.csv"))
            extra[-1].write_bytes(
                source.with_name(source.name.replace("tracks", kind)).read_bytes()
            )
        pacsv.read_csv(small)
    try:
        score_trajectories(str(small))
    finally:
        for done in (small, *extra):
            done.unlink()


def measure(path: str, keep_freed: bool = True) -> dict[str, float]:
    """Times reading and scoring one file (run in a fresh process, after :func:`warm_up`).

    With ``keep_freed`` the process first calls ``keep_freed_memory()`` as ``socialrow score``
    does (pyarrow allocates from its own memory pool, so its read is unaffected)."""
    from socialrow.allocator import keep_freed_memory
    from socialrow.metrics.readers import read_trajectories
    from socialrow.metrics.scoring import score_trajectories

    if keep_freed:
        keep_freed_memory()
    warm_up(path)
    t0, c0 = time.perf_counter(), time.process_time()
    table = pq.read_table(path) if path.endswith(".parquet") else pacsv.read_csv(path)
    t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
    rows = table.num_rows
    del table
    t0, c0 = time.perf_counter(), time.process_time()
    tr = read_trajectories(path)
    t_load, c_load = time.perf_counter() - t0, time.process_time() - c0
    frames = tr.info.num_frames
    del tr
    rss_before = peak_rss_mib()
    t0, c0 = time.perf_counter(), time.process_time()
    sc = score_trajectories(path)
    t_score, c_score = time.perf_counter() - t0, time.process_time() - c0
    return {
        "rows": rows,
        "frames": frames,
        "read_s": t_read,
        "load_s": t_load,
        "score_s": t_score,
        "read_cpu_s": c_read,
        "load_cpu_s": c_load,
        "score_cpu_s": c_score,
        "events": len(sc.events),
        "lane_source": sc.lane_source,
        "pets": len(sc.pet_s),
        "peak_rss_mib": peak_rss_mib(),
        "rss_before_score_mib": rss_before,
    }


def _measure_in_fresh_process(path: Path, default_malloc: bool) -> dict[str, float]:
    """:func:`measure` of ``path`` in a new interpreter (its own peak memory, cold caches)."""
    out = subprocess.run(
        [
            sys.executable,
            __file__,
            "--_measure",
            str(path),
            *(["--default-malloc"] if default_malloc else []),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _fastest(runs: list[dict[str, float]]) -> dict[str, float]:
    """Each time [s] and peak memory [MiB] the smallest over ``runs``; counts from the first."""
    best = dict(runs[0])
    for key in best:
        if key.endswith(("_s", "_mib")):
            best[key] = min(r[key] for r in runs)
    best["runs"] = len(runs)
    return best


FORMATS = ("generic", "highd")
"""The highway files scored: ``generic`` (:func:`generate`'s 8 columns as one CSV) and
``highd`` (the same traffic as highD's three files, :func:`write_highd`)."""

FORMAT_KEYS = {"generic": "highway", "highd": "highd"}
"""Each format's key in the JSON (``highway``: the generic CSV, as in earlier results)."""


def _write(fmt: str, folder: Path, rows: int, per_frame: int) -> Path:
    """Writes ``rows`` of generated traffic in format ``fmt``; returns the file to score."""
    if fmt == "highd":
        return write_highd(folder, rows, per_frame)
    folder.mkdir(parents=True)
    path = folder / "traffic.csv"
    pacsv.write_csv(generate(rows, per_frame), path)
    return path


def format_row(fmt: str, r: dict[str, Any]) -> str:
    """One printed line of a highway result."""
    us = 1e6 * r["score_s"] / r["rows"]
    ratio_cpu = r["score_cpu_s"] / max(r["read_cpu_s"], 1e-9)
    return (
        f"{fmt:>7} {r['rows']:>10,} rows {r['frames']:>8,} frames {r['file_mib']:7.1f} MiB"
        f" ({r['columns']} columns) | read {r['read_s']:7.2f} s  load {r['load_s']:7.2f} s"
        f"  score {r['score_s']:8.2f} s | {r['rows'] / r['score_s']:>9,.0f} rows/s"
        f"  {us:6.2f} µs/row  score/read {r['score_s'] / r['read_s']:6.1f}x"
        f" | CPU read {r['read_cpu_s']:7.2f} s  load {r['load_cpu_s']:7.2f} s"
        f"  score {r['score_cpu_s']:8.2f} s  score/read {ratio_cpu:6.1f}x"
        f" | peak RSS {r['peak_rss_mib']:7.0f} MiB  events {r['events']}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="stop at 1M rows")
    parser.add_argument("--per-frame", type=int, default=50, help="vehicles per frame")
    parser.add_argument("--sizes", type=str, default=None, help="comma-separated row counts")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument(
        "--default-malloc",
        action="store_true",
        help="leave glibc malloc's defaults (no keep_freed_memory, unlike socialrow score)",
    )
    parser.add_argument(
        "--repeat", type=int, default=7, help="runs per size up to 1M rows (fastest kept)"
    )
    parser.add_argument(
        "--repeat-large", type=int, default=3, help="runs per size above 1M rows (fastest kept)"
    )
    parser.add_argument(
        "--junction-sizes",
        type=lambda t: [int(x) for x in t.split(",")],
        default=[100_000, 1_000_000],
        help="row counts of the four-way junction recordings scored with their map",
    )
    parser.add_argument(
        "--junction-per-frame",
        type=lambda t: [int(x) for x in t.split(",")],
        default=[15, 40],
        help="vehicles per frame of the junction recordings (INTERACTION's sample has ~10)",
    )
    parser.add_argument("--skip-junction", action="store_true", help="highway rows only")
    parser.add_argument(
        "--formats",
        type=lambda t: t.split(","),
        default=list(FORMATS),
        help="highway file formats, comma-separated: generic (8-column CSV), highd (highD's files)",
    )
    parser.add_argument("--_measure", type=str, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    unknown = sorted(set(args.formats) - set(FORMATS))
    if unknown:
        parser.error(f"--formats: unknown {', '.join(unknown)} (choose from {', '.join(FORMATS)})")
    if args._measure:
        print(json.dumps(measure(args._measure, keep_freed=not args.default_malloc)))
        return 0
    if args.sizes:
        sizes = [int(s) for s in args.sizes.split(",")]
    else:
        sizes = [10_000, 100_000, 1_000_000] + ([] if args.quick else [10_000_000])
    by_format: dict[str, list[dict[str, float]]] = {}
    for fmt in args.formats:
        results = by_format.setdefault(fmt, [])
        with tempfile.TemporaryDirectory(prefix="socialrow-bench-") as tmp:
            for n in sizes:
                path = _write(fmt, Path(tmp) / f"{fmt}_{n}", n, args.per_frame)
                runs = [
                    _measure_in_fresh_process(path, args.default_malloc)
                    for _ in range(max(1, args.repeat if n <= 1_000_000 else args.repeat_large))
                ]
                r = _fastest(runs)
                r["file_mib"] = path.stat().st_size / 2**20
                r["columns"] = len(pacsv.open_csv(path).schema.names)
                path.unlink()
                results.append(r)
                print(format_row(fmt, r), flush=True)
    urban = []
    if not args.skip_junction:
        with tempfile.TemporaryDirectory(prefix="socialrow-bench-junction-") as tmp:
            for n, per_frame in (
                (n, k) for k in args.junction_per_frame for n in args.junction_sizes
            ):
                path = write_junction(Path(tmp) / f"junction_{n}_{per_frame}", n, per_frame)
                runs = [
                    _measure_in_fresh_process(path, args.default_malloc)
                    for _ in range(max(1, args.repeat if n <= 1_000_000 else args.repeat_large))
                ]
                r = _fastest(runs)
                r["file_mib"] = path.stat().st_size / 2**20
                r["per_frame"] = per_frame
                urban.append(r)
                print(
                    f"junction, {per_frame} per frame, {r['rows']:>10,} rows {r['frames']:>7,}"
                    f" frames, lanes from "
                    f"{r['lane_source']} | read {r['read_s']:6.2f} s  score {r['score_s']:6.2f} s"
                    f" | {r['rows'] / r['score_s']:>10,.0f} rows/s wall,"
                    f" {r['rows'] / r['score_cpu_s']:>10,.0f} rows/s per core (CPU)"
                    f" | events {r['events']}  PETs {r['pets']}",
                    flush=True,
                )
    for fmt, results in by_format.items():
        if len(results) >= 3:  # per-row cost of the largest size against the second smallest
            ref, big = results[1], results[-1]
            growth = (big["score_s"] / big["rows"]) / (ref["score_s"] / ref["rows"])
            growth_cpu = (big["score_cpu_s"] / big["rows"]) / (ref["score_cpu_s"] / ref["rows"])
            print(
                f"{fmt}: cost per row, {big['rows']:,} vs {ref['rows']:,} rows: {growth:.2f}x"
                f" wall, {growth_cpu:.2f}x CPU"
            )
    if args.json:
        payload: dict[str, Any] = {FORMAT_KEYS[f]: r for f, r in by_format.items()}
        if not args.skip_junction:
            payload["junction"] = urban
        args.json.write_text(json.dumps(payload, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
