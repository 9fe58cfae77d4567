"""Episodes per second of ``socialrow evaluate`` with 1 and 2 local workers and with Ray.

One plan (``idm`` and ``aggressive`` sharing a road at 100 veh/km, seed 0) runs on the local
backend with 1 worker (in-process) and with 2 worker processes, and on the Ray backend with a
local Ray instance of 2 CPUs (:func:`socialrow.evaluate.evaluate`, ``backend="ray"``). Every run
writes its own journal and summaries, which must be byte-identical across the three
(``identical``; the exit status is 1 otherwise).

The wall time of a call includes starting its workers (two spawned processes importing
socialrow, for local-2). The progress callback times every finished episode, so the **steady**
rate is read between the ``w``-th and the last result (``w`` = the workers), after start-up.
This process first runs one untimed episode (imports, compiled kernels). Ray's own start-up
(``ray.init``) and a warm-up evaluation that lets its two workers import socialrow are timed
apart (``ray_start_s``, ``ray_warmup_s``): a Ray instance or cluster is started once for many
evaluations. Reported:

* ``episodes_per_s``: episodes / wall of the call (what one ``socialrow evaluate`` sees);
  ``steady_episodes_per_s``: after start-up; ``startup_s``: the part of the wall that the
  steady rate does not explain (worker start-up, pool and task overheads, the last straggler);
* ``speedup``: local-2 / local-1 steady rate, ``efficiency`` = speedup / 2 (1.0 is perfect; the
  target is ≥ 1.8x on 2 free cores); ``speedup_call``: local-1 / local-2 wall of the calls;
* ``ray_overhead_s_per_episode``: (ray-2 wall − local-2 wall) / episodes, and
  ``ray_steady_overhead_s_per_episode``: the difference of their steady times per episode;
* the 1-minute load average before and after: on a machine shared with other jobs, wall time
  says as much about them as about socialrow.

With ``--repeats R`` the three runs go round R times in turn; each figure is its best round.

Usage::

    python bench/evaluate_scale.py                  # 24 episodes of 40 s
    python bench/evaluate_scale.py --quick          # 8 episodes of 20 s: a smoke run
    python bench/evaluate_scale.py --json bench/results/evaluate_scale.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from socialrow.evaluate import AgentSpec, EvaluationPlan, evaluate

SUMMARIES: tuple[str, ...] = ("summary.csv", "summary.json", "summary.md")
RUNS: tuple[tuple[str, str, int], ...] = (
    ("local-1", "local", 1),
    ("local-2", "local", 2),
    ("ray-2", "ray", 2),
)
"""(name, backend, workers) of the three runs."""


@dataclass
class Result:
    """One benchmark: the plan, each run's times and the derived figures."""

    episodes: int
    duration_s: float
    wall_s: dict[str, float]
    """Wall time of each run's ``evaluate`` call [s] (best round)."""
    episodes_per_s: dict[str, float]
    """episodes / wall."""
    steady_episodes_per_s: dict[str, float]
    """Rate between the w-th and the last finished episode (best round)."""
    startup_s: dict[str, float]
    """wall − episodes / steady rate [s]."""
    speedup: float
    """local-2 / local-1 steady rate."""
    efficiency: float
    """speedup / 2."""
    speedup_call: float
    """local-1 / local-2 wall."""
    ray_overhead_s_per_episode: float
    """(ray-2 wall − local-2 wall) / episodes [s]."""
    ray_steady_overhead_s_per_episode: float
    """ray-2 − local-2 steady time per episode [s]."""
    ray_start_s: float
    """``ray.init(num_cpus=2)`` [s]."""
    ray_warmup_s: float
    """The warm-up evaluation (2 episodes) that starts Ray's workers [s]."""
    identical: bool
    """Byte-identical summaries across the backends."""
    load_before: float
    load_after: float
    cpus: int
    machine: str
    versions: dict[str, str]


def _plan(episodes: int, duration_s: float, seed: int = 0) -> EvaluationPlan:
    return EvaluationPlan(
        agents=(AgentSpec("idm"), AgentSpec("aggressive")),
        densities=(100.0,),
        episodes=episodes,
        seed=seed,
        env_options={"duration_s": duration_s},
    )


def timed(plan: EvaluationPlan, out: Path, workers: int, backend: str) -> tuple[float, float]:
    """One ``evaluate`` call: its wall time [s] and its steady rate [episodes/s]."""
    finished: dict[int, float] = {}

    def progress(done: int, total: int) -> None:
        finished.setdefault(done, time.perf_counter())

    start = time.perf_counter()
    evaluate(plan, out, workers=workers, backend=backend, progress=progress)
    wall = time.perf_counter() - start
    first = min(workers, plan.episodes - 1)
    last = plan.episodes
    span = finished[last] - finished.get(first, start)
    return wall, (last - first) / span if span > 0 else math.nan


