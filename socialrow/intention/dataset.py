"""Intention datasets: windows of each vehicle and its neighbours, labelled by what it does next.

Pipeline (the same for simulated and recorded traffic):

1. :class:`Frames` — one row per vehicle and 0.1 s step: position in the road frame, velocity,
   heading, speed, acceleration, lane id. :func:`record_env` fills it from socialrow's highway
   env (NPC traffic at 10 Hz, many seeds, all densities); :mod:`socialrow.intention.recordings`
   from real recordings.
2. :func:`windows_from_frames` — per step, the region and ego blocks of every vehicle
   (:func:`socialrow.intention.features.step_features`); per *track* (one vehicle's continuous
   trajectory) windows of ``lookback_s`` ending every ``stride_s``, each labelled by the lane
   the vehicle is in during the ``horizon_s`` after the window's end (:func:`label_window`).
3. :func:`split_by_episode` (8:2, whole episodes to one side, so no window of a test episode —
   overlapping or not — is seen in training) and :func:`balance` (seeded down-sampling of every
   class to the rarest one, in each split separately).
4. :meth:`IntentionDataset.save` — one Parquet file (pyarrow), a ``split`` column, the
   generation config and the feature layout as JSON in the schema metadata.

**Label** (class order :data:`~socialrow.intention.features.CLASSES`): for a window ending at
step ``e`` of a track, look at the lane ids at steps ``e+1 … e+H`` (``H = horizon_s / dt``).
If any differs from the lane at ``e``, the first one that differs decides: a lower id is
``left`` (0), a higher id ``right`` (2); otherwise ``keep`` (1). Windows whose horizon runs past
the track's end, or that touch an unknown lane (negative id), are not cut.

**Tracks.** socialrow's env recycles vehicles that leave its 400 m stretch by teleporting them
to the other end. :func:`record_env` follows vehicles by Python object identity and starts a new
track whenever a vehicle moves more than ``teleport_m`` in one step, so no window (and no
label horizon) spans a teleport. Tracks are also cut at gaps in the step sequence.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import NDArray

if TYPE_CHECKING:
    from socialrow.envs.config import EnvConfig
    from socialrow.envs.densities import DensityPoints

from socialrow.intention.features import (
    CLASSES,
    EGO_DIM,
    EGO_FEATURES,
    KEEP,
    LEFT,
    N_REGIONS,
    REGION_DIM,
    REGION_FEATURES,
    REGIONS,
    RIGHT,
    FeatureConfig,
    motion_from_states,
    presence_mask,
    region_vectors,
    step_features,
)

ProgressCallback = Callable[[str, int, int], None]
"""``callback(stage, done, total)``: called as long loops advance (the CLI draws bars)."""

METADATA_KEY = b"socialrow.intention"
"""Schema-metadata key of the dataset's JSON description in its Parquet file."""
FORMAT_VERSION = 1


class DatasetError(ValueError):
    """A dataset file or configuration that cannot be used (the message says why)."""


