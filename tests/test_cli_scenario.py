"""``--scenario`` and density schedules on the command line (evaluate, train, intention dataset).

Every bad value ends with one stderr line ``error: --option VALUE: reason`` and exit code 2
before any work starts; a scheduled density labels its journal keys and summary rows by its
text; the scenario is part of the evaluate journal's header, of a training run's identity and
of an intention dataset's metadata, and the default (``highway``) leaves all of them as they
were before the option existed.

Tests named ``test_pending_env_*`` run whole episodes on a non-highway road: they need the
scenario road modules (``socialrow/envs/scenarios/merge.py``, ``intersection.py``, …) and the
generalised env, and fail until those land.
"""

from __future__ import annotations

import csv
import importlib
import json
from collections.abc import Iterator
from pathlib import Path

import pytest

from socialrow.cli import main

SCENARIO_LINE = (
    "error: --scenario {name}: unknown scenario {quoted}: use one of highway, merge, "
    "intersection, roundabout, town"
)
TINY = ["--episodes", "1", "--duration", "2"]
DATASET = ["intention", "dataset", "--total-s", "6", "--episode-s", "3"]
DATASET += ["--lookback-s", "1", "--horizon-s", "1"]


@pytest.fixture
def tripwires(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The calls that do the work fail the test if a refused command reaches them."""

    def reached(*args: object, **kwargs: object) -> None:
        raise AssertionError("work started before every option was checked")

    for module, name in (
        ("socialrow.evaluate", "evaluate"),
        ("socialrow.evaluate", "run_job"),
        ("socialrow.intention.dataset", "build_dataset"),
        ("socialrow.agents.sfhldm.train", "train"),
        ("socialrow.agents.baselines.training", "train"),
    ):
        monkeypatch.setattr(importlib.import_module(module), name, reached)
    yield


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1, err
    return lines[0]


def _commands(out: Path) -> list[list[str]]:
    """One command line of every command that takes --scenario and --density."""
    return [
        ["evaluate", *TINY, "--out", str(out / "ev")],
        ["train", "sf-hldm", "--quick", "--out", str(out / "sf")],
        ["train", "sf-hldm-e", "--quick", "--out", str(out / "sfe")],
        ["train", "ddqn", "--quick", "--out", str(out / "ddqn")],
        ["train", "dueling-dqn", "--quick", "--out", str(out / "duel")],
        ["train", "dqfd", "--quick", "--out", str(out / "dqfd")],
        [*DATASET, "--out", str(out / "ds.parquet")],
    ]


@pytest.mark.parametrize("command", range(7))
@pytest.mark.parametrize("name", ["carla", "Highway", ""])
def test_unknown_scenario_is_refused(
    command: int,
    name: str,
    tmp_path: Path,
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = [*_commands(tmp_path)[command], "--scenario", name]
    assert main(argv) == 2
    assert _one_line(capsys) == SCENARIO_LINE.format(name=name or "''", quoted=repr(name))
    assert list(tmp_path.iterdir()) == []


MALFORMED = [
    ("150-", "needs an end"),
    ("-5", "positive"),
    ("0", "positive"),
    ("abc", "unknown density 'abc'"),
    ("60-abc", "unknown density '60-abc'"),
    ("0:60/20:100/10:80", "times must increase: 20 s then 10 s"),
    ("5:60/20:100", "must start at t = 0 s"),
    ("0:60/20:-80", "densities must be positive"),
    ("0:60/x", "density point 'x' is not T:V"),
    ("0:60/20", "density point '20' is not T:V"),
]


@pytest.mark.parametrize("command", range(7))
@pytest.mark.parametrize(("density", "reason"), MALFORMED)
def test_malformed_density_is_refused(
    command: int,
    density: str,
    reason: str,
    tmp_path: Path,
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = [*_commands(tmp_path)[command], f"--density={density}"]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert line.startswith(f"error: --density {density}: "), line
    assert reason in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [0, 1, 6])  # evaluate, train sf-hldm, intention dataset
@pytest.mark.parametrize("density", ["2000", "60-2000", "0:60/1:5000"])
def test_too_dense_schedule_is_refused(
    command: int,
    density: str,
    tmp_path: Path,
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The peak of a schedule must fit the road (EnvConfig's check, before work starts)."""
    argv = [*_commands(tmp_path)[command], f"--density={density}"]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert line.startswith(f"error: --density {density}: "), line
    assert "too dense" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", [3, 4, 5])  # the DQN family
@pytest.mark.parametrize(("option", "value"), [("--density", "60-150")])
def test_baselines_refuse_what_their_trainer_cannot_build_yet(
    command: int,
    option: str,
    value: str,
    tmp_path: Path,
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """The DQN family collects on the vectorized engine, whose highway holds a constant density:
    a schedule there is refused in one line rather than trained on a constant one."""
    argv = [*_commands(tmp_path)[command], option, value]
    assert main(argv) == 2
    assert _one_line(capsys).startswith(f"error: {option} {value}: the DQN-family trainers")


def test_evaluate_ramp_on_highway_is_labelled_by_its_text(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "ramp"
    argv = ["evaluate", "--density", "60-150,low,0:60/1:150", *TINY, "--out", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "60-150" in printed and "0:60/1:150" in printed
    lines = (out / "episodes.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    assert header["run"]["densities"] == ["60-150", "low", "0:60/1:150"]
    assert "scenario" not in header["run"]["env"]  # highway: the header of before --scenario
    keys = [json.loads(line)["key"] for line in lines[1:]]
    assert keys == ["shared|60-150|0", "shared|low|0", "shared|0:60/1:150|0"]
    row = json.loads(lines[1])["rows"][0]
    assert row["density"] == "60-150" and row["density_veh_km"] == 60.0
    with (out / "summary.csv").open() as f:
        assert [r["density"] for r in csv.DictReader(f)] == ["60-150", "low", "0:60/1:150"]
    summary = json.loads((out / "summary.json").read_text())
    assert [r["density"] for r in summary] == ["60-150", "low", "0:60/1:150"]
    assert "| 60-150 | idm |" in (out / "summary.md").read_text()
    before = (out / "episodes.jsonl").read_bytes()
    assert main(argv) == 0  # resumes: nothing left to run
    assert (out / "episodes.jsonl").read_bytes() == before


def test_evaluate_passes_schedule_and_scenario_to_the_env(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each job builds its env with the schedule (points as pairs) and, when not the default,
    the scenario; a default job's env call is the one of before (no scenario keyword)."""
    import socialrow.envs
    from socialrow.evaluate import AgentSpec, EvaluationPlan, evaluate

    calls: list[dict[str, object]] = []
    real = socialrow.envs.parallel_env

    def spy(**kwargs: object) -> object:
        calls.append(kwargs)
        return real(**kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(socialrow.envs, "parallel_env", spy)
    plan = EvaluationPlan(
        agents=(AgentSpec("idm"),),
        densities=(60.0, "60-150", "0:60/1:150"),
        episodes=1,
        env_options={"duration_s": 1.0},
    )
    evaluate(plan)
    assert [c["density"] for c in calls] == [60.0, "60-150", ((0.0, 60.0), (1.0, 150.0))]
    assert all("scenario" not in c for c in calls)


def test_resume_with_another_scenario_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A highway journal is refused to ``--scenario merge`` in one line naming ``--scenario``
    (merge's road need not exist: the journal is checked before any episode runs)."""
    from socialrow import evaluate as harness

    out = tmp_path / "run"
    base = ["evaluate", "--density", "low", *TINY, "--out", str(out)]
    assert main(base) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()

    def reached(*args: object, **kwargs: object) -> None:
        raise AssertionError("an episode ran for a refused resume")

    monkeypatch.setattr(harness.EvaluationPlan, "check_env_options", lambda self: None)
    monkeypatch.setattr(harness, "run_job", reached)
    assert main([*base, "--scenario", "merge"]) == 2
    line = _one_line(capsys)
    assert line.startswith("error: "), line
    assert "--scenario highway there, merge now" in line, line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_journal_header_holds_a_non_default_scenario(tmp_path: Path) -> None:
    from socialrow.evaluate import JOURNAL_OPTIONS, AgentSpec, EvaluationPlan, journal

    plan = EvaluationPlan.__new__(EvaluationPlan)  # no EnvConfig: merge's road may not exist
    fields = {
        "agents": (AgentSpec("idm"),),
        "densities": ("60-150",),
        "episodes": 1,
        "seed": 0,
        "each": False,
        "env_options": {"duration_s": 2.0, "scenario": "merge"},
    }
    for name, value in fields.items():
        object.__setattr__(plan, name, value)
    run = journal(plan, tmp_path / "episodes.jsonl").run
    assert run["env"]["scenario"] == "merge"
    assert run["densities"] == ["60-150"]
    assert JOURNAL_OPTIONS["env.scenario"] == "--scenario"


def test_sfhldm_run_identity_holds_the_scenario_and_schedule() -> None:
    from socialrow.agents.sfhldm.cli import build_config
    from socialrow.agents.sfhldm.config import from_dict, to_dict

    def config(density: str, scenario: str = "highway") -> object:
        return build_config(
            "sf-hldm",
            quick_run=True,
            density=density,
            steps=None,
            generations=None,
            population=None,
            fitness_episodes=None,
            seed=0,
            n_agents=1,
            ga_workers=0,
            erl_period=0,
            intention=None,
            scenario=scenario,
        )

    default = config("medium")
    assert "scenario" not in to_dict(default)  # a run from before --scenario resumes
    assert default.env_options()["scenario"] == "highway"  # type: ignore[attr-defined]
    assert to_dict(config("80"))["density"] == 80.0
    merge = config("60-150", "merge")
    assert to_dict(merge)["scenario"] == "merge"
    assert to_dict(merge)["density"] == "60-150"
    options = merge.env_options()  # type: ignore[attr-defined]
    assert options["scenario"] == "merge" and options["density"] == "60-150"
    points = config("0:60/20:150")
    assert points.density == ((0.0, 60.0), (20.0, 150.0))  # type: ignore[attr-defined]
    data = json.loads(json.dumps(to_dict(points)))  # config.json: lists
    assert from_dict(data) == points
    assert from_dict(to_dict(merge)) == merge


def test_baseline_config_schedule_and_scenario() -> None:
    from socialrow.agents.baselines.config import DQNConfig

    default = DQNConfig()
    assert "scenario" not in default.to_dict() and "density_schedule" not in default.to_dict()
    assert DQNConfig.from_dict(default.to_dict()) == default
    ramp = DQNConfig.build(density="60-150", duration_s=20.0, scenario="merge")
    assert ramp.density_veh_km == 60.0
    assert ramp.density_schedule == ((0.0, 60.0), (20.0, 150.0))
    assert ramp.env_options() == {
        "scenario": "merge",
        "density": ((0.0, 60.0), (20.0, 150.0)),
        "duration_s": 20.0,
    }
    assert DQNConfig.from_dict(json.loads(json.dumps(ramp.to_dict()))) == ramp


def test_dataset_ramp_on_highway(tmp_path: Path) -> None:
    from socialrow.intention.dataset import IntentionDataset

    out = tmp_path / "ramp.parquet"
    assert main([*DATASET, "--density", "60-150,0:60/3:100", "--out", str(out)]) == 0
    ds = IntentionDataset.load(out)
    assert ds.metadata["config"]["densities"] == ["60-150", [[0.0, 60.0], [3.0, 100.0]]]
    assert "scenario" not in ds.metadata["config"]  # highway: the metadata of before
    density = ds.train.density_veh_km.tolist() + ds.test.density_veh_km.tolist()
    assert min(density) > 60.0 and max(density) <= 150.0  # windows end after t = 1 s
    assert len(set(density)) > 2  # the density of the step a window ends at


# ------------------------------------------------------------------ waiting for the env
# These run whole episodes on a non-highway road: they need the scenario road modules and the
# generalised env (``parallel_env(scenario="merge")``) and fail until those land.


def test_pending_env_too_dense_for_the_intersection(
    tmp_path: Path, tripwires: None, capsys: pytest.CaptureFixture[str]
) -> None:
    for command in (0, 1, 6):
        argv = [*_commands(tmp_path)[command], "--scenario", "intersection", "--density", "5000"]
        assert main(argv) == 2
        line = _one_line(capsys)
        assert line.startswith("error: --density 5000: "), line
        assert "holds at most" in line


@pytest.mark.parametrize("scenario", ["merge", "intersection"])
def test_pending_env_evaluate_scenario(
    scenario: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / scenario
    argv = ["evaluate", "--scenario", scenario, "--density", "low,60-100", *TINY]
    assert main([*argv, "--out", str(out)]) == 0
    header = json.loads((out / "episodes.jsonl").read_text().splitlines()[0])
    assert header["run"]["env"]["scenario"] == scenario
    summary = json.loads((out / "summary.json").read_text())
    assert [r["density"] for r in summary] == ["low", "60-100"]
    capsys.readouterr()
    # a resume on another road is refused, naming --scenario
    assert main([argv[0], "--scenario", "highway", *argv[3:], "--out", str(out)]) == 2
    assert f"--scenario {scenario} there, highway now" in _one_line(capsys)


@pytest.mark.parametrize("workers", [2])
def test_pending_env_evaluate_merge_workers(workers: int, tmp_path: Path) -> None:
    """The scenario reaches evaluate's worker processes (same records as in-process)."""
    base = ["evaluate", "--scenario", "merge", "--episodes", "2", "--duration", "2"]
    one, two = tmp_path / "one", tmp_path / "two"
    assert main([*base, "--out", str(one)]) == 0
    assert main([*base, "--workers", str(workers), "--out", str(two)]) == 0
    assert (one / "summary.csv").read_bytes() == (two / "summary.csv").read_bytes()


def test_pending_env_dataset_merge(tmp_path: Path) -> None:
    from socialrow.intention.dataset import IntentionDataset

    out = tmp_path / "merge.parquet"
    argv = [*DATASET, "--scenario", "merge", "--engine", "highway-env", "--out", str(out)]
    assert main(argv) == 0
    assert IntentionDataset.load(out).metadata["config"]["scenario"] == "merge"


@pytest.mark.parametrize("command", [1, 2])  # train sf-hldm, sf-hldm-e
@pytest.mark.parametrize(("option", "value"), [("--density", "60-150")])
def test_sfhldm_refuses_what_the_vectorized_engine_cannot_run(
    command: int,
    option: str,
    value: str,
    tmp_path: Path,
    tripwires: None,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """TD3 and the GA collect on the vectorized engine, whose highway holds a constant density:
    a schedule there is one line before any work, not a crash after the GA."""
    argv = [*_commands(tmp_path)[command], option, value]
    assert main(argv) == 2
    line = _one_line(capsys)
    assert line.startswith(f"error: {option} {value}: SF-HLDM trains on the vectorized engine")
    assert list(tmp_path.iterdir()) == []


def test_vectorized_highway_refuses_schedules() -> None:
    """The vectorized highway holds a constant density."""
    from socialrow.envs import parallel_env, vector_env

    with pytest.raises(ValueError, match="constant density"):
        vector_env(2, density="60-150")
    with pytest.raises(ValueError, match="constant density"):
        parallel_env(density="60-150", engine="vectorized")


@pytest.mark.parametrize("agent", ["sf-hldm", "ddqn"])
def test_learned_agents_refuse_another_scenario_before_anything_runs(
    agent: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The shipped networks were trained on the highway: --scenario merge is one line naming
    the agent, exit 2, and no journal."""
    out = tmp_path / "run"
    assert (
        main(["evaluate", "--scenario", "merge", "--agent", agent, *TINY, "--out", str(out)]) == 2
    )
    line = _one_line(capsys)
    assert line.startswith(f"error: --agent {agent}: this network was trained on the highway")
    assert not out.exists()
