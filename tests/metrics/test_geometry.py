"""Oriented rectangles and heading-aligned frames against hand-computed corners."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics import footprints, polygon_areas, rectangle_corners, to_frame


def test_axis_aligned_rectangle_corners_are_ccw_from_rear_right() -> None:
    corners = rectangle_corners([1.0], [2.0], [0.0], [4.0], [2.0])
    expected = [[-1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]]
    np.testing.assert_allclose(corners[0], expected)
    assert polygon_areas(corners)[0] == pytest.approx(8.0)  # positive: counter-clockwise


def test_rectangle_rotated_by_quarter_turn() -> None:
    # Heading +y: the length runs along y, the "right" side is +x.
    corners = rectangle_corners([0.0], [0.0], [np.pi / 2], [4.0], [2.0])
    expected = [[1.0, -2.0], [1.0, 2.0], [-1.0, 2.0], [-1.0, -2.0]]
    np.testing.assert_allclose(corners[0], expected, atol=1e-12)


def test_footprints_reject_non_positive_sizes_and_nan() -> None:
    with pytest.raises(ValueError, match="length"):
        footprints([0.0], [0.0], [0.0], [0.0], [2.0])
    with pytest.raises(ValueError, match="finite"):
        footprints([np.nan], [0.0], [0.0], [4.0], [2.0])
    with pytest.raises(ValueError, match="share one length"):
        footprints([0.0, 1.0], [0.0], [0.0], 4.0, 2.0)


def test_footprints_broadcast_scalar_sizes() -> None:
    fp = footprints([0.0, 10.0], [0.0, 0.0], [0.0, 0.0], 5.0, 2.0)
    assert fp.shape == (2, 4, 2)
    np.testing.assert_allclose(fp[1, 2], [12.5, 1.0])


def test_to_frame_first_axis_along_heading() -> None:
    # Frame at (1, 1) heading +y: world point (1, 3) is 2 m ahead, (0, 1) is 1 m to the left.
    pts = np.array([[1.0, 3.0], [0.0, 1.0]])
    local = to_frame(pts, np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([np.pi / 2] * 2))
    np.testing.assert_allclose(local, [[2.0, 0.0], [0.0, 1.0]], atol=1e-12)


def test_to_frame_accepts_point_sets_per_row() -> None:
    corners = rectangle_corners([5.0], [5.0], [0.7], [4.0], [2.0])
    local = to_frame(corners, np.array([[5.0, 5.0]]), np.array([0.7]))
    np.testing.assert_allclose(local[0], [[-2, -1], [2, -1], [2, 1], [-2, 1]], atol=1e-12)
