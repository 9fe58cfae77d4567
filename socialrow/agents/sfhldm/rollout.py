"""Running a policy for whole episodes in the PettingZoo env, and what each episode gave.

Used by the GA's fitness (fixed seeds, deterministic policy) and by the evaluation episodes
during training. A *policy* maps a batch of encoded histories ``(B, H, D)`` to action vectors
``(B, 5)`` (see :mod:`socialrow.agents.sfhldm.networks`). Observations are encoded for the
env's road (its config's ``lanes_count`` and ``lane_width_m``), and so is the intention model
attached to it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from socialrow.agents.features import RoadGeometry, network_inputs
from socialrow.agents.sfhldm.config import NetworkConfig
from socialrow.agents.sfhldm.history import BatchedHistory
from socialrow.agents.sfhldm.networks import decode_action

Policy = Callable[[np.ndarray], np.ndarray]
"""``(B, H, D)`` encoded histories → ``(B, 5)`` action vectors."""

CHECKPOINT_DIR = Path(__file__).resolve().parents[2] / "checkpoints"
"""``socialrow/checkpoints``: the shipped weights."""
INTENTION_CHECKPOINT = CHECKPOINT_DIR / "sta_intention.pt"
"""The intention model ``intention_checkpoint="auto"`` uses when it exists."""


@dataclass(frozen=True)
class EpisodeResult:
    """One vehicle's episode, as the fitness and the training logs need it."""

    sce_return: float
    """Sum of the SCE rewards r_v + r_c + r_s + r_d + r_t over the episode [-]."""
    steps: int
    """Simulation steps driven [steps]."""
    driven_s: float
    """Time driven before the episode ended [s]."""
    planned_s: float
    """Episode duration had nothing ended it [s]."""
    avg_speed_mps: float
    """Mean speed [m/s]."""
    mean_ttc_shortfall: float
    """Mean over steps of ``max(0, (3.5 − TTC) / 3.5)`` (0 = never below 3.5 s) [-]."""
    mean_abs_jerk_mps3: float
    """Mean |Δa/Δt| of the longitudinal acceleration [m/s³]."""
    crashed: bool
    """The vehicle collided."""
    offroad: bool
    """The vehicle left the road."""
    arrived: bool
    """The vehicle reached the end of its route."""
    metrics: dict[str, float]
    """The env's Table IV :class:`~socialrow.metrics.recorder.EpisodeMetrics` as a dict."""


@dataclass
class _Tally:
    """Running sums of one vehicle's episode."""

    ret: float = 0.0
    steps: int = 0
    shortfall: float = 0.0
    speeds: list[float] = field(default_factory=list)

    def add(self, reward: float, ttc_s: float, speed_mps: float) -> None:
        """One step driven."""
        self.ret += reward
        self.steps += 1
        self.shortfall += max(0.0, (3.5 - ttc_s) / 3.5) if math.isfinite(ttc_s) else 0.0
        self.speeds.append(speed_mps)

    def result(
        self, dt_s: float, planned_s: float, outcome: dict[str, Any], metrics: dict[str, float]
    ) -> EpisodeResult:
        """The episode's result; ``outcome`` holds its last ``crashed``/``offroad``/``arrived``."""
        speeds = np.asarray(self.speeds)
        accel = np.diff(speeds) / dt_s
        jerk = np.abs(np.diff(accel)) / dt_s
        return EpisodeResult(
            sce_return=self.ret,
            steps=self.steps,
            driven_s=self.steps * dt_s,
            planned_s=planned_s,
            avg_speed_mps=float(speeds.mean()) if len(speeds) else 0.0,
            mean_ttc_shortfall=self.shortfall / max(self.steps, 1),
            mean_abs_jerk_mps3=float(jerk.mean()) if len(jerk) else 0.0,
            crashed=bool(outcome["crashed"]),
            offroad=bool(outcome["offroad"]),
            arrived=bool(outcome["arrived"]),
            metrics=metrics,
        )


