"""The Ray backend (issue 18): the same episodes, journal and summaries as the local one, and
the same GA generations with fitness on evotorch's Ray actors.

One small local Ray (2 CPUs, no dashboard) serves the whole module. Its workers find
``ray_fault_agent`` (beside this file) on their ``PYTHONPATH`` and the fault marker folder in
their environment; this process has neither variable, so the same agent drives cleanly here.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import torch

from socialrow.cli import main
from socialrow.evaluate import (
    EPISODES_FILE,
    RAY_MISSING,
    AgentSpec,
    EvaluationError,
    EvaluationPlan,
    connect_ray,
    evaluate,
)

ray = pytest.importorskip("ray")  # in the test extra; skipped only where the extra is missing

TESTS_DIR = Path(__file__).resolve().parent
FAULT_DIR_ENV = "SOCIALROW_TEST_FAULT_DIR"  # ray_fault_agent.FAULT_DIR_ENV
SUMMARIES = ("summary.csv", "summary.json", "summary.md")


@pytest.fixture(scope="module")
def fault_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A local Ray for the module; yields the folder of the fault agent's markers."""
    folder = tmp_path_factory.mktemp("faults")
    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH")) if p)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": path, FAULT_DIR_ENV: str(folder)}},
    )
    yield folder
    ray.shutdown()


def short_plan(*agents: str, episodes: int = 3) -> EvaluationPlan:
    """2-s episodes at low density: a few seconds each."""
    return EvaluationPlan(
        agents=tuple(AgentSpec.parse(a) for a in agents),
        densities=(60.0,),
        episodes=episodes,
        seed=7,
        env_options={"duration_s": 2.0},
    )


def journal_lines(out: Path) -> tuple[str, list[dict[str, Any]]]:
    """The journal's header line and its records (in file order)."""
    header, *lines = (out / EPISODES_FILE).read_text().splitlines()
    return header, [json.loads(line) for line in lines]


def assert_same_outputs(a: Path, b: Path) -> None:
    """Byte-identical summaries and header, the same set of records."""
    for name in SUMMARIES:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    header_a, records_a = journal_lines(a)
    header_b, records_b = journal_lines(b)
    assert header_a == header_b
    canon = sorted(json.dumps(r, sort_keys=True) for r in records_a)
    assert canon == sorted(json.dumps(r, sort_keys=True) for r in records_b)


def test_ray_and_local_give_byte_identical_summaries(
    fault_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("socialrow.evaluate.RAY_IN_FLIGHT", 2)  # 3 episodes: one waits its turn
    plan = short_plan("idm", "aggressive")
    rows_local = evaluate(plan, tmp_path / "local", workers=1)
    rows_ray = evaluate(plan, tmp_path / "ray", workers=2, backend="ray")
    assert rows_ray == rows_local
    assert_same_outputs(tmp_path / "local", tmp_path / "ray")
    assert ray.is_initialized()  # the module's Ray was used, not shut down


def test_a_dying_worker_is_retried_and_every_episode_is_there_once(
    fault_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(TESTS_DIR))
    monkeypatch.delenv(FAULT_DIR_ENV, raising=False)  # never kill this process
    plan = short_plan("ray_fault_agent:FaultAgent", episodes=2)
    evaluate(plan, tmp_path / "clean", workers=1)
    evaluate(plan, tmp_path / "ray", backend="ray")
    # each episode's first attempt killed its worker (one marker per episode's reset seed)
    assert len(list(fault_dir.glob("died-*"))) == plan.episodes
    _, records = journal_lines(tmp_path / "ray")
    keys = [r["key"] for r in records]
    assert sorted(keys) == sorted(job.key for job in plan.jobs())  # each exactly once
    assert_same_outputs(tmp_path / "clean", tmp_path / "ray")
    before = (tmp_path / "ray" / EPISODES_FILE).read_bytes()
    evaluate(plan, tmp_path / "ray", backend="ray")  # a resume finds everything done
    assert (tmp_path / "ray" / EPISODES_FILE).read_bytes() == before


def test_without_ray_the_backend_says_how_to_install_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(EvaluationError) as caught:
        evaluate(short_plan("idm", episodes=1), tmp_path / "lib", backend="ray")
    assert str(caught.value) == RAY_MISSING
    assert not (tmp_path / "lib").exists()
    argv = ["evaluate", "--backend", "ray", "--episodes", "1", "--out", str(tmp_path / "cli")]
    assert main(argv) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert lines == [f"error: {RAY_MISSING}"]


def test_an_address_where_nothing_listens_is_one_line_not_a_long_wait() -> None:
    def init(**kwargs: object) -> None:
        raise AssertionError("ray.init reached")

    not_connected = SimpleNamespace(is_initialized=lambda: False, init=init)
    for address in ("127.0.0.1:1", "ray://127.0.0.1:1"):
        with pytest.raises(EvaluationError, match=r"^--address .*nothing answers at 127.0.0.1:1"):
            connect_ray(not_connected, address)


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["--address", "auto"], "--address auto: needs --backend ray"),
        (["--backend", "ray", "--address", "nowhere"], "--address 'nowhere': use auto"),
        (["--backend", "ray", "--address", "ray://host:99999"], "--address"),
        (["--backend", "dask"], "--backend dask: unknown; use one of local, ray"),
    ],
)
def test_cli_refuses_bad_backend_options(
    argv: list[str], said: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", "--episodes", "1", "--out", str(tmp_path), *argv]) == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and said in lines[0], lines
    assert not any(tmp_path.iterdir())


def test_cli_backend_ray_matches_local(fault_dir: Path, tmp_path: Path) -> None:
    common = ["evaluate", "--episodes", "2", "--duration", "2", "--density", "low", "--seed", "3"]
    assert main([*common, "--out", str(tmp_path / "local")]) == 0
    assert main([*common, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    assert_same_outputs(tmp_path / "local", tmp_path / "ray")


def test_cli_train_backend_ray_evolves_the_same_generations(
    fault_dir: Path, tmp_path: Path
) -> None:
    """A tiny GA (4 individuals, 2 generations): the same best fitness, every generation."""
    common = ["train", "sf-hldm", "--quick", "--steps", "0", "--seed", "3"]
    assert main([*common, "--out", str(tmp_path / "local")]) == 0
    # fitness on evotorch's Ray actors (their seeds must not move the GA's random stream)
    assert main([*common, "--backend", "ray", "--out", str(tmp_path / "ray")]) == 0
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert json.loads((remote / "config.json").read_text())["ga"]["num_actors"] == 2  # 2 CPUs
    generations = (local / "generations.csv").read_text()
    assert generations == (remote / "generations.csv").read_text()  # best and mean fitness
    assert len(generations.splitlines()) == 3  # header and 2 generations
    weights = [
        torch.load(out / "sf-hldm.pt", weights_only=True)["state_dict"] for out in (local, remote)
    ]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
