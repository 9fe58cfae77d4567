"""The GA (evotorch) over a network's flattened weights, and the fitness terms."""

from __future__ import annotations

import math
from itertools import pairwise

import pytest
import torch
from torch import nn

from socialrow.agents.sfhldm.config import FitnessWeights, GAConfig
from socialrow.agents.sfhldm.fitness import fitness
from socialrow.agents.sfhldm.ga import ActorProblem, Evolution
from socialrow.agents.sfhldm.networks import actor_vector
from socialrow.agents.sfhldm.rollout import EpisodeResult

TARGET = torch.linspace(-1.0, 1.0, 3 * 2 + 2)


def _tiny() -> nn.Module:
    return nn.Linear(3, 2)


def _quadratic(net: nn.Module) -> float:
    return -float(((actor_vector(net) - TARGET) ** 2).sum())


def _evolution(seed: int = 0) -> Evolution:
    config = GAConfig(population=12, generations=0, tournament_size=3, mutation_probability=0.3)
    return Evolution(ActorProblem(_tiny, _quadratic, seed=seed), config)


def test_best_fitness_improves_monotonically_on_a_known_quadratic() -> None:
    evolution = _evolution()
    best = [evolution.step()["fitness_best"] for _ in range(25)]
    assert all(b1 >= b0 for b0, b1 in pairwise(best))
    assert best[-1] > best[0] + 0.5 * abs(best[0])
    # the recorded best genome really has the recorded fitness
    net = _tiny()
    evolution.best_actor_state(net)
    assert _quadratic(net) == pytest.approx(best[-1], rel=1e-5)


def test_initial_population_is_freshly_initialised_networks() -> None:
    evolution = _evolution(seed=4)
    values = evolution.population.access_values(keep_evals=True)
    assert values.abs().max() < 1.0  # nn.Linear(3, 2) initialises within ±1/sqrt(3)
    assert len({tuple(v.tolist()) for v in values}) == len(values)


def test_injected_actor_replaces_the_worst() -> None:
    evolution = _evolution()
    evolution.step()
    worst = float(evolution.population.access_evals()[:, 0].min())
    perfect = _tiny()
    torch.nn.utils.vector_to_parameters(TARGET.clone(), perfect.parameters())
    assert evolution.inject(perfect) == pytest.approx(0.0, abs=1e-10)
    evals = evolution.population.access_evals()[:, 0]
    assert float(evals.max()) == pytest.approx(0.0, abs=1e-10)
    assert worst not in evals.tolist()
    assert evolution.best_fitness == pytest.approx(0.0, abs=1e-10)


def test_state_dict_round_trip_continues_the_same_run() -> None:
    a = _evolution()
    for _ in range(3):
        a.step()
    b = _evolution()
    b.load_state_dict(a.state_dict())
    assert b.generation == 3 and b.best_fitness == a.best_fitness
    assert torch.equal(
        b.population.access_values(keep_evals=True), a.population.access_values(keep_evals=True)
    )


def _episode(**changes: object) -> EpisodeResult:
    base = {
        "sce_return": 0.0,
        "steps": 200,
        "driven_s": 20.0,
        "planned_s": 20.0,
        "avg_speed_mps": 15.0,
        "mean_ttc_shortfall": 0.0,
        "mean_abs_jerk_mps3": 0.0,
        "crashed": False,
        "offroad": False,
        "arrived": False,
        "metrics": {},
    }
    base.update(changes)
    return EpisodeResult(**base)  # type: ignore[arg-type]


def test_fitness_terms() -> None:
    w = FitnessWeights()
    perfect = fitness([_episode()], w, v_ref_mps=15.0)
    assert perfect.terms() == pytest.approx((1.0, 1.0, 1.0, 0.0))
    assert perfect.value == pytest.approx(0.4 + 0.2 + 0.1)
    crash = fitness([_episode(crashed=True, driven_s=5.0, sce_return=-100.0)], w, 15.0)
    assert crash.safety == 0.0 and crash.efficiency == pytest.approx(0.25)
    assert crash.sce_score == pytest.approx(math.tanh(-1.0))
    jerky = fitness([_episode(mean_abs_jerk_mps3=5.0, mean_ttc_shortfall=0.5)], w, 15.0)
    assert jerky.comfort == pytest.approx(math.exp(-1.0)) and jerky.safety == pytest.approx(0.5)
    both = fitness([_episode(), _episode(crashed=True, driven_s=5.0, sce_return=-100.0)], w, 15.0)
    assert both.safety == pytest.approx(0.5)
    weighted = fitness([_episode()], FitnessWeights(safety=2, efficiency=0, comfort=0, sce=0), 15.0)
    assert weighted.value == pytest.approx(1.0)
    with pytest.raises(ValueError):
        FitnessWeights(safety=0, efficiency=0, comfort=0, sce=0)


def test_batched_env_fitness_equals_one_actor_at_a_time() -> None:
    """All individuals' episodes on one vector_env give each individual exactly the fitness of
    its own episodes in the vectorized engine's PettingZoo env, and to 1e-9 that of the
    highway-env engine (whose polygon rotation in collision impacts runs through BLAS and can
    differ in the last bit)."""
    from socialrow.agents.sfhldm.config import NetworkConfig
    from socialrow.agents.sfhldm.ga import EnvFitness
    from socialrow.agents.sfhldm.networks import Actor
    from socialrow.agents.sfhldm.rollout import policy_of, run_episodes
    from socialrow.envs import parallel_env

    network = NetworkConfig()
    config = GAConfig(fitness_episodes=2, fitness_duration_s=4.0)
    options = {"density": "high", "n_agents": 2, "observed_vehicles": network.observed_vehicles}
    actors = []
    for seed in range(3):
        torch.manual_seed(seed)
        actors.append(Actor(network))
    batched = EnvFitness(options, network, config).batch(actors)
    env = parallel_env(engine="vectorized", **options, duration_s=config.fitness_duration_s)
    seeds = range(config.fitness_seed, config.fitness_seed + config.fitness_episodes)
    v_ref = env.config.reward.v_ref_mps
    exact = [
        fitness(run_episodes(env, policy_of(a), seeds, network), config.weights, v_ref)
        for a in actors
    ]
    assert batched == exact
    stock = [EnvFitness(options, network, config)(actor) for actor in actors]
    for mine, theirs in zip(batched, stock, strict=True):
        assert mine.terms() == pytest.approx(theirs.terms(), rel=1e-9, abs=1e-12)
    assert len({f.value for f in batched}) == len(actors)  # the actors drive differently


def test_problem_evaluates_a_population_through_the_batch_scorer() -> None:
    calls: list[int] = []

    class Batched:
        def __call__(self, net: nn.Module) -> float:
            raise AssertionError("one by one although a batch scorer exists")

        def batch(self, nets: list[nn.Module]) -> list[object]:
            calls.append(len(nets))
            from socialrow.agents.sfhldm.fitness import Fitness

            return [Fitness(_quadratic(n), 0.0, 0.0, 0.0, 0.0) for n in nets]

    config = GAConfig(population=6, generations=0, tournament_size=2)
    evolution = Evolution(ActorProblem(_tiny, Batched(), seed=0), config)  # type: ignore[arg-type]
    evolution.step()
    assert calls and calls[0] == 6  # the whole initial population in one call
    values = evolution.population.access_values(keep_evals=True)
    evals = evolution.population.access_evals()[:, 0]
    for v, e in zip(values, evals, strict=True):
        net = _tiny()
        torch.nn.utils.vector_to_parameters(v * evolution.problem.scale, net.parameters())
        assert float(e) == pytest.approx(_quadratic(net), rel=1e-6)
