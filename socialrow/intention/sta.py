"""The spatial-temporal attention (S-TA) intention model of the paper (§III-A, eq. 1–4).

At each step ``t`` of a window the model sees ``L`` raw region vectors ``r_t^i`` (see
:mod:`socialrow.intention.features`: ``L = 9`` regions of 20 features).

* **Region vectors** — the paper's convolutional layers turn an image into region vectors; here
  a 1 × 1 convolution over the 3 × 3 grid does: ``v_t^i = ReLU(W_e r_t^i + p_i)``, one linear
  layer shared by all regions plus a learned embedding ``p_i`` of the region's place in the
  grid (``encoder_dim`` wide; ``encoder_dim=0`` uses the standardised raw vectors instead).
  The embedding matters: eq. (1) sums the regions, and without it ``z_t`` could not say which
  region a neighbour came from beyond the signs of its offsets.

* **Spatial attention** (eq. 2, additive form): ``e_t^i = w^T tanh(W_v v_t^i + W_h h_{t−1} + b)``,
  ``α_t = softmax_i(e_t^i)`` over the regions present at ``t`` (absent regions get ``−inf``
  before the softmax; a step with no region present gets ``α_t = 0`` and ``z_t = 0``, without
  NaN). The paper prints eq. (2) as ``softmax(ω_v·v_t^i + ω_h·h_{t−1})``; taken literally the
  ``ω_h·h_{t−1}`` term is the same for every region and cancels in the softmax over ``i``, so
  the hidden state could not steer the attention — the tanh (Bahdanau/Xu et al.) form keeps the
  paper's inputs and lets it.
* **Context** (eq. 1): ``z_t = Σ_i α_t^i v_t^i``.
* **LSTM** (hidden 64, Table II) over ``z_1 … z_T``; an ``LSTMCell`` loop, because ``α_t``
  needs ``h_{t−1}``.
* **Temporal attention** (eq. 3): ``β_{T+1−k} = softmax_k(u_{T+1−k} · h_{T+1−k})`` with one
  learned vector ``u`` per position counted from the window's end (parameter
  ``temporal_query``, shape ``(T, H)``); a shorter window (attachment warm-up) uses the last
  rows of it. **Context** (eq. 4): ``C_T = Σ_t β_t h_t``.
* **FC** head: ``logits = W_o C_T + b_o`` → 3 classes (left, keep, right).

Inputs are standardised inside the model (buffers ``feature_mean``/``feature_std``, set from
training data by :meth:`STA.fit_scaler`), so checkpoints carry their normalisation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch
from torch import Tensor, nn

from socialrow.intention.features import FEATURE_DIM, N_REGIONS, PRESENCE


@dataclass(frozen=True)
class STAConfig:
    """Shape of an S-TA model."""

    lookback_steps: int = 40
    """Longest window T [steps] (4 s at 10 Hz); one temporal query vector per position."""
    n_regions: int = N_REGIONS
    """Regions per step L."""
    feature_dim: int = FEATURE_DIM
    """Width d of a region vector."""
    hidden: int = 64
    """LSTM hidden size H (paper Table II: 64)."""
    attention_dim: int = 32
    """Width of the spatial attention's tanh layer."""
    encoder_dim: int = 64
    """Width of the encoded region vectors ``v_t^i`` (0: the raw standardised vectors). 64 had
    the lowest mean validation loss of 32/64/128 on the 3000 s env dataset (docs/intention.md)."""
    n_classes: int = 3
    """Output classes (left, keep, right)."""

    def __post_init__(self) -> None:
        for name in (
            "lookback_steps",
            "n_regions",
            "feature_dim",
            "hidden",
            "attention_dim",
            "n_classes",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


class STAOutput(NamedTuple):
    """Logits and the attention weights behind them."""

    logits: Tensor
    """(B, 3) class scores."""
    spatial: Tensor
    """(B, T, L) spatial weights α: each step's row sums to 1 (0 on all-absent steps)."""
    temporal: Tensor
    """(B, T) temporal weights β, summing to 1 over t."""


class FeatureScaler(nn.Module):
    """Per-feature standardisation with buffers stored in the checkpoint."""

    feature_mean: Tensor
    feature_std: Tensor

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("feature_mean", torch.zeros(dim))
        self.register_buffer("feature_std", torch.ones(dim))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.feature_mean) / self.feature_std

    @torch.no_grad()
    def fit(self, x: Tensor | np.ndarray, mask: Tensor | np.ndarray | None = None) -> None:
        """Set mean and std from ``x`` (..., d), over the entries where ``mask`` (...) is True.

        A feature with (near) zero spread keeps std 1.
        """
        xt = torch.as_tensor(np.asarray(x), dtype=torch.float32).reshape(-1, x.shape[-1])
        if mask is not None:
            xt = xt[torch.as_tensor(np.asarray(mask)).reshape(-1).bool()]
        if len(xt) == 0:
            return
        mean, std = xt.mean(0), xt.std(0, unbiased=False)
        self.feature_mean.copy_(mean)
        self.feature_std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))