# ---------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class WindowConfig:
    """How windows are cut and labelled (units in brackets)."""

    lookback_s: float = 4.0
    """Length of a window, the model's look-back [s] (paper: 4 s = 40 steps)."""
    horizon_s: float = 2.0
    """A lane change within this time after the window's end labels it left/right [s]."""
    stride_s: float = 0.2
    """Spacing of consecutive window ends along a track [s]."""
    dt_s: float = 0.1
    """Step of the recording [s] (10 Hz)."""

    def __post_init__(self) -> None:
        for name in ("lookback_s", "horizon_s", "stride_s", "dt_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("lookback_s", "horizon_s", "stride_s"):
            steps = getattr(self, name) / self.dt_s
            if abs(steps - round(steps)) > 1e-6:
                raise ValueError(f"{name}={getattr(self, name)} is not a multiple of dt_s")

    @property
    def lookback_steps(self) -> int:
        """Window length T [steps]."""
        return round(self.lookback_s / self.dt_s)

    @property
    def horizon_steps(self) -> int:
        """Label horizon H [steps]."""
        return round(self.horizon_s / self.dt_s)

    @property
    def stride_steps(self) -> int:
        """Spacing of window ends [steps]."""
        return round(self.stride_s / self.dt_s)


@dataclass(frozen=True)
class DatasetConfig:
    """Generation of an intention dataset from socialrow's highway env (units in brackets)."""

    total_s: float = 10_000.0
    """Simulated time over all episodes [s] (paper: 10,000 s)."""
    episode_s: float = 100.0
    """Length of one episode [s]; episodes cycle through ``densities``."""
    densities: tuple[str | float | DensityPoints, ...] = ("low", "medium", "high")
    """Traffic densities: presets ``low``/``medium``/``high``, vehicles per km, ramps over the
    episode (``"60-150"``) or ``(t_s, veh/km)`` points; a window's ``density_veh_km`` is the
    density of the step its window ends at."""
    scenario: str = "highway"
    """Road the traffic is recorded on, one of :data:`socialrow.envs.scenarios.SCENARIOS`
    (:func:`config_to_dict` leaves the default out: a highway dataset's metadata is the one
    of a dataset from before the field)."""
    seed: int = 0
    """Episode ``k`` runs with env seed ``seed + k``; split and balancing draw from ``seed``."""
    lanes_count: int = 4
    """Lanes of the highway."""
    windows: WindowConfig = field(default_factory=WindowConfig)
    """Window length, label horizon and stride."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    """Region grid geometry."""
    test_fraction: float = 0.2
    """Share of episodes held out for testing (paper: 8:2)."""
    balance: bool = True
    """Down-sample every class to the rarest one in each split (seeded)."""
    teleport_m: float = 10.0
    """A step longer than this is a recycling teleport: the track is cut there [m]."""
    agent: str = "idm"
    """Driver of the env's one controlled vehicle (it is traffic too, but never a target)."""
    engine: str = "vectorized"
    """Traffic engine: ``vectorized`` runs the highway's episodes of a density at once on
    :func:`socialrow.envs.vector_env` and a network scenario's episodes one after the other on
    ``parallel_env(engine="vectorized")`` (the same trajectories, tested equal);
    ``highway-env`` one ``parallel_env`` episode after the other on highway-env's objects."""

    def __post_init__(self) -> None:
        densities = tuple(
            tuple((float(t), float(v)) for t, v in d) if isinstance(d, list | tuple) else d
            for d in self.densities
        )
        object.__setattr__(self, "densities", densities)  # points, also as JSON lists
        if not self.total_s > 0 or not self.episode_s > 0:
            raise ValueError("total_s and episode_s must be positive")
        if not self.densities:
            raise ValueError("densities must not be empty")
        if not 0 < self.test_fraction < 1:
            raise ValueError(f"test_fraction must be in (0, 1), got {self.test_fraction}")
        if self.episode_s <= self.windows.lookback_s + self.windows.horizon_s:
            raise ValueError("episode_s must exceed lookback_s + horizon_s")
        if self.engine not in ("vectorized", "highway-env"):
            raise ValueError(f"engine must be vectorized or highway-env, not {self.engine!r}")

    @property
    def episodes(self) -> int:
        """Number of episodes: ``ceil(total_s / episode_s)``."""
        return math.ceil(self.total_s / self.episode_s - 1e-9)

    @classmethod
    def build(cls, **options: Any) -> DatasetConfig:
        """Build from flat keyword options; window and feature fields may be given flat too.

        Raises:
            TypeError: on an unknown option name.
        """
        window_names = {f.name for f in dataclasses.fields(WindowConfig)}
        feature_names = {f.name for f in dataclasses.fields(FeatureConfig)}
        own = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - own - window_names - feature_names)
        if unknown:
            raise TypeError(f"unknown dataset option(s): {', '.join(unknown)}")
        win = {k: options.pop(k) for k in list(options) if k in window_names}
        feat = {k: options.pop(k) for k in list(options) if k in feature_names}
        if win:
            options["windows"] = WindowConfig(**win)
        if feat:
            options["features"] = FeatureConfig(**feat)
        if "densities" in options:
            options["densities"] = tuple(options["densities"])
        return cls(**options)


def config_to_dict(config: Any) -> dict[str, Any]:
    """A (nested) config dataclass as a JSON-ready dict (a :class:`DatasetConfig` on the
    default ``highway`` scenario without its ``scenario`` entry, as before the field)."""
    data = dataclasses.asdict(config)
    if isinstance(config, DatasetConfig) and config.scenario == "highway":
        del data["scenario"]
    return json.loads(json.dumps(data))


# ---------------------------------------------------------------------------- frames
@dataclass
class Frames:
    """One row per vehicle and step, as column arrays of equal length R (road frame).

    ``scene`` groups the vehicles that share a road at the same ``step`` (neighbours are found
    within a scene and step); ``episode`` is the unit of the train/test split (a simulated
    episode, or, for sparse recordings, one recorded vehicle); ``track`` identifies one
    vehicle's continuous trajectory within its scene.
    """

    scene: NDArray[np.int64]
    """(R,) scene id."""
    episode: NDArray[np.int64]
    """(R,) split unit id."""
    step: NDArray[np.int64]
    """(R,) step index (``dt_s`` apart)."""
    track: NDArray[np.int64]
    """(R,) track id, unique within the scene."""
    s: NDArray[np.float64]
    """(R,) longitudinal position [m]."""
    y: NDArray[np.float64]
    """(R,) lateral position, + right (towards higher lane ids) [m]."""
    vx: NDArray[np.float64]
    """(R,) longitudinal velocity [m/s]."""
    vy: NDArray[np.float64]
    """(R,) lateral velocity, + right [m/s]."""
    heading: NDArray[np.float64]
    """(R,) heading relative to the road, + right [rad]."""
    speed: NDArray[np.float64]
    """(R,) speed [m/s]."""
    ax: NDArray[np.float64]
    """(R,) longitudinal acceleration [m/s²]."""
    lane: NDArray[np.int64]
    """(R,) lane id, 0 = leftmost, negative = unknown."""
    lateral_offset: NDArray[np.float64]
    """(R,) offset from the lane centre, + right [m]."""
    lanes_count: NDArray[np.int64]
    """(R,) lanes of the road at the vehicle."""
    target: NDArray[np.bool_]
    """(R,) whether windows are cut for this vehicle (False: it is only a neighbour)."""
    density_veh_km: NDArray[np.float64]
    """(R,) traffic density of the scene [veh/km]; NaN when unknown."""

    def __post_init__(self) -> None:
        n = len(self.scene)
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name))
            if value.shape != (n,):
                raise ValueError(f"Frames.{f.name} must have shape ({n},), got {value.shape}")
            setattr(self, f.name, value)

    def __len__(self) -> int:
        return len(self.scene)

    @classmethod
    def concatenate(cls, parts: list[Frames]) -> Frames:
        """All rows of ``parts`` (scene/episode ids are kept as they are)."""
        if not parts:
            raise ValueError("nothing to concatenate")
        return cls(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in parts])
                for f in dataclasses.fields(cls)
            }
        )


