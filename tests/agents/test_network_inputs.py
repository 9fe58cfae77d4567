"""Network inputs: the scaling of the Table I observation."""

from __future__ import annotations

import numpy as np
import pytest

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


# ------------------------------------------------------------------ another road: 3 lanes of 3.5 m
def _narrow_scene(ego_y_m: float) -> np.ndarray:
    """Ego at ``ego_y_m`` on 3 lanes of 3.5 m (lane k's centre at y = 3.5 k) at 15 m/s."""
    obs = np.zeros((4, 10), np.float32)
    obs[0, :4] = [1.0, 100.0, ego_y_m, 15.0]
    obs[1, :4] = [1.0, 20.0, 0.0, 10.0]  # 20 m ahead in the ego's lane at 10 m/s
    obs[2, :4] = [1.0, -10.0, -3.5, 20.0]  # 10 m behind in the lane on the left at 20 m/s
    obs[3, :4] = [1.0, 12.0, 2.9, 15.0]  # 12 m ahead, 2.9 m to the right: the right lane only
    return obs


def test_lane_features_on_three_lanes_of_three_and_a_half_metres() -> None:
    from socialrow.agents.features import RoadGeometry, lane_features

    road = RoadGeometry(lanes_count=3, lane_width_m=3.5)
    left = [2.0, 0.0, 0.0, 10 / 50, 5 / 20]  # nobody ahead; 10 m behind closing at 5 m/s
    # own lane: the car 20 m ahead (the one 12 m ahead is 2.9 m aside: more than 0.75 · 3.5 m)
    own = [20 / 50, 5 / 20, 5 / 15, 2.0, 0.0]
    middle = lane_features(_narrow_scene(3.5), road)  # lane 1: both neighbours exist
    right = [12 / 50, 0.0, 0.0, 2.0, 0.0]  # the car 12 m ahead at the ego's speed
    np.testing.assert_allclose(middle, [*left, *own, *right, 1.0, 1.0], rtol=1e-6)
    outer = lane_features(_narrow_scene(7.0), road)  # lane 2 of 3: no lane on the right
    np.testing.assert_allclose(outer, [*left, *own, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0], rtol=1e-6)
    # read as 4 lanes of 4 m, y = 7 m would be lane 2 of 4 (a lane on its right), and the car
    # 2.9 m aside would be in the ego's lane, its leader at 12 m
    default = lane_features(_narrow_scene(7.0))
    assert default[16] == 1.0 and default[5] == 12 / 50


def test_scale_observation_centres_on_the_road_it_is_given() -> None:
    from socialrow.agents.features import RoadGeometry

    road = RoadGeometry(lanes_count=3, lane_width_m=3.5)
    assert road.centre_m == 3.5  # (3 - 1) · 3.5 m / 2
    scaled = scale_observation(_narrow_scene(7.0), road)
    assert scaled[0, 2] == 1.0  # (7 − 3.5 m centre) / 3.5 m: one lane right of the centre
    assert scaled[2, 2] == -1.0  # one 3.5 m lane to the left
    assert scaled[3, 2] == np.float32(2.9) / np.float32(3.5)
    assert scaled[1, 1] == 0.4  # longitudinal offsets stay / 50 m
    assert scale_observation(_narrow_scene(3.5), road)[0, 2] == 0.0  # the middle lane


def test_the_trained_road_is_the_env_default_and_gives_the_old_inputs() -> None:
    """On the default road the inputs are those the shipped networks were trained on."""
    from socialrow.agents.features import (
        TRAINED_ROAD,
        RoadGeometry,
        lane_features,
        network_inputs,
    )
    from socialrow.envs import EnvConfig

    assert RoadGeometry.from_config(EnvConfig()) == TRAINED_ROAD == RoadGeometry(4, 4.0)
    assert TRAINED_ROAD.centre_m == 6.0
    info = {"lanes_count": 4, "lane_width_m": 4.0}
    assert RoadGeometry.from_info(info) == RoadGeometry.from_info({}) == TRAINED_ROAD
    obs = _scene()
    explicit = network_inputs(obs, "lanes", road=RoadGeometry.from_info(info))
    np.testing.assert_array_equal(explicit.numpy(), network_inputs(obs, "lanes").numpy())
    # the formulas of the trained inputs, written out: y − 6 m over 4 m lanes
    flat = explicit.numpy()
    assert flat[2] == (4.0 - 6.0) / 4.0 and flat[12] == 0.0 and flat[22] == -1.0
    np.testing.assert_array_equal(flat[50:], lane_features(obs))


def test_check_road_refuses_table1_inputs_on_another_lane_count() -> None:
    from socialrow.agents import AgentLoadError
    from socialrow.agents.features import RoadGeometry, RoadMismatchError, check_road

    for road in (RoadGeometry(3, 3.5), RoadGeometry(5, 4.0), RoadGeometry(4, 3.5)):
        check_road("lanes", road)  # lane-relative inputs: any road
    check_road("table1", RoadGeometry(4, 3.5))  # in lane widths: the trained road
    with pytest.raises(RoadMismatchError, match=r"3 lanes of 3\.5 m") as caught:
        check_road("table1", RoadGeometry(3, 3.5))
    assert isinstance(caught.value, AgentLoadError) and "\n" not in str(caught.value)
