"""The state of B highway worlds × N vehicle slots, as NumPy arrays.

Every array has the leading shape ``(B, N)``: world ``b``, vehicle slot ``k``. Slot order is
highway-env's ``road.vehicles`` order (the order in which vehicles act, step and are checked
for collisions), so results that depend on that order — the MOBIL abort rule, which of two
collision impacts is kept — come out as in highway-env. A vehicle that has left the world (a
finished agent removed from the road) keeps its slot with ``alive`` False and is ignored by
every neighbour, collision and metrics computation.

Lanes are highway-env's straight road (``RoadNetwork.straight_road_network``): lane ``l``
runs along +x with its centre line at ``y = l · lane_width`` (lane 0 leftmost in highway-env's
drawing), so a lane's local coordinates of a point are exactly ``(x, y − l · lane_width)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class WorldState:
    """Arrays of B worlds × N vehicle slots (units in brackets)."""

    x: FloatArray
    """``(B, N)`` centre x [m] (along the road)."""
    y: FloatArray
    """``(B, N)`` centre y [m] (across the road; lane l's centre at ``l · lane_width``)."""
    heading: FloatArray
    """``(B, N)`` heading [rad], 0 along +x."""
    speed: FloatArray
    """``(B, N)`` speed [m/s]."""
    lane: IntArray
    """``(B, N)`` lane the vehicle occupies (highway-env's closest lane) [-]."""
    target_lane: IntArray
    """``(B, N)`` target lane of the lateral controller [-]."""
    target_speed: FloatArray
    """``(B, N)`` IDM target speed [m/s] (agents: their initial speed, as highway-env's
    ``ControlledVehicle``)."""
    delta: FloatArray
    """``(B, N)`` IDM velocity exponent of each NPC (``IDMVehicle.randomize_behavior``) [-]."""
    timer: FloatArray
    """``(B, N)`` MOBIL decision timer of each NPC [s]."""
    steering: FloatArray
    """``(B, N)`` last steering command [rad] (kept by crashed NPCs, as ``Vehicle.action``)."""
    acceleration: FloatArray
    """``(B, N)`` last acceleration command [m/s²]."""
    crashed: BoolArray
    """``(B, N)`` highway-env's ``crashed`` flag."""
    impact: FloatArray
    """``(B, N, 2)`` pending collision displacement [m], applied at the next step."""
    has_impact: BoolArray
    """``(B, N)`` whether ``impact`` is pending (highway-env: ``impact is not None``)."""
    alive: BoolArray
    """``(B, N)`` whether the slot holds a vehicle on the road."""
    is_agent: BoolArray
    """``(B, N)`` whether the slot is a controlled vehicle."""
    ids: IntArray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int64))
    """``(B, N)`` metrics ids (a recycled vehicle gets a new one)."""

    @classmethod
    def empty(cls, num_worlds: int, num_slots: int) -> WorldState:
        """All-zero state of ``num_worlds`` worlds with ``num_slots`` dead slots each."""
        shape = (num_worlds, num_slots)
        return cls(
            x=np.zeros(shape),
            y=np.zeros(shape),
            heading=np.zeros(shape),
            speed=np.zeros(shape),
            lane=np.zeros(shape, dtype=np.int64),
            target_lane=np.zeros(shape, dtype=np.int64),
            target_speed=np.zeros(shape),
            delta=np.zeros(shape),
            timer=np.zeros(shape),
            steering=np.zeros(shape),
            acceleration=np.zeros(shape),
            crashed=np.zeros(shape, dtype=bool),
            impact=np.zeros((*shape, 2)),
            has_impact=np.zeros(shape, dtype=bool),
            alive=np.zeros(shape, dtype=bool),
            is_agent=np.zeros(shape, dtype=bool),
            ids=np.full(shape, -1, dtype=np.int64),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """``(B, N)``."""
        return (int(self.x.shape[0]), int(self.x.shape[1]))

    def copy(self) -> WorldState:
        """A deep copy."""
        return WorldState(**{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def set_world(self, b: int, other: WorldState, src: int = 0) -> None:
        """Overwrite world ``b`` with world ``src`` of ``other`` (same N)."""
        for f in fields(self):
            getattr(self, f.name)[b] = getattr(other, f.name)[src]
