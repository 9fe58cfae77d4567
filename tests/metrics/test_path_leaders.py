"""Leaders along a lane and its successors; the local density estimate of eq. (7)."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics.arow import local_density
from socialrow.metrics.headway import lane_leaders, path_leaders


def test_one_lane_paths_equal_lane_leaders_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    for _ in range(300):
        n = int(rng.integers(0, 14))
        lane = rng.integers(-1, 3, n)
        s = np.round(rng.uniform(0.0, 40.0, n))  # rounded: ties happen
        length = rng.uniform(3.0, 6.0, n)
        expected = lane_leaders(lane, s, length)
        got = path_leaders(lane[:, None], np.zeros((n, 1)), lane, s, length)
        assert np.array_equal(expected[0], got[0])
        assert np.array_equal(expected[1], got[1])


def test_leader_on_the_next_lane_of_the_path_and_not_on_a_crossing_lane() -> None:
    # rows: 0 on lane 10 at s = 90 (lane 10 is 100 m long, lane 11 follows it), 1 on lane 11
    # at s = 5, 2 on crossing lane 12 at s = 1 (not on anybody's path)
    lanes = np.array([[10, 11], [11, -1], [12, -1]])
    offsets = np.array([[0.0, 100.0], [0.0, 0.0], [0.0, 0.0]])
    leader, gap = path_leaders(lanes, offsets, [10, 11, 12], [90.0, 5.0, 1.0], [4.0, 5.0, 4.0])
    assert leader.tolist() == [1, -1, -1]
    assert gap[0] == pytest.approx((100.0 + 5.0 - 2.5) - (90.0 + 2.0))
    assert np.isinf(gap[1:]).all()


def test_path_leaders_refuses_bad_shapes() -> None:
    with pytest.raises(ValueError, match="path_lanes"):
        path_leaders(np.zeros((2, 2), dtype=int), np.zeros((2, 3)), [0, 0], [0, 1], 4.0)


def test_local_density_by_hand() -> None:
    # radius 100 m -> a 0.2 km stretch; the third vehicle is alone
    rho = local_density([0.0, 60.0, 500.0], [0.0, 80.0, 0.0], 100.0)
    assert rho.tolist() == [10.0, 10.0, 5.0]
    with pytest.raises(ValueError, match="radius_m"):
        local_density([0.0], [0.0], 0.0)
