"""The genetic algorithm (DERL) over the actor's weights, with evotorch.

The genome is the actor's flattened weights (``torch.nn.utils.parameters_to_vector``), each
divided by its layer's initialisation bound (:func:`genome_scale`: ``1/√fan_in`` for a linear
layer, ``1/√hidden`` for the LSTM — PyTorch's default ``U(−bound, bound)``), so that
``GaussianMutation``'s N(0, σ) moves every layer by σ of its own scale
(``GAConfig.mutation_scaling = "layer"``). On raw weights (``"absolute"``) σ = 0.1 is ≈ 1.1× a
128-wide layer's init bound, so a mutation replaces a weight rather than perturbing it; without
selection, 20 generations of it triple the actor's mean pre-tanh |z| (0.05 → 0.17, measured
on the full actor), while scaled mutation leaves it at 0.05. (The shipped actors' saturation
came from selection — full braking scored as safe while the env let cars reverse — and from
TD3's vanishing tanh gradient, which the actor loss's saturation penalty now counters.)

The population starts as independently initialised
actors (PyTorch's default initialisation, one seed each), not as uniform noise. Each
generation, evotorch's ``GeneticAlgorithm`` applies ``OnePointCrossOver(tournament_size=…,
cross_over_rate=…)`` and ``GaussianMutation(stdev=…, mutation_probability=…)`` (Table II) to
make as many children as the population holds, and keeps the best ``population`` of parents
and children (elitism). The fitness is deterministic (fixed seeds, deterministic policy), so
parents are not re-evaluated and the best fitness never decreases.

:class:`EnvFitness` measures an actor in the env (:mod:`socialrow.agents.sfhldm.fitness`);
any callable ``actor -> Fitness | float`` works (tests use a quadratic). A fitness function
with a ``batch(actors) -> list[Fitness]`` method scores a whole population at once:
:meth:`EnvFitness.batch` runs every individual's episodes on one ``vector_env`` of
``population × fitness_episodes`` worlds (the same values as one actor at a time, ~2.8× less
CPU for 10 individuals). With ``num_actors > 0`` (``socialrow train sf-hldm --backend ray``)
evotorch spreads the evaluations over that many Ray actors (ray must be installed; the process
connects to Ray first, else evotorch starts a local instance), each scoring its share of the
population the same way; the actors' seeds are drawn without touching the GA's generator
(:meth:`ActorProblem._parallelize`), so the GA evolves the same generations and reaches the
same best fitness as in-process for the same seed.

Interleaved ERL (:meth:`Evolution.inject`): the TD3 actor replaces the worst individual (and
is evaluated), then evolution goes on.
"""

from __future__ import annotations

import copy
import functools
import importlib.util
import math
from collections.abc import Callable, Sequence
from typing import Any

import torch
from evotorch import Problem, Solution, SolutionBatch
from evotorch.algorithms import GeneticAlgorithm
from evotorch.operators import GaussianMutation, OnePointCrossOver
from torch import nn

from socialrow.agents.sfhldm.config import GAConfig, NetworkConfig
from socialrow.agents.sfhldm.fitness import TERMS, Fitness, fitness
from socialrow.agents.sfhldm.networks import Actor, actor_vector, load_actor_vector
from socialrow.agents.sfhldm.rollout import (
    attach_intention,
    attach_intention_per_world,
    policy_of,
    run_episodes,
    run_episodes_batched,
)

FitnessFunction = Callable[[nn.Module], "Fitness | float"]
"""Scores an actor; larger is better."""


