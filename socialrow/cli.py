"""The ``socialrow`` command line (typer): thin commands over the library.

Bad input ends with a one-line reason on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from socialrow.allocator import keep_freed_memory
from socialrow.cli_support import (
    THREADS_MAX,
    about,
    bad,
    check_choice,
    check_float,
    check_input,
    check_int,
    check_output,
    check_scenario,
    check_seed,
    err_console,
    fail,
    run_app,
)
from socialrow.envs.config import VEHICLE_WIDTH_M, EnvConfig
from socialrow.evaluate import AUTO_ENGINE
from socialrow.metrics.readers.formats import ALL_FORMATS
from socialrow.metrics.recording_lanes import LANE_MODES
from socialrow.metrics.road_users import SELECTABLE

app = typer.Typer(
    name="socialrow",
    help="Measure and train socially compliant driving: A_ROW right-of-way metrics on highway-env.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# Pipes and files get a wide console so tables are not squeezed to 80 columns.
console = Console(width=None if sys.stdout.isatty() else 160)

train_app = typer.Typer(
    help="Train SF-HLDM and the DQN-family baselines (weights-only checkpoints, --resume).",
    no_args_is_help=True,
)
app.add_typer(train_app, name="train")


def _register_trainers() -> None:
    """Each learned agent family adds its ``socialrow train <name>`` commands."""
    from socialrow.agents.baselines.cli import register as register_baselines
    from socialrow.agents.sfhldm.cli import register as register_sfhldm

    register_sfhldm(train_app)
    register_baselines(train_app)


_register_trainers()


def _mount_intention() -> None:
    """``socialrow intention dataset|train|evaluate|…`` (the S-TA model and its baselines)."""
    from socialrow.intention.cli import app as intention_app

    app.add_typer(intention_app, name="intention")


_mount_intention()


def _progress() -> Progress:
    return Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=False,
    )


MAX_EPISODES = 1_000_000
"""Largest ``evaluate --episodes`` (the job list is built whole)."""
MAX_DURATION_S = 3600.0
"""Longest ``evaluate --duration`` [s] (an episode ends on arrival after ~30 s anyway)."""
MAX_LANES = 12
"""Largest ``evaluate --lanes`` (the widest motorways have 6 a direction)."""
MAX_LANE_WIDTH_M = 10.0
"""Widest ``evaluate --lane-width`` [m]."""


@app.command()
def evaluate(
    agent: Annotated[
        list[str],
        typer.Option(
            "--agent",
            "-a",
            help="Agent NAME[=COUNT]: a registered name, module:Class or a checkpoint "
            "path; repeatable. All share one road unless --each.",
        ),
    ] = ["idm"],  # noqa: B006
    density: Annotated[
        str,
        typer.Option(
            help="Comma-separated densities: low, medium, high (60/100/150 veh/km), numbers, "
            "ramps over the episode (60-150, low-high) or points T:V/T:V (0:60/20:150/40:80, "
            "seconds:veh/km)."
        ),
    ] = "medium",
    scenario: Annotated[
        str,
        typer.Option(help="Road: highway, merge, intersection, roundabout or town."),
    ] = "highway",
    episodes: Annotated[int, typer.Option(help="Episodes per density (and per world).")] = 10,
    seed: Annotated[int, typer.Option(help="Evaluation seed; traffic seeds derive from it.")] = 0,
    workers: Annotated[
        int,
        typer.Option(
            help="Worker processes, or with --backend ray the CPUs of the local Ray it starts "
            "(results do not depend on it)."
        ),
    ] = 1,
    each: Annotated[
        bool,
        typer.Option(
            "--each", help="Run every agent spec in its own world on identical traffic seeds."
        ),
    ] = False,
    duration: Annotated[float, typer.Option(help="Episode duration (s).")] = 40.0,
    engine: Annotated[
        str,
        typer.Option(
            help="Traffic engine: vectorized (highway-env's models on NumPy arrays: the same "
            "episodes, faster), highway-env (the reference, highway-env's own objects), or "
            "auto: the --out journal's engine on a resume, else vectorized wherever it runs "
            "(highway-env for a density schedule on the highway)."
        ),
    ] = AUTO_ENGINE,
    lanes: Annotated[int, typer.Option(help="Lanes of the highway.")] = EnvConfig.lanes_count,
    lane_width: Annotated[
        float, typer.Option(help="Width of every lane (m); at least a vehicle's width.")
    ] = EnvConfig.lane_width_m,
    out: Annotated[
        Path | None,
        typer.Option(help="Output directory: episodes.jsonl (resumable) and summary.csv/json/md."),
    ] = None,
    backend: Annotated[
        str,
        typer.Option(
            help="Where episodes run: 'local' (--workers processes) or 'ray' (one Ray task "
            "each; pip install 'socialrow[ray]'). Same results either way."
        ),
    ] = "local",
    address: Annotated[
        str | None,
        typer.Option(
            help="With --backend ray: the cluster to join (auto, ray://host:port or "
            "host:port); without it a local Ray with --workers CPUs is started."
        ),
    ] = None,
    record: Annotated[
        int,
        typer.Option(
            help="Film the first N episodes of every world and density: --out/videos/*.mp4 "
            "(GIF without imageio-ffmpeg) with A_ROW boxes, violator/victim outlines and a "
            "HUD, and --out/traces/*.npz. Needs --out; changes no metric."
        ),
    ] = 0,
) -> None:
    """Evaluate agents on ROW compliance, safety, efficiency and comfort (Table IV/V)."""
    from socialrow.agents import AgentLoadError, load
    from socialrow.envs import ENGINES
    from socialrow.evaluate import (
        BACKENDS,
        EPISODES_FILE,
        AgentSpec,
        EvaluationError,
        EvaluationPlan,
        check_ray_address,
        choose_engine,
        import_ray,
        parse_densities,
        summary_rows,
    )
    from socialrow.evaluate import evaluate as run

    check_scenario("--scenario", scenario)
    check_choice("--backend", backend, BACKENDS)
    if address is not None:
        if backend != "ray":
            raise bad("--address", address, "needs --backend ray")
        try:
            check_ray_address(address)
        except EvaluationError as exc:
            raise fail(str(exc)) from None
    check_int("--episodes", episodes, 1, MAX_EPISODES)
    check_int("--record", record, 0, MAX_EPISODES)
    if record > 0 and out is None:
        raise bad("--record", record, "needs --out (where the videos go)")
    check_seed("--seed", seed)
    check_int("--workers", workers, 1, THREADS_MAX)
    check_float("--duration", duration, MAX_DURATION_S)
    check_choice("--engine", engine, (AUTO_ENGINE, *ENGINES))
    check_int("--lanes", lanes, 1, MAX_LANES)
    check_float(
        "--lane-width", lane_width, MAX_LANE_WIDTH_M, low=VEHICLE_WIDTH_M, low_inclusive=True
    )
    specs: list[AgentSpec] = []
    for text in agent:
        try:
            specs.append(AgentSpec.parse(text))
            load(specs[-1].spec)  # fail fast on unknown or unimportable agents
        except (AgentLoadError, EvaluationError) as exc:
            raise about("--agent", text, str(exc)) from None
    try:  # the plan builds every world's EnvConfig: a density it refuses is one line here
        densities = parse_densities(density)
        journal_path = None if out is None else out / EPISODES_FILE
        engine = choose_engine(engine, densities, scenario, journal_path)
        plan = EvaluationPlan(
            agents=tuple(specs),
            densities=densities,
            episodes=episodes,
            seed=seed,
            each=each,
            env_options={
                "duration_s": duration,
                "engine": engine,
                "lanes_count": lanes,
                "lane_width_m": lane_width,
                # highway, the default, is what a journal from before --scenario drove on:
                # its header (and so a resume of it) stays the same
                **({} if scenario == "highway" else {"scenario": scenario}),
            },
        )
    except EvaluationError as exc:
        raise fail(str(exc)) from None
    if out is not None:
        check_output("--out", out, kind="dir")
    if backend == "ray":
        try:
            import_ray()
        except EvaluationError as exc:
            raise fail(str(exc)) from None
    try:
        with _progress() as bar:
            tasks: list[TaskID] = []

            def report(done: int, total: int) -> None:
                # The bar appears with the first report, i.e. after the journal was checked:
                # a refused resume prints its one line and no bar.
                if not tasks:
                    tasks.append(bar.add_task("episodes", total=total))
                bar.update(tasks[0], completed=done, total=total)

            rows = run(
                plan,
                out_dir=out,
                workers=workers,
                progress=report,
                backend=backend,
                address=address,
                record=record,
            )
    except (AgentLoadError, EvaluationError) as exc:
        raise fail(str(exc)) from None
    summary = summary_rows(rows, plan)  # evaluate() wrote the same summary files to --out
    _print_summary(summary)
    if out is not None:
        console.print(f"wrote {out}/episodes.jsonl, summary.csv, summary.json, summary.md")
        if record > 0:
            console.print(f"videos in {out}/videos, traces in {out}/traces")


SHORT_TITLES = {
    "avg_speed_mps": "speed m/s",
    "avg_abs_accel_mps2": "|acc| m/s²",
    "avg_abs_yaw_rate_radps": "|yaw| rad/s",
    "min_thw_s": "min THW s",
    "row_violations": "ROW viol.",
    "lane_changes": "lane chg.",
    "collisions": "collisions",
    "yield_failures": "yield fail.",
    "min_pet_s": "min PET s",
    "row_violations_per_vehicle_km": "ROW/veh-km",
    "yield_failures_per_vehicle_km": "yield/veh-km",
    "share_thw_below_1s": "THW<1s time",
}


def format_number(value: object, digits: int = 3) -> str:
    """See :func:`socialrow.evaluate.format_number` (imported lazily: it pulls in the env)."""
    from socialrow.evaluate import format_number as fmt

    return fmt(value, digits)


def _print_summary(summary: list[dict]) -> None:
    """The Table IV/V summary as a rich table (mean ± 95 % CI half-width)."""
    from socialrow.evaluate import rate_table_columns, table_columns

    columns = table_columns(summary)
    rates = rate_table_columns(summary)
    table = Table(
        title="socialrow evaluation: mean ± 95% CI over episodes; rates over all of a group's "
        "driving"
    )
    table.add_column("density", no_wrap=True)
    table.add_column("agent", no_wrap=True)
    for metric, _ in (*columns, *rates):
        table.add_column(SHORT_TITLES.get(metric, metric), justify="right", no_wrap=True)
    table.add_column("n", justify="right")
    for row in summary:
        cells = [
            f"{format_number(row[f'{m}_mean'], 2)}±{format_number(row[f'{m}_ci95'], 2)}"
            for m, _ in columns
        ]
        cells += [_rate_cell(m, row.get(m)) for m, _ in rates]
        table.add_row(str(row["density"]), str(row["agent"]), *cells, str(row.get("n", "")))
    console.print(table)


SCORE_UNITS: tuple[str, ...] = ("auto", "m", "ft")
"""``score --units``."""
SCORE_OUTPUTS: tuple[str, ...] = (".csv", ".parquet", ".pq", ".json")
"""File types ``score --out``, ``--events`` and ``--summary`` write."""
SCORE_MAPS: tuple[str, ...] = (".osm", ".json", ".xml")
"""File types ``score --map`` reads: lanelet2, Argoverse 2 ``log_map_archive_*.json``,
CommonRoad."""
MAX_SCORE_DENSITY = 10_000.0
"""Largest ``score --density`` [veh/km, all lanes]: no road is denser."""
MAX_FRAME_RATE_HZ = 1000.0
"""Largest ``score --frame-rate`` [Hz] (drone and loop recordings run at 10–30 Hz)."""


def _check_score_options(
    files: list[Path],
    format: str,
    columns: str | None,
    units: str,
    density: str,
    out: Path | None,
    events: Path | None,
    summary: Path | None = None,
    map_file: str | None = None,
    lanes: str = "auto",
    types: str | None = None,
) -> frozenset[str] | None:
    """Every ``score`` option, before any file is read; returns the ``--types`` chosen
    (``None``: the default)."""
    from socialrow.metrics.readers import TrajectoryError, parse_columns
    from socialrow.metrics.road_users import parse_types
    from socialrow.metrics.scoring import parse_density

    check_choice("--format", format, ALL_FORMATS)
    check_choice("--units", units, SCORE_UNITS)
    check_choice("--lanes", lanes, LANE_MODES)
    try:
        parse_columns(columns)
        rho = parse_density(density)
    except TrajectoryError as exc:
        option = exc.file
        value = columns if option == "--columns" else density
        raise bad(option, value, str(exc).removeprefix(f"{option}: ")) from None
    if isinstance(rho, float):
        check_float("--density", rho, MAX_SCORE_DENSITY, low_inclusive=True)
    chosen: frozenset[str] | None = None
    if types is not None:
        try:
            chosen = parse_types(types)
        except ValueError as exc:
            raise bad("--types", types, str(exc)) from None
    if map_file is not None and map_file.lower() != "none":
        check_input("--map", Path(map_file), suffixes=SCORE_MAPS)
    for path in files:
        check_input("FILES", path, kind="any")
    given: dict[Path, str] = {}
    for option, target in (("--out", out), ("--events", events), ("--summary", summary)):
        if target is not None:
            check_output(option, target, kind="file", suffixes=SCORE_OUTPUTS)
            same = given.get(target.resolve())
            if same is not None:
                raise bad(option, target, f"is the {same} file too; give another name")
            given[target.resolve()] = option
    return chosen


RATE_TITLES: tuple[tuple[str, str], ...] = (
    ("vehicle_km", "veh-km"),
    ("vehicle_hours", "veh-h"),
    ("row_violations_per_vehicle_km", "ROW/veh-km"),
    ("row_violations_per_vehicle_hour", "ROW/veh-h"),
    ("yield_failures_per_vehicle_km", "yield/veh-km"),
    ("headway_intrusions_per_vehicle_km", "headway/veh-km"),
    ("share_thw_below_1s", "THW<1s time"),
    ("min_pet_p50_s", "PET p50 s"),
    ("min_pet_below_1s", "PET<1s"),
)
"""Columns of ``score``'s reference-rate table (flattened summary keys, titles)."""


