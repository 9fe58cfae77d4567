"""The SCE reward terms of the paper (eq. 9–13) and their weighted sum.

All terms are penalties (≤ 0) except the terminal reward::

    r_v = −ω_v · Σ_t t |v_t − v_ref| / Σ_t t            (9)  speed, time-weighted
    r_c = −ω_c · |a_t − a_{t−1}| / (time_t − time_{t−1}) (10) comfort
    r_s = −ω_s · max(0, (3.5 − TTC) / 3.5)               (11) safety
    r_d = −ω_d · Σ ΔA_ROW_ij · (1 + e^{−β T})            (12) right of way
    r_t = ω_t · {+100 arrived, −60 collision, −40 off-road / wrong lane}  (13)

The sums in (9) run over the episode so far with t the step index; at the first step
(Σ t = 0) the term is ``−ω_v |v_0 − v_ref|``. In (12) the sum runs over the A_ROW overlaps the
vehicle is responsible for (:attr:`StepViolations.responsible_id`), ΔA is the signed change of
the overlap area since the previous step (the whole area at the step an event starts), and T
the event's age; a shrinking overlap therefore earns a small positive term, as in the paper.

Default weights put each per-step term at O(0.01–0.1) for typical values, so that 400 steps
(40 s) of ordinary driving cost O(10) against the one-off terminal rewards ±O(100) of the paper:
a 2–5 m/s speed deviation gives r_v ≈ −0.02…−0.05; a 0.5 m/s² change of acceleration within
0.1 s gives r_c ≈ −0.025; a TTC of 1.75 s gives r_s = −0.05. The A_ROW term is weighted up so
that social compliance is felt: a cut-in adding 2 m² of overlap at its start gives r_d = −4,
and over a whole event, entering and leaving, it nets about −ω_d × peak area.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from socialrow.metrics.geometry import FloatArray, _as_int_vector, _as_vector
from socialrow.metrics.violations import StepViolations


@dataclass(frozen=True)
class RewardWeights:
    """Weights and constants of the SCE reward (eq. 9–13)."""

    # The per-step weights are scaled so that a whole 40 s episode of ordinary driving costs far
    # less than a collision (-60): with ω_v = 0.1 a 4 m/s speed deficit alone cost -160 per
    # episode, and learners found crashing early cheaper than driving on.
    speed: float = 0.01
    """ω_v [1/(m/s)], >= 0: weight of the time-weighted speed deviation."""
    comfort: float = 0.005
    """ω_c [1/(m/s³)], >= 0: weight of the change of acceleration per time."""
    safety: float = 0.1
    """ω_s [-], >= 0: weight of the TTC shortfall (a fraction in [0, 1])."""
    row: float = 1.0
    """ω_d [1/m²], >= 0: weight of the A_ROW overlap change."""
    terminal: float = 1.0
    """ω_t [-], >= 0: scale of the terminal reward."""
    v_ref_mps: float = 15.0
    """Reference speed v_ref [m/s], > 0."""
    beta_per_s: float = 1.0
    """Decay rate β of the A_ROW term [1/s], >= 0."""
    ttc_threshold_s: float = 3.5
    """TTC below which the safety penalty starts [s], > 0."""
    arrived: float = 100.0
    """Terminal reward for a safe arrival [-]."""
    collision: float = -60.0
    """Terminal reward for a collision [-]."""
    offroad: float = -40.0
    """Terminal reward for leaving the road or driving in a wrong lane [-]."""

    def __post_init__(self) -> None:
        for name in ("speed", "comfort", "safety", "row", "terminal", "beta_per_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name in ("v_ref_mps", "ttc_threshold_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        for name in ("arrived", "collision", "offroad"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")


def speed_reward(speeds_mps: ArrayLike, w: RewardWeights) -> float:
    """r_v (eq. 9) at the last step of a speed series.

    Args:
        speeds_mps: ``(T,)`` speeds at steps ``0 … T−1`` of the episode so far [m/s], T >= 1.
        w: weights.

    Returns:
        ``−ω_v Σ_t t|v_t − v_ref| / Σ_t t`` (``−ω_v |v_0 − v_ref|`` for T = 1).
    """
    v = _as_vector("speeds_mps", speeds_mps)
    if v.size == 0:
        raise ValueError("speeds_mps must hold at least one speed")
    dev = np.abs(v - w.v_ref_mps)
    if v.size == 1:
        return -w.speed * float(dev[0])
    t = np.arange(v.size, dtype=np.float64)
    return -w.speed * float(np.dot(t, dev) / t.sum())


class SpeedTerm:
    """Running r_v (eq. 9) for one vehicle or a fixed set of vehicles.

    Args:
        w: weights.

    Example:
        >>> term = SpeedTerm(RewardWeights())
        >>> r_v = term.update(12.0)   # step 0
        >>> r_v = term.update(13.0)   # step 1
    """

    def __init__(self, w: RewardWeights) -> None:
        self.w = w
        self.reset()

    def reset(self) -> None:
        """Starts a new episode."""
        self._step = 0
        self._weighted: FloatArray = np.zeros(())

    def update(self, speed_mps: float | ArrayLike) -> float | FloatArray:
        """Adds the speed(s) of the next step and returns r_v for the episode so far.

        Args:
            speed_mps: speed [m/s], a scalar or an array of a fixed shape across steps.

        Returns:
            r_v (a float for a scalar input, else an array of the input's shape).
        """
        v = np.asarray(speed_mps, dtype=np.float64)
        if not np.isfinite(v).all():
            raise ValueError("speed_mps must be finite")
        dev = np.abs(v - self.w.v_ref_mps)
        k = self._step
        self._step += 1
        if k == 0:
            self._weighted = np.zeros_like(dev)
            out = -self.w.speed * dev
        else:
            self._weighted = self._weighted + k * dev
            out = -self.w.speed * self._weighted / (k * (k + 1) / 2.0)
        return float(out) if out.ndim == 0 else out


def running_speed_reward(
    speed_mps: ArrayLike, weighted: ArrayLike, step: ArrayLike, w: RewardWeights
) -> tuple[FloatArray, FloatArray]:
    """One :meth:`SpeedTerm.update` of many vehicles at once, each at its own step index.

    The batched form of :class:`SpeedTerm` for engines that keep the running sums themselves
    (one episode layer, many worlds): the same operations, so the same floats.

    Args:
        speed_mps: speeds now [m/s], any shape.
        weighted: the running ``Σ k·|v_k − v_ref|`` before this step, broadcastable.
        step: the step index k of each vehicle's episode (0 at its first update), broadcastable.
        w: weights.

    Returns:
        ``(r_v, weighted)``: r_v (eq. 9) now and the updated running sums.
    """
    dev = np.abs(np.asarray(speed_mps, dtype=np.float64) - w.v_ref_mps)
    k = np.asarray(step)
    first = k == 0
    weighted = np.where(first, 0.0, weighted + k * dev)
    # the first step's term is -ω_v·dev; a denominator of 1 there spares np.errstate's cost
    # (the other entries divide by k(k+1)/2 exactly as before)
    r_v = np.where(
        first, -w.speed * dev, -w.speed * weighted / np.where(first, 1.0, k * (k + 1) / 2.0)
    )
    return r_v, weighted


def terminal_rewards(
    arrived: ArrayLike, collided: ArrayLike, offroad: ArrayLike, w: RewardWeights
) -> FloatArray:
    """:func:`terminal_reward` of many vehicles at once (flags of one shape)."""
    out: FloatArray = np.where(
        collided,
        w.terminal * w.collision,
        np.where(offroad, w.terminal * w.offroad, np.where(arrived, w.terminal * w.arrived, 0.0)),
    )
    return out


def comfort_reward(a_t: ArrayLike, a_prev: ArrayLike, dt_s: float, w: RewardWeights) -> FloatArray:
    """r_c (eq. 10): ``−ω_c |a_t − a_{t−1}| / dt``.

    Args:
        a_t: acceleration now [m/s²] (scalar or array).
        a_prev: acceleration at the previous step [m/s²].
        dt_s: time between the two [s], > 0.
        w: weights.

    Returns:
        r_c with the broadcast shape of the inputs.
    """
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s}")
    a1, a0 = np.asarray(a_t, dtype=np.float64), np.asarray(a_prev, dtype=np.float64)
    if not (np.isfinite(a1).all() and np.isfinite(a0).all()):
        raise ValueError("accelerations must be finite")
    out: FloatArray = -w.comfort * np.abs(a1 - a0) / dt_s
    return out


def safety_reward(ttc_s: ArrayLike, w: RewardWeights) -> FloatArray:
    """r_s (eq. 11): ``−ω_s max(0, (τ − TTC) / τ)`` with τ = ``ttc_threshold_s``.

    Args:
        ttc_s: time to collision [s] (scalar or array; inf = no conflict; negative values are
            treated as 0).
        w: weights.

    Returns:
        r_s with the shape of ``ttc_s``, in ``[−ω_s, 0]``.
    """
    ttc = np.asarray(ttc_s, dtype=np.float64)
    if np.isnan(ttc).any():
        raise ValueError("ttc_s must not be NaN")
    tau = w.ttc_threshold_s
    out: FloatArray = -w.safety * np.maximum(0.0, (tau - np.maximum(ttc, 0.0)) / tau)
    return out


def row_reward(delta_area_m2: ArrayLike, age_s: ArrayLike, w: RewardWeights) -> float:
    """r_d (eq. 12): ``−ω_d Σ ΔA (1 + e^{−β T})`` over one vehicle's responsible overlaps.

    Args:
        delta_area_m2: ``(K,)`` overlap area changes since the previous step [m²].
        age_s: ``(K,)`` time since each event started [s], >= 0.
        w: weights.

    Returns:
        r_d (0 for K = 0).
    """
    d = _as_vector("delta_area_m2", delta_area_m2)
    age = _as_vector("age_s", age_s, d.shape[0], min_value=0.0)
    return -w.row * float(np.sum(d * (1.0 + np.exp(-w.beta_per_s * age))))


def row_rewards(step: StepViolations, ids: ArrayLike, w: RewardWeights) -> FloatArray:
    """r_d (eq. 12) of many vehicles at once, charging each overlap to its responsible id.

    Args:
        step: the tracker's result for this step.
        ids: ``(N,)`` vehicle ids.
        w: weights.

    Returns:
        ``(N,)`` r_d per id (0 for ids responsible for nothing).
    """
    q = _as_int_vector("ids", ids)
    out = np.zeros(q.shape[0])
    if len(step) == 0 or q.size == 0:
        return out
    order = np.argsort(q, kind="stable")
    sq = q[order]
    pos = np.minimum(np.searchsorted(sq, step.responsible_id), sq.size - 1)
    hit: NDArray[np.bool_] = sq[pos] == step.responsible_id
    terms = step.delta_area_m2 * (1.0 + np.exp(-w.beta_per_s * step.age_s))
    np.add.at(out, order[pos[hit]], -w.row * terms[hit])
    return out


def terminal_reward(arrived: bool, collided: bool, offroad: bool, w: RewardWeights) -> float:
    """r_t (eq. 13), scaled by ω_t. A collision outranks off-road, which outranks arrival.

    Args:
        arrived: the vehicle reached its destination safely.
        collided: the vehicle crashed.
        offroad: the vehicle left the road or drove in a wrong lane.
        w: weights.

    Returns:
        ``ω_t · collision`` / ``ω_t · offroad`` / ``ω_t · arrived`` / 0.
    """
    if collided:
        return w.terminal * w.collision
    if offroad:
        return w.terminal * w.offroad
    if arrived:
        return w.terminal * w.arrived
    return 0.0


def sce_reward(
    *,
    r_v: float,
    accel_mps2: float,
    prev_accel_mps2: float,
    dt_s: float,
    ttc_s: float,
    row_delta_area_m2: ArrayLike = (),
    row_age_s: ArrayLike = (),
    arrived: bool = False,
    collided: bool = False,
    offroad: bool = False,
    w: RewardWeights,
) -> tuple[float, dict[str, float]]:
    """The SCE reward of one vehicle at one step: the sum of eq. (9–13).

    Args:
        r_v: the speed term, from :class:`SpeedTerm` or :func:`speed_reward`.
        accel_mps2: acceleration now [m/s²].
        prev_accel_mps2: acceleration at the previous step [m/s²].
        dt_s: step [s].
        ttc_s: time to collision [s] (inf = none).
        row_delta_area_m2: ``(K,)`` overlap changes of the events this vehicle is responsible
            for [m²].
        row_age_s: ``(K,)`` ages of those events [s].
        arrived: terminal flag.
        collided: terminal flag.
        offroad: terminal flag.
        w: weights.

    Returns:
        ``(total, {"speed": r_v, "comfort": r_c, "safety": r_s, "row": r_d, "terminal": r_t})``.
    """
    parts = {
        "speed": float(r_v),
        "comfort": float(comfort_reward(accel_mps2, prev_accel_mps2, dt_s, w)),
        "safety": float(safety_reward(ttc_s, w)),
        "row": row_reward(row_delta_area_m2, row_age_s, w),
        "terminal": terminal_reward(arrived, collided, offroad, w),
    }
    return sum(parts.values()), parts