class EnvFitness:
    """Fitness of an actor driving in the env on fixed seeds (picklable for Ray actors).

    Args:
        env_options: keyword options of :func:`socialrow.envs.parallel_env` (without seed).
        network: the actor's network config (history length, intention use).
        config: GA config (episodes, their duration and seeds, the weights).
        intention_checkpoint: intention model filling SI_i, or None.
    """

    def __init__(
        self,
        env_options: dict[str, Any],
        network: NetworkConfig,
        config: GAConfig,
        intention_checkpoint: str | None = None,
    ) -> None:
        self.env_options = {**env_options, "duration_s": config.fitness_duration_s}
        self.network = network
        self.config = config
        self.intention_checkpoint = intention_checkpoint
        self._env: Any = None
        self._worlds: dict[int, Any] = {}

    def _make_env(self) -> Any:
        from pathlib import Path

        from socialrow.envs import parallel_env

        env = parallel_env(**self.env_options)
        path = self.intention_checkpoint
        attach_intention(env, Path(path) if path and self.network.use_intention else None)
        return env

    def __call__(self, actor: nn.Module) -> Fitness:
        if self._env is None:
            self._env = self._make_env()
        cfg = self.config
        seeds = range(cfg.fitness_seed, cfg.fitness_seed + cfg.fitness_episodes)
        results = run_episodes(
            self._env,
            policy_of(actor),
            seeds,
            self.network,
        )
        return fitness(results, cfg.weights, self._env.config.reward.v_ref_mps)

    def batch(self, actors: Sequence[nn.Module]) -> list[Fitness]:
        """The fitness of several actors at once: all their episodes on one
        :func:`~socialrow.envs.vector_env` of ``len(actors) × fitness_episodes`` worlds
        (:func:`~socialrow.agents.sfhldm.rollout.run_episodes_batched`), the same values as
        calling this object on each actor."""
        cfg = self.config
        seeds = list(range(cfg.fitness_seed, cfg.fitness_seed + cfg.fitness_episodes))
        worlds = self._worlds.get(len(actors))
        if worlds is None:
            from pathlib import Path

            from socialrow.envs import vector_env

            worlds = vector_env(len(actors) * len(seeds), **self.env_options)
            path = self.intention_checkpoint
            attach_intention_per_world(
                worlds, Path(path) if path and self.network.use_intention else None
            )
            self._worlds[len(actors)] = worlds  # by size: the population's, an injection's
        per_actor = run_episodes_batched(
            worlds, [policy_of(a) for a in actors], seeds, self.network
        )
        v_ref = worlds.config.reward.v_ref_mps
        return [fitness(results, cfg.weights, v_ref) for results in per_actor]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_env"] = None
        state["_worlds"] = {}
        return state


def genome_scale(module: nn.Module) -> torch.Tensor:
    """Per-gene scale of a module's flattened weights: its layer's default init bound.

    ``nn.Linear`` weights and bias: ``1/√in_features``; ``nn.LSTM`` parameters:
    ``1/√hidden_size`` (PyTorch initialises both uniformly within ±that); any other
    parameter: 1.

    Returns:
        ``(n,)`` float32, in ``module.parameters()`` order (as ``parameters_to_vector``).
    """
    bound: dict[int, float] = {}
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            scale = 1.0 / math.sqrt(layer.in_features)
        elif isinstance(layer, nn.LSTM):
            scale = 1.0 / math.sqrt(layer.hidden_size)
        else:
            continue
        for parameter in layer.parameters(recurse=False):
            bound[id(parameter)] = scale
    return torch.cat(
        [
            torch.full((p.numel(),), bound.get(id(p), 1.0), dtype=torch.float32)
            for p in module.parameters()
        ]
    )


