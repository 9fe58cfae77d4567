"""TD3 with torchrl's own pieces: ``TD3Loss``, ``SoftUpdate`` and a ``TensorDictReplayBuffer``.

:class:`TD3` owns the actor, the twin critics (``TD3Loss`` keeps them as one stacked parameter
set; :class:`TwinCriticTD3Loss` evaluates both with one batched matrix product per layer), their
delayed targets, the optimizers and the replay buffer. One :meth:`TD3.update` is one TD3
iteration (Fujimoto et al. 2018):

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

from typing import Any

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
    distance loss are ``TD3Loss``'s own; only the two loss computations are re-routed:

    * :meth:`value_loss` reads the batch's tensors once, runs the target actor with
      ``torch.func.functional_call`` on the target weights and both critics at once with
      :meth:`~socialrow.agents.sfhldm.networks.Critic.stacked` (one batched matrix product per
      layer on ``TD3Loss``'s stacked critic parameters), instead of cloning, ``step_mdp``-ing,
      selecting and expanding TensorDicts and swapping parameters in around each call;
    * :meth:`actor_loss` evaluates only ``Q_1``, the critic whose value it uses
      (``TD3Loss.actor_loss`` evaluates both and keeps the first), and adds
      ``saturation_weight`` × :func:`~socialrow.agents.sfhldm.networks.saturation_penalty` of
      the actor's pre-tanh outputs (0 by default, so the stock losses; :class:`TD3` sets it
      from ``TD3Config.saturation_weight``).

    Both give ``TD3Loss``'s values and gradients (tested against it); the update is ~1.5×
    faster on CPU for the 128 × 128 networks (``bench/train_speed.py``). No prioritised
    weights (the buffer samples uniformly) and the ``mean`` reduction, as :class:`TD3` uses.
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

    def _critics(self, params: Any, observation: Tensor, action: Tensor) -> Tensor:
        """``(2, B)`` Q-values of both critics from ``TD3Loss``'s stacked critic parameters."""
        return self.qvalue_network.module.stacked(params["module"], observation, action)

    def value_loss(self, tensordict: TensorDict) -> tuple[Tensor, dict[str, Tensor]]:
        obs = tensordict.get("observation")
        act = tensordict.get(self.tensor_keys.action)
        nxt = tensordict.get("next")
        noise = (torch.randn_like(act) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)
        _, target_actor, critics, target_critics = self._params()
        if self._target_actor_flat is None:  # name -> tensor views, updated in place
            self._target_actor_flat = {
                key.removeprefix("module."): value
                for key, value in target_actor.flatten_keys(".").items()
            }
        with torch.no_grad():
            next_action = torch.func.functional_call(
                self.actor_network.module, self._target_actor_flat, (nxt.get("observation"),)
            )
            next_action = (next_action + noise).clamp(self.min_action, self.max_action)
            next_q = self._critics(target_critics, nxt.get("observation"), next_action).min(0)[0]
            reward = nxt.get(self.tensor_keys.reward).squeeze(-1)
            not_terminated = (~nxt.get(self.tensor_keys.terminated)).squeeze(-1).to(reward.dtype)
            target = reward + self.value_estimator.gamma * not_terminated * next_q
        current = self._critics(critics, obs, act)
        loss = distance_loss(current, target.expand_as(current), self.loss_function).sum(0)
        return loss.mean(), {"pred_value": current.detach(), "target_value": target}

    def actor_loss(self, tensordict: TensorDict) -> tuple[Tensor, dict[str, Tensor]]:
        """``−mean Q₁(s, π(s))`` plus ``saturation_weight`` × the pre-tanh saturation penalty."""
        if self._first_critic is None:  # views of the detached critic weights, updated in place
            self._first_critic = self._cached_detach_qvalue_network_params[0:1]
        # the online actor parameters are the actor module's own (no swap needed)
        z = self.actor_network.module.preactivation(tensordict.get("observation"))
        action = torch.tanh(z)
        q = self._critics(self._first_critic, tensordict.get("observation"), action)[0]
        loss = -q.mean()
        penalty = saturation_penalty(z, self.saturation_bound)
        if self.saturation_weight > 0:
            loss = loss + self.saturation_weight * penalty
        if self.control_l2_weight > 0:
            loss = loss + self.control_l2_weight * control_l2(z)
        return loss, {"state_action_value_actor": q.detach(), "saturation": penalty.detach()}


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
            if not self.lean:  # stock TD3Loss has neither term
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
