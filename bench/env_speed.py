"""Steps per second of stock highway-env against socialrow's env on both engines, in one run.

For every (vehicles, controlled vehicles) cell, three step functions are run in alternating
blocks of a few steps (round robin), so that load changes on the machine hit all of them alike:

* ``stock``: highway-env's ``highway-v0`` (``HighwayEnv``) ``env.step(action)`` with the fixed
  action IDLE for every controlled vehicle, Kinematics observation (``MultiAgentObservation``
  of Kinematics for several), rewards, info; ``vehicles`` is its ``vehicles_count`` (NPCs; the
  controlled vehicles come on top) at the default ``vehicles_density = 1``;
* ``vectorized``: ``socialrow.envs.parallel_env(engine="vectorized")``'s ``env.step``
  (highway-env's models on NumPy arrays, one world);
* ``highway_env``: ``socialrow.envs.parallel_env(engine="highway-env")``'s ``env.step`` (the
  reference engine: unmodified highway-env ``Road`` and vehicle objects).

Both socialrow envs hold as many vehicles as the stock road on their simulated stretch
(``density = 1000 · (vehicles + agents) / stretch_m`` veh/km), their agents are driven by the
``idm`` rule agent (its decisions are not timed) and their step includes socialrow's
observation, SCE reward and the whole metrics layer (A_ROW boxes and violation events of every
vehicle, THW/TTC, episode recorder; its share is the ``metrics`` column). Each side's world
step is timed apart (``world ms``): stock's and socialrow-on-highway-env's ``road.act()`` +
``road.step(dt)``, the vectorized engine's ``env.world.step()`` (``BatchedWorld.step``:
IDM/MOBIL, controller, kinematics, collisions and the traffic recycling, which the highway-env
engine does outside its road step). 10 Hz simulation and policy
(``simulation_frequency = policy_frequency = 10``).

Usage::

    python bench/env_speed.py                 # full grid, 100 steps per measurement
    python bench/env_speed.py --quick         # 2 x 2 cells, 20 steps: a smoke run
    python bench/env_speed.py --steps 200 --json bench/results/env_speed.json
    python bench/env_speed.py --skip-grid --scenarios merge,roundabout   # conflict rows only

``--json PATH`` writes ``{"meta", "cells", "presets"}``: every :class:`Cell` (rates in steps/s,
ratios against ``stock``, world times in ms, metrics shares, mean vehicle counts) and the same
measurement at socialrow's density presets (one dict per preset and agent count).

Conflict scenarios (``--scenarios``, default all): socialrow's env on ``merge``,
``intersection`` and ``roundabout``, on each engine, against stock ``merge-v0``,
``intersection-v0`` and ``roundabout-v0`` (10 Hz), the stock road topped up to as many vehicles
(:func:`bench_scenario`); ``--json PATH`` writes those rows to ``<stem>_scenarios.json`` beside
``PATH``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
from highway_env.envs.highway_env import HighwayEnv

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

VEHICLES: tuple[int, ...] = (10, 50, 100, 150)
AGENTS: tuple[int, ...] = (1, 4, 8)
QUICK_VEHICLES: tuple[int, ...] = (10, 50)
QUICK_AGENTS: tuple[int, ...] = (1, 4)
ENGINES: tuple[str, ...] = ("vectorized", "highway-env")
"""socialrow's engines, each measured against stock highway-env."""
IDLE = 1
"""``DiscreteMetaAction`` index of IDLE."""
BLOCK = 5
"""Steps run on one env before switching to the next [steps]."""
WARMUP = 3
"""Untimed steps before each measurement [steps]."""
CLOCK: Callable[[], float] = time.process_time
"""The timer: this process's CPU time by default (steady on a machine shared with other
jobs, which stretch wall time but not the work done); ``--clock wall`` for wall time."""