class ActorProblem(Problem):
    """An evotorch ``Problem`` whose solutions are an actor's scaled flattened weights (maximised).

    Args:
        make_actor: builds a fresh actor (its shape defines the genome).
        fitness_fn: scores an actor.
        seed: seed of the initial population and of evotorch's generator.
        num_actors: Ray actors for parallel evaluation (0 = in-process).
        scaling: ``layer`` — genome = weights / :func:`genome_scale`, so mutations are relative
            to each layer's scale; ``absolute`` — genome = weights.
    """

    def __init__(
        self,
        make_actor: Callable[[], nn.Module],
        fitness_fn: FitnessFunction,
        seed: int = 0,
        num_actors: int = 0,
        scaling: str = "layer",
    ) -> None:
        if num_actors > 0 and importlib.util.find_spec("ray") is None:
            raise RuntimeError("GA num_actors > 0 needs ray (pip install 'socialrow[ray]')")
        if scaling not in ("layer", "absolute"):
            raise ValueError(f"scaling must be layer or absolute, not {scaling!r}")
        self._make_actor = make_actor
        self._fitness_fn = fitness_fn
        self._init_seed = seed
        self._filled = 0
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self._template = make_actor()
        self.scale = (
            genome_scale(self._template)
            if scaling == "layer"
            else torch.ones(actor_vector(self._template).numel())
        )
        """Weight = genome × scale, per gene."""
        super().__init__(
            "max",
            solution_length=actor_vector(self._template).numel(),
            dtype=torch.float32,
            seed=seed,
            eval_data_length=len(TERMS),
            num_actors=num_actors if num_actors > 0 else None,
        )

    def _parallelize(self) -> None:
        """Start evotorch's Ray actors without moving the GA's random stream.

        evotorch draws the actors' seeds from the problem's generator, which the GA operators
        also draw from; restoring its state afterwards keeps selection, crossover and mutation
        — hence every generation and the best fitness — the same with Ray actors as without.
        """
        generator = self.generator
        state = None if generator is None else generator.get_state()
        super()._parallelize()
        if generator is not None and state is not None:
            generator.set_state(state)

    def seed(self, seed: int | None = None) -> None:
        """Seed the problem's generator: the name evotorch 0.6's ``EvaluationActor`` calls
        (``problem.seed(...)``) where ``Problem`` itself only has ``manual_seed``; without it
        every Ray actor dies in its creation task."""
        self.manual_seed(seed)

    def _fill(self, values: torch.Tensor) -> None:
        with torch.random.fork_rng():
            for row in range(values.shape[0]):
                torch.manual_seed(self._init_seed * 1_000_003 + self._filled)
                self._filled += 1
                values[row] = self.genome(self._make_actor())

    def genome(self, actor: nn.Module) -> torch.Tensor:
        """An actor's genome: its flattened weights divided by :attr:`scale`."""
        return actor_vector(actor) / self.scale

    def load_genome(self, actor: nn.Module, genome: torch.Tensor) -> None:
        """Write a genome into an actor's weights (in place)."""
        load_actor_vector(actor, torch.as_tensor(genome) * self.scale)

    def _evaluate_batch(self, batch: SolutionBatch) -> None:
        """All solutions at once when the fitness function scores batches (``batch``
        method, e.g. :meth:`EnvFitness.batch`), else one by one."""
        scorer = getattr(self._fitness_fn, "batch", None)
        if scorer is None or len(batch) == 0:
            super()._evaluate_batch(batch)
            return
        actors = []
        for values in batch.access_values(keep_evals=True):
            actor = copy.deepcopy(self._template)
            self.load_genome(actor, torch.as_tensor(values))
            actors.append(actor)
        for solution, result in zip(batch, scorer(actors), strict=True):
            solution.set_evals(result.value, list(result.terms()))

    def _evaluate(self, solution: Solution) -> None:
        self.load_genome(self._template, torch.as_tensor(solution.values))
        result = self._fitness_fn(self._template)
        if isinstance(result, Fitness):
            solution.set_evals(result.value, list(result.terms()))
        else:
            solution.set_evals(float(result), [math.nan] * len(TERMS))


