"""PET: conflict zones of crossing lanes, zone gaps and the tracker, against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics.geometry import polygon_areas
from socialrow.metrics.pet import (
    PetTracker,
    crossing_time,
    crossing_zones,
    pet_of_tracks,
    zone_gaps,
)

T = np.round(np.arange(0.0, 4.0001, 0.1), 10)


def _straight(start: tuple[float, float], end: tuple[float, float]) -> np.ndarray:
    return np.array([start, end], dtype=np.float64)


def _right_angle(t: np.ndarray, y0_b: float = -20.0, v_b: float = 10.0):
    """A drives east along y = 0 from x = -10 at 10 m/s; B north along x = 0 from y0_b."""
    x = np.stack([-10.0 + 10.0 * t, np.zeros_like(t)], axis=1)
    y = np.stack([np.zeros_like(t), y0_b + v_b * t], axis=1)
    heading = np.tile([0.0, np.pi / 2], (t.shape[0], 1))
    return x, y, heading


def test_right_angle_zone_is_the_square_where_the_lane_bands_overlap() -> None:
    zones = crossing_zones([_straight((-50, 0), (50, 0)), _straight((0, -50), (0, 50))], [4.0, 4.0])
    assert zones.lanes.tolist() == [[0, 1]]
    np.testing.assert_allclose(zones.point, [[0.0, 0.0]], atol=1e-12)
    corners = {tuple(np.round(c, 9)) for c in zones.corners[0]}
    assert corners == {(2.0, 2.0), (-2.0, 2.0), (-2.0, -2.0), (2.0, -2.0)}
    assert polygon_areas(zones.corners)[0] == pytest.approx(16.0)  # counter-clockwise: > 0


def test_oblique_zone_is_a_parallelogram_of_area_wa_wb_over_sin_phi() -> None:
    phi = np.radians(45.0)
    b = _straight((-30 * np.cos(phi), -30 * np.sin(phi)), (30 * np.cos(phi), 30 * np.sin(phi)))
    zones = crossing_zones([_straight((-50, 0), (50, 0)), b], [3.0, 4.0])
    assert zones.lanes.shape == (1, 2)
    assert polygon_areas(zones.corners)[0] == pytest.approx(3.0 * 4.0 / np.sin(phi))


def test_connected_parallel_and_shallow_lanes_make_no_zone() -> None:
    lanes = [
        _straight((0, 0), (10, 0)),
        _straight((10, 0), (10, 10)),  # continues lane 0 (a turn): meets it at its end
        _straight((0, 4), (20, 4)),  # parallel to lane 0
        _straight((-5, -1), (15, 1)),  # crosses lane 0 at ~5.7°: a merge, not a crossing
    ]
    zones = crossing_zones(lanes, 4.0)
    pairs = {tuple(p) for p in zones.lanes.tolist()}
    assert (0, 1) not in pairs and (0, 2) not in pairs and (0, 3) not in pairs
    assert (1, 2) in pairs  # lane 1 really crosses lane 2 at (10, 4)


def test_zone_gaps_by_hand() -> None:
    zone = np.array([[[3.0, -1.0], [7.0, -1.0], [7.0, 1.0], [3.0, 1.0]]])
    entry, exit_ = zone_gaps([0.0, 10.0], [0.0, 0.0], [0.0, np.pi], [4.0, 4.0], zone)
    # heading 0: zone spans [3, 7] ahead -> front reaches it after 3 - 2, rear leaves after 7 + 2
    # heading pi from x = 10: the zone spans [3, 7] ahead along -x
    np.testing.assert_allclose(entry[:, 0], [1.0, 1.0])
    np.testing.assert_allclose(exit_[:, 0], [9.0, 9.0])


def test_zone_gaps_equal_the_numpy_expression_bit_for_bit() -> None:
    """The compiled pass keeps the expression's operations and their order: the same floats
    (what the per-step and batched PET layers compare exactly)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        n, z = int(rng.integers(0, 30)), int(rng.integers(0, 70))
        x, y = rng.uniform(-500, 500, n), rng.uniform(-500, 500, n)
        th, ln = rng.uniform(-7, 7, n), rng.uniform(1, 20, n)
        q = rng.uniform(-600, 600, (z, 4, 2))
        c, s = np.cos(th), np.sin(th)
        along = (q[None, :, :, 0] - x[:, None, None]) * c[:, None, None] + (
            q[None, :, :, 1] - y[:, None, None]
        ) * s[:, None, None]
        entry, exit_ = zone_gaps(x, y, th, ln, q)
        np.testing.assert_array_equal(entry, along.min(axis=2) - 0.5 * ln[:, None])
        np.testing.assert_array_equal(exit_, along.max(axis=2) + 0.5 * ln[:, None])