@dataclass
class Cell:
    """One cell of the table (rates in steps/s, world times in ms per step)."""

    vehicles: int
    """Stock highway-env's ``vehicles_count`` (NPCs; the agents come on top)."""
    agents: int
    steps: int
    stock: float
    """Stock ``highway-v0`` ``env.step``, steps/s."""
    stock_world_ms: float
    """Stock's ``road.act()`` + ``road.step(dt)`` per step [ms]."""
    vehicles_stock: float
    """Mean number of vehicles on stock's road over the timed steps."""
    vectorized: float | None = None
    """socialrow's ``parallel_env(engine="vectorized")`` ``env.step``, steps/s (``None``: the
    env rejects the cell)."""
    vectorized_ratio: float | None = None
    """``vectorized / stock`` (> 1: socialrow is faster)."""
    vectorized_world_ms: float | None = None
    """The vectorized engine's ``env.world.step()`` per step [ms]."""
    vectorized_metrics_share: float | None = None
    """Share of the vectorized env's step spent in the metrics layer."""
    vehicles_vectorized: float | None = None
    """Mean number of vehicles in the vectorized world over the timed steps."""
    highway_env: float | None = None
    """socialrow's ``parallel_env(engine="highway-env")`` ``env.step``, steps/s."""
    highway_env_ratio: float | None = None
    """``highway_env / stock``."""
    highway_env_world_ms: float | None = None
    """The highway-env engine's ``road.act()`` + ``road.step(dt)`` per step [ms]."""
    highway_env_metrics_share: float | None = None
    """Share of the highway-env engine's step spent in the metrics layer."""
    vehicles_highway_env: float | None = None
    """Mean number of vehicles on the highway-env engine's road over the timed steps."""


def highway_config(n_vehicles: int, n_agents: int) -> dict[str, Any]:
    """highway-env config of a cell: 10 Hz, Kinematics, DiscreteMetaAction, no time limit."""
    config: dict[str, Any] = {
        "vehicles_count": n_vehicles,
        "controlled_vehicles": n_agents,
        "simulation_frequency": 10,  # [Hz]
        "policy_frequency": 10,  # [Hz]
        "duration": 10_000,  # [s], never truncates here
    }
    if n_agents > 1:
        config["action"] = {
            "type": "MultiAgentAction",
            "action_config": {"type": "DiscreteMetaAction"},
        }
        config["observation"] = {
            "type": "MultiAgentObservation",
            "observation_config": {"type": "Kinematics"},
        }
    return config


def _round_robin(
    steppers: Sequence[Callable[[], object]],
    steps: int,
    on_start: Callable[[], None] | None = None,
) -> list[float]:
    """Run every step function ``steps`` times in alternating blocks of ``BLOCK`` steps;
    steps/s of each (its whole call timed). ``on_start`` is called after the untimed warm-up
    steps."""
    for _ in range(WARMUP):
        for step in steppers:
            step()
    if on_start is not None:
        on_start()
    times = [0.0] * len(steppers)
    done = 0
    while done < steps:
        block = min(BLOCK, steps - done)
        for k, step in enumerate(steppers):
            start = CLOCK()
            for _ in range(block):
                step()
            times[k] += CLOCK() - start
        done += block
    return [steps / t for t in times]


def _interleaved(
    step_a: Callable[[], object],
    step_b: Callable[[], object],
    steps: int,
    on_start: Callable[[], None] | None = None,
) -> tuple[float, float]:
    """Run both step functions ``steps`` times in alternating blocks; steps/s of each.
    ``on_start`` is called after the untimed warm-up steps."""
    rate_a, rate_b = _round_robin((step_a, step_b), steps, on_start)
    return rate_a, rate_b


# ------------------------------------------------------------------------------------------------
# Stock highway-v0 and socialrow's PettingZoo env, stepped in alternating blocks.
# ------------------------------------------------------------------------------------------------
def _timer(times: list[float]) -> Callable[[Callable[..., Any], int], Callable[..., Any]]:
    """``timed_into(method, k)``: ``method`` adding its ``CLOCK`` time to ``times[k]`` (a method
    already timed is returned as it is, so that hooking an object twice counts once)."""

    def timed_into(method: Callable[..., Any], k: int) -> Callable[..., Any]:
        if getattr(method, "_bench_timed", False):
            return method

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            start = CLOCK()
            try:
                return method(*args, **kwargs)
            finally:
                times[k] += CLOCK() - start

        wrapper._bench_timed = True  # type: ignore[attr-defined]
        return wrapper

    return timed_into


