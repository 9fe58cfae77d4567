"""Intersection area, SAT depth and the broad phase against hand-computed and shapely values."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from socialrow.metrics import (
    candidate_pairs,
    penetration_depth,
    polygon_overlap_area,
    rectangle_corners,
)

UNIT = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _squares(*offsets: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    a = np.repeat(UNIT[None], len(offsets), axis=0)
    b = a + np.array(offsets)[:, None, :]
    return a, b


def test_unit_squares_offset() -> None:
    a, b = _squares((0.5, 0.0), (0.5, 0.5), (1.0, 0.0), (2.0, 2.0), (0.0, 0.0))
    np.testing.assert_allclose(polygon_overlap_area(a, b), [0.5, 0.25, 0.0, 0.0, 1.0], atol=1e-12)


def test_square_and_its_45_degree_rotation_make_an_octagon() -> None:
    a = rectangle_corners([0.5], [0.5], [0.0], [1.0], [1.0])
    b = rectangle_corners([0.5], [0.5], [np.pi / 4], [1.0], [1.0])
    assert polygon_overlap_area(a, b)[0] == pytest.approx(2 * (np.sqrt(2) - 1), rel=1e-12)


def test_area_ignores_orientation_and_large_coordinates() -> None:
    a, b = _squares((0.5, 0.0))
    shift = np.array([512_345.0, 5_412_345.0])  # UTM-sized coordinates
    area = polygon_overlap_area((a + shift)[:, ::-1], b + shift)  # a clockwise
    assert area[0] == pytest.approx(0.5, abs=1e-6)


def test_sat_depth_hand_computed() -> None:
    a, b = _squares((0.5, 0.0), (0.3, 0.6), (1.0, 0.0), (1.5, 0.0))
    np.testing.assert_allclose(penetration_depth(a, b), [0.5, 0.4, 0.0, 0.0], atol=1e-12)


def test_sat_depth_of_rotated_square() -> None:
    # A diamond (unit square rotated 45 deg) centred 1 m right of a unit square's centre:
    # along x the diamond reaches back to 1 - sqrt(2)/2, so the overlap along x is
    # 0.5 - (1 - sqrt(2)/2) = sqrt(2)/2 - 0.5; along the diamond's normals it is larger.
    a = rectangle_corners([0.0], [0.0], [0.0], [1.0], [1.0])
    b = rectangle_corners([1.0], [0.0], [np.pi / 4], [1.0], [1.0])
    # Projections on the diamond normal (cos45, sin45): square spans +-sqrt(2)/2, diamond
    # spans 1*cos45 +- 0.5 -> overlap sqrt(2)/2 - (sqrt(2)/2 - 0.5) = 0.5.
    expected = min(np.sqrt(2) / 2 - 0.5, 0.5)
    assert penetration_depth(a, b)[0] == pytest.approx(expected, rel=1e-12)


def test_degenerate_boxes_never_overlap() -> None:
    box = rectangle_corners([0.5], [0.5], [0.0], [0.0], [1.0])  # zero length
    assert polygon_overlap_area(box, UNIT[None])[0] == 0.0
    assert penetration_depth(box, UNIT[None])[0] == 0.0


def test_shape_validation() -> None:
    with pytest.raises(ValueError, match=r"\(N, 4, 2\)"):
        polygon_overlap_area(np.zeros((2, 3, 2)), np.zeros((2, 3, 2)))
    with pytest.raises(ValueError, match="hold 2"):
        penetration_depth(np.zeros((2, 4, 2)), np.zeros((3, 4, 2)))


rects = st.tuples(
    st.floats(-3, 3), st.floats(-3, 3), st.floats(-4, 4), st.floats(0.2, 6), st.floats(0.2, 3)
)


def _sat_depth_of_rectangles(ra: tuple[float, ...], rb: tuple[float, ...]) -> float:
    """Independent SAT depth from rectangle parameters (centre, heading, length, width)."""
    d = np.array([rb[0] - ra[0], rb[1] - ra[1]])
    overlaps = []
    for heading in (ra[2], ra[2] + np.pi / 2, rb[2], rb[2] + np.pi / 2):
        axis = np.array([np.cos(heading), np.sin(heading)])
        radius = 0.0
        for _, h, length, width in ((0, ra[2], ra[3], ra[4]), (0, rb[2], rb[3], rb[4])):
            radius += abs(np.cos(h - heading)) * length / 2 + abs(np.sin(h - heading)) * width / 2
        overlaps.append(radius - abs(d @ axis))
    return max(0.0, min(overlaps))


@given(st.lists(st.tuples(rects, rects), min_size=1, max_size=8))
def test_area_and_depth_match_references(
    pairs: list[tuple[tuple[float, ...], tuple[float, ...]]],
) -> None:
    a = rectangle_corners(*np.array([p[0] for p in pairs]).T)
    b = rectangle_corners(*np.array([p[1] for p in pairs]).T)
    expected = shapely.area(shapely.intersection(shapely.polygons(a), shapely.polygons(b)))
    np.testing.assert_allclose(polygon_overlap_area(a, b), expected, atol=1e-9)
    depth = [_sat_depth_of_rectangles(ra, rb) for ra, rb in pairs]
    np.testing.assert_allclose(penetration_depth(a, b), depth, atol=1e-9)


@pytest.mark.parametrize("angle", np.linspace(-np.pi, np.pi, 25))
def test_shared_edges_survive_rotation(angle: float) -> None:
    # A 1 x 1 square inside a 1 x 2 rectangle, sharing two edges, at many headings.
    a = rectangle_corners([3.0], [-2.0], [angle], [1.0], [1.0])
    b = rectangle_corners([3.0], [-2.0], [angle], [1.0], [2.0])
    assert polygon_overlap_area(a, b)[0] == pytest.approx(1.0, abs=1e-9)
    assert polygon_overlap_area(b, a)[0] == pytest.approx(1.0, abs=1e-9)
    side = rectangle_corners([3.0 + np.cos(angle)], [-2.0 + np.sin(angle)], [angle], [1.0], [1.0])
    assert polygon_overlap_area(a, side)[0] == pytest.approx(0.0, abs=1e-9)  # edge to edge


def test_area_matches_shapely_on_general_convex_quads() -> None:
    rng = np.random.default_rng(7)
    ang = np.sort(rng.uniform(0, 2 * np.pi, (500, 2, 4)), axis=2)
    r = rng.uniform(0.5, 3, (500, 2, 1))
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1) + rng.uniform(-2, 2, (500, 2, 1, 2))
    a, b = pts[:, 0], pts[:, 1, ::-1]  # b clockwise
    expected = shapely.area(shapely.intersection(shapely.polygons(a), shapely.polygons(b)))
    np.testing.assert_allclose(polygon_overlap_area(a, b), expected, atol=1e-9)


def _brute_pairs(a: np.ndarray, b: np.ndarray, exclude_self: bool) -> set[tuple[int, int]]:
    out = set()
    for i in range(len(a)):
        for j in range(len(b)):
            if exclude_self and i == j:
                continue
            lo_a, hi_a, lo_b, hi_b = a[i].min(0), a[i].max(0), b[j].min(0), b[j].max(0)
            if (lo_a <= hi_b).all() and (lo_b <= hi_a).all():
                out.add((i, j))
    return out


@pytest.mark.parametrize("n", [12, 60])  # the dense path (n² ≤ 1024) and the sweep
@pytest.mark.parametrize("exclude_self", [False, True])
def test_candidate_pairs_match_brute_force(exclude_self: bool, n: int) -> None:
    rng = np.random.default_rng(3)
    a = rectangle_corners(
        rng.uniform(0, 80, n),
        rng.uniform(0, 30, n),
        rng.uniform(-3, 3, n),
        rng.uniform(0, 12, n),
        2.0,
    )
    b = rectangle_corners(
        rng.uniform(0, 80, n),
        rng.uniform(0, 30, n),
        rng.uniform(-3, 3, n),
        rng.uniform(3, 6, n),
        2.0,
    )
    ia, ib = candidate_pairs(a, b, exclude_self=exclude_self)
    assert set(zip(ia.tolist(), ib.tolist(), strict=True)) == _brute_pairs(a, b, exclude_self)
    assert len(ia) == len(set(zip(ia.tolist(), ib.tolist(), strict=True)))
    order = np.lexsort((ib, ia))
    assert (order == np.arange(len(ia))).all()  # sorted by ia, then ib


def test_candidate_pairs_include_touching_and_skip_far() -> None:
    a = np.stack([UNIT, UNIT + np.array([10.0, 0.0])])  # squares at x in [0, 1] and [10, 11]
    b = np.stack(
        [UNIT + np.array([1.0, 0.0]), UNIT + np.array([5.0, 0.0]), UNIT + np.array([10.5, 0.5])]
    )
    ia, ib = candidate_pairs(a, b)
    # b0 touches a0 (shared edge x = 1), b1 is far from both, b2 overlaps a1.
    assert list(zip(ia.tolist(), ib.tolist(), strict=True)) == [(0, 0), (1, 2)]


def test_candidate_pairs_exclude_self_needs_equal_sizes() -> None:
    with pytest.raises(ValueError, match="one size"):
        candidate_pairs(np.zeros((2, 4, 2)), np.zeros((3, 4, 2)), exclude_self=True)
