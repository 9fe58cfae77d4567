"""TD3 gradient updates per second: socialrow's torchrl TD3 against stable-baselines3's, one run.

Both learners get the same problem: observation ``(90,)`` (the flattened ``(1 + 8, 10)``
Table I observation), action ``(5,)`` in [-1, 1], actor and twin critics MLP 128 × 128,
batch 256, discount 0.97, tau 1e-3, policy delay 2, target smoothing 0.2 / 0.5, Adam, one
torch thread, replay buffers pre-filled with the same random transitions. One *update* is one
critic step (plus an actor step and a target update every second one), replay sampling
included. The two are timed in alternating rounds (so load on the shared machine hits both
alike) and the ratio of the median rates is printed.

Then a short real training run of the full ``sf-hldm`` network (LSTM over 8 decisions,
history-MLP critics) on 16 medium-density worlds of the vectorized engine (the training
default) reports simulation steps per second during training (all worlds together), gradient
updates per second, and decisions per second overall (env + policy + updates). ``overall``
is the whole ``train()`` call, so it includes the one-off start (importing the engine, its
numba kernels' first load, the first reset: ≈ 1–2 s, a sizeable share of a 1500-step run);
``setup_s``, ``loop_s`` and ``transitions_per_s_loop`` split it into that start and the TD3
loop itself (timed from ``train``'s progress callback).

Usage::

    python bench/train_speed.py                    # 7 rounds of 300 updates, 1500 train steps
    python bench/train_speed.py --quick            # a smoke run
    python bench/train_speed.py --json bench/results/train_speed.json
    python bench/train_speed.py --threads 2        # the training run on 2 torch threads

The TD3 comparison always runs on one torch thread; ``--threads`` (default 1) sets the training
run's (``sf-hldm train --threads``): more only pays on otherwise idle cores, a busy core makes
every parallel region wait for its turn.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from socialrow.agents.sfhldm.config import NetworkConfig, TD3Config, table_ii
from socialrow.agents.sfhldm.td3 import TD3

OBS_DIM, ACT_DIM, HIDDEN, BATCH = 90, 5, 128, 256


def _data(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "obs": rng.normal(size=(n, OBS_DIM)).astype(np.float32),
        "next_obs": rng.normal(size=(n, OBS_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (n, ACT_DIM)).astype(np.float32),
        "reward": rng.normal(size=n).astype(np.float32),
        "done": rng.random(n) < 0.01,
    }


def socialrow_updater(data: dict[str, np.ndarray], lean: bool = True) -> Callable[[int], None]:
    """``run(n)``: n updates of socialrow's TD3 (torchrl) on an MLP 128 × 128.

    ``lean=False`` is torchrl out of the box: the stock ``TD3Loss.actor_loss`` (both critics
    evaluated) and ``TensorDictReplayBuffer.sample()``.
    """
    net = NetworkConfig(
        observed_vehicles=8, history_length=1, lstm_hidden=0, hidden=HIDDEN, features="table1"
    )
    n = len(data["reward"])
    config = TD3Config(steps=10**9, buffer_size=n, batch_size=BATCH, reward_scale=1.0)
    td3 = TD3(net, config, capacity=n, lean=lean)
    td3.extend(
        data["obs"][:, None, :],
        data["action"],
        data["reward"],
        data["next_obs"][:, None, :],
        data["done"],
        np.zeros(n, dtype=bool),
    )

    def run(k: int) -> None:
        for _ in range(k):
            td3.update()

    return run


def sb3_updater(data: dict[str, np.ndarray]) -> Callable[[int], None]:
    """``run(n)``: n updates of stable-baselines3's TD3 on an MLP 128 × 128."""
    import gymnasium as gym
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.logger import configure

    class _Dummy(gym.Env):  # spaces only: the buffer is filled by hand
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action: Any) -> Any:
            return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}

    n = len(data["reward"])
    model = SB3TD3(
        "MlpPolicy",
        _Dummy(),
        learning_rate=1e-3,
        buffer_size=n,
        learning_starts=0,
        batch_size=BATCH,
        tau=1e-3,
        gamma=0.97,
        policy_delay=2,
        target_policy_noise=0.2,
        target_noise_clip=0.5,
        policy_kwargs={"net_arch": [HIDDEN, HIDDEN]},
        device="cpu",
        seed=0,
    )
    model.set_logger(configure(None, []))
    buf = model.replay_buffer
    assert buf is not None
    buf.observations[:, 0] = data["obs"]
    buf.next_observations[:, 0] = data["next_obs"]
    buf.actions[:, 0] = data["action"]
    buf.rewards[:, 0] = data["reward"]
    buf.dones[:, 0] = data["done"]
    buf.full, buf.pos = True, 0
    model._current_progress_remaining = 1.0

    def run(k: int) -> None:
        model.train(gradient_steps=k, batch_size=BATCH)

    return run


