"""Train stable-baselines3's PPO on ``socialrow/highway-v0``, then evaluate it next to ``idm``.

The ego drives among socialrow's IDM/MOBIL traffic with the flat action (``Box(-1, 1, (3,))``:
maneuver by thirds of the first component, then steering and acceleration, see
``socialrow.envs.gymnasium_env.flat_to_action``). After training, the saved zip is evaluated
with ``socialrow evaluate --agent sb3:<zip> --agent idm --each``: both agents drive their own
world on identical traffic seeds, and the CLI prints the Table IV/V summary and writes it to
``<out>/evaluation/``.

The default 15 000 steps take about 3 minutes on 2 CPU cores (~95 steps/s measured, PPO's
updates included, with torch on one thread); a few minutes of PPO on raw (unnormalized)
observations shows the plumbing, not a good driver. PPO collects rollouts of
``min(512, timesteps)`` steps.

    python examples/sb3_train.py [--timesteps 15000] [--out runs/sb3] [--episodes 3] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium
import torch
from stable_baselines3 import PPO

import socialrow.envs  # noqa: F401 - registers the socialrow/<scenario>-v0 ids
from socialrow.cli import main as socialrow_cli

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--timesteps", type=int, default=15_000, help="PPO training steps (0.1 s each)")
parser.add_argument("--out", type=Path, default=Path("runs/sb3"), help="output directory")
parser.add_argument("--episodes", type=int, default=3, help="evaluation episodes per agent")
parser.add_argument("--seed", type=int, default=0, help="training and evaluation seed")
parser.add_argument("--duration", type=float, default=40.0, help="episode duration [s]")
args = parser.parse_args()
if args.timesteps < 64:
    parser.error("--timesteps must be at least 64 (one PPO minibatch)")

# 1. the single-ego gymnasium env with the flat action SB3's continuous algorithms need
env = gymnasium.make("socialrow/highway-v0", action="flat", duration_s=args.duration)

# 2. train and save (a small MLP: one torch thread is ~3x faster than two contending ones)
torch.set_num_threads(1)
n_steps = min(512, args.timesteps)
model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=min(64, n_steps), seed=args.seed)
model.learn(total_timesteps=args.timesteps)
args.out.mkdir(parents=True, exist_ok=True)
model_path = args.out / "ppo_highway.zip"
model.save(model_path)
env.close()
print(f"trained PPO for {args.timesteps} steps: {model_path}")

# 3. evaluate the saved model next to idm on identical traffic (prints the summary table)
code = socialrow_cli(
    [
        "evaluate",
        "--agent",
        f"sb3:{model_path}",
        "--agent",
        "idm",
        "--each",
        "--episodes",
        str(args.episodes),
        "--seed",
        str(args.seed),
        "--duration",
        str(args.duration),
        "--out",
        str(args.out / "evaluation"),
    ]
)
raise SystemExit(code)
