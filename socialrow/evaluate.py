"""The evaluation harness behind ``socialrow evaluate``.

An evaluation is a set of *jobs*: one episode of one world at one density. By default every
agent spec shares one road (``--agent idm --agent aggressive=3`` puts four controlled vehicles on
it); with ``each=True`` every spec drives in its own world, on the same traffic seeds, which is
the paper's protocol (one ego among NPC traffic) and compares models on identical traffic.

Each job's seed comes from ``(seed, density index, episode)`` only, so results are identical
whatever the number of worker processes and whichever specs are compared. Finished jobs are
appended to the journal ``episodes.jsonl`` (:class:`socialrow.journal.Journal`: a header with
everything that determines every episode — seed, densities, ``--each``, the env options such as
duration and engine — then one JSON line per episode, flushed and fsynced) with a fingerprint
and the vehicle count of every agent that drove in it (:func:`agent_fingerprint`: its class,
settings and network weights). A rerun with the same output directory skips finished episodes;
it refuses, naming the option, a journal written with another seed, density list, duration,
engine or ``--each``, and episodes driven by agents that have changed since (a retrained
checkpoint under the same name). ``--episodes`` may grow (the new episodes are added) or shrink
(the summary covers the first N), and in ``--each`` mode a new agent adds its own world. A torn
last line (a killed run) is cut away before anything is appended; any other bad line is an error.
With ``backend="ray"`` every episode is a Ray task (:func:`run_on_ray`: on a local Ray
with ``workers`` CPUs, or on a cluster at ``address``); its results go through the same journal
and summaries, identical to the local backend's for the same seed, and a task whose worker dies
is run again without an episode being lost or written twice.
Summaries (mean and Student-t 95 % confidence half-width per agent type and density, densities
and agents in the order given, with the exposure-based rates of :data:`RATE_COLUMNS` — per
vehicle-km and vehicle-hour, as ``socialrow score --summary`` gives them for recorded humans)
go to ``summary.csv``, ``summary.json`` and ``summary.md`` (the Markdown table keeps the
paper's Table IV/V columns).
With ``record=N`` the first N episodes of every world and density are also filmed and traced
(:func:`run_job`, :mod:`socialrow.report.video`, :mod:`socialrow.report.trace`) to
``videos/`` and ``traces/``; that changes no metric and is not part of the journal.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import re
import socket
import tempfile
from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from socialrow.agents.features import check_scenario
from socialrow.cli_support import density_option
from socialrow.envs.densities import density_label, parse_density
from socialrow.journal import Journal, JournalError, atomic_write_bytes, atomic_write_text
from socialrow.metrics.summary import flatten, reference_rates, summarize

SUMMARY_METRICS: tuple[str, ...] = (
    "avg_speed_mps",
    "avg_abs_accel_mps2",
    "avg_abs_yaw_rate_radps",
    "min_thw_s",
    "row_violations",
    "lane_changes",
    "row_violations_suffered",
    "headway_intrusions",
    "min_ttc_s",
    "collisions",
    "offroad",
    "arrived",
    "yield_failures",
    "min_pet_s",
)
"""Metrics summarised per agent type and density (the paper's Table IV columns first; yield
failures and PET come from roads with priorities and crossing paths)."""

TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("avg_speed_mps", "Average velocity (m/s)"),
    ("avg_abs_accel_mps2", "Average acceleration (m/s²)"),
    ("avg_abs_yaw_rate_radps", "Average yaw rate (rad/s)"),
    ("min_thw_s", "Minimum THW (s)"),
    ("row_violations", "ROW violations"),
    ("lane_changes", "Lane changes"),
    ("collisions", "Collisions"),
)
"""Columns of the printed / Markdown table, shaped like the paper's Table IV/V."""

CONFLICT_COLUMNS: tuple[tuple[str, str], ...] = (
    ("yield_failures", "Yield failures"),
    ("min_pet_s", "Minimum PET (s)"),
)
"""Columns added to the table when an episode measured them (roads with priorities or crossing
paths: the conflict scenarios)."""


EVALUATE_ENGINE = "highway-env"
"""The engine of an :class:`EvaluationPlan` whose ``env_options`` name none (the Python API):
the reference, so that a journal written without an engine resumes on the engine that wrote
it. ``socialrow evaluate`` always names one (:func:`choose_engine`)."""

AUTO_ENGINE = "auto"
"""``socialrow evaluate --engine``'s default: :func:`choose_engine` picks the engine."""


RATE_COLUMNS: tuple[str, ...] = (
    "vehicle_km",
    "vehicle_hours",
    "row_violations_per_vehicle_km",
    "row_violations_per_vehicle_hour",
    "yield_failures_per_vehicle_km",
    "yield_failures_per_vehicle_hour",
    "headway_intrusions_per_vehicle_km",
    "headway_intrusions_per_vehicle_hour",
    "share_thw_below_1s",
    "min_pet_p50_s",
    "min_pet_below_1s",
)
"""Exposure-based rates added to every summary group (:func:`episode_rates`): the same
quantities ``socialrow score --summary`` gives for recorded human drivers."""

RATE_INPUTS: tuple[str, ...] = (
    "distance_m",
    "duration_s",
    "row_violations",
    "yield_failures",
    "headway_intrusions",
    "thw_below_1s_s",
    "min_pet_s",
)
"""The episode-row fields the rates are computed from, in
:func:`~socialrow.metrics.summary.reference_rates`' order."""


