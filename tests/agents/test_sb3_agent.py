"""``--agent sb3:model.zip``: the stable-baselines3 adapter and the training example."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from socialrow.agents import Agent, AgentLoadError, load
from socialrow.agents.sb3 import SB3Agent
from socialrow.envs import flat_to_action, parallel_env
from socialrow.evaluate import agent_fingerprint

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "sb3_train.py"


def _untrained_ppo() -> PPO:
    env = gymnasium.make("socialrow/highway-v0", action="flat", duration_s=1.0)
    return PPO("MlpPolicy", env, n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]})


@pytest.fixture
def model_zip(tmp_path: Path) -> Path:
    path = tmp_path / "model.zip"
    _untrained_ppo().save(path)
    return path


def test_example_trains_and_evaluates_next_to_idm(tmp_path: Path) -> None:
    out = tmp_path / "run"
    flags = ["--timesteps", "64", "--episodes", "1", "--duration", "2", "--seed", "1"]
    done = subprocess.run(
        [sys.executable, str(EXAMPLE), *flags, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        env={**os.environ, "SDL_VIDEODRIVER": "dummy", "COLUMNS": "200"},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    model = out / "ppo_highway.zip"
    assert model.is_file()
    summary = json.loads((out / "evaluation" / "summary.json").read_text())
    assert sorted(row["agent"] for row in summary) == sorted([f"sb3:{model}", "idm"])
    assert all(row["n"] == 1 for row in summary)
    assert "idm" in done.stdout and "sb3:" in done.stdout  # the printed table


def test_load_gives_an_agent_that_acts_like_the_model(model_zip: Path) -> None:
    agent = load(f"sb3:{model_zip}")
    assert isinstance(agent, SB3Agent) and isinstance(agent, Agent)
    assert agent.algorithm == "PPO"
    env = parallel_env(duration_s=1.0)
    observations, infos = env.reset(seed=0)
    agent.reset(seed=0)
    action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
    assert env.action_space("vehicle_0").contains(action)
    flat, _ = PPO.load(model_zip, device="cpu").predict(
        observations["vehicle_0"], deterministic=True
    )
    expected = flat_to_action(flat)
    assert action["maneuver"] == expected["maneuver"]
    np.testing.assert_array_equal(action["control"], expected["control"])
    env.step({"vehicle_0": action})
    with pytest.raises(ValueError, match="shape"):
        agent.act(np.zeros((3, 10), np.float32), {})


def test_fingerprint_follows_the_weights(model_zip: Path) -> None:
    before = agent_fingerprint(load(f"sb3:{model_zip}"))
    assert agent_fingerprint(load(f"sb3:{model_zip}")) == before
    model = PPO.load(model_zip, device="cpu")
    with torch.no_grad():
        next(model.policy.parameters()).add_(1e-3)
    model.save(model_zip)
    assert agent_fingerprint(load(f"sb3:{model_zip}")) != before


def _one_line_error(spec: str) -> str:
    with pytest.raises(AgentLoadError) as caught:
        load(spec)
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_bad_files_are_one_line_errors(tmp_path: Path) -> None:
    assert "does not exist" in _one_line_error(f"sb3:{tmp_path / 'missing.zip'}")
    text = tmp_path / "notes.txt"
    text.write_text("not a model\n")
    assert "not a stable-baselines3 model" in _one_line_error(f"sb3:{text}")
    other_zip = tmp_path / "other.zip"
    with zipfile.ZipFile(other_zip, "w") as archive:
        archive.writestr("readme.txt", "hello")
    assert "not a stable-baselines3 model" in _one_line_error(f"sb3:{other_zip}")


def test_a_model_of_another_action_space_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "pendulum.zip"
    PPO("MlpPolicy", gymnasium.make("Pendulum-v1"), n_steps=16, batch_size=16).save(path)
    assert "action='flat'" in _one_line_error(f"sb3:{path}")
