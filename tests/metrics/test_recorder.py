"""Episode accumulation against hand-computed per-vehicle metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from socialrow.metrics import (
    EPISODE_METRICS_FIELDS,
    ArowConfig,
    EpisodeRecorder,
    Snapshot,
    ViolationTracker,
)

DT = 0.1

PUBLIC_FIELDS = (
    "avg_speed_mps",
    "avg_abs_accel_mps2",
    "avg_abs_yaw_rate_radps",
    "min_thw_s",
    "row_violations",
    "row_violations_suffered",
    "headway_intrusions",
    "peak_violation_area_m2",
    "lane_changes",
    "min_ttc_s",
    "collisions",
    "offroad",
    "arrived",
    "duration_s",
    "distance_m",
    "yield_failures",
    "min_pet_s",
    "thw_below_1s_s",
)


def test_field_names_are_the_public_contract() -> None:
    assert EPISODE_METRICS_FIELDS == PUBLIC_FIELDS


def following_snapshots() -> list[Snapshot]:
    """Ego 3 follows leader 7 at a 25 m bumper gap; vehicle 9 changes lanes alone."""
    ego_speed = [12.5, 13.0, 12.0]
    ego_heading = [0.0, 0.01, -0.01]
    lanes9 = [2, -1, 3]
    snaps = []
    for k in range(3):
        x = np.array([float(k), 30.0 + k, 500.0 + 3.0 * k])
        snaps.append(
            Snapshot(
                t_s=k * DT,
                ids=[3, 7, 9],
                x=x,
                y=[0.0, 0.0, 8.0 + 4.0 * k],
                heading=[ego_heading[k], 0.0, 0.0],
                speed=[ego_speed[k], 7.5, 20.0],
                length=5.0,
                width=2.0,
                lane=[0, 0, lanes9[k]],
                s=x,
            )
        )
    return snaps


def test_kinematics_headways_and_lanes() -> None:
    rec = EpisodeRecorder(DT)
    for snap in following_snapshots():
        rec.update(snap, None, [3, 9], crashed={9: snap.t_s > 0.15}, offroad=None)
    out = rec.finish(arrived={3: True})
    assert list(out) == [3, 9]  # untracked leader 7 is not summarised
    ego = out[3]
    assert ego.avg_speed_mps == pytest.approx(12.5)
    assert ego.avg_abs_accel_mps2 == pytest.approx(7.5)  # |0.5|/0.1 and |-1|/0.1
    assert ego.avg_abs_yaw_rate_radps == pytest.approx(0.15)  # 0.1 and 0.2 rad/s
    assert ego.min_thw_s == pytest.approx(25.0 / 13.0)
    assert ego.min_ttc_s == pytest.approx(25.0 / 5.5)
    assert ego.distance_m == pytest.approx(2.0)
    assert ego.duration_s == pytest.approx(0.3)
    assert (ego.lane_changes, ego.collisions, ego.arrived) == (0, 0, 1)

    lone = out[9]
    assert math.isinf(lone.min_thw_s) and math.isinf(lone.min_ttc_s)
    assert lone.lane_changes == 1  # 2 -> (unknown) -> 3
    assert lone.distance_m == pytest.approx(2 * 5.0)  # (3, 4) per step
    assert (lone.collisions, lone.offroad, lone.arrived) == (1, 0, 0)
    assert set(ego.as_dict()) == set(PUBLIC_FIELDS)


def test_gaps_in_a_track_are_not_differenced() -> None:
    rec = EpisodeRecorder(DT)
    for k, v in ((0, 10.0), (1, 11.0), (5, 30.0)):
        snap = Snapshot(k * DT, [1], [0.0], [0.0], [0.0], [v], 5.0, 2.0, [0], [0.0])
        rec.update(snap, None, [1])
    m = rec.finish()[1]
    assert m.avg_abs_accel_mps2 == pytest.approx(10.0)  # only 10 -> 11 in 0.1 s
    assert m.duration_s == pytest.approx(0.3)


def test_single_sample_has_undefined_averages() -> None:
    rec = EpisodeRecorder(DT)
    rec.update(Snapshot(0.0, [1], [0.0], [0.0], [0.0], [3.0], 5.0, 2.0, [0], [0.0]), None, [1])
    m = rec.finish()[1]
    assert m.avg_speed_mps == 3.0 and math.isnan(m.avg_abs_accel_mps2)


def test_violation_counts_and_peak_area_from_the_tracker() -> None:
    # The cut-in of test_violations: vehicle 2 enters follower 1's box from the side.
    tracker = ViolationTracker(ArowConfig(k_rho_km=0.0))
    rec = EpisodeRecorder(DT)
    for k in range(40):
        t = k * DT
        lateral = max(4.0 - 0.2 * k, 0.0)
        snap = Snapshot(
            t, [1, 2], [10 * t, 8 + 10 * t], [0.0, lateral], [0.0, 0.0], [10.0, 10.0], 5.0, 2.0,
            [0, 0 if lateral < 2 else 1], [10 * t, 8 + 10 * t],
        )  # fmt: skip
        rec.update(snap, tracker.update_snapshot(snap, 0.0), [1, 2])
    out = rec.finish()
    assert (out[2].row_violations, out[2].row_violations_suffered) == (1, 0)
    assert (out[1].row_violations, out[1].row_violations_suffered) == (0, 1)
    assert out[2].peak_violation_area_m2 == pytest.approx(10.0)
    assert out[1].peak_violation_area_m2 == 0.0
    assert out[2].lane_changes == 1
    assert out[1].row_violations == tracker.counts(1)["committed"]


def test_update_checks_time_and_step() -> None:
    rec = EpisodeRecorder(DT)
    snap = Snapshot(1.0, [1], [0.0], [0.0], [0.0], [3.0], 5.0, 2.0, [0], [0.0])
    tracker = ViolationTracker()
    step = tracker.update_snapshot(snap, 0.0)
    later = Snapshot(1.1, [1], [0.0], [0.0], [0.0], [3.0], 5.0, 2.0, [0], [0.0])
    with pytest.raises(ValueError, match="violations are for"):
        rec.update(later, step, [1])
    rec.update(snap, step, [1])
    with pytest.raises(ValueError, match="increase"):
        rec.update(snap, None, [1])
    with pytest.raises(ValueError, match="dt_s"):
        EpisodeRecorder(0.0)


@pytest.mark.parametrize("flush_every", [1, 2, 7])
def test_buffered_accumulation_equals_step_by_step(
    flush_every: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Samples are buffered and accumulated in blocks; any block size gives the same floats
    (vehicles appearing, leaving, coming back after a gap, unknown lanes, lane changes)."""
    from socialrow.metrics import recorder as recorder_module

    rng = np.random.default_rng(5)
    snaps = []
    for k in range(60):
        ids = [i for i in range(6) if (k + 3 * i) % 17 != 0]  # each id misses some steps
        n = len(ids)
        x = 10.0 * np.arange(n) + 0.9 * k + rng.normal(0, 0.3, n)
        snaps.append(
            Snapshot(
                t_s=k * DT,
                ids=ids,
                x=x,
                y=rng.normal(0, 1.5, n),
                heading=rng.normal(0, 0.05, n),
                speed=rng.uniform(5, 25, n),
                length=4.5,
                width=1.8,
                lane=rng.choice([-1, 0, 1, 2], n, p=[0.1, 0.5, 0.3, 0.1]),
                s=x,
            )
        )

    def run(block: int) -> dict[int, dict[str, float | int]]:
        monkeypatch.setattr(recorder_module, "_FLUSH_SAMPLES", block)
        rec = EpisodeRecorder(DT)
        for snap in snaps:
            rec.update(snap, None, [0, 2, 3, 5])
        return {vid: m.as_dict() for vid, m in rec.finish().items()}

    reference = run(10**9)  # everything in one block at finish()
    assert reference == run(flush_every)
    assert reference[0]["lane_changes"] > 0 and reference[0]["duration_s"] < 6.0


