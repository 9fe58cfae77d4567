"""Steps per second of stock highway-env against socialrow's vectorized engine, in one run.

For every vehicle count (50 / 100 / 150 NPCs, 4 controlled vehicles), measured in alternating
blocks of a few steps so that load changes on the machine hit both sides alike (the helpers of
``bench/env_speed.py``):

* ``stock full``: highway-env's ``highway-v0`` ``env.step`` (Kinematics observation, 10 Hz;
  ``env_speed.highway_config``), IDLE for every controlled vehicle;
* ``stock world``: its ``road.act(); road.step(dt)`` only;
* ``vec B=1 full``: ``socialrow.envs.parallel_env(engine="vectorized")``'s ``env.step`` with
  its observation, SCE reward and the whole metrics layer (A_ROW boxes and violation events of
  every vehicle, THW/TTC, episode recorder), agents driven by the ``idm`` rule agent (not timed);
* ``vec B=1 world``: :meth:`BatchedWorld.step` of one world (IDM/MOBIL, controller, bicycle
  model, collisions, recycling), agents holding their lane at the IDM acceleration of their
  lane (computed outside the timed region);
* ``vec B=64 world`` / ``full`` / ``metrics=False``: 64 worlds per step, as
  ``BatchedWorld.step``, as :class:`socialrow.envs.vectorized.VectorEnv` ``step`` with the
  full per-world metrics layer, and as ``VectorEnv(metrics=False)`` (observations, THW/TTC and
  SCE terms batched, no A_ROW tracking); reported as vehicle-steps/s (worlds × vehicles ×
  steps / s) next to stock highway-env's world step in vehicle-steps/s;
* ``best of 7``: the fastest of 7 blocks of 10 ``BatchedWorld.step`` (B = 1 and B = 64), not
  interleaved — the uncontended speed when other jobs load the machine unevenly;
* ``ratio, best blocks``: the B = 1 ``env.step`` ratio of both sides' fastest blocks (stock:
  7 blocks of 3 steps; socialrow: 15 blocks of 20), one after the other. Interleaving makes
  each socialrow block follow a stock block, whose ~30 ms of Python evict the caches socialrow's
  step then refills (0.57 ms against 0.37 ms per step measured at 50 vehicles); this column
  is the step a user's loop sees, the interleaved one the stricter figure.

The vectorized worlds hold the same number of vehicles as the stock road: socialrow's density
preset ``medium`` (100 veh/km over all lanes) on a stretch of ``1000 · vehicles / 100`` m.

Usage::

    python bench/vector_speed.py                 # 50/100/150 vehicles, 60 timed steps
    python bench/vector_speed.py --quick         # 50 vehicles, 15 steps: a smoke run
    python bench/vector_speed.py --json bench/results/vector_speed.json --readme README.md
    python bench/vector_speed.py --from-json bench/results/vector_speed.json --readme README.md

The last line regenerates the README's table from the committed JSON without measuring.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from highway_env.envs.highway_env import HighwayEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_speed's helpers
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from env_speed import (
    IDLE,
    SCENARIO_DENSITY,
    STOCK_IDS,
    WARMUP,
    _interleaved,
    highway_config,
    stock_stepper,
)

from socialrow.agents import load
from socialrow.envs import parallel_env
from socialrow.envs.config import EnvConfig
from socialrow.envs.vectorized import BatchedWorld, VectorEnv

VEHICLES: tuple[int, ...] = (50, 100, 150)
AGENTS = 4
DENSITY_VEH_KM = 100.0
"""Density of the vectorized worlds [veh/km, all lanes]; the stretch is sized to the count."""
WORLDS = 64
LONG = {"duration_s": 1e4, "route_length_m": 1e9}  # never truncated, never arriving


def vector_config(n_vehicles: int) -> dict[str, Any]:
    """EnvConfig options of a world holding ``n_vehicles`` NPCs plus the agents."""
    total = n_vehicles + AGENTS
    return {
        "density": DENSITY_VEH_KM,
        "n_agents": AGENTS,
        "stretch_m": 1000.0 * total / DENSITY_VEH_KM,
        **LONG,
    }


def stock_env(n_vehicles: int) -> HighwayEnv:
    env = HighwayEnv(config=highway_config(n_vehicles, AGENTS))
    env.reset(seed=0)
    return env


def vec_env_stepper(n_vehicles: int) -> Callable[[], None]:
    """``env.step`` of the vectorized PettingZoo env; only ``env.step`` is timed."""
    env = parallel_env(engine="vectorized", seed=0, **vector_config(n_vehicles))
    drivers = {a: load("idm") for a in env.possible_agents}
    state: dict[str, Any] = {}

    def reset() -> None:
        for k, driver in enumerate(drivers.values()):
            driver.reset(seed=k)
        state["obs"], state["infos"] = env.reset()

    reset()
    timer = {"t": 0.0}

    def step() -> None:
        if not env.agents:
            reset()
        actions = {a: drivers[a].act(state["obs"][a], state["infos"][a]) for a in env.agents}
        start = time.perf_counter()
        state["obs"], _, _, _, state["infos"] = env.step(actions)
        timer["t"] += time.perf_counter() - start

    step.timer = timer  # type: ignore[attr-defined]
    return step


def world_stepper(n_vehicles: int, num_worlds: int) -> Callable[[], None]:
    """``BatchedWorld.step`` of ``num_worlds`` worlds; the agents' IDM command is not timed."""
    config = EnvConfig.build(**vector_config(n_vehicles))
    world = BatchedWorld(config, num_worlds)
    for b in range(num_worlds):
        world.reset_world(b, gymnasium.utils.seeding.np_random(b)[0])
    bw = np.arange(num_worlds)[:, None]
    keep = np.ones((num_worlds, AGENTS), dtype=np.int64)
    zero = np.zeros((num_worlds, AGENTS))
    timer = {"t": 0.0}

    def step() -> None:
        accel = np.clip(world.idm()[bw, world.agent_slots], -5.0, 5.0)
        world.command(keep, zero, accel)
        start = time.perf_counter()
        world.step()
        timer["t"] += time.perf_counter() - start

    step.timer = timer  # type: ignore[attr-defined]
    return step


