"""The ``roundabout`` scenario: a four-arm, two-lane roundabout.

Road: highway-env's ``roundabout-v0`` (``RoundaboutEnv._make_road``, reused as it is: a
two-lane ring of radii 20 and 24 m around (0, 0), driven counter-clockwise on screen, split at
the entry (``*e``) and exit (``*x``) points of the four arms south, east, north and west; on each
arm a 17 m sine entry lane into the ring's outer lane and a 17 m sine exit lane out of it, fed by
and feeding a straight road; 20 m/s limit), with the arms' straight roads cut from 127.5 m to
their first :data:`ARM_M` next to the ring. Nodes: ``ser → ses → se`` the south entry,
``sx → sxs → sxr`` the south exit, likewise ``e``, ``n``, ``w``. Right of way: the ring's lanes
and the exits have priority 1, the entry lanes 0, so entering vehicles yield to circulating ones
(and a vehicle that has left the ring does not yield to those still on it).

Routes: every entry to the exit of every other arm (first, second or third exit): 12. Density
counts the ring (its two lanes once: the inner lane, 125.7 m) and the four arms' straight roads
(their two directions once, 4 × 30 m; the 17 m sine entry and exit lanes between an arm and the
ring are counted as the junction's connectors, though vehicles are placed on them): 245.7 m, so
low / medium / high (60 / 100 / 150 veh/km) are 15 / 25 / 37 vehicles; the road holds at most
44 (:data:`~.network.MIN_SPACING_M` apart).
"""

from __future__ import annotations

from highway_env.envs.roundabout_env import RoundaboutEnv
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

ARM_M = 30.0
"""Length of each arm's straight road [m] (roundabout-v0: 127.5 m), beyond its 17 m sine."""
ARMS: tuple[str, ...] = ("s", "e", "n", "w")
"""The arms, in the ring's driving order."""
RING_NODES: tuple[str, ...] = ("se", "ex", "ee", "nx", "ne", "wx", "we", "sx")
"""The ring's nodes in driving order (entry ``*e`` and exit ``*x`` points)."""
RING_PRIORITY, ARM_PRIORITY = 1, 0


def ring_roads(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """The ring's roads, in driving order."""
    nodes = [prefix + n for n in RING_NODES]
    return tuple(zip(nodes, nodes[1:] + nodes[:1], strict=True))


def arm_roads(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """Every arm's entry and exit roads (straight and sine)."""
    return entry_roads(prefix) + exit_roads(prefix)


def entry_roads(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """Every arm's entry roads (straight and sine), the ones that yield to the ring."""
    return tuple(
        (prefix + f, prefix + t)
        for a in ARMS
        for f, t in ((f"{a}er", f"{a}es"), (f"{a}es", f"{a}e"))
    )


def exit_roads(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """Every arm's exit roads (sine and straight): leaving traffic keeps the ring's priority."""
    return tuple(
        (prefix + f, prefix + t)
        for a in ARMS
        for f, t in ((f"{a}x", f"{a}xs"), (f"{a}xs", f"{a}xr"))
    )


def make_network(arm_m: float = ARM_M) -> RoadNetwork:
    """roundabout-v0's network with arms of ``arm_m`` [m] and priorities (module docstring)."""
    network = highway_env_network(RoundaboutEnv)
    for a in ARMS:
        entry = (f"{a}er", f"{a}es", 0)
        lane = network.get_lane(entry)
        replace_lane(network, entry, trimmed(lane, lane.length - arm_m, lane.length))
        exit_ = (f"{a}xs", f"{a}xr", 0)
        replace_lane(network, exit_, trimmed(network.get_lane(exit_), 0.0, arm_m))
    set_priority(network, ring_roads() + exit_roads(), RING_PRIORITY)
    set_priority(network, entry_roads(), ARM_PRIORITY)
    return network


def make_routes(
    network: RoadNetwork, prefix: str = "", arms: tuple[str, ...] = ARMS
) -> tuple[Route, ...]:
    """Every arm's entry ``*er`` to every other arm's exit ``*xr``."""
    return tuple(
        shortest_route(network, f"{prefix}{a}er", f"{prefix}{b}xr")
        for a in arms
        for b in arms
        if a != b
    )


def carriageways(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """The ring and every arm's straight entry road (an arm's two directions counted once;
    the sine entry and exit lanes between an arm and the ring are the junction's connectors)."""
    entries = tuple((f"{prefix}{a}er", f"{prefix}{a}es") for a in ARMS)
    return ring_roads(prefix) + entries


class RoundaboutScenario(NetworkScenario):
    """The roundabout (module docstring)."""

    name = "roundabout"

    def build_layout(self) -> Layout:
        network = make_network()
        return Layout(network=network, routes=make_routes(network), carriageways=carriageways())


SCENARIO = RoundaboutScenario()

__all__ = [
    "ARMS",
    "ARM_M",
    "ARM_PRIORITY",
    "RING_NODES",
    "RING_PRIORITY",
    "SCENARIO",
    "RoundaboutScenario",
    "arm_roads",
    "carriageways",
    "entry_roads",
    "exit_roads",
    "make_network",
    "make_routes",
    "ring_roads",
]
