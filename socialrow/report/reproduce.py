"""``socialrow reproduce``: the paper's Tables III–VI, plots, episode videos and a results page
from one resumable command.

The run is a fixed list of socialrow commands — the same ones a user would type, so their
checks, progress bars, journals and resumes are those of ``socialrow evaluate``,
``socialrow intention dataset|evaluate`` and ``socialrow train`` — followed by the report:

1. ``--train`` only: ``socialrow train NAME`` for every learned model, with the budget of the
   shipped checkpoint (its JSON's command; ``--quick``: the trainers' tiny budget), into
   ``OUT/train/NAME`` (resumed with ``--resume`` where a run was cut short).
2. ``socialrow evaluate`` of every model, each in its own world on identical traffic seeds,
   at low / medium / high density (``OUT/evaluate``: Tables IV, V and VI, the metric bars).
3. ``socialrow evaluate --record`` of the first ``--record`` episodes of the same plan
   (``OUT/recorded``: MP4 videos and episode traces, the same episodes as step 2's first ones;
   the distributions and the bird's-eye views are drawn from these traces).
4. ``socialrow intention dataset`` (unless ``--intention-data`` names one) and
   ``socialrow intention evaluate`` (``OUT/intention``: Table III).
5. Tables (``OUT/tables/table{3,4,5,6}.md|csv``, printed as rich tables), figures
   (``OUT/figures/*.png|svg``), ``OUT/results.md`` and ``OUT/report.html``.

Running the same command again resumes: finished episodes, intention runs and training runs
are kept, and the report is rebuilt from everything on disk. Every number depends only on
``--seed`` (episode seeds derive from it, training seeds are the shipped runs' seeds), never on
``--workers``.
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

LEARNED_MODELS: tuple[str, ...] = (
    "ddqn",
    "dqfd",
    "bc-d3qn",
    "dueling-dqn",
    "sf-hldm",
    "sf-hldm-s",
    "sf-hldm-e",
)
"""The paper's models (Tables IV–VI), in its order: the shipped checkpoints."""
REFERENCE_AGENTS: tuple[str, ...] = ("idm",)
"""Rule-based agents evaluated beside them on the highway (not in the paper)."""
CONFLICT_AGENTS: tuple[str, ...] = ("idm", "aggressive")
"""What drives on the conflict roads, where no shipped checkpoint may."""
DENSITIES = "low,medium,high"
"""Table V's densities (60 / 100 / 150 veh/km)."""
ENGINE = "vectorized"
"""Engine of the evaluation and the recorded episodes (the reference engine drives the same
episodes, ``tests/test_evaluation_harness.py``; this one in about half the time)."""


class ReproduceError(ValueError):
    """A stage failed (its command printed why) or an option is unusable (one line)."""


@dataclass(frozen=True)
class ReproduceConfig:
    """What ``socialrow reproduce`` runs; ``--quick`` fills in small budgets."""

    out: Path
    """Output directory."""
    quick: bool = False
    """Small budgets for CI and a first look (minutes): 2 episodes of 10 s per cell, a
    300 s intention dataset, one seed, 3 epochs, the trainers' ``--quick``."""
    episodes: int | None = None
    """Episodes per model and density (default 100; 2 with ``quick``)."""
    workers: int = 1
    """Worker processes of the evaluations (the numbers do not depend on it)."""
    scenario: str = "highway"
    """The road. The learned models were trained on the highway only; on another road the
    rule-based agents are evaluated and the learned models' cells stay empty."""
    seed: int = 0
    """Evaluation seed (every episode's traffic seed derives from it) and dataset seed."""
    train: bool = False
    """Retrain every learned model first (documented budgets) and evaluate those weights."""
    intention_data: Path | None = None
    """An intention dataset (``socialrow intention dataset``) to use instead of building one."""
    record: int = 1
    """Episodes filmed per model and density (0: none)."""
    duration_s: float | None = None
    """Episode duration [s] (default 40; 10 with ``quick``)."""
    intention_seeds: tuple[int, ...] | None = None
    """Training seeds of Table III (default 0, 1, 2; 0 with ``quick``)."""

    @property
    def command(self) -> str:
        """The ``socialrow reproduce`` command line of this configuration."""
        argv = ["socialrow", "reproduce"]
        argv += ["--quick"] if self.quick else []
        argv += ["--train"] if self.train else []
        argv += ["--episodes", str(self.episodes)] if self.episodes is not None else []
        argv += ["--workers", str(self.workers)] if self.workers != 1 else []
        argv += ["--scenario", self.scenario] if self.scenario != "highway" else []
        argv += ["--seed", str(self.seed)] if self.seed != 0 else []
        argv += ["--record", str(self.record)] if self.record != 1 else []
        if self.intention_data is not None:
            argv += ["--intention-data", str(self.intention_data)]
        return shlex.join([*argv, "--out", str(self.out)])

    @property
    def n_episodes(self) -> int:
        """Episodes per model and density."""
        return self.episodes if self.episodes is not None else (2 if self.quick else 100)

    @property
    def episode_s(self) -> float:
        """Episode duration [s]."""
        return self.duration_s if self.duration_s is not None else (10.0 if self.quick else 40.0)

    @property
    def models(self) -> tuple[str, ...]:
        """The agents evaluated."""
        if self.scenario != "highway":
            return CONFLICT_AGENTS
        return LEARNED_MODELS + REFERENCE_AGENTS

    @property
    def seeds_of_table_iii(self) -> tuple[int, ...]:
        """Training seeds of the intention models."""
        if self.intention_seeds is not None:
            return self.intention_seeds
        return (0,) if self.quick else (0, 1, 2)


