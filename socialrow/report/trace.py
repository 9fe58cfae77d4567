"""What one episode looked like: every vehicle's pose and A_ROW box per step, the agents'
speed / acceleration / THW series and the violation events that started.

A :class:`TraceRecorder` reads the env's episode layer after the reset and after every step
(``env.episode.last``: the snapshot the metrics layer saw, the A_ROW boxes and the step's
violations) and the agents' ``infos``, so a trace shows exactly what the metrics measured, on
either engine. Traces feed the bird's-eye plot and the distributions of
:mod:`socialrow.report.plots`; they are saved as compressed ``.npz`` (arrays only, loaded
with ``allow_pickle=False``: a trace file can never run code).
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_ROW_FIELDS = ("x", "y", "heading", "speed", "length", "width")


@dataclass
class EpisodeTrace:
    """One episode, as arrays.

    Vehicle rows are flat over (step, vehicle): row ``r`` is vehicle ``vehicle_id[r]`` at step
    ``step[r]`` (time ``t_s[step[r]]``). Agent series are ``(A, T)`` with NaN where the agent
    is not on the road (before its start or after it left).
    """

    meta: dict[str, Any]
    """JSON-able facts: scenario, density, seed, episode, ``agents`` ({agent name: label}),
    ``dt_s``, anything the caller added."""
    t_s: FloatArray
    """``(T,)`` time of each step since reset [s]."""
    step: IntArray
    """``(R,)`` step index of each vehicle row."""
    vehicle_id: IntArray
    """``(R,)`` metrics id of each vehicle row."""
    x: FloatArray
    """``(R,)`` centre x [m]."""
    y: FloatArray
    """``(R,)`` centre y [m] (highway-env's y-down world frame)."""
    heading: FloatArray
    """``(R,)`` heading [rad]."""
    speed: FloatArray
    """``(R,)`` speed [m/s]."""
    length: FloatArray
    """``(R,)`` body length [m]."""
    width: FloatArray
    """``(R,)`` body width [m]."""
    box: FloatArray
    """``(R, 4, 2)`` A_ROW box corners [m]."""
    agent: IntArray
    """``(R,)`` index into :attr:`agent_names`, -1 for NPCs."""
    agent_names: list[str]
    """The controlled vehicles (``vehicle_0`` …)."""
    agent_vehicle_id: IntArray
    """``(A,)`` metrics id of each agent's vehicle."""
    speed_mps: FloatArray
    """``(A, T)`` each agent's speed [m/s]."""
    accel_mps2: FloatArray
    """``(A, T)`` each agent's longitudinal acceleration, from successive speeds [m/s²]."""
    thw_s: FloatArray
    """``(A, T)`` each agent's time headway [s] (inf without a leader)."""
    violations: FloatArray
    """``(A, T)`` ROW violations each agent committed so far."""
    event_t_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    """``(E,)`` start time of each violation event [s]."""
    event_owner: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """``(E,)`` owner j: whose A_ROW was entered."""
    event_intruder: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """``(E,)`` intruder i: whose body entered it."""
    event_responsible: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """``(E,)`` the vehicle charged with the event."""
    event_kind: NDArray[np.str_] = field(default_factory=lambda: np.zeros(0, "<U17"))
    """``(E,)`` ``"violation"`` or ``"headway_intrusion"``."""

    def rows_at(self, step: int) -> NDArray[np.bool_]:
        """Mask of the vehicle rows of one step."""
        return self.step == step

    def save(self, path: Path | str) -> Path:
        """Write the trace as compressed ``.npz``, atomically; returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name not in ("meta", "agent_names")
        }
        arrays["meta_json"] = np.array(json.dumps(self.meta, default=_json_default))
        arrays["agent_names"] = np.array(self.agent_names, dtype=str)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".npz")
        os.close(fd)
        try:
            np.savez_compressed(tmp, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def load_trace(path: Path | str) -> EpisodeTrace:
    """Read a trace written by :meth:`EpisodeTrace.save`.

    Raises:
        ValueError: naming the file, when it is not a socialrow trace.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable trace ({exc})") from None
    wanted = {f.name for f in fields(EpisodeTrace)} - {"meta"}
    missing = sorted(wanted - arrays.keys() | ({"meta_json"} - arrays.keys()))
    if missing:
        raise ValueError(f"{path}: not a socialrow trace (missing {', '.join(missing)})")
    meta = json.loads(str(arrays.pop("meta_json")))
    names = [str(n) for n in arrays.pop("agent_names")]
    kept = {k: v for k, v in arrays.items() if k in wanted}
    return EpisodeTrace(meta=meta, agent_names=names, **kept)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


class TraceRecorder:
    """Collects an :class:`EpisodeTrace` step by step.

    Usage: ``rec = TraceRecorder(env, meta)`` right after ``env.reset``, then
    ``rec.observe(env, infos)`` after the reset and after every ``env.step``; ``rec.trace()``
    at the end.
    """

    def __init__(self, env: Any, meta: dict[str, Any] | None = None) -> None:
        self.meta: dict[str, Any] = {
            "scenario": env.config.scenario,
            "dt_s": float(env.config.dt_s),
            **(meta or {}),
        }
        self.agent_names: list[str] = list(env.possible_agents)
        self._agent_ids = np.array(
            [env.episode.agent_id[a] for a in self.agent_names], dtype=np.int64
        )
        self._index_of = {int(v): k for k, v in enumerate(self._agent_ids.tolist())}
        self._times: list[float] = []
        self._rows: dict[str, list[np.ndarray]] = {
            k: [] for k in ("step", "vehicle_id", *_ROW_FIELDS, "box", "agent")
        }
        self._series: dict[str, list[np.ndarray]] = {k: [] for k in ("speed", "thw", "viol")}
        self._events: list[tuple[float, int, int, int, str]] = []

    def observe(self, env: Any, infos: dict[str, dict[str, Any]]) -> None:
        """Record the state the env's metrics layer saw at its last reset or step."""
        state = env.episode.last
        snapshot = state["snapshot"]
        step = len(self._times)
        self._times.append(float(env.time_s))
        ids = np.asarray(snapshot.ids, dtype=np.int64)
        n = ids.shape[0]
        rows = self._rows
        rows["step"].append(np.full(n, step, dtype=np.int64))
        rows["vehicle_id"].append(ids.copy())
        for name in _ROW_FIELDS:
            rows[name].append(np.asarray(getattr(snapshot, name), dtype=np.float64).copy())
        rows["box"].append(np.asarray(state["boxes"].corners, dtype=np.float64).reshape(n, 4, 2))
        rows["agent"].append(
            np.array([self._index_of.get(int(v), -1) for v in ids.tolist()], dtype=np.int64)
        )
        speed = np.full(len(self.agent_names), np.nan)
        thw = np.full(len(self.agent_names), np.nan)
        viol = np.full(len(self.agent_names), np.nan)
        for k, agent in enumerate(self.agent_names):
            info = infos.get(agent)
            if info is None:
                continue
            speed[k] = float(info["speed_mps"])
            thw[k] = float(info["thw_s"])
            viol[k] = float(info["row_violations"])
        self._series["speed"].append(speed)
        self._series["thw"].append(thw)
        self._series["viol"].append(viol)
        violations = state["violations"]
        for event in violations.started:
            self._events.append(
                (
                    float(event.start_s),
                    int(event.owner_id),
                    int(event.intruder_id),
                    int(event.responsible_id),
                    str(event.kind),
                )
            )

    def trace(self) -> EpisodeTrace:
        """The episode recorded so far."""
        t_s = np.array(self._times, dtype=np.float64)
        cat = {
            k: (np.concatenate(v) if v else np.zeros((0, 4, 2) if k == "box" else 0))
            for k, v in self._rows.items()
        }
        speed = np.stack(self._series["speed"], axis=1) if self._times else np.zeros((0, 0))
        accel = np.full_like(speed, np.nan)
        if speed.shape[1] > 1:
            accel[:, 1:] = np.diff(speed, axis=1) / np.diff(t_s)[None, :]
        events = self._events
        return EpisodeTrace(
            meta=dict(self.meta),
            t_s=t_s,
            step=cat["step"].astype(np.int64),
            vehicle_id=cat["vehicle_id"].astype(np.int64),
            **{name: cat[name].astype(np.float64) for name in _ROW_FIELDS},
            box=cat["box"].astype(np.float64),
            agent=cat["agent"].astype(np.int64),
            agent_names=list(self.agent_names),
            agent_vehicle_id=self._agent_ids.copy(),
            speed_mps=speed,
            accel_mps2=accel,
            thw_s=np.stack(self._series["thw"], axis=1) if self._times else speed.copy(),
            violations=np.stack(self._series["viol"], axis=1) if self._times else speed.copy(),
            event_t_s=np.array([e[0] for e in events], dtype=np.float64),
            event_owner=np.array([e[1] for e in events], dtype=np.int64),
            event_intruder=np.array([e[2] for e in events], dtype=np.int64),
            event_responsible=np.array([e[3] for e in events], dtype=np.int64),
            event_kind=np.array([e[4] for e in events], dtype="<U17"),
        )
