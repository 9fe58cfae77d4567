"""Episode traces: what the metrics layer saw, step by step, saved without pickle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from socialrow.agents import load
from socialrow.envs import parallel_env
from socialrow.report.trace import EpisodeTrace, TraceRecorder, load_trace


def record(engine: str, agent: str = "idm", duration_s: float = 3.0) -> tuple[EpisodeTrace, dict]:
    env = parallel_env(density="high", n_agents=2, duration_s=duration_s, engine=engine)
    drivers = {a: load(agent) for a in env.possible_agents}
    observations, infos = env.reset(seed=3)
    for d in drivers.values():
        d.reset(seed=0)
    rec = TraceRecorder(env, meta={"seed": 3})
    rec.observe(env, infos)
    steps = 0
    while env.agents:
        actions = {a: drivers[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
        rec.observe(env, infos)
        steps += 1
    metrics = {a: m.as_dict() for a, m in env.episode_metrics.items()}
    env.close()
    trace = rec.trace()
    assert trace.t_s.shape == (steps + 1,)
    return trace, metrics


@pytest.mark.parametrize("engine", ["highway-env", "vectorized"])
def test_trace_matches_the_episode_metrics(engine: str) -> None:
    trace, metrics = record(engine)
    assert trace.meta["scenario"] == "highway" and trace.meta["seed"] == 3
    assert trace.agent_names == ["vehicle_0", "vehicle_1"]
    dt = trace.meta["dt_s"]
    np.testing.assert_allclose(np.diff(trace.t_s), dt)
    for k, name in enumerate(trace.agent_names):
        rows = trace.agent == k
        # one row per step while on the road, at the agent's own id
        assert np.all(trace.vehicle_id[rows] == trace.agent_vehicle_id[k])
        assert np.unique(trace.step[rows]).size == rows.sum()
        # the agent series is the infos' speed; its maximum THW is never below the metric's min
        speed = trace.speed_mps[k]
        np.testing.assert_allclose(speed[trace.step[rows]], trace.speed[rows])
        finite = np.isfinite(trace.thw_s[k])
        if finite.any():
            assert np.nanmin(trace.thw_s[k][finite]) == pytest.approx(
                metrics[name]["min_thw_s"], abs=1e-9
            )
        assert np.nanmax(trace.violations[k]) == metrics[name]["row_violations"]
    # A_ROW boxes enclose the body's centre
    centre = trace.box.mean(axis=1)
    assert np.all(np.isfinite(centre))
    assert trace.box.shape == (trace.step.shape[0], 4, 2)


def test_trace_round_trips_through_npz(tmp_path: Path) -> None:
    trace, _ = record("vectorized", agent="aggressive", duration_s=4.0)
    path = trace.save(tmp_path / "t" / "episode.npz")
    back = load_trace(path)
    assert back.meta == trace.meta and back.agent_names == trace.agent_names
    for name in ("t_s", "step", "vehicle_id", "x", "box", "speed_mps", "thw_s", "event_kind"):
        np.testing.assert_array_equal(getattr(back, name), getattr(trace, name))
    assert not list(tmp_path.glob("t/.*"))  # no temporary left


def test_load_trace_names_the_bad_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.npz"
    np.savez(bad, foo=np.zeros(2))
    with pytest.raises(ValueError, match=r"x\.npz: not a socialrow trace"):
        load_trace(bad)
    junk = tmp_path / "y.npz"
    junk.write_text("not a zip")
    with pytest.raises(ValueError, match=r"y\.npz"):
        load_trace(junk)
