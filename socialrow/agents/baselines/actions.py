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
from functools import cached_property
from typing import Any

import numpy as np

from socialrow.agents.base import Action, make_action
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, MANEUVERS

ACCELERATION_LEVELS_MPS2: tuple[float, ...] = (-4.0, -1.5, 0.0, 1.0, 2.0)
"""Acceleration commands of the discrete actions [m/s²]."""


@dataclass(frozen=True)
class DiscreteActionSet:
    """Discrete actions over the hierarchical one: each maneuver with some acceleration levels.

    Keeping the lane comes with every level of ``accelerations_mps2``; a lane change with the
    levels of ``lane_change_accelerations_mps2`` (None: the same ones). Indices run
    maneuver-major: left's levels, then keep's, then right's.
    """

    accelerations_mps2: tuple[float, ...] = ACCELERATION_LEVELS_MPS2
    """Acceleration levels, increasing, within [−5, 5] [m/s²]."""
    heading_offset_rad: float = 0.0
    """Heading offset sent with every discrete action [rad]."""
    lane_change_accelerations_mps2: tuple[float, ...] | None = None
    """Acceleration levels offered with a lane change, increasing [m/s²] (None: all)."""

    def __post_init__(self) -> None:
        for name in ("accelerations_mps2", "lane_change_accelerations_mps2"):
            value = getattr(self, name)
            if value is None:
                continue
            levels = np.asarray(value, dtype=np.float64)
            if levels.ndim != 1 or len(levels) < 1:
                raise ValueError(f"{name} must be a non-empty sequence of numbers")
            if np.any(np.diff(levels) <= 0):
                raise ValueError(f"{name} must increase, got {value}")
            if np.any(np.abs(levels) > ACCELERATION_BOUND_MPS2):
                raise ValueError(
                    f"{name} must lie in [-{ACCELERATION_BOUND_MPS2:g}, "
                    f"{ACCELERATION_BOUND_MPS2:g}] m/s², got {value}"
                )

    def levels(self, maneuver: int) -> tuple[float, ...]:
        """Acceleration levels of one maneuver (0 left, 1 keep, 2 right) [m/s²]."""
        if maneuver == 1 or self.lane_change_accelerations_mps2 is None:
            return self.accelerations_mps2
        return self.lane_change_accelerations_mps2

    @cached_property
    def _layout(self) -> tuple[tuple[int, float], ...]:
        return tuple((m, a) for m in range(len(MANEUVERS)) for a in self.levels(m))

    @property
    def n_levels(self) -> int:
        """Number of acceleration levels of keeping the lane."""
        return len(self.accelerations_mps2)

    @property
    def n(self) -> int:
        """Number of discrete actions."""
        return len(self._layout)

    def index(self, maneuver: int, level: int) -> int:
        """The discrete action of a maneuver (0 left, 1 keep, 2 right) and a level index."""
        if not (0 <= maneuver < len(MANEUVERS) and 0 <= level < len(self.levels(maneuver))):
            raise ValueError(f"no discrete action for maneuver {maneuver}, level {level}")
        return sum(len(self.levels(m)) for m in range(int(maneuver))) + int(level)

    def decode(self, index: int) -> Action:
        """The env action of a discrete action index."""
        if not 0 <= index < self.n:
            raise ValueError(f"discrete action {index} outside [0, {self.n})")
        maneuver, acceleration = self._layout[int(index)]
        return make_action(maneuver, self.heading_offset_rad, acceleration)

    def encode(self, action: Action | dict[str, Any]) -> int:
        """The discrete action nearest to a hierarchical action (same maneuver, nearest level).

        The heading offset is dropped; an acceleration halfway between two levels goes to the
        lower one.
        """
        maneuver = int(action["maneuver"])
        acceleration = float(np.asarray(action["control"], dtype=np.float64)[1])
        level = int(np.argmin(np.abs(np.asarray(self.levels(maneuver)) - acceleration)))
        return self.index(maneuver, level)

    def table(self) -> list[dict[str, Any]]:
        """One row per discrete action: index, maneuver name, acceleration [m/s²]."""
        return [
            {"index": i, "maneuver": MANEUVERS[m], "acceleration_mps2": a}
            for i, (m, a) in enumerate(self._layout)
        ]


ACTIONS = DiscreteActionSet()
"""The 15 actions of the table above (the baselines trained at 10 Hz decisions)."""

LANE_CHANGE_ACCELERATIONS_MPS2: tuple[float, ...] = (0.0,)
"""The one acceleration offered with a lane change in :data:`LANE_ACTIONS` [m/s²]."""

LANE_ACTIONS = DiscreteActionSet(lane_change_accelerations_mps2=LANE_CHANGE_ACCELERATIONS_MPS2)
"""Seven actions: change left or right holding the speed, or keep the lane with any of the
five levels (as highway-env's ``DiscreteMetaAction`` offers LANE_LEFT, IDLE, LANE_RIGHT,
FASTER, SLOWER). With 10 of 15 actions lane changes, uniform exploration changed lanes two
decisions in three; here two in seven."""
