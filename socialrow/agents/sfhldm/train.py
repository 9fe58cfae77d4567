"""Training SF-HLDM and its ablations: the GA, then TD3, on the PettingZoo highway env.

``train(config, out_dir)`` runs, in order:

1. **GA** (``sf-hldm``, ``sf-hldm-s``): ``config.ga.generations`` generations of
   :mod:`socialrow.agents.sfhldm.ga`; the best individual initialises TD3's actor and its target.
   ``sf-hldm-e`` skips it (TD3 from a random initialisation).
2. **TD3** for ``config.td3.steps`` agent transitions, one gradient update per transition once
   ``learning_starts`` transitions are stored. Every controlled vehicle of the training world
   follows the one shared policy (with exploration noise) and adds its transitions to the one
   buffer. With ``ga.erl_period_steps > 0`` the TD3 actor is injected into the population
   (replacing the worst) and one generation evolves every that many steps (interleaved ERL).

Written to ``out_dir``:

* ``<variant>.pt`` — the trained agent (weights-only; ``socialrow.agents.load`` reads it);
* ``last.pt`` — the resumable state, every ``checkpoint_period_s`` and at the end (also a
  loadable agent checkpoint). ``resume=True`` continues from it (the budgets ``td3.steps`` and
  ``ga.generations`` may change, nothing else): the GA from its last
  generation, TD3 from its last step with its weights, targets, optimizers and counters — the
  **replay buffer is not saved**: it is refilled from the resumed policy, and updates restart
  once ``learning_starts`` transitions are stored again;
* ``episodes.csv`` — every training episode (the learning curve), ``evaluations.csv`` — the
  evaluation episodes' Table IV metrics, ``generations.csv`` — fitness per generation;
* ``tb/`` — TensorBoard scalars: ``train/episode_reward``, ``train/loss_qvalue``,
  ``train/loss_actor``, ``ga/fitness_best``, ``ga/fitness_mean`` (and the best's terms),
  ``eval/<metric>`` and ``perf/env_steps_per_s``, ``perf/updates_per_s``;
* ``config.json`` — the configuration.

The library never prints; pass ``progress(stage, done, total)`` to follow it.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from socialrow.agents.checkpoint import read_checkpoint, save_checkpoint
from socialrow.agents.decisions import hold_decision as hold_vector_decision
from socialrow.agents.sfhldm.config import TrainConfig, to_dict
from socialrow.agents.sfhldm.fitness import TERMS
from socialrow.agents.sfhldm.ga import EnvFitness, Evolution, make_evolution
from socialrow.agents.sfhldm.history import BatchedHistory, encode_observation
from socialrow.agents.sfhldm.networks import Actor, decode_action
from socialrow.agents.sfhldm.rollout import (
    EpisodeResult,
    attach_intention,
    attach_intention_per_world,
    policy_of,
    resolve_intention,
    run_episodes,
)
from socialrow.agents.sfhldm.td3 import TD3
from socialrow.journal import repair_tail

ProgressCallback = Callable[[str, int, int], None]
"""``progress(stage, done, total)`` with stage ``"ga"`` (generations) or ``"td3"`` (steps)."""

LAST = "last.pt"
EVAL_METRICS: tuple[str, ...] = (
    "avg_speed_mps",
    "avg_abs_accel_mps2",
    "avg_abs_yaw_rate_radps",
    "min_thw_s",
    "row_violations",
    "lane_changes",
    "min_ttc_s",
    "collisions",
    "offroad",
    "arrived",
)
"""Table IV metrics logged for the evaluation episodes."""


BUDGET_FIELDS = frozenset(
    {
        "td3.steps",
        "ga.generations",
        "eval_period_steps",
        "checkpoint_period_s",
        "log_period_steps",
        "ga.num_actors",
    }
)
"""Fields a resumed run may change: how long it trains, how often it logs and where fitness runs
(``ga.num_actors``: in-process or on Ray actors, the same fitness either way), not what."""


class TrainingError(ValueError):
    """Bad training input (one-line message), e.g. a resume from a different configuration."""


def _changed_fields(old: Any, new: Any, prefix: str = "") -> set[str]:
    """Dotted names of the leaves that differ between two nested config dicts."""
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return set() if old == new else {prefix or "config"}
    out: set[str] = set()
    for key in set(old) | set(new):
        name = f"{prefix}.{key}" if prefix else str(key)
        if key not in old or key not in new:
            out.add(name)
        else:
            out |= _changed_fields(old[key], new[key], name)
    return out


def agent_checkpoint_config(config: TrainConfig, intention: Path | None) -> dict[str, Any]:
    """The ``config`` entry of an SF-HLDM agent checkpoint."""
    return {
        "variant": config.variant,
        "network": to_dict(config.network),
        "train": to_dict(config),
        "intention_checkpoint": intention.name if intention is not None else None,
    }


class _CsvLog:
    """Append rows to a CSV file (header written once).

    A resumed run appends to the log of the run it resumes; a last row torn by a killed run is
    cut away first (:func:`socialrow.journal.repair_tail`) so that the next row starts on a
    line of its own (the torn row's step is redone after the checkpoint anyway).
    """

    def __init__(self, path: Path, columns: tuple[str, ...]) -> None:
        self.path = path
        self.columns = columns
        repair_tail(path)
        if not path.exists() or path.stat().st_size == 0:
            with path.open("w", newline="") as f:
                csv.writer(f).writerow(columns)

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([row.get(c, "") for c in self.columns])


class _Trainer:
    def __init__(
        self, config: TrainConfig, out_dir: Path, progress: ProgressCallback | None, resume: bool
    ) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.config = config
        self.out = out_dir
        self.progress = progress or (lambda stage, done, total: None)
        net = config.network
        self.intention = (
            resolve_intention(config.intention_checkpoint) if net.use_intention else None
        )
        self.state: dict[str, Any] = {}
        if resume and (out_dir / LAST).is_file():
            checkpoint = read_checkpoint(out_dir / LAST)
            saved = checkpoint["config"].get("train")
            changed = _changed_fields(saved, to_dict(config))
            if changed - BUDGET_FIELDS:
                raise TrainingError(
                    f"{out_dir / LAST} was written by a different configuration "
                    f"({', '.join(sorted(changed - BUDGET_FIELDS))} differ); resume with the "
                    "same options (only the budgets --steps/--generations may change) or use "
                    "another --out"
                )
            self.state = checkpoint["train_state"]
        (out_dir / "config.json").write_text(json.dumps(to_dict(config), indent=2) + "\n")
        self.writer = SummaryWriter(str(out_dir / "tb"))
        self.episodes_log = _CsvLog(
            out_dir / "episodes.csv",
            ("step", "episode", "agent", "return", "steps", "crashed", "offroad", "arrived"),
        )
        self.eval_log = _CsvLog(out_dir / "evaluations.csv", ("step", "return", *EVAL_METRICS))
        self.gen_log = _CsvLog(
            out_dir / "generations.csv",
            ("generation", "fitness_best", "fitness_mean", *(f"best_{t}" for t in TERMS)),
        )
        self.actor = Actor(net)
        self.evolution: Evolution | None = None
        self.last_save = time.monotonic()

    # ------------------------------------------------------------------ checkpoints
    def save(self, td3: TD3 | None, extra: dict[str, Any]) -> None:
        state = {**self.state, **extra}
        if self.evolution is not None:
            state["ga"] = self.evolution.state_dict()
        if td3 is not None:
            state["td3"] = td3.state_dict()
        self.state = state
        save_checkpoint(
            self.out / LAST,
            agent=self.config.variant,
            state_dict=self.actor.state_dict(),
            config=agent_checkpoint_config(self.config, self.intention),
            train_state=state,
        )
        self.last_save = time.monotonic()

    # ------------------------------------------------------------------ GA
    def run_ga(self) -> None:
        cfg = self.config
        fitness_fn = EnvFitness(
            cfg.env_options(),
            cfg.network,
            cfg.ga,
            str(self.intention) if self.intention is not None else None,
        )
        self.evolution = make_evolution(cfg.network, cfg.ga, fitness_fn, seed=cfg.seed)
        if "ga" in self.state:
            self.evolution.load_state_dict(self.state["ga"])
        total = cfg.ga.generations
        self.progress("ga", self.evolution.generation, total)
        while self.evolution.generation < total:
            stats = self.evolution.step()
            self._log_generation(stats)
            self.progress("ga", self.evolution.generation, total)
            self.save(None, {})
        self.evolution.best_actor_state(self.actor)
        self.save(None, {"ga_done": True})

    def _log_generation(self, stats: dict[str, float]) -> None:
        assert self.evolution is not None
        gen = self.evolution.generation
        for key, value in stats.items():
            if math.isfinite(value):
                self.writer.add_scalar(f"ga/{key}", value, gen)
        self.gen_log.write({"generation": gen, **stats})

    # ------------------------------------------------------------------ TD3
    def run_td3(self) -> None:
        from socialrow.envs import parallel_env, vector_env

        cfg, tcfg, net = self.config, self.config.td3, self.config.network
        td3 = TD3(net, tcfg, actor=self.actor, total_updates=self._total_updates())
        generator = torch.Generator().manual_seed(cfg.seed + 1)
        step = int(self.state.get("step", 0))
        episode = int(self.state.get("episode", 0))
        if "td3" in self.state:
            td3.load_state_dict(self.state["td3"])
            generator.set_state(self.state["noise_rng"])
        else:
            td3.load_actor_weights(self.actor.state_dict())  # the GA's best, target included
        options = cfg.env_options()
        worlds = vector_env(
            num_worlds=cfg.num_worlds,
            seed=cfg.seed * 1_000_003 + episode,
            **options,
        )
        if self.intention is not None:
            attach_intention_per_world(worlds, self.intention)
        eval_env = parallel_env(**{**options, "n_agents": 1})
        attach_intention(eval_env, self.intention)
        next_eval = (
            (step // cfg.eval_period_steps + 1) * cfg.eval_period_steps
            if cfg.eval_period_steps
            else math.inf
        )
        next_erl = (
            (step // cfg.ga.erl_period_steps + 1) * cfg.ga.erl_period_steps
            if cfg.ga.erl_period_steps and self.evolution is not None
            else math.inf
        )
        next_log = step + cfg.log_period_steps
        env_time = update_time = 0.0
        env_steps = updates = 0
        credit = 0.0
        losses: dict[str, list[float]] = {}
        n_worlds, n_agents = cfg.num_worlds, cfg.n_agents
        n_slots = n_worlds * n_agents
        encode = self._encoder()
        observations, _ = worlds.reset()
        history = BatchedHistory(n_slots, net.history_length, net.observation_dim)
        history.restart(
            np.arange(n_slots), encode(observations.reshape(n_slots, *observations.shape[2:]))
        )
        alive = np.ones(n_slots, dtype=bool)
        returns = np.zeros(n_slots)
        lengths = np.zeros(n_slots, dtype=np.int64)
        self.progress("td3", step, tcfg.steps)
        while step < tcfg.steps:
            slots = np.nonzero(alive)[0]
            before = history.rows[slots]
            action = td3.act(before, noise=tcfg.exploration_noise, generator=generator)
            maneuver, control = decode_action(torch.as_tensor(action))
            full_maneuver = np.ones(n_slots, dtype=np.int64)
            full_control = np.zeros((n_slots, 2))
            full_maneuver[slots] = maneuver.numpy()
            full_control[slots] = control.numpy()
            t0 = time.perf_counter()
            held = hold_vector_decision(
                worlds,
                full_maneuver.reshape(n_worlds, n_agents),
                full_control.reshape(n_worlds, n_agents, 2),
                net.decision_steps,
                active=alive.reshape(n_worlds, n_agents),
            )
            env_time += time.perf_counter() - t0
            env_steps += net.decision_steps
            per_slot = {
                key: getattr(held, key).reshape(n_slots)
                for key in (
                    "reward",
                    "ended",
                    "terminated",
                    "truncated",
                    "crashed",
                    "offroad",
                    "arrived",
                )
            }
            flat = held.observations.reshape(n_slots, *held.observations.shape[2:])
            last = held.last_observations.reshape(flat.shape)
            reward = per_slot["reward"]
            after = history.pushed(slots, encode(last[slots]))
            td3.extend(
                before,
                action,
                reward[slots],
                after,
                per_slot["terminated"][slots],
                per_slot["truncated"][slots],
            )
            history.rows[slots] = after
            returns[slots] += reward[slots]
            lengths[slots] += 1
            step += len(slots)
            for slot in np.nonzero(per_slot["ended"])[0]:
                self._log_episode(
                    step,
                    episode,
                    f"world_{slot // n_agents}/vehicle_{slot % n_agents}",
                    float(returns[slot]),
                    int(lengths[slot]),
                    {k: bool(per_slot[k][slot]) for k in ("crashed", "offroad", "arrived")},
                )
                episode += 1
            alive &= ~per_slot["ended"]
            fresh = np.repeat(held.restarted, n_agents)
            if fresh.any():
                slots_fresh = np.nonzero(fresh)[0]
                history.restart(slots_fresh, encode(flat[slots_fresh]))
                alive[slots_fresh] = True
                returns[slots_fresh] = 0.0
                lengths[slots_fresh] = 0
            if len(td3) >= max(tcfg.learning_starts, tcfg.batch_size):
                credit += len(slots) / tcfg.train_every
                t0 = time.perf_counter()
                while credit >= 1.0:
                    credit -= 1.0
                    for key, value in td3.update().items():
                        losses.setdefault(key, []).append(value)
                    updates += 1
                update_time += time.perf_counter() - t0
            if step >= next_log:
                next_log = step + cfg.log_period_steps
                for key, values in losses.items():
                    self.writer.add_scalar(f"train/{key}", float(np.mean(values)), step)
                losses = {}
                if env_time > 0:
                    self.writer.add_scalar(
                        "perf/env_steps_per_s", env_steps * n_worlds / env_time, step
                    )
                if update_time > 0:
                    self.writer.add_scalar("perf/updates_per_s", updates / update_time, step)
            if step >= next_erl:
                next_erl += cfg.ga.erl_period_steps
                assert self.evolution is not None
                fit = self.evolution.inject(td3.actor)
                self.writer.add_scalar("ga/injected_fitness", fit, step)
                self._log_generation(self.evolution.step())
            if step >= next_eval:
                next_eval += cfg.eval_period_steps
                self._evaluate(eval_env, step)
            self.progress("td3", min(step, tcfg.steps), tcfg.steps)
            if time.monotonic() - self.last_save >= cfg.checkpoint_period_s:
                self.save(
                    td3,
                    self._counters(
                        step,
                        episode,
                        generator,
                        env_steps * n_worlds,
                        env_time,
                        updates,
                        update_time,
                    ),
                )
        self.save(
            td3,
            self._counters(
                step, episode, generator, env_steps * n_worlds, env_time, updates, update_time
            ),
        )
        self.state["td3_done"] = True
        eval_env.close()

    def _total_updates(self) -> int:
        """Gradient updates over the whole TD3 budget (the learning rates anneal over them)."""
        tcfg = self.config.td3
        return max(1, math.ceil(tcfg.steps / tcfg.train_every))

    def _encoder(self) -> Callable[[np.ndarray], np.ndarray]:
        net = self.config.network
        return lambda obs: encode_observation(obs, net.use_intention, net.features)

    def _counters(
        self,
        step: int,
        episode: int,
        generator: torch.Generator,
        env_steps: int,
        env_time: float,
        updates: int,
        update_time: float,
    ) -> dict[str, Any]:
        return {
            "step": step,
            "episode": episode + 1,  # a resumed run starts a fresh episode
            "noise_rng": generator.get_state(),
            "env_steps_per_s": env_steps / env_time if env_time else None,
            "updates_per_s": updates / update_time if update_time else None,
        }

    def _log_episode(
        self, step: int, episode: int, agent: str, ret: float, length: int, info: dict[str, Any]
    ) -> None:
        self.writer.add_scalar("train/episode_reward", ret, step)
        self.writer.add_scalar("train/episode_length", length, step)
        self.episodes_log.write(
            {
                "step": step,
                "episode": episode,
                "agent": agent,
                "return": f"{ret:.4f}",
                "steps": length,
                "crashed": int(bool(info["crashed"])),
                "offroad": int(bool(info["offroad"])),
                "arrived": int(bool(info["arrived"])),
            }
        )

    def _evaluate(self, env: Any, step: int) -> list[EpisodeResult]:
        cfg = self.config
        if cfg.eval_episodes == 0:
            return []
        seeds = range(cfg.eval_seed, cfg.eval_seed + cfg.eval_episodes)
        results = run_episodes(env, policy_of(self.actor), seeds, cfg.network)
        row: dict[str, Any] = {
            "step": step,
            "return": float(np.mean([r.sce_return for r in results])),
        }
        self.writer.add_scalar("eval/episode_reward", row["return"], step)
        for name in EVAL_METRICS:
            values = [r.metrics[name] for r in results if math.isfinite(r.metrics[name])]
            value = float(np.mean(values)) if values else math.nan
            row[name] = value
            if math.isfinite(value):
                self.writer.add_scalar(f"eval/{name}", value, step)
        self.eval_log.write(row)
        return results

    # ------------------------------------------------------------------ run
    def run(self) -> Path:
        cfg = self.config
        try:
            if cfg.uses_ga and not self.state.get("ga_done"):
                self.run_ga()
            elif cfg.uses_ga or "td3" in self.state:
                self.actor.load_state_dict(read_checkpoint(self.out / LAST)["state_dict"])
                if cfg.uses_ga and cfg.ga.erl_period_steps:
                    self.evolution = make_evolution(
                        cfg.network,
                        cfg.ga,
                        EnvFitness(
                            cfg.env_options(),
                            cfg.network,
                            cfg.ga,
                            str(self.intention) if self.intention is not None else None,
                        ),
                        seed=cfg.seed,
                    )
                    self.evolution.load_state_dict(self.state["ga"])
            if not self.state.get("td3_done"):
                self.run_td3()
        finally:
            self.writer.close()
        path = self.out / f"{cfg.variant}.pt"
        save_checkpoint(
            path,
            agent=cfg.variant,
            state_dict=self.actor.state_dict(),
            config=agent_checkpoint_config(cfg, self.intention),
            steps=int(self.state.get("step", 0)),
            generations=int(self.state.get("ga", {}).get("generation", 0)),
            env_steps_per_s=self.state.get("env_steps_per_s"),
            updates_per_s=self.state.get("updates_per_s"),
        )
        return path


def train(
    config: TrainConfig,
    out_dir: Path | str,
    progress: ProgressCallback | None = None,
    resume: bool = False,
) -> Path:
    """Train ``config.variant`` and return the path of the trained agent checkpoint.

    Args:
        config: the run's configuration (:func:`~socialrow.agents.sfhldm.config.table_ii` for
            the paper's).
        out_dir: output directory (created); see the module docstring for its contents.
        progress: called with ``(stage, done, total)`` as the GA and TD3 advance.
        resume: continue from ``out_dir/last.pt`` when it exists: same configuration, except
            the budgets in :data:`BUDGET_FIELDS` (e.g. more or fewer TD3 steps or generations;
            the learning rates then anneal over the new ``td3.steps``).

    Returns:
        ``out_dir/<variant>.pt``.

    Raises:
        TrainingError: ``resume`` with a ``last.pt`` of another configuration.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with torch.random.fork_rng():
        torch.manual_seed(config.seed)
        return _Trainer(config, out, progress, resume).run()