@app.command()
def score(
    files: Annotated[
        list[Path],
        typer.Argument(
            help="Recordings: CSV/Parquet tables, folders, archives or CommonRoad .xml."
        ),
    ],
    format: Annotated[
        str,
        typer.Option("--format", help=f"{' | '.join(ALL_FORMATS)}."),
    ] = "auto",
    columns: Annotated[
        str | None, typer.Option(help="Column renaming old=new,... (e.g. car=vehicle_id,px=x_m).")
    ] = None,
    units: Annotated[str, typer.Option(help="Length units of the file: auto | m | ft.")] = "auto",
    density: Annotated[
        str,
        typer.Option(
            help="A_ROW density ρ (veh/km, all lanes): a number, or auto (measured per frame)."
        ),
    ] = "auto",
    map_file: Annotated[
        str | None,
        typer.Option(
            "--map",
            help="Lane map of the recordings: a lanelet2 .osm, an Argoverse 2 "
            "log_map_archive_*.json or a CommonRoad .xml; 'none' to ignore a map file beside "
            "a recording (without --map that one is used).",
        ),
    ] = None,
    lanes: Annotated[
        str,
        typer.Option(
            help=f"Where lanes come from: {' | '.join(LANE_MODES)} (auto: the data's lanes, "
            "else the map's, else clustered on straight roads, else each vehicle's path)."
        ),
    ] = "auto",
    types: Annotated[
        str | None,
        typer.Option(
            help=f"Road-user types scored, comma-separated: {', '.join(SELECTABLE)} (default: "
            "all but other; parked vehicles are obstacles unless 'parked' is given)."
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(help="Per-vehicle scores: .csv, .parquet or .json (written atomically)."),
    ] = None,
    events: Annotated[
        Path | None,
        typer.Option("--events", help="Every ROW violation event: .csv, .parquet or .json."),
    ] = None,
    summary_file: Annotated[
        Path | None,
        typer.Option(
            "--summary",
            help="One row per recording: counts and human reference rates (per veh-km and "
            "veh-h, THW<1s share, PET distribution): .csv, .parquet or .json.",
        ),
    ] = None,
    frame_rate: Annotated[
        float | None,
        typer.Option(
            "--frame-rate",
            help="Frames per second (Hz) of files that do not say (no time column, no highD "
            "recordingMeta); without it such files assume their format's rate, with a warning.",
        ),
    ] = None,
) -> None:
    """Score recorded trajectories for ROW violations, THW, TTC, comfort and lane changes."""
    from socialrow.metrics.readers import TrajectoryError
    from socialrow.metrics.scoring import ScoreOptions, score_files

    chosen = _check_score_options(
        files, format, columns, units, density, out, events, summary_file, map_file, lanes, types
    )
    if frame_rate is not None:
        check_float("--frame-rate", frame_rate, MAX_FRAME_RATE_HZ)
    try:
        with _progress() as bar:
            tasks: list[TaskID] = []

            def report(done: int, total: int) -> None:
                # The bar appears once the first file has been read: a file that is not a
                # recording ends in its one line and no bar.
                if not tasks:
                    tasks.append(bar.add_task("frames", total=total))
                bar.update(tasks[0], completed=done, total=total)

            results = score_files(
                files,
                format=format,
                columns=columns,
                units=units,
                density=density,
                out=out,
                events_out=events,
                progress=report,
                frame_rate_hz=frame_rate,
                options=ScoreOptions(lanes=lanes, types=chosen),
                map=map_file,
                summary_out=summary_file,
            )
    except (TrajectoryError, ValueError, OSError) as exc:
        if isinstance(exc, TrajectoryError):
            if map_file is not None and exc.file in {map_file, str(Path(map_file))}:
                raise about("--map", map_file, str(exc)) from None  # the map at fault
            if exc.file == "--lanes" or (lanes != "auto" and f"lanes='{lanes}'" in str(exc)):
                raise about("--lanes", lanes, str(exc)) from None
            if exc.file in {str(f) for f in files}:
                raise fail(f"FILES {exc}") from None  # the recording at fault
        raise fail(str(exc)) from None
    _print_scores(files, results)
    for written in (out, events, summary_file):
        if written is not None:
            console.print(f"wrote {written}")


def _rate_cell(key: str, value: object) -> str:
    """A reference rate as a table cell: shares in percent, counts as integers."""
    if key.startswith("share_"):
        if not isinstance(value, int | float) or not math.isfinite(value):
            return "–"
        return f"{100.0 * value:.1f}%"
    if key.endswith("below_1s"):
        return "–" if value is None else str(value)
    return format_number(value, 3)


def _print_scores(files: list[Path], results: list) -> None:
    """``score``'s tables: what was found per file, then the reference rates."""
    from socialrow.metrics.summary import flatten

    table = Table(title="socialrow score")
    for column in (
        "file",
        "format",
        "vehicles",
        "frames",
        "ROW viol.",
        "headway intr.",
        "median min THW s",
    ):
        table.add_column(column, justify="left" if column in ("file", "format") else "right")
    rates = Table(
        title="reference rates: committed events per exposure, share of time at THW < 1 s"
    )
    rates.add_column("file", justify="left", no_wrap=True)
    for _, title in RATE_TITLES:
        rates.add_column(title, justify="right")
    for path, result in zip(files, results, strict=True):
        summary = result.summary()
        table.add_row(
            str(path),
            f"{result.info.format}{' (detected)' if result.info.detected else ''}",
            str(summary.get("vehicles", "")),
            str(summary.get("frames", "")),
            str(summary.get("row_violations", "")),
            str(summary.get("headway_intrusions", "")),
            format_number(summary.get("median_min_thw_s"), 2),
        )
        flat = flatten(summary)
        rates.add_row(path.name, *(_rate_cell(key, flat.get(key)) for key, _ in RATE_TITLES))
        for warning in result.info.warnings:
            err_console.print(
                f"[yellow]warning:[/] {escape(f'{path}: {warning}')}",
                highlight=False,
                soft_wrap=True,  # one line, never folded at 80 columns or cropped
            )
    console.print(table)
    console.print(rates)


@app.command("agents")
def agents_command() -> None:
    """List the registered agents and the distribution each comes from."""
    from socialrow.agents.registry import check, registered

    table = Table(title="socialrow agents (entry-point group socialrow.agents)")
    for column in ("name", "target", "from", "status"):
        table.add_column(column)
    for entry in registered().values():
        error = check(entry.name)
        table.add_row(
            entry.name,
            entry.target,
            entry.distribution,
            "ok" if error is None else f"[red]{error}[/]",
        )
    console.print(table)


@app.command()
def reproduce(
    out: Annotated[
        Path, typer.Option(help="Output directory: report.html, results.md, tables/, figures/.")
    ] = Path("results"),
    quick: Annotated[
        bool,
        typer.Option(
            "--quick",
            help="Small budgets (minutes, CI): 2 episodes of 10 s a cell, a 300 s "
            "intention dataset, one seed; the numbers mean nothing.",
        ),
    ] = False,
    episodes: Annotated[
        int | None,
        typer.Option(help="Episodes per model and density (default 100; 2 with --quick)."),
    ] = None,
    workers: Annotated[
        int, typer.Option(help="Worker processes of the evaluations (results do not change).")
    ] = 1,
    scenario: Annotated[
        str,
        typer.Option(
            help="Road. The learned models drive the highway only; elsewhere idm and "
            "aggressive are evaluated."
        ),
    ] = "highway",
    seed: Annotated[int, typer.Option(help="Evaluation and dataset seed.")] = 0,
    train: Annotated[
        bool,
        typer.Option(
            "--train",
            help="Retrain every learned model first (the shipped checkpoints' "
            "budgets, hours; --quick: seconds) and evaluate those weights.",
        ),
    ] = False,
    intention_data: Annotated[
        Path | None,
        typer.Option(help="An intention dataset (socialrow intention dataset) for Table III."),
    ] = None,
    record: Annotated[
        int, typer.Option(help="Episodes filmed per model and density (0: no videos).")
    ] = 1,
) -> None:
    """The paper reproduced: Tables III–VI, plots, episode videos and report.html (resumable)."""
    from socialrow.report.reproduce import ReproduceConfig, ReproduceError
    from socialrow.report.reproduce import reproduce as run

    if episodes is not None:
        check_int("--episodes", episodes, 1, MAX_EPISODES)
    check_int("--workers", workers, 1, THREADS_MAX)
    check_scenario("--scenario", scenario)
    check_seed("--seed", seed)
    check_int("--record", record, 0, MAX_EPISODES)
    if train and scenario != "highway":
        raise bad(
            "--scenario",
            scenario,
            "--train reproduces the paper's highway training only (the shipped checkpoints' "
            "budgets; train another road with socialrow train NAME --scenario)",
        )
    if intention_data is not None:
        check_input("--intention-data", intention_data, suffixes=(".parquet",))
    check_output("--out", out, kind="dir")
    cfg = ReproduceConfig(
        out=out,
        quick=quick,
        episodes=episodes,
        workers=workers,
        scenario=scenario,
        seed=seed,
        train=train,
        intention_data=intention_data,
        record=record,
    )
    try:
        run(cfg)
    except ReproduceError as exc:
        raise fail(str(exc)) from None


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (0 success, 2 bad input).

    Run as a program (``argv`` None) it first lets malloc keep freed memory
    (:func:`socialrow.allocator.keep_freed_memory`: large recordings score ~2× faster).
    """
    if argv is None:
        keep_freed_memory()
    return run_app(app, argv, "socialrow")


if __name__ == "__main__":
    sys.exit(main())
