"""Intention inference inside the env: ``env.set_intention_model(IntentionAttachment(model))``.

The env calls the attachment once per step with the step's
:class:`~socialrow.metrics.snapshot.Snapshot` of all N vehicles and writes the returned
``(N, 3)`` probabilities of (left, keep, right) into the observations' intention slots SI_i.

Per call the attachment computes every vehicle's region and ego blocks from the snapshot
(:func:`~socialrow.intention.features.step_features`, vectorised over all vehicles, exactly as the
dataset does), appends them to a per-id ring buffer of ``lookback_s``, and runs one batched
inference per distinct history length.

History rules:

* a vehicle with a full history gets the model's prediction on its last ``lookback_s``;
* one seen for at least ``min_history_s`` but less than ``lookback_s`` (just spawned, or just
  recycled — the env gives recycled vehicles a new id; a jump of more than ``teleport_m`` in
  one step also restarts a history) gets a **partial-window** prediction on the steps it has
  (S-TA aligns its per-position temporal queries to the window's end, the recurrent baselines
  take any length);
* one seen for less than ``min_history_s`` gets the **uniform** prediction (1/3, 1/3, 1/3).

A snapshot whose time is not later than the previous one starts a new episode (all histories
are dropped); calling twice with the same time and ids returns the cached result.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from socialrow.intention.features import (
    EGO_DIM,
    N_REGIONS,
    REGION_DIM,
    FeatureConfig,
    motion_from_states,
    step_features,
)
from socialrow.intention.train import batch_inputs, load_checkpoint

if TYPE_CHECKING:
    from socialrow.metrics.snapshot import Snapshot


class IntentionAttachment:
    """A callable ``snapshot -> (N, 3)`` probabilities (module docstring).

    Args:
        model: a neural intention model (``forward(x, mask) -> logits``) or the path of its
            ``.pt`` checkpoint.
        lookback_s: history fed to the model [s]; at most the model's ``lookback_steps``.
        dt_s: step of the env [s].
        lane_width_m: lane width, to get the lateral offset from the lane centre [m]
            (lane ``k``'s centre is at ``y = k · lane_width_m``, as on socialrow's highway).
        lanes_count: lanes of the road (for the left/right-lane-exists features).
        min_history_s: shorter histories get the uniform prediction [s].
        teleport_m: a step longer than this restarts the vehicle's history [m].
        features: region grid geometry; default: the checkpoint's, else the default grid.
    """

    def __init__(
        self,
        model: nn.Module | str | Path,
        lookback_s: float = 4.0,
        *,
        dt_s: float = 0.1,
        lane_width_m: float = 4.0,
        lanes_count: int = 4,
        min_history_s: float = 1.0,
        teleport_m: float = 10.0,
        features: FeatureConfig | None = None,
    ) -> None:
        if isinstance(model, (str, Path)):
            model = load_checkpoint(model)
        self.model = model.eval()
        self.steps = round(lookback_s / dt_s)
        max_steps = getattr(getattr(model, "config", None), "lookback_steps", self.steps)
        if not 1 <= self.steps <= max_steps:
            raise ValueError(
                f"lookback_s={lookback_s} is {self.steps} steps; the model takes 1 to {max_steps}"
            )
        self.min_steps = max(1, min(self.steps, round(min_history_s / dt_s)))
        self.dt_s, self.lane_width_m, self.lanes_count = dt_s, lane_width_m, lanes_count
        self.teleport_m = teleport_m
        if features is None:
            stored = getattr(model, "checkpoint_meta", {}).get("layout", {}).get("features")
            features = FeatureConfig(**stored) if stored else FeatureConfig()
        self.features = features
        self.reset()

    def reset(self) -> None:
        """Forget every history (a new episode)."""
        cap = 64
        self._slot: dict[int, int] = {}
        self._free: list[int] = list(range(cap))[::-1]
        self._regions = np.zeros((cap, self.steps, N_REGIONS, REGION_DIM), np.float32)
        self._ego = np.zeros((cap, self.steps, EGO_DIM), np.float32)
        self._count = np.zeros(cap, np.int64)
        self._last = np.zeros((cap, 3))  # s, y, speed at the previous step
        self._col = -1
        self._t: float | None = None
        self._cache: tuple[np.ndarray, np.ndarray] | None = None

    def _grow(self) -> None:
        cap = len(self._count)
        self._free.extend(range(2 * cap - 1, cap - 1, -1))
        self._regions = np.concatenate([self._regions, np.zeros_like(self._regions)])
        self._ego = np.concatenate([self._ego, np.zeros_like(self._ego)])
        self._count = np.concatenate([self._count, np.zeros(cap, np.int64)])
        self._last = np.concatenate([self._last, np.zeros((cap, 3))])

    def _slots(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slots of ``ids`` (new ones allocated, vanished ones freed) and whether each is new."""
        current = set(ids.tolist())
        for vid in [v for v in self._slot if v not in current]:
            slot = self._slot.pop(vid)
            self._count[slot] = 0
            self._free.append(slot)
        slots = np.empty(len(ids), np.int64)
        new = np.zeros(len(ids), bool)
        for k, vid in enumerate(ids.tolist()):
            found = self._slot.get(vid)
            if found is None:
                if not self._free:
                    self._grow()
                found = self._free.pop()
                self._slot[vid] = found
                self._count[found] = 0
                new[k] = True
            slots[k] = found
        return slots, new

    def __call__(self, snapshot: Snapshot) -> np.ndarray:
        """(N, 3) float64 probabilities of (left, keep, right), rows summing to 1."""
        ids = np.asarray(snapshot.ids, dtype=np.int64)
        t = float(snapshot.t_s)
        if (
            self._t is not None
            and t == self._t
            and self._cache is not None
            and np.array_equal(self._cache[0], ids)
        ):
            return self._cache[1].copy()
        if self._t is not None and t <= self._t:
            self.reset()
        self._t = t
        n = len(ids)
        out = np.full((n, 3), 1.0 / 3.0)
        if n == 0:
            self._cache = (ids, out)
            return out.copy()
        s = np.asarray(snapshot.s, dtype=np.float64)
        y = np.asarray(snapshot.y, dtype=np.float64)
        heading = (np.asarray(snapshot.heading, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi
        speed = np.asarray(snapshot.speed, dtype=np.float64)
        lane = np.asarray(snapshot.lane, dtype=np.int64)
        slots, new = self._slots(ids)
        prev = self._last[slots]
        jumped = ~new & (np.hypot(s - prev[:, 0], y - prev[:, 1]) > self.teleport_m)
        self._count[slots[jumped]] = 0
        vx, vy, ax = motion_from_states(s, y, heading, speed, prev, new | jumped, self.dt_s)
        offset = np.where(lane >= 0, y - lane * self.lane_width_m, 0.0)
        regions, ego = step_features(
            s, y, vx, vy, heading, speed, ax, lane, offset, self.lanes_count, self.features
        )
        self._col = (self._col + 1) % self.steps
        self._regions[slots, self._col] = regions
        self._ego[slots, self._col] = ego
        self._count[slots] = np.minimum(self._count[slots] + 1, self.steps)
        self._last[slots] = np.stack([s, y, speed], axis=1)
        chrono = (np.arange(self.steps) + self._col + 1) % self.steps
        counts = self._count[slots]
        with torch.no_grad():
            for length in np.unique(counts[counts >= self.min_steps]):
                rows = np.flatnonzero(counts == length)
                cols = chrono[-int(length) :]
                r = torch.from_numpy(self._regions[slots[rows]][:, cols])
                e = torch.from_numpy(self._ego[slots[rows]][:, cols])
                x, mask = batch_inputs(r, e)
                out[rows] = torch.softmax(self.model(x, mask), dim=-1).double().numpy()
        self._cache = (ids.copy(), out)
        return out.copy()
