"""PettingZoo environments on highway-env's road world.

>>> from socialrow.envs import parallel_env
>>> env = parallel_env(scenario="highway", density="medium", n_agents=2, seed=0)
>>> observations, infos = env.reset(seed=0)

``parallel_env`` gives the parallel form, ``env`` the AEC form (PettingZoo's convention).
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from socialrow.envs.config import SCENARIOS, EnvConfig
from socialrow.envs.densities import DENSITY_PRESETS, density_label, parse_density
from socialrow.envs.highway import HighwayParallelEnv


def parallel_env(
    scenario: str = "highway",
    density: str | float = "medium",
    n_agents: int = 1,
    render_mode: str | None = None,
    seed: int | None = None,
    **config: Any,
) -> HighwayParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``n_agents`` controlled vehicles among NPC traffic.

    Args:
        scenario: road layout; one of :data:`SCENARIOS`.
        density: ``low``/``medium``/``high`` (60/100/150 vehicles/km, all lanes) or a number
            of vehicles per km.
        n_agents: controlled vehicles ``vehicle_0 …``.
        render_mode: ``None`` or ``"rgb_array"``.
        seed: default seed of the first ``reset()`` without one.
        **config: any other :class:`EnvConfig` field (``lanes_count``, ``duration_s``, …);
            an unknown name raises ``TypeError``.
    """
    cfg = EnvConfig.build(scenario=scenario, density=density, n_agents=n_agents, **config)
    return HighwayParallelEnv(cfg, render_mode=render_mode, seed=seed)


def env(**kwargs: Any) -> AECEnv:
    """The AEC form of :func:`parallel_env` (same arguments)."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = [
    "DENSITY_PRESETS",
    "SCENARIOS",
    "EnvConfig",
    "HighwayParallelEnv",
    "density_label",
    "env",
    "parallel_env",
    "parse_density",
]
