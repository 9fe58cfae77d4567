"""The evaluation harness: determinism across workers, resuming, summaries, the paper's contrast."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from socialrow.evaluate import (
    AgentSpec,
    EvaluationError,
    EvaluationPlan,
    evaluate,
    parse_densities,
    read_finished,
)

SHORT = {"duration_s": 6.0}


def plan(**kwargs: object) -> EvaluationPlan:
    base: dict = {
        "agents": (AgentSpec("idm"), AgentSpec("aggressive")),
        "densities": (100.0,),
        "episodes": 2,
        "seed": 0,
        "env_options": SHORT,
    }
    base.update(kwargs)
    return EvaluationPlan(**base)


def test_agent_spec_parsing() -> None:
    assert AgentSpec.parse("idm=3") == AgentSpec("idm", 3)
    assert AgentSpec.parse("pkg.mod:Cls=2") == AgentSpec("pkg.mod:Cls", 2)
    assert AgentSpec.parse("runs/best.pt").label == "best"
    for bad in ("idm=x", "idm=0", "=2"):
        with pytest.raises(EvaluationError):
            AgentSpec.parse(bad)
    assert parse_densities("low, high,80") == (60.0, 150.0, 80.0)
    with pytest.raises(EvaluationError, match="unknown density"):
        parse_densities("low,jam")


def test_results_do_not_depend_on_workers(tmp_path: Path) -> None:
    one = evaluate(plan(), tmp_path / "w1", workers=1)
    two = evaluate(plan(), tmp_path / "w2", workers=2)
    assert one == two
    assert len(one) == 2 * 2  # two vehicles, two episodes
    assert (tmp_path / "w1" / "summary.md").read_text() == (
        tmp_path / "w2" / "summary.md"
    ).read_text()


def test_resume_skips_finished_episodes_and_survives_a_torn_line(tmp_path: Path) -> None:
    out = tmp_path / "run"
    full = evaluate(plan(episodes=3), out)
    lines = (out / "episodes.jsonl").read_text().splitlines()
    # keep two finished episodes and a torn third line, as if the run was killed mid-write
    (out / "episodes.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])
    assert len(read_finished(out / "episodes.jsonl")) == 2
    calls: list[tuple[int, int]] = []
    resumed = evaluate(plan(episodes=3), out, progress=lambda d, t: calls.append((d, t)))
    assert calls[0] == (2, 3)  # two already done when it started
    assert resumed == full


def test_each_mode_uses_identical_traffic_seeds() -> None:
    jobs = plan(each=True).jobs()
    by_world: dict[str, list[int]] = {}
    for job in jobs:
        by_world.setdefault(job.world, []).append(job.seed)
    assert by_world["idm"] == by_world["aggressive"]


def test_summary_files(tmp_path: Path) -> None:
    evaluate(plan(), tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert {row["agent"] for row in summary} == {"idm", "aggressive"}
    assert all("row_violations_mean" in row and "row_violations_ci95" in row for row in summary)
    header = (tmp_path / "summary.csv").read_text().splitlines()[0]
    assert "avg_speed_mps_mean" in header and "min_thw_s_ci95" in header
    assert "| Density | Agent | Average velocity (m/s)" in (tmp_path / "summary.md").read_text()


def test_aggressive_commits_more_row_violations_than_idm() -> None:
    rows = evaluate(plan(episodes=4, env_options={"duration_s": 20.0}))
    committed = {"idm": 0, "aggressive": 0}
    for row in rows:
        committed[row["agent"]] += row["row_violations"]
    assert committed["aggressive"] > committed["idm"], committed


def test_resume_refuses_episodes_driven_by_a_changed_agent(tmp_path: Path) -> None:
    """A retrained checkpoint under the same name must not mix with its predecessor's episodes."""
    from socialrow.agents import load
    from socialrow.evaluate import agent_fingerprint

    assert agent_fingerprint(load("idm")) == agent_fingerprint(load("idm"))
    assert agent_fingerprint(load("idm")) != agent_fingerprint(load("aggressive"))
    ddqn = load("ddqn")
    before = agent_fingerprint(ddqn)
    next(iter(ddqn.network.parameters())).data.add_(1e-3)  # type: ignore[attr-defined]
    assert agent_fingerprint(ddqn) != before  # weights count

    out = tmp_path / "run"
    evaluate(plan(episodes=1), out)
    path = out / "episodes.jsonl"
    record = json.loads(path.read_text())
    assert set(record["agents"]) == {"idm", "aggressive"}
    record["agents"]["aggressive"] = "0" * 16  # as if aggressive had been retrained since
    path.write_text(json.dumps(record) + "\n")
    with pytest.raises(EvaluationError, match="different aggressive"):
        evaluate(plan(episodes=1), out)
    del record["agents"]  # recorded by a version without fingerprints
    path.write_text(json.dumps(record) + "\n")
    with pytest.raises(EvaluationError, match="recorded before fingerprints"):
        evaluate(plan(episodes=1), out)


def test_both_engines_give_the_same_episodes_and_resume_keeps_them_apart(tmp_path: Path) -> None:
    """The vectorized engine drives the same episodes as highway-env's, so either can evaluate;
    a resume refuses to mix the two in one output directory."""
    runs = {
        engine: evaluate(plan(env_options={**SHORT, "engine": engine}), tmp_path / engine)
        for engine in ("highway-env", "vectorized")
    }
    assert runs["highway-env"] == runs["vectorized"]
    with pytest.raises(EvaluationError, match="env options"):
        evaluate(plan(env_options={**SHORT, "engine": "highway-env"}), tmp_path / "vectorized")
