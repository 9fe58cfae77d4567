"""Intention datasets from real recordings: NGSIM US-101 (the lane changers' sample).

Of the recordings beside the checkout (``shared/data/``) only ``ngsim-us101`` is practical for
intention windows: 370 vehicles that change lanes, 10 Hz, one CSV per vehicle in a tar.gz
(``Vehicle_ID, Global_Time`` [ms], ``local_x`` lateral [m] from the left road edge, ``local_y``
longitudinal [m], ``v_Vel`` [m/s], ``v_Acc`` [m/s²]). ``ngsim-i80-pairs`` has lane ids but its
lane changers were removed (only *keep*), and the CommonRoad US-101 scenario holds a single lane
change in 10 s — neither makes a three-class dataset.

Conversion to :class:`~socialrow.intention.dataset.Frames` (road frame: ``s = local_y``,
``y = local_x``, + right, lane 0 = leftmost):

* **lanes** — the sample has no lane id; it is read off ``local_x`` with the lane edges
  :data:`US101_LANE_EDGES_M` (3.55 m lanes; the edges are the minima of the sample's lateral
  position histogram: 5 main lanes and the auxiliary lane), with a hysteresis of
  ``lane_hysteresis_m``: the lane id changes only once the vehicle is that far past an edge,
  so jitter on a lane line is not a lane change;
* **velocity** — ``vx = v_Vel``; ``vy`` is the causal finite difference of ``local_x`` over
  ``vy_window_s`` (no future data in a window's features); heading ``atan2(vy, vx)``;
  ``ax = v_Acc``;
* **time** — rows are aligned on ``Global_Time`` (``Frame_ID`` restarts each period); step =
  ``Global_Time / 100 ms``, so vehicles recorded at the same instant are neighbours;
* **split unit** — each *vehicle* is an episode: with only three recording periods, splitting by
  period would leave no test set worth the name; a vehicle's windows (which overlap) are never on
  both sides.

Only ≈ 22 of these vehicles are on the road at a time (over ~640 m and 6 lanes), so most
neighbour regions are empty: the recorded dataset tests the ego-motion part of the models.
"""

from __future__ import annotations

import io
import itertools
import tarfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from socialrow.intention.dataset import (
    DatasetError,
    Frames,
    IntentionDataset,
    ProgressCallback,
    WindowConfig,
    config_to_dict,
    dataset_from_frames,
    layout_metadata,
)
from socialrow.intention.features import FeatureConfig

US101_LANE_EDGES_M: tuple[float, ...] = tuple(round(0.3 + 3.55 * k, 3) for k in range(7))
"""Lateral edges of US-101's lanes 0…5 in ``local_x`` [m] (lane k between edges k and k+1)."""
US101_COLUMNS = ("Vehicle_ID", "Global_Time", "local_x(m)", "local_y(m)", "v_Vel(m)", "v_Acc(m)")


def _members(path: Path) -> Iterator[tuple[str, bytes]]:
    if path.is_dir():
        for p in sorted(path.rglob("*.csv")):
            yield str(p), p.read_bytes()
        return
    try:
        with tarfile.open(path) as tar:
            for member in sorted(tar.getmembers(), key=lambda m: m.name):
                if member.isfile() and member.name.endswith(".csv"):
                    fh = tar.extractfile(member)
                    if fh is not None:
                        yield f"{path}:{member.name}", fh.read()
    except tarfile.TarError as exc:
        raise DatasetError(f"{path}: not a tar archive of CSV files ({exc})") from exc


def _read_member(name: str, data: bytes) -> dict[str, np.ndarray]:
    try:
        table = pacsv.read_csv(
            io.BytesIO(data),
            convert_options=pacsv.ConvertOptions(include_columns=list(US101_COLUMNS)),
        )
    except (pa.ArrowInvalid, pa.ArrowKeyError) as exc:
        missing = [
            c for c in US101_COLUMNS if c not in data.split(b"\n", 1)[0].decode(errors="replace")
        ]
        reason = f"missing column(s) {', '.join(missing)}" if missing else str(exc)
        raise DatasetError(f"{name}: {reason}") from exc
    cols = {
        c: table.column(c).to_numpy(zero_copy_only=False).astype(np.float64) for c in US101_COLUMNS
    }
    for c, values in cols.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise DatasetError(f"{name}: column {c} is not finite at data row {bad[0] + 1}")
    return cols


def lanes_with_hysteresis(
    lateral_m: np.ndarray, edges: tuple[float, ...], margin_m: float
) -> np.ndarray:
    """Lane ids of one track from its lateral positions, changing only ``margin_m`` past an edge.

    Args:
        lateral_m: (n,) lateral positions, + right [m].
        edges: ascending lane edges (lane k between ``edges[k]`` and ``edges[k+1]``) [m].
        margin_m: hysteresis [m].

    Returns:
        (n,) lane ids in ``[0, len(edges) − 2]``.
    """
    e = np.asarray(edges, dtype=np.float64)
    raw = np.clip(np.searchsorted(e, lateral_m, side="right") - 1, 0, len(e) - 2)
    out = np.empty(len(lateral_m), np.int64)
    if len(out) == 0:
        return out
    current = int(raw[0])
    for k, (x, r) in enumerate(zip(lateral_m, raw, strict=True)):
        if r != current and (x < e[current] - margin_m or x > e[current + 1] + margin_m):
            current = int(r)
        out[k] = current
    return out


