"""The discrete action set shared by the four baselines."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.agents import make_action
from socialrow.agents.baselines.actions import ACCELERATION_LEVELS_MPS2, ACTIONS, DiscreteActionSet


def test_layout_is_maneuver_major() -> None:
    assert ACTIONS.n == 15 and ACTIONS.n_levels == 5
    assert ACCELERATION_LEVELS_MPS2 == (-4.0, -1.5, 0.0, 1.0, 2.0)
    action = ACTIONS.decode(7)  # keep lane, 0 m/s²
    assert action["maneuver"] == 1
    np.testing.assert_array_equal(action["control"], np.array([0.0, 0.0], dtype=np.float32))
    action = ACTIONS.decode(10)  # right lane change, −4 m/s²
    assert action["maneuver"] == 2 and action["control"][1] == -4.0
    assert action["control"].dtype == np.float32
    rows = ACTIONS.table()
    assert [r["index"] for r in rows] == list(range(15))
    assert rows[3] == {"index": 3, "maneuver": "left", "acceleration_mps2": 1.0}


@pytest.mark.parametrize("index", range(15))
def test_encode_inverts_decode(index: int) -> None:
    assert ACTIONS.encode(ACTIONS.decode(index)) == index


@pytest.mark.parametrize(
    ("maneuver", "accel", "expected"),
    [
        (1, -0.2, 7),  # nearest is 0 m/s²
        (1, 0.6, 8),  # nearest is 1 m/s²
        (1, 0.5, 7),  # halfway between 0 and 1: the lower level
        (0, -5.0, 0),  # beyond the strongest brake: −4
        (2, 3.1, 14),  # beyond the strongest throttle: +2
        (2, -2.9, 10),  # nearer −4 than −1.5
    ],
)
def test_encode_picks_the_nearest_level(maneuver: int, accel: float, expected: int) -> None:
    assert ACTIONS.encode(make_action(maneuver, 0.3, accel)) == expected


def test_bad_sets_and_indices_raise() -> None:
    with pytest.raises(ValueError, match="increase"):
        DiscreteActionSet(accelerations_mps2=(1.0, 0.0))
    with pytest.raises(ValueError, match="must lie in"):
        DiscreteActionSet(accelerations_mps2=(-6.0, 0.0))
    with pytest.raises(ValueError, match="outside"):
        ACTIONS.decode(15)


def test_checkpoints_that_predate_a_field_read_its_old_value() -> None:
    from socialrow.agents.baselines.config import DQNConfig

    old = DQNConfig().to_dict()
    for key in ("decision_steps", "num_worlds", "features"):
        del old[key]
    legacy = DQNConfig.from_dict(old)
    assert (legacy.decision_steps, legacy.num_worlds, legacy.features) == (1, 1, "table1")
    assert DQNConfig.from_dict(DQNConfig().to_dict()) == DQNConfig()
