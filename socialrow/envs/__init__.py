"""PettingZoo environments on highway-env's road world.

>>> from socialrow.envs import parallel_env
>>> env = parallel_env(scenario="highway", density="medium", n_agents=2, seed=0)
>>> observations, infos = env.reset(seed=0)

``parallel_env`` gives the parallel form, ``env`` the AEC form (PettingZoo's convention).
``engine="vectorized"`` runs the same scenario on socialrow's array engine
(:mod:`socialrow.envs.vectorized`); ``vector_env`` steps many such worlds at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from socialrow.envs.config import EnvConfig
from socialrow.envs.densities import DENSITY_PRESETS, DensitySpec, density_label, parse_density
from socialrow.envs.gymnasium_env import SocialRowEnv, flat_to_action, register_envs
from socialrow.envs.highway import HighwayParallelEnv
from socialrow.envs.scenarios import SCENARIOS

if TYPE_CHECKING:
    from socialrow.envs.torchrl_batched import SocialRowTorchEnv, torchrl_env
    from socialrow.envs.vectorized import VectorEnv

ENGINES: tuple[str, ...] = ("vectorized", "highway-env")
"""World engines: socialrow's arrays (the default wherever they run) or highway-env's Python
objects (the reference: unmodified highway-env vehicles on a live ``env.road``)."""


def resolve_engine(engine: str | None, config: EnvConfig) -> str:
    """The engine that runs ``config``: ``engine`` as given, or for ``None`` the vectorized
    engine wherever it runs (everything but a highway density schedule), else highway-env.

    Raises:
        ValueError: for an unknown engine.
    """
    if engine is None:
        try:
            config.check_engine("vectorized")
        except ValueError:
            return "highway-env"
        return "vectorized"
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}: use one of {ENGINES}")
    return engine


def parallel_env(
    scenario: str = "highway",
    density: DensitySpec = "medium",
    n_agents: int = 1,
    render_mode: str | None = None,
    seed: int | None = None,
    engine: str | None = None,
    **config: Any,
) -> HighwayParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``n_agents`` controlled vehicles among NPC traffic.

    Args:
        scenario: road layout; one of :data:`SCENARIOS`.
        density: ``low``/``medium``/``high`` (60/100/150 vehicles/km, all lanes), a number
            of vehicles per km, or a schedule (``"60-150"`` or ``(t_s, veh/km)`` points).
        n_agents: controlled vehicles ``vehicle_0 …``.
        render_mode: ``None`` or ``"rgb_array"``.
        seed: default seed of the first ``reset()`` without one.
        engine: ``"vectorized"`` (highway-env's models on NumPy arrays, tested equal to the
            reference; same API, spaces and infos:
            :class:`~socialrow.envs.vectorized.VectorizedHighwayEnv` on the highway,
            :class:`~socialrow.envs.vectorized.network_env.VectorizedNetworkEnv` on the network
            scenarios) or ``"highway-env"`` (the reference: highway-env's ``Road`` and vehicle
            objects, ``env.road`` the live world, a user's own highway-env vehicle classes
            behave as highway-env defines them). ``None``: the vectorized engine wherever it
            runs (all but a density schedule on the highway), else highway-env.
        **config: any other :class:`EnvConfig` field (``lanes_count``, ``duration_s``, …);
            an unknown name raises ``TypeError``.
    """
    if engine is not None and engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}: use one of {ENGINES}")
    cfg = EnvConfig.build(scenario=scenario, density=density, n_agents=n_agents, **config)
    engine = resolve_engine(engine, cfg)
    if engine == "vectorized":
        cfg.check_engine(engine)
        if cfg.scenario != "highway":
            from socialrow.envs.vectorized.network_env import VectorizedNetworkEnv

            return VectorizedNetworkEnv(cfg, render_mode=render_mode, seed=seed)
        from socialrow.envs.vectorized import VectorizedHighwayEnv

        return VectorizedHighwayEnv(cfg, render_mode=render_mode, seed=seed)
    return HighwayParallelEnv(cfg, render_mode=render_mode, seed=seed)


def vector_env(
    num_worlds: int,
    n_agents: int = 1,
    density: DensitySpec = "medium",
    seed: int | None = None,
    scenario: str = "highway",
    metrics: bool = True,
    **config: Any,
) -> VectorEnv:
    """``num_worlds`` highway worlds stepped at once, with per-agent arrays and auto-reset.

    See :mod:`socialrow.envs.vectorized.vector` for the shapes and units of the arrays.

    Args:
        num_worlds: B, the number of worlds.
        n_agents: controlled vehicles per world.
        density: ``low``/``medium``/``high`` or vehicles per km (all lanes); constant on the
            vectorized engine.
        seed: world b is seeded with ``seed + b`` (None: fresh entropy).
        scenario: road layout: ``highway`` (:class:`~socialrow.envs.vectorized.VectorEnv`) or a
            network scenario
            (:class:`~socialrow.envs.vectorized.network_vector.NetworkVectorEnv`, the same
            arrays).
        metrics: True: the whole metrics layer, exactly as ``parallel_env``; False: no A_ROW
            tracking, priority verdicts or PET (r_d = 0, no violation counts, episode metrics
            ``None``).
        **config: any other :class:`EnvConfig` field.
    """
    cfg = EnvConfig.build(scenario=scenario, density=density, n_agents=n_agents, **config)
    cfg.check_engine("vectorized")
    if cfg.scenario != "highway":
        from socialrow.envs.vectorized.network_vector import NetworkVectorEnv

        return NetworkVectorEnv(cfg, num_worlds, seed=seed, metrics=metrics)  # type: ignore[return-value]
    from socialrow.envs.vectorized import VectorEnv

    return VectorEnv(cfg, num_worlds, seed=seed, metrics=metrics)


def env(**kwargs: Any) -> AECEnv:
    """The AEC form of :func:`parallel_env` (same arguments)."""
    return parallel_to_aec(parallel_env(**kwargs))


def __getattr__(name: str) -> Any:
    """``torchrl_env`` and ``SocialRowTorchEnv`` import torch and torchrl on first use only."""
    if name in ("torchrl_env", "SocialRowTorchEnv"):
        import importlib

        module = importlib.import_module("socialrow.envs.torchrl_batched")
        globals().update(torchrl_env=module.torchrl_env, SocialRowTorchEnv=module.SocialRowTorchEnv)
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


register_envs()  # gymnasium ids socialrow/<scenario>-v0 (gymnasium >= 1.0 reads no entry points)


__all__ = [
    "DENSITY_PRESETS",
    "ENGINES",
    "SCENARIOS",
    "EnvConfig",
    "HighwayParallelEnv",
    "SocialRowEnv",
    "SocialRowTorchEnv",
    "density_label",
    "env",
    "flat_to_action",
    "parallel_env",
    "parse_density",
    "register_envs",
    "resolve_engine",
    "torchrl_env",
    "vector_env",
]
