"""Same-lane leaders, THW and TTC on hand-computed gaps."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics import lane_leaders, time_headway, time_to_collision


def test_thw_and_ttc_on_a_known_gap() -> None:
    # Leader 30 m ahead centre to centre, both 5 m long: bumper gap 25 m.
    leader, gap = lane_leaders([0, 0], [0.0, 30.0], [5.0, 5.0])
    assert leader.tolist() == [1, -1]
    assert gap[0] == pytest.approx(25.0) and np.isinf(gap[1])
    assert time_headway(gap, np.array([12.5, 12.5]))[0] == pytest.approx(2.0)
    ttc = time_to_collision(gap, np.array([12.5, 7.5]), np.array([7.5, 0.0]))
    assert ttc[0] == pytest.approx(5.0)  # closing at 5 m/s
    assert np.isinf(ttc[1])  # no leader


def test_leaders_with_unsorted_rows_and_unknown_lanes() -> None:
    lane = [1, 0, 1, -1, 1, 0]
    s = [50.0, 10.0, 0.0, 20.0, 30.0, 40.0]
    length = [4.0, 4.0, 6.0, 4.0, 4.0, 4.0]
    leader, gap = lane_leaders(lane, s, length)
    # lane 1: row 2 (s 0) -> row 4 (s 30) -> row 0 (s 50); lane 0: row 1 -> row 5;
    # row 3 has no lane: no leader, and it leads nobody although s = 20 lies in between.
    assert leader.tolist() == [-1, 5, 4, -1, 0, -1]
    np.testing.assert_allclose(gap[[1, 2, 4]], [26.0, 25.0, 16.0])
    assert np.isinf(gap[[0, 3, 5]]).all()


def test_equal_positions_are_broken_by_row_order() -> None:
    leader, gap = lane_leaders([3, 3, 3], [10.0, 10.0, 2.0], [5.0, 5.0, 5.0])
    assert leader.tolist() == [1, -1, 0]
    assert gap[0] == pytest.approx(-5.0)  # overlapping footprints: negative gap


def test_thw_clamps_negative_gaps_and_needs_positive_speed() -> None:
    thw = time_headway(np.array([-1.0, 10.0, 10.0, np.inf]), np.array([10.0, 0.0, -2.0, 5.0]))
    assert thw[0] == 0.0
    assert np.isinf(thw[1:]).all()


def test_ttc_only_while_closing() -> None:
    ttc = time_to_collision(
        np.array([10.0, 10.0, -2.0, np.inf]),
        np.array([10.0, 10.0, 12.0, 20.0]),
        np.array([10.0, 12.0, 10.0, 0.0]),
    )
    assert np.isinf(ttc[0]) and np.isinf(ttc[1])  # equal speeds / opening
    assert ttc[2] == 0.0  # overlapping and closing
    assert np.isinf(ttc[3])


def test_validation() -> None:
    with pytest.raises(ValueError, match="integers"):
        lane_leaders([0.5, 1.0], [0.0, 1.0], 4.0)
    with pytest.raises(ValueError, match="length_m"):
        lane_leaders([0, 0], [0.0, 1.0], [4.0, 0.0])
    with pytest.raises(ValueError, match="one shape"):
        time_headway(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="NaN"):
        time_to_collision(np.array([np.nan]), np.array([1.0]), np.array([0.0]))


def test_unchecked_calls_give_the_checked_answers() -> None:
    """``check=False`` skips validation only: same leaders, gaps, THW and TTC."""
    from socialrow.metrics.headway import (
        lane_leaders,
        path_leaders,
        time_headway,
        time_to_collision,
    )

    rng = np.random.default_rng(0)
    lane = rng.integers(0, 3, 20).astype(np.int64)
    s = rng.uniform(0, 200, 20)
    length = np.full(20, 5.0)
    a, b = lane_leaders(lane, s, length), lane_leaders(lane, s, length, check=False)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    codes, offsets = lane[:, None], np.zeros((20, 1))
    c = path_leaders(codes, offsets, lane, s, length, check=False)
    assert np.array_equal(a[0], c[0]) and np.array_equal(a[1], c[1])
    v = rng.uniform(0, 20, 20)
    assert np.array_equal(time_headway(a[1], v), time_headway(a[1], v, check=False))
    lead_v = np.where(a[0] >= 0, v[np.maximum(a[0], 0)], 0.0)
    assert np.array_equal(
        time_to_collision(a[1], v, lead_v), time_to_collision(a[1], v, lead_v, check=False)
    )
