"""Time-varying densities (paper §IV-D): ``parse_density`` and ``EnvConfig.build`` for ramps and
explicit ``(t_s, veh/km)`` points, the hand-computed ``density_at`` / ``vehicles_at`` values,
one-line errors naming the offending value, and on ``highway`` an episode whose vehicle count
follows the schedule."""

from __future__ import annotations

import pytest

from socialrow.cli_support import density_option
from socialrow.envs import parallel_env
from socialrow.envs.config import EnvConfig
from socialrow.envs.densities import DensitySchedule, parse_density


def test_parse_density_keeps_constants_as_floats() -> None:
    assert parse_density("low") == 60.0
    assert parse_density("80") == 80.0
    assert parse_density(120) == 120.0


@pytest.mark.parametrize(
    ("text", "start", "end"),
    [("60-150", 60.0, 150.0), ("low-high", 60.0, 150.0), (" 80 - medium ", 80.0, 100.0)],
)
def test_parse_density_ramp(text: str, start: float, end: float) -> None:
    schedule = parse_density(text)
    assert schedule == DensitySchedule(start, end)
    assert isinstance(schedule, DensitySchedule)
    assert schedule.points(40.0) == ((0.0, start), (40.0, end))


def test_parse_density_points() -> None:
    schedule = parse_density([(0, 60), (20, 150), (40, 80)])
    assert isinstance(schedule, DensitySchedule)
    assert schedule.points(999.0) == ((0.0, 60.0), (20.0, 150.0), (40.0, 80.0))


@pytest.mark.parametrize(
    ("density", "named"),
    [
        ("150-", "150-"),
        ("-5", "-5"),
        ("0", "0"),
        ("abc", "abc"),
        ("60-abc", "60-abc"),
        ([(0, 60), (20, 100), (10, 80)], "20 s then 10 s"),
        ([(5, 60), (20, 100)], "t = 0"),
        ([(0, 60), (20, -100)], "-100"),
        ([], "at least one"),
    ],
)
def test_parse_density_refuses_in_one_line(density: object, named: str) -> None:
    with pytest.raises(ValueError, match=r"^[^\n]+$") as info:
        parse_density(density)  # type: ignore[arg-type]
    assert named in str(info.value)


def test_cli_points_syntax() -> None:
    assert density_option("0:60/20:150/40:80") == ((0.0, 60.0), (20.0, 150.0), (40.0, 80.0))
    assert density_option("0:low/30:high") == ((0.0, 60.0), (30.0, 150.0))
    assert density_option("60-150") == "60-150"  # EnvConfig.build takes the ramp as text
    assert density_option(" medium ") == "medium"
    for text, named in (
        ("0:60/20:100/10:80", "20 s then 10 s"),
        ("10:60/20:100", "t = 0"),
        ("0:60/x", "'x'"),
        ("0:60/20:-5", "-5"),
        ("0:60/", "''"),
    ):
        with pytest.raises(ValueError, match=r"^[^\n]+$") as info:
            density_option(text)
        assert named in str(info.value), text


def test_env_config_ramp_values() -> None:
    cfg = EnvConfig.build(density="60-150", duration_s=40.0)  # highway: 400 m of road
    assert cfg.density_veh_km == 60.0
    assert cfg.density_schedule == ((0.0, 60.0), (40.0, 150.0))
    assert cfg.road_length_m == 400.0
    assert [cfg.density_at(t) for t in (0.0, 10.0, 20.0, 40.0, 100.0)] == [
        60.0,
        82.5,
        105.0,
        150.0,
        150.0,  # held after the last point
    ]
    # 60 veh/km × 0.4 km = 24; 82.5 → 33; 105 → 42; 150 → 60
    assert [cfg.vehicles_at(t) for t in (0.0, 10.0, 20.0, 40.0, 100.0)] == [24, 33, 42, 60, 60]
    assert cfg.total_vehicles == 24


def test_env_config_points_values() -> None:
    points = density_option("0:60/20:150/40:80")
    cfg = EnvConfig.build(density=points, duration_s=60.0)
    assert cfg.density_veh_km == 60.0
    assert cfg.density_schedule == ((0.0, 60.0), (20.0, 150.0), (40.0, 80.0))
    assert cfg.density_at(10.0) == pytest.approx(105.0)
    assert cfg.density_at(30.0) == pytest.approx(115.0)
    assert cfg.density_at(55.0) == 80.0
    assert [cfg.vehicles_at(t) for t in (0.0, 10.0, 20.0, 30.0, 55.0)] == [24, 42, 60, 46, 32]


def test_env_config_ramp_follows_duration() -> None:
    cfg = EnvConfig.build(density="low-high", duration_s=10.0)
    assert cfg.density_schedule == ((0.0, 60.0), (10.0, 150.0))
    assert cfg.density_at(5.0) == 105.0


@pytest.mark.parametrize(
    ("density", "named"),
    [("2000", "2000"), ("60-2000", "2000"), (((0.0, 60.0), (10.0, 5000.0)), "5000")],
)
def test_env_config_refuses_too_dense_peak(density: object, named: str) -> None:
    with pytest.raises(ValueError, match=r"^[^\n]+$") as info:
        EnvConfig.build(density=density)
    assert named in str(info.value)


def _highway_ramp_episode() -> tuple[EnvConfig, list[tuple[float, int]]]:
    """``parallel_env(density="60-150", seed=0)`` driven by ``idm`` for its 20 s episode: the
    config and ``(t_s, vehicles on the road)`` after every step."""
    from socialrow.agents import load

    env = parallel_env(density="60-150", seed=0, duration_s=20.0, route_length_m=1e9)
    cfg = env.config
    assert cfg.density_schedule == ((0.0, 60.0), (20.0, 150.0))
    agents = {a: load("idm") for a in env.possible_agents}
    for agent in agents.values():
        agent.reset(seed=0)
    observations, infos = env.reset(seed=0)
    assert len(env.road.vehicles) == cfg.vehicles_at(0.0) == 24
    counts = []
    while env.agents:
        actions = {a: agents[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
        counts.append((env.time_s, len(env.road.vehicles)))
    env.close()
    assert len(counts) == cfg.max_steps
    return cfg, counts


def test_highway_episode_stays_within_schedule() -> None:
    """The vehicle count never runs ahead of ``vehicles_at(t)`` and grows with the ramp."""
    cfg, counts = _highway_ramp_episode()
    assert all(n <= cfg.vehicles_at(t) + 3 for t, n in counts), counts
    assert counts[-1][1] > counts[0][1]


def test_highway_episode_follows_schedule() -> None:
    """The step's ``maintain`` holds ``vehicles_at(t)`` vehicles on the road (within a few:
    a vehicle is only placed where there is room, and arrived agents are not replaced)."""
    cfg, counts = _highway_ramp_episode()
    gaps = [n - cfg.vehicles_at(t) for t, n in counts]
    assert max(abs(g) for g in gaps) <= 3, gaps
    assert cfg.vehicles_at(counts[-1][0]) == 60