def test_crossing_time_interpolates() -> None:
    assert crossing_time(1.0, 3.0, 2.0, -1.0)[()] == pytest.approx(1.75)


def test_pet_of_a_right_angle_crossing_by_hand() -> None:
    x, y, heading = _right_angle(T)
    # A (length 4) leaves the 4 m square when its rear passes x = 2: centre at 4, t = 1.4 s.
    # B (length 4) enters when its front reaches y = -2: centre at -4, t = 1.6 s.
    pets = pet_of_tracks(T, x, y, heading, [4.0, 4.0], _square())
    assert pets.tolist() == pytest.approx([0.2], abs=1e-9)
    # B of length 5 at 5 m/s: front at y = -2 when its centre is at -4.5: t = 3.1 s -> PET 1.7 s
    x, y, heading = _right_angle(T, v_b=5.0)
    pets = pet_of_tracks(T, x, y, heading, [4.0, 5.0], _square())
    assert pets.tolist() == pytest.approx([1.7], abs=1e-9)


def test_pet_is_zero_while_both_are_inside_and_absent_beyond_the_horizon() -> None:
    x, y, heading = _right_angle(T, y0_b=-12.0)  # B's front at -2 when t = 0.6: A is inside
    assert pet_of_tracks(T, x, y, heading, [4.0, 4.0], _square()).tolist() == [0.0]
    t_long = np.round(np.arange(0.0, 14.0001, 0.1), 10)
    x, y, heading = _right_angle(t_long, y0_b=-120.0)  # enters at 11.6 s, 10.2 s after A left
    assert pet_of_tracks(t_long, x, y, heading, [4.0, 4.0], _square()).size == 0


def test_pet_is_invariant_under_a_rigid_motion() -> None:
    x, y, heading = _right_angle(T)
    rot, shift = 0.7, np.array([123.0, -45.0])
    c, s = np.cos(rot), np.sin(rot)
    xr, yr = c * x - s * y + shift[0], s * x + c * y + shift[1]
    sq = _square()
    zone = np.stack([c * sq[:, 0] - s * sq[:, 1], s * sq[:, 0] + c * sq[:, 1]], axis=1) + shift
    pets = pet_of_tracks(T, xr, yr, heading + rot, [4.0, 4.0], zone)
    assert pets.tolist() == pytest.approx([0.2], abs=1e-9)


def test_same_side_followers_give_no_pet() -> None:
    tracker = PetTracker(1)
    zone = _square()[None]
    for t in T:  # two vehicles on side 0, 8 m apart, both crossing the zone eastwards
        xs = np.array([-10.0 + 10.0 * t, -18.0 + 10.0 * t])
        entry, exit_ = zone_gaps(xs, [0.0, 0.0], [0.0, 0.0], 4.0, zone)
        tracker.update(float(t), [0, 1], entry, exit_, [[0], [0]])
    assert tracker.measurements == []
    assert tracker.min_pet(0) == np.inf and tracker.last_pet(0) is None


def _square() -> np.ndarray:
    return np.array([[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]])
