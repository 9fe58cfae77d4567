"""B highway worlds behind one batched API, auto-resetting, returning per-agent arrays.

>>> from socialrow.envs import vector_env
>>> venv = vector_env(num_worlds=64, n_agents=1, density="medium", seed=0)
>>> obs, info = venv.reset()                      # obs: (64, 1, 1 + K, 10) float32
>>> actions = {"maneuver": np.ones((64, 1), int), "control": np.zeros((64, 1, 2))}
>>> obs, reward, terminated, truncated, info = venv.step(actions)

Shapes (B worlds, A agents per world, K observed vehicles):

=====================  =========================  ==============================================
name                   shape, dtype               meaning
=====================  =========================  ==============================================
``obs``                (B, A, 1 + K, 10) float32  the Table I observation of every agent
                                                  (:mod:`socialrow.envs.observation`); zeros for
                                                  an agent that is not active
``reward``             (B, A) float64             the SCE reward (eq. 9–13); 0 when inactive
``terminated``         (B, A) bool                collision, off-road or arrival at this step
``truncated``          (B, A) bool                ``duration_s`` elapsed at this step
``info["active"]``     (B, A) bool                the agent was on the road during this step
                                                  (each agent reports ``terminated`` or
                                                  ``truncated`` once, then is inactive until its
                                                  world resets)
``info[key]``          (B, A) (``arow_box``:      the ``infos`` keys of the highway engine
                       (B, A, 4, 2))              (:data:`socialrow.envs.highway.INFO_KEYS`):
                                                  THW [s], TTC [s], speed [m/s], progress [m],
                                                  violation counts, reward terms …
``info["reset"]``      (B,) bool                  the world finished and was reset at this step:
                                                  its ``obs`` are the new episode's first ones
``info["final_obs"]``  (B, A, 1 + K, 10) float32  the last observations of the worlds that were
                                                  reset (zeros elsewhere)
``info["episodes"]``   list of dicts              one per agent episode that ended at this step:
                                                  ``world``, ``agent``, ``metrics``
                                                  (:class:`~socialrow.metrics.EpisodeMetrics`)
=====================  =========================  ==============================================

Actions: ``{"maneuver": (B, A) int in {0, 1, 2}, "control": (B, A, 2) [steering offset rad,
acceleration m/s²]}`` or a flat ``(B, A, 3)`` array ``[maneuver, steering, acceleration]``;
the semantics are :mod:`socialrow.envs.vehicles`'s. Actions of inactive agents are ignored.

A world resets when all its agents have finished (same-step auto-reset). World ``b`` is seeded
with ``seed + b`` at :meth:`VectorEnv.reset` and then draws its later episodes from its own
generator — world ``b``'s episodes are those of ``parallel_env(..., engine="vectorized")``
reset first with ``seed + b`` and then without a seed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from socialrow.envs.config import EnvConfig
from socialrow.envs.episode import INFO_KEYS
from socialrow.envs.observation import N_FEATURES
from socialrow.envs.vectorized.episode import IntentionModel, WorldEpisode
from socialrow.envs.vectorized.lean import LeanOutputs
from socialrow.envs.vectorized.row_layer import BatchedRowLayer
from socialrow.envs.vectorized.world import BatchedWorld
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD

_FLOAT_KEYS = tuple(k for k in INFO_KEYS if k != "arow_box")
_COUNT_KEYS = ("row_violations", "row_violations_suffered", "headway_intrusions")
"""The violation counts' info keys, in :meth:`ViolationTracker.count_arrays` order."""
_ROW_KEYS = frozenset((*_COUNT_KEYS, "arow_length_m"))
"""Float info keys of the A_ROW layer (not :class:`LeanOutputs`')."""


