"""The GA fitness (paper eq. 8): ``w1·Safety + w2·Efficiency + w3·Comfort + w4·SCE_Score``.

Each term is a mean over the evaluation episodes (fixed seeds, deterministic policy) of:

* **Safety** ∈ [−1, 1] = ``1 − failed − mean TTC shortfall``: ``failed`` is 1 for a collision
  or leaving the road; the shortfall is the per-step ``max(0, (3.5 s − TTC) / 3.5 s)`` of eq. 11
  averaged over the steps driven.
* **Efficiency** ∈ [0, 1] = ``min(1, mean speed / v_ref) × survived``: ``survived`` is 1 unless
  the episode ended in a failure, then the fraction of the planned duration driven — crashing
  early is not efficient.
* **Comfort** ∈ (0, 1] = ``exp(−mean |jerk| / jerk_scale)`` with the jerk |Δa/Δt| of the
  longitudinal acceleration per 0.1 s step (the paper's "average variation in acceleration").
* **SCE_Score** ∈ (−1, 1) = ``tanh(SCE return / sce_scale)``: the episode's sum of the SCE
  reward r_v + r_c + r_s + r_d + r_t (eq. 9–13), which charges ROW violations by their overlap
  change and age (r_d) besides speed, comfort, TTC and the terminal outcome.

The weights are normalised to sum to 1, so the fitness lies in [−0.4 − 0.3, 1] for the
defaults (w = 0.4, 0.2, 0.1, 0.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from socialrow.agents.sfhldm.config import FitnessWeights
from socialrow.agents.sfhldm.rollout import EpisodeResult

TERMS: tuple[str, ...] = ("safety", "efficiency", "comfort", "sce_score")
"""Names of the fitness terms, in eq. 8's order."""


@dataclass(frozen=True)
class Fitness:
    """A fitness value and its four terms (each a mean over episodes)."""

    value: float
    """The weighted sum."""
    safety: float
    """Safety ∈ [−1, 1]."""
    efficiency: float
    """Efficiency ∈ [0, 1]."""
    comfort: float
    """Comfort ∈ (0, 1]."""
    sce_score: float
    """SCE_Score ∈ (−1, 1)."""

    def terms(self) -> tuple[float, float, float, float]:
        """(Safety, Efficiency, Comfort, SCE_Score)."""
        return (self.safety, self.efficiency, self.comfort, self.sce_score)


def fitness(results: Sequence[EpisodeResult], weights: FitnessWeights, v_ref_mps: float) -> Fitness:
    """The fitness of a policy from its evaluation episodes (module docstring).

    Args:
        results: one or more episodes.
        weights: w1…w4 and the scales of Comfort and SCE_Score.
        v_ref_mps: reference speed of Efficiency [m/s] (the reward's ``v_ref``).
    """
    if not results:
        raise ValueError("fitness needs at least one episode")
    safety = efficiency = comfort = sce = 0.0
    for r in results:
        failed = r.crashed or r.offroad
        safety += 1.0 - float(failed) - r.mean_ttc_shortfall
        survived = min(1.0, r.driven_s / r.planned_s) if failed else 1.0
        efficiency += min(1.0, r.avg_speed_mps / v_ref_mps) * survived
        comfort += math.exp(-r.mean_abs_jerk_mps3 / weights.jerk_scale_mps3)
        sce += math.tanh(r.sce_return / weights.sce_scale)
    n = len(results)
    terms = (safety / n, efficiency / n, comfort / n, sce / n)
    value = sum(w * t for w, t in zip(weights.normalised(), terms, strict=True))
    return Fitness(value, *terms)
