"""The ``town`` scenario: socialrow's stand-in for CARLA Town 3.

CARLA's Town 3 is a small town with four-way intersections, a roundabout and a motorway
on-ramp. ``town`` chains socialrow's three conflict layouts into one network, each a translated
copy of the standalone scenario's (highway-env) geometry with its own node prefix and
priorities (:mod:`.intersection`, :mod:`.roundabout`, :mod:`.merge`):

* ``I:`` — the four-way intersection (major road west–east) at the origin, arms of
  :data:`INTERSECTION_ARM_M`;
* ``R:`` — the roundabout west of it, arms of :data:`ROUNDABOUT_ARM_M`: its east arm *is* the
  intersection's west arm's continuation — the roundabout's east exit ends where the
  intersection's west entry starts (the shared node ``I:o1``) and the intersection's west exit
  where the roundabout's east entry starts (``I:x1``);
* ``M:`` — the on-ramp merge east of it: the intersection's east exit continues into the
  motorway's lane 0 at the shared node ``I:x3`` (the motorway is one-way, out of town; the
  intersection's east entry starts beside its start), its on-ramp ``M:j`` is a town entry.

Town entries are the roundabout's south, north and west arms, the intersection's south, north and
east arms and the on-ramp; exits the roundabout's south, north and west arms, the intersection's
south and north arms and the motorway's end. Routes: from every entry to every exit it
reaches but its own arm (no U-turns), by highway-env's ``shortest_path``; traffic takes them at
random. Density counts the parts' roads as the standalone scenarios do (the roundabout's ring
and straight arms, the intersection's four arms, the motorway and ramp): 160 + 205.7 + 310 =
675.7 m, so low / medium / high (60 / 100 / 150 veh/km) are 41 / 68 / 101 vehicles; the road
holds at most 127 (:data:`~.network.MIN_SPACING_M` apart).
"""

from __future__ import annotations

from highway_env.road.road import RoadNetwork

from socialrow.envs.scenarios import intersection, merge, roundabout
from socialrow.envs.scenarios.network import (
    Layout,
    NetworkScenario,
    Route,
    copy_network,
    route_along,
)

INTERSECTION_ARM_M = 40.0
"""Arm length of the town's intersection [m]."""
ROUNDABOUT_ARM_M = 20.0
"""Straight arm length of the town's roundabout [m]."""
MOTORWAY_END_X_M = 350.0
"""Where the town's motorway ends, in the merge's own coordinates [m]."""
IX, RB, MG = "I:", "R:", "M:"
"""Node prefixes of the parts: intersection, roundabout, merge."""
ENTRIES: tuple[tuple[str, str], ...] = (
    (RB + "ser", RB + "ses"),
    (RB + "ner", RB + "nes"),
    (RB + "wer", RB + "wes"),
    (IX + "o0", IX + "ir0"),
    (IX + "o2", IX + "ir2"),
    (IX + "o3", IX + "ir3"),
    (MG + "j", MG + "k"),
)
"""The town's entry roads."""
EXITS: tuple[str, ...] = (RB + "sxr", RB + "nxr", RB + "wxr", IX + "x0", IX + "x2", MG + "d")
"""The town's exit nodes."""


def _arm(node: str) -> str:
    """The arm a town entry or exit node belongs to (``R:s``, ``I:0``; the on-ramp and the
    motorway's end are apart)."""
    if node.startswith(RB):
        return node[: len(RB) + 1]
    if node.startswith(IX):
        return IX + node[-1]
    return node


def make_network() -> RoadNetwork:
    """The town's network (module docstring)."""
    parts_i = intersection.make_network(INTERSECTION_ARM_M)
    parts_r = roundabout.make_network(ROUNDABOUT_ARM_M)
    parts_m = merge.make_network(MOTORWAY_END_X_M)
    network = RoadNetwork()
    copy_network(network, parts_i, (0.0, 0.0), IX)
    # the roundabout's east arm ends where the intersection's west arm starts
    west_start = parts_i.get_lane(("o1", "ir1", 0)).start
    east_end = parts_r.get_lane(("exs", "exr", 0)).end
    copy_network(network, parts_r, west_start - east_end, RB, {"exr": IX + "o1", "eer": IX + "x1"})
    # the merge's motorway lane 0 starts where the intersection's east exit ends
    east_exit_end = parts_i.get_lane(("il3", "x3", 0)).end
    motorway_start = parts_m.get_lane(("a", "b", 0)).start
    copy_network(network, parts_m, east_exit_end - motorway_start, MG, {"a": IX + "x3"})
    return network


def make_routes(network: RoadNetwork) -> tuple[Route, ...]:
    """Every entry road to every exit node it reaches but its own arm's (module docstring)."""
    routes: list[Route] = []
    for first, second in ENTRIES:
        for goal in EXITS:
            if _arm(goal) == _arm(first):
                continue
            path = network.shortest_path(second, goal)
            if not path:
                continue
            routes.append(route_along(network, [first, *path]))
    return tuple(routes)


def carriageways() -> tuple[tuple[str, str], ...]:
    """The roads the density is counted on (module docstring)."""
    roads = [
        *intersection.arms(IX),
        *roundabout.carriageways(RB),
        *merge.carriageways(MG),
    ]
    rename = {
        (RB + "eer", RB + "ees"): (IX + "x1", RB + "ees"),
        (MG + "a", MG + "b"): (IX + "x3", MG + "b"),
    }
    return tuple(rename.get(road, road) for road in roads)


class TownScenario(NetworkScenario):
    """The town (module docstring)."""

    name = "town"

    def build_layout(self) -> Layout:
        network = make_network()
        return Layout(
            network=network,
            routes=make_routes(network),
            carriageways=carriageways(),
            connectors=intersection.connectors(network, IX),
        )


SCENARIO = TownScenario()

__all__ = [
    "ENTRIES",
    "EXITS",
    "INTERSECTION_ARM_M",
    "MOTORWAY_END_X_M",
    "ROUNDABOUT_ARM_M",
    "SCENARIO",
    "TownScenario",
    "carriageways",
    "make_network",
    "make_routes",
]
