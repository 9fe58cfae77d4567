"""Single-ego gymnasium environments: ``gymnasium.make("socialrow/<scenario>-v0")``.

=================  ==========================================================================
Ids                ``socialrow/<scenario>-v0`` for every name in :data:`~socialrow.envs.SCENARIOS`
Ego                ``vehicle_0`` of ``parallel_env(n_agents=1, ...)``; all other traffic is NPCs
Action             ``action="hierarchical"`` (default): the parallel env's
                   ``Dict(maneuver=Discrete(3), control=Box([-0.5, -5], [0.5, 5]))``;
                   ``action="flat"``: :data:`FLAT_ACTION_SPACE`, ``Box(-1, 1, (3,), float32)``
                   mapped by :func:`flat_to_action`
Observation        the parallel env's ``Box(-inf, inf, (1 + K, 10), float32)`` (Table I)
Reward             the ego's SCE reward (paper eq. 9–13)
Ends               the ego's own termination (collision, off road, arrival) and truncation
                   (``duration_s``); no ``TimeLimit`` is added on top
Info               the ego's live metrics (``arow_box``, ``row_violations``, ``thw_s``,
                   ``ttc_s``, …, see :data:`~socialrow.envs.highway.INFO_KEYS`); on the last
                   step also ``episode_metrics``: the Table IV summary as a dict
=================  ==========================================================================

Importing :mod:`socialrow.envs` registers the ids, so does the module prefix
``gymnasium.make("socialrow.envs:socialrow/highway-v0")`` in a fresh interpreter.
:func:`register_envs` is also the hook that the ``gymnasium.envs`` entry point names (gymnasium
0.26–0.29 call it at import; gymnasium ≥ 1.0 no longer reads that group).

Every keyword of ``gymnasium.make`` reaches :func:`~socialrow.envs.parallel_env`:
``density``, ``engine`` and any :class:`~socialrow.envs.EnvConfig` field (``duration_s``,
``lanes_count``, …); ``n_agents`` is fixed at 1.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from socialrow.agents.base import Action, make_action
from socialrow.envs.densities import DensitySpec
from socialrow.envs.scenarios import SCENARIOS
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD

ACTION_KINDS: tuple[str, ...] = ("hierarchical", "flat")
"""Values of the ``action`` keyword."""

FLAT_ACTION_SPACE = spaces.Box(-1.0, 1.0, (3,), np.float32)
"""The ``action="flat"`` space; :func:`flat_to_action` says what each component means."""

MANEUVER_THRESHOLD = 1.0 / 3.0
"""``|flat[0]|`` above which the flat action requests a lane change."""


def flat_to_action(flat: np.ndarray) -> Action:
    """Map a flat action in ``[-1, 1]³`` to socialrow's hierarchical action.

    The one mapping of the flat action, used by the ``action="flat"`` env and by
    :class:`socialrow.agents.sb3.SB3Agent`. Each component is first clipped to ``[-1, 1]``;
    then

    * ``flat[0]`` picks the maneuver by thirds: ``< -1/3`` → 0 (left lane change),
      ``[-1/3, 1/3]`` → 1 (keep lane), ``> 1/3`` → 2 (right lane change);
    * ``flat[1] · 0.5`` is the steering offset [rad] (``control[0]``, range ±0.5);
    * ``flat[2] · 5`` is the acceleration [m/s²] (``control[1]``, range ±5).

    Args:
        flat: (3,) numbers; a NaN raises.

    Returns:
        ``{"maneuver": 0|1|2, "control": float32 [steering_rad, acceleration_mps2]}``.

    Raises:
        ValueError: for a shape other than (3,) or a non-finite component.
    """
    values = np.asarray(flat, dtype=np.float64).reshape(-1)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"a flat action is 3 finite numbers in [-1, 1], got {flat!r}")
    values = np.clip(values, -1.0, 1.0)
    if values[0] < -MANEUVER_THRESHOLD:
        maneuver = 0
    elif values[0] > MANEUVER_THRESHOLD:
        maneuver = 2
    else:
        maneuver = 1
    return make_action(
        maneuver,
        steering_rad=float(values[1]) * STEERING_BOUND_RAD,
        acceleration_mps2=float(values[2]) * ACCELERATION_BOUND_MPS2,
    )


class SocialRowEnv(gymnasium.Env[np.ndarray, Any]):
    """One ego vehicle among socialrow's traffic as a ``gymnasium.Env`` (module docstring).

    Args:
        scenario: road layout; one of :data:`~socialrow.envs.SCENARIOS`.
        density: ``low``/``medium``/``high`` (60/100/150 vehicles/km, all lanes) or vehicles
            per km.
        action: ``"hierarchical"`` (the Dict action) or ``"flat"`` (:data:`FLAT_ACTION_SPACE`).
        render_mode: ``None`` or ``"rgb_array"`` (frames of (H, W, 3) uint8).
        engine: ``"highway-env"`` or ``"vectorized"``.
        **config: any other :class:`~socialrow.envs.EnvConfig` field; an unknown name raises
            ``TypeError``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 - Env declares it

    def __init__(
        self,
        scenario: str = "highway",
        density: DensitySpec = "medium",
        action: str = "hierarchical",
        render_mode: str | None = None,
        engine: str | None = None,
        **config: Any,
    ) -> None:
        from socialrow.envs import parallel_env  # the package imports this module first

        if action not in ACTION_KINDS:
            raise ValueError(f"unknown action {action!r}: use one of {ACTION_KINDS}")
        if "n_agents" in config:
            raise TypeError("socialrow's gymnasium envs drive one ego: n_agents is fixed at 1")
        self.parallel = parallel_env(
            scenario=scenario,
            density=density,
            n_agents=1,
            render_mode=render_mode,
            engine=engine,
            **config,
        )
        """The underlying one-agent PettingZoo env (``road``, ``episode_metrics``, …)."""
        self.ego = self.parallel.possible_agents[0]
        self.action_kind = action
        self.render_mode = render_mode
        self.observation_space = self.parallel.observation_space(self.ego)
        self.action_space = (
            FLAT_ACTION_SPACE if action == "flat" else self.parallel.action_space(self.ego)
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; a seed reseeds the traffic, None continues its generator."""
        super().reset(seed=seed)
        observations, infos = self.parallel.reset(seed=seed, options=options)
        return observations[self.ego], infos[self.ego]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance 0.1 s with the ego's action (of :attr:`action_space`)."""
        if self.ego not in self.parallel.agents:
            raise RuntimeError("the episode has ended: call reset() before step()")
        if self.action_kind == "flat":
            action = flat_to_action(action)
        observations, rewards, terminations, truncations, infos = self.parallel.step(
            {self.ego: action}
        )
        info = dict(infos[self.ego])
        terminated, truncated = bool(terminations[self.ego]), bool(truncations[self.ego])
        if terminated or truncated:
            info["episode_metrics"] = self.parallel.episode_metrics[self.ego].as_dict()
        return observations[self.ego], float(rewards[self.ego]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) uint8 with the A_ROW boxes (``render_mode="rgb_array"``)."""
        return self.parallel.render()

    def close(self) -> None:
        """Release the renderer."""
        self.parallel.close()


def env_id(scenario: str) -> str:
    """The gymnasium id of a scenario: ``socialrow/<scenario>-v0``."""
    return f"socialrow/{scenario}-v0"


def register_envs() -> None:
    """Register ``socialrow/<scenario>-v0`` for every scenario (idempotent).

    No ``max_episode_steps``: the env truncates itself after ``duration_s``.
    """
    for scenario in SCENARIOS:
        if env_id(scenario) not in gymnasium.registry:
            gymnasium.register(
                id=env_id(scenario),
                entry_point=SocialRowEnv,
                kwargs={"scenario": scenario},
            )


__all__ = [
    "ACTION_KINDS",
    "FLAT_ACTION_SPACE",
    "MANEUVER_THRESHOLD",
    "SocialRowEnv",
    "env_id",
    "flat_to_action",
    "register_envs",
]