class VectorEnv:
    """B highway worlds of one configuration, stepped at once (see the module docstring).

    Args:
        config: the environment configuration (``n_agents`` agents in every world).
        num_worlds: B.
        seed: seed of world 0 (world b gets ``seed + b``); None draws fresh entropy.
        metrics: True runs the whole metrics layer (A_ROW boxes, violation events, r_d,
            violation counts, ``info["episodes"]`` metrics), exactly as ``parallel_env``, for
            all worlds at once (:class:`~.row_layer.BatchedRowLayer`; with an intention model
            attached, world by world); False computes everything but the A_ROW layer
            (:class:`~.lean.LeanOutputs`: r_d = 0, no violation counts, no A_ROW boxes, no
            intention slots, episode metrics ``None``), about 1.6× faster.
    """

    def __init__(
        self, config: EnvConfig, num_worlds: int, seed: int | None = None, metrics: bool = True
    ) -> None:
        self.config = config
        self.metrics = metrics
        self.num_worlds = num_worlds
        self.n_agents = config.n_agents
        self.agent_names = [f"vehicle_{i}" for i in range(config.n_agents)]
        self.world = BatchedWorld(config, num_worlds)
        self.episodes = [WorldEpisode(self.world, b, self.agent_names) for b in range(num_worlds)]
        self.lean = LeanOutputs(self.world)
        self._seed = seed
        self._rngs: list[np.random.Generator] = []
        self.row = BatchedRowLayer(self.world)
        """The A_ROW layer of every world (metrics=True without an intention model)."""
        self.per_world = False
        """Run the metrics world by world (:meth:`WorldEpisode.after_step`, the path of an
        intention model) even without an intention model: the reference of the batched layer's
        tests; set before :meth:`reset`."""
        self._batched = False
        """Whether :attr:`lean` and :attr:`row` follow every world (metrics=True without an
        intention model, decided at :meth:`reset`)."""
        self.on_world_done: Callable[[int], None] | None = None
        """Called with ``b`` when world ``b`` has finished, before its auto-reset: its
        :attr:`world` state is still the last step's (finished agents off the road), as
        ``parallel_env``'s ``env.road`` after the step that ended the episode."""
        bound = np.array([STEERING_BOUND_RAD, ACCELERATION_BOUND_MPS2], dtype=np.float32)
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, (1 + config.observed_vehicles, N_FEATURES), np.float32
        )
        """The space of one agent's observation."""
        self.single_action_space = spaces.Dict(
            {"maneuver": spaces.Discrete(3), "control": spaces.Box(-bound, bound, dtype=np.float32)}
        )
        """The space of one agent's action."""

    # ------------------------------------------------------------------ API
    def set_intention_model(self, model: IntentionModel | None) -> None:
        """Attach a model filling the intention slots SI_i in every world (None detaches).

        Raises:
            ValueError: with ``metrics=False``, which has no per-world snapshots to feed it.
        """
        if model is not None and not self.metrics:
            raise ValueError("intention models need the per-world snapshots of metrics=True")
        for episode in self.episodes:
            episode.intention = model
        if self._rngs and self._batched != (model is None):
            raise RuntimeError("attach or detach the intention model before reset()")

    def reset(
        self, seed: int | None = None, seeds: Sequence[int] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Spawn every world afresh; world b from ``seed + b`` (default: the constructor's
        seed), or from ``seeds[b]`` when given (e.g. the same traffic seeds for many policies).

        Returns:
            ``(obs, info)`` as in the module docstring (``info["active"]`` all True).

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
        obs = self._zeros_obs()
        info = self._empty_info()
        self._batched = self.metrics and not self.per_world and self.episodes[0].intention is None
        if self.metrics and not self._batched:
            for b in range(self.num_worlds):
                self._reset_world(b, obs, info)
        else:
            for b in range(self.num_worlds):
                self.world.reset_world(b, self._rngs[b])
                self.lean.reset_world(b)
                if self._batched:
                    self.row.reset_world(b)
            everywhere = np.ones(self.num_worlds, dtype=bool)
            arrays = self.lean.observe(everywhere)
            obs[:] = arrays["obs"]
            info.update(self.lean.state_infos(arrays))
            if self._batched:
                self._fill_row_info(info, self._row_update(everywhere, arrays), everywhere)
        info["active"][:] = True
        return obs, info

    def step(
        self, actions: dict[str, Any] | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance every world by one step, resetting the worlds that finish.

        Args:
            actions: see the module docstring.

        Returns:
            ``(obs, reward, terminated, truncated, info)`` as in the module docstring.
        """
        if not self._rngs:
            raise RuntimeError("call reset() before step()")
        maneuver, steering, acceleration = self._parse(actions)
        world = self.world
        active = world.state.alive[np.arange(self.num_worlds)[:, None], world.agent_slots]
        world.command(
            np.where(active, maneuver, world.maneuver),
            np.where(active, steering, world.steering_offset_rad),
            np.where(active, acceleration, world.acceleration_mps2),
        )
        world.step()
        if not self.metrics:
            return self._lean_step(active)
        if self._batched:
            return self._tracked_step(active)
        b_count, a_count = self.num_worlds, self.n_agents
        obs = self._zeros_obs()
        reward = np.zeros((b_count, a_count))
        terminated = np.zeros((b_count, a_count), dtype=bool)
        truncated = np.zeros((b_count, a_count), dtype=bool)
        info = self._empty_info()
        info["active"] = active
        for b, episode in enumerate(self.episodes):
            if not active[b].any():  # pragma: no cover - worlds reset as soon as they finish
                continue
            o, r, te, tr, inf = episode.after_step()
            for agent, value in r.items():
                i = self.agent_names.index(agent)
                obs[b, i] = o[agent]
                reward[b, i] = value
                terminated[b, i] = te[agent]
                truncated[b, i] = tr[agent]
                self._fill_info(info, b, i, inf[agent])
                if te[agent] or tr[agent]:
                    info["episodes"].append(
                        {"world": b, "agent": agent, "metrics": episode.episode_metrics[agent]}
                    )
            if not episode.agents:
                info["final_obs"][b] = obs[b]
                info["reset"][b] = True
                self._world_done(b)
                self._reset_world(b, obs, None)
        return obs, reward, terminated, truncated, info

    # ------------------------------------------------------------------ internals
    def _tracked_step(
        self, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`step` with ``metrics=True`` and no intention model: the observations,
        THW/TTC, r_v, r_c, r_s, r_t, terminations and state infos of all worlds at once
        (:class:`LeanOutputs`, the same values as :meth:`WorldEpisode.after_step`) and the
        A_ROW layer of all worlds at once (:class:`BatchedRowLayer`, the same values as
        :meth:`WorldEpisode.track`)."""
        lean, row, world = self.lean, self.row, self.world
        arrays = lean.observe(np.ones(self.num_worlds, dtype=bool))
        out = lean.rewards(arrays, active)
        stepping: np.ndarray = np.asarray(row.live.any(axis=1))
        tracked = self._row_update(stepping, arrays)
        r_d = tracked["r_d"]
        info = self._empty_info()
        info["active"] = active
        self._fill_row_info(info, tracked, stepping)
        finished = (out["terminated"] | out["truncated"]) & row.live
        arrived = out["arrived"] > 0.0
        for b, i in zip(*np.nonzero(finished), strict=True):
            metrics = row.finish(int(b), int(i), bool(arrived[b, i]))
            world.state.alive[b, world.agent_slots[b, i]] = False  # off the road
            info["episodes"].append(
                {"world": int(b), "agent": self.agent_names[i], "metrics": metrics}
            )
        # sce_reward's sum with the real r_d (LeanOutputs adds r_d = 0)
        total = 0 + out["r_v"] + out["r_c"] + out["r_s"] + r_d + out["r_t"]
        out["reward"] = np.where(active, total, 0.0)
        out["r_d"] = r_d
        obs = np.where(active[..., None, None], arrays["obs"], np.float32(0.0))
        for key in _FLOAT_KEYS:
            if key in out and key not in _ROW_KEYS:
                info[key] = np.where(active, out[key], 0.0)
        info["lanes_count"] = np.where(active, float(world.lanes_count), 0.0)
        info["lane_width_m"] = np.where(active, world.lane_width_m, 0.0)
        done_worlds: np.ndarray = stepping & ~row.live.any(axis=1)
        if done_worlds.any():
            info["final_obs"][done_worlds] = obs[done_worlds]
            info["reset"] = done_worlds
            for b in np.nonzero(done_worlds)[0].tolist():
                self._world_done(b)
                world.reset_world(b, self._rngs[b])
                lean.reset_world(b)
                row.reset_world(b)
            fresh = lean.observe(done_worlds)
            obs[done_worlds] = fresh["obs"][done_worlds]
            self._row_update(done_worlds, fresh)
        return obs, out["reward"], out["terminated"], out["truncated"], info

    def _row_update(self, worlds: np.ndarray, arrays: dict[str, Any]) -> dict[str, Any]:
        """:class:`BatchedRowLayer` on the worlds ``worlds`` after :meth:`LeanOutputs.observe`."""
        bw = np.arange(self.num_worlds)[:, None]
        return self.row.update(
            worlds,
            (self.lean.steps * self.config.dt_s).astype(np.float64),
            arrays["gap"],
            arrays["leader_speed_mps"],
            ~arrays["on_road"][bw, self.world.agent_slots],
        )

    def _fill_row_info(
        self, info: dict[str, Any], tracked: dict[str, Any], worlds: np.ndarray
    ) -> None:
        """The A_ROW layer's info keys of the live agents of ``worlds``."""
        live = self.row.live & worlds[:, None]
        for c, key in enumerate(_COUNT_KEYS):
            info[key] = np.where(live, tracked["counts"][..., c], 0.0)
        info["arow_box"] = tracked["arow_box"]
        info["arow_length_m"] = np.where(live, tracked["arow_length_m"], 0.0)

    def _lean_step(
        self, active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`step`'s outputs from :class:`LeanOutputs` (``metrics=False``)."""
        world, lean = self.world, self.lean
        arrays = lean.observe(np.ones(self.num_worlds, dtype=bool))
        out = lean.rewards(arrays, active)
        obs = np.where(active[..., None, None], arrays["obs"], np.float32(0.0))
        info = self._empty_info()
        info["active"] = active
        for key in _FLOAT_KEYS:
            if key in out:
                info[key] = np.where(active, out[key], 0.0)
        finished = out["terminated"] | out["truncated"]
        bw = np.arange(self.num_worlds)[:, None]
        world.state.alive[bw, world.agent_slots] &= ~finished
        for b, i in zip(*np.nonzero(finished), strict=True):
            info["episodes"].append(
                {"world": int(b), "agent": self.agent_names[i], "metrics": None}
            )
        done = np.asarray(~world.state.alive[bw, world.agent_slots].any(axis=1))
        if done.any():
            info["final_obs"][done] = obs[done]
            info["reset"] = done
            for b in np.nonzero(done)[0].tolist():
                self._world_done(b)
                world.reset_world(b, self._rngs[b])
                lean.reset_world(b)
            fresh = lean.observe(done)
            obs[done] = fresh["obs"][done]
        return obs, out["reward"], out["terminated"], out["truncated"], info

    def _world_done(self, b: int) -> None:
        if self.on_world_done is not None:
            self.on_world_done(b)

    def _reset_world(self, b: int, obs: np.ndarray, info: dict[str, Any] | None) -> None:
        self.world.reset_world(b, self._rngs[b])
        o, inf = self.episodes[b].reset()
        for i, agent in enumerate(self.agent_names):
            obs[b, i] = o[agent]
            if info is not None:
                self._fill_info(info, b, i, inf[agent])

    def _zeros_obs(self) -> np.ndarray:
        return zeros_obs(self.num_worlds, self.n_agents, self.single_observation_space.shape)

    def _empty_info(self) -> dict[str, Any]:
        return empty_info(self.num_worlds, self.n_agents, self.single_observation_space.shape)

    @staticmethod
    def _fill_info(info: dict[str, Any], b: int, i: int, values: dict[str, Any]) -> None:
        fill_info(info, b, i, values)

    def _parse(self, actions: dict[str, Any] | np.ndarray) -> tuple[np.ndarray, ...]:
        maneuver, control = parse_actions(actions, self.num_worlds, self.n_agents)
        return maneuver, control[..., 0], control[..., 1]


def zeros_obs(num_worlds: int, n_agents: int, obs_shape: tuple[int, ...]) -> np.ndarray:
    """``(B, A, 1 + K, 10)`` float32 zeros."""
    return np.zeros((num_worlds, n_agents, *obs_shape), np.float32)


def empty_info(num_worlds: int, n_agents: int, obs_shape: tuple[int, ...]) -> dict[str, Any]:
    """A step's ``info`` before it is filled (module docstring's keys, all zero)."""
    shape = (num_worlds, n_agents)
    info: dict[str, Any] = {key: np.zeros(shape) for key in _FLOAT_KEYS}
    info["arow_box"] = np.zeros((*shape, 4, 2), np.float32)
    info["active"] = np.zeros(shape, dtype=bool)
    info["reset"] = np.zeros(num_worlds, dtype=bool)
    info["final_obs"] = zeros_obs(num_worlds, n_agents, obs_shape)
    info["episodes"] = []
    return info


def fill_info(info: dict[str, Any], b: int, i: int, values: dict[str, Any]) -> None:
    """Agent ``i`` of world ``b``'s ``infos`` dict into the ``info`` arrays."""
    for key in _FLOAT_KEYS:
        info[key][b, i] = values[key]
    info["arow_box"][b, i] = values["arow_box"]


def parse_actions(
    actions: dict[str, Any] | np.ndarray, num_worlds: int, n_agents: int
) -> tuple[np.ndarray, np.ndarray]:
    """``(maneuver (B, A) int64, control (B, A, 2) float64)`` of the module docstring's two
    action forms.

    Raises:
        ValueError: for a maneuver outside {0, 1, 2} or a non-finite control.
    """
    shape = (num_worlds, n_agents)
    if isinstance(actions, dict):
        maneuver = np.asarray(actions["maneuver"]).reshape(shape)
        control = np.asarray(actions["control"], dtype=np.float64).reshape((*shape, 2))
    else:
        flat = np.asarray(actions, dtype=np.float64).reshape((*shape, 3))
        maneuver, control = np.rint(flat[..., 0]), flat[..., 1:]
    maneuver = maneuver.astype(np.int64)
    if not np.isin(maneuver, (0, 1, 2)).all():
        raise ValueError("maneuver must be 0 (left), 1 (keep) or 2 (right) everywhere")
    if not np.isfinite(control).all():
        raise ValueError("control must be finite")
    return maneuver, control


__all__ = ["VectorEnv", "empty_info", "fill_info", "parse_actions", "zeros_obs"]
