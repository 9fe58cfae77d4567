"""A_ROW length (eq. 7) and both box forms (eq. 5–6 and the oriented box)."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics import ArowConfig, arow_boxes, arow_length


def test_length_hand_computed() -> None:
    # v = 10 m/s, a_max = 5, rho = 100 veh/km, k = 0.01: 100 / 10 / (1 + 1) = 5 m.
    assert arow_length(10.0, 100.0, 5.0, 0.01) == pytest.approx(5.0)


def test_length_vectorized_uses_abs_speed_and_per_vehicle_density() -> None:
    out = arow_length(np.array([10.0, -10.0, 0.0]), np.array([0.0, 100.0, 50.0]), 5.0, 0.01)
    np.testing.assert_allclose(out, [10.0, 5.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"a_max_mps2": 0.0}, "a_max_mps2"),
        ({"k_rho_km": -0.1}, "k_rho_km"),
        ({"form": "round"}, "form"),
        ({"min_length_m": -1.0}, "min_length_m"),
    ],
)
def test_config_validates(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ArowConfig(**kwargs)  # type: ignore[arg-type]


def test_length_rejects_negative_density() -> None:
    with pytest.raises(ValueError, match="density"):
        arow_length(10.0, -1.0, 5.0, 0.01)


def test_oriented_box_starts_at_front_bumper_heading_north() -> None:
    # Centre (0, 0), heading +y, length 4, width 2, L = 5: box x in [-1, 1], y in [2, 7].
    boxes = arow_boxes([0.0], [0.0], [np.pi / 2], [10.0], [4.0], [2.0], 100.0, ArowConfig())
    expected = [[1.0, 2.0], [1.0, 7.0], [-1.0, 7.0], [-1.0, 2.0]]
    np.testing.assert_allclose(boxes.corners[0], expected, atol=1e-12)
    np.testing.assert_allclose(boxes.origin[0], [0.0, 2.0], atol=1e-12)
    assert boxes.length_m[0] == pytest.approx(5.0)
    assert boxes.width_m[0] == pytest.approx(2.0)
    assert boxes.axis_heading[0] == pytest.approx(np.pi / 2)


def test_axis_aligned_box_paper_exact() -> None:
    # eq. (5-6): x in [x, x + L cos(theta)], |Y - y| <= w/2, from the centre (3, 1).
    cfg = ArowConfig(form="axis_aligned")
    boxes = arow_boxes([3.0], [1.0], [np.pi / 3], [10.0], [4.0], [2.0], 100.0, cfg)
    # L = 5, L cos(pi/3) = 2.5: X in [3, 5.5], Y in [0, 2].
    xs, ys = boxes.corners[0, :, 0], boxes.corners[0, :, 1]
    assert (xs.min(), xs.max()) == pytest.approx((3.0, 5.5))
    assert (ys.min(), ys.max()) == pytest.approx((0.0, 2.0))
    assert boxes.axis_heading[0] == 0.0
    assert boxes.length_m[0] == pytest.approx(2.5)
    assert boxes.stopping_length_m[0] == pytest.approx(5.0)


def test_axis_aligned_box_backwards_when_cos_negative() -> None:
    cfg = ArowConfig(form="axis_aligned")
    boxes = arow_boxes([0.0], [0.0], [2 * np.pi / 3], [10.0], [4.0], [2.0], 100.0, cfg)
    xs = boxes.corners[0, :, 0]
    assert (xs.min(), xs.max()) == pytest.approx((-2.5, 0.0))
    assert boxes.axis_heading[0] == pytest.approx(np.pi)


def test_axis_aligned_box_is_degenerate_heading_along_y() -> None:
    # Not rotation invariant: a vehicle heading along y has a zero-length box.
    cfg = ArowConfig(form="axis_aligned")
    boxes = arow_boxes([0.0], [0.0], [np.pi / 2], [10.0], [4.0], [2.0], 100.0, cfg)
    assert boxes.length_m[0] == pytest.approx(0.0, abs=1e-12)


def test_standstill_box_is_degenerate_unless_floored() -> None:
    zero = arow_boxes([0.0], [0.0], [0.0], [0.0], [4.0], [2.0], 0.0)
    assert zero.length_m[0] == 0.0
    floored = arow_boxes(
        [0.0], [0.0], [0.0], [0.0], [4.0], [2.0], 0.0, ArowConfig(min_length_m=1.5)
    )
    assert floored.length_m[0] == pytest.approx(1.5)
    assert floored.corners[0, :, 0].max() == pytest.approx(3.5)  # bumper at 2 + 1.5


def test_boxes_validate_shapes() -> None:
    with pytest.raises(ValueError, match="density_veh_km"):
        arow_boxes([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], 4.0, 2.0, [1.0, 2.0, 3.0])
