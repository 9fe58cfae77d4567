"""Typed configuration of socialrow's environments.

Everything highway-env needs is derived from :class:`EnvConfig` where highway-env is called,
so a misspelt option raises instead of vanishing into a nested dict.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from highway_env.road.lane import StraightLane
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.densities import DensityPoints, density_fields
from socialrow.envs.scenarios import check_scenario, get_scenario
from socialrow.metrics.arow import ArowConfig
from socialrow.metrics.rewards import RewardWeights

VEHICLE_WIDTH_M = float(Vehicle.WIDTH)
"""Width of highway-env's vehicles [m]: the narrowest lane a road may have."""

Scenario = Literal["highway", "merge", "intersection", "roundabout", "town"]


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of a socialrow road world (units in brackets)."""

    scenario: Scenario = "highway"
    """Road layout, one of :data:`~socialrow.envs.scenarios.SCENARIOS`; ``highway`` is a
    straight multi-lane motorway."""
    density_veh_km: float = 100.0
    """Traffic density at the start of the episode [vehicles/km of road, all lanes]; the
    vehicle count is this × :attr:`road_length_m` / 1000."""
    density_schedule: DensityPoints = ()
    """Time-varying density: ``(t_s, veh/km)`` points, times increasing from 0, linearly
    interpolated and held after the last (:meth:`density_at`); empty: constant
    ``density_veh_km``. ``density="60-150"`` builds a ramp over ``duration_s``."""
    n_agents: int = 1
    """Number of controlled vehicles ``vehicle_0 … vehicle_{n-1}``."""
    lanes_count: int = 4
    """Number of lanes of the ``highway`` scenario (lane 0 leftmost); the other scenarios have
    their own lane counts. ``infos[agent]`` carries the lane count of the agent's road."""
    lane_width_m: float = float(StraightLane.DEFAULT_WIDTH)
    """Width of every lane [m] (default: highway-env's ``StraightLane.DEFAULT_WIDTH``, 4 m); lane
    k's centre line is at ``y = k · lane_width_m``; also in every ``infos[agent]``."""
    speed_limit_mps: float = 20.0
    """Speed limit of every lane [m/s]; IDM target speeds are clipped to it."""
    stretch_m: float = 400.0
    """Length of the simulated stretch centred on the agents [m]; traffic is recycled inside it."""
    route_length_m: float = 500.0
    """Distance an agent must travel along the road to arrive [m]."""
    duration_s: float = 40.0
    """Episode length before truncation [s]."""
    dt_s: float = 0.1
    """Simulation and decision step [s] (10 Hz, as in the paper)."""
    npc_speed_range_mps: tuple[float, float] = (10.0, 18.0)
    """Range of NPC initial and IDM target speeds [m/s]."""
    agent_speed_range_mps: tuple[float, float] = (10.0, 18.0)
    """Range of agents' initial speeds [m/s] (the paper's ego desired speed range)."""
    observed_vehicles: int = 8
    """Surrounding vehicles in each observation (nearest first)."""
    observation_range_m: float = 100.0
    """Vehicles farther than this from the ego are not observed [m]."""
    arow: ArowConfig = field(default_factory=ArowConfig)
    """A_ROW geometry: maximum deceleration, density coefficient, box form."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Weights of the SCE reward terms r_v, r_c, r_s, r_d, r_t (paper eq. 9–13)."""

    def __post_init__(self) -> None:
        check_scenario(self.scenario)
        if self.n_agents < 1:
            raise ValueError(f"n_agents must be at least 1, got {self.n_agents}")
        if self.lanes_count < 1:
            raise ValueError(f"lanes_count must be at least 1, got {self.lanes_count}")
        for name in (
            "lane_width_m",
            "speed_limit_mps",
            "stretch_m",
            "route_length_m",
            "duration_s",
            "dt_s",
            "observation_range_m",
            "density_veh_km",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("npc_speed_range_mps", "agent_speed_range_mps"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(
                    f"{name} must be (low, high) with 0 <= low <= high, got {(lo, hi)}"
                )
        if not VEHICLE_WIDTH_M <= self.lane_width_m < float("inf"):
            raise ValueError(
                "lane_width_m must be finite and at least the vehicle width "
                f"{VEHICLE_WIDTH_M:g} m, got {self.lane_width_m}"
            )
        if self.observed_vehicles < 0:
            raise ValueError(f"observed_vehicles must be >= 0, got {self.observed_vehicles}")
        self._check_schedule()
        length_m = self.road_length_m
        where = (
            f"on a {length_m:g} m stretch"
            if self.scenario == "highway"
            else f"on the {self.scenario} road ({length_m:g} m)"
        )
        if self.total_vehicles < self.n_agents:
            raise ValueError(
                f"density {self.density_veh_km:g} veh/km {where} gives "
                f"{self.total_vehicles} vehicles, fewer than n_agents={self.n_agents}"
            )
        peak = max([self.density_veh_km, *(v for _, v in self.density_schedule)])
        most = self.vehicles_for(peak)
        if self.scenario == "highway":
            per_lane_gap = self.stretch_m * self.lanes_count / max(most, 1)
            if per_lane_gap < 8.0:
                raise ValueError(
                    f"density {peak:g} veh/km over {self.lanes_count} lanes leaves "
                    f"{per_lane_gap:.1f} m per vehicle and lane: too dense to place 5 m cars"
                )
        else:
            capacity = get_scenario(self.scenario).capacity(self)
            if most > capacity:
                raise ValueError(
                    f"density {peak:g} veh/km asks for {most} vehicles {where}, which holds "
                    f"at most {capacity}"
                )

    def _check_schedule(self) -> None:
        points = self.density_schedule
        if not points:
            return
        times = [t for t, _ in points]
        if times[0] != 0.0:
            raise ValueError(f"density schedule must start at t = 0 s, got {points!r}")
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError(f"density schedule times must increase, got {times!r}")
        for t, v in points:
            if not (np.isfinite(t) and np.isfinite(v) and v > 0):
                raise ValueError(
                    f"density schedule point ({t!r}, {v!r}): densities must be positive and "
                    "times finite"
                )
        if points[0][1] != self.density_veh_km:
            raise ValueError(
                f"density_veh_km {self.density_veh_km:g} must be the schedule's value at "
                f"t = 0 ({points[0][1]:g})"
            )

    def check_engine(self, engine: str) -> None:
        """Whether ``engine`` can run this configuration.

        Raises:
            ValueError: the vectorized engine's highway world keeps a fixed vehicle count, so
                it runs the highway at a constant density only; everything else (the network
                scenarios at any density, everything on ``highway-env``) runs.
        """
        if engine == "vectorized" and self.scenario == "highway" and self.density_schedule:
            raise ValueError(
                "the vectorized engine holds a constant density: a density schedule on the "
                "highway needs the highway-env engine"
            )

    @property
    def road_length_m(self) -> float:
        """Length of road the density is counted on [m] (the scenario's; ``highway``:
        ``stretch_m``)."""
        return float(get_scenario(self.scenario).road_length_m(self))

    def density_at(self, t_s: float) -> float:
        """The density wanted at time ``t_s`` of the episode [veh/km]: the schedule linearly
        interpolated (held after its last point), else ``density_veh_km``."""
        if not self.density_schedule:
            return self.density_veh_km
        times, values = zip(*self.density_schedule, strict=True)
        return float(np.interp(t_s, times, values))

    def vehicles_for(self, density_veh_km: float) -> int:
        """Vehicles on the road (agents included) at a density [veh/km]."""
        return round(density_veh_km * self.road_length_m / 1000.0)

    def vehicles_at(self, t_s: float) -> int:
        """Vehicles wanted on the road at time ``t_s`` [s] (:meth:`density_at`)."""
        return max(self.vehicles_for(self.density_at(t_s)), self.n_agents)

    @property
    def total_vehicles(self) -> int:
        """Vehicles on the road at the start, agents included."""
        return self.vehicles_for(self.density_veh_km)

    @property
    def max_steps(self) -> int:
        """Steps before truncation."""
        return round(self.duration_s / self.dt_s)

    @classmethod
    def build(cls, **options: Any) -> EnvConfig:
        """Build a config from keyword options, refusing unknown ones by name.

        ``density`` may be a preset name (``low``/``medium``/``high``) or a number; ``arow`` and
        ``reward`` may be given as dicts of their fields.
        """
        if "density" in options:
            duration = float(options.get("duration_s", cls.duration_s))
            options.update(density_fields(options.pop("density"), duration))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise TypeError(
                f"unknown environment option(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        if isinstance(options.get("arow"), dict):
            options["arow"] = ArowConfig(**options["arow"])
        if isinstance(options.get("reward"), dict):
            options["reward"] = RewardWeights(**options["reward"])
        for name in ("npc_speed_range_mps", "agent_speed_range_mps"):
            if name in options:
                options[name] = tuple(float(v) for v in options[name])
        if "density_schedule" in options:
            options["density_schedule"] = tuple(
                (float(t), float(v)) for t, v in options["density_schedule"]
            )
        return cls(**options)
