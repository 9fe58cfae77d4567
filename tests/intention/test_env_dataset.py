"""Datasets recorded from socialrow's highway env."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from socialrow.intention.dataset import (
    DatasetConfig,
    Frames,
    WindowConfig,
    build_dataset,
    dataset_from_frames,
    make_dataset,
    record_env,
    windows_from_frames,
)
from socialrow.intention.features import FeatureConfig

SHORT = DatasetConfig(
    total_s=12, episode_s=12, densities=("medium",), windows=WindowConfig(stride_s=0.5)
)


@pytest.fixture(scope="module")
def frames() -> Frames:
    return record_env(SHORT)


def test_tracks_are_cut_at_teleports(frames: Frames) -> None:
    n_vehicles = int((frames.step == 0).sum())
    assert n_vehicles == 40  # 100 veh/km on the 400 m stretch
    tracks = np.unique(frames.track)
    assert len(tracks) > n_vehicles  # some vehicles were recycled and got a new track
    for track in tracks:
        rows = np.flatnonzero(frames.track == track)
        assert (np.diff(frames.step[rows]) == 1).all()
        jumps = np.hypot(np.diff(frames.s[rows]), np.diff(frames.y[rows]))
        assert jumps.max(initial=0.0) <= 10.0
    # the one agent is never a target (the env removes it from the road when its episode ends)
    assert (~frames.target).sum() in (frames.step.max(), frames.step.max() + 1)
    assert set(np.unique(frames.lane)) <= {0, 1, 2, 3}


def test_recording_is_deterministic(frames: Frames) -> None:
    again = record_env(SHORT)
    for f in dataclasses.fields(Frames):
        np.testing.assert_array_equal(getattr(again, f.name), getattr(frames, f.name), f.name)


def test_build_dataset_over_densities() -> None:
    cfg = DatasetConfig(
        total_s=12,
        episode_s=4,
        densities=("low", "medium", "high"),
        windows=WindowConfig(lookback_s=1.0, horizon_s=1.0, stride_s=0.5),
    )
    ds = build_dataset(cfg)
    assert not set(ds.train.episode.tolist()) & set(ds.test.episode.tolist())
    assert len(np.unique(np.r_[ds.train.episode, ds.test.episode])) <= 3
    assert ds.metadata["config"]["densities"] == ["low", "medium", "high"]
    assert ds.metadata["layout"]["lookback_steps"] == 10
    assert ds.metadata["simulated_s"] == pytest.approx(12.3, abs=0.5)
    train_counts = np.bincount(ds.train.label, minlength=3)
    present = train_counts[train_counts > 0]
    assert (present == present[0]).all()  # balanced
    assert set(np.unique(ds.train.density_veh_km)) <= {60.0, 100.0, 150.0}


def test_index_path_equals_materialising_everything(frames: Frames) -> None:
    """Balancing on the light index keeps exactly the windows the direct path keeps."""
    cfg = WindowConfig(lookback_s=1.0, horizon_s=1.0, stride_s=0.2)
    frames = dataclasses.replace(frames, episode=frames.track % 5)  # 5 split units
    direct = make_dataset(windows_from_frames(frames, cfg), seed=3)
    light = dataset_from_frames(frames, cfg, FeatureConfig(), seed=3)
    for split in ("train", "test"):
        a, b = getattr(direct, split), getattr(light, split)
        assert len(a) > 0
        for name in ("regions", "ego", "label", "episode", "track", "end_step"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), name)
    assert direct.metadata == light.metadata


def test_vectorized_recording_equals_the_highway_env_engine() -> None:
    """Episodes of several densities batched on vector_env record the very rows one
    parallel_env episode after the other records (same tracks, positions, lanes, targets)."""
    base = dict(
        total_s=24, episode_s=4, densities=("low", "high", 120.0),
        windows=WindowConfig(lookback_s=1.0, horizon_s=1.0, stride_s=0.5), seed=3,
    )  # fmt: skip
    fast = record_env(DatasetConfig(**base, engine="vectorized"))  # type: ignore[arg-type]
    stock = record_env(DatasetConfig(**base, engine="highway-env"))  # type: ignore[arg-type]
    assert len(np.unique(fast.episode)) == 6 and len(fast) == len(stock)
    for f in dataclasses.fields(Frames):
        np.testing.assert_allclose(
            getattr(fast, f.name), getattr(stock, f.name), rtol=0, atol=1e-9, err_msg=f.name
        )
    with pytest.raises(ValueError, match="engine must be"):
        DatasetConfig(engine="sumo")


@pytest.mark.parametrize("scenario", ["merge", "roundabout"])
def test_vectorized_recording_of_a_network_scenario_equals_the_highway_env_engine(
    scenario: str,
) -> None:
    """On a network scenario the vectorized engine records the very rows of the highway-env
    engine (vehicles entering and leaving, tracks followed by metrics id)."""
    base = dict(
        scenario=scenario, total_s=12, episode_s=6, densities=("medium", "60-150"),
        windows=WindowConfig(lookback_s=1.0, horizon_s=1.0, stride_s=0.5), seed=5,
    )  # fmt: skip
    fast = record_env(DatasetConfig(**base, engine="vectorized"))  # type: ignore[arg-type]
    stock = record_env(DatasetConfig(**base, engine="highway-env"))  # type: ignore[arg-type]
    assert len(np.unique(fast.episode)) == 2 and len(fast) == len(stock) > 0
    for f in dataclasses.fields(Frames):
        np.testing.assert_allclose(
            getattr(fast, f.name), getattr(stock, f.name), rtol=0, atol=1e-9, err_msg=f.name
        )
