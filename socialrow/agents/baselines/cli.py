"""``socialrow train ddqn|dqfd|bc-d3qn|dueling-dqn``: thin typer commands over :func:`train`.

``register(train_app)`` adds the four commands to socialrow's ``train`` sub-app;
``python -m socialrow.agents.baselines.cli ddqn --quick --out runs/x`` runs them standalone
(``main(argv)`` is the in-process form the tests call). Bad input ends with a one-line reason
and exit code 2.
"""

from __future__ import annotations

import logging
import shlex
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from socialrow.agents.baselines.config import ALGORITHMS, BCD3QNConfig, DQfDConfig, DQNConfig
from socialrow.cli_support import (
    THREADS_MAX,
    about,
    bad,
    check_density,
    check_int,
    check_output,
    check_scenario,
    check_seed,
    density_option,
    err_console,
    fail,
    run_app,
)
from socialrow.envs.scenarios import SCENARIOS

console = Console()

Density = Annotated[
    str,
    typer.Option(
        help="Training density: low, medium, high (60/100/150 veh/km), a number, a ramp over "
        "the episode (60-150, low-high) or points T:V/T:V (0:60/20:150/40:80)."
    ),
]
Scenario = Annotated[
    str, typer.Option(help="Road: highway, merge, intersection, roundabout or town.")
]
Steps = Annotated[
    int | None,
    typer.Option(help="Agent decisions (0.5 s each) to train for (default 100,000; --quick 160)."),
]
Seed = Annotated[int, typer.Option(help="Seed of networks, exploration, replay and traffic.")]
Out = Annotated[
    Path | None,
    typer.Option(
        help="Output directory (default runs/<algo>): <algo>.pt, checkpoints/, tensorboard/."
    ),
]
Resume = Annotated[
    bool,
    typer.Option(
        "--resume",
        help="Continue from the newest checkpoint in --out (its configuration; --steps may "
        "extend the budget, other options are ignored).",
    ),
]
Quick = Annotated[
    bool, typer.Option("--quick", help="Tiny budget for tests and CI (seconds); never for results.")
]
EvalEvery = Annotated[int | None, typer.Option(help="Agent decisions between greedy evaluations.")]
CheckpointEvery = Annotated[
    int | None, typer.Option(help="Agent decisions between training checkpoints.")
]
Threads = Annotated[int, typer.Option(help="torch intra-op threads.")]
Tensorboard = Annotated[
    bool, typer.Option("--tensorboard/--no-tensorboard", help="Write TensorBoard scalars.")
]
DemoSteps = Annotated[
    int | None, typer.Option(help="idm demonstration decisions (default 5,000; --quick 60).")
]
PretrainUpdates = Annotated[
    int | None,
    typer.Option(help="Pre-training updates on the demonstrations (default 2,000; --quick 10)."),
]


def _command_line(algo: str, options: dict[str, Any]) -> str:
    """The canonical ``socialrow train`` command reproducing a run."""
    parts = ["socialrow", "train", algo]
    for name, value in options.items():
        flag = "--" + name.replace("_", "-")
        if value is None or value is False:
            continue
        if value is True:
            parts.append(flag)
        else:
            parts += [flag, str(value)]
    return shlex.join(parts)


MAX_STEPS = 1_000_000_000
"""Largest ``--steps``, ``--eval-every``, ``--checkpoint-every`` and ``--pretrain-updates``."""
MAX_DEMO_STEPS = 1_000_000
"""Largest ``--demo-steps`` (the demonstrations are held in memory whole)."""
LIMITS: dict[str, tuple[int, int]] = {
    "steps": (0, MAX_STEPS),
    "eval_every": (1, MAX_STEPS),
    "checkpoint_every": (1, MAX_STEPS),
    "demo_steps": (1, MAX_DEMO_STEPS),
    "pretrain_updates": (0, MAX_STEPS),
}
"""Allowed range of each integer option (by its keyword name)."""


BASELINE_SCENARIOS: tuple[str, ...] = SCENARIOS
"""Scenarios the baseline trainer can collect on: it steps ``num_worlds`` worlds of the
vectorized engine (``vector_env``), which runs every scenario."""


def _check_options(threads: int, options: dict[str, Any]) -> None:
    """Every option on its own: numbers in range, a known scenario and density (one line
    each)."""

    scenario = options.get("scenario")
    scenario = "highway" if scenario is None else scenario  # None: the default, left out
    check_scenario("--scenario", scenario)
    if scenario not in BASELINE_SCENARIOS:
        raise bad(
            "--scenario",
            scenario,
            "the DQN-family trainers collect on the vectorized engine, which runs "
            f"{', '.join(BASELINE_SCENARIOS)} only so far",
        )
    from socialrow.envs.densities import parse_density

    density = options["density"]
    constant = isinstance(parse_density(check_density("--density", density)), float)
    if scenario == "highway" and not constant:
        raise bad(
            "--density",
            density,
            "the DQN-family trainers collect on the vectorized engine, whose highway holds a "
            "constant density (the other scenarios take a schedule)",
        )
    check_seed("--seed", options["seed"])
    check_int("--threads", threads, 1, THREADS_MAX)
    for name, (low, high) in LIMITS.items():
        if options.get(name) is not None:
            check_int("--" + name.replace("_", "-"), options[name], low, high)


