"""Scenarios: the road layouts socialrow simulates, one module each.

================  ===============================================================================
``highway``       straight multi-lane motorway, traffic kept in a window around the agents;
                  the only conflict is a lane change (:mod:`.highway`)
``merge``         two-lane motorway with an on-ramp and its acceleration lane: merge conflicts,
                  mainline over on-ramp (:mod:`.merge`)
``intersection``  four-way intersection of a major and a minor road, turns in every direction:
                  cross conflicts, major over minor, right before left on ties
                  (:mod:`.intersection`)
``roundabout``    four-arm roundabout: circulating traffic over entering traffic
                  (:mod:`.roundabout`)
``town``          socialrow's stand-in for CARLA Town 3: an intersection, a roundabout and an
                  on-ramp merge chained together, random routes through them (:mod:`.town`)
================  ===============================================================================

A scenario is a :class:`~.base.Scenario`: the highway-env road network, routes, spawning and
recycling at the network's entries to hold the density, the right-of-way rules of the road
(highway-env lane priorities) and arrival. The episode layer
(:mod:`socialrow.envs.episode`) is the same for all of them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from socialrow.envs.scenarios.base import Scenario

SCENARIOS: tuple[str, ...] = ("highway", "merge", "intersection", "roundabout", "town")
"""Names of the scenarios, for ``parallel_env(scenario=…)`` and ``--scenario``."""

_CACHE: dict[str, Scenario] = {}


def check_scenario(name: str) -> str:
    """``name`` if it is a scenario, else a one-line ``ValueError`` naming it and the choices."""
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}: use one of {', '.join(SCENARIOS)}")
    return name


def get_scenario(name: str) -> Scenario:
    """The :class:`~.base.Scenario` object of a scenario name (one shared instance per name).

    Raises:
        ValueError: for an unknown name.
    """
    check_scenario(name)
    scenario = _CACHE.get(name)
    if scenario is None:
        module = importlib.import_module(f"socialrow.envs.scenarios.{name}")
        scenario = module.SCENARIO
        _CACHE[name] = scenario
    return scenario


__all__ = ["SCENARIOS", "check_scenario", "get_scenario"]