def vector_env_stepper(
    n_vehicles: int, num_worlds: int, metrics: bool = True
) -> Callable[[], None]:
    """``VectorEnv.step`` of ``num_worlds`` worlds (keep lane, IDM acceleration not timed)."""
    config = EnvConfig.build(**vector_config(n_vehicles))
    venv = VectorEnv(config, num_worlds, seed=0, metrics=metrics)
    venv.reset()
    world = venv.world
    bw = np.arange(num_worlds)[:, None]
    maneuver = np.ones((num_worlds, AGENTS), dtype=np.int64)
    timer = {"t": 0.0}

    def step() -> None:
        accel = np.clip(world.idm()[bw, world.agent_slots], -5.0, 5.0)
        control = np.stack([np.zeros_like(accel), accel], axis=-1)
        start = time.perf_counter()
        venv.step({"maneuver": maneuver, "control": control})
        timer["t"] += time.perf_counter() - start

    step.timer = timer  # type: ignore[attr-defined]
    return step


def timed_rate(
    stock_step: Callable[[], object], stepper: Callable[[], None], steps: int
) -> tuple[float, float]:
    """Interleave ``stock_step`` and ``stepper``; return (stock steps/s, stepper steps/s), the
    latter from the time spent inside its own timed region after the untimed warm-up steps
    (the first of which loads the compiled kernels)."""
    timer = stepper.timer  # type: ignore[attr-defined]
    rate_stock, _ = _interleaved(stock_step, stepper, steps, on_start=lambda: timer.update(t=0.0))
    return rate_stock, steps / timer["t"]


def best_rate(stepper: Callable[[], None], repeats: int = 7, block: int = 10) -> float:
    """Steps/s of the fastest of ``repeats`` blocks of ``block`` steps (not interleaved): an
    estimate of the uncontended speed on a machine that other jobs load unevenly."""
    timer = stepper.timer  # type: ignore[attr-defined]
    for _ in range(WARMUP):
        stepper()
    best = float("inf")
    for _ in range(repeats):
        timer["t"] = 0.0
        for _ in range(block):
            stepper()
        best = min(best, timer["t"] / block)
    return 1.0 / best


