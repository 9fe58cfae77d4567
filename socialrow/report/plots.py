"""The figures of ``socialrow reproduce``: Table IV bars, distributions, training curves and a
bird's-eye view of one episode, each written as PNG and SVG.

* :func:`metric_bars` — every Table IV metric per model and density with CI95 whiskers, from
  the ``summary.json`` rows;
* :func:`distributions` — THW, speed and |acceleration| per model, from episode traces;
* :func:`training_curves` — moving mean ± std of the episode return (paper Fig. 8/11), from
  training run directories;
* :func:`birds_eye` — every vehicle's path, A_ROW boxes and violation events of one episode.

Each ``figure_*`` builder returns a :class:`matplotlib.figure.Figure` (inspectable before it
is saved); the writer of the same name saves it as ``<stem>.png`` and ``<stem>.svg`` and
returns both paths. Figures are built on :class:`~matplotlib.figure.Figure` directly (Agg for
PNG, the SVG backend for SVG): no pyplot, so no global figure registry and no GUI backend.
A model has the same colour in every figure (:func:`model_colors`).
"""

from __future__ import annotations

import json
import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import matplotlib
import numpy as np
from matplotlib.artist import Artist
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from socialrow.agents.sfhldm.curves import moving, read_episodes
from socialrow.evaluate import TABLE_COLUMNS

DPI = 120
"""Resolution of the PNG files [dots per inch]."""

THW_CLIP_S = 10.0
"""Time headways above this are drawn in the last bin of the THW distribution [s]."""

BOX_GID = "arow-boxes"
"""``gid`` of the bird's-eye plot's A_ROW box collections (one per colour)."""
BODY_GID = "vehicles"
"""``gid`` of the bird's-eye plot's vehicle bodies, drawn with the A_ROW boxes."""
EVENT_LABEL_GID = "event-label"
"""``gid`` of the bird's-eye plot's event labels (one annotation per event)."""
EVENT_ARROW_GID = "event-arrow"
"""``gid`` of the bird's-eye plot's event arrows (responsible → other party)."""

NPC_COLOR = "#8c8c8c"
"""Paths and boxes of the uncontrolled traffic."""

MODEL_COLORS: dict[str, str] = {
    "sf-hldm": "#d62728",
    "sf-hldm-s": "#1f77b4",
    "sf-hldm-e": "#ff7f0e",
    "idm": "#2ca02c",
    "aggressive": "#8c564b",
    "ddqn": "#9467bd",
    "dqfd": "#e377c2",
    "bc-d3qn": "#17becf",
    "dueling-dqn": "#bcbd22",
}
"""Fixed colour of each registered agent (case-insensitive), in every figure (the training
curves of :func:`socialrow.agents.sfhldm.curves.plot_training_curves` included)."""

EXTRA_COLORS: tuple[str, ...] = (
    "#393b79",
    "#637939",
    "#8c6d31",
    "#843c39",
    "#7b4173",
    "#3182bd",
    "#e6550d",
    "#31a354",
    "#756bb1",
    "#d6616b",
    "#6baed6",
    "#fd8d3c",
)
"""Colours of other labels (checkpoint stems, plugins), picked by a hash of the label."""

EVENT_STYLES: dict[str, tuple[str, str]] = {
    "violation": ("X", "#e00000"),
    "headway_intrusion": ("v", "#ffb000"),
}
"""Marker and colour of each violation-event kind in the bird's-eye plot."""
OTHER_EVENT_STYLE = ("o", "#000000")
"""Marker and colour of an event kind not in :data:`EVENT_STYLES`."""

RETURN_TAGS: tuple[str, ...] = ("train/episode_return", "train/episode_reward")
"""TensorBoard scalars holding the episode return: the DQN baselines' (they write no
``episodes.csv``), then SF-HLDM's."""
TENSORBOARD_DIRS: tuple[str, ...] = ("tensorboard", "tb")
"""Where a run keeps its TensorBoard events: the baselines', then SF-HLDM's."""