def episode_rates(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """:data:`RATE_COLUMNS` of some episode rows (one group of the summary): the vehicle-km
    and vehicle-hours driven, committed violations, yield failures and headway intrusions per
    veh-km and per veh-h, the share of time at THW < 1 s and the minimum-PET median and count
    below 1 s (:func:`~socialrow.metrics.summary.reference_rates`).

    A ``min_pet_s`` of ``None`` (how the journal writes inf) is never measured; a field a row
    lacks (a journal from before the field existed, e.g. ``thw_below_1s_s``) makes what
    depends on it NaN rather than a silent 0.
    """

    def column(key: str) -> list[float]:
        missing = math.inf if key == "min_pet_s" else math.nan
        return [missing if row.get(key) is None else float(row[key]) for row in rows]

    flat = flatten(reference_rates(*(column(key) for key in RATE_INPUTS)))
    return {key: flat[key] for key in RATE_COLUMNS}


RATE_TABLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("row_violations_per_vehicle_km", "ROW violations / veh-km"),
    ("share_thw_below_1s", "Share of time at THW < 1 s"),
)
"""Rates shown in the printed table (one number per group, no CI)."""

CONFLICT_RATE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("yield_failures_per_vehicle_km", "Yield failures / veh-km"),
)
"""Rates shown with :data:`CONFLICT_COLUMNS`."""


def rate_table_columns(summary: Iterable[dict[str, Any]]) -> tuple[tuple[str, str], ...]:
    """:data:`RATE_TABLE_COLUMNS`, plus :data:`CONFLICT_RATE_COLUMNS` where
    :func:`table_columns` adds the conflict columns."""
    summary = list(summary)
    conflict = table_columns(summary) != TABLE_COLUMNS
    return RATE_TABLE_COLUMNS + CONFLICT_RATE_COLUMNS if conflict else RATE_TABLE_COLUMNS


def table_columns(summary: Iterable[dict[str, Any]]) -> tuple[tuple[str, str], ...]:
    """:data:`TABLE_COLUMNS`, plus :data:`CONFLICT_COLUMNS` when any group has a yield failure
    or a measured PET (never on the highway, so its tables stay the paper's)."""
    conflict = any(
        (row.get("yield_failures_mean") or 0) > 0 or (row.get("min_pet_s_n") or 0) > 0
        for row in summary
    )
    return TABLE_COLUMNS + CONFLICT_COLUMNS if conflict else TABLE_COLUMNS


EPISODES_FILE = "episodes.jsonl"

Density = float | str
"""One density of an evaluation: vehicles per km, or a schedule as typed (``"60-150"``,
``"low-high"``, ``"0:60/20:150/40:80"``; see :func:`socialrow.cli_support.density_option`)."""


def density_name(density: Density) -> str:
    """The label of a density in journal keys, rows and tables: a preset name or number
    (:func:`~socialrow.envs.densities.density_label`), or a schedule's text (``"60-150"``)."""
    return density_label(density) if isinstance(density, float) else density


def env_density(density: Density) -> float | str | tuple[tuple[float, float], ...]:
    """A density as :meth:`~socialrow.envs.EnvConfig.build` and ``parallel_env`` take it (a
    schedule's ``T:V/…`` points become ``(t_s, veh/km)`` pairs)."""
    return density if isinstance(density, float) else density_option(density)


class EvaluationError(ValueError):
    """Bad evaluation input (one-line message)."""


@dataclass(frozen=True)
class AgentSpec:
    """``--agent SPEC[=COUNT]``: which agent and how many vehicles it drives."""

    spec: str
    """Registered name, ``module:Class`` or checkpoint path."""
    count: int = 1
    """Vehicles driven by this spec (one agent instance each)."""

    @property
    def label(self) -> str:
        """Name of the agent type in tables: the spec, or a checkpoint's file stem."""
        path = Path(self.spec)
        return path.stem if path.suffix in {".pt", ".pth", ".ckpt"} else self.spec

    @classmethod
    def parse(cls, text: str) -> AgentSpec:
        """Parse ``NAME``, ``NAME=COUNT``, ``module:Class=COUNT`` or ``path.pt=COUNT``.

        The count is what follows the last ``=`` when that is an integer; a text that names an
        existing file is a checkpoint path as a whole (so ``runs/lr=0.1/best.pt`` works).
        """
        text = text.strip()
        spec, sep, count_text = text.rpartition("=")
        if not sep or (Path(text).is_file() and not _is_integer(count_text)):
            spec, count_text = text, "1"
        if not spec:
            raise EvaluationError(f"--agent {text!r}: missing agent name")
        if not _is_integer(count_text):
            raise EvaluationError(
                f"--agent {text!r}: count {count_text!r} after '=' is not an integer "
                "(and no such checkpoint file exists)"
            )
        count = int(count_text)
        if count < 1:
            raise EvaluationError(f"--agent {text!r}: count must be at least 1")
        return cls(spec=spec, count=count)


