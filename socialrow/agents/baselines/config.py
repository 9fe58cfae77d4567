"""Configuration of the DQN-family baselines (paper §IV-C): one frozen dataclass per family.

The budget matches SF-HLDM's so the comparison is fair: 100,000 training steps (agent
decisions, 5 × Table II's 20,000), replay capacity 1e6, hidden layers of 128, batch 256,
rewards scaled by 0.1, seed 0. A decision holds for ``decision_steps`` = 5 simulation steps
(0.5 s), the usual frame skip of value-based driving agents (highway-env's DQN examples decide
at 1–2 Hz): at 10 Hz a Q-network must tell actions apart by what 0.1 s of them changes, and
DDQN trained that way crashed in 6–10 of 10 episodes. The discount 0.9 per 0.5 s decision is
0.81 per second, highway-env's DQN discount at 1 Hz (a 5 s horizon). Training steps run on
``num_worlds`` worlds of the vectorized engine at once (:func:`socialrow.envs.vector_env`);
greedy evaluation runs on the default (highway-env) engine, where the agents are deployed.
:meth:`DQNConfig.quick` is a tiny configuration for tests and CI only.

``DQfD`` and ``BC+D3QN`` additionally learn from demonstrations of the ``idm`` rule agent,
collected before training; those demonstrator decisions are extra to the 20,000 agent ones.

Checkpoints written before a field existed are read with its old value
(:data:`LEGACY_DEFAULTS`), so they keep driving as they were trained.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar, Literal, Self

if TYPE_CHECKING:  # features.py imports torch; the configuration stays light
    from socialrow.agents.features import Features

LEGACY_DEFAULTS: dict[str, Any] = {
    "decision_steps": 1,
    "num_worlds": 1,
    "features": "table1",
    "lane_change_levels": "all",
}
"""Values of the fields that checkpoints from before them do not record."""


@dataclass(frozen=True)
class DQNConfig:
    """Double DQN training (``ddqn`` and ``dueling-dqn``); the base of the other two."""

    density_veh_km: float = 100.0
    """Traffic density of the training road [vehicles/km, all lanes] (100 = ``medium``); with
    a :attr:`density_schedule`, its value at t = 0."""
    density_schedule: tuple[tuple[float, float], ...] = ()
    """Time-varying density: ``(t_s, veh/km)`` points (``build(density="60-150")`` makes a ramp
    over ``duration_s``); empty: constant ``density_veh_km``."""
    scenario: str = "highway"
    """Road of the training worlds, one of :data:`socialrow.envs.scenarios.SCENARIOS`."""
    duration_s: float = 40.0
    """Training episode duration [s]."""
    seed: int = 0
    """Seed of the networks, the exploration, the replay sampling and the training traffic."""
    steps: int = 100_000
    """Training steps: agent decisions collected, summed over the worlds (5 × Table II's
    20,000 steps; 500,000 simulation steps of 0.1 s)."""
    decision_steps: int = 5
    """Simulation steps (0.1 s each) a decision's action is held for."""
    num_worlds: int = 32
    """Worlds of the vectorized engine stepped at once while collecting (one agent each)."""
    features: Features = "lanes"
    """Network inputs (:func:`socialrow.agents.features.network_inputs`)."""
    lane_change_levels: Literal["all", "hold"] = "hold"
    """Accelerations offered with a lane change: ``hold`` only 0 m/s² (seven actions,
    :data:`~socialrow.agents.baselines.actions.LANE_ACTIONS`), ``all`` the five levels (15)."""
    hidden: int = 128
    """Features of each hidden layer (Table II)."""
    hidden_layers: int = 2
    """Hidden layers before the Q-values (dueling: one shared, then one per stream)."""
    gamma: float = 0.9
    """Discount factor per decision (0.9 per 0.5 s = 0.81 per second)."""
    buffer_size: int = 1_000_000
    """Replay capacity [transitions] (Table II); storage is allocated for at most
    ``steps`` (+ demonstrations) since a run never holds more."""
    batch_size: int = 256
    """Transitions per gradient update (as SF-HLDM's TD3)."""
    learning_rate: float = 5e-4
    """Adam learning rate."""
    tau: float = 5e-3
    """Target update rate: the target network moves this fraction toward the online one per
    update (torchrl ``SoftUpdate``; a time constant of 200 updates)."""
    learning_starts: int = 2_000
    """Agent decisions collected before the first gradient update."""
    train_every: float = 8.0
    """Agent decisions per gradient update: with 256 per batch each stored decision is drawn
    ≈ 32 times, as in stable-baselines3's highway-env DQN (batch 32, one update per step). One
    update per decision drew each 256 times: the Q-network over-fitted the young buffer, rated
    ordinary states at +1.6 where every reward is negative, and crashed 3 of 4 evaluation
    episodes after 20,000 decisions."""
    reward_scale: float = 0.1
    """Rewards are multiplied by this in the TD targets (±100 terminal rewards become ±10)."""
    loss_function: Literal["l2", "smooth_l1", "l1"] = "smooth_l1"
    """TD regression loss (Huber, as in the DQN papers)."""
    double_dqn: bool = True
    """Double DQN targets: the online network picks argmax_a Q(s', a), the target evaluates it."""
    max_grad_norm: float = 10.0
    """Gradient norm clip per update."""
    epsilon_start: float = 1.0
    """Initial ε of the ε-greedy exploration."""
    epsilon_end: float = 0.02
    """Final ε, reached after ``exploration_steps``. 10 of the 15 discrete actions are lane
    changes, so ε = 0.05 (the usual Atari value) would still throw in an unchecked random lane
    change every ≈ 15 s of "greedy" driving at 2 Hz; 0.02 makes it one per ≈ 40 s."""
    exploration_steps: int = 20_000
    """Agent decisions over which ε anneals linearly (20 % of the budget, as
    stable-baselines3's ``exploration_fraction`` defaults to 10 %): uniform random actions
    change lanes two decisions in three, so a long fully random phase fills the buffer with
    crashes seconds into every episode and leaves few decisions to learn ordinary driving
    from."""
    eval_every: int = 10_000
    """Agent decisions between greedy evaluation episodes (logged to TensorBoard)."""
    eval_episodes: int = 4
    """Greedy episodes per evaluation, on fixed seeds."""
    checkpoint_every: int = 10_000
    """Agent decisions between training checkpoints."""

    algorithms: ClassVar[tuple[str, ...]] = ("ddqn", "dueling-dqn")
    """Algorithms this configuration class trains."""
    _quick: ClassVar[dict[str, Any]] = {
        "duration_s": 5.0,
        "steps": 160,
        "num_worlds": 2,
        "train_every": 1.0,
        "hidden": 32,
        "batch_size": 16,
        "learning_starts": 40,
        "exploration_steps": 100,
        "eval_every": 80,
        "eval_episodes": 1,
        "checkpoint_every": 80,
    }

    def __post_init__(self) -> None:
        points = tuple((float(t), float(v)) for t, v in self.density_schedule)
        object.__setattr__(self, "density_schedule", points)  # JSON lists become pairs
        if points and points[0][1] != self.density_veh_km:
            raise ValueError(
                f"density_veh_km {self.density_veh_km:g} must be the schedule's value at t = 0 "
                f"({points[0][1]:g})"
            )
        positive = ("density_veh_km", "duration_s", "learning_rate", "reward_scale")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        at_least_one = (
            "hidden",
            "hidden_layers",
            "buffer_size",
            "batch_size",
            "decision_steps",
            "num_worlds",
            "exploration_steps",
            "eval_every",
            "eval_episodes",
            "checkpoint_every",
        )
        for name in at_least_one:
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not self.train_every > 0:
            raise ValueError(f"train_every must be positive, got {self.train_every}")
        if self.steps < 0 or self.learning_starts < 0:
            raise ValueError("steps and learning_starts must be >= 0")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if not 0.0 <= self.epsilon_end <= self.epsilon_start <= 1.0:
            raise ValueError(
                "need 0 <= epsilon_end <= epsilon_start <= 1, got "
                f"{self.epsilon_end} and {self.epsilon_start}"
            )
        if self.loss_function not in ("l2", "smooth_l1", "l1"):
            raise ValueError(f"loss_function must be l2, smooth_l1 or l1, not {self.loss_function}")
        if self.lane_change_levels not in ("all", "hold"):
            raise ValueError(
                f"lane_change_levels must be all or hold, not {self.lane_change_levels}"
            )
        if self.features not in ("table1", "lanes"):
            raise ValueError(f"features must be table1 or lanes, not {self.features}")
        if self.max_grad_norm <= 0:
            raise ValueError(f"max_grad_norm must be positive, got {self.max_grad_norm}")

    @classmethod
    def quick(cls, **overrides: Any) -> Self:
        """A tiny budget for tests and CI (seconds on one core); never for results."""
        options: dict[str, Any] = {}
        for klass in reversed(cls.__mro__):
            options.update(getattr(klass, "_quick", {}))
        options.update(overrides)
        return cls.build(**options)

    @classmethod
    def build(cls, **options: Any) -> Self:
        """Build from keyword options, refusing unknown names; ``density`` may be a preset, a
        number, a ramp ``"60-150"`` or ``(t_s, veh/km)`` points."""
        if "density" in options:
            from socialrow.envs.densities import density_fields  # importing envs loads highway-env

            duration = float(options.get("duration_s", cls.duration_s))
            options.update(density_fields(options.pop("density"), duration))
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise TypeError(
                f"unknown {cls.__name__} option(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        return cls(**options)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-like values (what a checkpoint stores); ``scenario`` and
        ``density_schedule`` are left out at their defaults (``highway``, constant), so a
        default run's record is the one of a run from before those fields."""
        data = dataclasses.asdict(self)
        if self.scenario == "highway":
            del data["scenario"]
        if not self.density_schedule:
            del data["density_schedule"]
        return data

    def env_options(self) -> dict[str, Any]:
        """Keyword options of :func:`socialrow.envs.parallel_env` / ``vector_env`` for the
        training road: scenario, density (its schedule, if any) and episode duration."""
        return {
            "scenario": self.scenario,
            "density": self.density_schedule or self.density_veh_km,
            "duration_s": self.duration_s,
        }

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> Self:
        """Inverse of :meth:`to_dict`; unknown keys raise ``TypeError``; fields a checkpoint
        predates take their :data:`LEGACY_DEFAULTS`."""
        return cls.build(**{**LEGACY_DEFAULTS, **dict(values)})


@dataclass(frozen=True)
class DQfDConfig(DQNConfig):
    """DQfD (Hester et al. 2018): demonstrations, pre-training, then mixed replay."""

    demo_steps: int = 5_000
    """Demonstrator (``idm``) decisions collected before training."""
    pretrain_updates: int = 2_000
    """Gradient updates on the demonstrations alone before interacting."""
    n_step: int = 10
    """Look-ahead of the n-step TD loss [decisions] (DQfD: 10)."""
    margin: float = 0.8
    """Large-margin l(a_E, a) for a ≠ a_E in the supervised loss (DQfD: 0.8)."""
    n_step_weight: float = 1.0
    """λ₁: weight of the n-step TD loss."""
    supervised_weight: float = 1.0
    """λ₂: weight of the large-margin supervised loss (on demonstration samples only)."""
    l2_weight: float = 1e-5
    """λ₃: weight of the L2 penalty Σ w² over the Q-network's parameters."""
    demo_fraction: float = 0.25
    """Share of every post-pre-training batch drawn from the demonstrations [0, 1]."""
    epsilon_start: float = 0.2
    """Initial ε (the pre-trained network already drives)."""
    exploration_steps: int = 10_000
    """Agent decisions over which ε anneals linearly (short: the pre-trained network drives)."""

    algorithms: ClassVar[tuple[str, ...]] = ("dqfd",)
    _quick: ClassVar[dict[str, Any]] = {"demo_steps": 60, "pretrain_updates": 10, "n_step": 3}

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.demo_steps < 1 or self.n_step < 1 or self.pretrain_updates < 0:
            raise ValueError("demo_steps and n_step must be >= 1, pretrain_updates >= 0")
        if self.margin < 0 or min(self.n_step_weight, self.supervised_weight) < 0:
            raise ValueError("margin and the loss weights must be >= 0")
        if self.l2_weight < 0:
            raise ValueError(f"l2_weight must be >= 0, got {self.l2_weight}")
        if not 0.0 <= self.demo_fraction <= 1.0:
            raise ValueError(f"demo_fraction must be in [0, 1], got {self.demo_fraction}")


@dataclass(frozen=True)
class BCD3QNConfig(DQNConfig):
    """BC+D3QN: behaviour-cloning pre-training, then double dueling DQN fine-tuning."""

    demo_steps: int = 5_000
    """Demonstrator (``idm``) decisions collected before training; they also pre-fill the
    replay buffer."""
    pretrain_updates: int = 2_000
    """Behaviour-cloning updates (cross-entropy of softmax(Q) against a_E)."""
    epsilon_start: float = 0.2
    """Initial ε (the cloned network already drives)."""
    exploration_steps: int = 10_000
    """Agent decisions over which ε anneals linearly (short: the cloned network drives)."""

    algorithms: ClassVar[tuple[str, ...]] = ("bc-d3qn",)
    _quick: ClassVar[dict[str, Any]] = {"demo_steps": 60, "pretrain_updates": 10}

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.demo_steps < 1 or self.pretrain_updates < 0:
            raise ValueError("demo_steps must be >= 1 and pretrain_updates >= 0")


Demonstrations = Literal["none", "dqfd", "bc"]


@dataclass(frozen=True)
class Algorithm:
    """What distinguishes one baseline from another."""

    name: str
    """Registered agent name and ``socialrow train`` command."""
    title: str
    """Name in the paper's tables."""
    config: type[DQNConfig]
    """Its configuration class."""
    dueling: bool
    """Dueling value/advantage heads (torchrl ``DuelingMlpDQNet``) instead of a plain MLP."""
    demonstrations: Demonstrations
    """How ``idm`` demonstrations are used: not at all, DQfD's losses, or behaviour cloning."""
    summary: str
    """One line for ``--help`` and the docs."""


ALGORITHMS: dict[str, Algorithm] = {
    "ddqn": Algorithm(
        "ddqn",
        "DDQN",
        DQNConfig,
        dueling=False,
        demonstrations="none",
        summary="Double DQN: the online network selects the next action, the target evaluates it.",
    ),
    "dqfd": Algorithm(
        "dqfd",
        "DQfD",
        DQfDConfig,
        dueling=False,
        demonstrations="dqfd",
        summary="DQfD: idm demonstrations, pre-training with 1-step + n-step TD, large-margin "
        "and L2 losses, then mixed agent/demonstration replay.",
    ),
    "bc-d3qn": Algorithm(
        "bc-d3qn",
        "BC+D3QN",
        BCD3QNConfig,
        dueling=True,
        demonstrations="bc",
        summary="BC+D3QN: behaviour cloning of idm demonstrations, then double dueling DQN.",
    ),
    "dueling-dqn": Algorithm(
        "dueling-dqn",
        "DulDQN",
        DQNConfig,
        dueling=True,
        demonstrations="none",
        summary="Dueling DQN: value and mean-subtracted advantage streams on double DQN.",
    ),
}
"""The four baselines of the paper's Tables IV/V, by registered name."""


def algorithm(name: str) -> Algorithm:
    """Look up a baseline by name (``ddqn``, ``dqfd``, ``bc-d3qn``, ``dueling-dqn``)."""
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"unknown baseline {name!r}; use one of {', '.join(ALGORITHMS)}") from None
