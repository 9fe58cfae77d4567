"""SCE reward terms against the paper's formulas (eq. 9-13), computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from socialrow.metrics import (
    RewardWeights,
    SpeedTerm,
    StepViolations,
    comfort_reward,
    row_reward,
    row_rewards,
    safety_reward,
    sce_reward,
    speed_reward,
    terminal_reward,
)

W = RewardWeights(speed=0.1, comfort=0.05, safety=1.0, row=0.2)  # v_ref 15, beta 1


def test_speed_term_time_weighted_deviation() -> None:
    # |v - 15| = 5, 3, 0, 3 at t = 0..3: sum t*dev = 0 + 3 + 0 + 9 = 12, sum t = 6 -> 2.
    assert speed_reward([10.0, 12.0, 15.0, 18.0], W) == pytest.approx(-0.2)
    assert speed_reward([10.0], W) == pytest.approx(-0.5)  # t = 0 only: |v0 - v_ref|


def test_running_speed_term_matches_the_series_formula() -> None:
    speeds = [10.0, 12.0, 15.0, 18.0, 14.0]
    term = SpeedTerm(W)
    for k in range(len(speeds)):
        assert term.update(speeds[k]) == pytest.approx(speed_reward(speeds[: k + 1], W))
    term.reset()
    assert term.update(15.0) == 0.0


def test_running_speed_term_vectorized() -> None:
    term = SpeedTerm(W)
    term.update(np.array([10.0, 15.0]))
    out = term.update(np.array([12.0, 20.0]))
    np.testing.assert_allclose(out, [-0.1 * 3.0, -0.1 * 5.0])


def test_comfort_term() -> None:
    assert comfort_reward(1.0, 0.5, 0.1, W) == pytest.approx(-0.05 * 0.5 / 0.1)
    with pytest.raises(ValueError, match="dt_s"):
        comfort_reward(1.0, 0.5, 0.0, W)


def test_safety_term() -> None:
    out = safety_reward(np.array([1.75, 3.5, 5.0, np.inf, 0.0, -1.0]), W)
    np.testing.assert_allclose(out, [-0.5, 0.0, 0.0, 0.0, -1.0, -1.0])


def test_row_term() -> None:
    # 2 m^2 at the start (T = 0): 2 (1 + 1); 1 m^2 one second in: 1 (1 + e^-1).
    expected = -0.2 * (2.0 * 2.0 + 1.0 * (1.0 + math.exp(-1.0)))
    assert row_reward([2.0, 1.0], [0.0, 1.0], W) == pytest.approx(expected)
    assert row_reward([], [], W) == 0.0
    assert row_reward([-1.0], [0.0], W) == pytest.approx(0.4)  # a shrinking overlap


def test_row_rewards_charge_the_responsible_vehicle() -> None:
    step = StepViolations(
        t_s=1.0,
        owner_id=np.array([1, 1, 4]),
        intruder_id=np.array([2, 3, 5]),
        kind=np.array(["violation", "headway_intrusion", "violation"]),
        responsible_id=np.array([2, 1, 5]),
        area_m2=np.array([1.0, 2.0, 3.0]),
        depth_m=np.array([0.1, 0.2, 0.3]),
        delta_area_m2=np.array([1.0, 0.5, 2.0]),
        age_s=np.array([0.0, 1.0, 0.0]),
        started=(),
        ended=(),
    )
    out = row_rewards(step, [5, 1, 2, 3], W)
    np.testing.assert_allclose(
        out, [-0.2 * 2.0 * 2.0, -0.2 * 0.5 * (1 + math.exp(-1)), -0.2 * 1.0 * 2.0, 0.0]
    )
    mask = step.responsible_mask(1)
    assert row_reward(step.delta_area_m2[mask], step.age_s[mask], W) == pytest.approx(out[1])


def test_terminal_term_precedence_and_scale() -> None:
    assert terminal_reward(True, False, False, W) == 100.0
    assert terminal_reward(True, True, True, W) == -60.0
    assert terminal_reward(False, False, True, W) == -40.0
    assert terminal_reward(False, False, False, W) == 0.0
    assert terminal_reward(True, False, False, RewardWeights(terminal=0.01)) == pytest.approx(1.0)


def test_sce_reward_sums_the_terms() -> None:
    total, parts = sce_reward(
        r_v=-0.2,
        accel_mps2=1.0,
        prev_accel_mps2=0.5,
        dt_s=0.1,
        ttc_s=1.75,
        row_delta_area_m2=[2.0],
        row_age_s=[0.0],
        collided=True,
        w=W,
    )
    assert parts == pytest.approx(
        {"speed": -0.2, "comfort": -0.25, "safety": -0.5, "row": -0.8, "terminal": -60.0}
    )
    assert total == pytest.approx(sum(parts.values()))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"speed": -1.0}, "speed"),
        ({"v_ref_mps": 0.0}, "v_ref_mps"),
        ({"arrived": np.inf}, "arrived"),
    ],
)
def test_weights_validate(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RewardWeights(**kwargs)


def test_running_speed_reward_is_speed_term_for_many_vehicles_at_their_own_steps() -> None:
    """The batched form gives SpeedTerm's floats, bit for bit, vehicle by vehicle, whatever
    step each vehicle's episode is at."""
    from socialrow.metrics.rewards import SpeedTerm, running_speed_reward

    w = RewardWeights()
    rng = np.random.default_rng(3)
    speeds = rng.uniform(0.0, 25.0, size=(30, 4))
    starts = [0, 3, 7, 12]  # vehicle j's episode starts at step starts[j]
    terms = [SpeedTerm(w) for _ in starts]
    weighted = np.zeros(4)
    for t in range(speeds.shape[0]):
        step = np.array([t - s for s in starts])
        live = step >= 0
        r_v, new = running_speed_reward(speeds[t], weighted, np.maximum(step, 0), w)
        weighted = np.where(live, new, weighted)
        for j in np.flatnonzero(live):
            assert r_v[j] == terms[j].update(speeds[t, j])


def test_terminal_rewards_rank_collision_offroad_arrival() -> None:
    from socialrow.metrics.rewards import terminal_reward, terminal_rewards

    w = RewardWeights()
    flags = np.array([(a, c, o) for a in (0, 1) for c in (0, 1) for o in (0, 1)], dtype=bool)
    got = terminal_rewards(flags[:, 0], flags[:, 1], flags[:, 2], w)
    assert got.tolist() == [terminal_reward(bool(a), bool(c), bool(o), w) for a, c, o in flags]