# ---------------------------------------------------------------------------- windows
@dataclass
class Windows:
    """N labelled windows of T steps (the dataset's samples), as arrays."""

    regions: NDArray[np.float32]
    """(N, T, L, 5) region blocks (:data:`~socialrow.intention.features.REGION_FEATURES`)."""
    ego: NDArray[np.float32]
    """(N, T, 15) ego blocks (:data:`~socialrow.intention.features.EGO_FEATURES`)."""
    label: NDArray[np.int64]
    """(N,) class: 0 left, 1 keep, 2 right."""
    episode: NDArray[np.int64]
    """(N,) split unit the window comes from."""
    track: NDArray[np.int64]
    """(N,) track of the target vehicle."""
    end_step: NDArray[np.int64]
    """(N,) step of the window's last frame."""
    density_veh_km: NDArray[np.float64]
    """(N,) traffic density of the episode [veh/km] (NaN when unknown)."""

    def __post_init__(self) -> None:
        self.regions = np.asarray(self.regions, dtype=np.float32)
        self.ego = np.asarray(self.ego, dtype=np.float32)
        n = self.regions.shape[0]
        if self.regions.ndim != 4 or self.regions.shape[2:] != (N_REGIONS, REGION_DIM):
            raise ValueError(
                f"regions must be (N, T, {N_REGIONS}, {REGION_DIM}), got {self.regions.shape}"
            )
        if self.ego.shape != (n, self.regions.shape[1], EGO_DIM):
            raise ValueError(
                f"ego must be {(n, self.regions.shape[1], EGO_DIM)}, got {self.ego.shape}"
            )
        for name, dtype in (
            ("label", np.int64),
            ("episode", np.int64),
            ("track", np.int64),
            ("end_step", np.int64),
            ("density_veh_km", np.float64),
        ):
            value = np.asarray(getattr(self, name), dtype=dtype)
            if value.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},), got {value.shape}")
            setattr(self, name, value)
        if n and (self.label.min() < 0 or self.label.max() > 2):
            raise ValueError("labels must be 0 (left), 1 (keep) or 2 (right)")

    def __len__(self) -> int:
        return int(self.label.shape[0])

    @property
    def lookback_steps(self) -> int:
        """Window length T [steps]."""
        return int(self.regions.shape[1])

    def x(self) -> NDArray[np.float32]:
        """(N, T, L, 20) region vectors, the models' input (:func:`region_vectors`)."""
        return region_vectors(self.regions, self.ego)

    def mask(self) -> NDArray[np.bool_]:
        """(N, T, L) presence mask of the regions."""
        return presence_mask(self.regions)

    def subset(self, index: np.ndarray) -> Windows:
        """The windows at ``index`` (integer indices or a boolean mask)."""
        return Windows(**{f.name: getattr(self, f.name)[index] for f in dataclasses.fields(self)})

    def crop(self, lookback_steps: int) -> Windows:
        """The same windows shortened to their last ``lookback_steps`` steps (same labels)."""
        if not 1 <= lookback_steps <= self.lookback_steps:
            raise ValueError(
                f"lookback_steps must be in [1, {self.lookback_steps}], got {lookback_steps}"
            )
        out = dataclasses.replace(self)
        out.regions = self.regions[:, -lookback_steps:]
        out.ego = self.ego[:, -lookback_steps:]
        return out

    def class_counts(self) -> dict[str, int]:
        """Number of windows per class name."""
        counts = np.bincount(self.label, minlength=3)
        return {name: int(c) for name, c in zip(CLASSES, counts, strict=True)}

    @classmethod
    def empty(cls, lookback_steps: int) -> Windows:
        """No windows, with the right trailing shapes."""
        return cls(
            regions=np.zeros((0, lookback_steps, N_REGIONS, REGION_DIM), np.float32),
            ego=np.zeros((0, lookback_steps, EGO_DIM), np.float32),
            label=np.zeros(0, np.int64),
            episode=np.zeros(0, np.int64),
            track=np.zeros(0, np.int64),
            end_step=np.zeros(0, np.int64),
            density_veh_km=np.zeros(0),
        )

    @classmethod
    def concatenate(cls, parts: list[Windows], lookback_steps: int) -> Windows:
        """All windows of ``parts``."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty(lookback_steps)
        return cls(
            **{
                f.name: np.concatenate([getattr(p, f.name) for p in parts])
                for f in dataclasses.fields(cls)
            }
        )


def label_window(lanes: np.ndarray, end: int, horizon_steps: int) -> int | None:
    """The intention label of the window of a track that ends at index ``end``.

    Args:
        lanes: (n,) lane ids of one track, one per step (0 = leftmost, negative = unknown).
        end: index of the window's last step in ``lanes``.
        horizon_steps: H, steps after ``end`` that decide the label.

    Returns:
        0 (left), 1 (keep) or 2 (right) — the direction of the first lane change within
        ``lanes[end+1 : end+H+1]``, keep without one; None when the horizon runs past the track
        or touches an unknown lane.
    """
    if end < 0 or end + horizon_steps >= len(lanes):
        return None
    segment = lanes[end : end + horizon_steps + 1]
    if (segment < 0).any():
        return None
    changed = np.flatnonzero(segment[1:] != segment[0])
    if changed.size == 0:
        return KEEP
    return LEFT if segment[1 + changed[0]] < segment[0] else RIGHT


def _track_slices(frames: Frames, order: np.ndarray) -> Iterator[np.ndarray]:
    """Row indices of every continuous track (sorted by step), cut at step gaps."""
    keys = np.stack([frames.scene[order], frames.track[order]], axis=1)
    boundaries = np.flatnonzero((keys[1:] != keys[:-1]).any(axis=1)) + 1
    for rows in np.split(order, boundaries):
        gaps = np.flatnonzero(np.diff(frames.step[rows]) != 1) + 1
        yield from np.split(rows, gaps)


def frame_features(
    frames: Frames,
    config: FeatureConfig | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Region (R, L, 5) and ego (R, 15) blocks of every row, neighbours from the same scene/step."""
    n = len(frames)
    regions = np.zeros((n, N_REGIONS, REGION_DIM), np.float32)
    ego = np.zeros((n, EGO_DIM), np.float32)
    order = np.lexsort((frames.step, frames.scene))
    keys = np.stack([frames.scene[order], frames.step[order]], axis=1)
    boundaries = np.flatnonzero((keys[1:] != keys[:-1]).any(axis=1)) + 1
    groups = np.split(order, boundaries) if n else []
    for k, rows in enumerate(groups):
        regions[rows], ego[rows] = step_features(
            frames.s[rows],
            frames.y[rows],
            frames.vx[rows],
            frames.vy[rows],
            frames.heading[rows],
            frames.speed[rows],
            frames.ax[rows],
            frames.lane[rows],
            frames.lateral_offset[rows],
            frames.lanes_count[rows],
            config,
        )
        if progress is not None and (k % 500 == 0 or k == len(groups) - 1):
            progress("features", k + 1, len(groups))
    return regions, ego