@dataclass
class Stage:
    """One command of the run."""

    name: str
    argv: list[str]
    """``socialrow`` arguments (without the program name)."""
    skip_reason: str | None = None
    """Why the stage does not run (its outputs exist), or None."""
    seconds: float = 0.0

    @property
    def command(self) -> str:
        """The command as a user types it."""
        return shlex.join(["socialrow", *self.argv])


@dataclass
class Reproduction:
    """What a run produced (paths under ``out``)."""

    stages: list[Stage] = field(default_factory=list)
    tables: list[Any] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    videos: list[Path] = field(default_factory=list)
    report: Path | None = None
    markdown: Path | None = None


def _checkpoint_command(name: str) -> list[str]:
    """The ``socialrow train`` arguments that trained a shipped checkpoint."""
    from importlib.resources import files

    meta = json.loads(files("socialrow.checkpoints").joinpath(f"{name}.json").read_text())
    command = meta.get("command") or meta["commands"][0]
    argv = shlex.split(command)
    if argv[:2] != ["socialrow", "train"]:
        raise ReproduceError(f"checkpoint {name}: unexpected training command {command!r}")
    return argv[1:]


def _with_out(argv: list[str], out: Path) -> list[str]:
    """``argv`` with its ``--out`` replaced by ``out`` (added when absent)."""
    result, skip = [], False
    for arg in argv:
        if skip:
            skip = False
            continue
        if arg == "--out":
            skip = True
            continue
        if arg.startswith("--out="):
            continue
        result.append(arg)
    return [*result, "--out", str(out)]


def plan_stages(cfg: ReproduceConfig) -> list[Stage]:
    """The commands of the run, in order, each marked skipped where its output is complete."""
    out = cfg.out
    stages: list[Stage] = []
    agents: list[str] = list(cfg.models)
    if cfg.train:
        for name in LEARNED_MODELS:
            run_dir = out / "train" / name
            if cfg.quick:
                argv = ["train", name, "--quick", "--seed", "0", "--out", str(run_dir)]
            else:
                argv = _with_out(_checkpoint_command(name), run_dir)
            final = run_dir / f"{name}.pt"
            skip = f"{final} exists" if final.is_file() else None
            if skip is None and run_dir.exists():
                argv.append("--resume")
            stages.append(Stage(f"train {name}", argv, skip))
        agents = [str(out / "train" / n / f"{n}.pt") for n in LEARNED_MODELS] + list(
            REFERENCE_AGENTS
        )
    common = [
        *(arg for a in agents for arg in ("--agent", a)),
        "--each",
        "--density",
        DENSITIES,
        "--seed",
        str(cfg.seed),
        "--duration",
        f"{cfg.episode_s:g}",
        "--engine",
        ENGINE,
        "--workers",
        str(cfg.workers),
        *(["--scenario", cfg.scenario] if cfg.scenario != "highway" else []),
    ]
    stages.append(
        Stage(
            "evaluate",
            [
                "evaluate",
                *common,
                "--episodes",
                str(cfg.n_episodes),
                "--out",
                str(out / "evaluate"),
            ],
        )
    )
    if cfg.record > 0:
        n = min(cfg.record, cfg.n_episodes)
        stages.append(
            Stage(
                "record",
                [
                    "evaluate",
                    *common,
                    "--episodes",
                    str(n),
                    "--record",
                    str(n),
                    "--out",
                    str(out / "recorded"),
                ],
            )
        )
    data = cfg.intention_data
    if data is None:
        data = out / "intention" / "env.parquet"
        total_s, episode_s = (300.0, 50.0) if cfg.quick else (10_000.0, 100.0)
        stages.append(
            Stage(
                "intention dataset",
                [
                    "intention",
                    "dataset",
                    "--total-s",
                    f"{total_s:g}",
                    "--episode-s",
                    f"{episode_s:g}",
                    "--seed",
                    str(cfg.seed),
                    "--out",
                    str(data),
                ],
                f"{data} exists" if data.is_file() else None,
            )
        )
    stages.append(
        Stage(
            "intention evaluate",
            [
                "intention",
                "evaluate",
                str(data),
                "--lookback-s",
                "4",
                "--seeds",
                ",".join(str(s) for s in cfg.seeds_of_table_iii),
                *(["--max-epochs", "3"] if cfg.quick else []),
                "--out",
                str(out / "intention"),
            ],
        )
    )
    return stages