def _is_integer(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class Job:
    """One episode of one world at one density."""

    world: str
    """``shared`` (all specs on one road) or the label of the spec driving alone."""
    specs: tuple[AgentSpec, ...]
    density: Density
    """Vehicles per km, or a schedule as typed (:data:`Density`)."""
    density_index: int
    episode: int
    seed: int
    env_options: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> str:
        """Identifies the job within its journal (whose header holds seed, densities and env
        options): ``world|density|episode``."""
        return f"{self.world}|{density_name(self.density)}|{self.episode}"


@dataclass(frozen=True)
class EvaluationPlan:
    """What to evaluate: agents, densities, episodes, seed, layout."""

    agents: tuple[AgentSpec, ...]
    densities: tuple[Density, ...] = (100.0,)
    episodes: int = 10
    seed: int = 0
    each: bool = False
    env_options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.agents:
            raise EvaluationError("give at least one --agent")
        if self.episodes < 1:
            raise EvaluationError(f"--episodes must be at least 1, got {self.episodes}")
        if not self.densities:
            raise EvaluationError("give at least one --density")
        labels = [a.label for a in self.agents]
        if len(set(labels)) != len(labels):
            raise EvaluationError(f"agent specs repeat: {labels}; use NAME=COUNT instead")
        self.check_env_options()

    def check_env_options(self) -> None:
        """Build every world's :class:`~socialrow.envs.EnvConfig` now, so that an option the
        env would refuse (too dense to place the cars, fewer vehicles than agents, an unknown
        option) is one line before any episode runs.

        Raises:
            EvaluationError: naming ``--density`` (with the value) where the density is at
                fault, ``--scenario`` where the scenario cannot be loaded.
        """
        from socialrow.envs import ENGINES, EnvConfig

        options = dict(self.env_options)
        engine = options.pop("engine", EVALUATE_ENGINE)
        if engine not in ENGINES:
            raise EvaluationError(
                f"--engine {engine!r} is unknown; use one of {', '.join(ENGINES)}"
            )
        counts = [a.count for a in self.agents]
        worlds = counts if self.each else [sum(counts)]
        for density in self.densities:
            for n_agents in dict.fromkeys(worlds):
                try:
                    if isinstance(density, float):
                        cfg = EnvConfig.build(density_veh_km=density, n_agents=n_agents, **options)
                    else:
                        density_given = env_density(density)
                        cfg = EnvConfig.build(density=density_given, n_agents=n_agents, **options)
                except ImportError as exc:  # a scenario whose road module is missing
                    scenario = options.get("scenario", "highway")
                    raise EvaluationError(
                        f"--scenario {scenario}: cannot load its road ({exc})"
                    ) from None
                except (TypeError, ValueError) as exc:
                    message = " ".join(str(exc).split())
                    if "n_agents" in message:
                        message += f" (--agent puts {n_agents} in one world)"
                    if "density" in message:
                        message = f"--density {density_name(density)}: {message}"
                    raise EvaluationError(message) from None
                try:
                    cfg.check_engine(engine)
                except ValueError as exc:
                    option, value = (
                        ("--scenario", cfg.scenario)
                        if cfg.scenario != "highway"
                        else ("--density", density_name(density))
                    )
                    raise EvaluationError(f"{option} {value}: {exc}") from None

    def jobs(self) -> list[Job]:
        """All jobs, in a fixed order."""
        worlds = [(a.label, (a,)) for a in self.agents] if self.each else [("shared", self.agents)]
        options = tuple(sorted(self.env_options.items()))
        return [
            Job(
                world,
                specs,
                density,
                d_index,
                episode,
                episode_seed(self.seed, d_index, episode),
                options,
            )
            for d_index, density in enumerate(self.densities)
            for episode in range(self.episodes)
            for world, specs in worlds
        ]


def episode_seed(seed: int, density_index: int, episode: int) -> int:
    """The traffic seed of one episode; independent of agents and workers."""
    return int(np.random.SeedSequence([seed, density_index, episode]).generate_state(1)[0])


def choose_engine(
    engine: str, densities: Sequence[Density], scenario: str, journal_path: Path | None
) -> str:
    """The engine an evaluation runs on: ``engine`` itself unless it is ``auto``
    (:data:`AUTO_ENGINE`), which means the engine of the journal at ``journal_path`` when it
    exists and runs these options (a resume goes on where it stopped, on the engine that wrote
    it; one with options the journal's engine cannot run is refused for the options), else the
    vectorized engine wherever it runs every density (``parallel_env``'s default: the same
    episodes, faster), else highway-env (a density schedule on the highway).

    Raises:
        EvaluationError: ``--engine`` names no engine (one of ``auto`` and
            :data:`socialrow.envs.ENGINES`).
    """
    from socialrow.envs import ENGINES, EnvConfig, resolve_engine

    if engine != AUTO_ENGINE:
        if engine not in ENGINES:
            raise EvaluationError(
                f"--engine {engine!r} is unknown; use one of {', '.join((AUTO_ENGINE, *ENGINES))}"
            )
        return engine
    fitting = "vectorized"
    for density in densities:
        try:
            config = EnvConfig.build(density=env_density(density), scenario=scenario)
        except (TypeError, ValueError):
            continue  # EvaluationPlan refuses it with its own line
        if resolve_engine(None, config) != "vectorized":
            fitting = "highway-env"
    if journal_path is not None and journal_path.is_file():
        try:
            with journal_path.open(encoding="utf-8") as fh:
                header = json.loads(fh.readline())
            written = header["run"]["env"].get("engine", EVALUATE_ENGINE)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            written = None  # not a journal: the resume refuses it with its own line
        # the journal's engine, unless it cannot run these options: then the resume is
        # refused for the options that changed, with the journal's own line
        if written in ENGINES and (written == "highway-env" or fitting == "vectorized"):
            return str(written)
    return fitting


def parse_densities(text: str) -> tuple[Density, ...]:
    """``low,medium,high``, numbers or schedules → densities.

    A preset or number becomes vehicles per km (a float); a schedule — a ramp ``60-150`` /
    ``low-high`` or points ``0:60/20:150/40:80`` — stays as typed (:data:`Density`), its text
    the label of its episodes and summary rows.
    """
    parts = [p for p in (s.strip() for s in text.split(",")) if p]
    if not parts:
        raise EvaluationError(
            f"--density {text!r}: give low, medium, high or a number of vehicles per km"
        )
    densities: list[Density] = []
    for part in parts:
        try:
            given = density_option(part)
            value = parse_density(given)
        except ValueError as exc:
            raise EvaluationError(f"--density {part}: {exc}") from None
        densities.append(value if isinstance(value, float) else part)
    return tuple(densities)


def agent_fingerprint(agent: object) -> str:
    """A short hash of what makes an agent act as it does, taken right after loading.

    Covers the agent's class, its plain and dataclass attributes (settings) and the
    ``state_dict`` of every module attribute (network weights), so a retrained checkpoint
    under the same name gets a new fingerprint.
    """
    import torch

    digest = hashlib.sha256(f"{type(agent).__module__}:{type(agent).__qualname__}".encode())
    for name, value in sorted(vars(agent).items()):
        # Any torch module, socialrow's own networks (e.g. SF-HLDM's Actor) included: matching
        # on the class's module name ("torch.*") missed them, so a retrained SF-HLDM
        # checkpoint kept its fingerprint.
        if isinstance(value, torch.nn.Module):
            digest.update(name.encode())
            for key, tensor in value.state_dict().items():
                digest.update(key.encode())
                digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        elif dataclasses.is_dataclass(value) or isinstance(
            value, (bool, int, float, str, tuple, type(None))
        ):
            digest.update(f"{name}={value!r}".encode())
    return digest.hexdigest()[:16]


VIDEOS_DIR = "videos"
"""Folder of ``--record``'s videos under ``--out``."""
TRACES_DIR = "traces"
"""Folder of ``--record``'s episode traces (:class:`~socialrow.report.trace.EpisodeTrace`)
under ``--out``."""


def media_stem(job: Job) -> str:
    """The file name (without suffix) of a job's video and trace:
    ``<world>_<density>_ep<episode>``, every run of characters other than letters, digits,
    ``.``, ``_`` and ``-`` made one ``-`` (``module:Class`` → ``module-Class``, the schedule
    ``0:60/20:150`` → ``0-60-20-150``)."""
    parts = (job.world, density_name(job.density))
    world, density = (re.sub(r"[^A-Za-z0-9._-]+", "-", part).strip("-.") or "-" for part in parts)
    return f"{world}_{density}_ep{job.episode}"


def recorded_video(out_dir: Path, job: Job) -> Path | None:
    """The video of ``job`` under ``out_dir`` (``.mp4``, or ``.gif`` where ffmpeg was missing),
    if there is one."""
    from socialrow.report.video import GIF_SUFFIX, MP4_SUFFIX

    for suffix in (MP4_SUFFIX, GIF_SUFFIX):
        path = out_dir / VIDEOS_DIR / f"{media_stem(job)}{suffix}"
        if path.is_file():
            return path
    return None


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run the agents' networks on one torch thread, then restore the thread count.

    Their forward passes are tiny (an LSTM(64) over a few observations): with torch's default
    of one thread per core, two worker processes on two cores spent 87 ms in each
    ``torch.lstm`` call (threads spinning against each other) against 0.9 ms on one thread:
    an SF-HLDM episode took 6.1 s of CPU instead of 0.66 s. One thread everywhere also keeps
    the numbers the same on machines with any number of cores.
    """
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def run_job(job: Job, record: bool = False) -> dict[str, Any]:
    """Run one episode and return its record: one row of metrics per controlled vehicle.

    Args:
        job: the episode.
        record: also film it (:class:`~socialrow.report.video.EpisodeVideo`) and trace it
            (:class:`~socialrow.report.trace.TraceRecorder`); the record then carries
            ``"video"`` (``{"suffix": ".mp4" or ".gif", "data": bytes}``) and ``"trace"``
            (the ``.npz`` bytes), for the caller to write where it keeps its outputs (a Ray
            worker may run on another machine). The rows do not depend on it.
    """
    from socialrow.agents import load
    from socialrow.envs import parallel_env

    n_agents = sum(s.count for s in job.specs)
    env = parallel_env(
        density=env_density(job.density),
        n_agents=n_agents,
        render_mode="rgb_array" if record else None,
        **{"engine": EVALUATE_ENGINE, **dict(job.env_options)},
    )
    owners: list[AgentSpec] = [spec for spec in job.specs for _ in range(spec.count)]
    agents = {}
    for k, (name, spec) in enumerate(zip(env.possible_agents, owners, strict=True)):
        agent = load(spec.spec)
        agent.reset(seed=int(np.random.SeedSequence([job.seed, k]).generate_state(1)[0]))
        agents[name] = agent
    observations, infos = env.reset(seed=job.seed)
    with (
        one_torch_thread(),
        _Recording(env, job, owners) if record else contextlib.nullcontext() as film,
    ):
        if film is not None:
            film.observe(env, infos)
        while env.agents:
            actions = {a: agents[a].act(observations[a], infos[a]) for a in env.agents}
            observations, _, _, _, infos = env.step(actions)
            if film is not None:
                film.observe(env, infos)
    rows = []
    for name, spec in zip(env.possible_agents, owners, strict=True):
        metrics = env.episode_metrics[name].as_dict()
        rows.append(
            {
                "agent": spec.label,
                "vehicle": name,
                "world": job.world,
                "density": density_name(job.density),
                "density_veh_km": (
                    job.density
                    if isinstance(job.density, float)
                    else float(env.config.density_veh_km)  # a schedule: its value at t = 0
                ),
                "episode": job.episode,
                "seed": job.seed,
                **{k: _json_number(v) for k, v in metrics.items()},
            }
        )
    env.close()
    result: dict[str, Any] = {"key": job.key, "rows": rows}
    if film is not None:
        result.update(film.media)
    return result


class _Recording:
    """The video and trace of one episode of :func:`run_job`, written in a temporary folder;
    on leaving the ``with`` block without an error :attr:`media` holds their bytes."""

    def __init__(self, env: Any, job: Job, owners: Sequence[AgentSpec]) -> None:
        from socialrow.report.trace import TraceRecorder
        from socialrow.report.video import EpisodeVideo

        self._dir = tempfile.TemporaryDirectory(prefix="socialrow-record-")
        labels = {name: spec.label for name, spec in zip(env.possible_agents, owners, strict=True)}
        stem = Path(self._dir.name) / media_stem(job)
        self.video = EpisodeVideo(env, stem, labels)
        meta = {
            "world": job.world,
            "density": density_name(job.density),
            "episode": job.episode,
            "seed": job.seed,
            "agents": labels,
            "env": dict(job.env_options),
        }
        self.trace = TraceRecorder(env, meta=meta)
        self._trace_path = stem.with_suffix(".npz")
        self.media: dict[str, Any] = {}

    def observe(self, env: Any, infos: dict[str, dict[str, Any]]) -> None:
        self.video.observe(env, infos)
        self.trace.observe(env, infos)

    def __enter__(self) -> _Recording:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is None:
                video = self.video.close()
                self.trace.trace().save(self._trace_path)
                self.media = {
                    "video": {"suffix": video.suffix, "data": video.read_bytes()},
                    "trace": self._trace_path.read_bytes(),
                }
            else:
                self.video.abort()
        finally:
            self._dir.cleanup()


def save_media(out_dir: Path, job: Job, result: dict[str, Any]) -> None:
    """Write the video and trace that :func:`run_job` filmed (popped from ``result``) to
    ``out_dir/videos/<stem>.mp4`` (or ``.gif``) and ``out_dir/traces/<stem>.npz``
    (:func:`media_stem`), each all at once (temporary file, fsync, rename)."""
    video = result.pop("video", None)
    trace = result.pop("trace", None)
    stem = media_stem(job)
    if video is not None:
        atomic_write_bytes(out_dir / VIDEOS_DIR / f"{stem}{video['suffix']}", video["data"])
    if trace is not None:
        atomic_write_bytes(out_dir / TRACES_DIR / f"{stem}.npz", trace)


def _json_number(value: Any) -> Any:
    """Infinite / NaN floats become None (JSON has no infinity); others pass."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return value.item()
    return value


JOURNAL_OPTIONS: dict[str, str] = {
    "seed": "--seed",
    "densities": "--density",
    "each": "--each",
    "env.duration_s": "--duration",
    "env.engine": "--engine",
    "env.lanes_count": "--lanes",
    "env.lane_width_m": "--lane-width",
    "env.scenario": "--scenario",
}
"""How each entry of the journal header is spelt on the command line (for refusals)."""


def journal(plan: EvaluationPlan, path: Path) -> Journal:
    """The journal of ``plan`` at ``path``: its header holds everything that determines every
    episode except the agents (checked per episode, by fingerprint) and ``--episodes``."""
    run = {
        "seed": plan.seed,
        "densities": [density_name(d) for d in plan.densities],
        "each": plan.each,
        "env": dict(sorted(plan.env_options.items())),
    }
    return Journal(path, kind="evaluate", run=run, options=JOURNAL_OPTIONS)


def _journal_message(exc: JournalError) -> str:
    """A journal's refusal, where a header without a scenario (``highway``, the default, is
    left out of it) is said as ``--scenario highway``."""
    message = str(exc).replace("--scenario <absent>", "--scenario highway")
    return re.sub(r"(--scenario \S+ there, )<absent>( now)", r"\1highway\2", message)


def read_finished(path: Path, plan: EvaluationPlan) -> dict[str, dict[str, Any]]:
    """Episodes already in the journal at ``path`` (see :class:`socialrow.journal.Journal`).

    Raises:
        EvaluationError: the journal belongs to another run or has a bad line.
    """
    try:
        return journal(plan, path).open()
    except JournalError as exc:
        raise EvaluationError(_journal_message(exc)) from None


def evaluate(
    plan: EvaluationPlan,
    out_dir: Path | None = None,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    backend: str = "local",
    address: str | None = None,
    record: int = 0,
) -> list[dict[str, Any]]:
    """Run (or resume) an evaluation and return every per-vehicle row, in job order.

    Args:
        plan: what to evaluate.
        out_dir: where ``episodes.jsonl`` and the summaries go (None: nothing written).
        workers: processes running jobs (``local``), or the CPUs of the Ray instance started
            for the run (``ray`` without ``address``); the results do not depend on it.
        progress: called with (finished jobs, all jobs) as jobs finish.
        backend: ``local`` (processes on this machine) or ``ray`` (one Ray task per episode,
            see :func:`run_on_ray`); the results do not depend on it.
        address: the Ray cluster to connect to (``auto``, ``ray://host:port``); None starts a
            local Ray with ``workers`` CPUs. Only with ``backend="ray"``.
        record: film the first ``record`` episodes of every world and density: a video
            ``out_dir/videos/<world>_<density>_ep<episode>.mp4`` (``.gif`` without
            ``imageio-ffmpeg``; :mod:`socialrow.report.video`) and a trace
            ``out_dir/traces/<same>.npz`` (:mod:`socialrow.report.trace`), each written
            before the episode's journal line. Needs ``out_dir``. Recording changes no
            metric and is not part of the journal: a resume with another ``record`` is not
            refused, and it films no finished episode (one journalled without a video stays
            without) and no episode whose video exists already.

    Raises:
        EvaluationError: bad input, a journal of another run, or ``backend="ray"`` without Ray.
    """
    if workers < 1:
        raise EvaluationError(f"--workers must be at least 1, got {workers}")
    if backend not in BACKENDS:
        raise EvaluationError(f"--backend {backend!r} is unknown; use one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise EvaluationError("--address needs --backend ray")
    if address is not None:
        check_ray_address(address)
    if record < 0:
        raise EvaluationError(f"--record must be at least 0, got {record}")
    if record > 0 and out_dir is None:
        raise EvaluationError(f"--record {record}: needs --out (where the videos go)")
    ray = import_ray() if backend == "ray" else None
    jobs = plan.jobs()
    from socialrow.agents import load

    loaded = {a.label: load(a.spec) for a in plan.agents}
    scenario = str(plan.env_options.get("scenario", "highway"))
    for label, agent in loaded.items():
        trained = getattr(agent, "trained_scenario", None)  # learned agents know their road
        if isinstance(trained, str):
            try:
                check_scenario(trained, scenario)
            except ValueError as exc:
                raise EvaluationError(f"--agent {label}: {exc}") from None
    fingerprints = {label: agent_fingerprint(agent) for label, agent in loaded.items()}
    drivers = {
        job.key: {
            s.label: {"fingerprint": fingerprints[s.label], "count": s.count} for s in job.specs
        }
        for job in jobs
    }
    by_key = {job.key: job for job in jobs}
    book: Journal | None = None
    finished: dict[str, dict[str, Any]] = {}
    if out_dir is not None:
        book = journal(plan, out_dir / EPISODES_FILE)
        try:
            finished = book.open()
        except JournalError as exc:
            raise EvaluationError(_journal_message(exc)) from None
    for job in jobs:
        if job.key in finished:
            _check_drivers(book, job, finished[job.key].get("agents"), drivers[job.key])
    todo = [job for job in jobs if job.key not in finished]
    filmed = frozenset(
        job.key
        for job in todo
        if job.episode < record and out_dir is not None and recorded_video(out_dir, job) is None
    )
    if progress is not None:
        progress(len(jobs) - len(todo), len(jobs))
    wanted = {job.key for job in jobs}

    def keep(result: dict[str, Any]) -> None:
        key = result.pop("key")
        if key in finished:  # a retried task's second result: the first one counts
            return
        if out_dir is not None:  # before the journal line: a journalled episode has its video
            save_media(out_dir, by_key[key], result)
        result = {**result, "agents": drivers[key], "seed": by_key[key].seed}
        if book is not None:
            book.append(key, result)
        finished[key] = result
        if progress is not None:
            progress(len(finished.keys() & wanted), len(jobs))

    if ray is not None:
        run_on_ray(ray, todo, keep, workers=workers, address=address, filmed=filmed)
    elif workers == 1 or len(todo) <= 1:
        for job in todo:
            keep(run_job(job, job.key in filmed))
    else:
        run_local(todo, keep, workers, filmed=filmed)
    rows = [row for job in jobs for row in finished[job.key]["rows"]]
    if out_dir is not None:
        write_summaries(rows, out_dir, plan)
    return rows


def run_local(
    todo: Sequence[Job],
    record: Callable[[dict[str, Any]], None],
    workers: int,
    filmed: Collection[str] = frozenset(),
) -> None:
    """Run ``todo`` on ``workers`` local workers: this process and ``workers − 1`` others.

    The others are forked from this process where the platform forks (Linux), so they start
    with socialrow already imported instead of importing it again (~5 s a process when
    spawned); they are forked before this process starts its own worker thread. This process
    (in that thread) works on jobs too, so a spawned pool's start-up is not idle time either.
    Every worker holds one job at a time, handed out as each finishes, so none sits on a
    backlog at the end. ``record`` is called in this thread as results come, in completion
    order (the results do not depend on it: every job seeds all it uses). The jobs whose key
    is in ``filmed`` are run with ``record=True`` (:func:`run_job`).
    """
    pending = collections.deque(todo)
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    context = multiprocessing.get_context(method)
    with (
        concurrent.futures.ThreadPoolExecutor(1) as here,
        concurrent.futures.ProcessPoolExecutor(workers - 1, mp_context=context) as pool,
    ):
        owners: dict[concurrent.futures.Future[dict[str, Any]], concurrent.futures.Executor] = {}

        def feed(executor: concurrent.futures.Executor, slots: int) -> None:
            busy = sum(1 for owner in owners.values() if owner is executor)
            for _ in range(slots - busy):
                if not pending:
                    return
                job = pending.popleft()
                owners[executor.submit(run_job, job, job.key in filmed)] = executor

        feed(pool, workers - 1)  # first: the pool's processes fork before the thread starts
        feed(here, 1)
        while owners:
            done, _ = concurrent.futures.wait(
                owners, return_when=concurrent.futures.FIRST_COMPLETED
            )
            for future in done:
                owners.pop(future)
                record(future.result())
            feed(here, 1)
            feed(pool, workers - 1)


BACKENDS: tuple[str, ...] = ("local", "ray")
"""Where ``evaluate`` runs its jobs: processes on this machine, or Ray tasks."""

RAY_MISSING = "--backend ray needs Ray: pip install 'socialrow[ray]'"
"""The one line said when ``--backend ray`` is asked for and Ray is not installed."""

RAY_TASK_RETRIES = 3
"""Times Ray runs a job again whose worker process died (killed, out of memory, node lost)."""


RAY_IN_FLIGHT = 1000
"""Most episodes submitted to Ray and not yet recorded; more are submitted as they finish."""

RAY_CONNECT_TIMEOUT_S = 10.0
"""How long ``--address HOST:PORT`` may take to accept a connection before it is refused [s]."""


def import_ray() -> Any:
    """The ``ray`` module.

    Raises:
        EvaluationError: Ray is not installed (one line saying how to install it).
    """
    try:
        import ray
    except ImportError:
        raise EvaluationError(RAY_MISSING) from None
    return ray


def check_ray_address(address: str) -> str:
    """A Ray cluster address: ``auto``, ``ray://HOST:PORT`` (Ray Client) or ``HOST:PORT``.

    Raises:
        EvaluationError: anything else (one line).
    """
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if address != "auto" and not (sep and host and port.isdigit() and 0 < int(port) < 65536):
        raise EvaluationError(
            f"--address {address!r}: use auto (the cluster of 'ray start' on this machine), "
            "ray://HOST:PORT or HOST:PORT"
        )
    return address


def connect_ray(ray: Any, address: str | None = None, num_cpus: int = 1) -> bool:
    """Connect this process to Ray unless it is connected already.

    Args:
        ray: the ``ray`` module (:func:`import_ray`).
        address: the cluster (``auto``, ``ray://host:port``, ``host:port``); None starts a
            local Ray instance with ``num_cpus`` CPUs (and no dashboard).
        num_cpus: CPUs of a local instance.

    Returns:
        Whether this call connected (then the caller shuts Ray down when done); False when
        this process was connected already, to whatever cluster.

    Raises:
        EvaluationError: Ray could not be started or reached (one line).
    """
    if ray.is_initialized():
        return False
    if address is not None and address != "auto":
        host, _, port = address.removeprefix("ray://").rpartition(":")
        try:  # Ray itself retries an address where nothing listens for minutes
            socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise EvaluationError(
                f"--address {address}: nothing answers at {host}:{port} ({reason}); "
                "start the cluster first (ray start --head)"
            ) from None
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
        where = "start a local Ray" if address is None else f"connect to Ray at {address}"
        raise EvaluationError(
            f"--backend ray: cannot {where}: {' '.join(str(exc).split())}"
        ) from None
    return True


def run_on_ray(
    ray: Any,
    jobs: Sequence[Job],
    record: Callable[[dict[str, Any]], None],
    workers: int = 1,
    address: str | None = None,
    filmed: Collection[str] = frozenset(),
) -> None:
    """Run every job as a Ray task of :func:`run_job` and ``record`` each result as it arrives.

    A task whose worker process dies is run again (up to :data:`RAY_TASK_RETRIES` times) by
    Ray; an exception raised by the job itself is not retried but raised here. Ray returns one
    result per task however often it ran, and ``record`` keeps only the first result of a key,
    so no episode is lost or counted twice. Results arrive in any order; the journal's records
    and the summaries do not depend on it. At most :data:`RAY_IN_FLIGHT` tasks are submitted
    at a time, more as results come in.

    Args:
        ray: the ``ray`` module (:func:`import_ray`).
        jobs: the jobs to run.
        record: called in this process with each job's :func:`run_job` result.
        workers: CPUs of the local Ray instance started when Ray is not connected yet and
            ``address`` is None.
        address: the cluster to connect to (``auto``, ``ray://host:port``) when Ray is not
            connected yet. A Ray that this process already connected is used as it is.
        filmed: keys of the jobs to run with ``record=True``: their video and trace come back
            in the result (bytes), so ``record`` writes them here whichever node ran the task.
    """
    if not jobs:
        return
    started = connect_ray(ray, address, num_cpus=workers)
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES, retry_exceptions=False)(run_job)
        lost = (
            ray.exceptions.WorkerCrashedError,
            ray.exceptions.NodeDiedError,
            ray.exceptions.OutOfMemoryError,
        )
        waiting = iter(jobs)
        pending: dict[Any, str] = {}
        try:
            while True:
                for job in itertools.islice(waiting, RAY_IN_FLIGHT - len(pending)):
                    pending[task.remote(job, job.key in filmed)] = job.key
                if not pending:
                    break
                done, rest = ray.wait(list(pending), num_returns=1)  # block for one
                if rest:  # and take every other one that is ready too
                    done += ray.wait(rest, num_returns=len(rest), timeout=0)[0]
                for ref in done:
                    key = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except lost as exc:
                        raise EvaluationError(
                            f"episode {key}: its Ray worker was lost "
                            f"{RAY_TASK_RETRIES + 1} times ({type(exc).__name__}); the finished "
                            "episodes are kept: rerun to resume"
                        ) from None
                    record(result)
        finally:
            for ref in pending:  # a failed run leaves no tasks behind on a shared cluster
                ray.cancel(ref)
    finally:
        if started:  # shut down only what this call started
            ray.shutdown()


def _check_drivers(
    book: Journal | None, job: Job, recorded: Any, expected: dict[str, dict[str, Any]]
) -> None:
    """Refuse a journalled episode whose agents differ from the ones loaded now."""
    if recorded == expected:
        return
    where = book.path if book is not None else EPISODES_FILE
    if not isinstance(recorded, dict):
        raise EvaluationError(
            f"{where}: episode {job.key} has no agent fingerprints; use another --out"
        )
    changed = sorted(set(recorded) ^ set(expected))
    if changed:
        raise EvaluationError(
            f"{where}: episode {job.key} was driven by --agent "
            f"{', '.join(sorted(recorded))}, not {', '.join(sorted(expected))}; "
            "use the same --agent list or another --out"
        )
    for label, now in expected.items():
        then = recorded[label]
        if not isinstance(then, dict) or then.get("count") != now["count"]:
            count = then.get("count") if isinstance(then, dict) else None
            raise EvaluationError(
                f"{where}: episode {job.key} had --agent {label}={count}, not "
                f"{label}={now['count']}; use the same counts or another --out"
            )
        if then.get("fingerprint") != now["fingerprint"]:
            raise EvaluationError(
                f"{where}: episode {job.key} was driven by a different --agent {label} than the "
                "one loaded now (retrained or changed since); use another --out"
            )


def summary_rows(
    rows: Sequence[dict[str, Any]], plan: EvaluationPlan | None = None
) -> list[dict[str, Any]]:
    """Mean and 95 % CI half-width of :data:`SUMMARY_METRICS` per (density, agent), and the
    group's :data:`RATE_COLUMNS` (:func:`episode_rates`).

    Groups come density by density in the order the plan gives them (else first seen in
    ``rows``), and within a density agent by agent in the plan's order.
    """
    clean = [
        {k: (float("nan") if v is None and k in SUMMARY_METRICS else v) for k, v in row.items()}
        for row in rows
    ]
    summary = summarize(clean, group_by=("agent", "density"), metrics=list(SUMMARY_METRICS))
    members: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
    for row in rows:
        members.setdefault((row["agent"], row["density"]), []).append(row)
    for group in summary:
        group.update(episode_rates(members[(group["agent"], group["density"])]))
    densities = list(dict.fromkeys(str(row["density"]) for row in rows))
    agents = list(dict.fromkeys(str(row["agent"]) for row in rows))
    if plan is not None:
        densities = [density_name(d) for d in plan.densities]
        agents = [a.label for a in plan.agents]
    order = {(d, a): k for k, (d, a) in enumerate((d, a) for d in densities for a in agents)}
    return sorted(
        summary, key=lambda g: order.get((str(g["density"]), str(g["agent"])), len(order))
    )


def format_number(value: Any, digits: int = 3) -> str:
    """A number with ``digits`` decimals; an en dash for missing or non-finite values."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{digits}f}"


def markdown_table(summary: Iterable[dict[str, Any]]) -> str:
    """The summary as a Markdown table shaped like the paper's Table IV/V (mean ± CI95)."""
    summary = list(summary)
    columns = table_columns(summary)
    header = ["Density", "Agent", *[title for _, title in columns], "n"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [str(row["density"]), str(row["agent"])]
        for metric, _ in columns:
            cells.append(
                f"{format_number(row[f'{metric}_mean'])} ± {format_number(row[f'{metric}_ci95'])}"
            )
        cells.append(str(row.get("n", "")))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_summaries(
    rows: Sequence[dict[str, Any]], out_dir: Path, plan: EvaluationPlan | None = None
) -> list[dict[str, Any]]:
    """Write ``summary.csv``, ``summary.json`` and ``summary.md`` atomically; return the summary."""
    summary = summary_rows(rows, plan)
    buffer = io.StringIO()
    if summary:
        writer = csv.DictWriter(buffer, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    atomic_write_text(out_dir / "summary.csv", buffer.getvalue())
    atomic_write_text(
        out_dir / "summary.json",
        json.dumps([{k: _json_number(v) for k, v in r.items()} for r in summary], indent=2) + "\n",
    )
    atomic_write_text(out_dir / "summary.md", markdown_table(summary))
    return summary
