"""Steps per second of ``torchrl_env`` against the ``vector_env`` it wraps, in one run.

For each (B worlds, A agents) cell, two envs of the same configuration (``medium`` density,
``metrics=True``, same seed) are stepped in alternating blocks (``env_speed._interleaved``:
5 steps, timed by process CPU time), so that load changes on the shared machine hit both
sides alike:

* ``vector_env``: ``VectorEnv.step`` with NumPy actions (what SF-HLDM's trainer calls);
* ``torchrl_env``: ``env.step_and_maybe_reset(td)``, what ``rollout`` and the collectors call
  (``step`` plus ``step_mdp`` and the partial reset that serves auto-reset worlds), with the
  same actions already in the TensorDict (building them is not timed on either side).

Every agent keeps its lane (maneuver 1) at a fixed random control drawn once per cell. The
ratio ``torchrl / vector`` is the share of the raw step rate the torchrl layer keeps.

Usage::

    python bench/torchrl_speed.py                  # B = 1, 16, 64 × A = 1, 4; 200 timed steps
    python bench/torchrl_speed.py --quick          # B = 16, A = 1; 30 steps: a smoke run
    python bench/torchrl_speed.py --json bench/results/torchrl_speed.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_speed's helpers
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from env_speed import _interleaved as interleaved

from socialrow.envs import torchrl_env, vector_env


def bench_cell(num_worlds: int, n_agents: int, steps: int, seed: int = 0) -> dict[str, float]:
    """Steps/s of both sides for one (B, A); ``duration_s`` 10 s so worlds auto-reset."""
    options: dict[str, Any] = {"density": "medium", "seed": seed, "duration_s": 10.0}
    venv = vector_env(num_worlds=num_worlds, n_agents=n_agents, **options)
    env = torchrl_env(num_worlds=num_worlds, n_agents=n_agents, **options)
    rng = np.random.default_rng(seed)
    maneuver = np.ones((num_worlds, n_agents), dtype=np.int64)
    control = np.stack(
        [rng.uniform(-0.01, 0.01, maneuver.shape), rng.uniform(-1.0, 1.0, maneuver.shape)], -1
    ).astype(np.float32)
    actions = {"maneuver": maneuver, "control": control.astype(np.float64)}
    action_td = TensorDict(
        {"maneuver": torch.from_numpy(maneuver), "control": torch.from_numpy(control)},
        batch_size=(num_worlds, n_agents),
    )
    venv.reset()
    state = {"td": env.reset()}

    def step_vector() -> None:
        venv.step(actions)

    def step_torchrl() -> None:
        td = state["td"]
        td["agents", "action"] = action_td
        _, state["td"] = env.step_and_maybe_reset(td)

    vector_rate, torchrl_rate = interleaved(step_vector, step_torchrl, steps)
    return {
        "num_worlds": num_worlds,
        "n_agents": n_agents,
        "vector_steps_per_s": vector_rate,
        "torchrl_steps_per_s": torchrl_rate,
        "ratio": torchrl_rate / vector_rate,
        "overhead_ms_per_step": 1e3 * (1 / torchrl_rate - 1 / vector_rate),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every cell, print a Markdown table, optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="B = 16, A = 1, 30 steps")
    parser.add_argument("--steps", type=int, default=None, help="timed steps per cell")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    cells = [(16, 1)] if args.quick else [(b, a) for b in (1, 16, 64) for a in (1, 4)]
    steps = args.steps or (30 if args.quick else 200)
    rows = [bench_cell(b, a, steps) for b, a in cells]
    print(
        "| B | A | `vector_env.step` [steps/s] | `torchrl_env` [steps/s] | ratio | overhead [ms] |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['num_worlds']} | {r['n_agents']} | {r['vector_steps_per_s']:.1f} | "
            f"{r['torchrl_steps_per_s']:.1f} | **{r['ratio']:.2f}** | "
            f"{r['overhead_ms_per_step']:.2f} |"
        )
    if args.json is not None:
        payload = {
            "steps": steps,
            "clock": "process_time",
            "python": platform.python_version(),
            "torch": version("torch"),
            "torchrl": version("torchrl"),
            "rows": rows,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
