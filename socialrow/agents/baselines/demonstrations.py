"""Demonstrations for DQfD and BC+D3QN, driven by the ``idm`` rule agent (IDM + MOBIL).

At each decision the demonstrator decides from its own observation and info; its continuous
action is mapped to the nearest discrete action (:meth:`DiscreteActionSet.encode`: same
maneuver, nearest acceleration level) and *that* discrete action is executed for the
decision's ``decision_steps`` simulation steps, so every stored transition
``(s, a_E, r, s')`` is one the Q-network can represent and the reward (summed over the held
steps) belongs to the stored action. The demonstrator is still called at every step in
between (its lane-change timer counts steps), its answers there unused.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from socialrow.agents.base import Action
from socialrow.agents.baselines.actions import ACTIONS, DiscreteActionSet
from socialrow.agents.baselines.transitions import episode_transitions
from socialrow.agents.features import Features, network_inputs
from socialrow.agents.registry import load

DEMO_STREAM = 0x64656D6F
"""Seed stream of demonstration episodes (``SeedSequence([seed, DEMO_STREAM, episode])``)."""


def stream_seed(seed: int, stream: int, episode: int) -> int:
    """A 32-bit seed for one episode of one stream (training, demonstrations, evaluation)."""
    return int(np.random.SeedSequence([seed, stream, episode]).generate_state(1)[0])


def hold_decision(
    env: Any,
    name: str,
    action: Action,
    decision_steps: int,
    observations: dict[str, Any],
    infos: dict[str, Any],
    demonstrator: Any = None,
) -> tuple[dict[str, Any], float, bool, dict[str, Any]]:
    """Step a ``parallel_env`` with one agent ``decision_steps`` times under ``action``.

    Stops early when the agent's episode ends. ``demonstrator`` (if given) is called on every
    step after the first, its answers dropped.

    Returns:
        ``(observations, summed reward, terminated, infos)`` after the last step.
    """
    total, terminated = 0.0, False
    for k in range(decision_steps):
        if k and demonstrator is not None:
            demonstrator.act(observations[name], infos[name])
        observations, rewards, terms, _, infos = env.step({name: action})
        total += float(rewards[name])
        terminated = bool(terms[name])
        if name not in env.agents:
            break
    return observations, total, terminated, infos


def collect_demonstrations(
    n_steps: int,
    seed: int,
    gamma: float,
    n_step: int = 1,
    reward_scale: float = 1.0,
    actions: DiscreteActionSet = ACTIONS,
    demonstrator: str = "idm",
    progress: Callable[[int, int], None] | None = None,
    decision_steps: int = 1,
    features: Features = "table1",
    **env_options: object,
) -> TensorDict:
    """Drive ``demonstrator`` for ``n_steps`` decisions; return the discretised transitions.

    Args:
        n_steps: transitions (decisions) to collect (the last episode is cut there).
        seed: seed of the demonstration traffic and of the demonstrator's ``reset``.
        gamma: discount per decision (for the n-step view).
        n_step: look-ahead of the n-step view [decisions].
        reward_scale: factor applied to the rewards.
        actions: the discrete action set.
        demonstrator: agent spec of the demonstrator.
        progress: called with (decisions collected, n_steps).
        decision_steps: simulation steps each decision is held for.
        features: network-input version of the stored observations.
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
            obs_list.append(network_inputs(observations[name], features))
            observations, reward, terminated, infos = hold_decision(
                env, name, actions.decode(index), decision_steps, observations, infos, agent
            )
            act_list.append(index)
            rew_list.append(reward * reward_scale)
            next_list.append(network_inputs(observations[name], features))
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
