"""The env hook: (N, 3) probabilities per step, the same features as the dataset."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from socialrow.intention.attach import IntentionAttachment
from socialrow.intention.dataset import WindowConfig, _EpisodeRecorder, windows_from_frames
from socialrow.intention.sta import STA, STAConfig
from socialrow.intention.train import predict_proba
from socialrow.metrics.snapshot import Snapshot


def _model(steps: int = 10) -> STA:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = STA(STAConfig(lookback_steps=steps, hidden=16, attention_dim=8, encoder_dim=8))
    return model.eval()


@dataclass
class _Vehicle:
    vid: int
    position: np.ndarray
    lane: int
    heading: float = 0.0
    speed: float = 20.0

    @property
    def lane_index(self) -> tuple[str, str, int]:
        return ("0", "1", self.lane)


def _traffic(steps: int) -> list[list[_Vehicle]]:
    """Per step, the vehicles present: 5 cars, one changing lanes, one leaving, one arriving."""
    rng = np.random.default_rng(0)
    cars = [_Vehicle(k, np.array([30.0 * k, 4.0 * (k % 3)]), k % 3) for k in range(5)]
    late = _Vehicle(9, np.array([15.0, 0.0]), 0)
    out = []
    for t in range(steps):
        present = []
        for car in [*cars, late]:
            if (car is late and t < 12) or (car.vid == 3 and t > 20):
                continue
            car.speed = 20.0 + rng.normal(0, 0.5)
            y = car.position[1] + (0.4 if car.vid == 1 and 8 <= t < 18 else 0.0)
            car.position = np.array([car.position[0] + car.speed * 0.1, y])
            car.lane = int(np.clip(round(car.position[1] / 4.0), 0, 2))
            car.heading = 0.05 if car.vid == 1 and 8 <= t < 18 else 0.0
            present.append(_Vehicle(car.vid, car.position.copy(), car.lane, car.heading, car.speed))
        out.append(present)
    return out


def _snapshot(t: int, vehicles: list[_Vehicle]) -> Snapshot:
    pos = np.array([v.position for v in vehicles])
    return Snapshot(
        t_s=0.1 * t,
        ids=[v.vid for v in vehicles],
        x=pos[:, 0],
        y=pos[:, 1],
        heading=[v.heading for v in vehicles],
        speed=[v.speed for v in vehicles],
        length=5.0,
        width=2.0,
        lane=[v.lane for v in vehicles],
        s=pos[:, 0],
    )


def test_rows_are_probabilities_and_short_histories_uniform() -> None:
    attach = IntentionAttachment(_model(), lookback_s=1.0, lanes_count=3, min_history_s=0.5)
    traffic = _traffic(30)
    for t, vehicles in enumerate(traffic):
        out = attach(_snapshot(t, vehicles))
        assert out.shape == (len(vehicles), 3)
        np.testing.assert_allclose(out.sum(1), 1.0, atol=1e-6)
        assert (out >= 0).all()
        uniform = np.isclose(out, 1 / 3).all(1)
        ids = [v.vid for v in vehicles]
        if t < 4:
            assert uniform.all()  # nobody has 0.5 s of history yet
        elif t >= 5:
            assert not uniform[ids.index(0)]
        if 12 <= t < 16:
            assert uniform[ids.index(9)]  # the late car's warm-up
    assert attach(_snapshot(29, traffic[29])).shape == (len(traffic[29]), 3)  # cached call
    out = attach(_snapshot(0, traffic[0]))  # time went back: a new episode
    assert np.isclose(out, 1 / 3).all()


def test_matches_the_dataset_windows_exactly() -> None:
    """The attachment's full-window predictions equal the model on the dataset's windows."""
    model = _model(10)
    attach = IntentionAttachment(model, lookback_s=1.0, lanes_count=3, min_history_s=1.0)
    recorder = _EpisodeRecorder(
        episode=0,
        dt_s=0.1,
        lane_width_m=4.0,
        lanes_count=3,
        teleport_m=10.0,
        density_veh_km=100.0,
        agent_type=type(None),
    )
    live: dict[int, np.ndarray] = {}
    objects: dict[int, _Vehicle] = {}
    traffic = _traffic(40)
    for t, vehicles in enumerate(traffic):
        # the recorder follows Python objects: keep one object per vehicle id
        for v in vehicles:
            obj = objects.setdefault(v.vid, _Vehicle(v.vid, v.position, v.lane))
            obj.position, obj.lane, obj.heading, obj.speed = v.position, v.lane, v.heading, v.speed
        recorder.record([objects[v.vid] for v in vehicles])
        live[t] = attach(_snapshot(t, vehicles))
    frames = recorder.frames()
    windows = windows_from_frames(frames, WindowConfig(lookback_s=1.0, horizon_s=0.5, stride_s=0.1))
    proba = predict_proba(model, windows)
    vids = [v.vid for vehicles in traffic for v in vehicles]  # the recorder's row order
    track_to_vid = {int(track): vid for track, vid in zip(frames.track, vids, strict=True)}
    checked = 0
    for w in range(len(windows)):
        vid = track_to_vid.get(int(windows.track[w]))
        if vid is None:
            continue
        t = int(windows.end_step[w])
        row = [v.vid for v in traffic[t]].index(vid)
        np.testing.assert_allclose(live[t][row], proba[w], atol=1e-5)
        checked += 1
    assert checked > 50


def test_rejects_a_look_back_longer_than_the_model() -> None:
    with pytest.raises(ValueError, match="the model takes"):
        IntentionAttachment(_model(10), lookback_s=2.0)


def test_in_the_env_fills_the_intention_slots() -> None:
    from socialrow.envs import parallel_env

    env = parallel_env(scenario="highway", density="medium", n_agents=1, seed=0, duration_s=3)
    attach = IntentionAttachment(_model(10), lookback_s=1.0, min_history_s=0.5)
    env.set_intention_model(attach)
    obs, _ = env.reset(seed=0)
    steps = 0
    while env.agents and steps < 15:
        obs, *_ = env.step(
            {a: {"maneuver": 1, "control": np.zeros(2, np.float32)} for a in env.agents}
        )
        steps += 1
    rows = obs["vehicle_0"][1:]
    present = rows[:, 0] > 0.5
    assert present.any()
    np.testing.assert_allclose(rows[present, 7:10].sum(1), 1.0, atol=1e-5)
    assert not np.allclose(rows[present, 7:10], 1 / 3)  # past the warm-up: the model speaks