class Trace(Protocol):
    """What the plots read of an episode trace (:class:`socialrow.report.trace.EpisodeTrace`).

    Vehicle rows are flat over (step, vehicle); agent series are ``(A, T)``.
    """

    meta: dict[str, Any]
    """Scenario, density, seed, episode, ``agents`` ({agent name: label}), ``dt_s``."""
    t_s: NDArray[Any]
    """``(T,)`` step times [s]."""
    step: NDArray[Any]
    """``(R,)`` step index of each row (into :attr:`t_s`)."""
    vehicle_id: NDArray[Any]
    """``(R,)`` vehicle of each row."""
    x: NDArray[Any]
    """``(R,)`` centre x [m]."""
    y: NDArray[Any]
    """``(R,)`` centre y [m]."""
    heading: NDArray[Any]
    """``(R,)`` heading [rad]."""
    length: NDArray[Any]
    """``(R,)`` body length [m]."""
    width: NDArray[Any]
    """``(R,)`` body width [m]."""
    box: NDArray[Any]
    """``(R, 4, 2)`` A_ROW box corners [m]."""
    agent: NDArray[Any]
    """``(R,)`` index into :attr:`agent_names`, -1 for NPCs."""
    agent_names: list[str]
    """The controlled vehicles."""
    speed_mps: NDArray[Any]
    """``(A, T)`` speed [m/s], NaN off the road."""
    accel_mps2: NDArray[Any]
    """``(A, T)`` longitudinal acceleration [m/s²], NaN off the road."""
    thw_s: NDArray[Any]
    """``(A, T)`` time headway [s], inf without a leader."""
    event_t_s: NDArray[Any]
    """``(E,)`` start time of each violation event [s]."""
    event_owner: NDArray[Any]
    """``(E,)`` whose A_ROW box was entered."""
    event_intruder: NDArray[Any]
    """``(E,)`` whose body entered it."""
    event_responsible: NDArray[Any]
    """``(E,)`` the vehicle charged with the event."""
    event_kind: NDArray[Any]
    """``(E,)`` ``"violation"`` or ``"headway_intrusion"``."""


# ---------------------------------------------------------------------------- shared helpers
def model_colors(labels: Iterable[str]) -> dict[str, str]:
    """A colour per model label, the same in every figure.

    Registered agents have fixed colours (:data:`MODEL_COLORS`, case-insensitive); any other
    label gets one of :data:`EXTRA_COLORS` chosen by a hash of the label, so it keeps its
    colour whatever else is plotted, unless two labels of one call would share a colour
    (then the later one in sorted order takes the next free colour).

    Args:
        labels: model labels (repeats are ignored).

    Returns:
        label → hex colour, in the order of ``labels``.
    """
    unique = list(dict.fromkeys(str(label) for label in labels))
    colors = {
        label: MODEL_COLORS[label.lower()] for label in unique if label.lower() in MODEL_COLORS
    }
    taken = set(colors.values())
    for label in sorted(label for label in unique if label not in colors):
        start = zlib.crc32(label.encode()) % len(EXTRA_COLORS)
        choice = EXTRA_COLORS[start]
        for k in range(len(EXTRA_COLORS)):
            candidate = EXTRA_COLORS[(start + k) % len(EXTRA_COLORS)]
            if candidate not in taken:
                choice = candidate
                break
        colors[label] = choice
        taken.add(choice)
    return {label: colors[label] for label in unique}


