"""Configuration of SF-HLDM training: networks, TD3, the genetic algorithm and the fitness.

Every field of every dataclass carries its unit; :func:`table_ii` is the paper's Table II
configuration (the default), :func:`quick` a tiny one for tests and CI. ``to_dict`` /
``from_dict`` convert a :class:`TrainConfig` to and from plain JSON-like values (what a
checkpoint stores) and refuse unknown keys by name.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

Variant = Literal["sf-hldm", "sf-hldm-s", "sf-hldm-e"]
VARIANTS: tuple[str, ...] = ("sf-hldm", "sf-hldm-s", "sf-hldm-e")
"""The full model and its two ablations (paper §IV): ``-s`` without situation awareness,
``-e`` without the evolutionary weight optimisation."""


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the actor and the critics (Table II)."""

    observed_vehicles: int = 8
    """Surrounding-vehicle rows K of the observation ``(1 + K, 10)`` the networks read."""
    history_length: int = 8
    """Observations the networks see, the current one last (1 = the current one only) [steps]."""
    lstm_hidden: int = 64
    """Hidden features of the actor's LSTM over the history; 0 = no LSTM (an MLP)."""
    hidden: int = 128
    """Features of each of the two hidden layers of the actor and of each critic."""
    use_intention: bool = True
    """Feed the intention slots SI_i to the networks (False zeroes them)."""
    features: Literal["table1", "lanes"] = "lanes"
    """Network inputs per observation (:func:`socialrow.agents.features.network_inputs`):
    the scaled Table I rows, plus (``lanes``) the lane-structured gaps and closing speeds."""
    decision_steps: int = 5
    """Simulation steps (0.1 s each) a decision is held for; the history holds one
    observation per decision. At 10 Hz the critic had to tell actions apart by what 0.1 s of
    them changes (see :mod:`socialrow.agents.baselines.config`)."""

    def __post_init__(self) -> None:
        if self.features not in ("table1", "lanes"):
            raise ValueError(f"features must be table1 or lanes, not {self.features!r}")
        for name in ("history_length", "hidden", "decision_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.lstm_hidden < 0 or self.observed_vehicles < 0:
            raise ValueError("lstm_hidden and observed_vehicles must be >= 0")

    @property
    def observation_dim(self) -> int:
        """Features of one encoded observation: ``(1 + K) · 10`` (+ 17 lane features)."""
        from socialrow.agents.features import N_LANE_FEATURES

        lanes = N_LANE_FEATURES if self.features == "lanes" else 0
        return (1 + self.observed_vehicles) * 10 + lanes


NETWORK_LEGACY: dict[str, Any] = {"features": "table1", "decision_steps": 1}
"""Values of the :class:`NetworkConfig` fields that checkpoints from before them lack."""


@dataclass(frozen=True)
class TD3Config:
    """TD3 (Fujimoto et al. 2018) through torchrl's ``TD3Loss`` and ``SoftUpdate``."""

    steps: int = 100_000
    """Training steps: agent decisions collected, summed over the worlds (5 × Table II's
    20,000 steps, the baselines' budget)."""
    train_every: float = 4.0
    """Agent decisions per gradient update: with 256 per batch each stored decision is drawn
    ≈ 64 times (one update per decision drew each 256 times and over-fitted the critics)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity [transitions] (Table II: 1e6)."""
    batch_size: int = 256
    """Transitions per gradient update."""
    gamma: float = 0.97
    """Discount factor per decision (Table II's 0.97 per step)."""
    tau: float = 1e-3
    """Target update rate: targets move this fraction toward the online weights (Table II)."""
    actor_lr: float = 3e-4
    """Initial Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Initial Adam learning rate of the critics."""
    final_lr: float = 1e-6
    """Learning rate reached at the last step, annealed linearly (Table II)."""
    policy_delay: int = 2
    """Critic updates per actor (and target) update."""
    policy_noise: float = 0.2
    """Std of the target-policy smoothing noise, in action units (the action lies in [-1, 1]⁵)."""
    noise_clip: float = 0.5
    """Clip of the target-policy smoothing noise, in action units."""
    exploration_noise: float = 0.1
    """Std of the Gaussian exploration noise added to the whole action vector, action units."""
    learning_starts: int = 1_000
    """Transitions collected before the first gradient update."""
    reward_scale: float = 0.1
    """Rewards are multiplied by this before entering the critic targets (the ±100 terminal
    rewards become ±10)."""
    loss_function: Literal["l2", "smooth_l1", "l1"] = "l2"
    """Critic regression loss (``l2`` as in the TD3 paper)."""
    saturation_weight: float = 1.0
    """Weight of the actor's pre-tanh saturation penalty (added to ``−Q``, see
    :func:`~socialrow.agents.sfhldm.networks.saturation_penalty`); 0 = plain TD3."""
    saturation_bound: float = 2.0
    """Pre-tanh ``|z|`` beyond which the penalty charges (tanh(2) = 0.96 of the range)."""
    control_l2_weight: float = 0.1
    """Weight of ``mean Σ z²`` over the pre-tanh heading offset and acceleration in the actor
    loss: a zero-mean prior on the continuous parameters, so that offsets the critic cannot
    justify decay toward 0 (the lane controller's own steering, constant speed) instead of
    drifting to the bound (a first retraining without it held −0.47 rad, 3.8 m beside the
    lane, and crashed); 0 = none."""

    def __post_init__(self) -> None:
        if self.saturation_weight < 0 or self.saturation_bound <= 0 or self.control_l2_weight < 0:
            raise ValueError(
                "saturation_weight, control_l2_weight must be >= 0 and saturation_bound > 0"
            )
        if self.steps < 0 or self.learning_starts < 0:
            raise ValueError("steps and learning_starts must be >= 0")
        if not self.train_every > 0:
            raise ValueError(f"train_every must be positive, got {self.train_every}")
        for name in ("buffer_size", "batch_size", "policy_delay"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not 0.0 < self.gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr", "final_lr", "reward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("policy_noise", "noise_clip", "exploration_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class FitnessWeights:
    """w1…w4 of the GA fitness (eq. 8); normalised to sum to 1 where used."""

    safety: float = 0.4
    """w1: weight of Safety = 1 − failure rate − mean TTC shortfall, in [−1, 1]."""
    efficiency: float = 0.2
    """w2: weight of Efficiency = mean speed / v_ref × survived fraction, in [0, 1]."""
    comfort: float = 0.1
    """w3: weight of Comfort = exp(−mean |jerk| / jerk_scale), in (0, 1]."""
    sce: float = 0.3
    """w4: weight of SCE_Score = tanh(episode SCE return / sce_scale), in (−1, 1)."""
    jerk_scale_mps3: float = 5.0
    """Jerk at which Comfort falls to 1/e [m/s³]."""
    sce_scale: float = 100.0
    """Episode SCE return at which SCE_Score reaches tanh(1) ≈ 0.76 [-]."""

    def __post_init__(self) -> None:
        weights = (self.safety, self.efficiency, self.comfort, self.sce)
        if any(not (math.isfinite(w) and w >= 0) for w in weights) or sum(weights) <= 0:
            raise ValueError(f"fitness weights must be >= 0 with a positive sum, got {weights}")
        if not (self.jerk_scale_mps3 > 0 and self.sce_scale > 0):
            raise ValueError("jerk_scale_mps3 and sce_scale must be positive")

    def normalised(self) -> tuple[float, float, float, float]:
        """(w1, w2, w3, w4) divided by their sum."""
        total = self.safety + self.efficiency + self.comfort + self.sce
        return (
            self.safety / total,
            self.efficiency / total,
            self.comfort / total,
            self.sce / total,
        )


@dataclass(frozen=True)
class GAConfig:
    """The genetic algorithm (evotorch) over the actor's flattened weights (Table II)."""

    population: int = 50
    """Individuals per generation."""
    generations: int = 100
    """Generations evolved before TD3 starts."""
    tournament_size: int = 5
    """Tournament size of the selection in ``OnePointCrossOver``."""
    crossover_rate: float = 0.8
    """Probability that a selected pair is crossed over (single point)."""
    mutation_probability: float = 0.05
    """Probability that a gene (one weight) is mutated."""
    mutation_stdev: float = 0.1
    """Std of the Gaussian mutation N(0, σ), in genome units (see ``mutation_scaling``)."""
    mutation_scaling: Literal["layer", "absolute"] = "layer"
    """``layer``: the genome is each weight divided by its layer's initialisation bound
    (``1/√fan_in`` for linear layers, ``1/√hidden`` for the LSTM, PyTorch's defaults), so
    N(0, σ) moves every layer by σ of its own scale; ``absolute``: raw weights (σ = 0.1 is then
    ≈ 1.1× a 128-wide layer's whole init bound: a mutation replaces a weight)."""
    fitness_episodes: int = 2
    """Episodes per fitness evaluation, on fixed seeds."""
    fitness_duration_s: float = 20.0
    """Duration of each fitness episode [s]."""
    fitness_seed: int = 10_000
    """First traffic seed of the fitness episodes (the same for every individual)."""
    num_actors: int = 0
    """Ray actors evaluating fitness in parallel (0 = in-process; >0 needs ray)."""
    erl_period_steps: int = 0
    """Interleaved ERL: every this many TD3 steps, inject the TD3 actor into the population
    (replacing the worst) and evolve one generation; 0 = GA before TD3 only (the paper)."""
    weights: FitnessWeights = field(default_factory=FitnessWeights)
    """w1…w4 of the fitness."""

    def __post_init__(self) -> None:
        if self.population < 2 or self.generations < 0:
            raise ValueError("population must be >= 2 and generations >= 0")
        if not 1 <= self.tournament_size <= self.population:
            raise ValueError(
                f"tournament_size must be in [1, population], got {self.tournament_size}"
            )
        for name in ("crossover_rate", "mutation_probability"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.mutation_stdev < 0 or self.fitness_episodes < 1 or self.fitness_duration_s <= 0:
            raise ValueError("mutation_stdev >= 0, fitness_episodes >= 1, fitness_duration_s > 0")
        if self.num_actors < 0 or self.erl_period_steps < 0:
            raise ValueError("num_actors and erl_period_steps must be >= 0")
        if self.mutation_scaling not in ("layer", "absolute"):
            raise ValueError(
                f"mutation_scaling must be layer or absolute, not {self.mutation_scaling!r}"
            )


@dataclass(frozen=True)
class TrainConfig:
    """One SF-HLDM training run."""

    variant: Variant = "sf-hldm"
    """``sf-hldm`` (GA + TD3, LSTM history, intention), ``sf-hldm-s`` (no situation awareness:
    MLP on the current observation, intention zeroed) or ``sf-hldm-e`` (no GA)."""
    density: float | str | tuple[tuple[float, float], ...] = "medium"
    """Traffic density: ``low``/``medium``/``high`` (60/100/150 veh/km), veh/km, a ramp over
    the episode (``"60-150"``, ``"low-high"``) or ``(t_s, veh/km)`` points."""
    scenario: str = "highway"
    """Road of the training worlds, one of :data:`socialrow.envs.scenarios.SCENARIOS`
    (:func:`to_dict` leaves the default out: a run from before the field has the same
    identity)."""
    n_agents: int = 1
    """Controlled vehicles per training world (one shared policy)."""
    duration_s: float = 40.0
    """Training episode duration [s]."""
    seed: int = 0
    """Seed of the networks, the noise, the GA and the training traffic."""
    num_worlds: int = 16
    """Worlds of the vectorized engine (:func:`socialrow.envs.vector_env`) TD3 collects on at
    once; 1 = the highway-env engine (``parallel_env``)."""
    network: NetworkConfig = field(default_factory=NetworkConfig)
    """Actor and critic sizes."""
    td3: TD3Config = field(default_factory=TD3Config)
    """TD3 hyper-parameters."""
    ga: GAConfig = field(default_factory=GAConfig)
    """GA hyper-parameters (ignored by ``sf-hldm-e``)."""
    intention_checkpoint: str | None = "auto"
    """Intention model filling SI_i during training: a ``.pt`` path, ``auto`` (the shipped
    ``sta_intention.pt`` when present) or None; never used by ``sf-hldm-s``."""
    eval_period_steps: int = 10_000
    """Training steps between evaluation episodes (TensorBoard Table IV metrics); 0 = none."""
    eval_episodes: int = 2
    """Evaluation episodes each time, on fixed seeds."""
    eval_seed: int = 20_000
    """First traffic seed of the evaluation episodes."""
    checkpoint_period_s: float = 180.0
    """Wall time between resumable checkpoints ``last.pt`` [s]."""
    log_period_steps: int = 100
    """Training steps between TensorBoard loss scalars."""

    def __post_init__(self) -> None:
        if isinstance(self.density, list | tuple):  # points, also as JSON lists
            points = tuple((float(t), float(v)) for t, v in self.density)
            object.__setattr__(self, "density", points)
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.n_agents < 1 or self.duration_s <= 0 or self.num_worlds < 1:
            raise ValueError("n_agents and num_worlds must be >= 1 and duration_s > 0")
        if self.eval_period_steps < 0 or self.eval_episodes < 0 or self.checkpoint_period_s <= 0:
            raise ValueError("eval_period_steps, eval_episodes >= 0; checkpoint_period_s > 0")
        if self.variant == "sf-hldm-s":
            if self.network.lstm_hidden or self.network.history_length != 1:
                raise ValueError(
                    "sf-hldm-s has no history encoder: lstm_hidden=0, history_length=1"
                )
            if self.network.use_intention:
                raise ValueError("sf-hldm-s never uses the intention slots: use_intention=False")

    @property
    def uses_ga(self) -> bool:
        """Whether the GA initialises the actor (all but ``sf-hldm-e``)."""
        return self.variant != "sf-hldm-e" and self.ga.generations > 0

    def env_options(self, duration_s: float | None = None) -> dict[str, Any]:
        """Keyword options of :func:`socialrow.envs.parallel_env` for this run."""
        return {
            "scenario": self.scenario,
            "density": self.density,
            "n_agents": self.n_agents,
            "duration_s": self.duration_s if duration_s is None else duration_s,
            "observed_vehicles": self.network.observed_vehicles,
        }


def network_for(variant: str) -> NetworkConfig:
    """The network of a variant: ``sf-hldm-s`` is an MLP on the current observation."""
    if variant == "sf-hldm-s":
        return NetworkConfig(history_length=1, lstm_hidden=0, use_intention=False)
    return NetworkConfig()


def table_ii(variant: str = "sf-hldm", **overrides: Any) -> TrainConfig:
    """The paper's Table II configuration of ``variant`` (fields may be overridden)."""
    return TrainConfig(variant=variant, network=network_for(variant), **overrides)  # type: ignore[arg-type]


def quick(variant: str = "sf-hldm", **overrides: Any) -> TrainConfig:
    """A tiny configuration that trains end to end in seconds (tests and CI only)."""
    net = replace(network_for(variant), hidden=32, lstm_hidden=0 if variant == "sf-hldm-s" else 16)
    if variant != "sf-hldm-s":
        net = replace(net, history_length=4)
    options: dict[str, Any] = {
        "variant": variant,
        "duration_s": 5.0,
        "num_worlds": 2,
        "network": net,
        "td3": TD3Config(
            steps=300, batch_size=32, learning_starts=100, buffer_size=10_000, train_every=1.0
        ),
        "ga": GAConfig(
            population=4,
            generations=2,
            tournament_size=2,
            fitness_episodes=1,
            fitness_duration_s=2.0,
        ),
        "eval_period_steps": 150,
        "eval_episodes": 1,
        "log_period_steps": 50,
        "intention_checkpoint": None,
    }
    options.update(overrides)
    return TrainConfig(**options)


def to_dict(config: Any) -> dict[str, Any]:
    """A (nested) config dataclass as plain JSON-like values.

    A :class:`TrainConfig` on the default ``highway`` scenario has no ``scenario`` entry, so
    its dict (``config.json``, a checkpoint's run identity) is the one of a run from before the
    field: such a run resumes, and a resume with another ``--scenario`` differs in it.
    """
    data = dataclasses.asdict(config)
    if isinstance(config, TrainConfig) and config.scenario == "highway":
        del data["scenario"]
    return data


_NESTED = {"network": NetworkConfig, "td3": TD3Config, "ga": GAConfig, "weights": FitnessWeights}


def _build(cls: type, data: dict[str, Any]) -> Any:
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    kwargs = {}
    for key, value in data.items():
        nested = _NESTED.get(key)
        kwargs[key] = (
            _build(nested, value) if nested is not None and isinstance(value, dict) else value
        )
    return cls(**kwargs)


def from_dict(data: dict[str, Any]) -> TrainConfig:
    """Rebuild a :class:`TrainConfig` from :func:`to_dict`'s output (unknown keys raise)."""
    config: TrainConfig = _build(TrainConfig, dict(data))
    return config


def network_from_dict(data: dict[str, Any]) -> NetworkConfig:
    """Rebuild a :class:`NetworkConfig` (unknown keys raise; fields a checkpoint predates take
    their :data:`NETWORK_LEGACY` values)."""
    config: NetworkConfig = _build(NetworkConfig, {**NETWORK_LEGACY, **dict(data)})
    return config