@dataclass
class WindowIndex:
    """N labelled windows by position only: which frame rows they span, no features yet.

    Cutting, splitting and balancing work on this light index; features are gathered
    (:meth:`materialize`) only for the windows kept — the unbalanced windows of a long
    recording (mostly *keep*) would not fit in memory with their features.
    """

    order: NDArray[np.int64]
    """(R,) frame rows sorted by (scene, track, step); a window is a run of it."""
    end: NDArray[np.int64]
    """(N,) position in ``order`` of each window's last row."""
    lookback_steps: int
    """Window length T [steps]."""
    label: NDArray[np.int64]
    """(N,) class: 0 left, 1 keep, 2 right."""
    episode: NDArray[np.int64]
    """(N,) split unit."""
    track: NDArray[np.int64]
    """(N,) track of the target vehicle."""
    end_step: NDArray[np.int64]
    """(N,) step of the window's last frame."""
    density_veh_km: NDArray[np.float64]
    """(N,) traffic density [veh/km] (NaN when unknown)."""

    def __len__(self) -> int:
        return int(self.label.shape[0])

    def subset(self, index: np.ndarray) -> WindowIndex:
        """The windows at ``index`` (integer indices or a boolean mask)."""
        per_window = ("end", "label", "episode", "track", "end_step", "density_veh_km")
        return dataclasses.replace(
            self, **{name: getattr(self, name)[index] for name in per_window}
        )

    def class_counts(self) -> dict[str, int]:
        """Number of windows per class name."""
        counts = np.bincount(self.label, minlength=3)
        return {name: int(c) for name, c in zip(CLASSES, counts, strict=True)}

    def rows(self) -> NDArray[np.int64]:
        """(N, T) frame rows of every window, oldest first."""
        offsets = np.arange(-self.lookback_steps + 1, 1)
        return self.order[self.end[:, None] + offsets[None, :]]

    def materialize(self, regions: np.ndarray, ego: np.ndarray) -> Windows:
        """The windows with their features, from the per-row blocks of :func:`frame_features`."""
        if len(self) == 0:
            return Windows.empty(self.lookback_steps)
        rows = self.rows()
        return Windows(
            regions=regions[rows],
            ego=ego[rows],
            label=self.label,
            episode=self.episode,
            track=self.track,
            end_step=self.end_step,
            density_veh_km=self.density_veh_km,
        )


def index_windows(frames: Frames, windows: WindowConfig | None = None) -> WindowIndex:
    """Cut and label the windows of every target vehicle's tracks (module docstring).

    Returns:
        All windows, unbalanced, in (scene, track, step) order, without features.
    """
    wcfg = windows or WindowConfig()
    t_len, horizon, stride = wcfg.lookback_steps, wcfg.horizon_steps, wcfg.stride_steps
    order = np.lexsort((frames.step, frames.track, frames.scene))
    position = np.empty(len(order), np.int64)
    position[order] = np.arange(len(order))
    ends: list[int] = []
    labels: list[int] = []
    for rows in _track_slices(frames, order):
        if len(rows) < t_len + horizon or not frames.target[rows[0]]:
            continue
        lanes = frames.lane[rows]
        first = int(position[rows[0]])
        for end in range(t_len - 1, len(rows) - horizon, stride):
            label = label_window(lanes, end, horizon)
            if label is None or (lanes[end - t_len + 1 : end + 1] < 0).any():
                continue
            ends.append(first + end)
            labels.append(label)
    end_pos = np.array(ends, np.int64)
    last = order[end_pos] if len(end_pos) else np.zeros(0, np.int64)
    return WindowIndex(
        order=order,
        end=end_pos,
        lookback_steps=t_len,
        label=np.array(labels, np.int64),
        episode=frames.episode[last],
        track=frames.track[last],
        end_step=frames.step[last],
        density_veh_km=frames.density_veh_km[last],
    )