def highway_stepper(
    n_vehicles: int, n_agents: int, counts: list[int] | None = None, seed: int = 0
) -> tuple[Callable[[], None], list[float]]:
    """A step function of stock ``highway-v0`` (:func:`highway_config`, IDLE for every
    controlled vehicle). The returned list accumulates ``[env.step time, world time]`` [s], the
    world being ``road.act()`` and ``road.step(dt)``; ``counts``, when given, gets the number of
    vehicles on the road after every step."""
    env = HighwayEnv(config=highway_config(n_vehicles, n_agents))
    env.reset(seed=seed)
    action: int | tuple[int, ...] = IDLE if n_agents == 1 else (IDLE,) * n_agents
    times = [0.0, 0.0]
    timed_into = _timer(times)
    env.road.act = timed_into(env.road.act, 1)
    env.road.step = timed_into(env.road.step, 1)

    def step() -> None:
        start = CLOCK()
        env.step(action)
        times[0] += CLOCK() - start
        if counts is not None:
            counts.append(len(env.road.vehicles))

    step.env = env  # type: ignore[attr-defined]
    return step, times


def socialrow_stepper(
    n_vehicles: int,
    n_agents: int,
    density: str | float | None = None,
    scenario: str = "highway",
    counts: list[int] | None = None,
    engine: str | None = None,
) -> tuple[Callable[[], None], list[float]] | None:
    """A step function of ``socialrow.envs.parallel_env`` driven by ``idm`` agents.

    The density is chosen so that the env's simulated stretch holds ``n_vehicles`` vehicles
    (agents included): ``density = 1000 · n_vehicles / stretch_m`` [vehicles/km], unless a
    preset is given. ``engine`` is ``parallel_env``'s (``None``: its default, the vectorized
    engine wherever it runs). The returned list accumulates ``[env.step time, metrics time,
    world time]`` [s] of the calls (``CLOCK``): the metrics are
    ``ViolationTracker.update_snapshot`` (A_ROW boxes and violation events of every vehicle)
    and ``EpisodeRecorder.update`` (THW, TTC, lanes); the world is highway-env's
    ``road.act()`` and ``road.step(dt)`` on the highway-env engine (``env.road`` is the live
    road there) and ``env.world.step()`` on the vectorized engine (where ``env.road`` is a view
    rebuilt on each access). The agents' own decisions and resets are not timed. ``None`` when
    the cell is outside the env's valid configurations. ``scenario`` picks the road (then give
    ``density``); ``counts``, when given, gets the number of vehicles on the road after every
    step. The step function's ``env`` attribute is the env.
    """
    from socialrow.agents import load
    from socialrow.envs import parallel_env
    from socialrow.envs.config import EnvConfig

    stretch_m = EnvConfig().stretch_m
    try:
        env = parallel_env(
            scenario=scenario,
            density=density if density is not None else 1000.0 * n_vehicles / stretch_m,
            n_agents=n_agents,
            seed=0,
            duration_s=1e4,
            engine=engine,
        )
    except (ValueError, TypeError):
        return None
    vectorized = hasattr(type(env), "world")  # the vectorized envs expose their arrays' world
    drivers = {a: load("idm") for a in env.possible_agents}
    times = [0.0, 0.0, 0.0]
    timed_into = _timer(times)

    def vehicle_count() -> int:
        if vectorized:
            return int(env.world.state.alive[0].sum())
        return len(env.road.vehicles)

    episode = [0]

    def reset() -> tuple[dict, dict]:
        for k, driver in enumerate(drivers.values()):
            driver.reset(seed=k)
        out = env.reset(seed=episode[0])
        episode[0] += 1
        tracker, recorder = env.episode.tracker, env.episode.recorder  # new ones per episode
        tracker.update_snapshot = timed_into(tracker.update_snapshot, 1)  # type: ignore[method-assign]
        recorder.update = timed_into(recorder.update, 1)  # type: ignore[method-assign]
        if vectorized:  # one world for every episode: hooked once
            world = env.world
            world.step = timed_into(world.step, 2)
        else:  # a new live road per episode
            road = env.road
            road.act = timed_into(road.act, 2)
            road.step = timed_into(road.step, 2)
        return out

    state = list(reset())

    def step() -> None:
        if not env.agents:
            state[:] = reset()
        obs, infos = state
        actions = {a: drivers[a].act(obs[a], infos[a]) for a in env.agents}
        start = CLOCK()
        out = env.step(actions)
        times[0] += CLOCK() - start
        state[:] = [out[0], out[4]]
        if counts is not None:
            counts.append(vehicle_count())

    step.env = env  # type: ignore[attr-defined]
    return step, times


