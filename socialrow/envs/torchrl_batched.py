"""torchrl ``EnvBase`` over :class:`~socialrow.envs.vectorized.VectorEnv`, batched natively.

>>> from socialrow.envs import torchrl_env
>>> env = torchrl_env(num_worlds=8, n_agents=2, density="medium", seed=0)
>>> td = env.reset()                              # batch_size [8]
>>> td = env.rand_step(td)                        # td["next", "agents", "reward"]: (8, 2, 1)

One environment of ``batch_size=[B]`` whose step is one :meth:`VectorEnv.step` of all B worlds
(no per-world wrapper). The keys follow torchrl's multi-agent envs (``PettingZooWrapper``
with ``use_mask=True, done_on_any=False``, ``VmasEnv``): a group ``"agents"`` of shape
``[B, A]`` (A agents per world, K observed vehicles).

=================================  =================  =============================================
key                                shape, dtype       meaning
=================================  =================  =============================================
``("agents", "observation")``      (B, A, 1 + K, 10)  the Table I observation; zeros for an agent
                                   float32            that is not active
``("agents", "mask")``             (B, A) bool        the agent is on the road: its next action is
                                                      used (in ``"next"``: it still is after the
                                                      step)
``("agents", "action",             (B, A) int64       ``Categorical(3)``: 0/1/2 = left/keep/right
"maneuver")``                                         target lane
``("agents", "action",             (B, A, 2) float32  ``Bounded``: steering offset [rad] in
"control")``                                          [-0.5, 0.5], acceleration [m/s²] in [-5, 5]
``("agents", "reward")``           (B, A, 1) float32  the SCE reward (eq. 9–13); 0 for an agent
                                                      masked at the step's start
``("agents", "done" | "terminated  (B, A, 1) bool     per agent; True from the step its episode
| "truncated")``                                      ends until its world resets
``("agents", "info", key)``        (B, A) float32     the numeric infos of the step named by
                                                      ``info_keys`` (default ``row_violations``,
                                                      ``thw_s`` [s], ``ttc_s`` [s], ``speed_mps``;
                                                      any of :data:`NUMERIC_INFO_KEYS`;
                                                      violation counts are cumulative over the
                                                      agent's episode); zeros in a reset's output
``"done" | "terminated" |          (B, 1) bool        the world's episode ended: all its agents
"truncated"``                                         are done; ``truncated`` when ``duration_s``
                                                      cut it, ``terminated`` when every agent
                                                      crashed, left the road or arrived
=================================  =================  =============================================

Auto-reset: :class:`VectorEnv` resets a world itself in the step its last agent finishes.
This env reports that step with ``("next", ...)`` holding the *last* observation
(``info["final_obs"]``) and ``done`` True, keeps the fresh episode's first observation, and
serves it at the following ``reset`` for the worlds in the ``"_reset"`` mask (what
``step_and_maybe_reset``, ``rollout`` and the collectors send) — no transition mixes two
episodes, and worlds run exactly as :func:`~socialrow.envs.vector_env` with the same seed and
actions (rewards are ``vector_env``'s float64 rewards cast to float32). Only worlds whose
episode just ended can be reset alone (a collector's ``max_frames_per_traj`` would reset worlds
mid-episode: leave it None); a reset of every world (no ``"_reset"`` mask, or a mask of all
worlds while some are mid-episode) respawns them all.

Seeding: the first reset after :meth:`set_seed` (or the constructor's ``seed``) spawns world b
from ``seed + b``, exactly as ``vector_env(seed=seed)``; later full resets draw fresh world
seeds from a generator seeded with ``seed`` (deterministic, not a repetition).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from socialrow.envs.config import EnvConfig
from socialrow.envs.densities import DensitySpec
from socialrow.envs.episode import INFO_KEYS
from socialrow.envs.vectorized import VectorEnv
from socialrow.envs.vehicles import ACCELERATION_BOUND_MPS2, STEERING_BOUND_RAD

GROUP = "agents"
"""The group key of every agent's entries."""

NUMERIC_INFO_KEYS: tuple[str, ...] = tuple(k for k in INFO_KEYS if k != "arow_box")
"""The per-agent numeric infos ``("agents", "info")`` can hold (the env's infos but the A_ROW
box)."""

DEFAULT_INFO_KEYS: tuple[str, ...] = ("row_violations", "thw_s", "ttc_s", "speed_mps")
"""The infos served by default: each key costs torchrl's step ~0.05 ms (``step_mdp`` and the
partial resets handle every leaf), all of :data:`NUMERIC_INFO_KEYS` ~1 ms."""

_NUMPY_DTYPES = {torch.bool: np.bool_, torch.float32: np.float32}
"""The NumPy dtype of each torch dtype :meth:`SocialRowTorchEnv._tensor` builds."""

_SEED_HIGH = 2**31 - 1
"""Upper bound of the world seeds drawn for later full resets."""


