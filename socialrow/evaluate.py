"""The evaluation harness behind ``socialrow evaluate``.

An evaluation is a set of *jobs*: one episode of one world at one density. By default every
agent spec shares one road (``--agent idm --agent aggressive=3`` puts four controlled vehicles on
it); with ``each=True`` every spec drives in its own world, on the same traffic seeds, which is
the paper's protocol (one ego among NPC traffic) and compares models on identical traffic.

Each job's seed comes from ``(seed, density index, episode)`` only, so results are identical
whatever the number of worker processes and whichever specs are compared. Finished jobs are
appended to ``episodes.jsonl`` (one JSON line each, flushed and fsynced) with a fingerprint of
every agent that drove in them (:func:`agent_fingerprint`: its class, settings and network
weights); a rerun with the same output directory skips them, and refuses to mix in episodes
driven by agents that have since changed (a retrained checkpoint under the same name).
Summaries (mean and Student-t 95 % confidence half-width per agent type and density) go to
``summary.csv``, ``summary.json`` and ``summary.md``.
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
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from socialrow.envs.densities import density_label, parse_density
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
        """Parse ``NAME``, ``NAME=COUNT``, ``module:Class=COUNT`` or ``path.pt=COUNT``."""
        spec, sep, count_text = text.strip().rpartition("=")
        if not sep:
            spec, count_text = text.strip(), "1"
        if not spec:
            raise EvaluationError(f"--agent {text!r}: missing agent name")
        try:
            count = int(count_text)
        except ValueError:
            raise EvaluationError(
                f"--agent {text!r}: count {count_text!r} is not an integer"
            ) from None
        if count < 1:
            raise EvaluationError(f"--agent {text!r}: count must be at least 1")
        return cls(spec=spec, count=count)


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
        """Identifies the job in ``episodes.jsonl`` (for resuming)."""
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
        raise EvaluationError("--density is empty")
    try:
        return tuple(parse_density(p) for p in parts)
    except ValueError as exc:
        raise EvaluationError(f"--density: {exc}") from None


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


def read_finished(path: Path) -> dict[str, dict[str, Any]]:
    """Records already in ``episodes.jsonl``; a torn last line (a killed run) is ignored."""
    done: dict[str, dict[str, Any]] = {}
    if not path.exists():
        return done
    with path.open(encoding="utf-8") as fh:
        for line_no, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                done[record["key"]] = record
            except (json.JSONDecodeError, KeyError, TypeError):
                if fh.readline():  # only the final line may be torn
                    raise EvaluationError(f"{path}:{line_no}: not an episode record") from None
    return done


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
    episodes_path = out_dir / EPISODES_FILE if out_dir is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    finished = read_finished(episodes_path) if episodes_path is not None else {}
    from socialrow.agents import load

    fingerprints = {a.label: agent_fingerprint(load(a.spec)) for a in plan.agents}
    drivers = {job.key: {s.label: fingerprints[s.label] for s in job.specs} for job in jobs}
    by_key = {job.key: job for job in jobs}
    for job in jobs:
        recorded = finished.get(job.key, {}).get("agents", {}) if job.key in finished else None
        if recorded is not None and finished[job.key].get("env") != dict(job.env_options):
            raise EvaluationError(
                f"{episodes_path}: episode {job.key} was run with env options "
                f"{finished[job.key].get('env')}, not {dict(job.env_options)}; use another --out"
            )
        if recorded is not None and recorded != drivers[job.key]:
            changed = sorted(k for k, v in drivers[job.key].items() if recorded.get(k) != v)
            raise EvaluationError(
                f"{episodes_path}: episode {job.key} was driven by a different "
                f"{', '.join(changed)} than the one loaded now (retrained, or recorded before "
                "fingerprints); use another --out or delete the file"
            )
    todo = [job for job in jobs if job.key not in finished]
    if progress is not None:
        progress(len(jobs) - len(todo), len(jobs))

    def record(result: dict[str, Any]) -> None:
        job = by_key[result["key"]]
        result = {**result, "agents": drivers[job.key], "env": dict(job.env_options)}
        finished[result["key"]] = result
        if episodes_path is not None:
            with episodes_path.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(result) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
        if progress is not None:
            progress(len(finished.keys() & {j.key for j in jobs}), len(jobs))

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
        write_summaries(rows, out_dir)
    return rows


def summary_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean and 95 % CI half-width of :data:`SUMMARY_METRICS` per (agent, density)."""
    clean = [
        {k: (float("nan") if v is None and k in SUMMARY_METRICS else v) for k, v in row.items()}
        for row in rows
    ]
    return summarize(clean, group_by=("agent", "density"), metrics=list(SUMMARY_METRICS))


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
    os.replace(tmp, path)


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


def write_summaries(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[dict[str, Any]]:
    """Write ``summary.csv``, ``summary.json`` and ``summary.md`` atomically; return the summary."""
    summary = summary_rows(rows)
    buffer = io.StringIO()
    if summary:
        writer = csv.DictWriter(buffer, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    _atomic_write(out_dir / "summary.csv", buffer.getvalue())
    _atomic_write(
        out_dir / "summary.json",
        json.dumps([{k: _json_number(v) for k, v in r.items()} for r in summary], indent=2) + "\n",
    )
    _atomic_write(out_dir / "summary.md", markdown_table(summary))
    return summary