def bench_cell(
    n_vehicles: int,
    n_agents: int,
    steps: int,
    density: str | float | None = None,
    engines: Sequence[str] = ENGINES,
) -> Cell:
    """Stock ``highway-v0`` with ``n_vehicles`` NPCs and ``n_agents`` controlled vehicles
    against socialrow's env on each of ``engines`` with as many vehicles (or at the preset
    ``density``), round robin in blocks of ``BLOCK`` steps; only ``env.step`` is timed."""
    counts_stock: list[int] = []
    step_stock, times_stock = highway_stepper(n_vehicles, n_agents, counts_stock)
    sides: dict[str, tuple[Callable[[], None], list[float], list[int]]] = {}
    for engine in engines:
        counts: list[int] = []
        made = socialrow_stepper(
            n_vehicles + n_agents, n_agents, density, counts=counts, engine=engine
        )
        if made is not None:
            sides[engine] = (*made, counts)

    def restart() -> None:  # the warm-up steps do not count
        for times in [times_stock] + [side[1] for side in sides.values()]:
            times[:] = [0.0] * len(times)
        counts_stock.clear()
        for side in sides.values():
            side[2].clear()

    _round_robin([step_stock] + [side[0] for side in sides.values()], steps, on_start=restart)
    stock = steps / times_stock[0]
    cell = Cell(
        vehicles=n_vehicles,
        agents=n_agents,
        steps=steps,
        stock=stock,
        stock_world_ms=1e3 * times_stock[1] / steps,
        vehicles_stock=float(np.mean(counts_stock)),
    )
    for engine, (_, times, counts) in sides.items():
        key = engine.replace("-", "_")
        rate = steps / times[0]
        setattr(cell, key, rate)
        setattr(cell, f"{key}_ratio", rate / stock)
        setattr(cell, f"{key}_world_ms", 1e3 * times[2] / steps)
        setattr(cell, f"{key}_metrics_share", times[1] / times[0])
        setattr(cell, f"vehicles_{key}", float(np.mean(counts)))
    return cell


def bench_socialrow_env(
    n_vehicles: int,
    n_agents: int,
    steps: int,
    density: str | float | None = None,
    engine: str | None = None,
) -> tuple[float, float, float] | None:
    """``(stock, socialrow, metrics share)``: steps/s of stock ``highway-v0`` (its full step)
    with as many vehicles and of socialrow's env on ``engine``, in alternating blocks of
    ``BLOCK`` steps, and the metrics layer's share of socialrow's step. ``None`` outside the
    env's configurations."""
    made = socialrow_stepper(n_vehicles, n_agents, density, engine=engine)
    if made is None:
        return None
    step, times = made
    step_stock, _ = highway_stepper(n_vehicles - n_agents, n_agents)

    def restart() -> None:  # the warm-up steps do not count
        times[:] = [0.0] * len(times)

    rate_stock, _ = _interleaved(step_stock, step, steps, on_start=restart)
    return rate_stock, steps / times[0], times[1] / times[0]