def run_cell(n_vehicles: int, steps: int, steps_b64: int) -> dict[str, Any]:
    total = n_vehicles + AGENTS
    stock = stock_env(n_vehicles)
    action = (IDLE,) * AGENTS
    dt = 1 / stock.config["simulation_frequency"]

    def stock_full() -> None:
        stock.step(action)

    def stock_world() -> None:
        stock.road.act()
        stock.road.step(dt)

    vec1_stepper = vec_env_stepper(n_vehicles)
    full_stock, vec1_full = timed_rate(stock_full, vec1_stepper, steps)
    stock_timer = {"t": 0.0}

    def stock_full_timed() -> None:
        start = time.perf_counter()
        stock.step(action)
        stock_timer["t"] += time.perf_counter() - start

    stock_full_timed.timer = stock_timer  # type: ignore[attr-defined]
    # uncontended B = 1 ratio: each side's fastest block (stock's steps are ~100x longer)
    stock_full_best = best_rate(stock_full_timed, block=3)
    vec1_full_best = best_rate(vec1_stepper, repeats=15, block=20)
    world_stock, vec1_world = timed_rate(stock_world, world_stepper(n_vehicles, 1), steps)
    world_stock_b, vec64_world = timed_rate(
        stock_world, world_stepper(n_vehicles, WORLDS), steps_b64
    )
    _, vec64_full = timed_rate(stock_world, vector_env_stepper(n_vehicles, WORLDS), steps_b64)
    vec64_world_best = best_rate(world_stepper(n_vehicles, WORLDS))
    vec1_world_best = best_rate(world_stepper(n_vehicles, 1))
    _, vec64_lean = timed_rate(
        stock_world, vector_env_stepper(n_vehicles, WORLDS, metrics=False), steps_b64
    )
    vec64_full_best = best_rate(vector_env_stepper(n_vehicles, WORLDS))
    vec64_lean_best = best_rate(vector_env_stepper(n_vehicles, WORLDS, metrics=False))
    return {
        "vehicles": total,
        "agents": AGENTS,
        "stock_full_steps_s": full_stock,
        "vec_b1_full_steps_s": vec1_full,
        "b1_full_ratio": vec1_full / full_stock,
        "stock_full_best_steps_s": stock_full_best,
        "vec_b1_full_best_steps_s": vec1_full_best,
        "b1_full_best_ratio": vec1_full_best / stock_full_best,
        "stock_world_steps_s": world_stock,
        "vec_b1_world_steps_s": vec1_world,
        "b1_world_ratio": vec1_world / world_stock,
        "stock_world_vehicle_steps_s": world_stock_b * total,
        "vec_b64_world_vehicle_steps_s": vec64_world * WORLDS * total,
        "b64_world_ratio": vec64_world * WORLDS / world_stock_b,
        "vec_b64_full_vehicle_steps_s": vec64_full * WORLDS * total,
        "vec_b64_lean_vehicle_steps_s": vec64_lean * WORLDS * total,
        "vec_b1_world_best_steps_s": vec1_world_best,
        "vec_b64_world_best_vehicle_steps_s": vec64_world_best * WORLDS * total,
        "vec_b64_full_best_vehicle_steps_s": vec64_full_best * WORLDS * total,
        "vec_b64_lean_best_vehicle_steps_s": vec64_lean_best * WORLDS * total,
    }


def preset_cell(steps: int) -> dict[str, Any]:
    """The call a trainer makes: ``vector_env(num_worlds=64, n_agents=4, density="medium")``
    (its default stretch, 40 vehicles a world, 40 s episodes with resets), ``step`` with the
    metrics on and off, interleaved and best of 7 blocks; vehicle-steps/s counts the vehicles
    on the road at each step."""
    from socialrow.envs import vector_env

    venvs = {
        m: vector_env(num_worlds=WORLDS, n_agents=AGENTS, density="medium", seed=0, metrics=m)
        for m in (True, False)
    }
    counted = {m: {"t": 0.0, "vehicle_steps": 0} for m in venvs}
    maneuver = np.ones((WORLDS, AGENTS), dtype=np.int64)

    def stepper(metrics: bool) -> Callable[[], None]:
        venv, timer = venvs[metrics], counted[metrics]
        venv.reset()
        world = venv.world
        bw = np.arange(WORLDS)[:, None]

        def step() -> None:
            accel = np.clip(world.idm()[bw, world.agent_slots], -5.0, 5.0)
            control = np.stack([np.zeros_like(accel), accel], axis=-1)
            vehicles = int(world.state.alive.sum())
            start = time.perf_counter()
            venv.step({"maneuver": maneuver, "control": control})
            timer["t"] += time.perf_counter() - start
            timer["vehicle_steps"] += vehicles

        step.timer = timer  # type: ignore[attr-defined]
        return step

    full, lean = stepper(True), stepper(False)
    for _ in range(WARMUP):
        full()
        lean()
    for timer in counted.values():
        timer.update(t=0.0, vehicle_steps=0)
    for _ in range(steps):  # alternating single steps: load hits both alike
        full()
        lean()
    rates = {m: counted[m]["vehicle_steps"] / counted[m]["t"] for m in venvs}
    best = {}
    for metrics, step in ((True, full), (False, lean)):
        timer = counted[metrics]
        fastest = 0.0
        for _ in range(7):
            timer.update(t=0.0, vehicle_steps=0)
            for _ in range(10):
                step()
            fastest = max(fastest, timer["vehicle_steps"] / timer["t"])
        best[metrics] = fastest
    return {
        "worlds": WORLDS,
        "agents": AGENTS,
        "density": "medium",
        "vehicles_per_world": float(np.mean(venvs[True].world.state.alive.sum(axis=1))),
        "full_vehicle_steps_s": rates[True],
        "lean_vehicle_steps_s": rates[False],
        "full_best_vehicle_steps_s": best[True],
        "lean_best_vehicle_steps_s": best[False],
    }