def run_stage(stage: Stage, main: Callable[[list[str]], int], log: Callable[[str], None]) -> None:
    """Run one command; a failure raises :class:`ReproduceError` (the command said why)."""
    if stage.skip_reason is not None:
        log(f"[{stage.name}] skipped: {stage.skip_reason}")
        return
    log(f"[{stage.name}] {stage.command}")
    target: Path | None = None
    argv = list(stage.argv)
    if stage.name == "intention dataset":  # built under a temporary name, then renamed
        target = Path(argv[-1])
        argv[-1] = str(target.with_name(f".{target.stem}.building{target.suffix}"))
    t0 = time.perf_counter()
    code = main(argv)
    stage.seconds = time.perf_counter() - t0
    if code != 0:
        raise ReproduceError(f"stage {stage.name!r} failed (exit {code}): {stage.command}")
    if target is not None:
        Path(argv[-1]).replace(target)
    log(f"[{stage.name}] done in {stage.seconds:.0f} s")


def reproduce(
    cfg: ReproduceConfig,
    *,
    main: Callable[[list[str]], int] | None = None,
    log: Callable[[str], None] | None = None,
) -> Reproduction:
    """Run every stage (resuming what exists), then build the tables, figures and page.

    Args:
        cfg: the run.
        main: runs one ``socialrow`` command (default :func:`socialrow.cli.main`).
        log: prints a progress line (default: stderr).

    Raises:
        ReproduceError: a stage failed, naming it and its command.
    """
    if main is None:
        from socialrow.cli import main as cli_main

        main = cli_main
    if log is None:

        def log(line: str) -> None:
            print(line, file=sys.stderr, flush=True)

    cfg.out.mkdir(parents=True, exist_ok=True)
    stages = plan_stages(cfg)
    for stage in stages:
        run_stage(stage, main, log)
    result = build_report(cfg, stages)
    log(f"wrote {result.report} and {result.markdown}")
    return result


def _traces(recorded: Path) -> dict[str, list[Any]]:
    """The recorded episodes' traces by model label."""
    from socialrow.report.trace import load_trace

    by_model: dict[str, list[Any]] = {}
    for path in sorted((recorded / "traces").glob("*.npz")):
        trace = load_trace(path)
        labels = sorted(set(trace.meta.get("agents", {}).values())) or [trace.meta["world"]]
        for label in labels:
            by_model.setdefault(str(label), []).append(trace)
    return by_model


def _training_runs(cfg: ReproduceConfig) -> dict[str, Path]:
    """Training runs on disk (``OUT/train/NAME``) that hold a log of episode returns."""
    from socialrow.report.plots import read_returns

    runs: dict[str, Path] = {}
    for name in LEARNED_MODELS:
        run_dir = cfg.out / "train" / name
        if not run_dir.is_dir():
            continue
        try:
            read_returns(run_dir)
        except (ValueError, OSError):
            continue
        runs[name] = run_dir
    return runs


