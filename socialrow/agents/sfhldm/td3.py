"""TD3 with torchrl's own pieces: ``TD3Loss``, ``SoftUpdate`` and a ``TensorDictReplayBuffer``.

:class:`TD3` owns the actor, the twin critics (``TD3Loss`` keeps them as one stacked parameter
set; :class:`TwinCriticTD3Loss` evaluates both from it, their shared first layer as one matrix
product), their delayed targets, the optimizers and the replay buffer. One :meth:`TD3.update`
is one TD3 iteration (Fujimoto et al. 2018):

1. sample a batch; critic targets ``y = r + γ (1 − terminated) min_k Q'_k(s', clip(π'(s') + ε))``
   with clipped Gaussian smoothing noise ε (``TD3Loss.value_loss``);
2. regress both critics on ``y`` (one Adam step);
3. every ``policy_delay``-th update: one Adam step of the actor on ``−Q_1(s, π(s))``
   (``TD3Loss.actor_loss``) plus ``saturation_weight · mean Σ_i max(0, |z_i| − bound)²`` on
   the pre-tanh outputs z (TD3 alone cannot pull a saturated tanh back: its gradient
   vanishes there) and ``control_l2_weight · mean (z₃² + z₄²)`` (a zero-mean prior on the
   heading offset and the acceleration), then move every target weight by ``tau`` toward its online
   weight (``SoftUpdate``: ``θ' ← (1 − τ) θ' + τ θ``).

Learning rates anneal linearly from their initial values to ``final_lr`` over ``total_updates``
(Table II). Tensors in the buffer (batch ``[N]``): ``observation (N, H, D)``,
``action (N, 5)``, ``("next", "observation")``, ``("next", "reward") (N, 1)`` (already scaled
by ``reward_scale``), ``("next", "done")`` and ``("next", "terminated") (N, 1)`` bool.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import Tensor
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators
from torchrl.objectives.utils import distance_loss

from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config
from socialrow.agents.sfhldm.networks import (
    ACTION_DIM,
    Actor,
    Critic,
    control_l2,
    saturation_penalty,
)

_BATCH_KEYS: tuple[Any, ...] = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "terminated"),
)
"""The stored tensors one update reads, in :class:`Batch`'s order."""


class Batch(NamedTuple):
    """One replay batch as plain tensors (the fields of :data:`_BATCH_KEYS`)."""

    observation: Tensor
    """``(B, H, D)`` histories before the step."""
    action: Tensor
    """``(B, 5)`` actions taken."""
    next_observation: Tensor
    """``(B, H, D)`` histories after it."""
    reward: Tensor
    """``(B, 1)`` scaled rewards."""
    terminated: Tensor
    """``(B, 1)`` bool: no bootstrap."""


class ForeachSoftUpdate(SoftUpdate):
    """torchrl's ``SoftUpdate`` moving every target weight in one ``torch._foreach_lerp_``.

    ``SoftUpdate.step`` lerps TensorDict by TensorDict (≈ 0.25 ms per actor step here); the
    same ``θ' ← θ' + (1 − eps)(θ − θ')`` on the flat lists of leaves is one fused call (the
    result is identical: the same lerp per element). The lists are built on the first step;
    parameters and targets are updated in place (optimizers, ``load_state_dict``), so they
    hold.
    """

    _pairs: tuple[list[Tensor], list[Tensor]] | None = None

    def step(self) -> None:
        if self._pairs is None:
            sources, targets = [], []
            for key, param in self._sources.items():
                target = self._targets.get(f"target_{key}")
                for name, leaf in param.items(True, True):
                    sources.append(leaf.data)
                    targets.append(target.get(name).data)
            self._pairs = (sources, targets)
        sources, targets = self._pairs
        torch._foreach_lerp_(targets, sources, 1.0 - self.eps)


