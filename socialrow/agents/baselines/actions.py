"""The discrete action set shared by the four DQN-family baselines.

Q-learning needs a finite action set; each discrete action is one point of the hierarchical
action (paper §III-B, :mod:`socialrow.envs.vehicles`): a maneuver and an acceleration level,
with a zero heading offset (the lateral controller alone steers into the target lane).

=====  =========  ======================  ====  =========  ======================
index  maneuver   acceleration [m/s²]     index  maneuver  acceleration [m/s²]
=====  =========  ======================  ====  =========  ======================
0      left       −4.0                    8      keep      1.0
1      left       −1.5                    9      keep      2.0
2      left       0.0                     10     right     −4.0
3      left       1.0                     11     right     −1.5
4      left       2.0                     12     right     0.0
5      keep       −4.0                    13     right     1.0
6      keep       −1.5                    14     right     2.0
7      keep       0.0
=====  =========  ======================  ====  =========  ======================

``index = maneuver · 5 + level``. The levels cover what the ``idm`` demonstrator does on the
medium-density highway (its accelerations lie within [−2.6, 1.7] m/s² 98 % of the time, most
within ±0.5 m/s²): a strong brake, a gentle brake, hold, and two throttle levels. A
continuous action maps to the nearest level (:meth:`DiscreteActionSet.encode`), which is how
the demonstrations of DQfD and BC+D3QN are discretised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from socialrow.agents.base import Action, make_action
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, MANEUVERS

ACCELERATION_LEVELS_MPS2: tuple[float, ...] = (-4.0, -1.5, 0.0, 1.0, 2.0)
"""Acceleration commands of the discrete actions [m/s²]."""


@dataclass(frozen=True)
class DiscreteActionSet:
    """``len(MANEUVERS) × len(accelerations_mps2)`` discrete actions over the hierarchical one."""

    accelerations_mps2: tuple[float, ...] = ACCELERATION_LEVELS_MPS2
    """Acceleration levels, increasing, within [−5, 5] [m/s²]."""
    heading_offset_rad: float = 0.0
    """Heading offset sent with every discrete action [rad]."""

    def __post_init__(self) -> None:
        levels = np.asarray(self.accelerations_mps2, dtype=np.float64)
        if levels.ndim != 1 or len(levels) < 1:
            raise ValueError("accelerations_mps2 must be a non-empty sequence of numbers")
        if np.any(np.diff(levels) <= 0):
            raise ValueError(f"accelerations_mps2 must increase, got {self.accelerations_mps2}")
        if np.any(np.abs(levels) > ACCELERATION_BOUND_MPS2):
            raise ValueError(
                f"accelerations_mps2 must lie in [-{ACCELERATION_BOUND_MPS2:g}, "
                f"{ACCELERATION_BOUND_MPS2:g}] m/s², got {self.accelerations_mps2}"
            )

    @property
    def n_levels(self) -> int:
        """Number of acceleration levels."""
        return len(self.accelerations_mps2)

    @property
    def n(self) -> int:
        """Number of discrete actions."""
        return len(MANEUVERS) * self.n_levels

    def index(self, maneuver: int, level: int) -> int:
        """The discrete action of a maneuver (0 left, 1 keep, 2 right) and a level index."""
        if not (0 <= maneuver < len(MANEUVERS) and 0 <= level < self.n_levels):
            raise ValueError(f"no discrete action for maneuver {maneuver}, level {level}")
        return int(maneuver) * self.n_levels + int(level)

    def decode(self, index: int) -> Action:
        """The env action of a discrete action index."""
        if not 0 <= index < self.n:
            raise ValueError(f"discrete action {index} outside [0, {self.n})")
        maneuver, level = divmod(int(index), self.n_levels)
        return make_action(maneuver, self.heading_offset_rad, self.accelerations_mps2[level])

    def encode(self, action: Action | dict[str, Any]) -> int:
        """The discrete action nearest to a hierarchical action (same maneuver, nearest level).

        The heading offset is dropped; an acceleration halfway between two levels goes to the
        lower one.
        """
        maneuver = int(action["maneuver"])
        acceleration = float(np.asarray(action["control"], dtype=np.float64)[1])
        level = int(np.argmin(np.abs(np.asarray(self.accelerations_mps2) - acceleration)))
        return self.index(maneuver, level)

    def table(self) -> list[dict[str, Any]]:
        """One row per discrete action: index, maneuver name, acceleration [m/s²]."""
        return [
            {
                "index": self.index(m, k),
                "maneuver": MANEUVERS[m],
                "acceleration_mps2": self.accelerations_mps2[k],
            }
            for m in range(len(MANEUVERS))
            for k in range(self.n_levels)
        ]


ACTIONS = DiscreteActionSet()
"""The action set every shipped baseline uses."""
