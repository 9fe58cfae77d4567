"""Demonstrations for DQfD and BC+D3QN, driven by the ``idm`` rule agent (IDM + MOBIL).

Each step the demonstrator decides from its own observation and info; its continuous action
is mapped to the nearest discrete action (:meth:`DiscreteActionSet.encode`: same maneuver,
nearest acceleration level) and *that* discrete action is executed, so every stored
transition ``(s, a_E, r, s')`` is one the Q-network can represent and the reward belongs to
the stored action.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDict

from socialrow.agents.baselines.actions import ACTIONS, DiscreteActionSet
from socialrow.agents.baselines.transitions import episode_transitions
from socialrow.agents.features import flatten_observation
from socialrow.agents.registry import load

DEMO_STREAM = 0x64656D6F
"""Seed stream of demonstration episodes (``SeedSequence([seed, DEMO_STREAM, episode])``)."""


def stream_seed(seed: int, stream: int, episode: int) -> int:
    """A 32-bit seed for one episode of one stream (training, demonstrations, evaluation)."""
    return int(np.random.SeedSequence([seed, stream, episode]).generate_state(1)[0])


def collect_demonstrations(
    n_steps: int,
    seed: int,
    gamma: float,
    n_step: int = 1,
    reward_scale: float = 1.0,
    actions: DiscreteActionSet = ACTIONS,
    demonstrator: str = "idm",
    progress: Callable[[int, int], None] | None = None,
    **env_options: object,
) -> TensorDict:
    """Drive ``demonstrator`` for ``n_steps`` steps and return the discretised transitions.

    Args:
        n_steps: transitions to collect (the last episode is cut there).
        seed: seed of the demonstration traffic and of the demonstrator's ``reset``.
        gamma: discount per step (for the n-step view).
        n_step: look-ahead of the n-step view.
        reward_scale: factor applied to the rewards.
        actions: the discrete action set.
        demonstrator: agent spec of the demonstrator.
        progress: called with (steps collected, n_steps).
        **env_options: :func:`socialrow.envs.parallel_env` options (``density``,
            ``duration_s``, …); ``n_agents`` is 1.

    Returns:
        (n_steps,) transitions (see :mod:`socialrow.agents.baselines.transitions`) with
        ``demo`` True.
    """
    from socialrow.envs import parallel_env

    if n_steps < 1:
        raise ValueError(f"n_steps must be at least 1, got {n_steps}")
    env = parallel_env(n_agents=1, **env_options)  # type: ignore[arg-type]
    (name,) = env.possible_agents
    agent = load(demonstrator)
    episodes: list[TensorDict] = []
    collected = 0
    episode = 0
    while collected < n_steps:
        episode_seed = stream_seed(seed, DEMO_STREAM, episode)
        agent.reset(seed=episode_seed)
        observations, infos = env.reset(seed=episode_seed)
        obs_list, act_list, rew_list, next_list = [], [], [], []
        terminated = False
        while env.agents and collected < n_steps:
            index = actions.encode(agent.act(observations[name], infos[name]))
            obs_list.append(flatten_observation(observations[name]))
            observations, rewards, terms, _, infos = env.step({name: actions.decode(index)})
            act_list.append(index)
            rew_list.append(rewards[name] * reward_scale)
            next_list.append(flatten_observation(observations[name]))
            terminated = bool(terms[name])
            collected += 1
            if progress is not None:
                progress(collected, n_steps)
        episodes.append(
            episode_transitions(
                torch.stack(obs_list),
                torch.tensor(act_list),
                torch.tensor(rew_list, dtype=torch.float32),
                torch.stack(next_list),
                terminated=terminated,
                gamma=gamma,
                n_step=n_step,
                demo=True,
            )
        )
        episode += 1
    env.close()
    return torch.cat(episodes)  # type: ignore[arg-type, return-value]
