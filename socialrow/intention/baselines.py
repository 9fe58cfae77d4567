"""The intention baselines of Table III: HMM-BF, HMM-AIO, LSTM-RNN, Bi-LSTM, SlowFast.

All see the same windows as S-TA (:mod:`socialrow.intention.features`).

* **HMM-BF** — behavioural features only: the target's motion per step (lateral offset, vy,
  heading, speed, ax). One hmmlearn ``GaussianHMM`` (diagonal covariances) per class is fitted
  on that class's training windows; a window goes to the feasible class (a lane must exist on
  that side) whose HMM gives it the highest log-likelihood (equal priors: the training set is
  balanced).
* **HMM-AIO** — "all in one": the same plus the traffic context, clearance and speed
  difference of the nearest vehicle in each of the 8 neighbour regions (21 features per step).
* **LSTM-RNN** — one LSTM (hidden 64) over the per-step vector of all region blocks and the ego
  block (``9 × 5 + 15 = 60`` features), last hidden state → FC.
* **Bi-LSTM** — the same, bidirectional; both directions' final states → FC.
* **SlowFast** — two LSTM pathways: *fast* every step with few channels (hidden 16), *slow*
  every 4th step (ending at the window's last step) with hidden 64; a lateral connection feeds
  the fast pathway's state at each slow step into the slow pathway's input; the two final
  states are concatenated → FC.

Neural baselines take ``forward(x, mask=None)`` like :class:`~socialrow.intention.sta.STA`
(``mask`` is accepted and ignored: the presence channel is in their input).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
from hmmlearn.hmm import GaussianHMM
from scipy.special import softmax
from threadpoolctl import threadpool_limits
from torch import Tensor, nn

from socialrow.intention.features import (
    EGO_DIM,
    EGO_REGION,
    FEATURE_DIM,
    N_REGIONS,
    REGION_DIM,
)
from socialrow.intention.sta import FeatureScaler

FLAT_DIM = N_REGIONS * REGION_DIM + EGO_DIM
"""Per-step input width of the recurrent baselines (60)."""


def flatten_steps(x: Tensor) -> Tensor:
    """(B, T, L, d) region vectors → (B, T, L·5 + 7): every region block, the ego block once."""
    b, t_len = x.shape[:2]
    regions = x[..., :REGION_DIM].reshape(b, t_len, -1)
    return torch.cat([regions, x[:, :, EGO_REGION, REGION_DIM:]], dim=-1)


@dataclass(frozen=True)
class RecurrentConfig:
    """Shape of the LSTM-RNN and Bi-LSTM baselines."""

    lookback_steps: int = 40
    """Window length T [steps] (informative: recurrent models accept any length)."""
    hidden: int = 64
    """LSTM hidden size."""
    n_classes: int = 3
    """Output classes."""


@dataclass(frozen=True)
class SlowFastConfig:
    """Shape of the SlowFast baseline."""

    lookback_steps: int = 40
    """Window length T [steps] (informative)."""
    alpha: int = 4
    """The slow pathway sees every ``alpha``-th step."""
    slow_hidden: int = 64
    """Slow pathway LSTM hidden size."""
    fast_hidden: int = 16
    """Fast pathway LSTM hidden size (SlowFast's thin, high-rate pathway)."""
    n_classes: int = 3
    """Output classes."""

    def __post_init__(self) -> None:
        if self.alpha < 1:
            raise ValueError(f"alpha must be >= 1, got {self.alpha}")


class _FlatModel(nn.Module):
    """Shared input handling: flatten per step, standardise."""

    def __init__(self) -> None:
        super().__init__()
        self.scaler = FeatureScaler(FLAT_DIM)

    def fit_scaler(self, x: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Standardise with training inputs ``x`` (N, T, L, d) (all entries, absent ones too)."""
        with torch.no_grad():
            flat = flatten_steps(torch.as_tensor(np.asarray(x), dtype=torch.float32))
        self.scaler.fit(flat)

    def _inputs(self, x: Tensor) -> Tensor:
        if x.ndim != 4 or x.shape[2:] != (N_REGIONS, FEATURE_DIM):
            raise ValueError(f"x must be (B, T, {N_REGIONS}, {FEATURE_DIM}), got {tuple(x.shape)}")
        return self.scaler(flatten_steps(x))


class LSTMRNN(_FlatModel):
    """LSTM-RNN baseline (module docstring)."""

    kind = "lstm-rnn"

    def __init__(self, config: RecurrentConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or RecurrentConfig()
        self.lstm = nn.LSTM(FLAT_DIM, cfg.hidden, batch_first=True)
        self.head = nn.Linear(cfg.hidden, cfg.n_classes)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, 3) logits for windows ``x`` (B, T, L, d)."""
        _, (h_n, _) = self.lstm(self._inputs(x))
        return self.head(h_n[-1])


class BiLSTM(_FlatModel):
    """Bi-LSTM baseline (module docstring)."""

    kind = "bi-lstm"

    def __init__(self, config: RecurrentConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or RecurrentConfig()
        self.lstm = nn.LSTM(FLAT_DIM, cfg.hidden, batch_first=True, bidirectional=True)
        self.head = nn.Linear(2 * cfg.hidden, cfg.n_classes)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, 3) logits for windows ``x`` (B, T, L, d)."""
        _, (h_n, _) = self.lstm(self._inputs(x))
        return self.head(torch.cat([h_n[-2], h_n[-1]], dim=-1))


class SlowFast(_FlatModel):
    """SlowFast baseline (module docstring)."""

    kind = "slowfast"

    def __init__(self, config: SlowFastConfig | None = None) -> None:
        super().__init__()
        self.config = cfg = config or SlowFastConfig()
        self.fast = nn.LSTM(FLAT_DIM, cfg.fast_hidden, batch_first=True)
        self.slow = nn.LSTM(FLAT_DIM + cfg.fast_hidden, cfg.slow_hidden, batch_first=True)
        self.head = nn.Linear(cfg.slow_hidden + cfg.fast_hidden, cfg.n_classes)

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        """(B, 3) logits for windows ``x`` (B, T, L, d)."""
        inputs = self._inputs(x)
        fast_out, (fast_h, _) = self.fast(inputs)
        t_len = inputs.shape[1]
        idx = torch.arange(t_len - 1, -1, -self.config.alpha, device=x.device).flip(0)
        lateral = torch.cat([inputs[:, idx], fast_out[:, idx]], dim=-1)  # fast → slow
        _, (slow_h, _) = self.slow(lateral)
        return self.head(torch.cat([slow_h[-1], fast_h[-1]], dim=-1))


# ---------------------------------------------------------------------------- HMMs
HMMFeatures = Literal["bf", "aio"]
EGO_MOTION = slice(0, 5)
"""The ego block's continuous features (lateral offset, vy, heading, speed, ax)."""


def hmm_sequences(
    regions: np.ndarray, ego: np.ndarray, features: HMMFeatures, range_m: float = 60.0
) -> np.ndarray:
    """Per-step observation vectors of the HMM baselines (continuous features only).

    Args:
        regions: (N, T, L, 5) region blocks.
        ego: (N, T, 15) ego blocks.
        features: ``bf`` — the target's motion (lateral offset, vy, heading, speed, ax: 5);
            ``aio`` — plus, for each of the 8 neighbour regions, the clearance ``|dx|`` and
            ``dvx`` of its nearest vehicle (an empty region reads as a vehicle at ``range_m``
            moving at the target's speed): 21.
        range_m: clearance of an empty region [m] (the grid's reach).

    Returns:
        (N, T, F) float64 observations.
    """
    motion = np.asarray(ego, dtype=np.float64)[..., EGO_MOTION]
    if features == "bf":
        return motion
    if features != "aio":
        raise ValueError(f"features must be 'bf' or 'aio', got {features!r}")
    neighbours = [r for r in range(N_REGIONS) if r != EGO_REGION]
    block = np.asarray(regions, dtype=np.float64)[:, :, neighbours]
    present = block[..., 0] > 0.5
    clearance = np.where(present, np.abs(block[..., 1]), range_m)
    dvx = np.where(present, block[..., 3], 0.0)
    context = np.stack([clearance, dvx], axis=-1)
    n, t_len = context.shape[:2]
    return np.concatenate([motion, context.reshape(n, t_len, -1)], axis=-1)


def lane_feasibility(ego: np.ndarray) -> np.ndarray:
    """(N, 3) whether left / keep / right is possible at the window's end (a lane exists)."""
    last = np.asarray(ego)[:, -1]
    return np.stack([last[:, 5] > 0.5, np.ones(len(last), bool), last[:, 6] > 0.5], axis=1)


@dataclass(frozen=True)
class HMMConfig:
    """HMM-BF / HMM-AIO settings."""

    features: HMMFeatures = "bf"
    """``bf`` (behavioural) or ``aio`` (all in one: plus traffic context)."""
    n_states: int = 4
    """Hidden states per class HMM."""
    n_iter: int = 25
    """Baum-Welch iterations."""
    max_train_windows: int = 1000
    """Training windows per class HMM (a seeded subset when there are more)."""
    min_covar: float = 1e-2
    """Variance floor on the standardised features."""


class HMMClassifier:
    """One Gaussian HMM per class (hmmlearn), maximum log-likelihood decision.

    The left/right-lane-exists flags are not Gaussian observations: they rule a class out
    instead (no left lane: not *left*), so the decision is the most likely feasible class.
    """

    def __init__(self, config: HMMConfig | None = None) -> None:
        self.config = config or HMMConfig()
        self.kind = f"hmm-{self.config.features}"
        self.models: list[GaussianHMM] = []
        self._mean: np.ndarray | None = None
        self._std: np.ndarray | None = None

    def fit(
        self, regions: np.ndarray, ego: np.ndarray, label: np.ndarray, seed: int
    ) -> HMMClassifier:
        """Fit the per-class HMMs on windows ``(N, T, L, 5)``, ``(N, T, 15)`` with labels (N,).

        Raises:
            ValueError: a class has no training window.
        """
        cfg = self.config
        seqs = hmm_sequences(regions, ego, cfg.features)
        flat = seqs.reshape(-1, seqs.shape[-1])
        self._mean = flat.mean(0)
        std = flat.std(0)
        self._std = np.where(std > 1e-6, std, 1.0)
        seqs = (seqs - self._mean) / self._std
        rng = np.random.default_rng(seed)
        self.models = []
        for c in range(3):
            idx = np.flatnonzero(label == c)
            if idx.size == 0:
                raise ValueError(f"no training window of class {c}")
            if idx.size > cfg.max_train_windows:
                idx = rng.choice(idx, cfg.max_train_windows, replace=False)
            data = seqs[idx]
            state = int(rng.integers(2**31 - 1))
            self.models.append(self._fit_one(data, state))
        return self

    def _fit_one(self, data: np.ndarray, random_state: int) -> GaussianHMM:
        flat, lengths = data.reshape(-1, data.shape[-1]), [data.shape[1]] * len(data)
        for implementation in ("scaling", "log"):  # scaling is faster; log never underflows
            model = GaussianHMM(
                n_components=self.config.n_states,
                covariance_type="diag",
                n_iter=self.config.n_iter,
                min_covar=self.config.min_covar,
                random_state=random_state,
                implementation=implementation,
            )
            # scikit-learn's k-means (hmmlearn's initialisation) oversubscribes OpenMP threads
            # badly on small, busy machines: one thread is many times faster here.
            try:
                with threadpool_limits(limits=1):
                    model.fit(flat, lengths=lengths)
            except ValueError:
                if implementation == "log":
                    raise
                continue
            model.implementation = "log"  # score in log space: robust on unusual windows
            return model
        raise AssertionError("unreachable")

    def log_likelihood(self, regions: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """(N, 3) log-likelihood of every window under each class HMM."""
        if not self.models or self._mean is None or self._std is None:
            raise RuntimeError("fit() the HMM classifier first")
        seqs = (hmm_sequences(regions, ego, self.config.features) - self._mean) / self._std
        out = np.empty((len(seqs), 3))
        with threadpool_limits(limits=1):
            for c, model in enumerate(self.models):
                for k, seq in enumerate(seqs):
                    out[k, c] = model.score(seq)
        return out

    def predict_proba(self, regions: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """(N, 3) posteriors of the feasible classes under equal priors (softmax of log-lik.)."""
        scores = np.where(lane_feasibility(ego), self.log_likelihood(regions, ego), -np.inf)
        return np.asarray(softmax(scores, axis=1))
