"""Transitions of one episode as a TensorDict, and the replay buffers that hold them.

One transition (batch shape ``()``), as torchrl's ``DQNLoss`` reads it, plus the n-step view
DQfD needs and a demonstration flag:

===========================  ==========  ===============================================
key                          shape       meaning
===========================  ==========  ===============================================
``observation``              (D,) f32    flattened, scaled observation s_t
``action``                   () i64      discrete action a_t
``demo``                     (1,) bool   True for a demonstrator (``idm``) transition
``next.observation``         (D,) f32    s_{t+1}
``next.reward``              (1,) f32    scaled reward r_t
``next.done``                (1,) bool   the episode ended at t+1 (terminated or truncated)
``next.terminated``          (1,) bool   ended by crash / off-road / arrival: no bootstrap
``n_step.observation``       (D,) f32    s_{t+k}, k = min(n, T − t)
``n_step.reward``            (1,) f32    Σ_{i<k} γ^i r_{t+i}
``n_step.terminated``        (1,) bool   the window ends on a terminal step
``n_step.steps``             (1,) i64    k
===========================  ==========  ===============================================
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, RandomSampler, TensorDictReplayBuffer

from socialrow.agents.baselines.losses import n_step_returns


def episode_transitions(
    observations: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_observations: torch.Tensor,
    terminated: bool,
    gamma: float,
    n_step: int,
    demo: bool = False,
) -> TensorDict:
    """The transitions of one episode (or of its collected part).

    Args:
        observations: (T, D) s_0 … s_{T−1}.
        actions: (T,) discrete actions.
        rewards: (T,) rewards, already scaled.
        next_observations: (T, D) s_1 … s_T.
        terminated: whether the last step ended the episode by crash, off-road or arrival
            (False when it was truncated by the time limit or the training budget).
        gamma: discount per step, for the n-step returns.
        n_step: look-ahead of the n-step view (1 gives the 1-step transitions again).
        demo: mark every transition as a demonstration.

    Returns:
        (T,) TensorDict with the keys of the module docstring.
    """
    length = observations.shape[0]
    if not (actions.shape[0] == rewards.shape[0] == next_observations.shape[0] == length):
        raise ValueError("observations, actions, rewards and next_observations differ in length")
    rewards = rewards.reshape(length).float()
    term = torch.zeros(length, 1, dtype=torch.bool)
    done = torch.zeros(length, 1, dtype=torch.bool)
    if length:
        term[-1] = terminated
        done[-1] = True
    returns, last, steps = n_step_returns(rewards, gamma, n_step)
    return TensorDict(
        {
            "observation": observations.float(),
            "action": actions.long().reshape(length),
            "demo": torch.full((length, 1), demo, dtype=torch.bool),
            "next": {
                "observation": next_observations.float(),
                "reward": rewards.reshape(length, 1),
                "done": done,
                "terminated": term,
            },
            "n_step": {
                "observation": next_observations[last].float(),
                "reward": returns.reshape(length, 1),
                "terminated": term[last],
                "steps": steps.reshape(length, 1),
            },
        },
        batch_size=[length],
    )


def replay_buffer(capacity: int) -> TensorDictReplayBuffer:
    """torchrl's uniform replay buffer over a lazily allocated tensor storage.

    Args:
        capacity: transitions kept (oldest overwritten first); sample with
            ``buffer.sample(batch_size)``.
    """
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), sampler=RandomSampler())
