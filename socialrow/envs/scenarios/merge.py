"""The ``merge`` scenario: a two-lane motorway with an on-ramp and its acceleration lane.

Road: highway-env's ``merge-v0`` (``MergeEnv._make_road``, reused as it is: two 4 m lanes
``a → b → c → d`` along +x, lane 0 at y = 0 and lane 1 at y = 4; the ramp ``j → k`` at
y = 14.5, the 80 m sine ``k → b`` that converges beside the motorway, and the 80 m acceleration
lane ``b → c`` lane 2 at y = 8; 20 m/s limit), with its straight ends cut: the motorway from the
start of the converging section (x = 150 m, so ``a → b`` is 80 m) to 60 m past the acceleration
lane's end (x = 370 m), the ramp's straight to its last 30 m. merge-v0's obstacle at the end of
the acceleration lane is not put on the road (it is invisible to the agents' observation of
vehicles): a vehicle that reaches the end of the acceleration lane is steered into lane 1 by
highway-env's ``next_lane``. Right of way: the motorway lanes (``a → b``, ``b → c`` lanes 0–1,
``c → d``) have priority 1, the ramp (``j → k``, ``k → b``, ``b → c`` lane 2) 0, so merging
vehicles yield.

Routes: each motorway lane start to end in its own lane, and the ramp to the motorway's end
(through the acceleration lane into lane 1): 3. Density counts the motorway (80 + 80 + 60 m,
its lanes once, the acceleration lane with it) and the ramp (30 + 80 m): 330 m, so low / medium
/ high (60 / 100 / 150 veh/km) are 20 / 33 / 50 vehicles; the road holds at most 63
(:data:`~.network.MIN_SPACING_M` apart).
"""

from __future__ import annotations

from highway_env.envs.merge_env import MergeEnv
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

MAINLINE_START_X_M = 150.0
"""Where the motorway starts [m] (merge-v0: 0; the converging section starts here)."""
MAINLINE_END_X_M = 370.0
"""Where the motorway ends [m] (merge-v0: 460)."""
RAMP_START_X_M = 120.0
"""Where the on-ramp starts [m] (merge-v0: 0)."""
MAINLINE_ROADS: tuple[tuple[str, str], ...] = (("a", "b"), ("b", "c"), ("c", "d"))
RAMP_ROADS: tuple[tuple[str, str], ...] = (("j", "k"), ("k", "b"))
ACCELERATION_LANE = ("b", "c", 2)
"""The acceleration lane (on the motorway's ``b → c`` road, but a ramp lane for priority)."""
MAINLINE_PRIORITY, RAMP_PRIORITY = 1, 0


def make_network(mainline_end_x_m: float = MAINLINE_END_X_M) -> RoadNetwork:
    """merge-v0's network, cut (the motorway to ``mainline_end_x_m`` [m]) and with priorities
    (module docstring)."""
    network = highway_env_network(MergeEnv)
    for lane_id in (0, 1):
        ab = network.get_lane(("a", "b", lane_id))
        replace_lane(network, ("a", "b", lane_id), trimmed(ab, MAINLINE_START_X_M, ab.length))
        cd = network.get_lane(("c", "d", lane_id))
        replace_lane(network, ("c", "d", lane_id), trimmed(cd, 0.0, mainline_end_x_m - cd.start[0]))
    jk = network.get_lane(("j", "k", 0))
    replace_lane(network, ("j", "k", 0), trimmed(jk, RAMP_START_X_M, jk.length))
    set_priority(network, MAINLINE_ROADS, MAINLINE_PRIORITY)
    set_priority(network, RAMP_ROADS, RAMP_PRIORITY)
    network.get_lane(ACCELERATION_LANE).priority = RAMP_PRIORITY
    return network


def make_routes(network: RoadNetwork, prefix: str = "", end: str = "d") -> tuple[Route, ...]:
    """Motorway lanes 0 and 1 from ``a`` to ``end``, and the ramp from ``j`` to ``end``."""
    return (
        shortest_route(network, f"{prefix}a", end, 0),
        shortest_route(network, f"{prefix}a", end, 1),
        shortest_route(network, f"{prefix}j", end, 0),
    )


def carriageways(prefix: str = "") -> tuple[tuple[str, str], ...]:
    """The motorway's and the ramp's roads (the street counted for the density)."""
    return tuple((prefix + f, prefix + t) for f, t in (*MAINLINE_ROADS, *RAMP_ROADS))


class MergeScenario(NetworkScenario):
    """The on-ramp merge (module docstring)."""

    name = "merge"

    def build_layout(self) -> Layout:
        network = make_network()
        return Layout(network=network, routes=make_routes(network), carriageways=carriageways())


SCENARIO = MergeScenario()

__all__ = [
    "ACCELERATION_LANE",
    "MAINLINE_END_X_M",
    "MAINLINE_PRIORITY",
    "MAINLINE_ROADS",
    "MAINLINE_START_X_M",
    "RAMP_PRIORITY",
    "RAMP_ROADS",
    "RAMP_START_X_M",
    "SCENARIO",
    "MergeScenario",
    "carriageways",
    "make_network",
    "make_routes",
]
