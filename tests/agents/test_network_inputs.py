"""Network inputs: the scaling of the Table I observation."""

from __future__ import annotations

import numpy as np

from socialrow.agents.features import flatten_observation, scale_observation


def test_lateral_offsets_are_in_lanes_and_progress_is_dropped() -> None:
    obs = np.zeros((3, 10), np.float32)
    obs[0, :5] = [1.0, 123.0, 10.0, 15.0, 1.0]  # ego: progress 123 m, y = 10 m (lane 2.5)
    obs[1, :3] = [1.0, 20.0, -4.0]  # one lane to the left, 20 m ahead
    obs[2, :5] = [1.0, -8.0, 8.0, 12.0, -2.5]  # two lanes to the right, changing lanes
    scaled = scale_observation(obs)
    assert scaled[0, 1] == 0.0  # progress dropped
    assert scaled[0, 2] == 1.0  # (10 − 6 m road centre) / 4 m lane width
    assert scaled[1, 2] == -1.0 and scaled[2, 2] == 2.0  # lateral offsets in lanes
    assert scaled[1, 1] == 0.4 and scaled[2, 1] == -0.16  # longitudinal offsets / 50 m
    assert scaled[0, 3] == 0.75 and scaled[0, 4] == 0.2 and scaled[2, 4] == -0.5
    assert flatten_observation(obs).shape == (30,)
    assert np.array_equal(obs[0, :3], [1.0, 123.0, 10.0])  # the input is not modified


def _scene() -> np.ndarray:
    obs = np.zeros((5, 10), np.float32)
    obs[0, :4] = [1.0, 100.0, 4.0, 15.0]  # ego in lane 1 (y = 4 m) at 15 m/s
    obs[1, :4] = [1.0, 20.0, 0.0, 10.0]  # 20 m ahead in the ego's lane at 10 m/s
    obs[2, :4] = [1.0, -10.0, -4.0, 20.0]  # 10 m behind in the left lane at 20 m/s
    obs[3, :4] = [1.0, 30.0, 2.0, 15.0]  # 30 m ahead, half-way into the right lane
    obs[4, :4] = [1.0, 60.0, 0.0, 30.0]  # farther ahead in the ego's lane: not the nearest
    return obs


def test_lane_features_by_hand() -> None:
    from socialrow.agents.features import lane_features

    got = lane_features(_scene())
    expected = [
        # left lane: nobody ahead (100 m cap), a car 10 m behind closing at 5 m/s
        2.0, 0.0, 0.0, 10 / 50, 5 / 20,
        # own lane: 20 m ahead closing at 5 m/s, inverse TTC 5 / (20 - 5) 1/s; nobody behind
        # (the half-changed car 30 m ahead also counts here but is farther)
        20 / 50, 5 / 20, 5 / 15, 2.0, 0.0,
        # right lane: the half-changed car 30 m ahead at the same speed; nobody behind
        30 / 50, 0.0, 0.0, 2.0, 0.0,
        1.0, 1.0,  # both neighbouring lanes exist
    ]  # fmt: skip
    np.testing.assert_allclose(got, expected, rtol=1e-6)


def test_lane_features_block_missing_lanes_and_batch() -> None:
    from socialrow.agents.features import lane_features, network_inputs

    leftmost = _scene()
    leftmost[0, 2] = 0.0  # ego in lane 0: no lane on its left
    rightmost = _scene()
    rightmost[0, 2] = 12.0  # lane 3 of 4: no lane on its right
    batch = lane_features(np.stack([leftmost, rightmost]))
    assert batch.shape == (2, 17)
    assert batch[0, 15] == 0.0 and batch[0, 16] == 1.0
    assert batch[0, 0] == 0.0 and batch[0, 3] == 0.0  # the missing lane reads gaps 0
    assert batch[1, 15] == 1.0 and batch[1, 16] == 0.0
    assert batch[1, 10] == 0.0 and batch[1, 13] == 0.0
    np.testing.assert_array_equal(batch[0], lane_features(leftmost))  # batched = one by one
    assert network_inputs(_scene(), "lanes").shape == (50 + 17,)
    assert network_inputs(_scene(), "table1").shape == (50,)
