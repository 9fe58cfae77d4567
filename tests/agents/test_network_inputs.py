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