def scenario_env_stepper(
    scenario: str, engine: str, n_agents: int, counts: list[int] | None = None
) -> Callable[[], None]:
    """``env.step`` of ``parallel_env(scenario=…, engine=…)`` (medium density, idm agents, no
    time limit); only ``env.step`` is timed (``step.timer``); ``counts`` gets the vehicles on
    the road after each step."""
    env = parallel_env(
        scenario=scenario, density=SCENARIO_DENSITY, n_agents=n_agents, seed=0, engine=engine,
        duration_s=1e4,
    )  # fmt: skip
    drivers = {a: load("idm") for a in env.possible_agents}
    state: dict[str, Any] = {"episode": 0}

    def reset() -> None:
        for k, driver in enumerate(drivers.values()):
            driver.reset(seed=k)
        state["obs"], state["infos"] = env.reset(seed=state["episode"])
        state["episode"] += 1

    reset()
    timer = {"t": 0.0}

    def step() -> None:
        if not env.agents:
            reset()
        actions = {a: drivers[a].act(state["obs"][a], state["infos"][a]) for a in env.agents}
        start = time.perf_counter()
        state["obs"], _, _, _, state["infos"] = env.step(actions)
        timer["t"] += time.perf_counter() - start
        if counts is not None:
            counts.append(
                int(env.world.state.alive.sum())
                if engine == "vectorized"
                else len(env.road.vehicles)
            )

    step.timer = timer  # type: ignore[attr-defined]
    return step


def scenario_vector_stepper(
    scenario: str, n_agents: int, metrics: bool = True, per_world: bool = False
) -> Callable[[], None]:
    """``vector_env(64, scenario=…, metrics=…).step`` (medium density, keep-lane agents at zero
    command; ``per_world``: each world's own metrics layer instead of the batched one);
    ``step.timer`` holds the time and the vehicle-steps."""
    from socialrow.envs import vector_env

    venv = vector_env(
        num_worlds=WORLDS, scenario=scenario, density=SCENARIO_DENSITY, n_agents=n_agents,
        seed=0, duration_s=1e4, metrics=metrics,
    )  # fmt: skip
    venv.per_world = per_world  # type: ignore[attr-defined]
    venv.reset()
    action = {"maneuver": np.ones((WORLDS, n_agents), np.int64),
              "control": np.zeros((WORLDS, n_agents, 2))}  # fmt: skip
    timer = {"t": 0.0, "vehicle_steps": 0}

    def step() -> None:
        vehicles = int(venv.world.state.alive.sum())
        start = time.perf_counter()
        venv.step(action)
        timer["t"] += time.perf_counter() - start
        timer["vehicle_steps"] += vehicles

    step.timer = timer  # type: ignore[attr-defined]
    return step