def save_figure(fig: Figure, out_stem: Path | str) -> list[Path]:
    """Write ``<out_stem>.png`` (at :data:`DPI`) and ``<out_stem>.svg``.

    Args:
        fig: the figure.
        out_stem: path without suffix (a dot in the name stays: ``bars_v1.2`` →
            ``bars_v1.2.png``).

    Returns:
        The PNG and SVG paths.
    """
    stem = Path(out_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    png = stem.with_name(stem.name + ".png")
    svg = stem.with_name(stem.name + ".svg")
    fig.savefig(png, dpi=DPI, metadata={"Software": None})
    with matplotlib.rc_context({"svg.hashsalt": "socialrow"}):  # ids stable between runs
        fig.savefig(svg, metadata={"Date": None})
    return [png, svg]


def _write(fig: Figure, out_stem: Path | str) -> list[Path]:
    try:
        return save_figure(fig, out_stem)
    finally:
        fig.clear()  # no pyplot registry holds it; drop the artists now


def _number(value: Any) -> float:
    """A summary cell as a float: None (JSON's missing / infinite value) → NaN."""
    return math.nan if value is None else float(value)


# ---------------------------------------------------------------------------- metric bars
def _summary_rows(summary: Sequence[Mapping[str, Any]] | Path | str) -> list[Mapping[str, Any]]:
    if isinstance(summary, Path | str):
        path = Path(summary)
        try:
            rows = json.loads(path.read_text("utf-8"))
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable summary.json ({exc})") from None
        if not isinstance(rows, list):
            raise ValueError(f"{path}: a summary is a JSON list of rows")
        where = str(path)
    else:
        rows, where = list(summary), "summary"
    if not rows:
        raise ValueError(f"{where}: no rows (an empty summary has nothing to plot)")
    for row in rows:
        if not isinstance(row, Mapping) or "agent" not in row or "density" not in row:
            raise ValueError(f"{where}: every row needs 'agent' and 'density' (got {row!r:.80})")
    return rows


def figure_metric_bars(
    summary: Sequence[Mapping[str, Any]] | Path | str,
    metrics: Sequence[tuple[str, str] | str] = TABLE_COLUMNS,
) -> Figure:
    """Grouped bars of every metric: one subplot per metric, a group per density, a bar per
    model (mean), whiskers of the 95 % confidence half-width.

    A group whose mean is missing or not finite (``None`` in ``summary.json``) gets an empty
    bar marked "n/a", so every subplot holds models × densities bars.

    Args:
        summary: rows of :func:`socialrow.evaluate.summary_rows` (``agent``, ``density``,
            ``<metric>_mean``, ``<metric>_ci95``) or the path of a ``summary.json``.
        metrics: ``(key, title)`` pairs (or bare keys, titled by the key).

    Returns:
        The figure.

    Raises:
        ValueError: an empty summary, rows without agent / density, no metrics, or a metric
            that no row holds (naming it).
    """
    rows = _summary_rows(summary)
    columns = [(m, m) if isinstance(m, str) else (m[0], m[1]) for m in metrics]
    if not columns:
        raise ValueError("metrics: give at least one metric")
    for key, _ in columns:
        if not any(f"{key}_mean" in row for row in rows):
            raise ValueError(f"summary: no row holds metric {key!r} ('{key}_mean')")
    densities = list(dict.fromkeys(str(row["density"]) for row in rows))
    models = list(dict.fromkeys(str(row["agent"]) for row in rows))
    cells = {(str(row["density"]), str(row["agent"])): row for row in rows}
    colors = model_colors(models)

    ncols = min(4, len(columns))
    nrows = math.ceil(len(columns) / ncols)
    fig = Figure(figsize=(3.4 * ncols + 0.4, 2.9 * nrows + 0.9), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    x = np.arange(len(densities), dtype=float)
    width = 0.8 / len(models)
    for ax, (key, title) in zip(axes.flat, columns, strict=False):
        for j, model in enumerate(models):
            means = np.array(
                [_number(cells.get((d, model), {}).get(f"{key}_mean")) for d in densities]
            )
            ci95 = np.array(
                [_number(cells.get((d, model), {}).get(f"{key}_ci95")) for d in densities]
            )
            shown = np.isfinite(means)
            err = np.where(shown & np.isfinite(ci95), ci95, 0.0)
            pos = x - 0.4 + width * (j + 0.5)
            ax.bar(
                pos,
                np.where(shown, means, 0.0),
                width * 0.9,
                yerr=err,
                color=colors[model],
                edgecolor="black",
                linewidth=0.4,
                capsize=min(4.0, 24.0 / len(models)),
                error_kw={"elinewidth": 1.0, "ecolor": "black"},
                label=model,
            )
            for p in pos[~shown]:
                ax.text(p, 0.0, "n/a", rotation=90, ha="center", va="bottom", fontsize=7)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, densities)
        ax.set_xlabel("density")
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
        ax.axhline(0.0, color="black", linewidth=0.6)
    for ax in axes.flat[len(columns) :]:
        ax.set_axis_off()
    handles = [Patch(facecolor=colors[m], edgecolor="black", linewidth=0.4) for m in models]
    fig.legend(
        handles,
        models,
        loc="outside lower center",
        ncols=min(len(models), 6),
        title="model (mean ± 95 % CI)",
        fontsize=9,
    )
    return fig


def metric_bars(
    summary: Sequence[Mapping[str, Any]] | Path | str,
    out_stem: Path | str,
    metrics: Sequence[tuple[str, str] | str] = TABLE_COLUMNS,
) -> list[Path]:
    """Write :func:`figure_metric_bars` as ``<out_stem>.png`` and ``.svg``.

    Args:
        summary: summary rows or the path of a ``summary.json``.
        out_stem: output path without suffix.
        metrics: ``(key, title)`` pairs (or bare keys).

    Returns:
        The PNG and SVG paths.
    """
    return _write(figure_metric_bars(summary, metrics), out_stem)


# ---------------------------------------------------------------------------- distributions
def _model_agents(trace: Trace, model: str) -> list[int]:
    """Indices of the trace's agents driven by ``model`` (all agents when its meta names no
    agent with that label, e.g. a trace recorded without labels)."""
    labels = (trace.meta or {}).get("agents") or {}
    chosen = [k for k, name in enumerate(trace.agent_names) if labels.get(name) == model]
    return chosen or list(range(len(trace.agent_names)))


def _finite(values: NDArray[Any]) -> NDArray[np.float64]:
    flat = np.asarray(values, dtype=np.float64).ravel()
    return flat[np.isfinite(flat)]


def figure_distributions(traces_by_model: Mapping[str, Sequence[Trace]]) -> Figure:
    """Distributions of the controlled vehicles' time headway, speed and |acceleration| per
    model, over every step of every trace: filled step histograms, normalised to densities.

    THW: finite values only (steps without a leader are left out), clipped at
    :data:`THW_CLIP_S`; acceleration: the longitudinal one. In a trace whose ``meta["agents"]``
    labels its agents, only the agents labelled with the model count; otherwise all of them.

    Args:
        traces_by_model: model label → its episode traces.

    Returns:
        The figure.

    Raises:
        ValueError: no models, or a model without traces (naming it).
    """
    if not traces_by_model:
        raise ValueError("traces_by_model: no models to plot")
    panels = (
        ("thw", f"time headway THW (s; > {THW_CLIP_S:g} s clipped, no leader left out)"),
        ("speed", "speed (m/s)"),
        ("accel", "|longitudinal acceleration| (m/s²)"),
    )
    samples: dict[str, dict[str, NDArray[np.float64]]] = {key: {} for key, _ in panels}
    for model, traces in traces_by_model.items():
        if not traces:
            raise ValueError(f"traces_by_model[{model!r}]: no traces")
        thw, speed, accel = [], [], []
        for trace in traces:
            idx = _model_agents(trace, model)
            thw.append(np.minimum(_finite(np.asarray(trace.thw_s)[idx]), THW_CLIP_S))
            speed.append(_finite(np.asarray(trace.speed_mps)[idx]))
            accel.append(np.abs(_finite(np.asarray(trace.accel_mps2)[idx])))
        samples["thw"][model] = np.concatenate(thw)
        samples["speed"][model] = np.concatenate(speed)
        samples["accel"][model] = np.concatenate(accel)

    colors = model_colors(traces_by_model)
    fig = Figure(figsize=(13.0, 3.9), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (key, xlabel) in zip(axes, panels, strict=True):
        values = [v for v in samples[key].values() if v.size]
        if not values:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
        else:
            pooled = np.concatenate(values)
            upper = THW_CLIP_S if key == "thw" else float(pooled.max())
            lower = 0.0 if key in ("thw", "accel") else float(pooled.min())
            edges = np.histogram_bin_edges(pooled, bins=40, range=(lower, max(upper, lower + 1e-6)))
            for model, data in samples[key].items():
                if not data.size:
                    continue
                color = colors[model]
                ax.hist(data, bins=edges, density=True, color=color, alpha=0.25)
                ax.hist(
                    data,
                    bins=edges,
                    density=True,
                    histtype="step",
                    color=color,
                    linewidth=1.8,
                    label=f"{model} (n = {data.size})",
                )
            ax.legend(fontsize=8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("density (1 / unit)")
        ax.grid(alpha=0.3)
    fig.suptitle("Distributions per model (every step of the controlled vehicles)")
    return fig


def distributions(
    traces_by_model: Mapping[str, Sequence[Trace]], out_stem: Path | str
) -> list[Path]:
    """Write :func:`figure_distributions` as ``<out_stem>.png`` and ``.svg``.

    Args:
        traces_by_model: model label → its episode traces.
        out_stem: output path without suffix.

    Returns:
        The PNG and SVG paths.
    """
    return _write(figure_distributions(traces_by_model), out_stem)


# ---------------------------------------------------------------------------- training curves
def read_returns(run_dir: Path | str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(training step, episode return) of a run's training episodes.

    SF-HLDM runs log them in ``episodes.csv``
    (:func:`~socialrow.agents.sfhldm.curves.read_episodes`); the DQN baselines write no CSV,
    only the TensorBoard scalar ``train/episode_return`` under ``tensorboard/`` (its step: the
    agent decisions taken so far), which is read when there is no ``episodes.csv``.

    Args:
        run_dir: a training output directory.

    Returns:
        Steps ``(N,)`` [agent decisions] and returns ``(N,)``, in logging order.

    Raises:
        ValueError: naming the directory, when it holds neither log or no episode.
    """
    run = Path(run_dir)
    if not run.is_dir():
        raise ValueError(f"{run}: no such training run directory")
    if (run / "episodes.csv").is_file():
        steps, returns = read_episodes(run)
        return steps.astype(np.float64), returns.astype(np.float64)
    for name in TENSORBOARD_DIRS:
        events = run / name
        if events.is_dir() and any(events.glob("events.out.tfevents.*")):
            found = _tensorboard_scalars(events, RETURN_TAGS)
            if found is not None:
                return found
    raise ValueError(
        f"{run}: no episodes.csv (SF-HLDM) and no TensorBoard scalar "
        f"{' or '.join(RETURN_TAGS)} under {' or '.join(d + '/' for d in TENSORBOARD_DIRS)} "
        "(DQN baselines): not a training run, or one that logged no episode"
    )


def _tensorboard_scalars(
    events_dir: Path, tags: Sequence[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """The first of ``tags`` logged in ``events_dir`` (all its event files), sorted by step
    (stable, so episodes that ended at one step keep their order); None when none is."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    accumulator = EventAccumulator(str(events_dir), size_guidance={"scalars": 0})
    accumulator.Reload()
    logged = set(accumulator.Tags().get("scalars", ()))
    for tag in tags:
        if tag in logged:
            scalars = accumulator.Scalars(tag)
            if not scalars:
                continue
            steps = np.array([s.step for s in scalars], dtype=np.float64)
            values = np.array([s.value for s in scalars], dtype=np.float64)
            order = np.argsort(steps, kind="stable")
            return steps[order], values[order]
    return None


def figure_training_curves(runs: Mapping[str, Path | str], window: int = 20) -> Figure:
    """Training curves like the paper's Fig. 8/11: per run, the trailing moving mean of the
    episode return against the training step, with a band of ± one moving standard deviation.

    Args:
        runs: label → training run directory (``episodes.csv`` or TensorBoard events, see
            :func:`read_returns`).
        window: episodes in the moving mean and standard deviation.

    Returns:
        The figure.

    Raises:
        ValueError: no runs, ``window`` < 1, or a run without episodes (naming it).
    """
    if not runs:
        raise ValueError("runs: give at least one training run")
    if window < 1:
        raise ValueError(f"window must be at least 1 episode, got {window}")
    curves = {label: read_returns(run_dir) for label, run_dir in runs.items()}
    colors = model_colors(curves)
    fig = Figure(figsize=(7.5, 4.2), layout="constrained")
    ax = fig.subplots()
    for label, (steps, returns) in curves.items():
        mean, std = moving(returns, window)
        color = colors[label]
        ax.fill_between(steps, mean - std, mean + std, color=color, alpha=0.2, linewidth=0)
        ax.plot(steps, mean, color=color, linewidth=1.8, label=f"{label} ({len(returns)} ep.)")
    ax.set_xlabel("training step (agent decisions, all worlds)")
    ax.set_ylabel(f"episode return (moving mean ± std of {window})")
    ax.set_title("Average reward per episode (cf. paper Fig. 8 / 11)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    return fig


def training_curves(
    runs: Mapping[str, Path | str], out_stem: Path | str, window: int = 20
) -> list[Path]:
    """Write :func:`figure_training_curves` as ``<out_stem>.png`` and ``.svg``.

    Args:
        runs: label → training run directory.
        out_stem: output path without suffix.
        window: episodes in the moving mean and standard deviation.

    Returns:
        The PNG and SVG paths.
    """
    return _write(figure_training_curves(runs, window), out_stem)


# ---------------------------------------------------------------------------- bird's eye
def _box_steps(t_s: NDArray[np.float64], every_s: float) -> NDArray[np.int64]:
    """The steps where a new ``every_s`` interval begins (the first step always)."""
    if t_s.size == 0:
        return np.zeros(0, dtype=np.int64)
    slot = np.floor((t_s - t_s[0]) / every_s + 1e-6)  # 0.9999999 s is 1 s
    return np.flatnonzero(np.r_[True, np.diff(slot) > 0]).astype(np.int64)


def _bodies(trace: Trace) -> NDArray[np.float64]:
    """``(R, 4, 2)`` corners of every row's vehicle body [m] (centre, heading, length, width)."""
    heading = np.asarray(trace.heading, dtype=np.float64)
    ahead = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    side = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    half_l = 0.5 * np.asarray(trace.length, dtype=np.float64)[:, None]
    half_w = 0.5 * np.asarray(trace.width, dtype=np.float64)[:, None]
    centre = np.stack([np.asarray(trace.x, float), np.asarray(trace.y, float)], axis=-1)
    signs = ((1, 1), (1, -1), (-1, -1), (-1, 1))
    return np.stack([centre + a * half_l * ahead + b * half_w * side for a, b in signs], axis=1)


STRETCH_BELOW_RATIO = 1.0 / 8.0
"""Scenes whose extent across is below this share of their extent along (a straight road)
get a stretched y axis in :func:`figure_birds_eye`, said in its label; others equal scale."""


def figure_birds_eye(trace: Trace, box_every_s: float = 2.0) -> Figure:
    """One episode from above: every vehicle's path (NPCs thin and grey, agents bold in their
    model's colour); every vehicle's A_ROW box as a translucent polygon, and its body filled,
    at the first step of each ``box_every_s`` interval; each violation event that started,
    marked at the responsible vehicle's position at its start, with an arrow to the other
    party and a label ``responsible→other`` with the kind and start time.

    Nothing assumes a straight road: paths and boxes are drawn in world coordinates at equal
    scale (highway-env's y-down frame, so the y axis points down as in its rendering).

    Args:
        trace: the episode (:class:`~socialrow.report.trace.EpisodeTrace` or any object with
            the attributes of :class:`Trace`).
        box_every_s: interval between drawn A_ROW boxes [s].

    Returns:
        The figure.

    Raises:
        ValueError: a trace without vehicle rows or a non-positive ``box_every_s``.
    """
    if not box_every_s > 0:
        raise ValueError(f"box_every_s must be positive, got {box_every_s}")
    step = np.asarray(trace.step, dtype=np.int64)
    if step.size == 0:
        raise ValueError("trace: no vehicle rows to draw")
    vid = np.asarray(trace.vehicle_id, dtype=np.int64)
    xy = np.stack([np.asarray(trace.x, float), np.asarray(trace.y, float)], axis=1)
    boxes = np.asarray(trace.box, dtype=np.float64).reshape(-1, 4, 2)
    agent = np.asarray(trace.agent, dtype=np.int64)
    t_s = np.asarray(trace.t_s, dtype=np.float64)
    meta = trace.meta or {}
    labels_of = meta.get("agents") or {}
    agent_labels = [str(labels_of.get(name, name)) for name in trace.agent_names]
    colors = model_colors(agent_labels)

    # group the rows by vehicle, in step order (one snapshot per step: no per-row lookups)
    order = np.lexsort((step, vid))
    starts = np.flatnonzero(np.r_[True, np.diff(vid[order]) != 0])
    groups = np.split(order, starts[1:])
    vehicle_rows = {int(vid[g[0]]): g for g in groups}
    vehicle_agent = {v: int(agent[g].max()) for v, g in vehicle_rows.items()}

    def name(vehicle: int) -> str:
        k = vehicle_agent.get(vehicle, -1)
        return trace.agent_names[k] if k >= 0 else f"#{vehicle}"

    def position(vehicle: int, at_step: int) -> NDArray[np.float64] | None:
        rows = vehicle_rows.get(vehicle)
        if rows is None:
            return None
        nearest = rows[np.argmin(np.abs(step[rows] - at_step))]
        return xy[nearest]

    finite = np.isfinite(xy).all(axis=1)
    span = np.ptp(xy[finite], axis=0) if finite.any() else np.ones(2)
    ratio = float(max(span[1], 1.0) / max(span[0], 1.0))
    width, height = (11.0, min(max(11.0 * ratio, 1.8), 10.0))
    # a long straight road (a highway: 800 m by 16 m) at equal scale is a line: stretch y
    stretched = ratio < STRETCH_BELOW_RATIO
    if stretched:
        height = 3.4
    if ratio > 1.0:
        width, height = (min(max(10.0 / ratio, 4.5), 11.0), 10.0)
    fig = Figure(figsize=(width, height + 1.6), layout="constrained")
    ax = fig.subplots()

    npc_paths: list[NDArray[np.float64]] = []
    for vehicle, rows in vehicle_rows.items():
        points = xy[rows]
        # a gap in the steps (a vehicle that left and came back) breaks the line
        pieces = np.split(points, np.flatnonzero(np.diff(step[rows]) > 1) + 1)
        k = vehicle_agent[vehicle]
        for piece in pieces:
            piece = piece[np.isfinite(piece).all(axis=1)]
            if len(piece) < 2:
                continue
            if k < 0:
                npc_paths.append(piece)
            else:
                color = colors[agent_labels[k]]
                ax.plot(piece[:, 0], piece[:, 1], color=color, linewidth=2.6, zorder=4)
                ax.plot(*piece[0], marker="o", color=color, markersize=5, zorder=4)
    ax.add_collection(
        LineCollection(npc_paths, colors=NPC_COLOR, linewidths=0.7, alpha=0.8, zorder=2)
    )

    shown = np.isin(step, _box_steps(t_s, box_every_s)) & np.isfinite(boxes).all(axis=(1, 2))
    box_groups = [(NPC_COLOR, shown & (agent < 0), 0.12)]
    for label in dict.fromkeys(agent_labels):
        mine = np.isin(agent, [k for k, a in enumerate(agent_labels) if a == label])
        box_groups.append((colors[label], shown & mine, 0.3))
    bodies = _bodies(trace)
    for color, mask, alpha in box_groups:
        if mask.any():
            collection = PolyCollection(
                list(boxes[mask]),
                facecolors=to_rgba(color, alpha),
                edgecolors=to_rgba(color, min(1.0, alpha + 0.4)),
                linewidths=0.6,
                zorder=3,
            )
            collection.set_gid(BOX_GID)
            ax.add_collection(collection)
            drawn = mask & np.isfinite(bodies).all(axis=(1, 2))
            vehicles = PolyCollection(
                list(bodies[drawn]),
                facecolors=to_rgba(color, 0.4 if color == NPC_COLOR else 0.85),
                edgecolors="none",
                zorder=2.5,
            )
            vehicles.set_gid(BODY_GID)
            ax.add_collection(vehicles)

    kinds_seen: dict[str, tuple[str, str]] = {}
    n_events = len(trace.event_t_s)
    for e in range(n_events):
        at = int(np.argmin(np.abs(t_s - float(trace.event_t_s[e])))) if t_s.size else 0
        owner, intruder = int(trace.event_owner[e]), int(trace.event_intruder[e])
        responsible = int(trace.event_responsible[e])
        if responsible not in vehicle_rows:  # unknown attribution: mark the intruder
            responsible = intruder
        other = intruder if responsible == owner else owner
        kind = str(trace.event_kind[e])
        marker, color = EVENT_STYLES.get(kind, OTHER_EVENT_STYLE)
        kinds_seen[kind] = (marker, color)
        here, there = position(responsible, at), position(other, at)
        if here is None:
            continue
        ax.plot(*here, marker=marker, color=color, markeredgecolor="black", markersize=10, zorder=6)
        if there is not None:
            arrow = ax.annotate(
                "",
                xy=tuple(there),
                xytext=tuple(here),
                arrowprops={"arrowstyle": "->", "color": color, "linewidth": 1.4},
                zorder=6,
            )
            arrow.set_gid(EVENT_ARROW_GID)
        # labels around their marks in turn (NE, SW, NW, SE; farther each round): fewer overlaps
        sx, sy = ((1, 1), (-1, -1), (-1, 1), (1, -1))[e % 4]
        reach = 10 + 10 * ((e // 4) % 3)
        start_s = float(trace.event_t_s[e])
        text = f"{name(responsible)}→{name(other)}\n{kind.replace('_', ' ')}, t = {start_s:.1f} s"
        note = ax.annotate(
            text,
            xy=tuple(here),
            xytext=(sx * reach, sy * reach),
            textcoords="offset points",
            fontsize=7,
            ha="left" if sx > 0 else "right",
            va="bottom" if sy > 0 else "top",
            bbox={
                "boxstyle": "round,pad=0.2",
                "facecolor": "white",
                "alpha": 0.85,
                "edgecolor": color,
            },
            zorder=7,
        )
        note.set_gid(EVENT_LABEL_GID)

    ax.set_xlabel("x (m)")
    if stretched:
        lo, hi = np.min(xy[finite, 1]) - 4.0, np.max(xy[finite, 1]) + 4.0
        ax.set_ylim(hi, lo)  # highway-env's world frame is y-down
        x_lo, x_hi = ax.get_xlim()
        stretch = (height / (hi - lo)) / (width / (x_hi - x_lo))
        ax.set_ylabel(f"y (m, y-down; ×{stretch:.0f})")
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.invert_yaxis()  # highway-env's world frame is y-down
        ax.set_ylabel("y (m, y-down)")
    ax.grid(alpha=0.25)
    title = [str(meta.get("scenario", "episode"))]
    for key in ("density", "seed", "episode"):
        if key in meta:
            title.append(f"{key} {meta[key]}")
    if t_s.size:
        title.append(f"{float(t_s[-1] - t_s[0]):.1f} s")
    ax.set_title(", ".join(title) + f"; {n_events} violation event(s)", fontsize=10)

    handles: list[Artist] = [
        Line2D([], [], color=colors[label], linewidth=2.6, label=label)
        for label in dict.fromkeys(agent_labels)
    ]
    handles.append(Line2D([], [], color=NPC_COLOR, linewidth=0.7, label="traffic (NPC)"))
    handles.append(
        Patch(
            facecolor=to_rgba(NPC_COLOR, 0.12),
            edgecolor=NPC_COLOR,
            label=f"A_ROW box and vehicle (every {box_every_s:g} s)",
        )
    )
    for kind, (marker, color) in kinds_seen.items():
        handles.append(
            Line2D(
                [],
                [],
                linestyle="none",
                marker=marker,
                color=color,
                markeredgecolor="black",
                markersize=9,
                label=f"{kind.replace('_', ' ')} (at the responsible vehicle)",
            )
        )
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 4), fontsize=8)
    return fig


def birds_eye(trace: Trace, out_stem: Path | str, box_every_s: float = 2.0) -> list[Path]:
    """Write :func:`figure_birds_eye` as ``<out_stem>.png`` and ``.svg``.

    Args:
        trace: the episode.
        out_stem: output path without suffix.
        box_every_s: interval between drawn A_ROW boxes [s].

    Returns:
        The PNG and SVG paths.
    """
    return _write(figure_birds_eye(trace, box_every_s), out_stem)


__all__ = [
    "Trace",
    "birds_eye",
    "distributions",
    "figure_birds_eye",
    "figure_distributions",
    "figure_metric_bars",
    "figure_training_curves",
    "metric_bars",
    "model_colors",
    "read_returns",
    "save_figure",
    "training_curves",
]
