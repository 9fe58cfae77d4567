"""The episode layer's compiled passes (``socialrow.envs.episode_kernels``) and its other fast
paths (``build_observations``' one-world call, ``parse_action``'s agent actions) against the
NumPy formulations they replace, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.envs.episode import leader_headways
from socialrow.envs.episode_kernels import (
    agent_leader_columns,
    frame_kinematics,
    lane_leader_headways,
    sce_terms,
)
from socialrow.envs.highway import parse_action
from socialrow.envs.observation import build_observations, build_observations_batched
from socialrow.metrics.headway import lane_leaders
from socialrow.metrics.rewards import (
    RewardWeights,
    comfort_reward,
    running_speed_reward,
    safety_reward,
    terminal_rewards,
)


def _same(a: np.ndarray, b: np.ndarray) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()  # the same bits, signed zeros included


def _numpy_kinematics(
    ids: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    prev: tuple[np.ndarray, np.ndarray],
    dt_s: float,
) -> tuple[np.ndarray, ...]:
    """``Episode.observe``'s former NumPy kinematics."""
    n = ids.shape[0]
    position = np.empty((n, 2))
    position[:, 0], position[:, 1] = x, y
    direction = np.empty((n, 2))
    np.cos(heading, out=direction[:, 0])
    np.sin(heading, out=direction[:, 1])
    velocity = speed[:, None] * direction
    prev_ids, prev_velocity = prev
    acceleration = np.zeros_like(velocity)
    if prev_ids.size and n:
        at = np.minimum(np.searchsorted(prev_ids, ids), prev_ids.size - 1)
        seen = prev_ids[at] == ids
        acceleration[seen] = (velocity[seen] - prev_velocity[at[seen]]) / dt_s
    by_id = np.argsort(ids)
    accel_long = acceleration[:, 0] * direction[:, 0] + acceleration[:, 1] * direction[:, 1]
    return position, velocity, acceleration, accel_long, ids[by_id], velocity[by_id]


@pytest.mark.parametrize("seed", range(20))
def test_frame_kinematics_equals_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 40))
    ids = rng.permutation(60)[:n].astype(np.int64)
    x, y = rng.uniform(0, 500, n), rng.uniform(-2, 14, n)
    heading, speed = rng.uniform(-0.3, 0.3, n), rng.uniform(0, 35, n)
    m = int(rng.integers(0, 40))
    prev_ids = np.sort(rng.permutation(60)[:m]).astype(np.int64)
    prev = (prev_ids, rng.uniform(-30, 30, (m, 2)))
    want = _numpy_kinematics(ids, x, y, heading, speed, prev, 0.1)
    *got, order = frame_kinematics(
        ids, x, y, speed, np.cos(heading), np.sin(heading), prev[0], prev[1], 0.1
    )
    assert order is not None
    for a, b in zip(want, (*got, *order), strict=True):
        _same(a, b)


def test_frame_kinematics_leaves_repeated_ids_to_numpy() -> None:
    ids = np.array([3, 1, 3], dtype=np.int64)
    z = np.zeros(3)
    *_, order = frame_kinematics(ids, z, z, z, z, z, np.zeros(0, np.int64), np.zeros((0, 2)), 0.1)
    assert order is None


@pytest.mark.parametrize("seed", range(30))
def test_lane_leader_headways_equals_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 50))
    lane = rng.integers(-1, 4, n).astype(np.int64)
    s = np.round(rng.uniform(0, 200, n), 0)  # rounded: ties in s within a lane
    length = rng.choice([4.0, 5.0, 12.0], n)
    speed = np.round(rng.uniform(-1, 30, n), 0)  # ties: not closing in, zero and negative
    leader, gap = lane_leaders(lane, s, length, check=False)
    thw, ttc = leader_headways(leader, gap, speed)
    for a, b in zip(
        (leader, gap, thw, ttc), lane_leader_headways(lane, s, length, speed), strict=True
    ):
        _same(a, b)


@pytest.mark.parametrize("seed", range(20))
def test_agent_leader_columns_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    lane = rng.integers(0, 3, n).astype(np.int64)
    s, length, speed = rng.uniform(0, 200, n), rng.choice([4.0, 5.0], n), rng.uniform(0, 30, n)
    leader, gap, thw, ttc = lane_leader_headways(lane, s, length, speed)
    box = rng.uniform(5, 40, n)
    rows = rng.permutation(n)[: int(rng.integers(0, n + 1))].astype(np.int64)
    has, lead = leader[rows] >= 0, np.maximum(leader[rows], 0)
    want = (
        box[rows],
        thw[rows],
        ttc[rows],
        np.where(has, gap[rows] + 0.5 * (length[rows] + length[lead]), np.inf),
        np.where(has, speed[lead], 0.0),
    )
    got = agent_leader_columns(rows, leader, gap, length, speed, thw, ttc, box)
    for a, b in zip(want, got, strict=True):
        _same(a, b)


