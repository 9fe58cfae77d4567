"""Yaw rate, lane changes and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics import count_lane_changes, finite_difference, wrap_angle, yaw_rate


def test_yaw_rate_unwraps_across_pi() -> None:
    rate = yaw_rate([np.pi - 0.05, -np.pi + 0.05, -np.pi + 0.15], 0.1)
    np.testing.assert_allclose(rate, [1.0, 1.0], atol=1e-9)


def test_wrap_angle_range() -> None:
    np.testing.assert_allclose(
        wrap_angle([3 * np.pi / 2, -3 * np.pi / 2, 0.1]), [-np.pi / 2, np.pi / 2, 0.1]
    )


def test_lane_changes_ignore_unknown_samples() -> None:
    assert count_lane_changes([0, 0, 1, 1, -1, 1, 2, -1, -1, 1]) == 3
    assert count_lane_changes([2, -1, 2]) == 0
    assert count_lane_changes([-1, -1]) == 0
    assert count_lane_changes([]) == 0


def test_finite_difference() -> None:
    np.testing.assert_allclose(finite_difference([0.0, 1.0, 3.0], 0.5), [2.0, 4.0])
    assert finite_difference([1.0], 0.1).shape == (0,)
    with pytest.raises(ValueError, match="dt_s"):
        finite_difference([0.0, 1.0], 0.0)
