"""Pictures of every scenario: a rendered frame and a bird's-eye plot of one whole episode.

For each scenario (``highway``, ``merge``, ``intersection``, ``roundabout``, ``town``) one
episode runs with seed 0 at medium density, 2 agents driven by
:class:`socialrow.agents.rule_based.IDMAgent`:

* ``scenario_<name>.png`` — the frame ``--seconds`` into the episode, drawn by
  :class:`socialrow.envs.rendering.RoadRenderer` in the scenario's view
  (:func:`~socialrow.envs.rendering.view_for`): A_ROW boxes (agents orange, NPCs yellow), the
  vehicles of the step's active violations outlined (violator red, victim blue);
* ``episode_<name>.png`` — matplotlib, the whole episode (until every agent is done, at most
  ``--max-seconds``): the lane centre lines of the network, every vehicle's path (agents in
  colour), the agents' A_ROW boxes every 2 s, and every violation event marked where it started
  with an arrow from the vehicle charged with it (``Episode.attribution``: the vehicle without
  priority under ``priority``, the intruder under ``geometric``) to the other one, labelled
  with the rule that decided it (``env.episode.priority_records``).

Usage::

    python examples/scenario_pictures.py                       # all, into docs/img
    python examples/scenario_pictures.py --scenarios merge --seconds 6 --out /tmp/img
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from PIL import Image

from socialrow.agents.rule_based import IDMAgent
from socialrow.envs import SCENARIOS, parallel_env
from socialrow.envs.rendering import RoadRenderer, lane_list

BOX_PERIOD_S = 2.0
"""Time between the agents' A_ROW boxes in the episode plot [s]."""
STRETCH_RATIO = 6.0
"""A road longer than this times its width is plotted with a stretched y axis."""
AGENT_COLORS = ("tab:orange", "tab:green", "tab:purple", "tab:brown")


def frame_of(env: Any, renderer: RoadRenderer) -> np.ndarray:
    """The env's current frame in its scenario's view (what ``env.render()`` draws once
    ``HighwayParallelEnv.render`` passes ``scenario`` and ``events``)."""
    state = env.episode.last
    row_of = state["row_of"]
    agent_rows = {row_of[env.episode.agent_id[a]] for a in env.agents}
    position = state["position"]
    centre = position[sorted(agent_rows)].mean(axis=0) if agent_rows else position.mean(axis=0)
    return renderer.render(
        env.road,
        centre,
        state["boxes"].corners,
        agent_rows,
        scenario=env.config.scenario,
        events=state["violations"],
    )