def short_headway_snapshots() -> list[Snapshot]:
    """Follower 1 behind leader 2 in lane 0, both at 10 m/s: 8 m bumper gap (THW 0.8 s) for
    the first 3 s (30 steps), then 20 m (THW 2.0 s) for 1 s; car 3 drives alone in lane 1."""
    snaps = []
    for k in range(40):
        gap = 8.0 if k < 30 else 20.0
        x_lead = 100.0 + 1.0 * k
        x = np.array([x_lead - 5.0 - gap, x_lead, 300.0 + k])
        snaps.append(
            Snapshot(
                t_s=k * DT,
                ids=[1, 2, 3],
                x=x,
                y=[0.0, 0.0, 4.0],
                heading=0.0,
                speed=[10.0, 10.0, 10.0],
                length=5.0,
                width=2.0,
                lane=[0, 0, 1],
                s=x,
            )
        )
    return snaps


def test_time_below_one_second_headway() -> None:
    """Only the samples with a leader and THW < 1 s count, dt each (as duration_s)."""
    from socialrow.metrics.recorder import SHORT_THW_S

    assert SHORT_THW_S == 1.0
    rec = EpisodeRecorder(DT)
    for snap in short_headway_snapshots():
        rec.update(snap, None, snap.ids)
    m = rec.finish()
    assert m[1].min_thw_s == pytest.approx(0.8)
    assert m[1].thw_below_1s_s == 30 * DT == pytest.approx(3.0)
    assert m[2].thw_below_1s_s == 0.0  # the leader has none
    assert m[3].thw_below_1s_s == 0.0  # nobody ahead in its lane
    assert m[1].duration_s == pytest.approx(4.0)


def test_standing_follower_has_no_short_headway() -> None:
    """THW is undefined at standstill (inf): a queue of stopped cars does not count."""
    rec = EpisodeRecorder(DT)
    for k in range(5):
        rec.update(
            Snapshot(k * DT, [1, 2], [0.0, 7.0], [0.0, 0.0], 0.0, [0.0, 0.0], 5.0, 2.0,
                     [0, 0], [0.0, 7.0]),
            None,
            [1, 2],
        )  # fmt: skip
    assert rec.finish()[1].thw_below_1s_s == 0.0
