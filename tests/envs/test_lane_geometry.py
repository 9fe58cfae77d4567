"""Lane count and lane width reach the road, the observation, the infos and every agent.

Everything here runs on a road of 3 lanes of 3.5 m (``NARROW``) — the default is 4 lanes of
4 m — on both engines, with expectations computed by hand: lane k's centre line is at
``y = k · 3.5 m``, the road's right edge at ``2 · 3.5 + 3.5 / 2 = 8.75 m``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from socialrow.agents import AgentLoadError, load
from socialrow.agents.baselines import shipped_checkpoint
from socialrow.agents.checkpoint import read_checkpoint
from socialrow.agents.features import RoadMismatchError
from socialrow.envs import ENGINES, EnvConfig, parallel_env, vector_env
from socialrow.envs.highway import make_network
from socialrow.envs.traffic import recycle
from socialrow.envs.vectorized import BatchedWorld, kinematics
from socialrow.envs.vehicles import AgentVehicle

WIDTH_M = 3.5
LANES = 3
NARROW: dict[str, Any] = {"lanes_count": LANES, "lane_width_m": WIDTH_M}
RIGHT_EDGE_M = 8.75
"""y of the road's right edge: lane 2's centre (7 m) plus half a lane (1.75 m)."""
LEARNED = ("ddqn", "dqfd", "bc-d3qn", "dueling-dqn", "sf-hldm", "sf-hldm-s", "sf-hldm-e")
"""The learned built-in agents (pyproject's entry points besides idm/aggressive)."""


def narrow_env(engine: str, **options: Any) -> Any:
    kwargs: dict[str, Any] = {"density": "medium", "n_agents": 3, "seed": 0, "duration_s": 2.0}
    return parallel_env(engine=engine, **{**kwargs, **NARROW, **options})


# ------------------------------------------------------------------------------ the road
@pytest.mark.parametrize("engine", ENGINES)
def test_lane_centres_and_spawns_follow_the_configured_lanes(engine: str) -> None:
    env = narrow_env(engine)
    env.reset(seed=0)
    lanes = env.road.network.graph["0"]["1"]
    assert len(lanes) == LANES
    for k, lane in enumerate(lanes):
        assert lane.width == WIDTH_M
        for s in (0.0, 123.0, 5e4):
            assert lane.position(s, 0.0).tolist() == [s, k * WIDTH_M]
    # every vehicle spawns on the centre line of the lane it is in: y in {0, 3.5, 7}
    ys = {(v.lane_index[2], float(v.position[1])) for v in env.road.vehicles}
    assert ys == {(0, 0.0), (1, 3.5), (2, 7.0)}


def test_the_default_road_is_four_lanes_of_four_metres() -> None:
    """The other side of the test above: without options the lanes are 4 m apart."""
    lanes = make_network(EnvConfig()).graph["0"]["1"]
    assert [lane.position(0.0, 0.0)[1] for lane in lanes] == [0.0, 4.0, 8.0, 12.0]
    assert [lane.width for lane in lanes] == [4.0] * 4


def test_recycled_vehicles_land_on_the_configured_centres() -> None:
    """An NPC 10 m behind the stretch, off its lane's centre (y = 8 m, lane 2), re-enters
    ahead on the centre line of a lane: y = lane · 3.5 m (both engines' recycling)."""
    env = parallel_env(density=20.0, seed=0, duration_s=2.0, **NARROW)
    env.reset(seed=0)
    road, config = env.road, env.config
    (agent,) = [v for v in road.vehicles if isinstance(v, AgentVehicle)]
    centre = float(agent.position[0])
    behind = centre - config.stretch_m / 2 - 10.0
    npc = next(v for v in road.vehicles if v is not agent)
    npc.position = np.array([behind, 8.0])
    npc.on_state_update()
    assert recycle(road, config, centre) == [npc]
    assert float(npc.position[1]) == npc.lane_index[2] * WIDTH_M

    world = BatchedWorld(config, 1)
    world.reset_world(0, np.random.default_rng(0))
    s = world.state
    k = int(np.flatnonzero(~s.is_agent[0])[0])
    s.x[0, k] = s.x[0, world.agent_slots[0, 0]] - config.stretch_m / 2 - 10.0
    s.y[0, k], s.lane[0, k] = 8.0, 2
    assert np.flatnonzero(world.recycle()[0]).tolist() == [k]
    assert s.y[0, k] == s.lane[0, k] * WIDTH_M


def test_on_road_ends_at_the_configured_edges() -> None:
    """The off-road test of each engine's episode layer: highway-env's ``vehicle.on_road``
    (reference) and :func:`kinematics.on_road` with the world's lane width (vectorized)."""
    config = EnvConfig(**NARROW)
    road_env = parallel_env(**NARROW)
    road_env.reset(seed=0)
    road = road_env.road
    world = BatchedWorld(config, 1)
    eps = 1e-9
    cases = [
        (7.0, True),  # lane 2's centre
        (RIGHT_EDGE_M - eps, True),
        (RIGHT_EDGE_M + eps, False),  # on a 4 m lane 2 (edge at 10 m) this would be on road
        (-1.75 + eps, True),  # the left edge
        (-1.75 - eps, False),
        (5.25, True),  # the line between lanes 1 and 2
    ]
    for y, expected in cases:
        vehicle = Vehicle(road, [300.0, y], 0.0, 15.0)
        assert vehicle.on_road == expected, y
        lane = np.array([vehicle.lane_index[2]])
        got = kinematics.on_road(
            np.array([300.0]), np.array([y]), lane, world.lane_width_m, world.lane_length_m
        )
        assert bool(got[0]) == expected, y


@pytest.mark.parametrize("engine", ENGINES)
def test_drifting_past_the_right_edge_ends_the_episode_there(engine: str) -> None:
    """An agent that steers right every step is off road exactly once its y passes 8.75 m
    (it moves less than 1 m a step), never before."""
    env = parallel_env(engine=engine, density="low", seed=0, duration_s=20.0, **NARROW)
    observations, infos = env.reset(seed=0)
    action = {"maneuver": 2, "control": np.array([0.5, 0.0], np.float32)}
    ys, offroad = [], []
    while env.agents:
        observations, _, _, _, infos = env.step({"vehicle_0": action})
        ys.append(float(observations["vehicle_0"][0, 2]))
        offroad.append(bool(infos["vehicle_0"]["offroad"]))
    assert offroad[-1] and not any(offroad[:-1])
    assert not infos["vehicle_0"]["crashed"] and infos["vehicle_0"]["lane_index"] == 2
    assert RIGHT_EDGE_M < ys[-1] < RIGHT_EDGE_M + 1.0
    assert max(ys[:-1]) <= RIGHT_EDGE_M


# ------------------------------------------------------------------------------ observation, infos
@pytest.mark.parametrize("engine", ENGINES)
def test_observation_and_infos_carry_the_configured_road(engine: str) -> None:
    env = narrow_env(engine)
    observations, infos = env.reset(seed=0)
    for agent in env.agents:
        info = infos[agent]
        assert info["lanes_count"] == 3 and info["lane_width_m"] == 3.5
        assert observations[agent][0, 2] == info["lane_index"] * WIDTH_M  # spawned centred
    observations, _, _, _, infos = env.step(
        {a: {"maneuver": 1, "control": np.zeros(2, np.float32)} for a in env.agents}
    )
    for agent in env.agents:
        assert infos[agent]["lanes_count"] == 3 and infos[agent]["lane_width_m"] == 3.5


@pytest.mark.parametrize("metrics", [True, False])
def test_vector_env_infos_carry_the_configured_road(metrics: bool) -> None:
    venv = vector_env(num_worlds=2, n_agents=2, seed=0, duration_s=1.0, metrics=metrics, **NARROW)
    obs, info = venv.reset()
    assert (info["lanes_count"] == 3).all() and (info["lane_width_m"] == 3.5).all()
    lanes = info["lane_index"]
    np.testing.assert_array_equal(obs[:, :, 0, 2], (lanes * WIDTH_M).astype(np.float32))
    actions = {"maneuver": np.ones((2, 2), int), "control": np.zeros((2, 2, 2))}
    _, _, _, _, info = venv.step(actions)
    active = info["active"]
    assert (info["lanes_count"][active] == 3).all()
    assert (info["lane_width_m"][active] == 3.5).all()


def test_both_engines_drive_the_narrow_road_alike() -> None:
    """Same seed and actions on 3 lanes of 3.5 m: the vectorized engine follows the reference
    (observations to 1e-6, rewards to 1e-9, the same terminations and episode metrics)."""
    runs: dict[str, dict[str, Any]] = {
        "reference": {"engine": "highway-env"},
        "vectorized": {"engine": "vectorized"},
    }
    traces = {}
    for name, options in runs.items():
        env = narrow_env(density="high", duration_s=8.0, **options)
        drivers = {a: load("idm") for a in env.possible_agents}
        for k, driver in enumerate(drivers.values()):
            driver.reset(seed=k)
        rng = np.random.default_rng(1)
        obs, infos = env.reset(seed=1)
        trace = []
        while env.agents:
            actions = {a: drivers[a].act(obs[a], infos[a]) for a in env.agents}
            if rng.uniform() < 0.2:  # random lane changes
                for a in actions:
                    actions[a] = {"maneuver": int(rng.integers(3)), "control": np.zeros(2)}
            obs, rewards, terms, _, infos = env.step(actions)
            trace.append((obs, rewards, terms))
        traces[name] = (trace, {a: m.as_dict() for a, m in env.episode_metrics.items()})
    ref, ref_metrics = traces["reference"]
    other, other_metrics = traces["vectorized"]
    assert len(other) == len(ref)
    for step, ((o_r, r_r, t_r), (o, r, t)) in enumerate(zip(ref, other, strict=True)):
        assert o.keys() == o_r.keys() and t == t_r, step
        for agent in o_r:
            np.testing.assert_allclose(o[agent], o_r[agent], atol=1e-6)
            assert r[agent] == pytest.approx(r_r[agent], abs=1e-9)
    for agent, values in ref_metrics.items():
        for key, value in values.items():
            assert other_metrics[agent][key] == pytest.approx(value, abs=1e-9), key


# ------------------------------------------------------------------------------ agents
@pytest.mark.parametrize("name", LEARNED)
def test_learned_agents_drive_the_narrow_road(name: str) -> None:
    """Every shipped network has lane-relative ('lanes') inputs: it drives 3 lanes of 3.5 m."""
    env = narrow_env("vectorized", n_agents=2)
    agents = {a: load(name) for a in env.possible_agents}
    for agent in agents.values():
        agent.reset(seed=0)
    observations, infos = env.reset(seed=0)
    steps = 0
    while env.agents:
        actions = {a: agents[a].act(observations[a], infos[a]) for a in env.agents}
        for a, action in actions.items():
            assert env.action_space(a).contains(action)
        observations, _, _, _, infos = env.step(actions)
        steps += 1
    assert steps > 0
    assert agents["vehicle_0"]._road.describe() == "3 lanes of 3.5 m"  # type: ignore[attr-defined]


def _table1_agents() -> dict[str, Any]:
    """A DQN and an SF-HLDM agent with 'table1' inputs (fresh weights, shipped layouts)."""
    from socialrow.agents.baselines import DDQNAgent
    from socialrow.agents.baselines.actions import DiscreteActionSet
    from socialrow.agents.baselines.config import algorithm
    from socialrow.agents.baselines.networks import q_network
    from socialrow.agents.features import input_dim
    from socialrow.agents.sfhldm.agent import SFHLDMAgent
    from socialrow.agents.sfhldm.config import network_from_dict
    from socialrow.agents.sfhldm.networks import Actor
    from socialrow.agents.sfhldm.rollout import CHECKPOINT_DIR

    ddqn = read_checkpoint(shipped_checkpoint("ddqn"))
    config = algorithm("ddqn").config.from_dict({**ddqn["config"], "features": "table1"})
    changes = ddqn.get("lane_change_accelerations_mps2")
    actions = DiscreteActionSet(
        accelerations_mps2=tuple(ddqn["accelerations_mps2"]),
        lane_change_accelerations_mps2=None if changes is None else tuple(changes),
    )
    shape = tuple(ddqn["observation_shape"])
    network = q_network(
        input_dim(shape, "table1"), actions.n, config.hidden, config.hidden_layers, False
    )
    dqn = DDQNAgent.from_checkpoint(
        {**ddqn, "config": config.to_dict(), "state_dict": network.state_dict()}
    )
    sf = read_checkpoint(CHECKPOINT_DIR / "sf-hldm.pt")
    net = {**sf["config"]["network"], "features": "table1"}
    actor = Actor(network_from_dict(net))
    sfhldm = SFHLDMAgent.from_checkpoint(
        {**sf, "config": {**sf["config"], "network": net}, "state_dict": actor.state_dict()}
    )
    return {"ddqn": dqn, "sf-hldm": sfhldm}


@pytest.mark.parametrize("kind", ["ddqn", "sf-hldm"])
def test_table1_networks_refuse_another_lane_count_in_one_line(kind: str) -> None:
    """'table1' inputs place the ego on the trained 4-lane road: on 3 lanes the first act
    raises RoadMismatchError (an AgentLoadError, which the CLI reports in one line)."""
    agent = _table1_agents()[kind]
    env = narrow_env("highway-env", n_agents=1)
    observations, infos = env.reset(seed=0)
    agent.reset(seed=0)
    with pytest.raises(RoadMismatchError) as caught:
        agent.act(observations["vehicle_0"], infos["vehicle_0"])
    assert isinstance(caught.value, AgentLoadError)
    message = str(caught.value)
    assert "\n" not in message
    assert "4 lanes of 4 m" in message and "3 lanes of 3.5 m" in message


@pytest.mark.parametrize("kind", ["ddqn", "sf-hldm"])
def test_table1_networks_drive_another_lane_width(kind: str) -> None:
    """Four lanes of 3.5 m: the inputs are in lane widths, so 'table1' networks see the road
    they were trained on and drive it."""
    agent = _table1_agents()[kind]
    env = parallel_env(n_agents=1, seed=0, duration_s=1.0, lane_width_m=3.5)
    observations, infos = env.reset(seed=0)
    agent.reset(seed=0)
    while env.agents:
        action = agent.act(observations["vehicle_0"], infos["vehicle_0"])
        observations, _, _, _, infos = env.step({"vehicle_0": action})


@pytest.mark.parametrize("name", ["idm", "aggressive"])
def test_rule_based_agents_read_the_lane_width_from_the_info(name: str) -> None:
    """On lanes of 2.5 m, a slow car 15 m ahead at y = 7.5 m (lane 3) is not in the ego's lane
    (lane 2, y = 5 m): the agent accelerates. Read with 4 m lanes, 7.5 m would be lane 2 and
    the car its leader: it brakes."""
    obs = np.zeros((3, 10), np.float32)
    obs[0, :4] = [1.0, 100.0, 5.0, 15.0]  # ego: lane 2 of 2.5 m lanes at 15 m/s
    obs[1, :4] = [1.0, 15.0, 2.5, 2.0]  # 15 m ahead, one 2.5 m lane to the right, 2 m/s
    info = {"lane_index": 2, "lanes_count": 5, "target_lane_index": 2}
    agent = load(name, desired_speed_mps=20.0) if name == "idm" else load(name)
    agent.reset(seed=0)
    narrow = agent.act(obs, {**info, "lane_width_m": 2.5})
    agent.reset(seed=0)
    wide = agent.act(obs, info)  # no lane_width_m: the 4 m default
    assert float(narrow["control"][1]) > 0.0
    assert float(wide["control"][1]) < 0.0
