"""SF-HLDM's networks: the hierarchical actor and a critic, and the action vector's layout.

**The action vector** ``a ∈ [-1, 1]⁵`` (policy units) is what the actor outputs, what the
exploration and target-smoothing noise perturb and what the critics read:

=====  ==================================================================================
index  meaning
=====  ==================================================================================
0–2    maneuver scores of (left, keep, right); ``argmax`` picks the target lane (paper §III-B)
3      heading offset: ``0.5 · a₃`` rad, i.e. ``0.5 · tanh(z)`` ∈ [-0.5, 0.5]
4      acceleration: ``5 · a₄`` m/s², i.e. ``5 · tanh(z)`` ∈ [-5, 5]
=====  ==================================================================================

Keeping every component in [-1, 1] lets one noise scale serve the whole vector (torchrl's
``TD3Loss`` adds isotropic smoothing noise); :func:`decode_action` maps it to the env's action.

**The actor** reads the recent observation history ``(B, H, D)`` (scaled and flattened with
:func:`socialrow.agents.features.flatten_observation`, the current observation last): an LSTM
(Table II: 64 hidden) summarises it, two ReLU layers of 128 follow and a tanh bounds the output.
With ``lstm_hidden=0`` (the ``sf-hldm-s`` ablation) the flattened history feeds the MLP directly.

**A critic** ``Q(history, a)`` is an MLP (two ReLU layers of 128) on the flattened history and
the action. The critics have no LSTM: the twin critics are evaluated together from stacked
weights (``TD3Loss`` with ``torch.vmap``, which has no batching rule for ``aten::lstm``;
:meth:`Critic.stacked`, their shared first layer as one matrix product), and the flattened
history already holds everything the LSTM sees.

**Training speed.** The TD3 losses run the networks through :meth:`Actor.preactivation_with`
and :meth:`Critic.stacked` / :meth:`Critic.stacked_split`, whose linear layers use
:func:`fast_linear` (oneDNN instead of MKL's SGEMM, ≈ 2× on AMD CPUs); acting and evaluation use
the modules' own ``forward``. Both are the same functions up to float rounding.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from socialrow.agents.sfhldm.config import NetworkConfig

MANEUVER_DIM = 3
"""Maneuver scores (left, keep, right) at the front of the action vector."""
CONTROL_DIM = 2
"""Continuous parameters (heading offset, acceleration) after them."""
ACTION_DIM = MANEUVER_DIM + CONTROL_DIM
"""Length of the action vector."""
HEADING_BOUND_RAD = 0.5
"""Heading-offset bound [rad] (paper §III-B)."""
ACCELERATION_BOUND_MPS2 = 5.0
"""Acceleration bound [m/s²] (paper §III-B)."""
CONTROL_SCALE = (HEADING_BOUND_RAD, ACCELERATION_BOUND_MPS2)
"""Physical value of +1 in each control component."""


_ONEDNN: bool | None = None
"""Whether :func:`fast_linear` may use oneDNN (probed on first use)."""
_ONEDNN_MIN_OUT = 16
"""Narrower outputs (the critics' last layer: 1) gain nothing from oneDNN: ``F.linear``."""


def _onednn_available() -> bool:
    """Probe ``torch.ops.mkldnn._linear_pointwise`` once: present, and equal to ``F.linear``."""
    global _ONEDNN
    if _ONEDNN is None:
        try:
            # fixed values, not torch.randn: probing must not consume the global RNG
            x = torch.linspace(-1.0, 1.0, 12).view(4, 3)
            w, b = torch.linspace(-0.5, 0.7, 6).view(2, 3), torch.tensor([0.1, -0.2])
            y = torch.ops.mkldnn._linear_pointwise(x, w, b, "none", [], "")
            _ONEDNN = bool(torch.allclose(y, F.linear(x, w, b), atol=1e-5))
        except (AttributeError, RuntimeError, NotImplementedError):  # pragma: no cover
            _ONEDNN = False
    return _ONEDNN


def _dense(t: Tensor) -> Tensor:
    """``t`` if it or its transpose is contiguous, else a contiguous copy.

    oneDNN reads row- and column-major matrices at full speed, but a column slice of a wider
    matrix (e.g. one critic's share of the fused first layer) sends it to a reference kernel
    100 to 1000× slower; copying such operands first costs microseconds.
    """
    return t if t.is_contiguous() or t.t().is_contiguous() else t.contiguous()


def _onednn_mm(a: Tensor, b: Tensor, bias: Tensor | None = None) -> Tensor:
    """``a @ b.T (+ bias)`` with oneDNN."""
    return torch.ops.mkldnn._linear_pointwise(_dense(a), _dense(b), bias, "none", [], "")


class _OneDNNLinear(torch.autograd.Function):
    """``F.linear`` whose forward and backward products run in oneDNN.

    torch's CPU ``addmm``/``mm`` call MKL's SGEMM, which on AMD CPUs runs its AVX2 kernels
    (≈ 75 GFLOP/s per core here); oneDNN (the library under torch's CPU LSTM) uses AVX-512
    and multiplies the same fp32 matrices ≈ 2.2× faster (≈ 170 GFLOP/s). The products are
    the same, only summed in another order (float rounding).
    """

    @staticmethod
    def forward(ctx: Any, x: Tensor, weight: Tensor, bias: Tensor | None) -> Tensor:
        ctx.save_for_backward(x, weight)
        ctx.has_bias = bias is not None
        return _onednn_mm(x, weight, bias)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:
        x, weight = ctx.saved_tensors
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:
            grad_x = _onednn_mm(grad, weight.t())  # grad @ W
        if ctx.needs_input_grad[1]:
            grad_w = _onednn_mm(grad.t(), x.t())  # grad.T @ x
        if ctx.has_bias and ctx.needs_input_grad[2]:
            grad_b = grad.sum(0)
        return grad_x, grad_w, grad_b


def fast_linear(x: Tensor, weight: Tensor, bias: Tensor | None = None) -> Tensor:
    """``F.linear(x, weight, bias)`` for a ``(B, in)`` batch, through oneDNN on CPU.

    The training losses' products go through this (:class:`_OneDNNLinear` says why); the
    modules' own ``forward`` (acting, evaluation, checkpoints) keeps ``nn.Linear``. Falls back
    to ``F.linear`` off CPU / fp32 or where this torch build has no oneDNN linear.

    Args:
        x: ``(B, in)``.
        weight: ``(out, in)``.
        bias: ``(out,)`` or None.

    Returns:
        ``(B, out)``.
    """
    if (
        x.dim() == 2
        and weight.shape[0] >= _ONEDNN_MIN_OUT
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and weight.dtype == torch.float32
        and _onednn_available()
    ):
        return _OneDNNLinear.apply(x, weight, bias)
    return F.linear(x, weight, bias)


def _mlp(in_features: int, hidden: int, out_features: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(in_features, hidden),
        nn.ReLU(),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        nn.Linear(hidden, out_features),
    )


class Actor(nn.Module):
    """Deterministic policy: history ``(B, H, D)`` → action vector ``(B, 5)`` in [-1, 1].

    Args:
        config: network sizes.
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        dim = config.observation_dim
        if config.lstm_hidden > 0:
            self.encoder: nn.LSTM | None = nn.LSTM(dim, config.lstm_hidden, batch_first=True)
            features = config.lstm_hidden
        else:
            self.encoder = None
            features = dim * config.history_length
        self.head = _mlp(features, config.hidden, ACTION_DIM)

    def preactivation(self, history: Tensor) -> Tensor:
        """The head's outputs before the tanh, ``z`` with ``action = tanh(z)``.

        Args:
            history: ``(B, H, D)`` scaled observations, oldest first (``(H, D)`` for one).

        Returns:
            ``(B, 5)`` (or ``(5,)``) unbounded pre-activations.
        """
        single = history.dim() == 2
        if single:
            history = history.unsqueeze(0)
        if self.encoder is not None:
            _, (h, _) = self.encoder(history)
            features = h[-1]
        else:
            features = history.flatten(-2)
        z = self.head(features)
        return z.squeeze(0) if single else z

    def preactivation_with(self, params: Mapping[str, Tensor], history: Tensor) -> Tensor:
        """:meth:`preactivation` of a ``(B, H, D)`` batch with other weights of this shape.

        The same computation (the same ``torch.lstm`` kernel and linear layers) on tensors
        keyed like this module's ``state_dict`` (e.g. the TD3 target actor's), without
        swapping them into the module as ``torch.func.functional_call`` does (≈ 0.1 ms of
        Python per call, a third of a small forward).

        Args:
            params: ``encoder.weight_ih_l0`` … ``head.4.bias`` → tensors.
            history: ``(B, H, D)`` scaled observations, oldest first.

        Returns:
            ``(B, 5)`` unbounded pre-activations.
        """
        if self.encoder is not None:
            zeros = history.new_zeros(1, history.shape[0], self.encoder.hidden_size)
            weights = [params[f"encoder.{name}"] for name in self.encoder._flat_weights_names]
            # nn.LSTM.forward's own call (one layer, biases, unidirectional, batch first):
            # oneDNN's fused LSTM, faster than any per-step formulation tried here
            _, h, _ = torch.lstm(history, (zeros, zeros), weights, True, 1, 0.0, False, False, True)
            x = h[-1]
        else:
            x = history.flatten(-2)
        layers = [str(k) for k, m in enumerate(self.head) if isinstance(m, nn.Linear)]
        for i, k in enumerate(layers):
            x = fast_linear(x, params[f"head.{k}.weight"], params[f"head.{k}.bias"])
            if i < len(layers) - 1:
                x = torch.relu(x)
        return x

    def forward(self, history: Tensor) -> Tensor:
        """Actions of a batch of histories.

        Args:
            history: ``(B, H, D)`` scaled observations, oldest first (``(H, D)`` for one).

        Returns:
            ``(B, 5)`` (or ``(5,)``) action vectors in [-1, 1].
        """
        return torch.tanh(self.preactivation(history))


class Critic(nn.Module):
    """One Q-network: ``(history (B, H, D), action (B, 5))`` → ``(B, 1)``.

    Args:
        config: network sizes.
    """

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.config = config
        self.net = _mlp(
            config.observation_dim * config.history_length + ACTION_DIM, config.hidden, 1
        )

    def forward(self, history: Tensor, action: Tensor) -> Tensor:
        """Q-values ``(B, 1)`` of actions ``(B, 5)`` after histories ``(B, H, D)``."""
        return self.net(torch.cat([history.flatten(-2), action], dim=-1))

    def stacked(self, params: Any, history: Tensor, action: Tensor) -> Tensor:
        """K critics at once, from stacked weights: this module's layers with a leading K dim.

        Args:
            params: this module's parameters stacked ``(K, ...)`` (a TensorDict keyed
                ``net.<layer>.weight`` / ``bias``, as ``TD3Loss`` keeps the twin critics).
            history: ``(B, H, D)``.
            action: ``(B, 5)``.

        Returns:
            ``(K, B)`` Q-values: the same as :meth:`forward` with each critic's weights (up
            to float rounding).
        """
        net = params["net"]
        first = self._layers()[0]
        weight, bias = net[first]["weight"], net[first]["bias"]  # (K, out, F), (K, out)
        k, out, features = weight.shape
        x = torch.cat([history.flatten(-2), action], dim=-1)  # (B, F)
        # The K critics read the same input: their first layers are one (B, F) x (F, K·out)
        # product (the largest of the update, F = H·D + 5 = 861 for Table II) instead of a
        # batched one over an expanded input; its weight gradient is one product too.
        y = fast_linear(x, weight.reshape(k * out, features), bias.reshape(k * out))
        y = torch.relu(y)
        return self._rest(net, [y[:, i * out : (i + 1) * out] for i in range(k)])

    def stacked_split(self, params: Any, history_part: Tensor, action: Tensor) -> Tensor:
        """:meth:`stacked` with the history's share of the first layer already computed.

        The first layer is ``W [h, a] + b = (W_h h + b) + W_a a``; with ``history_part`` =
        :meth:`history_part` (``W_h h + b``, constant in the actor loss where the critics'
        weights are detached), the backward pass to the action multiplies by the 5 action
        columns only instead of all ``H·D + 5``.

        Args:
            params: stacked parameters as in :meth:`stacked`.
            history_part: ``(K, B, out)`` from :meth:`history_part`.
            action: ``(B, 5)``.

        Returns:
            ``(K, B)`` Q-values (:meth:`stacked`'s, up to float rounding).
        """
        net = params["net"]
        weight = net[self._layers()[0]]["weight"]  # (K, out, F)
        features = weight.shape[-1] - action.shape[-1]
        hidden = [
            torch.relu(history_part[i] + F.linear(action, weight[i, :, features:]))
            for i in range(weight.shape[0])
        ]
        return self._rest(net, hidden)

    def history_part(self, params: Any, history: Tensor) -> Tensor:
        """``(K, B, out)``: ``W_h h + b`` of stacked first layers (see :meth:`stacked_split`)."""
        net = params["net"]
        first = self._layers()[0]
        weight, bias = net[first]["weight"], net[first]["bias"]
        flat = history.flatten(-2)
        features = flat.shape[-1]
        return torch.stack(
            [fast_linear(flat, weight[i, :, :features], bias[i]) for i in range(weight.shape[0])]
        )

    def _layers(self) -> list[str]:
        """Names (indices in ``net``) of the linear layers."""
        return [str(k) for k, m in enumerate(self.net) if isinstance(m, nn.Linear)]

    def _rest(self, net: Any, hidden: list[Tensor]) -> Tensor:
        """The layers after the first, critic by critic on ``(B, hidden)``; ``(K, B)``."""
        layers = self._layers()[1:]
        out = []
        for i, x in enumerate(hidden):
            for j, k in enumerate(layers):
                x = fast_linear(x, net[k]["weight"][i], net[k]["bias"][i])
                if j < len(layers) - 1:
                    x = torch.relu(x)
            out.append(x.squeeze(-1))
        return torch.stack(out)


def saturation_penalty(preactivation: Tensor, bound: float) -> Tensor:
    """Mean over the batch of ``Σ_i max(0, |z_i| − bound)²``: zero inside tanh's working range.

    tanh's gradient vanishes at large ``|z|`` (``1 − tanh²(3) ≈ 0.01``), so once an output has
    been pushed there (by the GA's mutations or by TD3 itself) the critic's gradient can no
    longer pull it back; this penalty's gradient grows with ``|z|`` instead. With ``bound = 2``
    (``tanh(2) = 0.96``) actions up to 96 % of their range cost nothing.

    Args:
        preactivation: ``(B, 5)`` pre-tanh outputs.
        bound: ``|z|`` below which nothing is charged.

    Returns:
        A scalar.
    """
    excess = (preactivation.abs() - bound).clamp(min=0.0)
    return excess.square().sum(-1).mean()


def control_l2(preactivation: Tensor) -> Tensor:
    """Mean over the batch of ``z₃² + z₄²``, the pre-tanh heading offset and acceleration.

    Args:
        preactivation: ``(B, 5)`` pre-tanh outputs.

    Returns:
        A scalar.
    """
    return preactivation[..., MANEUVER_DIM:].square().sum(-1).mean()


def decode_action(action: Tensor) -> tuple[Tensor, Tensor]:
    """Split action vectors into the env's hierarchical action.

    Args:
        action: ``(..., 5)`` action vectors in [-1, 1] (values outside are clipped).

    Returns:
        ``(maneuver (...,) int64 in {0, 1, 2}, control (..., 2) float32)`` with
        control = ``[heading offset rad ∈ [-0.5, 0.5], acceleration m/s² ∈ [-5, 5]]``.
    """
    maneuver = action[..., :MANEUVER_DIM].argmax(dim=-1)
    scale = torch.tensor(CONTROL_SCALE, dtype=action.dtype, device=action.device)
    control = action[..., MANEUVER_DIM:].clamp(-1.0, 1.0) * scale
    return maneuver, control.float()


def actor_vector(actor: nn.Module) -> Tensor:
    """The actor's weights flattened into one vector (the GA genome)."""
    return torch.nn.utils.parameters_to_vector(actor.parameters()).detach()


def load_actor_vector(actor: nn.Module, vector: Tensor) -> None:
    """Write a flattened genome back into the actor's weights (in place)."""
    with torch.no_grad():
        torch.nn.utils.vector_to_parameters(vector.to(torch.float32), actor.parameters())
