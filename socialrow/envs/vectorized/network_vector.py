"""B worlds of a network scenario behind :class:`~.vector.VectorEnv`'s batched API.

``vector_env(num_worlds, scenario="merge" | "intersection" | "roundabout" | "town", …)``:
the same arrays, shapes, auto-reset and ``info`` keys as the highway's
:class:`~.vector.VectorEnv` (see its module docstring). The worlds step together
(:meth:`GraphWorld.step <socialrow.envs.vectorized.graph_world.GraphWorld.step>`: one
compiled pass); each world's traffic and episode layer
(:class:`~.network_env.NetworkWorldEpisode`) run world by world, except the metrics layer —
A_ROW events, priority verdicts, path leaders, the recorder and PET's inputs — which runs once
per step for all worlds (:class:`~.network_row_layer.NetworkRowLayer`, equal to the per-world
layer event for event; ``per_world = True`` runs each world's own ``RoadMetrics`` instead).
World ``b`` is seeded with ``seed + b`` at :meth:`NetworkVectorEnv.reset` and draws its later
episodes from its own generator — world ``b``'s episodes are those of
``parallel_env(..., engine="vectorized")`` reset first with ``seed + b`` and then without a
seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from socialrow.envs.config import EnvConfig
from socialrow.envs.observation import N_FEATURES
from socialrow.envs.scenarios import get_scenario
from socialrow.envs.vectorized.graph_traffic import TrafficTables
from socialrow.envs.vectorized.network_env import NetworkWorldEpisode, make_graph_world
from socialrow.envs.vectorized.network_row_layer import NetworkRowLayer
from socialrow.envs.vectorized.vector import empty_info, fill_info, parse_actions, zeros_obs
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD


class NetworkVectorEnv:
    """B worlds of one network-scenario configuration (see the module docstring).

    Args:
        config: the environment configuration (``n_agents`` agents in every world).
        num_worlds: B.
        seed: seed of world 0 (world b gets ``seed + b``); None draws fresh entropy.
    """

    per_world = False
    """Run each world's own ``RoadMetrics`` (tracker and priority verdicts world by world)
    instead of the batched :attr:`row` layer: the reference of the batched layer's tests;
    set (on the class or the instance) before :meth:`reset`."""

    def __init__(
        self, config: EnvConfig, num_worlds: int, seed: int | None = None, metrics: bool = True
    ) -> None:
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be at least 1, got {num_worlds}")
        self.config = config
        self.metrics = metrics
        """True: the whole metrics layer in every world (A_ROW events, priority verdicts, PET,
        episode metrics); False: the episode layer without it (:class:`LeanRoadMetrics`: r_d =
        0, violation counts 0, zero A_ROW boxes, no PET, no intention slots, episode metrics
        ``None``), as the highway's ``VectorEnv(metrics=False)``."""
        self.num_worlds = num_worlds
        self.n_agents = config.n_agents
        self.agent_names = [f"vehicle_{i}" for i in range(config.n_agents)]
        self.world = make_graph_world(config, num_worlds)
        traffic = TrafficTables.for_scenario(get_scenario(config.scenario), self.world.lanes)
        self.episodes = [
            NetworkWorldEpisode(self.world, b, config, self.agent_names, traffic)
            for b in range(num_worlds)
        ]
        self.row = NetworkRowLayer(
            self.world, config, priorities=get_scenario(config.scenario).has_priorities
        )
        """The metrics layer of every world (unless :attr:`per_world` or ``metrics=False``)."""
        self._batched = False
        """Whether :attr:`row` serves the worlds' episodes (decided at :meth:`reset`)."""
        self._seed = seed
        self._rngs: list[np.random.Generator] = []
        self.on_world_done: Callable[[int], None] | None = None
        """Called with ``b`` when world ``b`` has finished, before its auto-reset."""
        bound = np.array([STEERING_BOUND_RAD, ACCELERATION_BOUND_MPS2], dtype=np.float32)
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, (1 + config.observed_vehicles, N_FEATURES), np.float32
        )
        """The space of one agent's observation."""
        self.single_action_space = spaces.Dict(
            {"maneuver": spaces.Discrete(3), "control": spaces.Box(-bound, bound, dtype=np.float32)}
        )
        """The space of one agent's action."""

    def set_intention_model(self, model: Any) -> None:
        """Attach a model filling the intention slots SI_i in every world (None detaches).

        Raises:
            ValueError: with ``metrics=False`` (no intention slots, as on the highway).
        """
        if model is not None and not self.metrics:
            raise ValueError("intention models need the per-world snapshots of metrics=True")
        for episode in self.episodes:
            episode.intention = model

    def reset(
        self, seed: int | None = None, seeds: Sequence[int] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Spawn every world afresh; world b from ``seed + b`` (default: the constructor's
        seed), or from ``seeds[b]`` when given.

        Raises:
            ValueError: when ``seeds`` does not hold one seed per world.
        """
        if seeds is not None:
            if len(seeds) != self.num_worlds:
                raise ValueError(f"seeds holds {len(seeds)} seeds for {self.num_worlds} worlds")
            world_seeds: list[int | None] = [int(s) for s in seeds]
        else:
            base = seed if seed is not None else self._seed
            world_seeds = [None if base is None else base + b for b in range(self.num_worlds)]
        self._rngs = [gymnasium.utils.seeding.np_random(s)[0] for s in world_seeds]
        self._batched = self.metrics and not self.per_world
        for episode in self.episodes:
            episode.row = self.row if self._batched else None
            episode.lean = not self.metrics
        obs = self._zeros_obs()
        info = self._empty_info()
        for b in range(self.num_worlds):
            self._reset_world(b, obs, info)
        info["active"][:] = True
        return obs, info

    def step(
        self, actions: dict[str, Any] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world by one step, resetting the worlds that finish (the outputs of
        :meth:`VectorEnv.step <socialrow.envs.vectorized.vector.VectorEnv.step>`)."""
        if not self._rngs:
            raise RuntimeError("call reset() before step()")
        maneuver, control = parse_actions(actions, self.num_worlds, self.n_agents)
        b_count, a_count = self.num_worlds, self.n_agents
        active = np.zeros((b_count, a_count), dtype=bool)
        for b, episode in enumerate(self.episodes):
            live = set(episode.agents)
            commands = {}
            for i, agent in enumerate(self.agent_names):
                if agent in live:
                    active[b, i] = True
                    commands[agent] = {"maneuver": int(maneuver[b, i]), "control": control[b, i]}
            episode.command(commands)
        self.world.step()
        if self._batched:  # every world's traffic and frame, then the layer once for all
            for episode in self.episodes:
                episode.advance()
            self.row.update(
                np.ones(b_count, dtype=bool),
                [episode.frame for episode in self.episodes],
                np.array([episode.time_s for episode in self.episodes]),
                np.array([episode.offroad for episode in self.episodes]),
            )
        obs = self._zeros_obs()
        reward = np.zeros((b_count, a_count))
        terminated = np.zeros((b_count, a_count), dtype=bool)
        truncated = np.zeros((b_count, a_count), dtype=bool)
        info = self._empty_info()
        info["active"] = active
        for b, episode in enumerate(self.episodes):
            o, r, te, tr, inf = episode.respond() if self._batched else episode.after_step()
            for agent, value in r.items():
                i = self.agent_names.index(agent)
                obs[b, i] = o[agent]
                reward[b, i] = value
                terminated[b, i] = te[agent]
                truncated[b, i] = tr[agent]
                fill_info(info, b, i, inf[agent])
                if te[agent] or tr[agent]:
                    info["episodes"].append(
                        {
                            "world": b,
                            "agent": agent,
                            "metrics": episode.episode_metrics.get(agent),  # lean: None
                        }
                    )
            if not episode.agents:
                info["final_obs"][b] = obs[b]
                info["reset"][b] = True
                if self.on_world_done is not None:
                    self.on_world_done(b)
                self._reset_world(b, obs, None)
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _reset_world(self, b: int, obs: np.ndarray, info: dict[str, Any] | None) -> None:
        o, inf = self.episodes[b].reset(self._rngs[b])
        for i, agent in enumerate(self.agent_names):
            obs[b, i] = o[agent]
            if info is not None:
                fill_info(info, b, i, inf[agent])

    def _zeros_obs(self) -> np.ndarray:
        return zeros_obs(self.num_worlds, self.n_agents, self.single_observation_space.shape)

    def _empty_info(self) -> dict[str, Any]:
        return empty_info(self.num_worlds, self.n_agents, self.single_observation_space.shape)


__all__ = ["NetworkVectorEnv"]