class TwinCriticTD3Loss(TD3Loss):
    """torchrl's ``TD3Loss`` with the same two losses computed with fewer TensorDict trips.

    Parameters, targets (and so ``SoftUpdate``), action bounds, smoothing noise, discount and
    distance loss are ``TD3Loss``'s own; only the two loss computations are re-routed
    (:meth:`critic_loss` and :meth:`policy_loss` on plain tensors, what :meth:`TD3.update`
    calls; :meth:`value_loss` and :meth:`actor_loss` are their TensorDict forms):

    * the critic loss reads the batch's tensors once, runs the target actor on the target
      weights with :meth:`~socialrow.agents.sfhldm.networks.Actor.preactivation_with` (no
      parameter swapping) and both critics at once with
      :meth:`~socialrow.agents.sfhldm.networks.Critic.stacked` on ``TD3Loss``'s stacked critic
      parameters (their first layers, the update's largest product, as one), the targets
      under ``no_grad``, instead of cloning, ``step_mdp``-ing, selecting and expanding
      TensorDicts and swapping parameters in around each call;
    * the actor loss evaluates only ``Q_1``, the critic whose value it uses
      (``TD3Loss.actor_loss`` evaluates both and keeps the first), with its first layer split
      so that the backward pass reaches the action through its 5 columns only
      (:meth:`~socialrow.agents.sfhldm.networks.Critic.stacked_split`), and adds
      ``saturation_weight`` × :func:`~socialrow.agents.sfhldm.networks.saturation_penalty` and
      ``control_l2_weight`` × :func:`~socialrow.agents.sfhldm.networks.control_l2` of the
      actor's pre-tanh outputs (0 by default, so the stock losses; :class:`TD3` sets them from
      its config);
    * every linear layer's product (forward and backward) runs in oneDNN
      (:func:`~socialrow.agents.sfhldm.networks.fast_linear`: ≈ 2× MKL's SGEMM on AMD CPUs).

    Both give ``TD3Loss``'s values and gradients up to float rounding (tested against it,
    ``tests/agents/sfhldm/test_sfhldm_fast_update.py``). No prioritised weights (the buffer
    samples uniformly) and the ``mean`` reduction, as :class:`TD3` uses. The LSTM is encoded
    once per loss and batch (target actor on the next histories, actor on the histories):
    their weights differ, so the 7 shared rows of a history and its successor give nothing to
    share.
    """

    saturation_weight: float = 0.0
    """Weight of :func:`saturation_penalty` in the actor loss (:class:`TD3` sets it)."""
    saturation_bound: float = 2.0
    """Pre-tanh ``|z|`` beyond which the penalty charges."""
    control_l2_weight: float = 0.0
    """Weight of :func:`control_l2` (the continuous parameters' prior) in the actor loss."""
    _first_critic: Any = None
    _cached_params: tuple[Any, Any, Any, Any] | None = None
    _target_actor_flat: dict[str, Tensor] | None = None
    _online_actor_flat: dict[str, Tensor] | None = None

    def _params(self) -> tuple[Any, Any, Any, Any]:
        """(actor, target actor, critics, target critics) parameters.

        ``LossModule.__getattr__`` rebuilds these views on every access; their tensors are
        updated in place (optimizers, ``SoftUpdate``, ``load_state_dict``), so one lookup holds.
        """
        if self._cached_params is None:
            self._cached_params = (
                self.actor_network_params,
                self.target_actor_network_params,
                self.qvalue_network_params,
                self.target_qvalue_network_params,
            )
        return self._cached_params

    def _target_actor(self) -> dict[str, Tensor]:
        """The target actor's weights keyed like the actor's ``state_dict`` (views, in place)."""
        if self._target_actor_flat is None:
            self._target_actor_flat = _flat(self._params()[1])
        return self._target_actor_flat

    def _online_actor(self) -> dict[str, Tensor]:
        """The actor's parameters (those its optimizer steps) keyed like its ``state_dict``."""
        if self._online_actor_flat is None:
            self._online_actor_flat = _flat(self._params()[0])
        return self._online_actor_flat

    def critic_loss(
        self,
        observation: Tensor,
        action: Tensor,
        next_observation: Tensor,
        reward: Tensor,
        terminated: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`value_loss` on plain tensors: ``(loss, (2, B) Q-values, (B,) targets)``.

        Args:
            observation: ``(B, H, D)``.
            action: ``(B, 5)``.
            next_observation: ``(B, H, D)``.
            reward: ``(B, 1)`` scaled rewards.
            terminated: ``(B, 1)`` bool.
        """
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )
        _, _, critics, target_critics = self._params()
        critic = self.qvalue_network.module
        with torch.no_grad():  # the targets: no graph is recorded for the target networks
            z = self.actor_network.module.preactivation_with(self._target_actor(), next_observation)
            next_action = (torch.tanh(z) + noise).clamp(self.min_action, self.max_action)
            next_q = critic.stacked(target_critics["module"], next_observation, next_action)
            reward = reward.squeeze(-1)
            not_terminated = (~terminated).squeeze(-1).to(reward.dtype)
            target = reward + self.value_estimator.gamma * not_terminated * next_q.min(0)[0]
        current = critic.stacked(critics["module"], observation, action)
        loss = distance_loss(current, target.expand_as(current), self.loss_function).sum(0)
        return loss.mean(), current, target

    def value_loss(self, tensordict: TensorDict) -> tuple[Tensor, dict[str, Tensor]]:
        nxt = tensordict.get("next")
        loss, current, target = self.critic_loss(
            tensordict.get("observation"),
            tensordict.get(self.tensor_keys.action),
            nxt.get("observation"),
            nxt.get(self.tensor_keys.reward),
            nxt.get(self.tensor_keys.terminated),
        )
        return loss, {"pred_value": current.detach(), "target_value": target}

    def policy_loss(self, observation: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """:meth:`actor_loss` on a ``(B, H, D)`` tensor: ``(loss, (B,) Q₁, saturation)``."""
        if self._first_critic is None:  # views of the detached critic weights, updated in place
            self._first_critic = self._cached_detach_qvalue_network_params[0:1]["module"]
        critic = self.qvalue_network.module
        z = self.actor_network.module.preactivation_with(self._online_actor(), observation)
        action = torch.tanh(z)
        with torch.no_grad():  # Q₁'s history share: constant here (detached critic weights)
            history_part = critic.history_part(self._first_critic, observation)
        q = critic.stacked_split(self._first_critic, history_part, action)[0]
        loss = -q.mean()
        penalty = saturation_penalty(z, self.saturation_bound)
        if self.saturation_weight > 0:
            loss = loss + self.saturation_weight * penalty
        if self.control_l2_weight > 0:
            loss = loss + self.control_l2_weight * control_l2(z)
        return loss, q, penalty

    def actor_loss(self, tensordict: TensorDict) -> tuple[Tensor, dict[str, Tensor]]:
        """``−mean Q₁(s, π(s))`` plus ``saturation_weight`` × the pre-tanh saturation penalty."""
        loss, q, penalty = self.policy_loss(tensordict.get("observation"))
        return loss, {"state_action_value_actor": q.detach(), "saturation": penalty.detach()}


def _flat(params: Any) -> dict[str, Tensor]:
    """A loss module's ``module.<name>`` parameter TensorDict as ``{<name>: tensor}``."""
    return {key.removeprefix("module."): value for key, value in params.flatten_keys(".").items()}


def _adam(params: Any, lr: float) -> torch.optim.Adam:
    """Adam, fused where this torch build supports it for the parameters' device."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError):  # pragma: no cover - older builds / devices
        return torch.optim.Adam(params, lr=lr)


class TD3:
    """The TD3 learner.

    Args:
        network: actor/critic sizes.
        config: TD3 hyper-parameters.
        actor: an actor to start from (e.g. the GA's best individual); a fresh one if None.
        capacity: replay storage to allocate [transitions]; default
            ``min(config.buffer_size, config.steps)`` (a run never collects more).
        total_updates: updates over which the learning rates anneal; default ``config.steps``.
        lean: use :class:`TwinCriticTD3Loss` and sample the buffer by index (the default);
            False = torchrl's stock ``TD3Loss`` and ``buffer.sample()`` (for the benchmark).
    """

    def __init__(
        self,
        network: NetworkConfig,
        config: TD3Config,
        actor: Actor | None = None,
        capacity: int | None = None,
        total_updates: int | None = None,
        lean: bool = True,
    ) -> None:
        self.network = network
        self.lean = lean
        self.config = config
        self.actor = actor if actor is not None else Actor(network)
        critic = Critic(network)
        self.loss = (TwinCriticTD3Loss if lean else TD3Loss)(
            TensorDictModule(self.actor, in_keys=["observation"], out_keys=["action"]),
            TensorDictModule(
                critic, in_keys=["observation", "action"], out_keys=["state_action_value"]
            ),
            action_spec=Bounded(-1.0, 1.0, shape=(ACTION_DIM,)),
            num_qvalue_nets=2,
            policy_noise=config.policy_noise,
            noise_clip=config.noise_clip,
            loss_function=config.loss_function,
        )
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=config.gamma)
        if isinstance(self.loss, TwinCriticTD3Loss):
            self.loss.saturation_weight = config.saturation_weight
            self.loss.saturation_bound = config.saturation_bound
            self.loss.control_l2_weight = config.control_l2_weight
        self.target_updater = (ForeachSoftUpdate if lean else SoftUpdate)(self.loss, tau=config.tau)
        self.actor_optimizer = _adam(
            self.loss.actor_network_params.values(True, True), config.actor_lr
        )
        self.critic_optimizer = _adam(
            self.loss.qvalue_network_params.values(True, True), config.critic_lr
        )
        size = capacity if capacity is not None else min(config.buffer_size, max(config.steps, 1))
        self.capacity = max(1, min(size, config.buffer_size))
        self.buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(self.capacity), batch_size=config.batch_size
        )
        self.total_updates = max(1, total_updates if total_updates is not None else config.steps)
        self.updates = 0
        """Gradient updates done so far (critic steps)."""
        self.sample_generator = torch.Generator().manual_seed(int(torch.randint(2**31, ())))
        """Draws the replay indices (seeded from torch's generator at construction)."""

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(
        self, history: np.ndarray, noise: float = 0.0, generator: torch.Generator | None = None
    ) -> np.ndarray:
        """Action vectors for a batch of histories.

        Args:
            history: ``(B, H, D)`` encoded histories.
            noise: std of the Gaussian exploration noise (action units); 0 = deterministic.
            generator: torch generator of the noise.

        Returns:
            ``(B, 5)`` float32 action vectors in [-1, 1].
        """
        action = self.actor(torch.as_tensor(history, dtype=torch.float32))
        if noise > 0:
            action = action + noise * torch.randn(action.shape, generator=generator)
        return action.clamp(-1.0, 1.0).numpy()

    # ------------------------------------------------------------------ data
    def extend(
        self,
        observation: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_observation: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
    ) -> None:
        """Add N transitions (rewards unscaled; ``reward_scale`` is applied here).

        Args:
            observation: ``(N, H, D)`` histories before the step.
            action: ``(N, 5)`` action vectors taken.
            reward: ``(N,)`` SCE rewards.
            next_observation: ``(N, H, D)`` histories after the step.
            terminated: ``(N,)`` crash, off-road or arrival (no bootstrap).
            truncated: ``(N,)`` time limit (bootstrapped).
        """
        n = len(reward)
        term = torch.as_tensor(np.asarray(terminated, dtype=bool)).reshape(n, 1)
        trunc = torch.as_tensor(np.asarray(truncated, dtype=bool)).reshape(n, 1)
        scaled = np.asarray(reward, dtype=np.float32) * self.config.reward_scale
        data = TensorDict(
            {
                "observation": torch.as_tensor(observation, dtype=torch.float32),
                "action": torch.as_tensor(action, dtype=torch.float32),
                "next": {
                    "observation": torch.as_tensor(next_observation, dtype=torch.float32),
                    "reward": torch.as_tensor(scaled).reshape(n, 1),
                    "done": term | trunc,
                    "terminated": term,
                },
            },
            batch_size=[n],
        )
        self.buffer.extend(data)

    def __len__(self) -> int:
        return len(self.buffer)

    def sample(self) -> TensorDict:
        """A uniform batch of ``batch_size`` stored transitions (with replacement)."""
        if not self.lean:
            return self.buffer.sample()
        index = torch.randint(
            len(self.buffer), (self.config.batch_size,), generator=self.sample_generator
        )
        return self.buffer.storage[index]  # the storage directly: 0.07 ms, the buffer 0.11

    def sample_tensors(self) -> Batch:
        """:meth:`sample`'s batch (the same indices) as plain tensors.

        Gathers each stored tensor with one ``index_select`` instead of indexing the
        storage's TensorDict (≈ 0.3 ms of TensorDict bookkeeping per batch).
        """
        index = torch.randint(
            len(self.buffer), (self.config.batch_size,), generator=self.sample_generator
        )
        data = self.buffer.storage._storage  # the preallocated (capacity,) TensorDict
        return Batch(*(data.get(key).index_select(0, index) for key in _BATCH_KEYS))

    # ------------------------------------------------------------------ learning
    def _anneal(self) -> None:
        frac = min(1.0, self.updates / self.total_updates)
        cfg = self.config
        for optimizer, start in (
            (self.actor_optimizer, cfg.actor_lr),
            (self.critic_optimizer, cfg.critic_lr),
        ):
            lr = start + (cfg.final_lr - start) * frac
            for group in optimizer.param_groups:
                group["lr"] = lr

    def update(self, batch: TensorDict | None = None) -> dict[str, float]:
        """One TD3 iteration (module docstring) on ``batch`` or a fresh sample of the buffer.

        Returns:
            ``{"loss_qvalue": …, "loss_actor": …}`` (the actor entry only on actor steps).
        """
        if not self.lean:
            return self._stock_update(batch)
        if batch is None:
            tensors = self.sample_tensors()
        else:
            tensors = Batch(*(batch.get(key) for key in _BATCH_KEYS))
        assert isinstance(self.loss, TwinCriticTD3Loss)
        self._anneal()
        loss_qvalue, _, _ = self.loss.critic_loss(*tensors)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_qvalue.backward()
        self.critic_optimizer.step()
        self.updates += 1
        out = {"loss_qvalue": float(loss_qvalue.detach())}
        if self.updates % self.config.policy_delay == 0:
            loss_actor, _, _ = self.loss.policy_loss(tensors.observation)
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss_actor.backward()
            self.actor_optimizer.step()
            self.target_updater.step()
            out["loss_actor"] = float(loss_actor.detach())
        return out

    def _stock_update(self, batch: TensorDict | None) -> dict[str, float]:
        """:meth:`update` through torchrl's stock ``TD3Loss`` (``lean=False``)."""
        if batch is None:
            batch = self.sample()
        self._anneal()
        loss_qvalue, _ = self.loss.value_loss(batch)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss_qvalue.backward()
        self.critic_optimizer.step()
        self.updates += 1
        out = {"loss_qvalue": float(loss_qvalue.detach())}
        if self.updates % self.config.policy_delay == 0:
            loss_actor, _ = self.loss.actor_loss(batch)
            # stock TD3Loss has neither term
            z = self.actor.preactivation(batch.get("observation"))
            penalty = saturation_penalty(z, self.config.saturation_bound)
            loss_actor = loss_actor + self.config.saturation_weight * penalty
            loss_actor = loss_actor + self.config.control_l2_weight * control_l2(z)
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss_actor.backward()
            self.actor_optimizer.step()
            self.target_updater.step()
            out["loss_actor"] = float(loss_actor.detach())
        return out

    def load_actor_weights(self, state_dict: dict[str, Tensor]) -> None:
        """Set the actor *and its target* to these weights (e.g. the GA's best individual)."""
        self.actor.load_state_dict(state_dict)
        target = self.loss.target_actor_network_params
        source = self.loss.actor_network_params
        target.data.copy_(source.data)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Weights, targets, optimizers and counters (tensors and plain values only)."""
        return {
            "loss": self.loss.state_dict(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (the replay buffer is not part of it)."""
        self.loss.load_state_dict(state["loss"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.updates = int(state["updates"])