def _check_env(config: DQNConfig, density: str) -> None:
    """The training world at ``--density`` leaves room for the traffic on the ``--scenario``
    road (one line)."""
    from socialrow.envs import EnvConfig

    try:
        EnvConfig.build(n_agents=1, **config.env_options())
    except ImportError as exc:  # a scenario whose road module is missing
        raise bad("--scenario", config.scenario, f"cannot load its road ({exc})") from None
    except (TypeError, ValueError) as exc:
        raise bad("--density", density, str(exc)) from None


def _check_out(out: Path, resume: bool) -> None:
    """``--out`` can be written; with ``--resume`` it holds a readable checkpoint to resume."""
    from socialrow.agents.baselines.training import latest_checkpoint

    check_output("--out", out, kind="dir")
    if not resume:
        return
    last = latest_checkpoint(out) if out.is_dir() else None
    if last is None:
        raise bad("--resume", out, "no checkpoint to resume from in this --out")
    from socialrow.agents.registry import AgentLoadError, load_checkpoint

    try:
        load_checkpoint(last)
    except AgentLoadError as exc:
        raise about("--resume", last, str(exc)) from None


def _run(algo: str, *, quick: bool, threads: int, options: dict[str, Any]) -> None:
    import torch

    from socialrow.agents.baselines.training import TrainingError, train

    _check_options(threads, options)
    config_cls = ALGORITHMS[algo].config
    out = options.pop("out") or Path("runs") / algo
    resume = options.pop("resume")
    tensorboard = options.pop("tensorboard")
    given = {k: v for k, v in options.items() if v is not None}
    given["density"] = density_option(given["density"])  # schedule points as pairs
    command = _command_line(
        algo,
        {
            **options,
            "out": out,
            "quick": quick,
            "resume": resume,
            "threads": threads,
            "no_tensorboard": not tensorboard,
        },
    )
    try:
        config: DQNConfig | None
        if resume:  # the checkpoint's configuration; only --steps may change it
            config = None if options["steps"] is None else config_cls.build(steps=options["steps"])
        else:
            config = config_cls.quick(**given) if quick else config_cls.build(**given)
    except (TypeError, ValueError) as exc:
        raise fail(str(exc)) from None
    if config is not None:
        _check_env(config, options["density"])
    _check_out(out, resume)
    torch.set_num_threads(threads)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    progress = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
    )
    tasks: dict[str, TaskID] = {}

    def report(phase: str, done: int, total: int) -> None:
        if phase not in tasks:
            tasks[phase] = progress.add_task(f"{algo} {phase}", total=total)
        progress.update(tasks[phase], completed=done, total=total)

    try:
        with progress:
            path = train(
                algo,
                config,
                out,
                progress=report,
                resume=resume,
                command=command,
                tensorboard=tensorboard,
            )
    except (TrainingError, ValueError) as exc:
        raise fail(str(exc)) from None
    console.print(f"wrote {path} and {path.with_suffix('.json')}")


def _plain_command(algo: str) -> Any:
    def command(
        density: Density = "medium",
        scenario: Scenario = "highway",
        steps: Steps = None,
        seed: Seed = 0,
        out: Out = None,
        resume: Resume = False,
        quick: Quick = False,
        eval_every: EvalEvery = None,
        checkpoint_every: CheckpointEvery = None,
        threads: Threads = 1,
        tensorboard: Tensorboard = True,
    ) -> None:
        _run(
            algo,
            quick=quick,
            threads=threads,
            options={
                "density": density,
                # None: left out of the command line and the config at the default
                "scenario": None if scenario == "highway" else scenario,
                "steps": steps,
                "seed": seed,
                "eval_every": eval_every,
                "checkpoint_every": checkpoint_every,
                "out": out,
                "resume": resume,
                "tensorboard": tensorboard,
            },
        )

    return command


def _demo_command(algo: str) -> Any:
    def command(
        density: Density = "medium",
        scenario: Scenario = "highway",
        steps: Steps = None,
        seed: Seed = 0,
        out: Out = None,
        resume: Resume = False,
        quick: Quick = False,
        demo_steps: DemoSteps = None,
        pretrain_updates: PretrainUpdates = None,
        eval_every: EvalEvery = None,
        checkpoint_every: CheckpointEvery = None,
        threads: Threads = 1,
        tensorboard: Tensorboard = True,
    ) -> None:
        _run(
            algo,
            quick=quick,
            threads=threads,
            options={
                "density": density,
                # None: left out of the command line and the config at the default
                "scenario": None if scenario == "highway" else scenario,
                "steps": steps,
                "seed": seed,
                "demo_steps": demo_steps,
                "pretrain_updates": pretrain_updates,
                "eval_every": eval_every,
                "checkpoint_every": checkpoint_every,
                "out": out,
                "resume": resume,
                "tensorboard": tensorboard,
            },
        )

    return command


def register(train_app: typer.Typer) -> None:
    """Add the ``ddqn``, ``dqfd``, ``bc-d3qn`` and ``dueling-dqn`` commands to ``train_app``."""
    for name, spec in ALGORITHMS.items():
        uses_demos = issubclass(spec.config, DQfDConfig | BCD3QNConfig)
        factory = _demo_command if uses_demos else _plain_command
        train_app.command(name, help=f"Train {spec.title}. {spec.summary}")(factory(name))


app = typer.Typer(
    name="train",
    help="Train the DQN-family baselines (paper §IV-C).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
register(app)


def main(argv: list[str] | None = None) -> int:
    """Run the standalone ``train`` app; returns the exit code (0 success, 2 bad input)."""
    return run_app(app, argv, "socialrow train")


if __name__ == "__main__":
    sys.exit(main())
