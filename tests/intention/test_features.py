"""The 3 × 3 region layout on hand-placed scenes."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.intention.features import (
    EGO_DIM,
    EGO_FEATURES,
    EGO_REGION,
    FEATURE_DIM,
    N_REGIONS,
    REGIONS,
    FeatureConfig,
    motion_from_states,
    region_vectors,
    step_features,
)


def scene(s, lane, vx=None, lanes_count=3):
    s = np.asarray(s, float)
    lane = np.asarray(lane)
    n = len(s)
    y = lane * 4.0
    vx = np.full(n, 20.0) if vx is None else np.asarray(vx, float)
    zeros = np.zeros(n)
    return step_features(s, y, vx, zeros, zeros, vx, zeros, lane, zeros, lanes_count)


def region(name: str) -> int:
    return REGIONS.index(name)


def test_neighbours_land_in_their_regions_nearest_first() -> None:
    # target 0 in lane 1 at s=100; others placed around it
    regions, ego = scene(
        s=[100, 130, 110, 90, 102, 160, 250],
        lane=[1, 1, 1, 0, 2, 2, 1],
        vx=[20, 18, 15, 25, 20, 20, 20],
    )
    r = regions[0]
    assert r[region("own_ahead"), 0] == 1 and r[region("own_ahead"), 1] == pytest.approx(10.0)
    assert r[region("own_ahead"), 3] == pytest.approx(-5.0)  # the nearer of 110 and 130
    assert r[region("left_behind"), :3].tolist() == pytest.approx([1, -10.0, -4.0])
    assert r[region("left_behind"), 3] == pytest.approx(5.0)
    assert r[region("right_alongside"), :3].tolist() == pytest.approx([1, 2.0, 4.0])
    assert r[region("right_ahead"), :2].tolist() == pytest.approx([1, 60.0])  # at the reach
    for name in ("left_alongside", "left_ahead", "own_behind", "right_behind"):
        assert not r[region(name)].any(), name  # absent: all zeros
    assert r[EGO_REGION].tolist() == [1, 0, 0, 0, 0]  # the target itself
    assert regions.shape == (7, N_REGIONS, 5) and ego.shape == (7, EGO_DIM)
    # vehicle 6 is 150 m ahead: out of range for everyone, it sees nobody
    assert regions[6, :, 0].sum() == 1


def test_lane_flags_and_occupancy() -> None:
    regions, ego = scene(s=[0, 20, 0], lane=[0, 1, 2], lanes_count=3)
    names = list(EGO_FEATURES)
    left, right = names.index("left_lane"), names.index("right_lane")
    assert ego[:, left].tolist() == [0, 1, 1]
    assert ego[:, right].tolist() == [1, 1, 0]
    occ = names.index("occupied_right_ahead")
    assert ego[0, occ] == 1 and ego[1, occ] == 0
    neighbours = [r for r in range(N_REGIONS) if r != EGO_REGION]
    np.testing.assert_array_equal(ego[:, 7:], regions[:, neighbours, 0])


def test_unknown_lane_sees_and_is_seen_by_nobody() -> None:
    regions, _ = scene(s=[0, 10, 20], lane=[1, -1, 1])
    assert regions[1, :, 0].sum() == 1  # only itself
    assert regions[0, region("own_ahead"), 1] == pytest.approx(20.0)  # skips the unknown one


def test_region_vectors_repeat_the_ego_block() -> None:
    rng = np.random.default_rng(0)
    regions = rng.normal(size=(2, 3, N_REGIONS, 5)).astype(np.float32)
    ego = rng.normal(size=(2, 3, EGO_DIM)).astype(np.float32)
    x = region_vectors(regions, ego)
    assert x.shape == (2, 3, N_REGIONS, FEATURE_DIM)
    np.testing.assert_array_equal(x[:, :, 4, 5:], ego)
    np.testing.assert_array_equal(x[:, :, 7, :5], regions[:, :, 7])


def test_motion_uses_the_position_difference() -> None:
    vx, vy, ax = motion_from_states(
        s=np.array([10.0, 5.0]),
        y=np.array([4.5, 0.0]),
        heading=np.array([0.0, 0.1]),
        speed=np.array([10.0, 10.0]),
        previous=np.array([[9.0, 4.0, 9.0], [0, 0, 0]]),
        fresh=np.array([False, True]),
        dt_s=0.1,
    )
    assert vx.tolist() == pytest.approx([10.0, 10 * np.cos(0.1)])
    assert vy.tolist() == pytest.approx([5.0, 10 * np.sin(0.1)])
    assert ax.tolist() == pytest.approx([10.0, 0.0])


def test_feature_config_validates() -> None:
    with pytest.raises(ValueError, match="alongside_m"):
        FeatureConfig(alongside_m=80.0, range_m=60.0)