@pytest.mark.parametrize("seed", range(30))
def test_sce_terms_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    w = RewardWeights()
    a = int(rng.integers(0, 6))
    step = int(rng.choice([0, 1, 2, 37, 399]))
    speed, weighted = rng.uniform(0, 35, a), rng.uniform(0, 1e4, a)
    accel, prev = np.round(rng.uniform(-5, 5, a), 1), np.round(rng.uniform(-5, 5, a), 1)
    ttc = rng.choice([np.inf, 0.0, 1.2, 3.5, 7.0], a)
    r_d = rng.choice([0.0, -0.0, -0.3], a)
    arrived, crashed, offroad = (rng.random(a) < 0.3 for _ in range(3))
    r_v, new_weighted = running_speed_reward(speed, weighted, step, w)
    r_c = comfort_reward(accel, prev, 0.1, w)
    r_s = safety_reward(ttc, w)
    r_t = terminal_rewards(arrived, crashed, offroad, w)
    total = 0 + r_v + r_c + r_s + r_d + r_t
    *got, ok = sce_terms(
        speed, weighted, step, accel, prev, ttc, r_d, arrived, crashed, offroad, 0.1,
        w.v_ref_mps, w.speed, w.comfort, w.safety, w.ttc_threshold_s,
        w.terminal * w.collision, w.terminal * w.offroad, w.terminal * w.arrived,
    )  # fmt: skip
    assert ok
    for x, y in zip((r_v, new_weighted, r_c, r_s, r_t, total), got, strict=True):
        _same(x, y)


def test_sce_terms_flag_what_the_rewards_reject() -> None:
    w, one = RewardWeights(), np.ones(1)
    args = (w.v_ref_mps, w.speed, w.comfort, w.safety, w.ttc_threshold_s, -60.0, -40.0, 100.0)
    flags = (np.zeros(1, bool),) * 3
    for accel, ttc in ((np.array([np.inf]), one), (one, np.array([np.nan]))):
        *_, ok = sce_terms(one, one, 3, accel, one, ttc, one * 0, *flags, 0.1, *args)
        assert not ok


@pytest.mark.parametrize("intention", [False, True])
def test_build_observations_equals_batched(intention: bool) -> None:
    rng = np.random.default_rng(1)
    n, a = 30, 4
    position, velocity = rng.uniform(0, 80, (n, 2)), rng.uniform(-30, 30, (n, 2))
    acceleration = rng.uniform(-5, 5, (n, 2))
    rows = np.array([3, 0, 17, 29])
    progress, lateral = rng.uniform(0, 300, a), rng.uniform(0, 12, a)
    si = rng.dirichlet(np.ones(3), n) if intention else None
    for ego_lateral in (None, lateral):
        ego_y = position[rows, 1] if ego_lateral is None else ego_lateral
        want = build_observations_batched(
            rows[None], position[None], velocity[None], acceleration[None],
            np.ones((1, n), dtype=bool), progress[None], ego_y[None],
            None if si is None else si[None], 6, 50.0,
        )[0]  # fmt: skip
        got = build_observations(
            rows, position, velocity, acceleration, progress, si, 6, 50.0, ego_lateral
        )
        _same(want, got)


@pytest.mark.parametrize(
    "action",
    [
        {"maneuver": 2, "control": np.array([0.05, -1.25], dtype=np.float32)},
        {"maneuver": 0, "control": np.array([0.1, 3.0])},
        {"maneuver": np.int64(1), "control": np.array([0.1, 3.0], dtype=np.float32)},
        {"maneuver": 1, "control": [0.1, 3.0]},
        {"maneuver": True, "control": np.array([0.0, 1.0], dtype=np.float32)},
        {"maneuver": 1, "control": np.array([1, 2])},
        [2, 0.1, -3.0],
    ],
)
def test_parse_action_reads_agent_actions_as_the_general_path(action: object) -> None:
    maneuver, steering, accel = parse_action("vehicle_0", action)
    if isinstance(action, dict):
        control = np.asarray(action["control"], dtype=np.float64).reshape(2)
        want = (int(np.asarray(action["maneuver"]).reshape(())), *control.tolist())
    else:
        want = (2, 0.1, -3.0)
    assert (maneuver, steering, accel) == want
    assert [type(v) for v in (maneuver, steering, accel)] == [int, float, float]


@pytest.mark.parametrize(
    "action",
    [
        {"maneuver": 3, "control": np.zeros(2, dtype=np.float32)},
        {"maneuver": 1, "control": np.array([np.nan, 0.0], dtype=np.float32)},
        {"maneuver": 1, "control": np.zeros(3, dtype=np.float32)},
        {"control": np.zeros(2, dtype=np.float32)},
    ],
)
def test_parse_action_still_refuses_bad_actions(action: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        parse_action("vehicle_0", action)