def run(
    vehicles: Sequence[int], agents: Sequence[int], steps: int, progress: bool = True
) -> list[Cell]:
    """Measure every (vehicles, agents) cell."""
    cells = []
    for n_vehicles in vehicles:
        for n_agents in agents:
            cell = bench_cell(n_vehicles, n_agents, steps)
            cells.append(cell)
            if progress:
                print(format_row(cell), flush=True)
    return cells


HEADER = (
    f"{'vehicles':>8} {'agents':>6} | {'stock':>7} {'world ms':>8} | "
    f"{'vectorized':>10} {'vs stock':>8} {'world ms':>8} {'metrics':>7} | "
    f"{'highway-env':>11} {'vs stock':>8} {'world ms':>8} {'metrics':>7}"
)


def _engine_columns(cell: Cell, key: str, width: int) -> str:
    rate = getattr(cell, key)
    if rate is None:
        return f"{'-':>{width}} {'-':>8} {'-':>8} {'-':>7}"
    return (
        f"{rate:{width}.1f} {getattr(cell, f'{key}_ratio'):7.1f}x "
        f"{getattr(cell, f'{key}_world_ms'):8.2f} "
        f"{100 * getattr(cell, f'{key}_metrics_share'):6.1f}%"
    )


def format_row(cell: Cell) -> str:
    """One table row; rates in steps/s."""
    return (
        f"{cell.vehicles:8d} {cell.agents:6d} | {cell.stock:7.1f} {cell.stock_world_ms:8.2f} | "
        f"{_engine_columns(cell, 'vectorized', 10)} | {_engine_columns(cell, 'highway_env', 11)}"
    )


def run_presets(agents: Sequence[int], steps: int) -> list[dict[str, Any]]:
    """socialrow's env at the density presets, on both engines, against stock with as many
    vehicles; one dict per (preset, agents): ``density`` and the :class:`Cell` fields."""
    from socialrow.envs import DENSITY_PRESETS
    from socialrow.envs.config import EnvConfig

    print(
        "\ndensity presets (400 m stretch): socialrow env on both engines vs stock highway-env, "
        "same vehicle count"
    )
    print(f"{'density':>8} {HEADER}")
    rows = []
    for name, density in DENSITY_PRESETS.items():
        total = EnvConfig(density_veh_km=density).total_vehicles
        for n_agents in agents:
            if total <= n_agents:
                continue
            cell = bench_cell(total - n_agents, n_agents, steps, density=name)
            if cell.vectorized is None and cell.highway_env is None:
                continue
            rows.append({"density": name, "total_vehicles": total, **asdict(cell)})
            print(f"{name:>8} {format_row(cell)}", flush=True)
    return rows


# ------------------------------------------------------------------------------------------------
# Conflict scenarios: socialrow's env against stock highway-env's env of the same road.
# ------------------------------------------------------------------------------------------------
STOCK_IDS: dict[str, str] = {
    "merge": "merge-v0",
    "intersection": "intersection-v0",
    "roundabout": "roundabout-v0",
}
"""The stock highway-env env of each conflict scenario's road."""
SCENARIO_NAMES: tuple[str, ...] = tuple(STOCK_IDS)
SCENARIO_DENSITY = "medium"
"""socialrow's density in the scenario rows; the stock road is filled to as many vehicles."""
SPAWN_GAP_M = 12.0
"""Least distance of a vehicle added to a stock road from every other vehicle [m]."""