def scenario_cell(scenario: str, steps: int, n_agents: int = 1) -> dict[str, Any]:
    """One network scenario: stock highway-env's env of that road (topped up to as many
    vehicles, ``bench/env_speed.py``'s :func:`stock_stepper`), socialrow's ``parallel_env``
    on the highway-env engine and on the vectorized engine (B = 1), interleaved, and stock's
    and the vectorized engine's fastest blocks (as the highway's ``ratio, best blocks``); then
    ``vector_env(64, …)`` (B = 64) with the batched metrics layer, with the metrics world by
    world (``per_world``, the layer before it was batched) and with ``metrics=False``,
    alternating single steps."""
    from socialrow.envs.config import EnvConfig

    target = EnvConfig.build(
        scenario=scenario, density=SCENARIO_DENSITY, n_agents=n_agents
    ).total_vehicles
    counts_stock: list[int] = []
    counts_vec: list[int] = []
    stock, stock_times = stock_stepper(scenario, target, counts_stock)
    vec = scenario_env_stepper(scenario, "vectorized", n_agents, counts_vec)
    ref = scenario_env_stepper(scenario, "highway-env", n_agents)

    def restart() -> None:
        stock_times[:] = [0.0] * len(stock_times)
        vec.timer["t"] = ref.timer["t"] = 0.0  # type: ignore[attr-defined]
        counts_stock.clear()
        counts_vec.clear()

    def both() -> None:
        vec()
        ref()

    _interleaved(stock, both, steps, on_start=restart)
    stock_rate = steps / stock_times[0]
    vec_rate = steps / vec.timer["t"]  # type: ignore[attr-defined]
    ref_rate = steps / ref.timer["t"]  # type: ignore[attr-defined]
    stock_timer = {"t": 0.0}

    def stock_timed() -> None:
        before = stock_times[0]
        stock()
        stock_timer["t"] += stock_times[0] - before

    stock_timed.timer = stock_timer  # type: ignore[attr-defined]
    # uncontended B = 1 ratio, as on the highway: each side's fastest block
    stock_best = best_rate(stock_timed, block=3)
    vec_best = best_rate(vec, repeats=15, block=20)
    b64 = {
        "full": scenario_vector_stepper(scenario, n_agents),
        "per_world": scenario_vector_stepper(scenario, n_agents, per_world=True),
        "lean": scenario_vector_stepper(scenario, n_agents, metrics=False),
    }
    for stepper in b64.values():
        for _ in range(WARMUP):
            stepper()
        stepper.timer.update(t=0.0, vehicle_steps=0)  # type: ignore[attr-defined]
    for _ in range(max(steps // 10, 5)):
        for stepper in b64.values():
            stepper()
    rate = {
        name: stepper.timer["vehicle_steps"] / stepper.timer["t"]  # type: ignore[attr-defined]
        for name, stepper in b64.items()
    }
    return {
        "scenario": scenario,
        "stock_id": STOCK_IDS[scenario],
        "agents": n_agents,
        "vehicles_stock": float(np.mean(counts_stock)),
        "vehicles_vectorized": float(np.mean(counts_vec)),
        "stock_steps_s": stock_rate,
        "reference_steps_s": ref_rate,
        "vec_b1_steps_s": vec_rate,
        "b1_vs_stock": vec_rate / stock_rate,
        "b1_vs_reference": vec_rate / ref_rate,
        "stock_best_steps_s": stock_best,
        "vec_b1_best_steps_s": vec_best,
        "b1_best_vs_stock": vec_best / stock_best,
        "vec_b64_vehicle_steps_s": rate["full"],
        "vec_b64_per_world_vehicle_steps_s": rate["per_world"],
        "vec_b64_lean_vehicle_steps_s": rate["lean"],
    }


def _best(row: dict[str, Any]) -> str:
    """The best-blocks ratio of a scenario row (absent from older JSONs)."""
    ratio = row.get("b1_best_vs_stock")
    return "–" if ratio is None else f"{ratio:.0f}×"


def _rate(row: dict[str, Any], key: str) -> str:
    """A vehicle-steps/s column absent from older JSONs."""
    value = row.get(key)
    return "–" if value is None else f"{value:,.0f}"


def _best_ratio(row: dict[str, Any]) -> str:
    """The B = 1 ratio of both sides' fastest blocks (absent from older JSONs)."""
    ratio = row.get("b1_full_best_ratio")
    return "–" if ratio is None else f"{ratio:.0f}×"


def markdown(payload: dict[str, Any]) -> str:
    """The README's table (between the ``vector_speed table`` markers) from the JSON."""
    lines = [
        "| vehicles (4 controlled) | stock `env.step` | vectorized B=1 `env.step` | **ratio** "
        "| ratio, best blocks | stock world step | vectorized B=1 world step | **ratio** "
        "| B=64 world step [vehicle-steps/s] | **vs stock** "
        "| B=64 `vector_env` step, metrics on / off [vehicle-steps/s] "
        "| best of 7 blocks: B=64 `vector_env` step, metrics on / off |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in payload["rows"]:
        lines.append(
            f"| {r['vehicles']} | {r['stock_full_steps_s']:.1f} | {r['vec_b1_full_steps_s']:.0f} "
            f"| **{r['b1_full_ratio']:.1f}×** | {_best_ratio(r)} | {r['stock_world_steps_s']:.1f} "
            f"| {r['vec_b1_world_steps_s']:.0f} | **{r['b1_world_ratio']:.0f}×** "
            f"| {r['vec_b64_world_vehicle_steps_s']:,.0f} | **{r['b64_world_ratio']:.0f}×** "
            f"| {r['vec_b64_full_vehicle_steps_s']:,.0f} / "
            f"{r['vec_b64_lean_vehicle_steps_s']:,.0f} "
            f"| {r['vec_b64_full_best_vehicle_steps_s']:,.0f} / "
            f"{r['vec_b64_lean_best_vehicle_steps_s']:,.0f} |"
        )
    out = "\n".join(lines) + "\n"
    scenarios = payload.get("scenarios")
    if scenarios:
        out += (
            "\n| scenario (medium, 1 controlled) | stock env | vehicles | stock `env.step` "
            "| socialrow highway-env engine | vectorized B=1 `env.step` | **vs stock** "
            "| vs stock, best blocks | vs highway-env engine "
            "| B=64 `vector_env` step, metrics on / per world / off [vehicle-steps/s] |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        )
        for r in scenarios:
            out += (
                f"| {r['scenario']} | `{r['stock_id']}` | {r['vehicles_vectorized']:.0f} "
                f"| {r['stock_steps_s']:.1f} | {r['reference_steps_s']:.1f} "
                f"| {r['vec_b1_steps_s']:.0f} | **{r['b1_vs_stock']:.0f}×** "
                f"| {_best(r)} | {r['b1_vs_reference']:.0f}× "
                f"| {r['vec_b64_vehicle_steps_s']:,.0f} / "
                f"{_rate(r, 'vec_b64_per_world_vehicle_steps_s')} / "
                f"{_rate(r, 'vec_b64_lean_vehicle_steps_s')} |\n"
            )
    preset = payload.get("preset")
    if preset:
        out += (
            f'\n`vector_env(num_worlds=64, n_agents=4, density="medium").step` '
            f"({preset['vehicles_per_world']:.0f} vehicles a world, episodes resetting): "
            f"**{preset['full_vehicle_steps_s']:,.0f} vehicle-steps/s with the metrics on** "
            f"({preset['full_best_vehicle_steps_s']:,.0f} in the best block of 10 steps), "
            f"{preset['lean_vehicle_steps_s']:,.0f} with `metrics=False` "
            f"({preset['lean_best_vehicle_steps_s']:,.0f}).\n"
        )
    load = payload["meta"].get("load_average")
    if load:
        out += (
            f"\nRates in steps/s unless marked, one process on the shared 2-core development "
            f"machine (load average {load[0]:.1f} at the end of the run); the ratios, measured "
            f"in alternating blocks, are what counts.\n"
        )
    return out


README_BEGIN, README_END = "<!-- vector_speed table -->", "<!-- /vector_speed table -->"


def write_readme(path: Path, payload: dict[str, Any]) -> None:
    """Replace the block between the markers of ``path`` with :func:`markdown`."""
    text = path.read_text()
    if README_BEGIN not in text or README_END not in text:
        raise SystemExit(f"{path}: no {README_BEGIN} … {README_END} block to replace")
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    path.write_text(f"{head}{README_BEGIN}\n{markdown(payload)}{README_END}{tail}")


HEADER = (
    f"{'veh':>4} | {'stock full':>10} {'vec B=1':>8} {'ratio':>7} | {'stock world':>11} "
    f"{'vec B=1':>8} {'ratio':>7} | {'B=64 world veh-st/s':>19} {'vs stock':>8} | "
    f"{'B=64 full veh-st/s':>18} {'metrics=False':>13} | best of 7: {'B=1 world':>9} "
    f"{'B=64 world veh-st/s':>19} | best blocks: {'B=1 full':>8} {'ratio':>7}"
)


def format_row(row: dict[str, Any]) -> str:
    return (
        f"{row['vehicles']:4d} | {row['stock_full_steps_s']:10.1f} "
        f"{row['vec_b1_full_steps_s']:8.1f} "
        f"{row['b1_full_ratio']:6.1f}x | {row['stock_world_steps_s']:11.1f} "
        f"{row['vec_b1_world_steps_s']:8.1f} {row['b1_world_ratio']:6.1f}x | "
        f"{row['vec_b64_world_vehicle_steps_s']:19,.0f} {row['b64_world_ratio']:7.0f}x | "
        f"{row['vec_b64_full_vehicle_steps_s']:18,.0f} {row['vec_b64_lean_vehicle_steps_s']:13,.0f}"
        f" | {'':>10} {row['vec_b1_world_best_steps_s']:9.0f} "
        f"{row['vec_b64_world_best_vehicle_steps_s']:19,.0f} | {'':>12} "
        f"{row['vec_b1_full_best_steps_s']:8.1f} {row['b1_full_best_ratio']:6.1f}x"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the table and optionally write JSON. Returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="50 vehicles, 15 steps")
    parser.add_argument("--steps", type=int, default=None, help="timed steps per measurement")
    parser.add_argument("--json", type=Path, default=None, help="write the results here")
    parser.add_argument(
        "--readme", type=Path, default=None, help="rewrite this README's vector_speed table"
    )
    parser.add_argument(
        "--scenarios",
        default="merge,intersection,roundabout",
        help="network scenarios with a stock env to measure (comma-separated; none: highway only)",
    )
    parser.add_argument(
        "--from-json",
        type=Path,
        default=None,
        help="do not measure: regenerate --readme from this JSON",
    )
    args = parser.parse_args(argv)
    if args.from_json is not None:
        if args.readme is None:
            parser.error("--from-json needs --readme")
        write_readme(args.readme, json.loads(args.from_json.read_text()))
        return 0
    steps = args.steps or (15 if args.quick else 60)
    vehicles = (50,) if args.quick else VEHICLES
    print(
        f"{AGENTS} controlled vehicles, 10 Hz, one process; steps/s unless marked; "
        f"{steps} timed steps (B=64: {max(steps // 3, 5)})"
    )
    print(HEADER)
    rows = []
    for n_vehicles in vehicles:
        row = run_cell(n_vehicles, steps, max(steps // 3, 5))
        rows.append(row)
        print(format_row(row), flush=True)
    scenarios = []
    names = [] if args.scenarios == "none" else [n.strip() for n in args.scenarios.split(",")]
    if args.quick:
        names = names[:1]
    for name in names:
        row = scenario_cell(name, steps)
        scenarios.append(row)
        print(
            f"{name:>12}: stock {row['stock_steps_s']:.1f}, highway-env engine "
            f"{row['reference_steps_s']:.1f}, vectorized B=1 {row['vec_b1_steps_s']:.0f} steps/s "
            f"({row['b1_vs_stock']:.0f}x stock, best blocks "
            f"{row['b1_best_vs_stock']:.0f}x); B=64 {row['vec_b64_vehicle_steps_s']:,.0f} "
            f"(per world {row['vec_b64_per_world_vehicle_steps_s']:,.0f}, metrics=False "
            f"{row['vec_b64_lean_vehicle_steps_s']:,.0f}) vehicle-steps/s",
            flush=True,
        )
    preset = preset_cell(steps)
    print(
        f"vector_env(64, n_agents=4, density='medium'): metrics on "
        f"{preset['full_vehicle_steps_s']:,.0f} (best {preset['full_best_vehicle_steps_s']:,.0f})"
        f", off {preset['lean_vehicle_steps_s']:,.0f} "
        f"(best {preset['lean_best_vehicle_steps_s']:,.0f}) vehicle-steps/s"
    )
    payload = {
        "meta": {
            "steps": steps,
            "worlds": WORLDS,
            "density_veh_km": DENSITY_VEH_KM,
            "python": platform.python_version(),
            "highway_env": version("highway-env"),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "load_average": os.getloadavg(),
        },
        "rows": rows,
        "preset": preset,
        "scenarios": scenarios,
    }
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
    if args.readme is not None:
        write_readme(args.readme, payload)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