def bench(episodes: int, duration_s: float, repeats: int) -> Result:
    """Run the plan on every backend ``repeats`` times in turn; see the module docstring."""
    import ray

    plan = _plan(episodes, duration_s)
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray_start_s = time.perf_counter() - start
    wall = {name: math.inf for name, _, _ in RUNS}
    steady = {name: 0.0 for name, _, _ in RUNS}
    summaries: dict[str, list[bytes]] = {}
    root = Path(tempfile.mkdtemp(prefix="evaluate_scale."))
    try:
        # this process imports the env and compiles its kernels once, before any timing
        evaluate(_plan(1, duration_s, seed=1), root / "warmup-local", workers=1)
        start = time.perf_counter()
        evaluate(_plan(2, duration_s, seed=1), root / "warmup-ray", workers=2, backend="ray")
        ray_warmup_s = time.perf_counter() - start
        for _ in range(repeats):
            for name, backend, workers in RUNS:
                out = root / name
                shutil.rmtree(out, ignore_errors=True)
                elapsed, rate = timed(plan, out, workers, backend)
                wall[name] = min(wall[name], elapsed)
                steady[name] = max(steady[name], rate)
                summaries[name] = [(out / f).read_bytes() for f in SUMMARIES]
    finally:
        ray.shutdown()
        shutil.rmtree(root, ignore_errors=True)
    speedup = steady["local-2"] / steady["local-1"]
    return Result(
        episodes=episodes,
        duration_s=duration_s,
        wall_s={k: round(v, 3) for k, v in wall.items()},
        episodes_per_s={k: round(episodes / v, 3) for k, v in wall.items()},
        steady_episodes_per_s={k: round(v, 3) for k, v in steady.items()},
        startup_s={k: round(wall[k] - episodes / v, 3) for k, v in steady.items()},
        speedup=round(speedup, 3),
        efficiency=round(speedup / 2, 3),
        speedup_call=round(wall["local-1"] / wall["local-2"], 3),
        ray_overhead_s_per_episode=round((wall["ray-2"] - wall["local-2"]) / episodes, 3),
        ray_steady_overhead_s_per_episode=round(1 / steady["ray-2"] - 1 / steady["local-2"], 3),
        ray_start_s=round(ray_start_s, 3),
        ray_warmup_s=round(ray_warmup_s, 3),
        identical=all(s == summaries["local-1"] for s in summaries.values()),
        load_before=load_before,
        load_after=os.getloadavg()[0],
        cpus=os.cpu_count() or 1,
        machine=f"{platform.machine()} {platform.processor() or platform.system()}",
        versions={p: version(p) for p in ("socialrow", "ray", "highway-env")},
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print its table; exit status 1 when the summaries differ."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="8 episodes of 20 s")
    parser.add_argument("--episodes", type=int, default=None, help="episodes (default 24)")
    parser.add_argument("--duration", type=float, default=None, help="episode [s] (default 40)")
    parser.add_argument("--repeats", type=int, default=1, help="rounds; the best of each")
    parser.add_argument("--json", type=Path, default=None, help="write the result here")
    args = parser.parse_args(argv)
    episodes = args.episodes or (8 if args.quick else 24)
    duration_s = args.duration or (20.0 if args.quick else 40.0)
    result = bench(episodes, duration_s, args.repeats)
    print(f"{episodes} episodes of {duration_s:g} s, idm + aggressive at 100 veh/km")
    print(f"{'run':<8} {'wall s':>8} {'episodes/s':>11} {'steady':>8} {'startup s':>10}")
    for name, _, _ in RUNS:
        print(
            f"{name:<8} {result.wall_s[name]:>8.2f} {result.episodes_per_s[name]:>11.3f} "
            f"{result.steady_episodes_per_s[name]:>8.3f} {result.startup_s[name]:>10.2f}"
        )
    print(
        f"speedup of 2 workers over 1: {result.speedup:.2f}x steady (efficiency "
        f"{result.efficiency:.2f}), {result.speedup_call:.2f}x per call; target >= 1.8x on "
        "2 free cores"
    )
    print(
        f"Ray overhead per episode over local-2: {result.ray_overhead_s_per_episode:+.3f} s "
        f"(whole call), {result.ray_steady_overhead_s_per_episode:+.3f} s steady; ray.init "
        f"{result.ray_start_s:.1f} s and worker warm-up {result.ray_warmup_s:.1f} s, once"
    )
    print(
        f"load average {result.load_before:.2f} before, {result.load_after:.2f} after, "
        f"on {result.cpus} CPUs; identical summaries: {result.identical}"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(asdict(result), indent=2) + "\n")
    return 0 if result.identical else 1


if __name__ == "__main__":
    sys.exit(main())