def compare_updates(rounds: int, updates: int, transitions: int) -> dict[str, Any]:
    """Alternating timed rounds of both learners; rates in updates per second."""
    data = _data(transitions)
    runners = {
        "socialrow": socialrow_updater(data),
        "torchrl_stock": socialrow_updater(data, lean=False),
        "sb3": sb3_updater(data),
    }
    for run in runners.values():
        run(20)  # warm-up (allocations, first Adam state)
    rates: dict[str, list[float]] = {name: [] for name in runners}
    for r in range(rounds):
        order = list(runners)[r % len(runners) :] + list(runners)[: r % len(runners)]
        for name in order:
            start = time.perf_counter()
            runners[name](updates)
            rates[name].append(updates / (time.perf_counter() - start))
    median = {name: statistics.median(v) for name, v in rates.items()}
    return {
        "updates_per_round": updates,
        "rounds": rounds,
        "updates_per_s": median,
        "all_rounds": rates,
        "ratio_socialrow_over_sb3": median["socialrow"] / median["sb3"],
        "ratio_torchrl_stock_over_sb3": median["torchrl_stock"] / median["sb3"],
    }


def training_speed(steps: int) -> dict[str, Any]:
    """A short real ``sf-hldm-e`` training run (full network, medium density)."""
    from socialrow.agents.checkpoint import read_checkpoint
    from socialrow.agents.sfhldm.train import train

    base = table_ii("sf-hldm-e")
    config = replace(
        base,
        td3=replace(base.td3, steps=steps, learning_starts=min(500, steps // 3)),
        eval_period_steps=0,
        intention_checkpoint=None,
    )
    marks: dict[str, float] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if stage == "td3":  # called once before the first TD3 step, then after every round
            marks.setdefault("loop_start", time.perf_counter())
            marks["loop_end"] = time.perf_counter()

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        path = train(config, tmp, progress=progress)
        wall = time.perf_counter() - start
        checkpoint = read_checkpoint(path)
    loop = marks["loop_end"] - marks["loop_start"]
    return {
        "network": "sf-hldm (LSTM 64 over 8 observations, MLP 128x128 critics)",
        "steps": steps,
        "env_steps_per_s": checkpoint["env_steps_per_s"],
        "updates_per_s": checkpoint["updates_per_s"],
        "transitions_per_s_overall": steps / wall,
        "setup_s": marks["loop_start"] - start,
        "loop_s": loop,
        "transitions_per_s_loop": steps / loop,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--updates", type=int, default=300, help="updates per timed round")
    parser.add_argument("--train-steps", type=int, default=1500)
    parser.add_argument("--quick", action="store_true", help="3 rounds of 50, 300 train steps")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the training run")
    parser.add_argument("--json", type=Path, default=Path("bench/results/train_speed.json"))
    args = parser.parse_args(argv)
    if args.quick:
        args.rounds, args.updates, args.train_steps = 3, 50, 300
    torch.set_num_threads(1)
    torch.manual_seed(0)
    updates = compare_updates(args.rounds, args.updates, transitions=50_000)
    med = updates["updates_per_s"]
    print(
        f"TD3 updates/s (MLP 128x128, batch 256, 1 thread): socialrow {med['socialrow']:.1f}  "
        f"torchrl stock {med['torchrl_stock']:.1f}  stable-baselines3 {med['sb3']:.1f}\n"
        f"ratio socialrow / sb3 {updates['ratio_socialrow_over_sb3']:.2f}x  "
        f"(torchrl stock / sb3 {updates['ratio_torchrl_stock_over_sb3']:.2f}x)"
    )
    torch.set_num_threads(args.threads)
    train = {**training_speed(args.train_steps), "torch_threads": args.threads}
    torch.set_num_threads(1)
    env_rate, update_rate = train["env_steps_per_s"] or 0.0, train["updates_per_s"] or 0.0
    print(
        f"training (sf-hldm network, medium density): env {env_rate:.1f} steps/s, "
        f"updates {update_rate:.1f}/s, overall {train['transitions_per_s_overall']:.1f} "
        f"transitions/s (start {train['setup_s']:.1f} s, then the loop "
        f"{train['transitions_per_s_loop']:.1f} transitions/s)"
    )
    result = {
        "updates": updates,
        "training": train,
        "versions": {
            p: version(p) for p in ("torch", "torchrl", "tensordict", "stable-baselines3")
        },
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