@dataclass
class ScenarioRow:
    """One conflict scenario: socialrow's env on one engine and stock highway-env's,
    interleaved."""

    scenario: str
    stock_id: str
    agents: int
    steps: int
    target_vehicles: int
    """Vehicles (agents included) socialrow's density asks for; the stock road is topped up to
    this many before each step (untimed)."""
    vehicles_stock: float
    """Mean number of vehicles on stock highway-env's road over the timed steps."""
    vehicles_socialrow: float
    """Mean number of vehicles on socialrow's road over the timed steps."""
    stock: float
    """Stock ``env.step``, steps/s."""
    socialrow: float
    """socialrow's ``env.step`` (metrics on), steps/s."""
    ratio: float
    """socialrow / stock (> 1: socialrow is faster)."""
    metrics_share: float
    """Share of socialrow's step spent in the tracker and the recorder."""
    world_stock_ms: float = 0.0
    """Stock's world step (``road.act()`` + ``road.step(dt)``) per env step [ms]."""
    world_socialrow_ms: float = 0.0
    """socialrow's world step per env step [ms]: on the highway-env engine highway-env's
    ``RegulatedRoad`` (priorities enforced; merge-v0 and roundabout-v0 use a plain ``Road``,
    nobody yields there), on the vectorized engine ``env.world.step()`` (its ``GraphWorld``,
    traffic upkeep included)."""
    rest_stock_ms: float = 0.0
    """The rest of stock's ``env.step`` [ms]: its Kinematics observation, reward, info."""
    rest_socialrow_ms: float = 0.0
    """The rest of socialrow's ``env.step`` [ms]: the episode layer (lane-graph frame,
    observation, A_ROW, priorities, PET, recorder, reward, infos) and traffic upkeep."""
    engine: str = "highway-env"
    """socialrow's engine (``parallel_env(engine=…)``)."""


def stock_config(scenario: str) -> dict[str, Any]:
    """Stock env config: 10 Hz simulation and policy, no time limit, stock traffic spawning off
    (the bench tops the road up itself), everything else the env's default."""
    config: dict[str, Any] = {
        "simulation_frequency": 10,  # [Hz]
        "policy_frequency": 10,  # [Hz]
        "duration": 10_000,  # [s], never truncates here
    }
    if scenario == "intersection":
        config["spawn_probability"] = 0.0  # the top-up below replaces it
    return config


STOCK_DESTINATIONS: dict[str, tuple[str, ...]] = {
    "intersection": ("o0", "o1", "o2", "o3"),
}
"""Exits a vehicle added to a stock road is routed to (intersection-v0 removes vehicles without
a route); elsewhere they get none and take random turns."""


def top_up(
    road: Any,
    n_vehicles: int,
    rng: np.random.Generator,
    destinations: Sequence[str] = (),
    tries: int = 50,
) -> None:
    """Add highway-env ``IDMVehicle`` s on random lanes of ``road`` (uniform along the network's
    length, at least :data:`SPAWN_GAP_M` from every vehicle, routed to a random one of
    ``destinations``, or with no route) until it holds ``n_vehicles``."""
    from highway_env.vehicle.behavior import IDMVehicle

    network = road.network
    lanes = [
        (index_from, index_to, k, lane)
        for index_from, tos in network.graph.items()
        for index_to, lanes in tos.items()
        for k, lane in enumerate(lanes)
        if lane.length > 15.0
    ]
    weights = np.array([lane.length for *_, lane in lanes])
    weights = weights / weights.sum()
    for _ in range(tries):
        if len(road.vehicles) >= n_vehicles:
            return
        index_from, index_to, k, lane = lanes[int(rng.choice(len(lanes), p=weights))]
        s = float(rng.uniform(0.0, lane.length - 10.0))
        position = lane.position(s, 0.0)
        if any(np.linalg.norm(v.position - position) < SPAWN_GAP_M for v in road.vehicles):
            continue
        speed = float(min(lane.speed_limit or 10.0, 10.0))
        vehicle = IDMVehicle.make_on_lane(
            road, (index_from, index_to, k), longitudinal=s, speed=speed
        )
        if destinations:
            vehicle.plan_route_to(destinations[int(rng.integers(len(destinations)))])
            if not vehicle.route:
                continue
        road.vehicles.append(vehicle)