def windows_from_frames(
    frames: Frames,
    windows: WindowConfig | None = None,
    features: FeatureConfig | None = None,
    progress: ProgressCallback | None = None,
) -> Windows:
    """All windows of ``frames`` with their features (:func:`index_windows` + features).

    Args:
        frames: the recorded rows.
        windows: window length, horizon and stride.
        features: region grid geometry.
        progress: called with ``("features", done, total)`` over the scene steps.

    Returns:
        All windows, unbalanced, in (scene, track, step) order.
    """
    index = index_windows(frames, windows)
    regions, ego = frame_features(frames, features, progress)
    return index.materialize(regions, ego)


# ---------------------------------------------------------------------------- split / balance
class _Splittable(Protocol):
    label: NDArray[np.int64]
    episode: NDArray[np.int64]

    def subset(self, index: np.ndarray) -> Any: ...


W = TypeVar("W", bound=_Splittable)


def split_by_episode(windows: W, test_fraction: float, rng: np.random.Generator) -> tuple[W, W]:
    """Split whole episodes ``1 − test_fraction : test_fraction`` (seeded shuffle of episodes).

    Returns:
        ``(train, test)`` with disjoint episode ids; with a single episode, test is empty.
    """
    episodes = np.unique(windows.episode)
    shuffled = rng.permutation(episodes)
    n_test = round(test_fraction * len(episodes)) if len(episodes) > 1 else 0
    n_test = min(max(n_test, 1 if len(episodes) > 1 else 0), max(len(episodes) - 1, 0))
    is_test = np.isin(windows.episode, shuffled[:n_test])
    return windows.subset(~is_test), windows.subset(is_test)


def balance(windows: W, rng: np.random.Generator) -> W:
    """Down-sample every class to the count of the rarest class present (seeded, order kept).

    A class with no window at all is ignored (the others are balanced among themselves).
    """
    counts = np.bincount(windows.label, minlength=3)
    present = counts[counts > 0]
    if present.size == 0:
        return windows
    n = int(present.min())
    keep = [
        np.sort(rng.choice(np.flatnonzero(windows.label == c), size=n, replace=False))
        for c in range(3)
        if counts[c] > 0
    ]
    return windows.subset(np.sort(np.concatenate(keep)))


