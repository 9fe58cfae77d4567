"""Tiny-budget training of every baseline through the CLI, in-process (``main(argv)``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from socialrow.agents import load
from socialrow.agents.baselines import AGENT_CLASSES, ALGORITHMS, DQNConfig, TrainingError, train
from socialrow.agents.baselines.cli import main
from socialrow.agents.baselines.demonstrations import stream_seed
from socialrow.agents.baselines.training import EVAL_STREAM, latest_checkpoint
from socialrow.envs import parallel_env

ALGOS = list(ALGORITHMS)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each baseline trained once with ``--quick`` (160 agent steps, 5 s episodes)."""
    root = tmp_path_factory.mktemp("baselines")
    out = {}
    for algo in ALGOS:
        assert main([algo, "--quick", "--out", str(root / algo)]) == 0
        out[algo] = root / algo
    return out


@pytest.mark.parametrize("algo", ALGOS)
def test_quick_training_writes_a_loadable_agent(runs: dict[str, Path], algo: str) -> None:
    out = runs[algo]
    record = json.loads((out / f"{algo}.json").read_text("utf-8"))
    assert (
        record["command"]
        == f"socialrow train {algo} --density medium --seed 0 --out {out} --quick --threads 1"
    )
    assert record["budget"]["agent_steps"] == 160
    assert record["budget"]["gradient_updates"] > 50
    demos = ALGORITHMS[algo].demonstrations != "none"
    assert record["budget"]["demonstration_steps"] == (60 if demos else 0)
    assert record["config"] == ALGORITHMS[algo].config.quick().to_dict()
    assert len(record["discrete_actions"]) == 7  # LANE_ACTIONS
    assert (out / f"{algo}.pt").stat().st_size < 200_000
    assert latest_checkpoint(out) is not None
    assert type(load(str(out / f"{algo}.pt"))) is AGENT_CLASSES[algo]


@pytest.mark.parametrize("algo", ALGOS)
def test_checkpoint_round_trip_reproduces_the_greedy_evaluation(
    runs: dict[str, Path], algo: str
) -> None:
    """The loaded agent drives the last in-training evaluation episode exactly as trained."""
    record = json.loads((runs[algo] / f"{algo}.json").read_text("utf-8"))
    agent = load(str(runs[algo] / f"{algo}.pt"))
    env = parallel_env(density=100.0, n_agents=1, duration_s=5.0)
    observations, infos = env.reset(seed=stream_seed(0, EVAL_STREAM, 0))
    total = 0.0
    while env.agents:
        action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
        observations, rewards, _, _, infos = env.step({"vehicle_0": action})
        total += rewards["vehicle_0"]
    metrics = env.episode_metrics["vehicle_0"].as_dict()
    evaluation = record["last_evaluation"]
    assert total == pytest.approx(evaluation["return"], rel=1e-9, abs=1e-9)
    for key in ("avg_speed_mps", "avg_abs_accel_mps2", "lane_changes", "collisions"):
        assert metrics[key] == pytest.approx(evaluation[key], rel=1e-9, abs=1e-9)
    # the newest training checkpoint holds the same weights
    from_training = load(str(latest_checkpoint(runs[algo])))
    q_final = agent.q_values(observations["vehicle_0"])  # type: ignore[attr-defined]
    torch.testing.assert_close(
        torch.from_numpy(from_training.q_values(observations["vehicle_0"])),  # type: ignore[attr-defined]
        torch.from_numpy(q_final),
    )


def test_training_twice_with_one_seed_gives_the_same_weights(
    runs: dict[str, Path], tmp_path: Path
) -> None:
    again = train("ddqn", DQNConfig.quick(), tmp_path / "again", tensorboard=False)
    first = torch.load(runs["ddqn"] / "ddqn.pt", weights_only=True)["state_dict"]
    second = torch.load(again, weights_only=True)["state_dict"]
    assert first.keys() == second.keys()
    for key in first:
        torch.testing.assert_close(first[key], second[key], rtol=0, atol=0)


def test_resume_continues_from_the_last_checkpoint(runs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "dqfd"
    shutil.copytree(runs["dqfd"], out)
    before = json.loads((out / "dqfd.json").read_text("utf-8"))["budget"]["gradient_updates"]
    assert main(["dqfd", "--resume", "--steps", "200", "--out", str(out)]) == 0
    record = json.loads((out / "dqfd.json").read_text("utf-8"))
    assert record["budget"]["agent_steps"] == 200
    assert record["budget"]["gradient_updates"] == before + 40  # one update per new step
    assert record["command"].endswith("--quick --threads 1")  # the original command
    assert len(record["resumed_with"]) == 1 and "--resume" in record["resumed_with"][0]
    assert record["config"]["steps"] == 200 and record["config"]["demo_steps"] == 60
    assert latest_checkpoint(out).name == "step_000200.pt"  # type: ignore[union-attr]


def test_tensorboard_scalars(runs: dict[str, Path]) -> None:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    def tags(algo: str) -> set[str]:
        events = EventAccumulator(str(runs[algo] / "tensorboard"))
        events.Reload()
        return set(events.Tags()["scalars"])

    common = {
        "train/episode_return",
        "train/epsilon",
        "loss/td",
        "eval/return",
        "eval/avg_speed_mps",
        "eval/row_violations",
        "eval/min_thw_s",
    }
    assert common <= tags("ddqn")
    assert common | {"pretrain/margin", "pretrain/n_step", "loss/margin", "loss/l2"} <= tags("dqfd")
    assert common | {"pretrain/bc"} <= tags("bc-d3qn")


def test_bad_input_exits_with_code_2(runs: dict[str, Path], tmp_path: Path) -> None:
    assert main(["ddqn", "--quick", "--out", str(runs["ddqn"])]) == 2  # would overwrite a run
    assert main(["ddqn", "--resume", "--out", str(tmp_path / "empty")]) == 2
    assert main(["ddqn", "--quick", "--density", "jammed", "--out", str(tmp_path / "x")]) == 2
    assert main(["ddqn", "--quick", "--steps", "-1", "--out", str(tmp_path / "y")]) == 2
    assert main(["dqfd", "--quick", "--demo-steps", "0", "--out", str(tmp_path / "z")]) == 2
    assert main(["ddqn", "--demo-steps", "10"]) == 2  # not an option of ddqn
    with pytest.raises(TrainingError, match="takes a DQfDConfig"):
        train("dqfd", DQNConfig.quick(), tmp_path / "w")


def test_the_agent_decides_every_decision_steps_calls(runs: dict[str, Path]) -> None:
    agent = load(str(runs["ddqn"] / "ddqn.pt"))
    assert agent.config.decision_steps == 5  # type: ignore[attr-defined]
    asked: list[int] = []
    q_values = agent.q_values  # type: ignore[attr-defined]
    agent.q_values = lambda obs: (asked.append(1), q_values(obs))[1]  # type: ignore[attr-defined]
    env = parallel_env(density=100.0, n_agents=1, duration_s=5.0)
    observations, infos = env.reset(seed=1)
    agent.reset(seed=0)
    actions = []
    for _ in range(12):
        actions.append(agent.act(observations["vehicle_0"], infos["vehicle_0"]))
        observations, _, _, _, infos = env.step({"vehicle_0": actions[-1]})
    assert len(asked) == 3  # at steps 0, 5 and 10
    assert all(a is actions[0] for a in actions[:5]) and actions[5] is not actions[4]
    agent.reset(seed=0)
    agent.act(observations["vehicle_0"], infos["vehicle_0"])
    assert len(asked) == 4  # a new episode decides at once