def stock_stepper(
    scenario: str, n_vehicles: int, counts: list[int], seed: int = 0
) -> tuple[Callable[[], None], list[float]]:
    """A step function of stock highway-env's env of ``scenario`` (``gymnasium.make``,
    unwrapped), ``IDLE`` for its ego vehicle; the road is topped up to ``n_vehicles`` before
    every step (untimed). The returned list accumulates the ``env.step`` time and its world
    part (``road.act()``, ``road.step(dt)``) [s]."""
    import gymnasium
    import highway_env  # noqa: F401  (registers the ids)

    with warnings.catch_warnings():  # "merge-v0 is out of date": v0 is the road we mean
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gymnasium.make(STOCK_IDS[scenario], config=stock_config(scenario)).unwrapped
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    times = [0.0, 0.0]
    timed_into = _timer(times)
    env.road.act = timed_into(env.road.act, 1)
    env.road.step = timed_into(env.road.step, 1)

    def step() -> None:
        top_up(env.road, n_vehicles, rng, STOCK_DESTINATIONS.get(scenario, ()))
        start = CLOCK()
        env.step(IDLE)
        times[0] += CLOCK() - start
        counts.append(len(env.road.vehicles))

    return step, times


def bench_scenario(
    scenario: str, steps: int, n_agents: int = 1, engine: str = "highway-env"
) -> ScenarioRow:
    """socialrow's ``parallel_env(scenario=…, engine=engine)`` (``idm`` agents, metrics on)
    against stock highway-env's env of that road with as many vehicles, in alternating
    blocks of ``BLOCK`` steps; only ``env.step`` is timed on either side."""
    from socialrow.envs.config import EnvConfig

    target = EnvConfig.build(
        scenario=scenario, density=SCENARIO_DENSITY, n_agents=n_agents
    ).total_vehicles
    counts_socialrow: list[int] = []
    counts_stock: list[int] = []
    made = socialrow_stepper(
        target, n_agents, SCENARIO_DENSITY, scenario, counts_socialrow, engine=engine
    )
    if made is None:
        raise ValueError(f"socialrow rejects scenario {scenario!r}")
    step_socialrow, times_socialrow = made
    step_stock, times_stock = stock_stepper(scenario, target, counts_stock)

    def restart() -> None:  # the warm-up steps do not count
        times_socialrow[:] = [0.0] * len(times_socialrow)
        times_stock[:] = [0.0] * len(times_stock)
        counts_socialrow.clear()
        counts_stock.clear()

    _interleaved(step_stock, step_socialrow, steps, on_start=restart)
    stock, socialrow = steps / times_stock[0], steps / times_socialrow[0]
    return ScenarioRow(
        scenario=scenario,
        stock_id=STOCK_IDS[scenario],
        agents=n_agents,
        steps=steps,
        target_vehicles=target,
        vehicles_stock=float(np.mean(counts_stock)),
        vehicles_socialrow=float(np.mean(counts_socialrow)),
        stock=stock,
        socialrow=socialrow,
        ratio=socialrow / stock,
        metrics_share=times_socialrow[1] / times_socialrow[0],
        world_stock_ms=1e3 * times_stock[1] / steps,
        world_socialrow_ms=1e3 * times_socialrow[2] / steps,
        rest_stock_ms=1e3 * (times_stock[0] - times_stock[1]) / steps,
        rest_socialrow_ms=1e3 * (times_socialrow[0] - times_socialrow[2]) / steps,
        engine=engine,
    )


SCENARIO_HEADER = (
    f"{'scenario':>12} {'engine':>11} {'stock env':>15} | "
    f"{'vehicles stock':>14} {'socialrow':>9} | "
    f"{'stock':>7} {'socialrow':>9} {'ratio':>6} {'metrics':>7} | "
    f"{'world ms stock':>14} {'socialrow':>9} | {'rest ms stock':>13} {'socialrow':>9} "
    f"{'ratio':>6}"
)