class Evolution:
    """A GA run: the problem, evotorch's ``GeneticAlgorithm`` and the best individual so far.

    Args:
        problem: the actor problem.
        config: GA hyper-parameters.
    """

    def __init__(self, problem: ActorProblem, config: GAConfig) -> None:
        self.problem = problem
        self.config = config
        self.algorithm = GeneticAlgorithm(
            problem,
            popsize=config.population,
            operators=[
                OnePointCrossOver(
                    problem,
                    tournament_size=config.tournament_size,
                    cross_over_rate=config.crossover_rate,
                ),
                GaussianMutation(
                    problem,
                    stdev=config.mutation_stdev,
                    mutation_probability=config.mutation_probability,
                ),
            ],
            elitist=True,
            re_evaluate=False,
        )
        self.generation = 0
        """Generations evolved so far."""
        self.best_fitness = -math.inf
        """Best fitness ever seen."""
        self.best_terms: tuple[float, ...] = (math.nan,) * len(TERMS)
        """Safety, Efficiency, Comfort, SCE_Score of the best individual."""
        self.best_vector: torch.Tensor | None = None
        """Genome of the best individual."""

    @property
    def population(self) -> SolutionBatch:
        """The current (evaluated) population."""
        return self.algorithm.population

    def step(self) -> dict[str, float]:
        """Evolve one generation; returns its best and mean fitness and the best's terms."""
        self.algorithm.step()
        self.generation += 1
        return self._record()

    def _record(self) -> dict[str, float]:
        evals = self.population.access_evals()
        fit = evals[:, 0]
        k = int(torch.argmax(fit))
        if float(fit[k]) > self.best_fitness:
            self.best_fitness = float(fit[k])
            self.best_terms = tuple(float(v) for v in evals[k, 1:])
            self.best_vector = self.population.access_values(keep_evals=True)[k].clone()
        out = {"fitness_best": self.best_fitness, "fitness_mean": float(fit.mean())}
        out.update(
            {f"best_{name}": value for name, value in zip(TERMS, self.best_terms, strict=True)}
        )
        return out

    def best_actor_state(self, actor: nn.Module) -> dict[str, torch.Tensor]:
        """Load the best genome into ``actor`` and return its state dict."""
        if self.best_vector is None:
            raise RuntimeError("no generation has been evolved yet")
        self.problem.load_genome(actor, self.best_vector)
        return {k: v.detach().clone() for k, v in actor.state_dict().items()}

    def inject(self, actor: nn.Module) -> float:
        """Interleaved ERL: evaluate ``actor`` and let it replace the worst individual.

        Returns:
            the injected actor's fitness.
        """
        if self.generation == 0:
            self.step()  # the population must exist and be evaluated first
        batch = self.problem.generate_batch(1)
        batch.access_values()[0] = self.problem.genome(actor)
        self.problem.evaluate(batch)
        evals = self.population.access_evals()
        worst = int(torch.argmin(evals[:, 0]))
        self.population.access_values(keep_evals=True)[worst] = batch.access_values(
            keep_evals=True
        )[0]
        evals[worst] = batch.access_evals()[0]
        self._record()
        return float(batch.access_evals()[0, 0])

    def state_dict(self) -> dict[str, Any]:
        """Population, evaluations and counters (tensors and plain values)."""
        return {
            "values": self.population.access_values(keep_evals=True).clone(),
            "evals": self.population.access_evals().clone(),
            "generation": self.generation,
            "best_fitness": self.best_fitness,
            "best_terms": list(self.best_terms),
            "best_vector": self.best_vector,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` (the next step re-evaluates nothing it has)."""
        self.population.access_values(keep_evals=True)[:] = state["values"]
        self.population.access_evals()[:] = state["evals"]
        self.algorithm._first_iter = False  # the restored population is already evaluated
        self.generation = int(state["generation"])
        self.best_fitness = float(state["best_fitness"])
        self.best_terms = tuple(float(v) for v in state["best_terms"])
        self.best_vector = state["best_vector"]


def make_evolution(
    network: NetworkConfig,
    config: GAConfig,
    fitness_fn: FitnessFunction,
    seed: int = 0,
) -> Evolution:
    """An :class:`Evolution` of actors of ``network`` scored by ``fitness_fn``."""
    problem = ActorProblem(
        functools.partial(Actor, network),
        fitness_fn,
        seed=seed,
        num_actors=config.num_actors,
        scaling=config.mutation_scaling,
    )
    return Evolution(problem, config)
