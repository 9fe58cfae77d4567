"""Who had priority (lane priority, keep your lane, right before left, tie) and yield failures."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.metrics.priority import owner_has_priority, paths_cross, yield_failure_ids

H = np.pi / 2


def _judge(pj, pi, cj, ci, hj, hi, **kw):
    return owner_has_priority([pj], [pi], [cj], [ci], [hj], [hi], **kw).tolist()[0]


def test_higher_lane_priority_wins_whatever_the_rest() -> None:
    assert _judge(3, 1, True, False, 0.0, -H) is True
    assert _judge(1, 3, False, True, 0.0, H) is False


def test_on_equal_priority_the_vehicle_keeping_its_lane_has_priority() -> None:
    assert _judge(0, 0, False, True, 0.0, 0.05) is True  # cut-in / on-ramp: intruder yields
    assert _judge(0, 0, True, False, 0.05, 0.0) is False  # owner changing lanes yields


def test_right_before_left_in_highway_env_coordinates() -> None:
    # y down: heading 0 has its right at +y. An intruder heading -pi/2 (towards -y) comes from
    # the owner's right (+y side) and has priority; one heading +pi/2 comes from its left.
    assert _judge(0, 0, False, False, 0.0, -H) is False
    assert _judge(0, 0, False, False, 0.0, H) is True
    assert _judge(0, 0, False, False, 0.0, -H, right_hand=-1) is True  # y up: mirrored


def test_parallel_or_opposite_ties_go_to_the_owner() -> None:
    assert _judge(0, 0, False, False, 0.0, 0.1) is True
    assert _judge(0, 0, False, False, 0.0, np.pi - 0.1) is True


def test_invariant_under_a_rotation_of_all_headings() -> None:
    rng = np.random.default_rng(3)
    k = 200
    args = (
        rng.integers(0, 3, k),
        rng.integers(0, 3, k),
        rng.random(k) < 0.3,
        rng.random(k) < 0.3,
        rng.uniform(-np.pi, np.pi, k),
        rng.uniform(-np.pi, np.pi, k),
    )
    base = owner_has_priority(*args)
    rotated = owner_has_priority(*args[:4], args[4] + 1.234, args[5] + 1.234)
    assert np.array_equal(base, rotated)


def test_yield_failure_is_charged_to_the_vehicle_without_priority() -> None:
    out = yield_failure_ids([1, 1], [2, 2], [True, False])
    assert out.tolist() == [2, 1]


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="intruder_priority"):
        owner_has_priority([1, 2], [1], [0, 0], [0, 0], [0, 0], [0, 0])
    with pytest.raises(ValueError, match="right_hand"):
        owner_has_priority([1], [1], [0], [0], [0], [0], right_hand=2)
    with pytest.raises(ValueError, match="owner_heading"):
        owner_has_priority([1], [1], [0], [0], [np.nan], [0])


def test_paths_cross_beyond_the_angle_from_parallel_and_opposite() -> None:
    out = paths_cross([0.0, 0.0, 0.0, 0.0], [0.3, H, np.pi - 0.3, np.pi + 0.5])
    assert out.tolist() == [False, True, False, True]


def test_priority_rules_name_the_rule_that_decided() -> None:
    """One event per rule: lane priority, keep your lane, right before left, tie."""
    import math

    from socialrow.metrics.priority import RULES, priority_rules

    codes = priority_rules(
        [2, 1, 1, 1],  # owner lane priority
        [1, 1, 1, 1],  # intruder lane priority
        [False, False, False, False],  # owner changing
        [False, True, False, False],  # intruder changing
        [0.0, 0.0, 0.0, 0.0],  # owner heading
        [0.0, 0.0, math.pi / 2, 0.05],  # intruder heading: parallel, crossing, parallel
    )
    assert [RULES[c] for c in codes] == ["lane_priority", "keep_lane", "right_before_left", "tie"]