def policy_of(actor: torch.nn.Module) -> Policy:
    """A deterministic policy from an actor module."""

    def policy(history: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return actor(torch.as_tensor(history, dtype=torch.float32)).numpy()

    return policy


def resolve_intention(spec: str | None) -> Path | None:
    """The intention checkpoint a run uses: ``auto`` → the shipped one when present."""
    if spec is None:
        return None
    if spec == "auto":
        return INTENTION_CHECKPOINT if INTENTION_CHECKPOINT.is_file() else None
    path = Path(spec)
    if not path.is_file():
        raise FileNotFoundError(f"intention checkpoint {path} does not exist")
    return path


def attach_intention(env: Any, checkpoint: Path | None) -> None:
    """Fill the env's intention slots with the model in ``checkpoint`` (None: leave zeros)."""
    if checkpoint is None:
        return
    from socialrow.intention.attach import IntentionAttachment

    cfg = env.config
    env.set_intention_model(
        IntentionAttachment(
            checkpoint, dt_s=cfg.dt_s, lane_width_m=cfg.lane_width_m, lanes_count=cfg.lanes_count
        )
    )


def attach_intention_per_world(worlds: Any, checkpoint: Path | None) -> None:
    """One intention attachment per world of a ``VectorEnv`` (each keeps its own vehicles'
    histories), all sharing the one model loaded from ``checkpoint`` (None: leave zeros)."""
    if checkpoint is None:
        return
    from socialrow.intention.attach import IntentionAttachment
    from socialrow.intention.train import load_checkpoint

    model = load_checkpoint(checkpoint)
    cfg = worlds.config
    for episode in worlds.episodes:
        episode.intention = IntentionAttachment(
            model, dt_s=cfg.dt_s, lane_width_m=cfg.lane_width_m, lanes_count=cfg.lanes_count
        )


def encode(observation: np.ndarray, network: NetworkConfig, config: Any) -> np.ndarray:
    """Raw ``(..., 1 + K, 10)`` observations as the ``(..., D)`` float32 inputs of ``network``,
    built for the road of the env ``config`` (its ``lanes_count`` and ``lane_width_m``)."""
    road = RoadGeometry.from_config(config)
    out: np.ndarray = network_inputs(
        observation, network.features, network.use_intention, road
    ).numpy()
    return out


def run_episodes(
    env: Any,
    policy: Policy,
    seeds: list[int] | range,
    network: NetworkConfig,
) -> list[EpisodeResult]:
    """Run one episode per seed with a deterministic policy driving every agent.

    Every ``network.decision_steps`` steps each agent pushes its observation into its history
    and the policy decides; the actions are held in between.

    Args:
        env: a socialrow ``ParallelEnv`` (its ``n_agents`` vehicles all follow ``policy``).
        policy: the policy.
        seeds: traffic seeds, one episode each.
        network: the policy's network configuration (history, inputs, decision period).

    Returns:
        One result per agent and episode, episode-major.
    """
    cfg = env.config
    dt = cfg.dt_s
    results: list[EpisodeResult] = []
    slot_of = {a: k for k, a in enumerate(env.possible_agents)}
    for seed in seeds:
        observations, infos = env.reset(seed=int(seed))
        history = BatchedHistory(
            len(env.possible_agents), network.history_length, network.observation_dim
        )
        stats = {a: _Tally() for a in env.agents}
        last_info = dict(infos)
        actions: dict[str, dict[str, Any]] = {}
        step = 0
        while env.agents:
            agents = list(env.agents)
            if step % network.decision_steps == 0:
                slots = np.array([slot_of[a] for a in agents], dtype=np.int64)
                encoded = encode(np.stack([observations[a] for a in agents]), network, cfg)
                if step == 0:  # H copies of the first observation
                    history.restart(slots, encoded)
                else:
                    history.rows[slots] = history.pushed(slots, encoded)
                batch = history.rows[slots]
                maneuver, control = decode_action(torch.as_tensor(policy(batch)))
                actions = {
                    a: {"maneuver": int(maneuver[i]), "control": control[i].numpy()}
                    for i, a in enumerate(agents)
                }
            step += 1
            observations, rewards, _, _, infos = env.step({a: actions[a] for a in agents})
            for a in agents:
                info = infos[a]
                stats[a].add(float(rewards[a]), float(info["ttc_s"]), float(info["speed_mps"]))
                last_info[a] = info
        for a, s in stats.items():
            metrics = {k: float(v) for k, v in env.episode_metrics[a].as_dict().items()}
            results.append(s.result(dt, cfg.duration_s, last_info[a], metrics))
    return results


def run_episodes_batched(
    worlds: Any,
    policies: Sequence[Policy],
    seeds: Sequence[int],
    network: NetworkConfig,
) -> list[list[EpisodeResult]]:
    """:func:`run_episodes` of several policies at once, on one
    :class:`~socialrow.envs.vectorized.VectorEnv` of ``len(policies) × len(seeds)`` worlds.

    World ``p·E + e`` runs policy ``p`` on traffic seed ``seeds[e]``; each world's first
    episode is kept (later ones, after the auto-reset, are ignored until every world is done).
    Each policy sees exactly the batches :func:`run_episodes` gives it (the active agents of
    one world at a time), so the results are those of :func:`run_episodes` on
    ``parallel_env(engine="vectorized")`` — the highway-env engine's episodes — while the
    worlds of all policies step together.

    Args:
        worlds: a ``VectorEnv`` with ``len(policies) · len(seeds)`` worlds (full metrics layer:
            the SCE return needs r_d and the episode metrics).
        policies: the policies.
        seeds: traffic seeds, one episode each per policy.
        network: the policies' network configuration (all alike).

    Returns:
        Per policy, one result per agent and episode, episode-major (as :func:`run_episodes`).
    """
    n_pol, n_ep, n_agents = len(policies), len(seeds), worlds.n_agents
    n_worlds = n_pol * n_ep
    if worlds.num_worlds != n_worlds:
        raise ValueError(f"{worlds.num_worlds} worlds for {n_pol} policies × {n_ep} seeds")
    if not worlds.metrics:
        raise ValueError("fitness episodes need the metrics layer (vector_env metrics=True)")
    cfg = worlds.config
    dt = cfg.dt_s
    obs, info = worlds.reset(seeds=[int(seeds[e]) for _ in range(n_pol) for e in range(n_ep)])
    shape = (n_worlds, n_agents)
    history = BatchedHistory(n_worlds * n_agents, network.history_length, network.observation_dim)
    running = np.ones(shape, dtype=bool)  # the agent's first episode goes on
    tallies = [[_Tally() for _ in range(n_agents)] for _ in range(n_worlds)]
    outcome = {k: np.zeros(shape, dtype=bool) for k in ("crashed", "offroad", "arrived")}
    metrics: dict[tuple[int, int], dict[str, float]] = {}
    maneuver = np.ones(shape, dtype=np.int64)
    control = np.zeros((*shape, 2))
    step = 0
    while running.any():
        if step % network.decision_steps == 0:
            encoded = encode(obs, network, cfg)
            flat = encoded.reshape(n_worlds * n_agents, -1)
            slots = np.flatnonzero(running)
            if step == 0:
                history.restart(slots, flat[slots])
            else:
                history.rows[slots] = history.pushed(slots, flat[slots])
            for w in range(n_worlds):
                agents = np.flatnonzero(running[w])
                if agents.size == 0:
                    continue
                batch = history.rows[w * n_agents + agents]
                m, c = decode_action(torch.as_tensor(policies[w // n_ep](batch)))
                maneuver[w, agents] = m.numpy()
                control[w, agents] = c.numpy()
        step += 1
        obs, reward, _, _, info = worlds.step({"maneuver": maneuver, "control": control})
        live = running & info["active"]
        ttc, speed = info["ttc_s"], info["speed_mps"]
        for w, a in zip(*np.nonzero(live), strict=True):
            tallies[w][a].add(float(reward[w, a]), float(ttc[w, a]), float(speed[w, a]))
        for key, flags in outcome.items():
            flags[live] = info[key][live].astype(bool)
        for ended in info["episodes"]:
            w, a = int(ended["world"]), worlds.agent_names.index(ended["agent"])
            if running[w, a]:
                metrics[(w, a)] = {k: float(v) for k, v in ended["metrics"].as_dict().items()}
                running[w, a] = False
    results: list[list[EpisodeResult]] = [[] for _ in range(n_pol)]
    for w in range(n_worlds):
        for a in range(n_agents):
            last = {key: flags[w, a] for key, flags in outcome.items()}
            results[w // n_ep].append(
                tallies[w][a].result(dt, cfg.duration_s, last, metrics[(w, a)])
            )
    return results
