"""The readers' per-field buffers: many batches, a row estimate that falls short, the text
re-read of a member with a bad value, and text ids mixed with numeric ones give the same
recording as one batch read in full."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialrow.metrics.readers import TrajectoryError, read_trajectories
from socialrow.metrics.readers import columns as columns_mod
from socialrow.metrics.readers import sources as sources_mod

_FIELDS = ("vehicle_id", "frame", "t_s", "x_m", "y_m", "heading_rad", "speed_mps", "length_m")


def _write(path: Path, rows: int, ids: list[str] | None = None) -> None:
    lines = ["vehicle_id,frame,x_m,y_m,speed_mps,length_m,width_m"]
    for r in range(rows):
        v, f = r % 7, r // 7
        vid = ids[r] if ids is not None else str(v)
        lines.append(f"{vid},{f},{25.0 * f * 0.1 + 3 * v:.3f},{3.7 * (v % 3):.2f},25.0,4.5,1.8")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _same(a: object, b: object) -> None:
    for name in _FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize("estimate", [None, 1])
def test_small_blocks_and_short_estimate_read_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, estimate: int | None
) -> None:
    path = tmp_path / "t.csv"
    _write(path, 5000)
    whole = read_trajectories(path)
    monkeypatch.setattr(sources_mod, "_CSV_BLOCK_BYTES", 4096)
    if estimate is not None:
        monkeypatch.setattr(columns_mod, "_csv_rows_estimate", lambda member, rows: estimate)
    _same(read_trajectories(path), whole)


def test_text_ids_in_later_batches(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "t.csv"
    ids = [str(r % 7) if r < 4000 else f"car{r % 7}" for r in range(5000)]
    _write(path, 5000, ids)
    whole = read_trajectories(path)
    monkeypatch.setattr(sources_mod, "_CSV_BLOCK_BYTES", 4096)
    tr = read_trajectories(path)
    _same(tr, whole)
    assert tr.info.id_labels == whole.info.id_labels
    assert set(tr.info.id_labels.values()) >= {"car0", "0"}


def test_bad_value_in_a_later_batch_is_located(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "t.csv"
    _write(path, 5000)
    lines = path.read_text(encoding="utf-8").splitlines()
    lines[4001] = lines[4001].replace(",25.0,", ",fast,")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    monkeypatch.setattr(sources_mod, "_CSV_BLOCK_BYTES", 4096)
    with pytest.raises(TrajectoryError, match="4001"):
        read_trajectories(path)
