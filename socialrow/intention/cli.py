"""``socialrow intention …``: datasets, training, Table III and the look-back sweep.

A typer app meant to be mounted by the main CLI (``app.add_typer(intention.cli.app,
name="intention")``); it also runs alone (``python -m socialrow.intention.cli``). Commands are
thin: they parse, call the library and render (rich progress bars and tables). Bad input ends
with a one-line reason on stderr and exit code 2.
"""

from __future__ import annotations

import json
import logging
import math
import shlex
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from socialrow.cli_support import (
    SEED_MAX,
    THREADS_MAX,
    about,
    bad,
    check_choice,
    check_density,
    check_float,
    check_fraction,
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

if TYPE_CHECKING:
    from socialrow.intention.dataset import IntentionDataset
    from socialrow.intention.evaluate import RunResult
    from socialrow.intention.train import TrainConfig

app = typer.Typer(
    name="intention",
    help="Intention inference (left / keep / right): datasets, S-TA and baselines, Table III.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()


@contextmanager
def _bars() -> Iterator[Callable[[str, int, int], None]]:
    """A progress callback drawing one rich bar per stage name.

    hmmlearn's "Model is not converging" log lines (Baum-Welch wobbling by a fraction of a
    unit of log-likelihood) are silenced meanwhile: they would tear the bars.
    """
    hmm_log = logging.getLogger("hmmlearn")
    level = hmm_log.level
    hmm_log.setLevel(logging.ERROR)
    progress = Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=False,
    )
    tasks: dict[str, TaskID] = {}

    def callback(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = progress.add_task(stage, total=total)
        progress.update(tasks[stage], completed=done, total=total)

    try:
        with progress:
            yield callback
    finally:
        hmm_log.setLevel(level)


MAX_TOTAL_S = 100_000.0
"""Longest ``dataset --total-s`` [s] (10x the paper's 10,000 s; the recording is held whole)."""
MAX_EPISODES = 10_000
"""Most episodes of one ``dataset`` (a density's episodes run as the worlds of one vector env)."""
MAX_EPISODE_S = 3600.0
"""Longest ``dataset --episode-s`` [s]."""
MAX_WINDOW_S = 60.0
"""Longest look-back, label horizon and stride [s] (the paper's look-back is 4 s)."""
MAX_EPOCHS = 10_000
"""Largest ``--max-epochs``."""
MAX_BATCH = 1_000_000
"""Largest ``--batch-size`` [windows]."""
MAX_WINDOWS = 1_000_000_000
"""Largest ``--max-train-windows``."""


def _floats(text: str, name: str) -> list[float]:
    """Comma-separated finite numbers (at least one)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise bad(name, text, "must be comma-separated numbers") from None
    if not values:
        raise bad(name, text, "is empty")
    if not all(math.isfinite(v) for v in values):
        raise bad(name, text, "must be finite numbers")
    return values


def _ints(text: str, name: str) -> list[int]:
    values = _floats(text, name)
    if any(v != int(v) for v in values):
        raise bad(name, text, "must be integers")
    return [int(v) for v in values]


def _seeds(text: str) -> list[int]:
    """``--seeds``: distinct seeds in [0, SEED_MAX]."""
    seeds = _ints(text, "--seeds")
    for seed in seeds:
        if not 0 <= seed <= SEED_MAX:
            raise bad("--seeds", text, f"seed {seed} is outside [0, {SEED_MAX}]")
    if len(set(seeds)) != len(seeds):
        raise bad("--seeds", text, "a seed repeats")
    return seeds


def _check_training(max_epochs: int, batch_size: int, max_train_windows: int, threads: int) -> None:
    """The training options every command shares."""
    check_int("--max-epochs", max_epochs, 1, MAX_EPOCHS)
    check_int("--batch-size", batch_size, 1, MAX_BATCH)
    check_int("--max-train-windows", max_train_windows, 0, MAX_WINDOWS)
    check_int("--threads", threads, 1, THREADS_MAX)


def _check_window(option: str, value: float) -> float:
    """A window length [s]: positive, at most MAX_WINDOW_S, a whole number of 0.1 s steps."""
    from socialrow.intention.dataset import WindowConfig

    dt = WindowConfig().dt_s
    check_float(option, value, MAX_WINDOW_S)
    if abs(value / dt - round(value / dt)) > 1e-6:
        raise bad(option, value, f"must be a multiple of the {dt:g} s step")
    return value


def _load(path: Path, option: str = "DATA") -> IntentionDataset:
    from socialrow.intention.dataset import DatasetError, IntentionDataset

    check_input(option, path)
    try:
        return IntentionDataset.load(path)
    except DatasetError as exc:
        raise about(option, path, str(exc)) from None


def _crop(
    ds: IntentionDataset, lookback_s: float | None, option: str = "--lookback-s"
) -> IntentionDataset:
    """The dataset with its windows cut to their last ``lookback_s`` (None: as stored); a
    look-back the dataset cannot give is a one-line error naming ``option``."""
    if lookback_s is None:
        return ds
    dt = float(ds.metadata.get("layout", {}).get("dt_s", 0.1))
    check_float(option, lookback_s, MAX_WINDOW_S)
    steps = round(lookback_s / dt)
    if not 1 <= steps <= ds.lookback_steps or abs(steps * dt - lookback_s) > 1e-6:
        raise bad(
            option,
            f"{lookback_s:g}",
            f"must be a multiple of {dt:g} s up to the dataset's {ds.lookback_steps * dt:g} s",
        )
    return ds.crop(steps)


def _train_config(
    max_epochs: int, batch_size: int, max_train_windows: int, threads: int
) -> TrainConfig:
    """The training settings; also sets torch's thread count for this process."""
    import torch

    from socialrow.intention.train import TrainConfig

    check_int("--threads", threads, 1, THREADS_MAX)
    torch.set_num_threads(threads)

    try:
        return TrainConfig(
            max_epochs=max_epochs, batch_size=batch_size, max_train_windows=max_train_windows
        )
    except ValueError as exc:
        raise fail(str(exc)) from None


JOURNAL_OPTIONS: dict[str, str] = {
    "data_sha256": "DATA (its contents)",
    "lookback_s": "--lookback-s",
    "threads": "--threads",
    "train.max_epochs": "--max-epochs",
    "train.batch_size": "--batch-size",
    "train.max_train_windows": "--max-train-windows",
}
"""How each entry of the runs journal's header is spelt on the command line (for refusals)."""


def _journal(
    command: str, out: Path, data: Path, lookback_s: float | None, cfg: TrainConfig
) -> tuple[list[RunResult], Callable[[RunResult], None]]:
    """Runs already in the journal (``out/runs.jsonl`` for ``evaluate``,
    ``out/lookback_runs.jsonl`` for ``sweep``, so both can share a folder), and an appender.

    The journal's header (:class:`socialrow.journal.Journal`) holds what determines every run:
    the dataset's contents (SHA-256), the look-back cut, the training settings and torch's
    thread count. Re-running an interrupted ``evaluate`` or ``sweep`` with the same arguments
    resumes it: finished (model, seed, look-back) runs are read back instead of trained again;
    other ``--models``/``--seeds``/``--lookbacks`` add runs under their own keys; any other
    changed option is refused in one line, and so is a damaged line.
    """
    import hashlib
    from dataclasses import asdict

    import torch

    from socialrow.intention.evaluate import run_from_dict, run_to_dict
    from socialrow.journal import Journal, JournalError

    digest = hashlib.sha256()
    with data.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    run = {
        "data_sha256": digest.hexdigest(),
        "lookback_s": lookback_s,
        "threads": torch.get_num_threads(),
        "train": asdict(cfg),
    }
    name = "runs.jsonl" if command == "evaluate" else "lookback_runs.jsonl"
    journal = Journal(out / name, kind=f"intention {command}", run=run, options=JOURNAL_OPTIONS)
    try:
        records = journal.open()
        done = [run_from_dict(record["run"]) for record in records.values()]
    except JournalError as exc:
        raise fail(str(exc)) from None
    except (KeyError, TypeError, ValueError) as exc:
        raise fail(f"{journal.path}: a record is not a finished run ({exc!r})") from None

    def append(result: RunResult) -> None:
        key = f"{result.model}|{result.seed}|{result.lookback_steps}"
        journal.append(key, {"run": run_to_dict(result)})

    return done, append


def _counts_table(title: str, counts: dict[str, dict[str, int]]) -> Table:
    table = Table(title=title)
    table.add_column("split")
    for name in ("left", "keep", "right"):
        table.add_column(name, justify="right")
    for split, row in counts.items():
        table.add_row(split, *(str(row[c]) for c in ("left", "keep", "right")))
    return table


SOURCES: tuple[str, ...] = ("env", "ngsim-us101")
"""``dataset --source``."""


def _check_dataset_options(
    *,
    out: Path,
    source: str,
    data: Path | None,
    total_s: float,
    episode_s: float,
    density: str,
    seed: int,
    windows_s: dict[str, float],
    test_fraction: float,
    engine: str,
    scenario: str = "highway",
) -> None:
    """Every ``dataset`` option, before any traffic is simulated or any file read."""
    from socialrow.envs import ENGINES, EnvConfig
    from socialrow.intention.dataset import DatasetConfig

    check_scenario("--scenario", scenario)
    check_choice("--source", source, SOURCES)
    check_choice("--engine", engine, ("auto", *ENGINES))
    for option, value in windows_s.items():
        _check_window(option, value)
    check_seed("--seed", seed)
    check_fraction("--test-fraction", test_fraction)
    if source == "ngsim-us101":
        if data is None:
            raise fail("--source ngsim-us101 needs --data PATH (the tar.gz of per-vehicle CSVs)")
        check_input("--data", data, kind="any")
    else:
        if data is not None:
            raise bad("--data", data, "is read with --source ngsim-us101 only")
        check_float("--total-s", total_s, MAX_TOTAL_S)
        check_float("--episode-s", episode_s, MAX_EPISODE_S)
        window = windows_s["--lookback-s"] + windows_s["--horizon-s"]
        if episode_s <= window:
            raise bad(
                "--episode-s", episode_s, f"must exceed --lookback-s + --horizon-s ({window:g} s)"
            )
        episodes = math.ceil(total_s / episode_s - 1e-9)
        if episodes > MAX_EPISODES:
            raise bad(
                "--total-s",
                total_s,
                f"{episodes:,} episodes of --episode-s {episode_s:g}; at most {MAX_EPISODES:,}",
            )
        parts = [p.strip() for p in density.split(",") if p.strip()]
        if not parts:
            raise bad("--density", density, "is empty")
        for part in parts:
            given = check_density("--density", part)
            try:
                env_config = EnvConfig.build(
                    scenario=scenario,
                    density=given,
                    n_agents=1,
                    duration_s=episode_s,
                    route_length_m=1e9,
                    lanes_count=DatasetConfig().lanes_count,
                )
            except ImportError as exc:  # a scenario whose road module is missing
                raise bad("--scenario", scenario, f"cannot load its road ({exc})") from None
            except (TypeError, ValueError) as exc:
                raise bad("--density", part, str(exc)) from None
            if engine != "auto":
                try:
                    env_config.check_engine(engine)
                except ValueError as exc:
                    raise bad("--engine", engine, str(exc)) from None
    check_output("--out", out, kind="file", suffixes=(".parquet",))


@app.command()
def dataset(
    out: Annotated[Path, typer.Option(help="Parquet file to write.")],
    source: Annotated[
        str, typer.Option(help="'env' (socialrow's highway traffic) or 'ngsim-us101'.")
    ] = "env",
    data: Annotated[
        Path | None,
        typer.Option(help="The NGSIM US-101 tar.gz (or folder) for --source ngsim-us101."),
    ] = None,
    total_s: Annotated[
        float, typer.Option(help="Simulated time over all episodes (s).")
    ] = 10_000.0,
    episode_s: Annotated[float, typer.Option(help="Length of one episode (s).")] = 100.0,
    density: Annotated[
        str,
        typer.Option(
            help="Comma-separated densities, cycled over episodes: presets, veh/km, ramps over "
            "the episode (60-150) or points T:V/T:V (0:60/50:150/100:80)."
        ),
    ] = "low,medium,high",
    scenario: Annotated[
        str,
        typer.Option(help="Road of --source env: highway, merge, intersection, roundabout, town."),
    ] = "highway",
    seed: Annotated[int, typer.Option(help="Env seeds start here; split and balancing too.")] = 0,
    lookback_s: Annotated[float, typer.Option(help="Window length (s).")] = 4.0,
    horizon_s: Annotated[float, typer.Option(help="Label horizon after the window (s).")] = 2.0,
    stride_s: Annotated[float, typer.Option(help="Spacing of window ends (s).")] = 0.2,
    test_fraction: Annotated[float, typer.Option(help="Share of episodes held out.")] = 0.2,
    engine: Annotated[
        str,
        typer.Option(
            help="Traffic engine for --source env: vectorized (all episodes of a density at "
            "once) or highway-env (one after the other; the same rows); auto: vectorized "
            "where it runs (highway, constant densities), else highway-env."
        ),
    ] = "auto",
) -> None:
    """Record traffic, cut labelled windows, split 8:2 by episode, balance, write Parquet."""
    from socialrow.envs.densities import parse_density
    from socialrow.intention.dataset import DatasetConfig, DatasetError, WindowConfig, build_dataset
    from socialrow.intention.recordings import build_recorded_dataset

    _check_dataset_options(
        out=out,
        source=source,
        data=data,
        total_s=total_s,
        episode_s=episode_s,
        density=density,
        seed=seed,
        windows_s={"--lookback-s": lookback_s, "--horizon-s": horizon_s, "--stride-s": stride_s},
        test_fraction=test_fraction,
        engine=engine,
        scenario=scenario,
    )
    try:
        windows = WindowConfig(lookback_s=lookback_s, horizon_s=horizon_s, stride_s=stride_s)
        if source == "env":
            densities: list[str | float | tuple[tuple[float, float], ...]] = []
            for name in density.split(","):
                name = name.strip()
                try:
                    densities.append(float(name))
                except ValueError:
                    densities.append(density_option(name))  # a schedule's points as pairs
            if engine == "auto":
                constant = all(
                    isinstance(parse_density(d), float) for d in densities
                )  # presets and numbers
                # the vectorized highway holds a constant density; the network scenarios take any
                engine = "vectorized" if scenario != "highway" or constant else "highway-env"
            cfg = DatasetConfig(
                scenario=scenario,
                total_s=total_s,
                episode_s=episode_s,
                densities=tuple(densities),
                seed=seed,
                windows=windows,
                test_fraction=test_fraction,
                engine=engine,
            )
            with _bars() as bar:
                result = build_dataset(cfg, bar)
        elif source == "ngsim-us101":
            if data is None:
                raise fail(
                    "--source ngsim-us101 needs --data PATH (the tar.gz of per-vehicle CSVs)"
                )
            with _bars() as bar:
                result = build_recorded_dataset(
                    data, windows=windows, seed=seed, test_fraction=test_fraction, progress=bar
                )
        else:
            raise fail(f"--source must be 'env' or 'ngsim-us101', got {source!r}")
    except (DatasetError, ValueError) as exc:
        if data is not None and str(exc).startswith(f"{data}:"):
            raise about("--data", data, str(exc)) from None
        raise fail(str(exc)) from None
    path = result.save(out)
    for split, classes in result.metadata.get("missing_classes", {}).items():
        err_console.print(f"[yellow]warning:[/] no {'/'.join(classes)} window in {split}")
    console.print(
        _counts_table(
            f"{path}", {"train": result.train.class_counts(), "test": result.test.class_counts()}
        )
    )


@app.command()
def train(
    data: Annotated[Path, typer.Argument(help="Dataset Parquet file.")],
    out: Annotated[Path, typer.Option(help="Checkpoint .pt to write (a .json goes beside it).")],
    model: Annotated[str, typer.Option(help="sta, lstm-rnn, bi-lstm or slowfast.")] = "sta",
    seed: Annotated[int, typer.Option(help="Training seed.")] = 0,
    max_epochs: Annotated[int, typer.Option(help="Upper bound on epochs (early stopping).")] = 40,
    batch_size: Annotated[int, typer.Option(help="Windows per mini-batch.")] = 256,
    max_train_windows: Annotated[
        int, typer.Option(help="Subsample training windows (0: all).")
    ] = 0,
    lookback_s: Annotated[
        float | None,
        typer.Option(help="Cut the stored windows to their last LOOKBACK_S seconds."),
    ] = None,
    threads: Annotated[
        int, typer.Option(help="torch CPU threads (small recurrent models: 1 is fastest).")
    ] = 1,
) -> None:
    """Train one neural model and save it as a weights-only checkpoint plus JSON config."""
    import torch

    from socialrow.intention.evaluate import scores
    from socialrow.intention.train import NEURAL_KINDS, save_checkpoint
    from socialrow.intention.train import train as fit

    if model not in NEURAL_KINDS:
        raise bad("--model", model, f"use one of {', '.join(NEURAL_KINDS)} (the neural models)")
    check_seed("--seed", seed)
    _check_training(max_epochs, batch_size, max_train_windows, threads)
    check_output("--out", out, kind="file", suffixes=(".pt",))
    ds = _crop(_load(data), lookback_s)
    cfg = _train_config(max_epochs, batch_size, max_train_windows, threads)
    with _bars() as bar:
        predictor = fit(model, ds.train, seed=seed, config=cfg, progress=bar)
    test = scores(ds.test.label, predictor.predict(ds.test)) if len(ds.test) else None
    command = shlex.join(
        [
            "socialrow",
            "intention",
            "train",
            str(data),
            "--out",
            str(out),
            "--model",
            model,
            "--seed",
            str(seed),
            "--max-epochs",
            str(max_epochs),
            "--batch-size",
            str(batch_size),
            "--max-train-windows",
            str(max_train_windows),
            *([] if lookback_s is None else ["--lookback-s", f"{lookback_s:g}"]),
            "--threads",
            str(threads),
        ]
    )
    h = predictor.history
    training = {
        "command": command,
        "data": {
            "file": data.name,
            "source": ds.metadata.get("source"),
            "config": ds.metadata.get("config"),
            "train_windows": len(ds.train),
            "test_windows": len(ds.test),
        },
        "seed": seed,
        "epochs": len(h.train_loss),
        "best_epoch": h.best_epoch,
        "seconds": round(h.seconds, 1),
        "cpu_seconds": round(h.cpu_seconds, 1),
        "torch_threads": torch.get_num_threads(),
        "test_scores_pct": None
        if test is None
        else {k: round(v, 2) for k, v in vars(test).items()},
    }
    assert isinstance(predictor.model, torch.nn.Module)
    pt, js = save_checkpoint(
        predictor.model, out, layout=ds.metadata.get("layout"), training=training
    )
    if test is not None:
        console.print(
            f"test: precision {test.precision:.1f} %, recall {test.recall:.1f} %, "
            f"F1 {test.f1:.1f} %, accuracy {test.accuracy:.1f} %"
        )
    console.print(f"wrote {pt} and {js} ({h.seconds:.0f} s, best epoch {h.best_epoch})")


@app.command()
def evaluate(
    data: Annotated[Path, typer.Argument(help="Dataset Parquet file.")],
    out: Annotated[Path, typer.Option(help="Output folder (table3.md/.csv, runs.csv, PNG).")],
    models: Annotated[
        str, typer.Option(help="Comma-separated: hmm-bf,hmm-aio,lstm-rnn,bi-lstm,slowfast,sta.")
    ] = "hmm-bf,hmm-aio,lstm-rnn,bi-lstm,slowfast,sta",
    seeds: Annotated[str, typer.Option(help="Comma-separated training seeds.")] = "0,1,2",
    max_epochs: Annotated[int, typer.Option(help="Upper bound on epochs.")] = 40,
    batch_size: Annotated[int, typer.Option(help="Windows per mini-batch.")] = 256,
    max_train_windows: Annotated[
        int, typer.Option(help="Subsample training windows (0: all).")
    ] = 0,
    lookback_s: Annotated[
        float | None,
        typer.Option(help="Cut the stored windows to their last LOOKBACK_S seconds."),
    ] = None,
    threads: Annotated[
        int, typer.Option(help="torch CPU threads (small recurrent models: 1 is fastest).")
    ] = 1,
) -> None:
    """Table III: train every model with every seed, test, write mean ± std and Fig. 7.

    Every finished run is appended to OUT/runs.jsonl; the same command run again resumes.
    """
    from socialrow.intention.evaluate import (
        intention_table,
        mean_confusion,
        plot_confusion,
        summarize,
        write_table,
    )
    from socialrow.intention.train import MODEL_KINDS, MODEL_NAMES

    kinds = [m.strip() for m in models.split(",") if m.strip()]
    unknown = [m for m in kinds if m not in MODEL_KINDS]
    if unknown or not kinds:
        raise bad("--models", models, f"name some of {', '.join(MODEL_KINDS)}")
    if len(set(kinds)) != len(kinds):
        raise bad("--models", models, "a model repeats")
    seed_list = _seeds(seeds)
    _check_training(max_epochs, batch_size, max_train_windows, threads)
    check_output("--out", out, kind="dir")
    ds = _crop(_load(data), lookback_s)
    if len(ds.test) == 0:
        raise fail(f"{data}: the dataset has no test windows")
    cfg = _train_config(max_epochs, batch_size, max_train_windows, threads)
    done, append = _journal("evaluate", out, data, lookback_s, cfg)
    with _bars() as bar:
        results = intention_table(
            ds, kinds, seed_list, cfg, progress=bar, done=done, on_result=append
        )
    paths = write_table(results, out)
    if "sta" in kinds:
        paths["confusion"] = plot_confusion(
            mean_confusion(results, "sta"),
            out / "confusion_sta.png",
            title=f"S-TA, mean of {len(seed_list)} seed(s)",
        )
    table = Table(title=f"Table III — {len(ds.test)} test windows, seeds {seeds}")
    for col in ("model", "Pr (%)", "Re (%)", "F1 (%)", "Acc (%)"):
        table.add_column(col, justify="left" if col == "model" else "right")
    for row in summarize(results):
        table.add_row(
            MODEL_NAMES[row.model],
            *(
                f"{getattr(row.mean, m):.1f} ± {getattr(row.std, m):.1f}"
                for m in ("precision", "recall", "f1", "accuracy")
            ),
        )
    console.print(table)
    console.print("wrote " + ", ".join(str(p) for p in paths.values()))


@app.command()
def sweep(
    data: Annotated[Path, typer.Argument(help="Dataset cut with the longest look-back.")],
    out: Annotated[Path, typer.Option(help="Output folder (lookback.csv, lookback.png).")],
    lookbacks: Annotated[str, typer.Option(help="Comma-separated look-backs (s).")] = "1,2,3,4,5,6",
    model: Annotated[str, typer.Option(help="Model to sweep.")] = "sta",
    seeds: Annotated[str, typer.Option(help="Comma-separated training seeds.")] = "0,1,2",
    max_epochs: Annotated[int, typer.Option(help="Upper bound on epochs.")] = 40,
    batch_size: Annotated[int, typer.Option(help="Windows per mini-batch.")] = 256,
    max_train_windows: Annotated[
        int, typer.Option(help="Subsample training windows (0: all).")
    ] = 0,
    threads: Annotated[
        int, typer.Option(help="torch CPU threads (small recurrent models: 1 is fastest).")
    ] = 1,
) -> None:
    """Fig. 5: precision / recall / F1 against the look-back window (resumable, as evaluate)."""
    from socialrow.intention.evaluate import lookback_sweep, write_sweep
    from socialrow.intention.train import MODEL_KINDS

    check_choice("--model", model, MODEL_KINDS)
    values = _floats(lookbacks, "--lookbacks")
    for value in values:
        check_float("--lookbacks", value, MAX_WINDOW_S)
    _seeds(seeds)
    _check_training(max_epochs, batch_size, max_train_windows, threads)
    check_output("--out", out, kind="dir")
    ds = _load(data)
    for value in values:
        _crop(ds, value, "--lookbacks")  # each look-back fits the dataset
    cfg = _train_config(max_epochs, batch_size, max_train_windows, threads)
    dt = float(ds.metadata.get("layout", {}).get("dt_s", 0.1))
    done, append = _journal("sweep", out, data, None, cfg)
    try:
        with _bars() as bar:
            results = lookback_sweep(
                ds, values, model, _ints(seeds, "--seeds"), cfg, bar, done=done, on_result=append
            )
    except ValueError as exc:
        raise fail(str(exc)) from None
    paths = write_sweep(results, out, dt)
    console.print("wrote " + ", ".join(str(p) for p in paths.values()))


@app.command()
def info(
    path: Annotated[Path, typer.Argument(help="A dataset .parquet or a checkpoint .pt.")],
) -> None:
    """Describe a dataset (counts, config) or a checkpoint (kind, config, how it was trained)."""
    from socialrow.intention.train import CheckpointError, load_checkpoint, read_checkpoint_config

    check_input("PATH", path)
    if path.suffix == ".pt":
        try:
            load_checkpoint(path)  # the weights fit the config
            meta = read_checkpoint_config(path)
        except CheckpointError as exc:
            raise about("PATH", path, str(exc)) from None
        console.print_json(json.dumps(meta))
        return
    ds = _load(path, "PATH")
    console.print(
        _counts_table(str(path), {"train": ds.train.class_counts(), "test": ds.test.class_counts()})
    )
    console.print_json(json.dumps({k: v for k, v in ds.metadata.items() if k != "counts"}))


def main(argv: list[str] | None = None) -> int:
    """Run the app in-process (``argv`` without the program name); returns the exit code."""
    return run_app(app, argv, "socialrow intention")


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
