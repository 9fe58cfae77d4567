"""``socialrow train sf-hldm | sf-hldm-s | sf-hldm-e``: thin typer commands over :func:`train`.

``register(train_app)`` adds the three commands to the ``socialrow train`` sub-app;
:func:`main` runs them stand-alone (``python -m socialrow.agents.sfhldm.cli sf-hldm --quick``).
Bad input ends with a one-line reason and exit code 2.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from socialrow.agents.sfhldm.config import VARIANTS, TrainConfig, quick, table_ii, to_dict
from socialrow.cli_support import (
    THREADS_MAX,
    about,
    bad,
    check_choice,
    check_density,
    check_input,
    check_int,
    check_output,
    check_scenario,
    check_seed,
    density_option,
    err_console,
    fail,
    run_app,
)

console = Console()

HELP = {
    "sf-hldm": "Train SF-HLDM: GA (evotorch) over the actor's weights, then TD3 (torchrl) with an "
    "LSTM over the observation history and the intention slots.",
    "sf-hldm-s": "Train the SF-HLDM-S ablation: no situation awareness (MLP on the current "
    "observation, intention slots zeroed), GA then TD3.",
    "sf-hldm-e": "Train the SF-HLDM-E ablation: no evolutionary optimisation (TD3 from a random "
    "initialisation).",
}


def build_config(
    variant: str,
    *,
    quick_run: bool,
    density: str,
    steps: int | None,
    generations: int | None,
    population: int | None,
    fitness_episodes: int | None,
    seed: int,
    n_agents: int,
    ga_workers: int,
    erl_period: int,
    intention: str | None,
    scenario: str = "highway",
) -> TrainConfig:
    """The run's configuration: Table II (or ``quick``) with the command-line overrides.

    ``density`` is as typed (:func:`~socialrow.cli_support.density_option`): a preset name is
    kept as the name, a number becomes veh/km, a ramp stays text and points become pairs.
    """
    from socialrow.envs.densities import parse_density

    try:
        given = density_option(density)
        parsed = parse_density(given)
    except (ValueError, KeyError) as exc:
        raise ValueError(f"--density {density!r}: {exc}") from None
    base = quick(variant) if quick_run else table_ii(variant)
    td3 = base.td3 if steps is None else dataclasses.replace(base.td3, steps=steps)
    ga_changes: dict[str, Any] = {"num_actors": ga_workers, "erl_period_steps": erl_period}
    if generations is not None:
        ga_changes["generations"] = generations
    if population is not None:
        ga_changes["population"] = population
        ga_changes["tournament_size"] = min(base.ga.tournament_size, population)
    if fitness_episodes is not None:
        ga_changes["fitness_episodes"] = fitness_episodes
    ga = dataclasses.replace(base.ga, **ga_changes)
    return dataclasses.replace(
        base,
        density=(
            given
            if not isinstance(parsed, float) or density in ("low", "medium", "high")
            else parsed
        ),
        scenario=scenario,
        seed=seed,
        n_agents=n_agents,
        td3=td3,
        ga=ga,
        intention_checkpoint=intention if not quick_run or intention != "auto" else None,
    )


MAX_STEPS = 1_000_000_000
"""Largest ``--steps`` and ``--erl-period`` [agent decisions]."""
MAX_GENERATIONS = 100_000
"""Largest ``--generations``."""
MAX_POPULATION = 10_000
"""Largest ``--population`` (the genomes are held in memory together)."""
MAX_FITNESS_EPISODES = 1_000
"""Largest ``--fitness-episodes``."""


def _check_options(
    *,
    density: str,
    steps: int | None,
    generations: int | None,
    population: int | None,
    fitness_episodes: int | None,
    seed: int,
    ga_workers: int,
    erl_period: int,
    intention: str | None,
    threads: int,
    backend: str = "local",
    address: str | None = None,
    scenario: str = "highway",
) -> None:
    """Every option that needs no configuration, in one line each (exit code 2)."""
    from socialrow.evaluate import BACKENDS, EvaluationError, check_ray_address, import_ray

    check_scenario("--scenario", scenario)
    check_density("--density", density)
    for option, value, low, high in (
        ("--steps", steps, 0, MAX_STEPS),
        ("--generations", generations, 0, MAX_GENERATIONS),
        ("--population", population, 2, MAX_POPULATION),
        ("--fitness-episodes", fitness_episodes, 1, MAX_FITNESS_EPISODES),
        ("--ga-workers", ga_workers, 0, THREADS_MAX),
        ("--erl-period", erl_period, 0, MAX_STEPS),
        ("--threads", threads, 1, THREADS_MAX),
    ):
        if value is not None:
            check_int(option, value, low, high)
    check_seed("--seed", seed)
    check_choice("--backend", backend, BACKENDS)
    if address is not None:
        if backend != "ray" and ga_workers == 0:
            raise bad("--address", address, "needs --backend ray")
        try:
            check_ray_address(address)
        except EvaluationError as exc:
            raise fail(str(exc)) from None
    if backend == "ray":
        try:
            import_ray()
        except EvaluationError as exc:
            raise fail(str(exc)) from None
    if ga_workers > 0 and importlib.util.find_spec("ray") is None:
        raise bad("--ga-workers", ga_workers, "needs ray (pip install 'socialrow[ray]')")
    if intention not in (None, "none", "auto"):
        from socialrow.intention.train import CheckpointError, load_checkpoint

        path = check_input("--intention", Path(intention), suffixes=(".pt",))
        try:
            load_checkpoint(path)
        except CheckpointError as exc:
            raise about("--intention", intention, str(exc)) from None


def _check_env(config: TrainConfig, density: str) -> None:
    """The training worlds' :class:`~socialrow.envs.EnvConfig`: ``--density`` with ``--agents``
    controlled vehicles must leave room for the traffic on the ``--scenario`` road (one line
    naming both)."""
    from socialrow.envs import EnvConfig

    try:
        env = EnvConfig.build(**config.env_options())
    except ImportError as exc:  # a scenario whose road module is missing
        raise bad("--scenario", config.scenario, f"cannot load its road ({exc})") from None
    except (TypeError, ValueError) as exc:
        raise bad("--density", density, f"{exc} (--agents {config.n_agents})") from None
    # TD3 and the GA's fitness collect on the vectorized engine's worlds
    try:
        env.check_engine("vectorized")
    except ValueError as exc:
        option, value = (
            ("--scenario", config.scenario)
            if config.scenario != "highway"
            else ("--density", density)
        )
        raise bad(option, value, f"SF-HLDM trains on the vectorized engine: {exc}") from None


def _check_out(out_dir: Path, resume: bool) -> None:
    """``--out`` is a folder that can be written; with ``--resume`` its ``last.pt`` (if any)
    is a readable checkpoint, without it there is none to overwrite."""
    check_output("--out", out_dir, kind="dir")
    last = out_dir / "last.pt"
    if not last.exists():
        return
    if not resume:
        raise bad("--out", out_dir, "holds a run already: pass --resume or another --out")
    from socialrow.agents.registry import AgentLoadError, load_checkpoint

    try:
        load_checkpoint(last)
    except AgentLoadError as exc:
        raise about("--resume", last, str(exc)) from None


@contextlib.contextmanager
def ray_for_fitness(backend: str, address: str | None, ga_workers: int) -> Iterator[int]:
    """Connect to Ray for the GA's fitness when ``backend`` is ``ray``, for the ``with`` block.

    Without ``address`` a local Ray is started (``ga_workers`` CPUs, or all of them); a Ray
    this process is connected to already is used as it is. Ray is shut down afterwards only
    when this call started it.

    Yields:
        The number of evotorch Ray actors to evaluate fitness with: ``ga_workers``, or with
        0 one per CPU of the Ray instance; 0 (in-process) for the ``local`` backend.
    """
    from socialrow.evaluate import connect_ray, import_ray

    if backend != "ray":
        yield ga_workers
        return
    ray = import_ray()
    started = connect_ray(ray, address, num_cpus=ga_workers or os.cpu_count() or 1)
    try:
        yield ga_workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
    finally:
        if started:
            ray.shutdown()


def _command(variant: str) -> Any:
    def command(
        density: Annotated[
            str,
            typer.Option(
                help="Training density: low, medium, high (60/100/150 veh/km), veh/km, a ramp "
                "over the episode (60-150, low-high) or points T:V/T:V (0:60/20:150/40:80)."
            ),
        ] = "medium",
        scenario: Annotated[
            str,
            typer.Option(help="Road: highway, merge, intersection, roundabout or town."),
        ] = "highway",
        steps: Annotated[
            int | None,
            typer.Option(help="TD3 agent decisions, 0.5 s each (default 100000).", min=0),
        ] = None,
        generations: Annotated[
            int | None, typer.Option(help="GA generations (Table II: 100).", min=0)
        ] = None,
        population: Annotated[
            int | None, typer.Option(help="GA population (Table II: 50).", min=2)
        ] = None,
        fitness_episodes: Annotated[
            int | None, typer.Option(help="Episodes per fitness evaluation (fixed seeds).", min=1)
        ] = None,
        seed: Annotated[int, typer.Option(help="Seed of networks, noise, GA and traffic.")] = 0,
        agents: Annotated[
            int, typer.Option(help="Controlled vehicles per training world (shared policy).", min=1)
        ] = 1,
        ga_workers: Annotated[
            int,
            typer.Option(
                help="Ray actors evaluating GA fitness (0: in-process, or with --backend ray "
                "one per CPU of the Ray instance); more than 0 implies --backend ray.",
                min=0,
            ),
        ] = 0,
        backend: Annotated[
            str,
            typer.Option(
                help="Where GA fitness runs: 'local' (in-process) or 'ray' (evotorch's Ray "
                "actors; pip install 'socialrow[ray]'). Same best fitness either way."
            ),
        ] = "local",
        address: Annotated[
            str | None,
            typer.Option(
                help="With --backend ray: the cluster to join (auto, ray://host:port or "
                "host:port); without it a local Ray is started."
            ),
        ] = None,
        erl_period: Annotated[
            int,
            typer.Option(
                help="Interleaved ERL: inject the TD3 actor every N steps (0 = off).", min=0
            ),
        ] = 0,
        intention: Annotated[
            str | None,
            typer.Option(help="Intention checkpoint for SI_i: a .pt path, 'auto' or 'none'."),
        ] = "auto",
        threads: Annotated[int, typer.Option(help="torch CPU threads.", min=1)] = 1,
        out: Annotated[
            Path | None, typer.Option(help="Output directory (default runs/<variant>).")
        ] = None,
        resume: Annotated[
            bool, typer.Option("--resume", help="Continue from OUT/last.pt (same options).")
        ] = False,
        quick_run: Annotated[
            bool, typer.Option("--quick", help="Tiny configuration for tests and CI.")
        ] = False,
    ) -> None:
        import torch

        from socialrow.agents.sfhldm.train import TrainingError, train
        from socialrow.evaluate import EvaluationError

        _check_options(
            density=density,
            steps=steps,
            generations=generations,
            population=population,
            fitness_episodes=fitness_episodes,
            seed=seed,
            ga_workers=ga_workers,
            erl_period=erl_period,
            intention=intention,
            threads=threads,
            backend=backend,
            address=address,
            scenario=scenario,
        )
        if ga_workers > 0:
            backend = "ray"  # --ga-workers N: N of evotorch's Ray actors, as before
        try:
            config = build_config(
                variant,
                quick_run=quick_run,
                density=density,
                steps=steps,
                generations=generations,
                population=population,
                fitness_episodes=fitness_episodes,
                seed=seed,
                n_agents=agents,
                ga_workers=ga_workers,
                erl_period=erl_period,
                intention=None if intention in (None, "none") else intention,
                scenario=scenario,
            )
        except (ValueError, TypeError) as exc:
            raise fail(str(exc)) from None
        _check_env(config, density)
        out_dir = out if out is not None else Path("runs") / variant
        _check_out(out_dir, resume)
        torch.set_num_threads(threads)
        progress = Progress(
            TextColumn("[progress.description]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=err_console,
        )
        tasks: dict[str, Any] = {}

        def report(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                label = "GA generations" if stage == "ga" else "TD3 steps"
                tasks[stage] = progress.add_task(label, total=total)
            progress.update(tasks[stage], completed=done, total=total)

        try:
            uses_ray = backend if config.uses_ga else "local"  # sf-hldm-e has no GA
            with ray_for_fitness(uses_ray, address, ga_workers) as actors:
                if actors != config.ga.num_actors:
                    config = dataclasses.replace(
                        config, ga=dataclasses.replace(config.ga, num_actors=actors)
                    )
                with progress:
                    path = train(config, out_dir, progress=report, resume=resume)
        except (TrainingError, FileNotFoundError, RuntimeError, EvaluationError) as exc:
            raise fail(str(exc)) from None
        console.print(f"wrote {path}  (TensorBoard: tensorboard --logdir {out_dir / 'tb'})")

    command.__doc__ = HELP[variant]
    return command


def register(train_app: typer.Typer) -> None:
    """Add the ``sf-hldm``, ``sf-hldm-s`` and ``sf-hldm-e`` commands to ``train_app``."""
    for variant in VARIANTS:
        train_app.command(variant, help=HELP[variant])(_command(variant))


app = typer.Typer(
    name="sfhldm-train",
    help="Train SF-HLDM and its ablations.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
register(app)


def main(argv: list[str] | None = None) -> int:
    """Run the commands stand-alone; returns the exit code (0 success, 2 bad input)."""
    return run_app(app, argv, "sfhldm-train")


__all__ = ["app", "build_config", "main", "register", "to_dict"]

if __name__ == "__main__":
    sys.exit(main())
