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
Summaries (mean and Student-t 95 % confidence half-width per agent type and density, densities
and agents in the order given) go to ``summary.csv``, ``summary.json`` and ``summary.md``.
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import hashlib
import io
import json
import math
import multiprocessing
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from socialrow.envs.densities import density_label, parse_density
from socialrow.journal import Journal, JournalError, atomic_write_text
from socialrow.metrics.summary import summarize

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
)
"""Metrics summarised per agent type and density (the paper's Table IV columns first)."""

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

EPISODES_FILE = "episodes.jsonl"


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
    density_veh_km: float
    density_index: int
    episode: int
    seed: int
    env_options: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> str:
        """Identifies the job within its journal (whose header holds seed, densities and env
        options): ``world|density|episode``."""
        return f"{self.world}|{density_label(self.density_veh_km)}|{self.episode}"


@dataclass(frozen=True)
class EvaluationPlan:
    """What to evaluate: agents, densities, episodes, seed, layout."""

    agents: tuple[AgentSpec, ...]
    densities: tuple[float, ...] = (100.0,)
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
            EvaluationError: naming ``--density`` (with the value) where the density is at fault.
        """
        from socialrow.envs import ENGINES, EnvConfig

        options = dict(self.env_options)
        engine = options.pop("engine", ENGINES[0])
        if engine not in ENGINES:
            raise EvaluationError(
                f"--engine {engine!r} is unknown; use one of {', '.join(ENGINES)}"
            )
        counts = [a.count for a in self.agents]
        worlds = counts if self.each else [sum(counts)]
        for density in self.densities:
            for n_agents in dict.fromkeys(worlds):
                try:
                    EnvConfig.build(density_veh_km=density, n_agents=n_agents, **options)
                except (TypeError, ValueError) as exc:
                    message = " ".join(str(exc).split())
                    if "n_agents" in message:
                        message += f" (--agent puts {n_agents} in one world)"
                    if "density" in message:
                        message = f"--density {density_label(density)}: {message}"
                    raise EvaluationError(message) from None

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


def parse_densities(text: str) -> tuple[float, ...]:
    """``low,medium,high`` or numbers → vehicles per km."""
    parts = [p for p in (s.strip() for s in text.split(",")) if p]
    if not parts:
        raise EvaluationError(
            f"--density {text!r}: give low, medium, high or a number of vehicles per km"
        )
    densities = []
    for part in parts:
        try:
            densities.append(parse_density(part))
        except ValueError as exc:
            raise EvaluationError(f"--density {part}: {exc}") from None
    return tuple(densities)


def agent_fingerprint(agent: object) -> str:
    """A short hash of what makes an agent act as it does, taken right after loading.

    Covers the agent's class, its plain and dataclass attributes (settings) and the
    ``state_dict`` of every module attribute (network weights), so a retrained checkpoint
    under the same name gets a new fingerprint.
    """
    digest = hashlib.sha256(f"{type(agent).__module__}:{type(agent).__qualname__}".encode())
    for name, value in sorted(vars(agent).items()):
        state_dict = getattr(value, "state_dict", None)
        if callable(state_dict) and type(value).__module__.startswith("torch"):
            digest.update(name.encode())
            for key, tensor in state_dict().items():
                digest.update(key.encode())
                digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        elif dataclasses.is_dataclass(value) or isinstance(
            value, (bool, int, float, str, tuple, type(None))
        ):
            digest.update(f"{name}={value!r}".encode())
    return digest.hexdigest()[:16]


def run_job(job: Job) -> dict[str, Any]:
    """Run one episode and return its record: one row of metrics per controlled vehicle."""
    from socialrow.agents import load
    from socialrow.envs import parallel_env

    n_agents = sum(s.count for s in job.specs)
    env = parallel_env(density=job.density_veh_km, n_agents=n_agents, **dict(job.env_options))
    owners: list[AgentSpec] = [spec for spec in job.specs for _ in range(spec.count)]
    agents = {}
    for k, (name, spec) in enumerate(zip(env.possible_agents, owners, strict=True)):
        agent = load(spec.spec)
        agent.reset(seed=int(np.random.SeedSequence([job.seed, k]).generate_state(1)[0]))
        agents[name] = agent
    observations, infos = env.reset(seed=job.seed)
    while env.agents:
        actions = {a: agents[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
    rows = []
    for name, spec in zip(env.possible_agents, owners, strict=True):
        metrics = env.episode_metrics[name].as_dict()
        rows.append(
            {
                "agent": spec.label,
                "vehicle": name,
                "world": job.world,
                "density": density_label(job.density_veh_km),
                "density_veh_km": job.density_veh_km,
                "episode": job.episode,
                "seed": job.seed,
                **{k: _json_number(v) for k, v in metrics.items()},
            }
        )
    env.close()
    return {"key": job.key, "rows": rows}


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
        "densities": [density_label(d) for d in plan.densities],
        "each": plan.each,
        "env": dict(sorted(plan.env_options.items())),
    }
    return Journal(path, kind="evaluate", run=run, options=JOURNAL_OPTIONS)


def read_finished(path: Path, plan: EvaluationPlan) -> dict[str, dict[str, Any]]:
    """Episodes already in the journal at ``path`` (see :class:`socialrow.journal.Journal`).

    Raises:
        EvaluationError: the journal belongs to another run or has a bad line.
    """
    try:
        return journal(plan, path).open()
    except JournalError as exc:
        raise EvaluationError(str(exc)) from None


def evaluate(
    plan: EvaluationPlan,
    out_dir: Path | None = None,
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) an evaluation and return every per-vehicle row, in job order.

    Args:
        plan: what to evaluate.
        out_dir: where ``episodes.jsonl`` and the summaries go (None: nothing written).
        workers: processes running jobs; the results do not depend on it.
        progress: called with (finished jobs, all jobs) as jobs finish.
    """
    if workers < 1:
        raise EvaluationError(f"--workers must be at least 1, got {workers}")
    jobs = plan.jobs()
    from socialrow.agents import load

    loaded = {a.label: load(a.spec) for a in plan.agents}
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
            raise EvaluationError(str(exc)) from None
    for job in jobs:
        if job.key in finished:
            _check_drivers(book, job, finished[job.key].get("agents"), drivers[job.key])
    todo = [job for job in jobs if job.key not in finished]
    if progress is not None:
        progress(len(jobs) - len(todo), len(jobs))
    wanted = {job.key for job in jobs}

    def record(result: dict[str, Any]) -> None:
        key = result.pop("key")
        result = {**result, "agents": drivers[key], "seed": by_key[key].seed}
        if book is not None:
            book.append(key, result)
        finished[key] = result
        if progress is not None:
            progress(len(finished.keys() & wanted), len(jobs))

    if workers == 1 or len(todo) <= 1:
        for job in todo:
            record(run_job(job))
    else:
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
            for future in concurrent.futures.as_completed([pool.submit(run_job, j) for j in todo]):
                record(future.result())
    rows = [row for job in jobs for row in finished[job.key]["rows"]]
    if out_dir is not None:
        write_summaries(rows, out_dir, plan)
    return rows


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
    """Mean and 95 % CI half-width of :data:`SUMMARY_METRICS` per (density, agent).

    Groups come density by density in the order the plan gives them (else first seen in
    ``rows``), and within a density agent by agent in the plan's order.
    """
    clean = [
        {k: (float("nan") if v is None and k in SUMMARY_METRICS else v) for k, v in row.items()}
        for row in rows
    ]
    summary = summarize(clean, group_by=("agent", "density"), metrics=list(SUMMARY_METRICS))
    densities = list(dict.fromkeys(str(row["density"]) for row in rows))
    agents = list(dict.fromkeys(str(row["agent"]) for row in rows))
    if plan is not None:
        densities = [density_label(d) for d in plan.densities]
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
    header = ["Density", "Agent", *[title for _, title in TABLE_COLUMNS], "n"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [str(row["density"]), str(row["agent"])]
        for metric, _ in TABLE_COLUMNS:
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
