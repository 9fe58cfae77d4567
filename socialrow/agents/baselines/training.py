"""Training the DQN-family baselines: ``train(algo, config, out_dir)``.

One loop serves all four; what differs is read from :data:`ALGORITHMS`:

1. **Demonstrations** (``dqfd``, ``bc-d3qn``): ``demo_steps`` transitions of the ``idm`` agent,
   discretised (:mod:`socialrow.agents.baselines.demonstrations`).
2. **Pre-training**: DQfD minimises ``J_DQ + λ₁ J_n + λ₂ J_E + λ₃ J_L2`` on the demonstrations
   alone (:class:`DQfDLoss`); BC+D3QN minimises the cross-entropy of ``softmax(Q(s, ·))``
   against a_E. The target network is then synchronised (torchrl ``HardUpdate``).
3. **Interaction**: ``steps`` ε-greedy agent decisions (torchrl ``EGreedyModule``, linear
   annealing), each held for ``decision_steps`` simulation steps, by one ego vehicle among NPC
   traffic in each of ``num_worlds`` worlds of the vectorized engine
   (:func:`socialrow.envs.vector_env`, full metrics layer, so r_d is the env's), batched
   through one forward pass; after ``learning_starts`` one gradient update per
   ``train_every`` decisions on torchrl's ``DQNLoss`` (double DQN, ``delay_value=True``, TD(0),
   discount ``gamma`` per decision) with a ``SoftUpdate`` target (rate ``tau``). A finished
   episode's transitions enter the replay buffer when it ends (with their n-step view); a
   world whose episode ends within a decision starts its next episode under "keep lane,
   no throttle" for the rest of that decision. DQfD keeps its demonstrations in a separate
   buffer and draws ``demo_fraction`` of every batch from it; BC+D3QN pre-fills its single
   replay buffer with them.
4. **Evaluation** every ``eval_every`` decisions: ``eval_episodes`` greedy episodes on fixed
   seeds on the default (highway-env) engine, their return and Table IV metrics logged.

Output directory::

    OUT/<algo>.pt              final weights-only agent checkpoint (``socialrow.agents.load``)
    OUT/<algo>.json            configuration, command, budget, timing, last evaluation
    OUT/checkpoints/step_N.pt  periodic training checkpoints (weights, target, optimiser,
                               exploration and RNG state, counters) — ``resume=True`` continues
                               from the newest
    OUT/replay/                the replay buffer(s) at the newest checkpoint (torchrl ``dumps``)
    OUT/tensorboard/           TensorBoard scalars

Traffic seeds come from ``SeedSequence([seed, stream, k])`` with streams distinct from
``socialrow evaluate``'s, so a baseline is never evaluated on the traffic it was trained on
(the training worlds are seeded from ``k`` = the number of earlier resumes: a resumed run
continues on fresh traffic and drops the episodes in progress at its checkpoint).
The library never prints; ``progress`` receives (phase, done, total).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.data import Categorical, TensorDictReplayBuffer
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import EGreedyModule
from torchrl.objectives import HardUpdate, SoftUpdate

from socialrow.agents.baselines.actions import ACTIONS, LANE_ACTIONS, DiscreteActionSet
from socialrow.agents.baselines.agent import agent_target
from socialrow.agents.baselines.config import (
    BCD3QNConfig,
    DQfDConfig,
    DQNConfig,
    algorithm,
)
from socialrow.agents.baselines.demonstrations import (
    collect_demonstrations,
    hold_decision,
    stream_seed,
)
from socialrow.agents.baselines.losses import DQfDLoss, dqn_loss
from socialrow.agents.baselines.networks import q_actor, q_network
from socialrow.agents.baselines.transitions import episode_transitions, replay_buffer
from socialrow.agents.checkpoint import read_checkpoint, save_checkpoint
from socialrow.agents.decisions import hold_decision as hold_vector_decision
from socialrow.agents.features import RoadGeometry, input_dim, network_inputs

Progress = Callable[[str, int, int], None]
"""``progress(phase, done, total)``; phases ``demonstrations``, ``pre-training``, ``training``."""

TRAIN_STREAM = 0x7472616E
"""Seed stream of training episodes."""
EVAL_STREAM = 0x6576616C
"""Seed stream of the evaluation episodes during training."""
CHECKPOINT_DIR = "checkpoints"
REPLAY_DIR = "replay"
TENSORBOARD_DIR = "tensorboard"
LOG_EVERY_UPDATES = 100
"""Gradient updates averaged into one TensorBoard point of each loss."""
EVAL_METRICS: tuple[str, ...] = (
    "avg_speed_mps",
    "avg_abs_accel_mps2",
    "avg_abs_yaw_rate_radps",
    "min_thw_s",
    "row_violations",
    "lane_changes",
    "collisions",
    "offroad",
    "arrived",
)
"""Table IV metrics logged for the evaluation episodes."""


class TrainingError(ValueError):
    """A training run that cannot start or resume (one-line message)."""


def latest_checkpoint(out_dir: Path) -> Path | None:
    """The newest ``OUT/checkpoints/step_N.pt``, or None."""
    found = sorted((Path(out_dir) / CHECKPOINT_DIR).glob("step_*.pt"))
    return found[-1] if found else None


def train(
    algo: str,
    config: DQNConfig | None,
    out_dir: Path | str,
    progress: Progress | None = None,
    *,
    resume: bool = False,
    command: str | None = None,
    tensorboard: bool = True,
) -> Path:
    """Train one baseline and write its checkpoint; returns ``OUT/<algo>.pt``.

    Args:
        algo: ``ddqn``, ``dqfd``, ``bc-d3qn`` or ``dueling-dqn``.
        config: its configuration (``None``: the defaults, the paper's budget). On resume the
            checkpoint's configuration is used, except ``steps`` which ``config`` may raise.
        out_dir: output directory (see the module docstring).
        progress: called with (phase, done, total).
        resume: continue from the newest checkpoint in ``out_dir``.
        command: the command line that started the run, recorded in ``<algo>.json``.
        tensorboard: write TensorBoard scalars.

    Raises:
        TrainingError: ``out_dir`` already holds a run (without ``resume``), holds none to
            resume, or holds another algorithm's; a config of the wrong class.
    """
    spec = algorithm(algo)
    out = Path(out_dir)
    last = latest_checkpoint(out)
    checkpoint: dict[str, Any] | None = None
    if resume:
        if last is None:
            raise TrainingError(f"{out}: no checkpoint to resume from ({CHECKPOINT_DIR}/ empty)")
        checkpoint = read_checkpoint(last)
        if checkpoint.get("algorithm") != algo:
            raise TrainingError(f"{last}: a {checkpoint.get('algorithm')} checkpoint, not {algo}")
        stored = spec.config.from_dict(checkpoint["config"])
        if config is not None and config.steps != stored.steps:
            stored = spec.config.from_dict({**stored.to_dict(), "steps": config.steps})
        config = stored
    elif last is not None:
        raise TrainingError(f"{out} already holds a run ({last.name}); resume it or use another")
    if config is None:
        config = spec.config()
    if type(config) is not spec.config:
        raise TrainingError(f"{algo} takes a {spec.config.__name__}, not {type(config).__name__}")
    out.mkdir(parents=True, exist_ok=True)
    with torch.random.fork_rng(devices=[]):  # the caller's global torch RNG is left untouched
        torch.manual_seed(config.seed)
        run = _Run(algo, config, out, progress, tensorboard, command)
        try:
            if checkpoint is not None:
                run.restore(checkpoint)
            return run.train()
        finally:
            run.close()


class _Run:
    """The state of one training run; :meth:`train` reads top to bottom."""

    def __init__(
        self,
        algo: str,
        config: DQNConfig,
        out: Path,
        progress: Progress | None,
        tensorboard: bool,
        command: str | None,
    ) -> None:
        from socialrow.envs import parallel_env

        self.algo = algo
        self.spec = algorithm(algo)
        self.config = config
        self.out = out
        self.progress = progress
        self.command = command
        self.resumed_with: list[str] = []
        self.actions: DiscreteActionSet = (
            LANE_ACTIONS if config.lane_change_levels == "hold" else ACTIONS
        )
        self.env = parallel_env(n_agents=1, **config.env_options())
        (self.agent_name,) = self.env.possible_agents
        self.observation_shape: tuple[int, ...] = tuple(
            self.env.observation_space(self.agent_name).shape or ()
        )
        observation_dim = input_dim(self.observation_shape, config.features)
        self.worlds: Any = None

        self.network = q_network(
            observation_dim, self.actions.n, config.hidden, config.hidden_layers, self.spec.dueling
        )
        self.actor = q_actor(self.network, self.actions.n)
        self.exploration = EGreedyModule(
            Categorical(self.actions.n),
            eps_init=float(config.epsilon_start),
            eps_end=float(config.epsilon_end),
            annealing_num_steps=config.exploration_steps,
        )
        self.policy = TensorDictSequential(self.actor, self.exploration)
        self.loss = dqn_loss(
            self.actor,
            self.actions.n,
            gamma=config.gamma,
            loss_function=config.loss_function,
            double_dqn=config.double_dqn,
        )
        self.dqfd_loss: DQfDLoss | None = None
        if isinstance(config, DQfDConfig):
            self.dqfd_loss = DQfDLoss(
                self.loss,
                margin=config.margin,
                n_step_weight=config.n_step_weight,
                supervised_weight=config.supervised_weight,
                l2_weight=config.l2_weight,
            )
        self.target_update = SoftUpdate(self.loss, tau=config.tau)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.learning_rate)

        demo_steps = getattr(config, "demo_steps", 0)
        self.n_step = config.n_step if isinstance(config, DQfDConfig) else 1
        capacity = min(config.buffer_size, max(config.steps, 1) + demo_steps)
        self.replay = replay_buffer(capacity)
        self.demo_replay: TensorDictReplayBuffer | None = (
            replay_buffer(demo_steps) if self.spec.demonstrations == "dqfd" else None
        )
        self.step = 0
        self.episode = 0
        self.updates = 0
        self.pretrained = self.spec.demonstrations == "none"
        self.wall_s = 0.0
        self.last_eval: dict[str, float] = {}
        self._losses: dict[str, list[float]] = defaultdict(list)
        self.writer: Any = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(out / TENSORBOARD_DIR))

    # ------------------------------------------------------------------ the run
    def train(self) -> Path:
        config = self.config
        started = time.perf_counter()
        if not self.pretrained:
            self.learn_from_demonstrations()
            self.save_training_checkpoint()
        next_eval = (self.step // config.eval_every + 1) * config.eval_every
        next_checkpoint = (self.step // config.checkpoint_every + 1) * config.checkpoint_every
        self._report("training", self.step, config.steps)
        self.start_worlds()
        while self.step < config.steps:
            for episode_return, length in self.collect_decision():
                self._scalar("train/episode_return", episode_return)
                self._scalar("train/episode_length", length)
            self._scalar("train/epsilon", float(self.exploration.eps))
            if self.step >= next_eval or self.step >= config.steps:
                self.evaluate()
                next_eval = (self.step // config.eval_every + 1) * config.eval_every
            if self.step >= next_checkpoint or self.step >= config.steps:
                self.wall_s += time.perf_counter() - started
                started = time.perf_counter()
                self.save_training_checkpoint()
                next_checkpoint = (
                    self.step // config.checkpoint_every + 1
                ) * config.checkpoint_every
        self.wall_s += time.perf_counter() - started
        self._flush_losses()
        return self.save_agent()

    def learn_from_demonstrations(self) -> None:
        """Collect the ``idm`` demonstrations and pre-train on them."""
        config = self.config
        assert isinstance(config, DQfDConfig | BCD3QNConfig)
        demos = collect_demonstrations(
            config.demo_steps,
            seed=config.seed,
            gamma=config.gamma,
            n_step=self.n_step,
            reward_scale=config.reward_scale,
            actions=self.actions,
            progress=lambda done, total: self._report("demonstrations", done, total),
            decision_steps=config.decision_steps,
            features=config.features,
            **config.env_options(),
        )
        if self.demo_replay is not None:
            self.demo_replay.extend(demos)
        else:
            self.replay.extend(demos)
        source = self.demo_replay if self.demo_replay is not None else self.replay
        self._report("pre-training", 0, config.pretrain_updates)
        for update in range(config.pretrain_updates):
            batch = source.sample(config.batch_size)
            if self.dqfd_loss is not None:
                terms = self.dqfd_loss(batch)
                self._optimise(terms, prefix="pretrain")
                self.target_update.step()
            else:  # behaviour cloning: softmax over the Q-values as the policy
                q_values = self.actor(batch.select("observation")).get("action_value")
                loss = F.cross_entropy(q_values, batch.get("action"))
                self._optimise(TensorDict({"loss_bc": loss}, []), prefix="pretrain")
            self._report("pre-training", update + 1, config.pretrain_updates)
        HardUpdate(self.loss, value_network_update_interval=1).step()
        self._flush_losses()
        self.pretrained = True

    def start_worlds(self) -> None:
        """``num_worlds`` training worlds, seeded from the number of earlier resumes."""
        from socialrow.envs import vector_env

        config = self.config
        seed = stream_seed(config.seed, TRAIN_STREAM, len(self.resumed_with))
        self.worlds = vector_env(
            num_worlds=config.num_worlds,
            n_agents=1,
            **config.env_options(),
            seed=seed,
        )
        observations, _ = self.worlds.reset()
        self._road = RoadGeometry.from_config(self.worlds.config)
        self._obs = network_inputs(observations[:, 0], config.features, road=self._road)
        self._episodes: list[dict[str, list[Any]]] = [
            {"obs": [], "act": [], "rew": [], "next": []} for _ in range(config.num_worlds)
        ]
        self._returns = np.zeros(config.num_worlds)
        self._update_credit = 0.0

    def collect_decision(self) -> list[tuple[float, int]]:
        """One ε-greedy decision in every world (cut at the budget), then the updates due.

        Returns:
            ``(return, decisions)`` of each training episode that ended.
        """
        config = self.config
        n_worlds = config.num_worlds
        take = min(n_worlds, config.steps - self.step)
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = self.policy(TensorDict({"observation": self._obs}, [n_worlds]))
        indices = td.get("action").numpy()
        self.exploration.step(take)
        chosen = [self.actions.decode(int(i)) for i in indices]
        held = hold_vector_decision(
            self.worlds,
            np.array([[a["maneuver"]] for a in chosen], dtype=np.int64),
            np.array([[a["control"]] for a in chosen], dtype=np.float64),
            config.decision_steps,
        )
        reward, ended = held.reward[:, 0], held.ended[:, 0]
        next_obs = network_inputs(held.observations[:, 0], config.features, road=self._road)
        last = next_obs.clone()  # where the episode goes on, the last observation is the next
        if ended.any():
            last[ended] = network_inputs(
                held.last_observations[ended, 0], config.features, road=self._road
            )
        finished: list[tuple[float, int]] = []
        for b in range(take):
            episode = self._episodes[b]
            episode["obs"].append(self._obs[b])
            episode["act"].append(int(indices[b]))
            episode["rew"].append(reward[b] * config.reward_scale)
            self._returns[b] += reward[b]
            episode["next"].append(last[b])
            if not ended[b]:
                continue
            self.replay.extend(self._episode_transitions(episode, bool(held.terminated[b, 0])))
            finished.append((float(self._returns[b]), len(episode["act"])))
            self._episodes[b] = {"obs": [], "act": [], "rew": [], "next": []}
            self._returns[b] = 0.0
            self.episode += 1
        self._obs = next_obs
        self.step += take
        if self.step >= config.learning_starts:
            self._update_credit += take / config.train_every
            while self._update_credit >= 1.0 and len(self.replay) >= config.batch_size:
                self.update()
                self._update_credit -= 1.0
        self._report("training", self.step, config.steps)
        return finished

    def _episode_transitions(self, episode: dict[str, list[Any]], terminated: bool) -> TensorDict:
        return episode_transitions(
            torch.stack(episode["obs"]),
            torch.tensor(episode["act"]),
            torch.tensor(episode["rew"], dtype=torch.float32),
            torch.stack(episode["next"]),
            terminated=terminated,
            gamma=self.config.gamma,
            n_step=self.n_step,
        )

    def update(self) -> None:
        """One gradient update on a replay batch and a soft target update."""
        if self.dqfd_loss is not None:
            terms = self.dqfd_loss(self._mixed_batch())
        else:
            batch = self.replay.sample(self.config.batch_size)
            terms = TensorDict({"loss_td": self.loss(batch)["loss"]}, [])
        self._optimise(terms, prefix="loss")
        self.target_update.step()
        self.updates += 1

    def _mixed_batch(self) -> TensorDict:
        """DQfD's batch: ``demo_fraction`` of it from the demonstrations, the rest from play."""
        config = self.config
        assert isinstance(config, DQfDConfig) and self.demo_replay is not None
        n_demo = round(config.demo_fraction * config.batch_size)
        n_agent = config.batch_size - n_demo
        parts = []
        if n_agent:
            parts.append(self.replay.sample(n_agent))
        if n_demo:
            parts.append(self.demo_replay.sample(n_demo))
        return torch.cat([p.exclude("index") for p in parts])  # type: ignore[return-value]

    def _optimise(self, terms: TensorDict, prefix: str) -> None:
        total = sum(v for k, v in terms.items() if k.startswith("loss"))
        self.optimizer.zero_grad()
        total.backward()  # type: ignore[union-attr]
        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        for key, value in terms.items():
            tag = f"{prefix}/{key.removeprefix('loss_')}"
            self._losses[tag].append(float(value.detach()))  # type: ignore[arg-type]
            if len(self._losses[tag]) >= LOG_EVERY_UPDATES:
                self._flush_losses(tag)

    def _flush_losses(self, *tags: str) -> None:
        """Log the mean of the pending loss values of ``tags`` (all if none given)."""
        for tag in tags or tuple(self._losses):
            values = self._losses.pop(tag, [])
            if values:
                self._scalar(tag, float(np.mean(values)))

    def evaluate(self) -> dict[str, float]:
        """Greedy episodes on fixed seeds; mean return and Table IV metrics, logged."""
        config = self.config
        name = self.agent_name
        road = RoadGeometry.from_config(self.env.config)
        returns, metrics = [], defaultdict(list)
        for k in range(config.eval_episodes):
            observations, infos = self.env.reset(seed=stream_seed(config.seed, EVAL_STREAM, k))
            total = 0.0
            while self.env.agents:
                obs = network_inputs(observations[name], config.features, road=road)
                with torch.no_grad():
                    q_values = self.network(obs[None])
                index = int(q_values.argmax(dim=-1)[0])
                observations, reward, _, infos = hold_decision(
                    self.env,
                    name,
                    self.actions.decode(index),
                    config.decision_steps,
                    observations,
                    infos,
                )
                total += reward
            returns.append(total)
            for key, value in self.env.episode_metrics[name].as_dict().items():
                if key in EVAL_METRICS:
                    metrics[key].append(float(value))
        summary = {"return": float(np.mean(returns))}
        summary.update({k: float(np.mean(v)) for k, v in metrics.items()})
        for key, value in summary.items():
            if math.isfinite(value):
                self._scalar(f"eval/{key}", value)
        self.last_eval = summary
        return summary

    # ------------------------------------------------------------------ persistence
    def _meta(self) -> dict[str, Any]:
        return {
            "algorithm": self.algo,
            "observation_shape": list(self.observation_shape),
            "accelerations_mps2": list(self.actions.accelerations_mps2),
            "lane_change_accelerations_mps2": (
                None
                if self.actions.lane_change_accelerations_mps2 is None
                else list(self.actions.lane_change_accelerations_mps2)
            ),
        }

    def save_training_checkpoint(self) -> Path:
        """Weights, target, optimiser, exploration, RNG and counters, plus the replay dump."""
        replay_dir = self.out / REPLAY_DIR
        tmp = self.out / f".{REPLAY_DIR}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        for name, buffer in (("agent", self.replay), ("demo", self.demo_replay)):
            if buffer is not None and len(buffer):  # torchrl cannot dump an empty storage
                buffer.dumps(tmp / name)
        shutil.rmtree(replay_dir, ignore_errors=True)
        tmp.rename(replay_dir)
        target = {
            ".".join(key): value.detach().clone()
            for key, value in self.loss.target_value_network_params.items(True, True)
        }
        path = self.out / CHECKPOINT_DIR / f"step_{self.step:06d}.pt"
        return save_checkpoint(
            path,
            agent=agent_target(self.algo),
            state_dict=self.network.state_dict(),
            config=self.config.to_dict(),
            **self._meta(),
            training={
                "step": self.step,
                "episode": self.episode,
                "updates": self.updates,
                "pretrained": self.pretrained,
                "wall_s": self.wall_s,
                "command": self.command or "",
                "resumed_with": list(self.resumed_with),
                "replay_size": len(self.replay),
                "demo_replay_size": len(self.demo_replay) if self.demo_replay is not None else 0,
                "agent_capacity": self.replay.storage.max_size,
                "target": target,
                "optimizer": self.optimizer.state_dict(),
                "exploration": self.exploration.state_dict(),
                "torch_rng": torch.get_rng_state(),
            },
        )

    def restore(self, checkpoint: dict[str, Any]) -> None:
        """Continue from a training checkpoint written by :meth:`save_training_checkpoint`."""
        state = checkpoint["training"]
        self.network.load_state_dict(checkpoint["state_dict"])
        target = self.loss.target_value_network_params
        for key, value in state["target"].items():
            target.get(tuple(key.split("."))).data.copy_(value)
        self.optimizer.load_state_dict(state["optimizer"])
        self.exploration.load_state_dict(state["exploration"])
        torch.set_rng_state(state["torch_rng"])
        self.step = int(state["step"])
        self.episode = int(state["episode"])
        self.updates = int(state["updates"])
        self.pretrained = bool(state["pretrained"])
        self.wall_s = float(state["wall_s"])
        resumed_by = self.command
        self.command = str(state.get("command", "")) or None
        self.resumed_with = [*state.get("resumed_with", []), resumed_by or ""]
        replay_dir = self.out / REPLAY_DIR
        for name, buffer, size in (
            ("agent", self.replay, int(state["replay_size"])),
            ("demo", self.demo_replay, int(state.get("demo_replay_size", 0))),
        ):
            if buffer is None or size == 0:
                continue
            if not (replay_dir / name).is_dir():
                raise TrainingError(f"{replay_dir / name}: replay dump missing; cannot resume")
            capacity = int(state.get(f"{name}_capacity", buffer.storage.max_size))
            stored = replay_buffer(capacity)
            stored.loads(replay_dir / name)
            if capacity == buffer.storage.max_size:
                buffer.loads(replay_dir / name)
            else:  # --steps raised the budget: a larger buffer with the same transitions
                buffer.extend(stored[: len(stored)])
        if len(self.replay) != int(state["replay_size"]):
            raise TrainingError(
                f"{replay_dir}: holds {len(self.replay)} transitions, the checkpoint "
                f"expects {state['replay_size']}"
            )
        if self.writer is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer.close()
            self.writer = SummaryWriter(str(self.out / TENSORBOARD_DIR), purge_step=self.step)

    def save_agent(self) -> Path:
        """The final agent checkpoint ``OUT/<algo>.pt`` and its ``OUT/<algo>.json``."""
        config = self.config
        path = save_checkpoint(
            self.out / f"{self.algo}.pt",
            agent=agent_target(self.algo),
            state_dict=self.network.state_dict(),
            config=config.to_dict(),
            **self._meta(),
            steps=self.step,
            updates=self.updates,
        )
        record = {
            "algorithm": self.algo,
            "title": self.spec.title,
            "command": self.command,
            "resumed_with": self.resumed_with,
            "config": config.to_dict(),
            "budget": {
                "agent_steps": self.step,
                "gradient_updates": self.updates,
                "demonstration_steps": getattr(config, "demo_steps", 0),
                "pretrain_updates": getattr(config, "pretrain_updates", 0),
                "episodes": self.episode,
            },
            "wall_s": round(self.wall_s, 1),
            "torch_threads": torch.get_num_threads(),
            "last_evaluation": {
                "episodes": config.eval_episodes,
                **{k: (v if math.isfinite(v) else None) for k, v in self.last_eval.items()},
            },
            "discrete_actions": self.actions.table(),
            "versions": _versions(),
        }
        path.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n", "utf-8")
        return path

    # ------------------------------------------------------------------ plumbing
    def _scalar(self, tag: str, value: float) -> None:
        if self.writer is not None:
            self.writer.add_scalar(tag, value, self.step)

    def _report(self, phase: str, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress(phase, done, total)

    def close(self) -> None:
        self.env.close()
        self.worlds = None
        if self.writer is not None:
            self.writer.close()


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("socialrow", "torch", "torchrl", "tensordict", "highway-env"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "?"
    return out