# ---------------------------------------------------------------------------- the dataset
@dataclass
class IntentionDataset:
    """Train and test windows plus the description of how they were made."""

    train: Windows
    test: Windows
    metadata: dict[str, Any]
    """JSON-ready: ``source``, ``config``, ``layout`` (feature names, T, dt), counts."""

    @property
    def lookback_steps(self) -> int:
        """Window length T [steps]."""
        return self.train.lookback_steps

    def crop(self, lookback_steps: int) -> IntentionDataset:
        """The dataset with every window shortened to its last ``lookback_steps`` steps."""
        meta = json.loads(json.dumps(self.metadata))
        meta.setdefault("layout", {})["lookback_steps"] = lookback_steps
        meta["cropped_from_steps"] = self.lookback_steps
        return IntentionDataset(
            self.train.crop(lookback_steps), self.test.crop(lookback_steps), meta
        )

    def save(self, path: str | Path) -> Path:
        """Write one Parquet file (zstd); the metadata is JSON in the schema metadata.

        Returns:
            The path written.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tables = [
            _windows_table(w, split) for w, split in ((self.train, "train"), (self.test, "test"))
        ]
        table = pa.concat_tables(tables)
        meta = {
            **self.metadata,
            "format_version": FORMAT_VERSION,
            "counts": {"train": self.train.class_counts(), "test": self.test.class_counts()},
        }
        table = table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()})
        tmp = path.with_name(path.name + ".tmp")
        pq.write_table(table, tmp, compression="zstd")
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> IntentionDataset:
        """Read a file written by :meth:`save`.

        Raises:
            DatasetError: the file is missing, not Parquet, or not an intention dataset.
        """
        path = Path(path)
        if not path.is_file():
            raise DatasetError(f"{path}: no such dataset file")
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"{path}: not a readable Parquet file ({exc})") from exc
        raw = (table.schema.metadata or {}).get(METADATA_KEY)
        if raw is None:
            raise DatasetError(
                f"{path}: no {METADATA_KEY.decode()} metadata: not an intention dataset"
            )
        meta = json.loads(raw)
        if meta.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{path}: format version {meta.get('format_version')}, expected {FORMAT_VERSION}"
            )
        t_len = int(meta["layout"]["lookback_steps"])
        missing = {"split", "regions", "ego", "label", "episode"} - set(table.column_names)
        if missing:
            raise DatasetError(f"{path}: missing column(s) {', '.join(sorted(missing))}")
        split = np.asarray(table.column("split").to_pylist())
        parts = {}
        for name in ("train", "test"):
            sub = table.filter(pa.array(split == name))
            parts[name] = _windows_from_table(sub, t_len, path)
        return cls(parts["train"], parts["test"], meta)


def _windows_table(w: Windows, split: str) -> pa.Table:
    n, t_len = len(w), w.lookback_steps
    regions = pa.FixedSizeListArray.from_arrays(
        pa.array(w.regions.reshape(-1), pa.float32()), t_len * N_REGIONS * REGION_DIM
    )
    ego = pa.FixedSizeListArray.from_arrays(
        pa.array(w.ego.reshape(-1), pa.float32()), t_len * EGO_DIM
    )
    return pa.table(
        {
            "split": pa.array([split] * n, pa.string()),
            "episode": pa.array(w.episode, pa.int64()),
            "track": pa.array(w.track, pa.int64()),
            "end_step": pa.array(w.end_step, pa.int64()),
            "density_veh_km": pa.array(w.density_veh_km, pa.float64()),
            "label": pa.array(w.label.astype(np.int8), pa.int8()),
            "regions": regions,
            "ego": ego,
        }
    )


def _flat(table: pa.Table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    return np.array(col.flatten().to_numpy(zero_copy_only=False), dtype=np.float32)  # writable


def _windows_from_table(table: pa.Table, t_len: int, path: Path) -> Windows:
    n = table.num_rows
    try:
        regions = _flat(table, "regions").reshape(n, t_len, N_REGIONS, REGION_DIM)
        ego = _flat(table, "ego").reshape(n, t_len, EGO_DIM)
        return Windows(
            regions=regions,
            ego=ego,
            label=table.column("label").to_numpy().astype(np.int64),
            episode=table.column("episode").to_numpy(),
            track=table.column("track").to_numpy(),
            end_step=table.column("end_step").to_numpy(),
            density_veh_km=table.column("density_veh_km").to_numpy(),
        )
    except (ValueError, KeyError) as exc:
        raise DatasetError(f"{path}: inconsistent window arrays ({exc})") from exc


def layout_metadata(windows: WindowConfig, features: FeatureConfig) -> dict[str, Any]:
    """The feature layout as stored with datasets and checkpoints."""
    return {
        "lookback_steps": windows.lookback_steps,
        "dt_s": windows.dt_s,
        "regions": list(REGIONS),
        "region_features": list(REGION_FEATURES),
        "ego_features": list(EGO_FEATURES),
        "classes": list(CLASSES),
        "features": config_to_dict(features),
    }


def _split(
    windows: W, seed: int, test_fraction: float, balanced: bool, metadata: dict[str, Any] | None
) -> tuple[W, W, dict[str, Any]]:
    rng = np.random.default_rng(seed)
    train, test = split_by_episode(windows, test_fraction, rng)
    if balanced:
        train, test = balance(train, rng), balance(test, rng)
    meta = dict(metadata or {})
    counts = np.bincount(windows.label, minlength=3)
    meta["unbalanced_counts"] = {n: int(c) for n, c in zip(CLASSES, counts, strict=True)}
    missing = {}
    for name, part in (("train", train), ("test", test)):
        present = np.bincount(part.label, minlength=3)
        if (present == 0).any():
            missing[name] = [CLASSES[c] for c in range(3) if present[c] == 0]
    meta["missing_classes"] = missing
    return train, test, meta


def make_dataset(
    windows: Windows,
    *,
    seed: int,
    test_fraction: float = 0.2,
    balanced: bool = True,
    metadata: dict[str, Any] | None = None,
) -> IntentionDataset:
    """Split by episode, then balance each split (seeded by ``seed``)."""
    train, test, meta = _split(windows, seed, test_fraction, balanced, metadata)
    return IntentionDataset(train, test, meta)


def dataset_from_frames(
    frames: Frames,
    windows: WindowConfig,
    features: FeatureConfig,
    *,
    seed: int,
    test_fraction: float = 0.2,
    balanced: bool = True,
    metadata: dict[str, Any] | None = None,
    progress: ProgressCallback | None = None,
) -> IntentionDataset:
    """Cut, split by episode and balance on the light index, then gather the kept windows.

    Gives the same dataset as ``make_dataset(windows_from_frames(frames, …), …)`` without ever
    holding the features of the unbalanced windows.
    """
    index = index_windows(frames, windows)
    train, test, meta = _split(index, seed, test_fraction, balanced, metadata)
    regions, ego = frame_features(frames, features, progress)
    return IntentionDataset(train.materialize(regions, ego), test.materialize(regions, ego), meta)


# ---------------------------------------------------------------------------- the env
def record_env(config: DatasetConfig, progress: ProgressCallback | None = None) -> Frames:
    """Drive socialrow's highway env and record every vehicle at 10 Hz.

    Episode ``k`` (``0 ≤ k < config.episodes``) runs ``episode_s`` seconds at density
    ``densities[k % len(densities)]`` with env seed ``config.seed + k``; its one controlled
    vehicle is driven by ``config.agent`` (it appears as a neighbour, never as a target). The
    arrival distance is set beyond reach so episodes last ``episode_s`` unless the agent
    crashes. ``progress("episodes", k, total)`` is called after each episode.

    Returns:
        The rows of all episodes; ``scene == episode == k``.
    """
    if config.engine == "vectorized" and config.scenario == "highway":
        return _record_vectorized(config, progress)
    from socialrow.agents import load
    from socialrow.envs import parallel_env

    parts: list[Frames] = []
    total = config.episodes
    for k in range(total):
        density = config.densities[k % len(config.densities)]
        seed = config.seed + k
        env = parallel_env(
            scenario=config.scenario,
            density=density,
            n_agents=1,
            seed=seed,
            engine=config.engine,
            duration_s=config.episode_s,
            route_length_m=1e9,
            lanes_count=config.lanes_count,
            dt_s=config.windows.dt_s,
        )
        agent = load(config.agent)
        observations, infos = env.reset(seed=seed)
        agent.reset(seed)
        recorder = _EpisodeRecorder.for_episode(config, k, env.config)
        record = _graph_recording(recorder, env) if config.engine == "vectorized" else None
        if record is None:
            recorder.record(env.road.vehicles)
        else:
            record()
        while env.agents:
            actions = {a: agent.act(observations[a], infos[a]) for a in env.agents}
            observations, _, _, _, infos = env.step(actions)
            if record is None:
                recorder.record(env.road.vehicles)
            else:
                record()
        env.close()
        parts.append(recorder.frames())
        if progress is not None:
            progress("episodes", k + 1, total)
    return Frames.concatenate(parts)


def _record_vectorized(config: DatasetConfig, progress: ProgressCallback | None) -> Frames:
    """:func:`record_env` on the vectorized engine: the episodes of each density as the worlds
    of one ``vector_env`` (``metrics=False``: the recording needs no A_ROW layer), world ``b``
    seeded as its episode, each world's first episode recorded (a world's last step is read
    before its auto-reset). Vehicles are followed by their world slot, as by object identity
    on the highway-env engine."""
    total = config.episodes
    by_density: dict[str | float | DensityPoints, list[int]] = {}
    for k in range(total):
        by_density.setdefault(config.densities[k % len(config.densities)], []).append(k)
    parts: dict[int, Frames] = {}
    for density, episodes in by_density.items():
        for k, frames in _record_worlds(config, density, episodes):
            parts[k] = frames
            if progress is not None:
                progress("episodes", len(parts), total)
    return Frames.concatenate([parts[k] for k in range(total)])


def _graph_recording(recorder: _EpisodeRecorder, env: Any) -> Callable[[], None]:
    """One step of a network scenario's vectorized world into ``recorder``: the vehicles on
    the road in list order, followed by their metrics id (unique per vehicle, as the object
    identity the highway-env engine's recording follows)."""
    world = env.world
    lane_id = world.lanes.lane_id

    def record() -> None:
        s = world.state
        slots = s.listed(0)
        recorder.record_arrays(
            s.ids[0, slots].tolist(),
            np.stack([s.x[0, slots], s.y[0, slots]], axis=1),
            s.heading[0, slots],
            s.speed[0, slots],
            lane_id[s.lane[0, slots]].astype(np.int64),
            ~s.is_agent[0, slots],
        )

    return record


_Rows = tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""The arguments of :meth:`_EpisodeRecorder.record_arrays`."""


def _world_rows(state: Any, b: int) -> _Rows:
    """The vehicles on the road in world ``b`` of a ``WorldState``, in road (slot) order."""
    slots = np.flatnonzero(state.alive[b])
    return (
        slots.tolist(),
        np.stack([state.x[b, slots], state.y[b, slots]], axis=1),
        state.heading[b, slots],
        state.speed[b, slots],
        state.lane[b, slots],
        ~state.is_agent[b, slots],
    )


def _record_worlds(
    config: DatasetConfig, density: str | float | DensityPoints, episodes: list[int]
) -> Iterator[tuple[int, Frames]]:
    """The episodes ``episodes`` (all at ``density``) on one ``vector_env``; yields
    ``(episode, frames)`` as each world finishes."""
    from socialrow.agents import load
    from socialrow.envs import vector_env

    n = len(episodes)
    worlds = vector_env(
        n,
        n_agents=1,
        scenario=config.scenario,
        density=density,
        metrics=False,
        duration_s=config.episode_s,
        route_length_m=1e9,
        lanes_count=config.lanes_count,
        dt_s=config.windows.dt_s,
    )
    state = worlds.world.state
    last: dict[int, _Rows] = {}
    worlds.on_world_done = lambda b: last.__setitem__(b, _world_rows(state, b))
    observations, info = worlds.reset(seeds=[config.seed + k for k in episodes])
    agents = [load(config.agent) for _ in episodes]
    recorders = []
    for b, k in enumerate(episodes):
        agents[b].reset(config.seed + k)
        recorder = _EpisodeRecorder.for_episode(config, k, worlds.config)
        recorder.record_arrays(*_world_rows(state, b))
        recorders.append(recorder)
    running = np.ones(n, dtype=bool)
    maneuver = np.ones((n, 1), dtype=np.int64)
    control = np.zeros((n, 1, 2))
    keys = [key for key in info if np.ndim(info[key]) == 2]  # the per-agent info values
    while running.any():
        live = np.flatnonzero(running).tolist()
        for b in live:
            action = agents[b].act(observations[b, 0], {key: info[key][b, 0] for key in keys})
            maneuver[b, 0] = int(action["maneuver"])
            control[b, 0] = np.asarray(action["control"], dtype=np.float64)
        observations, _, _, _, info = worlds.step({"maneuver": maneuver, "control": control})
        for b in live:
            if info["reset"][b]:
                recorders[b].record_arrays(*last[b])
                running[b] = False
                yield episodes[b], recorders[b].frames()
            else:
                recorders[b].record_arrays(*_world_rows(state, b))


class _EpisodeRecorder:
    """Accumulates the rows of one env episode, cutting tracks at teleports."""

    def __init__(
        self,
        *,
        episode: int,
        dt_s: float,
        lane_width_m: float,
        lanes_count: int,
        teleport_m: float,
        density_veh_km: float,
        agent_type: type,
        density_at: Callable[[float], float] | None = None,
    ) -> None:
        self.episode, self.dt_s, self.lane_width_m = episode, dt_s, lane_width_m
        self.lanes_count, self.teleport_m, self.density = lanes_count, teleport_m, density_veh_km
        self.agent_type = agent_type
        self.density_at = density_at
        """The density at a time of the episode [s → veh/km] where it varies, else None."""
        self._step = 0
        self._next_track = 0
        self._last: dict[int, tuple[int, float, float, float]] = {}  # id -> track, x, y, speed
        self._rows: list[np.ndarray] = []

    @classmethod
    def for_episode(
        cls, config: DatasetConfig, episode: int, env_config: EnvConfig
    ) -> _EpisodeRecorder:
        """The recorder of :func:`record_env`'s episode ``episode`` on the road of
        ``env_config`` (its lane width and density, a schedule's at each step)."""
        from socialrow.envs.vehicles import AgentVehicle

        return cls(
            episode=episode,
            dt_s=config.windows.dt_s,
            lane_width_m=env_config.lane_width_m,
            lanes_count=config.lanes_count,
            teleport_m=config.teleport_m,
            density_veh_km=float(env_config.density_veh_km),
            agent_type=AgentVehicle,
            density_at=env_config.density_at if env_config.density_schedule else None,
        )

    def record(self, vehicles: list[Any]) -> None:
        """One step of highway-env vehicle objects (followed by object identity)."""
        n = len(vehicles)
        self.record_arrays(
            [id(v) for v in vehicles],
            np.array([v.position for v in vehicles], dtype=np.float64).reshape(n, 2),
            np.array([v.heading for v in vehicles], dtype=np.float64),
            np.array([v.speed for v in vehicles], dtype=np.float64),
            np.array([v.lane_index[2] for v in vehicles], dtype=np.int64),
            np.array([not isinstance(v, self.agent_type) for v in vehicles], dtype=bool),
        )

    def record_arrays(
        self,
        keys: list[int],
        pos: np.ndarray,
        heading: np.ndarray,
        speed: np.ndarray,
        lane: np.ndarray,
        target: np.ndarray,
    ) -> None:
        """One step of N vehicles in road order: ``keys`` identify vehicles across steps (an
        object's id, a world slot), ``pos`` ``(N, 2)`` [m], ``heading`` [rad] (wrapped here),
        ``speed`` [m/s], ``lane`` ids, ``target`` whether windows are cut for it."""
        n = len(keys)
        heading = (heading + np.pi) % (2 * np.pi) - np.pi
        track = np.empty(n, np.int64)
        previous = np.zeros((n, 3))
        fresh = np.ones(n, bool)
        for k, key in enumerate(keys):
            prev = self._last.get(key)
            jump = prev is not None and math.hypot(pos[k, 0] - prev[1], pos[k, 1] - prev[2])
            if prev is None or jump > self.teleport_m:
                track[k] = self._next_track
                self._next_track += 1
            else:
                track[k] = prev[0]
                previous[k] = prev[1:]
                fresh[k] = False
        vx, vy, ax = motion_from_states(
            pos[:, 0], pos[:, 1], heading, speed, previous, fresh, self.dt_s
        )
        self._last = {
            key: (int(track[k]), float(pos[k, 0]), float(pos[k, 1]), float(speed[k]))
            for k, key in enumerate(keys)
        }
        rows = np.empty((n, 11))
        rows[:, 0] = self._step
        rows[:, 1] = track
        rows[:, 2:4] = pos
        rows[:, 4] = heading
        rows[:, 5] = speed
        rows[:, 6] = ax
        rows[:, 7] = lane
        rows[:, 8] = target
        rows[:, 9] = vx
        rows[:, 10] = vy
        self._rows.append(rows)
        self._step += 1

    def frames(self) -> Frames:
        rows = np.concatenate(self._rows) if self._rows else np.zeros((0, 11))
        n = len(rows)
        lane = rows[:, 7].astype(np.int64)
        return Frames(
            scene=np.full(n, self.episode, np.int64),
            episode=np.full(n, self.episode, np.int64),
            step=rows[:, 0].astype(np.int64),
            track=rows[:, 1].astype(np.int64),
            s=rows[:, 2],
            y=rows[:, 3],
            vx=rows[:, 9],
            vy=rows[:, 10],
            heading=rows[:, 4],
            speed=rows[:, 5],
            ax=rows[:, 6],
            lane=lane,
            lateral_offset=rows[:, 3] - lane * self.lane_width_m,
            lanes_count=np.full(n, self.lanes_count, np.int64),
            target=rows[:, 8] > 0.5,
            density_veh_km=(
                np.full(n, self.density)
                if self.density_at is None
                else np.array([self.density_at(t) for t in rows[:, 0] * self.dt_s], np.float64)
            ),
        )


def build_dataset(
    config: DatasetConfig | None = None, progress: ProgressCallback | None = None
) -> IntentionDataset:
    """Record the env (:func:`record_env`), cut windows, split by episode, balance.

    Args:
        config: what to simulate and how to cut it.
        progress: called with ``("episodes", …)`` then ``("features", …)``.

    Returns:
        The dataset; ``metadata`` holds the config and the feature layout.
    """
    cfg = config or DatasetConfig()
    frames = record_env(cfg, progress)
    steps = len(np.unique(np.stack([frames.scene, frames.step], 1), axis=0))
    meta = {
        "source": "socialrow-env:highway",
        "config": config_to_dict(cfg),
        "layout": layout_metadata(cfg.windows, cfg.features),
        "simulated_s": float(steps * cfg.windows.dt_s),
        "vehicle_steps": len(frames),
    }
    return dataset_from_frames(
        frames,
        cfg.windows,
        cfg.features,
        seed=cfg.seed,
        test_fraction=cfg.test_fraction,
        balanced=cfg.balance,
        metadata=meta,
        progress=progress,
    )