def masked_softmax(scores: Tensor, mask: Tensor | None, dim: int = -1) -> Tensor:
    """Softmax of ``scores`` over ``dim`` with ``mask`` False entries at −inf.

    Rows where the mask is all False come out as all zeros (not NaN).
    """
    if mask is None:
        return torch.softmax(scores, dim=dim)
    any_present = mask.any(dim=dim, keepdim=True)
    filled = scores.masked_fill(~mask, float("-inf"))
    filled = torch.where(any_present, filled, torch.zeros_like(filled))
    return torch.softmax(filled, dim=dim) * any_present


class STA(nn.Module):
    """Spatial-temporal attention intention model (module docstring)."""

    kind = "sta"

    def __init__(self, config: STAConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or STAConfig()
        self.scaler = FeatureScaler(cfg.feature_dim)
        width = cfg.encoder_dim or cfg.feature_dim
        self.encoder: nn.Linear | None = None
        if cfg.encoder_dim:
            self.encoder = nn.Linear(cfg.feature_dim, cfg.encoder_dim)  # W_e (1 × 1 convolution)
            self.region_embedding = nn.Parameter(torch.zeros(cfg.n_regions, cfg.encoder_dim))
        self.attn_v = nn.Linear(width, cfg.attention_dim)  # W_v (and the bias b)
        self.attn_h = nn.Linear(cfg.hidden, cfg.attention_dim, bias=False)  # W_h
        self.attn_w = nn.Linear(cfg.attention_dim, 1, bias=False)  # w
        self.cell = nn.LSTMCell(width, cfg.hidden)
        self.temporal_query = nn.Parameter(torch.randn(cfg.lookback_steps, cfg.hidden) * 0.1)
        self.head = nn.Linear(cfg.hidden, cfg.n_classes)

    def fit_scaler(self, x: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Standardise with training inputs ``x`` (N, T, L, d), over the present regions."""
        self.scaler.fit(x, mask)

    def _check(self, x: Tensor, mask: Tensor | None) -> tuple[Tensor, Tensor]:
        cfg = self.config
        if x.ndim != 4 or x.shape[2:] != (cfg.n_regions, cfg.feature_dim):
            raise ValueError(
                f"x must be (B, T, {cfg.n_regions}, {cfg.feature_dim}), got {tuple(x.shape)}"
            )
        if not 1 <= x.shape[1] <= cfg.lookback_steps:
            raise ValueError(f"window length {x.shape[1]} not in [1, {cfg.lookback_steps}]")
        if mask is None:
            mask = x[..., PRESENCE] > 0.5
        elif mask.shape != x.shape[:3]:
            raise ValueError(f"mask must be {tuple(x.shape[:3])}, got {tuple(mask.shape)}")
        return x, mask.bool()

    def attention(self, x: Tensor, mask: Tensor | None = None) -> STAOutput:
        """Logits plus spatial (B, T, L) and temporal (B, T) attention weights.

        Args:
            x: (B, T, L, d) region vectors, unstandardised.
            mask: (B, T, L) True where a region holds a vehicle; None derives it from the
                presence channel of ``x``.
        """
        x, mask = self._check(x, mask)
        b, t_len = x.shape[:2]
        v = self.scaler(x)  # (B, T, L, d)
        if self.encoder is not None:
            v = torch.relu(self.encoder(v) + self.region_embedding)  # region vectors v_t^i
        v = torch.where(mask[..., None], v, torch.zeros_like(v))
        proj_v = self.attn_v(v)  # (B, T, L, A), W_v v_t^i + b for every step at once
        h = x.new_zeros(b, self.config.hidden)
        c = x.new_zeros(b, self.config.hidden)
        alphas, outputs = [], []
        # unbind once: indexing [:, t] in the loop would make every step's backward fill and
        # add a zero tensor the size of the whole window (O(T²) work)
        steps = zip(proj_v.unbind(1), v.unbind(1), mask.unbind(1), strict=True)
        for proj_t, v_t, mask_t in steps:
            scores = self.attn_w(torch.tanh(proj_t + self.attn_h(h)[:, None])).squeeze(-1)
            alpha = masked_softmax(scores, mask_t)  # (B, L)
            z = (alpha[..., None] * v_t).sum(1)  # eq. (1): Σ_i α_t^i v_t^i
            h, c = self.cell(z, (h, c))
            alphas.append(alpha)
            outputs.append(h)
        hs = torch.stack(outputs, dim=1)  # (B, T, H)
        query = self.temporal_query[-t_len:]  # u_{T+1-k}, aligned to the window's end
        beta = torch.softmax((hs * query).sum(-1), dim=1)  # eq. (3)
        context = torch.einsum("bt,bth->bh", beta, hs)  # eq. (4)
        return STAOutput(self.head(context), torch.stack(alphas, dim=1), beta)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, 3) logits of (left, keep, right) for windows ``x`` (B, T, L, d)."""
        return self.attention(x, mask).logits