def run_episode(
    scenario: str, seconds: float, max_seconds: float, renderer: RoadRenderer
) -> dict[str, Any]:
    """One episode: the frame at ``seconds`` and what the episode plot needs."""
    env = parallel_env(scenario=scenario, density="medium", n_agents=2, seed=0)
    drivers = {agent: IDMAgent() for agent in env.possible_agents}
    for k, driver in enumerate(drivers.values()):
        driver.reset(seed=k)
    observations, infos = env.reset(seed=0)
    agent_ids = dict(env.episode.agent_id)
    paths: dict[int, list[tuple[float, float, float]]] = defaultdict(list)
    boxes: list[tuple[int, np.ndarray]] = []
    frame = None
    dt = env.config.dt_s
    box_every = round(BOX_PERIOD_S / dt)
    step = 0

    def record() -> None:
        state = env.episode.last
        t = step * dt
        ids = state["snapshot"].ids
        for vid, (x, y) in zip(ids.tolist(), state["position"].tolist(), strict=True):
            paths[vid].append((t, x, y))
        if step % box_every == 0:
            corners = state["boxes"].corners
            for agent in env.agents:
                vid = agent_ids[agent]
                boxes.append((vid, corners[state["row_of"][vid]].copy()))

    record()
    while env.agents and step * dt < max_seconds:
        actions = {a: drivers[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
        step += 1
        if env.agents or frame is None:
            record()
        if frame is None and step * dt >= seconds and env.agents:
            frame = frame_of(env, renderer)
    if frame is None:  # every agent was done before ``seconds``
        frame = frame_of(env, renderer)
    episode = env.episode
    return {
        "scenario": scenario,
        "frame": frame,
        "network": env.road.network,
        "paths": {vid: np.array(p) for vid, p in paths.items()},
        "agents": agent_ids,
        "boxes": boxes,
        "events": list(episode.tracker.events),
        "records": list(episode.priority_records),
        "attribution": episode.attribution,
        "seconds": step * dt,
    }


def charged_pair(event: Any, records: dict[tuple[int, int, float], Any], attribution: str):
    """``(violator, victim, rule)`` of a violation event under the episode's charge."""
    record = records.get((event.owner_id, event.intruder_id, round(event.start_s, 6)))
    rule = record.rule if record is not None else "none"
    if attribution == "priority" and record is not None:
        violator = record.yield_failure_id
    else:
        violator = event.responsible_id
    victim = event.owner_id if violator == event.intruder_id else event.intruder_id
    return violator, victim, rule


def position_at(path: np.ndarray | None, t_s: float) -> np.ndarray | None:
    """A vehicle's recorded position at ``t_s`` (nearest recorded step) [m]."""
    if path is None or not len(path):
        return None
    return path[int(np.argmin(np.abs(path[:, 0] - t_s))), 1:]


def lane_lines(network: Any, bounds: np.ndarray) -> list[np.ndarray]:
    """Centre lines of the network's lanes (``lane.position(s, 0)``), long straight lanes cut to
    ``bounds`` (``[[x_min, y_min], [x_max, y_max]]``, the vehicles' paths) [m]."""
    lines = []
    for lane in lane_list(network):
        start, end = 0.0, float(lane.length)
        if end > 2000.0:  # the highway's 100 km lanes: only where the vehicles drove
            s0 = lane.local_coordinates(bounds[0])[0]
            s1 = lane.local_coordinates(bounds[1])[0]
            start, end = max(0.0, min(s0, s1) - 30.0), min(end, max(s0, s1) + 30.0)
        n = max(2, int((end - start) / 1.0))
        lines.append(np.array([lane.position(s, 0.0) for s in np.linspace(start, end, n)]))
    return lines


def plot_episode(run: dict[str, Any], path: Path) -> None:
    """The bird's-eye PNG of one episode (module docstring)."""
    paths, agents = run["paths"], run["agents"]
    agent_color = {
        vid: AGENT_COLORS[k % len(AGENT_COLORS)] for k, vid in enumerate(agents.values())
    }
    all_points = np.concatenate([p[:, 1:] for p in paths.values()])
    bounds = np.array([all_points.min(axis=0), all_points.max(axis=0)])
    lines = lane_lines(run["network"], bounds)
    extent = np.concatenate([*lines, all_points])
    span = np.ptp(extent, axis=0)
    width = 12.0
    stretched = span[0] > STRETCH_RATIO * max(span[1], 1.0)  # a long thin road: stretch y
    height = 3.2 if stretched else float(np.clip(width * span[1] / max(span[0], 1.0), 3.0, 10.0))
    fig, ax = plt.subplots(figsize=(width, height + 0.8), dpi=90)
    for line in lines:
        ax.plot(line[:, 0], line[:, 1], color="0.8", lw=0.8, zorder=1)
    for vid, p in paths.items():
        if vid not in agent_color:
            ax.plot(p[:, 1], p[:, 2], color="tab:blue", lw=0.6, alpha=0.35, zorder=2)
    ax.plot([], [], color="tab:blue", lw=0.8, alpha=0.5, label="NPC paths")
    for agent, vid in agents.items():
        p = paths[vid]
        color = agent_color[vid]
        ax.plot(p[:, 1], p[:, 2], color=color, lw=2.2, zorder=4, label=f"{agent} path")
        ax.plot(*p[0, 1:], "o", color=color, ms=6, zorder=5)
    for vid, corners in run["boxes"]:
        closed = np.vstack([corners, corners[:1]])
        ax.fill(closed[:, 0], closed[:, 1], color=agent_color[vid], alpha=0.25, zorder=3)
        ax.plot(closed[:, 0], closed[:, 1], color=agent_color[vid], lw=0.8, zorder=3)
    records = {(r.owner_id, r.intruder_id, round(r.start_s, 6)): r for r in run["records"]}
    violations = [ev for ev in run["events"] if ev.kind == "violation"]
    headway = len(run["events"]) - len(violations)
    marked = False
    for event in violations:
        violator, victim, rule = charged_pair(event, records, run["attribution"])
        a = position_at(paths.get(violator), event.start_s)
        b = position_at(paths.get(victim), event.start_s)
        if a is None or b is None:
            continue
        involves_agent = violator in agent_color or victim in agent_color
        ax.annotate(
            "",
            xy=b,
            xytext=a,
            arrowprops={"arrowstyle": "->", "color": "red", "lw": 1.6 if involves_agent else 1.0},
            zorder=6,
        )
        ax.plot(*a, "x", color="red", ms=7, mew=2, zorder=7, label=None if marked else "violation")
        marked = True
        ax.text(
            a[0],
            a[1],
            f" {violator}→{victim}\n {rule}" if rule != "none" else f" {violator}→{victim}",
            fontsize=6.5,
            color="darkred",
            zorder=8,
        )
    if not stretched:
        ax.set_aspect("equal")
    ax.invert_yaxis()  # highway-env's y axis points down on screen, as in the rendered frames
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m] (stretched)" if stretched else "y [m]")
    ax.set_title(
        f"{run['scenario']}: one episode ({run['seconds']:.1f} s, seed 0, medium density, 2 idm "
        f"agents); {len(violations)} violations (arrow: charged → other, "
        f"{run['attribution']} attribution), {headway} headway intrusions; agents' A_ROW every "
        f"{BOX_PERIOD_S:g} s",
        fontsize=8.5,
    )
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def save_png(image: np.ndarray, path: Path) -> None:
    """An RGB frame as an optimised PNG."""
    Image.fromarray(image).save(path, optimize=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/img"), help="output folder")
    parser.add_argument(
        "--seconds", type=float, default=4.0, help="time of the rendered frame into the episode"
    )
    parser.add_argument(
        "--max-seconds", type=float, default=40.0, help="longest episode for the episode plot"
    )
    parser.add_argument(
        "--scenarios", default=",".join(SCENARIOS), help="comma-separated scenario names"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    renderer = RoadRenderer()
    for scenario in [s.strip() for s in args.scenarios.split(",") if s.strip()]:
        run = run_episode(scenario, args.seconds, args.max_seconds, renderer)
        frame_path = args.out / f"scenario_{scenario}.png"
        episode_path = args.out / f"episode_{scenario}.png"
        save_png(run["frame"], frame_path)
        plot_episode(run, episode_path)
        print(
            f"{scenario}: {frame_path} ({frame_path.stat().st_size // 1024} kB), "
            f"{episode_path} ({episode_path.stat().st_size // 1024} kB), "
            f"{run['seconds']:.1f} s, {len(run['events'])} events",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
