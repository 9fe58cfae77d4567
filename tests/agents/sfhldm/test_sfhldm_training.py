"""``--quick`` training end to end, checkpoints that reproduce actions, refused checkpoints."""

from __future__ import annotations

import csv
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from socialrow.agents import AgentLoadError, load
from socialrow.agents.checkpoint import read_checkpoint
from socialrow.agents.sfhldm.agent import SFHLDMAgent
from socialrow.agents.sfhldm.cli import main, register
from socialrow.agents.sfhldm.config import from_dict, quick, to_dict
from socialrow.agents.sfhldm.train import TrainingError, train
from socialrow.envs import parallel_env


def test_quick_training_end_to_end(quick_run: tuple[Path, float, str]) -> None:
    out, _, output = quick_run
    assert "wrote" in output
    for name in ("sf-hldm.pt", "last.pt", "config.json", "episodes.csv", "generations.csv"):
        assert (out / name).is_file(), name
    assert any((out / "tb").iterdir())
    with (out / "generations.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["generation"]) for r in rows] == [1, 2]
    best = [float(r["fitness_best"]) for r in rows]
    assert best[1] >= best[0]
    with (out / "episodes.csv").open() as f:
        assert len(list(csv.DictReader(f))) >= 3
    # --quick is the tiny quick() budget (not a wall time: timings belong to bench/), and the
    # run stops at it: one round of the two worlds' decisions past 300 at most
    config = json.loads((out / "config.json").read_text())
    assert config == to_dict(quick("sf-hldm", seed=3))
    assert config["td3"]["steps"] == 300 and config["seed"] == 3
    checkpoint = read_checkpoint(out / "sf-hldm.pt")
    assert checkpoint["agent"] == "sf-hldm"
    worlds = config["num_worlds"] * config["n_agents"]
    assert 300 <= checkpoint["steps"] < 300 + worlds
    assert checkpoint["generations"] == 2


def _drive(agent: object, steps: int = 30) -> list[np.ndarray]:
    env = parallel_env(density="medium", n_agents=1, duration_s=10.0)
    observations, infos = env.reset(seed=11)
    agent.reset(seed=0)  # type: ignore[attr-defined]
    actions = []
    for _ in range(steps):
        if not env.agents:
            break
        action = agent.act(observations["vehicle_0"], infos["vehicle_0"])  # type: ignore[attr-defined]
        actions.append(np.concatenate([[action["maneuver"]], action["control"]]))
        observations, _, _, _, infos = env.step({"vehicle_0": action})
    return actions


def test_loaded_checkpoint_reproduces_the_same_actions(
    quick_run: tuple[Path, float, str], sfhldm_entry_points: None
) -> None:
    path = quick_run[0] / "sf-hldm.pt"
    first = _drive(load(str(path)))
    second = _drive(load(str(path)))
    direct = _drive(SFHLDMAgent(path))
    assert len(first) >= 10
    np.testing.assert_array_equal(np.array(first), np.array(second))
    np.testing.assert_array_equal(np.array(first), np.array(direct))
    # and the resumable state is a loadable agent too, with the same final weights
    np.testing.assert_array_equal(np.array(_drive(load(str(path.parent / "last.pt")))), first)


class Payload:
    """Pickled code inside a checkpoint: ``weights_only`` loading must refuse it."""

    def __reduce__(self) -> tuple:
        return (print, ("pwned",))


def test_corrupt_or_pickled_code_checkpoints_are_refused(
    tmp_path: Path, quick_run: tuple[Path, float, str], sfhldm_entry_points: None
) -> None:
    good = read_checkpoint(quick_run[0] / "sf-hldm.pt")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes((quick_run[0] / "sf-hldm.pt").read_bytes()[:200])
    pickled = tmp_path / "pickled.pt"
    torch.save({**good, "extra": Payload()}, pickled)
    wrong = tmp_path / "wrong.pt"
    torch.save({**good, "state_dict": {"head.0.weight": torch.zeros(2, 2)}}, wrong)
    foreign = tmp_path / "foreign.pt"
    torch.save({**good, "config": {"variant": "ddqn"}}, foreign)
    for path, reason in (
        (corrupt, "not a weights-only socialrow checkpoint"),
        (pickled, "not a weights-only socialrow checkpoint"),
        (wrong, "weights do not fit the network config"),
        (foreign, "not an SF-HLDM checkpoint"),
    ):
        with pytest.raises(AgentLoadError, match=reason) as info:
            load(str(path))
        assert "\n" not in str(info.value)
        with pytest.raises(ValueError):
            SFHLDMAgent(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        SFHLDMAgent(tmp_path / "missing.pt")


def test_resume_refuses_another_configuration_and_finished_runs_stop(
    quick_run: tuple[Path, float, str],
) -> None:
    out = quick_run[0]
    config = from_dict(json.loads((out / "config.json").read_text()))
    assert train(config, out, resume=True) == out / "sf-hldm.pt"  # nothing left to do
    with pytest.raises(TrainingError, match="different configuration"):
        train(quick(seed=4), out, resume=True)


def test_resume_may_extend_the_budget(tmp_path: Path, quick_run: tuple[Path, float, str]) -> None:
    out = tmp_path / "run"
    shutil.copytree(quick_run[0], out)
    config = from_dict(json.loads((out / "config.json").read_text()))
    longer = replace(config, td3=replace(config.td3, steps=config.td3.steps + 40))
    path = train(longer, out, resume=True)
    checkpoint = read_checkpoint(path)
    assert checkpoint["steps"] >= config.td3.steps + 40
    assert checkpoint["generations"] == config.ga.generations  # the GA is not redone
    assert json.loads((out / "config.json").read_text())["td3"]["steps"] == config.td3.steps + 40


def test_cli_refuses_bad_input(tmp_path: Path, quick_run: tuple[Path, float, str]) -> None:
    app = typer.Typer()
    register(app)
    result = CliRunner().invoke(app, ["sf-hldm", "--quick", "--out", str(quick_run[0])])
    assert result.exit_code == 2 and "--resume" in result.output
    assert main(["sf-hldm-e", "--quick", "--density", "jam", "--out", str(tmp_path)]) == 2
    assert main(["sf-hldm", "--population", "1"]) == 2


def test_config_round_trips_and_refuses_unknown_keys() -> None:
    config = quick("sf-hldm-s")
    assert from_dict(to_dict(config)) == config
    with pytest.raises(ValueError, match="unknown TD3Config field"):
        from_dict({**to_dict(config), "td3": {"stepz": 3}})
    with pytest.raises(ValueError, match="sf-hldm-s never uses the intention"):
        from_dict(
            {**to_dict(config), "network": {**to_dict(config)["network"], "use_intention": True}}
        )


def test_training_curve_png(tmp_path: Path, quick_run: tuple[Path, float, str]) -> None:
    from matplotlib.image import imread

    from socialrow.agents.sfhldm.curves import moving, plot_training_curves

    mean, std = moving(np.array([1.0, 3.0, 5.0]), window=2)
    np.testing.assert_allclose(mean, [1.0, 2.0, 4.0])
    np.testing.assert_allclose(std, [0.0, 1.0, 1.0])
    png = plot_training_curves({"SF-HLDM": quick_run[0]}, tmp_path / "curve.png", window=2)
    pixels = imread(png)
    assert pixels.shape[0] > 100 and pixels[..., :3].std() > 0.05  # not a blank image


def test_the_agent_decides_every_decision_steps_calls(quick_run: tuple[Path, float, str]) -> None:
    agent = SFHLDMAgent(quick_run[0] / "sf-hldm.pt")
    assert agent.network.decision_steps == 5
    asked: list[int] = []
    vector = agent.action_vector
    agent.action_vector = lambda obs: (asked.append(1), vector(obs))[1]  # type: ignore[method-assign]
    actions = _drive(agent, steps=12)
    assert len(asked) == 3  # steps 0, 5 and 10
    for k in range(1, 5):
        np.testing.assert_array_equal(actions[k], actions[0])


def test_checkpoints_that_predate_decisions_read_as_per_step_table1() -> None:
    from socialrow.agents.sfhldm.config import NetworkConfig, network_from_dict

    old = to_dict(NetworkConfig())
    del old["features"], old["decision_steps"]
    legacy = network_from_dict(old)
    assert (legacy.features, legacy.decision_steps) == ("table1", 1)
    assert legacy.observation_dim == 90 and NetworkConfig().observation_dim == 90 + 17


def test_batched_history_equals_one_history_per_vehicle() -> None:
    from socialrow.agents.sfhldm.history import (
        BatchedHistory,
        ObservationHistory,
        encode_observation,
    )

    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6, 3, 9, 10)).astype(np.float32)  # 6 decisions of 3 vehicles
    singles = [ObservationHistory(4, True, "lanes") for _ in range(3)]
    batch = BatchedHistory(3, 4, 90 + 17)
    batch.restart(np.arange(3), encode_observation(obs[0], True, "lanes"))
    for v in range(3):
        singles[v].push(obs[0, v])
    for t in range(1, 6):
        slots = np.array([0, 2]) if t % 2 else np.arange(3)  # vehicle 1 skips some decisions
        batch.rows[slots] = batch.pushed(slots, encode_observation(obs[t, slots], True, "lanes"))
        for v in slots:
            singles[v].push(obs[t, v])
        for v in range(3):
            np.testing.assert_array_equal(batch.rows[v], singles[v].rows)


def test_training_curve_keeps_episodes_that_end_together_and_drops_superseded_ones(
    tmp_path: Path,
) -> None:
    from socialrow.agents.sfhldm.curves import read_episodes

    rows = [(16, -60.0), (16, -61.0), (32, -30.0), (48, -20.0), (32, -25.0), (48, -10.0)]
    lines = ["step,episode,agent,return,steps,crashed,offroad,arrived"]
    lines += [f"{s},{k},world_{k}/vehicle_0,{r},1,0,0,0" for k, (s, r) in enumerate(rows)]
    (tmp_path / "episodes.csv").write_text("\n".join(lines) + "\n")
    steps, returns = read_episodes(tmp_path)
    # two worlds ended at step 16; a resume from step 16 redid 32 and 48
    assert steps.tolist() == [16, 16, 32, 48]
    assert returns.tolist() == [-60.0, -61.0, -25.0, -10.0]
