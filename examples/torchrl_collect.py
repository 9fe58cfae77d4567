"""Collect batches from ``torchrl_env`` with torchrl's synchronous ``Collector``.

B highway worlds (2 agents each) form one torchrl env of ``batch_size=[B]``; a scripted policy
(keep the lane, steer 0, accelerate toward a target speed read from the ego row's ``vx``,
brake behind a close leader) drives every agent. Each batch prints its mean reward over the
agents on the road, and the agent episodes that ended in it with their right-of-way violations.
(``torchrl.collectors.Collector`` is torchrl 0.15's single-process ``SyncDataCollector``.)

    python examples/torchrl_collect.py --num-worlds 8 --total-frames 4000
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

from socialrow.envs import torchrl_env


class KeepLaneCruise(torch.nn.Module):
    """Keep the lane and steer 0; accelerate toward a target speed, brake behind a close leader.

    Acceleration [m/s²] = gain · (target − ego vx), clipped to [-5, 5]; -5 when an observed
    vehicle is ahead within ``gap_m`` in the ego's lane (|dy| < half a 4 m lane).
    """

    def __init__(
        self, target_speed_mps: float = 22.0, gain_per_s: float = 0.5, gap_m: float = 25.0
    ) -> None:
        super().__init__()
        self.target_speed_mps = target_speed_mps
        self.gain_per_s = gain_per_s
        self.gap_m = gap_m

    def forward(self, observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, A, 1 + K, 10) observations → maneuver (B, A) int64, control (B, A, 2)."""
        speed = observation[..., 0, 3]  # ego row, vx [m/s]
        others = observation[..., 1:, :]  # presence, dx, dy [m] relative to the ego
        dx, dy = others[..., 1], others[..., 2]
        close = (others[..., 0] > 0) & (dx > 0) & (dx < self.gap_m) & (dy.abs() < 2.0)
        accel = (self.gain_per_s * (self.target_speed_mps - speed)).clamp(-5.0, 5.0)
        accel = torch.where(close.any(-1), torch.full_like(accel, -5.0), accel)
        maneuver = torch.ones(speed.shape, dtype=torch.int64)
        return maneuver, torch.stack([torch.zeros_like(accel), accel], dim=-1)


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    """Run the collector; returns one row per batch (``mean_reward``, ``row_violations``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num-worlds", type=int, default=8, help="B, worlds stepped at once")
    parser.add_argument("--n-agents", type=int, default=2, help="controlled vehicles per world")
    parser.add_argument("--frames-per-batch", type=int, default=800, help="world-steps per batch")
    parser.add_argument("--total-frames", type=int, default=4000, help="world-steps in all")
    parser.add_argument("--duration-s", type=float, default=40.0, help="episode length [s]")
    parser.add_argument("--seed", type=int, default=0, help="world b is seeded with seed + b")
    args = parser.parse_args(argv)

    env = torchrl_env(
        num_worlds=args.num_worlds,
        n_agents=args.n_agents,
        density="medium",
        seed=args.seed,
        duration_s=args.duration_s,
    )
    policy = TensorDictModule(
        KeepLaneCruise(),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "action", "maneuver"), ("agents", "action", "control")],
    )
    collector = Collector(
        env,
        policy,
        frames_per_batch=args.frames_per_batch,
        total_frames=args.total_frames,
        auto_register_policy_transforms=False,  # a stateless policy: no InitTracker needed
    )
    rows = []
    for i, batch in enumerate(collector):  # batch_size [B, frames_per_batch / B]
        on_road = batch["agents", "mask"]  # the agent acted in this transition
        ended = on_road & batch["next", "agents", "done"][..., 0]  # its episode's last step
        reward = batch["next", "agents", "reward"][..., 0][on_road]
        # violation counts are cumulative over an agent's episode: read them where it ends
        violations = batch["next", "agents", "info", "row_violations"][ended]
        row = {
            "mean_reward": reward.mean().item(),
            "episodes": float(ended.sum().item()),
            "row_violations": violations.sum().item(),
        }
        rows.append(row)
        print(
            f"batch {i}: {on_road.sum().item()} agent-steps, mean reward "
            f"{row['mean_reward']:.3f}, {row['episodes']:.0f} agent episodes ended with "
            f"{row['row_violations']:.0f} ROW violations"
        )
    collector.shutdown()
    return rows


if __name__ == "__main__":
    main()