def read_ngsim_us101(
    path: str | Path,
    *,
    lane_hysteresis_m: float = 0.3,
    vy_window_s: float = 0.5,
    max_vehicles: int | None = None,
    progress: ProgressCallback | None = None,
) -> Frames:
    """Frames of the NGSIM US-101 sample (tar.gz or folder of per-vehicle CSVs; module docstring).

    Rows of a vehicle are sorted by time (a documented repair); a duplicate time raises.
    ``max_vehicles`` reads only the first files in name order (quick looks, tests).

    Raises:
        DatasetError: unreadable archive, missing columns, non-finite values, duplicate times.
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"{path}: no such file or folder")
    dt_ms = 100.0
    lag = max(1, round(vy_window_s / 0.1))
    parts: list[Frames] = []
    members = list(itertools.islice(_members(path), max_vehicles))
    if not members:
        raise DatasetError(f"{path}: no CSV files inside")
    t0 = None
    tables = []
    for name, data in members:
        cols = _read_member(name, data)
        tables.append((name, cols))
        first = float(cols["Global_Time"].min()) if len(cols["Global_Time"]) else np.inf
        t0 = first if t0 is None else min(t0, first)
    for k, (name, cols) in enumerate(tables):
        order = np.argsort(cols["Global_Time"], kind="stable")
        time_ms = cols["Global_Time"][order]
        if len(time_ms) == 0:
            continue
        dup = np.flatnonzero(np.diff(time_ms) == 0)
        if dup.size:
            raise DatasetError(f"{name}: duplicate Global_Time {time_ms[dup[0]]:.0f} ms")
        vids = np.unique(cols["Vehicle_ID"])
        if len(vids) != 1:
            raise DatasetError(f"{name}: expected one Vehicle_ID per file, got {len(vids)}")
        vid = int(vids[0])
        x = cols["local_x(m)"][order]
        step = np.round((time_ms - t0) / dt_ms).astype(np.int64)
        lane = lanes_with_hysteresis(x, US101_LANE_EDGES_M, lane_hysteresis_m)
        idx = np.arange(len(x))
        back = np.maximum(idx - lag, 0)
        span = np.maximum((step - step[back]) * 0.1, 0.1)
        vy = np.where(idx > 0, (x - x[back]) / span, 0.0)
        vx = cols["v_Vel(m)"][order]
        centres = (np.asarray(US101_LANE_EDGES_M[:-1]) + np.asarray(US101_LANE_EDGES_M[1:])) / 2
        n = len(x)
        parts.append(
            Frames(
                scene=np.zeros(n, np.int64),
                episode=np.full(n, vid, np.int64),
                step=step,
                track=np.full(n, vid, np.int64),
                s=cols["local_y(m)"][order],
                y=x,
                vx=vx,
                vy=vy,
                heading=np.arctan2(vy, np.maximum(vx, 0.1)),
                speed=np.hypot(vx, vy),
                ax=cols["v_Acc(m)"][order],
                lane=lane,
                lateral_offset=x - centres[lane],
                lanes_count=np.full(n, len(US101_LANE_EDGES_M) - 1, np.int64),
                target=np.ones(n, bool),
                density_veh_km=np.full(n, np.nan),
            )
        )
        if progress is not None:
            progress("vehicles", k + 1, len(tables))
    return Frames.concatenate(parts)


def build_recorded_dataset(
    path: str | Path,
    *,
    windows: WindowConfig | None = None,
    features: FeatureConfig | None = None,
    seed: int = 0,
    test_fraction: float = 0.2,
    balanced: bool = True,
    lane_hysteresis_m: float = 0.3,
    max_vehicles: int | None = None,
    progress: ProgressCallback | None = None,
) -> IntentionDataset:
    """An intention dataset from the NGSIM US-101 sample, split 8:2 by vehicle and balanced."""
    wcfg, fcfg = windows or WindowConfig(), features or FeatureConfig()
    frames = read_ngsim_us101(
        path, lane_hysteresis_m=lane_hysteresis_m, max_vehicles=max_vehicles, progress=progress
    )
    meta = {
        "source": "ngsim-us101",
        "source_file": Path(path).name,
        "config": {
            "windows": config_to_dict(wcfg),
            "features": config_to_dict(fcfg),
            "seed": seed,
            "test_fraction": test_fraction,
            "balance": balanced,
            "lane_hysteresis_m": lane_hysteresis_m,
            "lane_edges_m": list(US101_LANE_EDGES_M),
            "max_vehicles": max_vehicles,
        },
        "layout": layout_metadata(wcfg, fcfg),
        "vehicle_steps": len(frames),
    }
    return dataset_from_frames(
        frames,
        wcfg,
        fcfg,
        seed=seed,
        test_fraction=test_fraction,
        balanced=balanced,
        metadata=meta,
        progress=progress,
    )
