"""Typed configuration of socialrow's environments.

Everything highway-env needs is derived from :class:`EnvConfig` where highway-env is called,
so a misspelt option raises instead of vanishing into a nested dict.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

from highway_env.road.lane import StraightLane
from highway_env.vehicle.kinematics import Vehicle

from socialrow.envs.densities import parse_density
from socialrow.metrics.arow import ArowConfig
from socialrow.metrics.rewards import RewardWeights

VEHICLE_WIDTH_M = float(Vehicle.WIDTH)
"""Width of highway-env's vehicles [m]: the narrowest lane a road may have."""

Scenario = Literal["highway"]
SCENARIOS: tuple[str, ...] = ("highway",)


@dataclass(frozen=True)
class EnvConfig:
    """Configuration of a socialrow road world (units in brackets)."""

    scenario: Scenario = "highway"
    """Road layout; ``highway`` is a straight multi-lane motorway."""
    density_veh_km: float = 100.0
    """Traffic density kept on the simulated stretch [vehicles/km, all lanes]."""
    n_agents: int = 1
    """Number of controlled vehicles ``vehicle_0 … vehicle_{n-1}``."""
    lanes_count: int = 4
    """Number of lanes of the highway (lane 0 leftmost); also in every ``infos[agent]``."""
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
    fast_road: bool = True
    """Use socialrow's accelerated highway-env ``Road`` (identical trajectories) when available."""
    arow: ArowConfig = field(default_factory=ArowConfig)
    """A_ROW geometry: maximum deceleration, density coefficient, box form."""
    reward: RewardWeights = field(default_factory=RewardWeights)
    """Weights of the SCE reward terms r_v, r_c, r_s, r_d, r_t (paper eq. 9–13)."""

    def __post_init__(self) -> None:
        if self.scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {self.scenario!r}: use one of {SCENARIOS}")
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
        if self.total_vehicles < self.n_agents:
            raise ValueError(
                f"density {self.density_veh_km:g} veh/km on a {self.stretch_m:g} m stretch gives "
                f"{self.total_vehicles} vehicles, fewer than n_agents={self.n_agents}"
            )
        per_lane_gap = self.stretch_m * self.lanes_count / max(self.total_vehicles, 1)
        if per_lane_gap < 8.0:
            raise ValueError(
                f"density {self.density_veh_km:g} veh/km over {self.lanes_count} lanes leaves "
                f"{per_lane_gap:.1f} m per vehicle and lane: too dense to place 5 m cars"
            )

    @property
    def total_vehicles(self) -> int:
        """Vehicles on the simulated stretch, agents included."""
        return round(self.density_veh_km * self.stretch_m / 1000.0)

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
            options["density_veh_km"] = parse_density(options.pop("density"))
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
        return cls(**options)
