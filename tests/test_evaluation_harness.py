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
    summary_rows,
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


def test_agent_spec_parsing(tmp_path: Path) -> None:
    assert AgentSpec.parse("idm=3") == AgentSpec("idm", 3)
    assert AgentSpec.parse("pkg.mod:Cls=2") == AgentSpec("pkg.mod:Cls", 2)
    assert AgentSpec.parse("runs/best.pt").label == "best"
    for bad in ("idm=x", "idm=0", "=2", "idm=-1"):
        with pytest.raises(EvaluationError):
            AgentSpec.parse(bad)
    # a checkpoint path with '=' in it: the count is only an integer after the last '='
    ckpt = tmp_path / "lr=0.1" / "best=v2.pt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"")
    assert AgentSpec.parse(str(ckpt)) == AgentSpec(str(ckpt), 1)
    assert AgentSpec.parse(f"{ckpt}=3") == AgentSpec(str(ckpt), 3)
    assert AgentSpec.parse(str(ckpt)).label == "best=v2"
    with pytest.raises(EvaluationError, match="no such checkpoint"):
        AgentSpec.parse(str(tmp_path / "missing=v1.pt"))
    assert parse_densities("low, high,80") == (60.0, 150.0, 80.0)
    with pytest.raises(EvaluationError, match="unknown density"):
        parse_densities("low,jam")


def test_env_config_errors_are_evaluation_errors_naming_the_density() -> None:
    with pytest.raises(EvaluationError, match=r"^--density 1000: .*too dense"):
        plan(densities=(1000.0,))
    with pytest.raises(EvaluationError, match=r"^--density 0.1: .*fewer than n_agents"):
        plan(densities=(0.1,))
    with pytest.raises(EvaluationError, match="unknown environment option"):
        plan(env_options={"duration_s": 1.0, "lane_count": 3})


def test_summary_lists_densities_and_agents_in_the_order_given() -> None:
    from socialrow.evaluate import SUMMARY_METRICS

    rows = [
        {"agent": a, "density": d, **dict.fromkeys(SUMMARY_METRICS, 1.0)}
        for d in ("medium", "low", "high")
        for a in ("idm", "aggressive")
    ]
    order = [(r["density"], r["agent"]) for r in summary_rows(rows)]  # first seen
    assert order == [(d, a) for d in ("medium", "low", "high") for a in ("idm", "aggressive")]
    given = plan(densities=(150.0, 60.0, 100.0), agents=(AgentSpec("aggressive"), AgentSpec("idm")))
    order = [(r["density"], r["agent"]) for r in summary_rows(rows, given)]
    assert order == [(d, a) for d in ("high", "low", "medium") for a in ("aggressive", "idm")]


def test_results_do_not_depend_on_workers(tmp_path: Path) -> None:
    one = evaluate(plan(), tmp_path / "w1", workers=1)
    two = evaluate(plan(), tmp_path / "w2", workers=2)
    assert one == two
    assert len(one) == 2 * 2  # two vehicles, two episodes
    assert (tmp_path / "w1" / "summary.md").read_text() == (
        tmp_path / "w2" / "summary.md"
    ).read_text()


def test_resume_skips_finished_episodes_and_repairs_a_torn_line(tmp_path: Path) -> None:
    out = tmp_path / "run"
    full = evaluate(plan(episodes=3), out)
    path = out / "episodes.jsonl"
    whole = path.read_bytes()
    lines = whole.splitlines(keepends=True)
    assert len(lines) == 1 + 3  # the header, three episodes
    # keep two finished episodes and a torn third line, as if the run was killed mid-write
    path.write_bytes(b"".join(lines[:3]) + lines[3][:200])
    assert len(read_finished(path, plan(episodes=3))) == 2
    assert path.read_bytes() == b"".join(lines[:3])  # the torn line is cut away, nothing else
    calls: list[tuple[int, int]] = []
    resumed = evaluate(plan(episodes=3), out, progress=lambda d, t: calls.append((d, t)))
    assert calls[0] == (2, 3)  # two already done when it started
    assert resumed == full
    assert path.read_bytes() == whole  # the redone episode's line is whole and the same
    # a bad line anywhere but the end is an error naming the file and line, never skipped
    path.write_bytes(b"".join(lines[:2]) + b'{"key": "shared|medium|1", "ro\n' + lines[3])
    with pytest.raises(EvaluationError, match=r"episodes.jsonl:3: not a JSON line"):
        evaluate(plan(episodes=3), out)
    path.write_bytes(b"".join([*lines, lines[2]]))
    with pytest.raises(
        EvaluationError, match=r"episodes.jsonl:5: record 'shared\|medium\|1' written twice"
    ):
        evaluate(plan(episodes=3), out)


def test_more_episodes_extend_a_journal_and_fewer_summarise_a_prefix(tmp_path: Path) -> None:
    out = tmp_path / "run"
    three = evaluate(plan(episodes=3), out)
    assert evaluate(plan(episodes=2), out) == three[:4]  # two vehicles an episode
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1 + 3
    four = evaluate(plan(episodes=4), out)
    assert four[:6] == three
    assert len((out / "episodes.jsonl").read_text().splitlines()) == 1 + 4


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
    sfhldm = load("sf-hldm")  # a network class of socialrow's own, not torch's
    before = agent_fingerprint(sfhldm)
    next(iter(sfhldm.actor.parameters())).data.add_(1e-3)  # type: ignore[attr-defined]
    assert agent_fingerprint(sfhldm) != before

    out = tmp_path / "run"
    evaluate(plan(episodes=1), out)
    path = out / "episodes.jsonl"
    header, line = path.read_text().splitlines()
    record = json.loads(line)
    assert set(record["agents"]) == {"idm", "aggressive"}
    record["agents"]["aggressive"]["fingerprint"] = "0" * 16  # as if retrained since
    path.write_text(header + "\n" + json.dumps(record) + "\n")
    with pytest.raises(EvaluationError, match="different --agent aggressive"):
        evaluate(plan(episodes=1), out)
    record["agents"]["aggressive"] = {**record["agents"]["idm"], "count": 2}
    path.write_text(header + "\n" + json.dumps(record) + "\n")
    with pytest.raises(EvaluationError, match="had --agent aggressive=2, not aggressive=1"):
        evaluate(plan(episodes=1), out)
    path.write_text(json.dumps(record) + "\n")  # written by a version without a header
    with pytest.raises(EvaluationError, match="no journal header"):
        evaluate(plan(episodes=1), out)


def test_both_engines_give_the_same_episodes_and_resume_keeps_them_apart(tmp_path: Path) -> None:
    """The vectorized engine drives the same episodes as highway-env's, so either can evaluate;
    a resume refuses to mix the two in one output directory."""
    runs = {
        engine: evaluate(plan(env_options={**SHORT, "engine": engine}), tmp_path / engine)
        for engine in ("highway-env", "vectorized")
    }
    assert runs["highway-env"] == runs["vectorized"]
    with pytest.raises(EvaluationError, match="--engine vectorized there, highway-env now"):
        evaluate(plan(env_options={**SHORT, "engine": "highway-env"}), tmp_path / "vectorized")