def format_scenario_row(row: ScenarioRow) -> str:
    """One row of the scenario table; rates in steps/s."""
    return (
        f"{row.scenario:>12} {row.engine:>11} {row.stock_id:>15} | {row.vehicles_stock:14.1f} "
        f"{row.vehicles_socialrow:9.1f} | {row.stock:7.1f} {row.socialrow:9.1f} "
        f"{row.ratio:5.2f}x {100 * row.metrics_share:6.1f}% | {row.world_stock_ms:14.2f} "
        f"{row.world_socialrow_ms:9.2f} | {row.rest_stock_ms:13.2f} "
        f"{row.rest_socialrow_ms:9.2f} {row.rest_stock_ms / row.rest_socialrow_ms:5.2f}x"
    )


def run_scenarios(
    scenarios: Sequence[str], steps: int, engines: Sequence[str] = ENGINES
) -> list[ScenarioRow]:
    """One row per conflict scenario and socialrow engine, printed as it is measured."""
    print(
        f"\nconflict scenarios ({SCENARIO_DENSITY} density, 1 agent): socialrow env vs stock "
        "highway-env env of the same road, same vehicle count"
    )
    print(SCENARIO_HEADER)
    rows = []
    for scenario in scenarios:
        for engine in engines:
            row = bench_scenario(scenario, steps, engine=engine)
            rows.append(row)
            print(format_scenario_row(row), flush=True)
    return rows


def parse_scenarios(text: str) -> list[str]:
    """``--scenarios``: ``all``, ``none`` or a comma-separated list of :data:`SCENARIO_NAMES`."""
    if text == "all":
        return list(SCENARIO_NAMES)
    if text == "none":
        return []
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in STOCK_IDS]
    if unknown:
        raise argparse.ArgumentTypeError(
            f"unknown scenario(s) {', '.join(unknown)}: use {', '.join(SCENARIO_NAMES)}, "
            "all or none"
        )
    return names


def _meta(steps: int, clock: str) -> dict[str, Any]:
    return {
        "steps": steps,
        "clock": clock,
        "python": platform.python_version(),
        "highway_env": version("highway-env"),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table and optionally write JSON. Returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 x 2 cells, 20 steps each")
    parser.add_argument("--steps", type=int, default=None, help="timed steps per measurement")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument(
        "--clock", choices=("cpu", "wall"), default="cpu", help="process CPU time or wall time"
    )
    parser.add_argument(
        "--scenarios",
        type=parse_scenarios,
        default=list(SCENARIO_NAMES),
        help="conflict scenarios to bench against stock highway-env: all (default), none, or "
        f"a comma-separated list of {', '.join(SCENARIO_NAMES)}",
    )
    parser.add_argument(
        "--skip-grid",
        action="store_true",
        help="skip the highway grid and the density presets (run the scenario rows only)",
    )
    args = parser.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    steps = args.steps or (20 if args.quick else 100)
    vehicles, agents = (QUICK_VEHICLES, QUICK_AGENTS) if args.quick else (VEHICLES, AGENTS)
    print(f"steps/s ({args.clock} time), {steps} timed steps per measurement, 10 Hz, one process")
    cells: list[Cell] = []
    if not args.skip_grid:
        print(HEADER)
        cells = run(vehicles, agents, steps)
        presets = run_presets(agents, steps)
    scenario_steps = args.steps or (30 if args.quick else 300)
    rows = run_scenarios(args.scenarios, scenario_steps) if args.scenarios else []
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        if not args.skip_grid:
            payload = {
                "meta": _meta(steps, args.clock),
                "cells": [asdict(cell) for cell in cells],
                "presets": presets,
            }
            args.json.write_text(json.dumps(payload, indent=2) + "\n")
        if rows:
            path = args.json.with_name(f"{args.json.stem}_scenarios.json")
            payload = {
                "meta": {**_meta(scenario_steps, args.clock), "density": SCENARIO_DENSITY},
                "rows": [asdict(row) for row in rows],
            }
            path.write_text(json.dumps(payload, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
