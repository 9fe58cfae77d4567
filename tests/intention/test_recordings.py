"""Intention windows from the real NGSIM US-101 lane changers (skipped without the data)."""

from __future__ import annotations

import io
import tarfile
from pathlib import Path

import numpy as np
import pytest

from socialrow.intention.dataset import DatasetError, WindowConfig, windows_from_frames
from socialrow.intention.recordings import (
    US101_LANE_EDGES_M,
    lanes_with_hysteresis,
    read_ngsim_us101,
)

SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
US101 = SHARED / "ngsim-us101" / "ngsim_data_part_370_vehicles.tar.gz"
needs_data = pytest.mark.skipif(not US101.exists(), reason="shared/data/ngsim-us101 is absent")


def test_lane_hysteresis_ignores_jitter_on_a_lane_line() -> None:
    edges = (0.0, 4.0, 8.0)
    x = np.array([2.0, 3.9, 4.1, 3.95, 4.2, 4.4, 5.0, 4.2, 3.8])
    lanes = lanes_with_hysteresis(x, edges, margin_m=0.3)
    assert lanes.tolist() == [0, 0, 0, 0, 0, 1, 1, 1, 1]


@needs_data
def test_real_lane_changers_give_all_three_classes() -> None:
    frames = read_ngsim_us101(US101, max_vehicles=40)
    assert len(np.unique(frames.episode)) == 40  # one split unit per vehicle
    assert frames.lane.min() >= 0 and frames.lane.max() <= len(US101_LANE_EDGES_M) - 2
    changed = [
        np.any(np.diff(frames.lane[frames.track == v]) != 0) for v in np.unique(frames.track)
    ]
    assert np.mean(changed) > 0.7  # lane changers (88 % of all 370 by our lane edges)
    speed = frames.speed
    assert 0 < np.median(speed) < 40  # metres per second, not feet
    w = windows_from_frames(frames, WindowConfig(stride_s=0.5))
    counts = w.class_counts()
    assert counts["left"] > 10 and counts["right"] > 10 and counts["keep"] > counts["left"]
    left = w.label == 0
    assert w.ego[left, -1, 1].mean() < w.ego[w.label == 2, -1, 1].mean()  # vy leans the right way


def test_bad_archives_are_named(tmp_path: Path) -> None:
    archive = tmp_path / "bad.tar.gz"
    with tarfile.open(archive, "w:gz") as tar:
        data = b"Vehicle_ID,Global_Time,local_x(m)\n1,100,2.0\n"
        info = tarfile.TarInfo("v/1.csv")
        info.size = len(data)
        tar.addfile(info, io.BytesIO(data))
    with pytest.raises(DatasetError, match=r"1\.csv.*local_y"):
        read_ngsim_us101(archive)
    with pytest.raises(DatasetError, match="no such"):
        read_ngsim_us101(tmp_path / "missing.tar.gz")