class SocialRowTorchEnv(EnvBase):
    """B highway worlds as one torchrl env of ``batch_size=[B]`` (see the module docstring).

    Args:
        config: the environment configuration (``n_agents`` agents in every world).
        num_worlds: B.
        seed: world b of the first reset is seeded with ``seed + b`` (None: fresh entropy).
        metrics: passed to :class:`VectorEnv` (False: no A_ROW layer, r_d = 0, no violation
            counts; much faster for large B).
        device: the torch device of every tensor (the worlds step on the CPU).
        info_keys: the infos under ``("agents", "info")``, any of :data:`NUMERIC_INFO_KEYS`
            (empty: no ``"info"`` entry).

    Raises:
        ValueError: for an unknown info key.
    """

    def __init__(
        self,
        config: EnvConfig,
        num_worlds: int,
        seed: int | None = None,
        metrics: bool = True,
        device: str | torch.device = "cpu",
        info_keys: Sequence[str] = DEFAULT_INFO_KEYS,
    ) -> None:
        unknown = sorted(set(info_keys) - set(NUMERIC_INFO_KEYS))
        if unknown:
            raise ValueError(f"unknown info keys {unknown}: use some of {NUMERIC_INFO_KEYS}")
        super().__init__(device=device, batch_size=torch.Size([num_worlds]))
        self.info_keys = tuple(info_keys)
        self.config = config
        self.num_worlds = num_worlds
        self.n_agents = config.n_agents
        self.vector_env = VectorEnv(config, num_worlds, seed=seed, metrics=metrics)
        """The underlying worlds; step them only through this env."""
        shape = (num_worlds, self.n_agents)
        self._obs = np.zeros((*shape, *self.vector_env.single_observation_space.shape), np.float32)
        """The latest observations of every world (after VectorEnv's auto-reset)."""
        self._pending = np.zeros(num_worlds, dtype=bool)
        """Worlds reset by VectorEnv in the last step whose fresh episode is not served yet."""
        self._terminated = np.zeros(shape, dtype=bool)
        self._truncated = np.zeros(shape, dtype=bool)
        self._active = np.zeros(shape, dtype=bool)
        self._next_seed: int | None = seed
        self._seed_rng = np.random.default_rng(seed)
        self._started = False
        """Whether the worlds were spawned once (a later seedless full reset draws seeds)."""
        self._make_specs()

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        b, a = self.num_worlds, self.n_agents
        dev = self.device
        obs_shape = self.vector_env.single_observation_space.shape
        bound = torch.tensor([STEERING_BOUND_RAD, ACCELERATION_BOUND_MPS2], dtype=torch.float32)
        group_obs = Composite(
            observation=Unbounded((b, a, *obs_shape), dtype=torch.float32, device=dev),
            mask=Categorical(2, (b, a), dtype=torch.bool, device=dev),
            shape=(b, a),
            device=dev,
        )
        if self.info_keys:
            group_obs["info"] = Composite(
                {k: Unbounded((b, a), dtype=torch.float32, device=dev) for k in self.info_keys},
                shape=(b, a),
                device=dev,
            )
        self.full_observation_spec = Composite({GROUP: group_obs}, shape=(b,), device=dev)
        action = Composite(
            maneuver=Categorical(3, (b, a), dtype=torch.int64, device=dev),
            control=Bounded(
                low=-bound.expand(b, a, 2),
                high=bound.expand(b, a, 2),
                shape=(b, a, 2),
                dtype=torch.float32,
                device=dev,
            ),
            shape=(b, a),
            device=dev,
        )
        self.full_action_spec = Composite(
            {GROUP: Composite(action=action, shape=(b, a), device=dev)}, shape=(b,), device=dev
        )
        self.full_reward_spec = Composite(
            {
                GROUP: Composite(
                    reward=Unbounded((b, a, 1), dtype=torch.float32, device=dev),
                    shape=(b, a),
                    device=dev,
                )
            },
            shape=(b,),
            device=dev,
        )

        def flags(*shape: int) -> dict[str, Categorical]:
            return {
                k: Categorical(2, (*shape, 1), dtype=torch.bool, device=dev)
                for k in ("done", "terminated", "truncated")
            }

        self.full_done_spec = Composite(
            {**flags(b), GROUP: Composite(flags(b, a), shape=(b, a), device=dev)},
            shape=(b,),
            device=dev,
        )

    # ------------------------------------------------------------------ EnvBase
    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed
        self._seed_rng = np.random.default_rng(seed)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is None:
            self._reset_all()
        else:
            worlds = mask.reshape(self.num_worlds).cpu().numpy()
            if (worlds & ~self._pending).any():
                if not worlds.all():
                    raise ValueError(
                        "only worlds whose episode just ended can be reset alone (VectorEnv "
                        "resets them itself); reset every world instead"
                    )
                self._reset_all()
            else:
                # VectorEnv already spawned these worlds: serve their first observations
                self._clear(worlds)
                self._pending &= ~worlds
        return self._output(self._obs, None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get((GROUP, "action"))
        maneuver = action.get("maneuver").reshape(self.num_worlds, self.n_agents)
        control = action.get("control").reshape(self.num_worlds, self.n_agents, 2)
        obs, reward, terminated, truncated, info = self.vector_env.step(
            {
                "maneuver": maneuver.cpu().numpy(),
                "control": control.detach().cpu().numpy().astype(np.float64),
            }
        )
        self._terminated |= terminated
        self._truncated |= truncated
        self._active = ~(self._terminated | self._truncated)
        reset = np.asarray(info["reset"], dtype=bool)
        self._pending = reset
        self._obs = obs
        last = np.where(reset[:, None, None, None], info["final_obs"], obs) if reset.any() else obs
        out = self._output(last, (reward, info))
        if reset.any():  # the fresh episodes' agents start active, not done
            self._clear(reset)
        return out

    # ------------------------------------------------------------------ internals
    def _reset_all(self) -> None:
        if self._next_seed is not None:
            obs, _ = self.vector_env.reset(seed=self._next_seed)
            self._next_seed = None
        elif self._started:  # a later full reset: fresh, reproducible world seeds
            seeds = self._seed_rng.integers(0, _SEED_HIGH, self.num_worlds).tolist()
            obs, _ = self.vector_env.reset(seeds=seeds)
        else:
            obs, _ = self.vector_env.reset()
        self._started = True
        self._obs = obs
        self._pending[:] = False
        self._clear(np.ones(self.num_worlds, dtype=bool))

    def _clear(self, worlds: np.ndarray) -> None:
        """Marks the agents of ``worlds`` (B,) bool as starting a fresh episode."""
        self._terminated[worlds] = False
        self._truncated[worlds] = False
        self._active[worlds] = True

    def _tensor(self, array: npt.ArrayLike, dtype: torch.dtype) -> torch.Tensor:
        """A copy of ``array`` (the latches and observations change in place later)."""
        return torch.from_numpy(np.array(array, dtype=_NUMPY_DTYPES[dtype])).to(self.device)

    def _output(
        self, obs: np.ndarray, step: tuple[np.ndarray, dict[str, Any]] | None
    ) -> TensorDictBase:
        """The env's output TensorDict; ``step`` is ``(reward, info)`` of a step."""
        b, a = self.num_worlds, self.n_agents
        terminated, truncated = self._terminated, self._truncated
        done = terminated | truncated
        world_done = done.all(axis=1, keepdims=True)
        world_truncated = world_done & truncated.any(axis=1, keepdims=True)
        group: dict[str, Any] = {
            "observation": self._tensor(obs, torch.float32),
            "mask": self._tensor(self._active, torch.bool),
            "done": self._tensor(done[..., None], torch.bool),
            "terminated": self._tensor(terminated[..., None], torch.bool),
            "truncated": self._tensor(truncated[..., None], torch.bool),
        }
        if step is not None:
            group["reward"] = self._tensor(step[0][..., None], torch.float32)
        if self.info_keys:
            values = np.zeros((b, a, len(self.info_keys)), np.float32)
            if step is not None:
                for i, key in enumerate(self.info_keys):
                    values[..., i] = step[1][key]
            columns = torch.from_numpy(values).to(self.device).unbind(-1)
            group["info"] = TensorDict(
                dict(zip(self.info_keys, columns, strict=True)),
                batch_size=(b, a),
                device=self.device,
            )
        return TensorDict(
            {
                GROUP: TensorDict(group, batch_size=(b, a), device=self.device),
                "done": self._tensor(world_done, torch.bool),
                "terminated": self._tensor(world_done & ~world_truncated, torch.bool),
                "truncated": self._tensor(world_truncated, torch.bool),
            },
            batch_size=(b,),
            device=self.device,
        )


def torchrl_env(
    num_worlds: int,
    n_agents: int = 1,
    density: DensitySpec = "medium",
    seed: int | None = None,
    metrics: bool = True,
    device: str | torch.device = "cpu",
    info_keys: Sequence[str] = DEFAULT_INFO_KEYS,
    scenario: str = "highway",
    **config: Any,
) -> SocialRowTorchEnv:
    """``num_worlds`` highway worlds as one torchrl env of ``batch_size=[num_worlds]``.

    See :mod:`socialrow.envs.torchrl_batched` for the keys, shapes and units.

    Args:
        num_worlds: B, the number of worlds.
        n_agents: controlled vehicles per world (the ``"agents"`` group's second dimension).
        density: ``low``/``medium``/``high`` or vehicles per km (all lanes); constant on the
            vectorized engine.
        seed: world b of the first reset is seeded with ``seed + b`` (None: fresh entropy).
        metrics: True: the whole metrics layer (A_ROW, violation counts, r_d); False: batched
            without the A_ROW layer.
        device: torch device of the tensors.
        info_keys: the infos under ``("agents", "info")``, any of :data:`NUMERIC_INFO_KEYS`.
        scenario: road layout (the vectorized engine runs ``highway``).
        **config: any other :class:`EnvConfig` field; an unknown name raises ``TypeError``.
    """
    cfg = EnvConfig.build(scenario=scenario, density=density, n_agents=n_agents, **config)
    return SocialRowTorchEnv(
        cfg, num_worlds, seed=seed, metrics=metrics, device=device, info_keys=info_keys
    )


__all__ = ["DEFAULT_INFO_KEYS", "GROUP", "NUMERIC_INFO_KEYS", "SocialRowTorchEnv", "torchrl_env"]
