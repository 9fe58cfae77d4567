"""Windows, labels, tracks, the episode split, balancing and the Parquet file."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import synthetic_windows

from socialrow.intention.dataset import (
    METADATA_KEY,
    DatasetConfig,
    DatasetError,
    Frames,
    IntentionDataset,
    WindowConfig,
    _EpisodeRecorder,
    balance,
    label_window,
    make_dataset,
    split_by_episode,
    windows_from_frames,
)
from socialrow.intention.features import KEEP, LEFT, RIGHT


def test_label_window_by_hand() -> None:
    lanes = np.array([1, 1, 1, 1, 0, 0, 0, 0, 1, 2])
    assert label_window(lanes, end=0, horizon_steps=2) == KEEP  # steps 1, 2 still lane 1
    assert label_window(lanes, end=1, horizon_steps=2) == KEEP  # step 4 is not yet in sight
    assert label_window(lanes, end=2, horizon_steps=2) == LEFT  # steps 3, 4: lane 1 → 0
    assert label_window(lanes, end=4, horizon_steps=2) == KEEP  # already in lane 0
    assert label_window(lanes, end=6, horizon_steps=2) == RIGHT  # first change decides
    assert label_window(lanes, end=8, horizon_steps=2) is None  # horizon past the end
    assert label_window(np.array([1, 1, -1, 1]), end=0, horizon_steps=2) is None


def _frames(tracks: dict[int, tuple[np.ndarray, np.ndarray, bool]]) -> Frames:
    """Frames of one scene from {track: (steps, lanes, is_target)}, 20 m/s along the road."""
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("track", "step", "lane", "target")}
    for track, (steps, lanes, target) in tracks.items():
        cols["track"].append(np.full(len(steps), track))
        cols["step"].append(steps)
        cols["lane"].append(lanes)
        cols["target"].append(np.full(len(steps), target))
    track, step, lane = (np.concatenate(cols[k]) for k in ("track", "step", "lane"))
    n = len(track)
    s = step * 2.0 + track * 30.0
    return Frames(
        scene=np.zeros(n, np.int64),
        episode=np.zeros(n, np.int64),
        step=step,
        track=track,
        s=s,
        y=lane * 4.0,
        vx=np.full(n, 20.0),
        vy=np.zeros(n),
        heading=np.zeros(n),
        speed=np.full(n, 20.0),
        ax=np.zeros(n),
        lane=lane,
        lateral_offset=np.zeros(n),
        lanes_count=np.full(n, 3),
        target=np.concatenate(cols["target"]),
        density_veh_km=np.full(n, 100.0),
    )


def test_windows_of_a_hand_made_lane_change() -> None:
    steps = np.arange(100)
    changer = np.where(steps < 60, 1, 0)  # left lane change at step 60
    gap_steps = np.r_[0:40, 50:100]
    frames = _frames(
        {
            0: (steps, changer, True),
            1: (steps, np.ones(100, np.int64), False),  # neighbour only
            2: (gap_steps, np.full(len(gap_steps), 2), True),  # a gap in its recording
        }
    )
    cfg = WindowConfig(lookback_s=1.0, horizon_s=2.0, stride_s=0.5)
    w = windows_from_frames(frames, cfg)
    assert w.lookback_steps == 10
    assert set(w.track.tolist()) == {0, 2}  # the non-target vehicle gives no window
    ends = w.end_step[w.track == 0]
    assert ends.tolist() == list(range(9, 80, 5))
    expected = [LEFT if 40 <= e < 60 else KEEP for e in ends]
    assert w.label[w.track == 0].tolist() == expected
    assert (w.label[w.track == 0] == LEFT).sum() == 4
    # the neighbour (track 1, 30 m ahead in lane 1) is in the changer's own-ahead region
    first = np.flatnonzero(w.track == 0)[0]
    assert w.regions[first, :, 5, 0].all() and w.regions[first, 0, 5, 1] == pytest.approx(30.0)
    # no window of track 2 spans its gap (steps 40–49) or its label horizon
    for end in w.end_step[w.track == 2]:
        window = set(range(end - 9, end + 21))
        assert not window & set(range(40, 50)), end
    assert (w.label[w.track == 2] == KEEP).all()


@dataclass
class _Vehicle:
    position: np.ndarray
    heading: float = 0.0
    speed: float = 20.0
    lane_index: tuple = ("0", "1", 1)


def test_recorder_cuts_tracks_at_teleports() -> None:
    recorder = _EpisodeRecorder(
        episode=3,
        dt_s=0.1,
        lane_width_m=4.0,
        lanes_count=3,
        teleport_m=10.0,
        density_veh_km=100.0,
        agent_type=type(None),
    )
    car, other = _Vehicle(np.array([0.0, 4.0])), _Vehicle(np.array([50.0, 4.0]))
    for k in range(30):
        car.position = np.array([2.0 * k if k < 15 else 2.0 * k - 400.0, 4.0 + 0.05 * k])
        other.position = np.array([50.0 + 2.0 * k, 4.0])
        recorder.record([car, other])
    frames = recorder.frames()
    car_tracks = frames.track[::2]
    assert len(set(car_tracks[:15])) == 1 and len(set(car_tracks[15:])) == 1
    assert car_tracks[0] != car_tracks[15]  # the jump of 372 m starts a new track
    assert len(set(frames.track[1::2])) == 1
    # velocities are position differences; the first row of a track falls back to the speed
    vy = frames.vy[::2]
    assert vy[1] == pytest.approx(0.5) and vy[0] == pytest.approx(0.0)
    assert frames.vx[::2][15] == pytest.approx(20.0)  # fresh after the teleport, not -3720
    assert (frames.episode == 3).all()


def test_split_keeps_episodes_apart_and_balance_equalises() -> None:
    w = synthetic_windows(200, episodes=20, seed=3)
    w = w.subset(np.flatnonzero((w.label != 2) | (np.arange(len(w)) % 3 == 0)))  # rare right
    train, test = split_by_episode(w, 0.2, np.random.default_rng(0))
    assert not set(train.episode.tolist()) & set(test.episode.tolist())
    assert len(set(test.episode.tolist())) == 4
    assert len(train) + len(test) == len(w)
    b = balance(train, np.random.default_rng(1))
    counts = np.bincount(b.label, minlength=3)
    assert counts[0] == counts[1] == counts[2] == np.bincount(train.label).min()
    again = balance(train, np.random.default_rng(1))
    np.testing.assert_array_equal(b.track, again.track)  # seeded


def test_dataset_has_no_leakage_and_round_trips(tmp_path) -> None:
    w = synthetic_windows(60, episodes=10, seed=4)
    ds = make_dataset(
        w,
        seed=0,
        metadata={
            "source": "test",
            "layout": {"lookback_steps": w.lookback_steps, "dt_s": 0.1},
            "config": {"seed": 0},
        },
    )
    assert not set(ds.train.episode.tolist()) & set(ds.test.episode.tolist())
    path = ds.save(tmp_path / "d.parquet")
    meta = json.loads(pq.read_schema(path).metadata[METADATA_KEY])
    assert meta["source"] == "test" and meta["counts"]["test"] == ds.test.class_counts()
    back = IntentionDataset.load(path)
    for name in ("regions", "ego", "label", "episode", "track", "end_step"):
        np.testing.assert_array_equal(getattr(back.train, name), getattr(ds.train, name))
        np.testing.assert_array_equal(getattr(back.test, name), getattr(ds.test, name))
    cropped = back.crop(5)
    assert cropped.lookback_steps == 5
    np.testing.assert_array_equal(cropped.train.ego, ds.train.ego[:, -5:])


def test_load_rejects_what_is_not_a_dataset(tmp_path) -> None:
    with pytest.raises(DatasetError, match="no such"):
        IntentionDataset.load(tmp_path / "missing.parquet")
    bad = tmp_path / "bad.parquet"
    bad.write_text("not parquet")
    with pytest.raises(DatasetError, match="not a readable Parquet"):
        IntentionDataset.load(bad)
    import pyarrow as pa

    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"a": [1]}), plain)
    with pytest.raises(DatasetError, match="not an intention dataset"):
        IntentionDataset.load(plain)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="multiple of dt_s"):
        WindowConfig(lookback_s=0.25)
    with pytest.raises(TypeError, match="unknown dataset option"):
        DatasetConfig.build(total_seconds=10)
    cfg = DatasetConfig.build(total_s=300, lookback_s=2.0, range_m=50.0, densities=["low"])
    assert cfg.windows.lookback_steps == 20 and cfg.features.range_m == 50.0
    assert cfg.episodes == 3