def build_report(cfg: ReproduceConfig, stages: Sequence[Stage]) -> Reproduction:
    """Tables, figures, ``results.md`` and ``report.html`` from the stages' outputs."""
    from socialrow.report import plots
    from socialrow.report.html import package_versions, write_report
    from socialrow.report.tables import (
        read_intention_summary,
        table_iii,
        table_iv,
        table_v,
        table_vi,
    )

    out = cfg.out
    summary = json.loads((out / "evaluate" / "summary.json").read_text())
    label = {str(out / "train" / n / f"{n}.pt"): n for n in LEARNED_MODELS}
    for row in summary:  # retrained checkpoints are labelled by their file stem already
        row["agent"] = label.get(row["agent"], row["agent"])
    tables = [table_iv(summary), table_v(summary), table_vi(summary)]
    table3 = out / "intention" / "table3.csv"
    if table3.is_file():
        tables.insert(0, table_iii(read_intention_summary(table3)))
    for table in tables:
        table.write(out / "tables")
    figures_dir = out / "figures"
    figures: list[Path] = []
    figures += plots.metric_bars(summary, figures_dir / "metrics")
    traces = _traces(out / "recorded") if cfg.record > 0 else {}
    if traces:
        figures += plots.distributions(traces, figures_dir / "distributions")
        for model, model_traces in traces.items():
            medium = [t for t in model_traces if t.meta.get("density") == "medium"]
            chosen = (medium or model_traces)[0]
            figures += plots.birds_eye(chosen, figures_dir / f"birds_eye_{model}")
    runs = _training_runs(cfg)
    if runs:
        figures += plots.training_curves(runs, figures_dir / "training_curves")
    confusion = out / "intention" / "confusion_sta.png"
    if confusion.is_file():
        figures.append(confusion)
    videos = sorted((out / "recorded" / "videos").glob("*")) if cfg.record > 0 else []
    commands = [cfg.command, *(f"  # {s.command}" for s in stages)]
    seeds = {
        "evaluation (episode traffic seeds derive from it)": cfg.seed,
        "intention dataset": cfg.seed,
        "intention training seeds": list(cfg.seeds_of_table_iii),
    }
    notes = _notes(cfg, runs)
    pngs = [f for f in figures if f.suffix == ".png"]
    report = write_report(
        out / "report.html",
        title="socialrow — the SF-HLDM paper reproduced",
        tables=tables,
        figures=pngs,
        videos=videos,
        commands=commands,
        versions=package_versions(),
        seeds=seeds,
        notes_markdown=notes,
    )
    markdown = _write_markdown(out, cfg, tables, pngs, videos, commands, notes)
    from rich.console import Console

    console = Console(width=None if sys.stdout.isatty() else 160)
    for table in tables:
        console.print(table.to_rich())
    return Reproduction(list(stages), tables, figures, videos, report, markdown)


def _notes(cfg: ReproduceConfig, runs: dict[str, Path]) -> str:
    lines = [
        f"{cfg.n_episodes} episodes of {cfg.episode_s:g} s per model and density, identical "
        f"traffic seeds for every model (seed {cfg.seed}); mean ± 95 % CI (Student t). "
        f"Road: `{cfg.scenario}`; engine: `{ENGINE}`.",
        "",
        "Checkpoints: "
        + ("retrained by this run (`--train`)." if cfg.train else "the shipped ones."),
    ]
    if cfg.quick:
        lines += ["", "**`--quick`**: budgets for a smoke test; the numbers mean nothing."]
    if cfg.scenario != "highway":
        lines += [
            "",
            f"The learned models were trained on the highway only and refuse `{cfg.scenario}`:"
            " their cells stay empty; the rule-based agents drive instead.",
        ]
    if not runs:
        lines += [
            "",
            "No training curves: they come from training logs, which `--train` writes "
            "(`OUT/train/NAME`).",
        ]
    return "\n".join(lines)


def _write_markdown(
    out: Path,
    cfg: ReproduceConfig,
    tables: Sequence[Any],
    figures: Sequence[Path],
    videos: Sequence[Path],
    commands: Sequence[str],
    notes: str,
) -> Path:
    """``OUT/results.md``: the tables, the figures and videos linked relatively, the commands."""
    from socialrow.journal import atomic_write_text

    parts = ["# socialrow — the SF-HLDM paper reproduced", "", notes, ""]
    for table in tables:
        parts += [table.to_markdown(), ""]
    parts += ["## Figures", ""]
    for fig in figures:
        parts += [f"![{fig.stem}]({fig.relative_to(out).as_posix()})", ""]
    if videos:
        parts += ["## Episode videos", ""]
        parts += [f"* [{v.name}]({v.relative_to(out).as_posix()})" for v in videos]
        parts.append("")
    parts += ["## Commands", "", "```bash", *commands, "```", ""]
    path = out / "results.md"
    atomic_write_text(path, "\n".join(parts))
    return path
