"""The ``intersection`` scenario: a four-way intersection of a major and a minor road.

Road: highway-env's ``intersection-v0`` (``IntersectionEnv._make_road``, reused as it is: a
one-lane road each way on every arm, right turns of radius 9 m, left turns of 13 m, 10 m/s speed
limit), its four arms cut from 100 m to :data:`ARM_M` (the last :data:`ARM_M` of each incoming
lane before the junction, the first :data:`ARM_M` of each outgoing lane). Nodes: ``o0 … o3`` the
outer ends of the arms' incoming lanes (0 south, 1 west, 2 north, 3 east), ``ir*``/``il*`` the
junction's entry and exit points, ``x0 … x3`` the outer ends of the outgoing lanes. (In
intersection-v0 an outgoing lane ends at the node ``o*`` its arm's incoming lane starts from,
so highway-env's ``next_lane`` turns a vehicle at the end of its route back into the incoming
lane, against the traffic there; socialrow ends it at its own dead-end node.) Right of way:
intersection-v0's own lane priorities — 3 for the horizontal (west–east, major) road straight
and right, 2 for its left turns, 1 for the vertical (minor) road straight and right, 0 for its
left turns — except on the outgoing lanes, which all get the top priority (3): traffic that has
left the junction yields to nobody (intersection-v0 gives them 1 or 3 by construction order).

Routes: every entry to every other arm (right, straight, left): 12. Density counts the four arms
(a street's two directions once, the junction's connectors not): 4 × 60 m = 240 m, so low /
medium / high (60 / 100 / 150 veh/km) are 14 / 24 / 36 vehicles; the road holds at most 48
(:data:`~.network.MIN_SPACING_M` apart).
"""

from __future__ import annotations

from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.road.road import RoadNetwork

from socialrow.envs.scenarios.network import (
    Layout,
    NetworkScenario,
    Route,
    highway_env_network,
    replace_lane,
    set_priority,
    shortest_route,
    trimmed,
)

ARM_M = 60.0
"""Length of each arm, junction to outer end [m] (intersection-v0: 100 m)."""
CORNERS = 4
"""Arms, counter-clockwise from the south one."""


def make_network(arm_m: float = ARM_M) -> RoadNetwork:
    """intersection-v0's network with arms of ``arm_m`` [m] (module docstring)."""
    network = highway_env_network(IntersectionEnv)
    for corner in range(CORNERS):
        incoming = (f"o{corner}", f"ir{corner}", 0)
        lane = network.get_lane(incoming)
        replace_lane(network, incoming, trimmed(lane, lane.length - arm_m, lane.length))
        outgoing = network.graph[f"il{corner}"].pop(f"o{corner}")
        network.graph[f"il{corner}"][f"x{corner}"] = [trimmed(outgoing[0], 0.0, arm_m)]
    # Leaving traffic never yields: intersection-v0 gives an outgoing lane the priority of the
    # arm its loop iteration builds next (1 or 3), so a car that has crossed onto a minor
    # road's exit "yields" there to crossing traffic behind it and stops (and is rear-ended).
    top = max(lane.priority for tos in network.graph.values() for ls in tos.values() for lane in ls)
    set_priority(network, exits(), top)
    return network


def exits(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """The outgoing road of each arm (``il*`` → ``x*``)."""
    return tuple((f"{prefix}il{c}", f"{prefix}x{c}") for c in range(CORNERS))


def make_routes(network: RoadNetwork, prefix: str = "") -> tuple[Route, ...]:
    """Every entry ``o{i}`` to every other arm's exit ``x{j}``: 12 routes."""
    return tuple(
        shortest_route(network, f"{prefix}o{i}", f"{prefix}x{j}")
        for i in range(CORNERS)
        for j in range(CORNERS)
        if i != j
    )


def arms(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """The incoming road of each arm (the street counted for the density)."""
    return tuple((f"{prefix}o{c}", f"{prefix}ir{c}") for c in range(CORNERS))


def connectors(network: RoadNetwork, prefix: str = "") -> frozenset[tuple[str, str]]:
    """The junction's connector roads (``ir*`` → ``il*``)."""
    return frozenset(
        (f, t)
        for f, to_dict in network.graph.items()
        for t in to_dict
        if f.startswith(prefix + "ir") and t.startswith(prefix + "il")
    )


class IntersectionScenario(NetworkScenario):
    """The four-way intersection (module docstring)."""

    name = "intersection"

    def build_layout(self) -> Layout:
        network = make_network()
        return Layout(
            network=network,
            routes=make_routes(network),
            carriageways=arms(),
            connectors=connectors(network),
        )


SCENARIO = IntersectionScenario()

__all__ = [
    "ARM_M",
    "CORNERS",
    "SCENARIO",
    "IntersectionScenario",
    "arms",
    "connectors",
    "exits",
    "make_network",
    "make_routes",
]
