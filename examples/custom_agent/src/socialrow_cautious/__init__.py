"""Two example agents for socialrow, registered through the ``socialrow.agents`` entry point.

* ``cautious`` — socialrow's IDM + MOBIL driver with a long time gap (2.5 s), a 15 m jam
  distance, full politeness and a high lane-change threshold: it keeps its distance and
  rarely cuts in.
* ``lane-keeper`` — never changes lanes; holds a target speed with a proportional controller
  and brakes when the time gap to the leader in its lane drops below 2 s.

An agent is any object with ``reset(seed)`` and ``act(observation, info) -> action``; see
``socialrow.agents.Agent``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from socialrow.agents import Action, make_action
from socialrow.agents.rule_based import IDMAgent, IDMParameters

__all__ = ["CautiousAgent", "LaneKeeperAgent"]


class CautiousAgent(IDMAgent):
    """IDM + MOBIL with long headways and full politeness."""

    default_parameters = IDMParameters(
        time_wanted_s=2.5,
        distance_wanted_m=15.0,
        politeness=1.0,
        min_gain_mps2=0.5,
        max_braking_imposed_mps2=1.0,
        decision_period_s=2.0,
    )

    def __init__(self, desired_speed_range_mps: tuple[float, float] = (10.0, 14.0)) -> None:
        """
        Args:
            desired_speed_range_mps: range of the per-episode desired speed [m/s].
        """
        super().__init__(desired_speed_range_mps=desired_speed_range_mps)


class LaneKeeperAgent:
    """Keep the lane; track a speed; brake below a time gap to the leader."""

    def __init__(
        self,
        target_speed_mps: float = 14.0,
        gain_per_s: float = 0.5,
        min_time_gap_s: float = 2.0,
    ) -> None:
        """
        Args:
            target_speed_mps: speed to hold [m/s].
            gain_per_s: proportional gain of the speed controller [1/s].
            min_time_gap_s: time gap to the leader below which it brakes [s].

        The lane width, to tell which observed vehicles share the lane, is read from the
        step's ``info["lane_width_m"]`` (the road's own).
        """
        self.target_speed_mps = target_speed_mps
        self.gain_per_s = gain_per_s
        self.min_time_gap_s = min_time_gap_s

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to reset."""

    def act(self, observation: np.ndarray, info: dict[str, Any]) -> Action:
        """Keep lane (maneuver 1), heading offset 0, a clipped acceleration [m/s²]."""
        obs = np.asarray(observation, dtype=np.float64)
        speed = float(obs[0, 3])
        others = obs[1:][obs[1:, 0] > 0.5]
        lane_width_m = float(info["lane_width_m"])
        same_lane = np.abs(others[:, 2]) < lane_width_m / 2  # lateral offset [m]
        ahead = others[same_lane & (others[:, 1] > 0)]
        accel = self.gain_per_s * (self.target_speed_mps - speed)
        if len(ahead):
            gap_m = float(ahead[:, 1].min()) - 5.0  # centre distance minus a car length
            if gap_m < self.min_time_gap_s * max(speed, 1.0):
                accel = min(accel, -2.0)
        return make_action(1, 0.0, float(np.clip(accel, -5.0, 2.0)))
