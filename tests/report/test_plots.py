"""The figures of ``socialrow reproduce``: every image is written as PNG and SVG and has real
content (many colours, each model's colour, not mostly white); bars, boxes and event marks are
counted on the figure before it is saved; bad inputs are one-line errors naming the input."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import matplotlib.image
import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.colors import to_rgb
from matplotlib.figure import Figure
from matplotlib.text import Annotation

from socialrow.evaluate import SUMMARY_METRICS, TABLE_COLUMNS, summary_rows
from socialrow.report import plots

MODELS = ("idm", "sf-hldm", "my-checkpoint")
DENSITIES = ("low", "high")


# ---------------------------------------------------------------------------- helpers
def assert_real_image(png: Path, colors: Sequence[str] = (), min_pixels: int = 30) -> None:
    """The PNG decodes to a sizeable image of many colours, not mostly white, in which every
    colour of ``colors`` covers at least ``min_pixels`` pixels (within 8/255)."""
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = matplotlib.image.imread(png)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300
    rgb = np.round(image[..., :3] * 255).astype(np.int64).reshape(-1, 3)
    assert len(np.unique(rgb @ np.array([65536, 256, 1]))) > 100, "too few distinct colours"
    ink = (rgb.min(axis=1) < 235).mean()
    assert ink > 0.03, f"the image is mostly white ({ink:.1%} ink)"
    for color in colors:
        target = np.round(np.array(to_rgb(color)) * 255)
        near = (np.abs(rgb - target).max(axis=1) <= 8).sum()
        assert near >= min_pixels, f"colour {color} drawn on only {near} pixels"


def assert_real_svg(svg: Path) -> None:
    """The SVG parses and draws paths."""
    assert svg.stat().st_size > 5000
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    assert sum(1 for e in root.iter() if e.tag.endswith("path")) > 20


def assert_written(paths: list[Path], stem: Path) -> tuple[Path, Path]:
    png, svg = paths
    assert png == stem.with_name(stem.name + ".png") and svg == stem.with_name(stem.name + ".svg")
    assert png.is_file() and svg.is_file()
    assert_real_svg(svg)
    return png, svg


def fake_rows(models: Sequence[str] = MODELS, episodes: int = 4) -> list[dict[str, Any]]:
    """Journal-like episode rows with distinct, reproducible metric values."""
    rng = np.random.default_rng(7)
    rows = []
    for d, density in enumerate(DENSITIES):
        for m, model in enumerate(models):
            for episode in range(episodes):
                row: dict[str, Any] = {"agent": model, "density": density, "episode": episode}
                for k, metric in enumerate(SUMMARY_METRICS):
                    row[metric] = 1.0 + m + d + 0.3 * k + float(rng.uniform(0.0, 1.0))
                row.update(distance_m=300.0, duration_s=20.0, thw_below_1s_s=2.0)
                rows.append(row)
    return rows


def fake_trace(
    *,
    curved: bool = False,
    label: str = "idm",
    speed_mps: float = 25.0,
    n_npc: int = 3,
    steps: int = 41,
    dt_s: float = 0.1,
) -> SimpleNamespace:
    """A stand-in with exactly the attributes of an ``EpisodeTrace``: vehicle 10 (the agent
    ``vehicle_0``) and NPCs 11… drive straight along x in their lanes or, ``curved``, around
    a circle of radius 40 m; two violation events (10 intrudes 11, 12 charged for entering 10)."""
    t_s = np.arange(steps) * dt_s
    ids = np.arange(10, 11 + n_npc)
    step = np.repeat(np.arange(steps), len(ids))
    vehicle_id = np.tile(ids, steps)
    lane = vehicle_id - 10
    speed = np.where(lane == 0, speed_mps, 20.0 + lane)
    travelled = speed * t_s[step] + 15.0 * lane
    if curved:
        angle = travelled / 40.0
        x, y = 40.0 * np.cos(angle), 40.0 * np.sin(angle)
        heading = angle + np.pi / 2
    else:
        x, y, heading = travelled, 4.0 * lane, np.zeros_like(travelled)
    length, width = np.full_like(x, 5.0), np.full_like(x, 2.0)
    ahead = np.stack([np.cos(heading), np.sin(heading)], axis=1)
    side = np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    reach = 2.5 + 0.8 * speed  # an A_ROW box from the rear bumper to 0.8 s ahead
    centre = np.stack([x, y], axis=1)
    rear = centre - 2.5 * ahead
    box = np.stack(
        [
            rear - side,
            rear + reach[:, None] * ahead - side,
            rear + reach[:, None] * ahead + side,
            rear + side,
        ],
        axis=1,
    )
    phase = np.linspace(0.0, 6.0, steps)
    thw = (1.5 + np.sin(phase) + 0.02 * speed_mps)[None, :].copy()
    thw[0, ::7] = np.inf  # no leader at times
    thw[0, 3] = 14.0  # beyond the clip
    return SimpleNamespace(
        meta={
            "scenario": "roundabout" if curved else "highway",
            "density": "low",
            "seed": 0,
            "episode": 0,
            "agents": {"vehicle_0": label},
            "dt_s": dt_s,
        },
        t_s=t_s,
        step=step,
        vehicle_id=vehicle_id,
        x=x,
        y=y,
        heading=heading,
        speed=speed.astype(float),
        length=length,
        width=width,
        box=box,
        agent=np.where(vehicle_id == 10, 0, -1),
        agent_names=["vehicle_0"],
        speed_mps=(speed_mps + np.sin(phase))[None, :],
        accel_mps2=(np.cos(phase) * (0.5 + speed_mps / 30.0))[None, :],
        thw_s=thw,
        violations=np.minimum(np.arange(steps) // 10, 2)[None, :].astype(float),
        event_t_s=np.array([1.0, 2.5]),
        event_owner=np.array([11, 10]),
        event_intruder=np.array([10, 12]),
        event_responsible=np.array([10, 12]),
        event_kind=np.array(["violation", "headway_intrusion"]),
    )


def event_labels(fig: Figure) -> list[Annotation]:
    return [
        t
        for ax in fig.axes
        for t in ax.texts
        if isinstance(t, Annotation) and t.get_gid() == plots.EVENT_LABEL_GID
    ]


def box_count(fig: Figure) -> int:
    return sum(
        len(c.get_paths())
        for ax in fig.axes
        for c in ax.collections
        if isinstance(c, PolyCollection) and c.get_gid() == plots.BOX_GID
    )


# ---------------------------------------------------------------------------- colours
def test_model_colors_fixed_stable_and_distinct() -> None:
    colors = plots.model_colors(["SF-HLDM", "idm", "run-a", "run-b", "idm"])
    assert list(colors) == ["SF-HLDM", "idm", "run-a", "run-b"]
    assert colors["SF-HLDM"] == plots.MODEL_COLORS["sf-hldm"]
    assert colors["idm"] == plots.MODEL_COLORS["idm"]
    assert len(set(colors.values())) == 4
    assert plots.model_colors(["run-a"])["run-a"] == colors["run-a"]  # whatever else is drawn
    many = plots.model_colors([f"run-{k}" for k in range(len(plots.EXTRA_COLORS))])
    assert len(set(many.values())) == len(plots.EXTRA_COLORS)


# ---------------------------------------------------------------------------- metric bars
def test_metric_bars_one_bar_per_model_density_metric(tmp_path: Path) -> None:
    summary = summary_rows(fake_rows())
    fig = plots.figure_metric_bars(summary)
    bars = sum(len(ax.patches) for ax in fig.axes)
    assert bars == len(MODELS) * len(DENSITIES) * len(TABLE_COLUMNS)
    titles = {ax.get_title() for ax in fig.axes}
    assert {title for _, title in TABLE_COLUMNS} <= titles
    whiskers = sum(len(ax.containers) for ax in fig.axes)
    assert whiskers == 2 * len(MODELS) * len(TABLE_COLUMNS)  # a bar and an error container each
    heights = [p.get_height() for p in fig.axes[0].patches]
    assert heights[0] == pytest.approx(summary[0]["avg_speed_mps_mean"])

    stem = tmp_path / "figs" / "table4_bars"
    png, _ = assert_written(plots.metric_bars(summary, stem), stem)
    assert_real_image(png, list(plots.model_colors(MODELS).values()), min_pixels=300)


def test_metric_bars_reads_summary_json_with_missing_values(tmp_path: Path) -> None:
    summary = summary_rows(fake_rows(models=("idm", "dqfd")))
    summary[0]["min_thw_s_mean"] = None  # how summary.json writes an infinite mean
    summary[1]["min_thw_s_ci95"] = float("nan")
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(summary, default=lambda v: None).replace("NaN", "null"))
    metrics = [("min_thw_s", "Minimum THW (s)"), "row_violations"]
    fig = plots.figure_metric_bars(path, metrics)
    assert sum(len(ax.patches) for ax in fig.axes) == 2 * len(DENSITIES) * len(metrics)
    assert any(t.get_text() == "n/a" for t in fig.axes[0].texts)
    assert fig.axes[1].get_title() == "row_violations"
    png, _ = assert_written(plots.metric_bars(path, tmp_path / "bars", metrics), tmp_path / "bars")
    assert_real_image(png, [plots.MODEL_COLORS["idm"], plots.MODEL_COLORS["dqfd"]])


def test_metric_bars_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="summary: no rows"):
        plots.metric_bars([], tmp_path / "bars")
    empty = tmp_path / "summary.json"
    empty.write_text("[]")
    with pytest.raises(ValueError, match=r"summary\.json: no rows"):
        plots.figure_metric_bars(empty)
    with pytest.raises(ValueError, match=r"not a readable summary\.json"):
        plots.figure_metric_bars(tmp_path / "absent.json")
    summary = summary_rows(fake_rows())
    with pytest.raises(ValueError, match="'no_such_metric'"):
        plots.figure_metric_bars(summary, [("no_such_metric", "?")])
    with pytest.raises(ValueError, match="'agent' and 'density'"):
        plots.figure_metric_bars([{"avg_speed_mps_mean": 1.0}])
    assert not list(tmp_path.glob("bars*"))


# ---------------------------------------------------------------------------- distributions
def test_distributions_per_model(tmp_path: Path) -> None:
    traces = {
        "idm": [fake_trace(speed_mps=22.0), fake_trace(speed_mps=24.0, curved=True)],
        "sf-hldm": [fake_trace(label="sf-hldm", speed_mps=30.0)],
    }
    fig = plots.figure_distributions(traces)
    assert len(fig.axes) == 3
    for ax in fig.axes:
        legend = ax.get_legend()
        assert legend is not None
        assert [t.get_text().split(" ")[0] for t in legend.get_texts()] == ["idm", "sf-hldm"]
    thw_ax = fig.axes[0]
    assert thw_ax.get_xlim()[1] <= plots.THW_CLIP_S + 1.0  # clipped, infinities left out

    stem = tmp_path / "distributions"
    png, _ = assert_written(plots.distributions(traces, stem), stem)
    assert_real_image(png, [plots.MODEL_COLORS["idm"], plots.MODEL_COLORS["sf-hldm"]])


def test_distributions_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="traces_by_model: no models"):
        plots.distributions({}, tmp_path / "d")
    with pytest.raises(ValueError, match=r"traces_by_model\['idm'\]: no traces"):
        plots.distributions({"idm": []}, tmp_path / "d")


# ---------------------------------------------------------------------------- training curves
def write_episodes_csv(run: Path, n: int, offset: float) -> None:
    run.mkdir(parents=True)
    with (run / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["step", "episode", "agent", "return", "steps", "crashed"])
        for k in range(n):
            ret = offset + 0.1 * k + np.sin(k)
            writer.writerow([40 * (k + 1), k, "vehicle_0", f"{ret:.4f}", 40, 0])


def write_tensorboard_run(run: Path, n: int) -> None:
    """A DQN-baseline run: no episodes.csv, ``train/episode_return`` in ``tensorboard/``."""
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run / "tensorboard"))
    for k in range(n):
        writer.add_scalar("train/episode_return", -5.0 + 0.05 * k + np.cos(k), 30 * (k + 1))
        writer.add_scalar("train/epsilon", 1.0 / (k + 1), 30 * (k + 1))
    writer.close()


def test_training_curves_episodes_csv_and_tensorboard(tmp_path: Path) -> None:
    write_episodes_csv(tmp_path / "sfhldm", 60, offset=2.0)
    write_tensorboard_run(tmp_path / "dqfd", 50)
    steps, returns = plots.read_returns(tmp_path / "dqfd")
    assert steps.tolist() == [30.0 * (k + 1) for k in range(50)]
    assert returns[0] == pytest.approx(-4.0)
    runs = {"SF-HLDM": tmp_path / "sfhldm", "DQfD": tmp_path / "dqfd"}
    fig = plots.figure_training_curves(runs, window=10)
    ax = fig.axes[0]
    assert len(ax.lines) == 2 and len(ax.collections) == 2  # a mean line and a ± std band each
    assert ax.lines[0].get_xdata()[-1] == 60 * 40

    stem = tmp_path / "curves"
    png, _ = assert_written(plots.training_curves(runs, stem, window=10), stem)
    assert_real_image(png, [plots.MODEL_COLORS["sf-hldm"], plots.MODEL_COLORS["dqfd"]])


def test_training_curves_bad_inputs(tmp_path: Path) -> None:
    (tmp_path / "empty_run").mkdir()
    with pytest.raises(ValueError, match=r"empty_run: no episodes\.csv"):
        plots.training_curves({"a": tmp_path / "empty_run"}, tmp_path / "c")
    with pytest.raises(ValueError, match="missing_run: no such training run directory"):
        plots.training_curves({"a": tmp_path / "missing_run"}, tmp_path / "c")
    write_episodes_csv(tmp_path / "ok", 5, offset=0.0)
    with pytest.raises(ValueError, match="window"):
        plots.training_curves({"a": tmp_path / "ok"}, tmp_path / "c", window=0)
    with pytest.raises(ValueError, match="runs: give at least one"):
        plots.training_curves({}, tmp_path / "c")
    assert not list(tmp_path.glob("c.*"))


# ---------------------------------------------------------------------------- bird's eye
@pytest.mark.parametrize("curved", [False, True], ids=["straight", "curved"])
def test_birds_eye_paths_boxes_and_events(tmp_path: Path, curved: bool) -> None:
    trace = fake_trace(curved=curved)
    fig = plots.figure_birds_eye(trace, box_every_s=1.0)
    vehicles = 4
    assert box_count(fig) == 5 * vehicles  # t = 0, 1, 2, 3, 4 s
    labels = event_labels(fig)
    assert [label.get_text().splitlines()[0] for label in labels] == [
        "vehicle_0→#11",
        "#12→vehicle_0",
    ]
    assert "headway intrusion" in labels[1].get_text()
    arrows = [
        t for t in fig.axes[0].texts if t.get_gid() == plots.EVENT_ARROW_GID
    ]  # responsible → other party
    assert len(arrows) == 2
    first = np.flatnonzero((trace.step == 10) & (trace.vehicle_id == 10))[0]
    assert labels[0].xy == pytest.approx((trace.x[first], trace.y[first]))
    ax = fig.axes[0]
    x0, x1 = ax.get_xlim()
    y_lo, y_hi = sorted(ax.get_ylim())
    assert x0 <= trace.x.min() and x1 >= trace.x.max()
    assert y_lo <= trace.y.min() and y_hi >= trace.y.max()
    if curved:  # equal scale: a circle stays a circle
        assert (x1 - x0) == pytest.approx(y_hi - y_lo, rel=0.35)

    stem = tmp_path / "birds_eye"
    png, _ = assert_written(plots.birds_eye(trace, stem, box_every_s=1.0), stem)
    assert_real_image(
        png,
        [
            plots.MODEL_COLORS["idm"],
            plots.EVENT_STYLES["violation"][1],
            plots.EVENT_STYLES["headway_intrusion"][1],
        ],
    )


def test_birds_eye_without_events_and_bad_inputs(tmp_path: Path) -> None:
    trace = fake_trace()
    for name in ("event_t_s", "event_owner", "event_intruder", "event_responsible"):
        setattr(trace, name, np.zeros(0))
    trace.event_kind = np.zeros(0, "<U17")
    fig = plots.figure_birds_eye(trace, box_every_s=2.0)
    assert event_labels(fig) == []
    assert box_count(fig) == 3 * 4  # t = 0, 2, 4 s
    with pytest.raises(ValueError, match="box_every_s"):
        plots.birds_eye(trace, tmp_path / "b", box_every_s=0.0)
    empty = fake_trace()
    for name in ("step", "vehicle_id", "x", "y", "agent"):
        setattr(empty, name, np.zeros(0))
    empty.box = np.zeros((0, 4, 2))
    with pytest.raises(ValueError, match="trace: no vehicle rows"):
        plots.birds_eye(empty, tmp_path / "b")


# ---------------------------------------------------------------------------- a real episode
@pytest.fixture(scope="module")
def roundabout_trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s ``idm`` episode on the dense roundabout, recorded and saved as a real trace."""
    from socialrow.agents import load
    from socialrow.envs import parallel_env
    from socialrow.report.trace import TraceRecorder

    env = parallel_env(scenario="roundabout", density="high", n_agents=1, duration_s=3)
    agents = {name: load("idm") for name in env.possible_agents}
    for k, agent in enumerate(agents.values()):
        agent.reset(seed=k)
    observations, infos = env.reset(seed=3)
    recorder = TraceRecorder(env, meta={"agents": dict.fromkeys(env.possible_agents, "idm")})
    recorder.observe(env, infos)
    while env.agents:
        actions = {a: agents[a].act(observations[a], infos[a]) for a in env.agents}
        observations, _, _, _, infos = env.step(actions)
        recorder.observe(env, infos)
    env.close()
    return recorder.trace().save(tmp_path_factory.mktemp("trace") / "roundabout.npz")


def test_real_trace_birds_eye_and_distributions(roundabout_trace: Path, tmp_path: Path) -> None:
    from socialrow.report.trace import load_trace

    trace = load_trace(roundabout_trace)
    fig = plots.figure_birds_eye(trace, box_every_s=1.0)
    n_events = len(trace.event_t_s)
    assert n_events > 0  # this dense roundabout episode has violation events
    assert len(event_labels(fig)) == n_events
    on_second = np.flatnonzero(np.abs(trace.t_s - np.round(trace.t_s)) < 1e-3)  # t = 0, 1, 2 … s
    assert box_count(fig) == int(np.isin(trace.step, on_second).sum())
    assert np.ptp(trace.y) > 50  # a curved road: not a straight x
    stem = tmp_path / "real_birds_eye"
    png, _ = assert_written(plots.birds_eye(trace, stem, box_every_s=1.0), stem)
    assert_real_image(png, [plots.MODEL_COLORS["idm"], plots.NPC_COLOR])

    stem = tmp_path / "real_distributions"
    png, _ = assert_written(plots.distributions({"idm": [trace]}, stem), stem)
    assert_real_image(png, [plots.MODEL_COLORS["idm"]])
