"""Entry points: the built-in baselines, the example plugin package, a broken plugin.

A plugin is made visible to ``importlib.metadata`` without pip: a generated
``*.dist-info`` directory (METADATA + entry_points.txt) on a temporary ``sys.path`` entry.
"""

from __future__ import annotations

import json
import sys
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from socialrow import cli  # imported at collection: its dependencies seed `random` on import
from socialrow.agents import Agent, load, registered
from socialrow.agents.baselines import AGENT_CLASSES, ALGORITHMS, shipped_checkpoint
from socialrow.agents.registry import check
from socialrow.envs import parallel_env

EXAMPLE = Path(__file__).resolve().parents[3] / "examples" / "custom_agent"


def _write_dist(root: Path, name: str, version: str, entry_points: dict[str, str]) -> None:
    info = root / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n", "utf-8"
    )
    lines = ["[socialrow.agents]", *(f"{k} = {v}" for k, v in entry_points.items())]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n", "utf-8")


@pytest.fixture
def example_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, str]]:
    """The example package 'installed' from its own pyproject.toml's entry points."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text("utf-8"))["project"]
    entry_points = project["entry-points"]["socialrow.agents"]
    _write_dist(tmp_path / "site", project["name"], project["version"], entry_points)
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.syspath_prepend(str(EXAMPLE / "src"))
    yield entry_points
    sys.modules.pop("socialrow_cautious", None)


@pytest.fixture
def broken_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    entry_points = {"broken-plugin": "socialrow_no_such_module_xyz:Agent"}
    _write_dist(tmp_path / "broken", "broken-plugin", "0.0.1", entry_points)
    monkeypatch.syspath_prepend(str(tmp_path / "broken"))


def test_builtin_baselines_resolve_through_the_installed_entry_points() -> None:
    entries = registered()
    missing = [name for name in ALGORITHMS if name not in entries]
    assert not missing, (
        f"entry points {missing} are not in the installed metadata: pyproject.toml's "
        '[project.entry-points."socialrow.agents"] lists them; reinstall (pip install -e .)'
    )
    for name, cls in AGENT_CLASSES.items():
        assert entries[name].target == f"socialrow.agents.baselines:{cls.__name__}"
        assert entries[name].distribution.startswith("socialrow ")
        assert check(name) is None
        assert type(load(name)) is cls


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_shipped_checkpoints_load_and_drive(name: str) -> None:
    path = shipped_checkpoint(name)
    assert path.is_file(), f"socialrow/checkpoints/{name}.pt is not shipped"
    assert path.stat().st_size < 1_000_000
    record = json.loads(path.with_suffix(".json").read_text("utf-8"))
    assert record["algorithm"] == name
    assert record["command"].startswith(f"socialrow train {name} ")
    assert record["budget"]["agent_steps"] > 0
    agent = AGENT_CLASSES[name]()  # the no-argument constructor loads the shipped file
    again = load(str(path))
    assert type(again) is AGENT_CLASSES[name]
    env = parallel_env(n_agents=1, duration_s=1.0)
    observations, infos = env.reset(seed=0)
    action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
    assert action["maneuver"] in (0, 1, 2)
    assert env.action_space("vehicle_0").contains(action)
    np.testing.assert_array_equal(
        agent.q_values(observations["vehicle_0"]), again.q_values(observations["vehicle_0"])
    )


def test_example_plugin_is_registered_once_on_the_path(example_plugin: dict[str, str]) -> None:
    entries = registered()
    assert {"cautious", "lane-keeper", "idm"} <= set(entries)
    assert entries["cautious"].distribution == "socialrow-cautious 0.1.0"
    assert entries["cautious"].target == example_plugin["cautious"]
    assert check("cautious") is None and check("lane-keeper") is None
    for name in ("cautious", "lane-keeper"):
        agent = load(name)
        assert isinstance(agent, Agent)
        env = parallel_env(n_agents=1, duration_s=1.0)
        observations, infos = env.reset(seed=1)
        agent.reset(seed=1)
        while env.agents:
            action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
            assert env.action_space("vehicle_0").contains(action)
            observations, _, _, _, infos = env.step({"vehicle_0": action})


def test_agents_listing_includes_the_example_plugin(
    example_plugin: dict[str, str],
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(cli.console, "width", 200, raising=False)
    assert cli.main(["agents"]) == 0
    out = capsys.readouterr().out
    assert "cautious" in out and "lane-keeper" in out and "socialrow-cautious" in out


def test_module_class_path_needs_no_registration(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLE / "src"))
    try:
        agent = load("socialrow_cautious:LaneKeeperAgent")
        assert type(agent).__name__ == "LaneKeeperAgent"
        assert "lane-keeper" not in registered()
    finally:
        sys.modules.pop("socialrow_cautious", None)


def test_broken_plugin_is_reported_while_the_others_load(
    broken_plugin: None, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert "broken-plugin" in registered()
    error = check("broken-plugin")
    assert error is not None
    assert "broken-plugin" in error and "ModuleNotFoundError" in error
    assert "socialrow_no_such_module_xyz" in error
    assert check("idm") is None
    assert isinstance(load("idm"), Agent)
    monkeypatch.setattr(cli.console, "width", 300, raising=False)
    assert cli.main(["agents"]) == 0
    out = capsys.readouterr().out
    assert "broken-plugin" in out and "ModuleNotFoundError" in out
    assert "idm" in out
