"""Violation events: cut-in vs tailgating attribution, event counting, invariances."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from socialrow.metrics import ArowConfig, Snapshot, StepViolations, ViolationTracker

DT = 0.1
# k_rho = 0 makes L = v^2 / (2 a_max): 10 m at 10 m/s with a_max = 5.
NO_DENSITY = ArowConfig(a_max_mps2=5.0, k_rho_km=0.0)


@dataclass
class Scene:
    """Vehicle states over time: arrays of shape (T, N)."""

    ids: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray


def run(tracker: ViolationTracker, scene: Scene, density: float = 0.0) -> list[StepViolations]:
    out = []
    for k in range(scene.x.shape[0]):
        out.append(
            tracker.update(
                k * DT,
                scene.ids,
                scene.x[k],
                scene.y[k],
                scene.heading[k],
                scene.speed[k],
                scene.length,
                scene.width,
                density,
            )
        )
    return out


def two_vehicles(x: np.ndarray, y: np.ndarray, speed: tuple[float, float]) -> Scene:
    t = x.shape[0]
    return Scene(
        ids=np.array([1, 2]),
        x=x,
        y=y,
        heading=np.zeros((t, 2)),
        speed=np.tile(speed, (t, 1)),
        length=np.array([5.0, 5.0]),
        width=np.array([2.0, 2.0]),
    )


def cut_in_scene(lateral: np.ndarray) -> Scene:
    """Follower 1 at y = 0; vehicle 2 8 m ahead (centre to centre), at y = lateral[k]."""
    t = np.arange(lateral.shape[0]) * DT
    x = np.stack([10.0 * t, 8.0 + 10.0 * t], axis=1)
    y = np.stack([np.zeros_like(t), lateral], axis=1)
    return two_vehicles(x, y, (10.0, 10.0))


def test_cut_in_is_the_cutters_violation() -> None:
    # Lanes 4 m apart; vehicle 2 moves 0.2 m per step towards the follower's lane. The
    # follower's box spans x in [2.5, 12.5] m ahead of its centre and |y| <= 1 m; vehicle 2's
    # footprint (x in [5.5, 10.5] relative) enters across the box's side once y - 1 < 1.
    lateral = np.maximum(4.0 - 0.2 * np.arange(40), 0.0)
    tracker = ViolationTracker(NO_DENSITY)
    steps = run(tracker, cut_in_scene(lateral))

    (event,) = tracker.events
    assert (event.owner_id, event.intruder_id) == (1, 2)
    assert event.kind == "violation" and event.responsible_id == 2
    assert event.start_s == pytest.approx(1.1)  # y = 1.8: 0.2 m inside the band
    assert event.end_s is None
    assert event.peak_area_m2 == pytest.approx(10.0)  # 5 m x 2 m once fully in the lane
    assert event.peak_depth_m == pytest.approx(2.0)
    assert tracker.counts(2) == {"committed": 1, "suffered": 0, "headway_intrusions": 0}
    assert tracker.counts(1) == {"committed": 0, "suffered": 1, "headway_intrusions": 0}

    start, nxt = steps[11], steps[12]
    assert [e.intruder_id for e in start.started] == [2]
    assert start.area_m2 == pytest.approx([1.0])  # 5 m x 0.2 m
    assert start.delta_area_m2 == pytest.approx([1.0])  # the whole area at the start step
    assert start.age_s == pytest.approx([0.0])
    assert list(start.responsible_id) == [2] and list(start.kind) == ["violation"]
    assert nxt.area_m2 == pytest.approx([2.0]) and nxt.delta_area_m2 == pytest.approx([1.0])
    assert nxt.age_s == pytest.approx([0.1])
    assert steps[-1].delta_area_m2 == pytest.approx([0.0])  # settled in the lane


def test_tailgater_is_a_headway_intrusion_not_the_leaders_violation() -> None:
    # Same lane: the follower (10 m/s, box reaching 12.5 m ahead of its centre) closes on a
    # leader 20 m ahead driving 5 m/s; the box front meets the leader's rear at t = 1 s.
    t = np.arange(21) * DT
    x = np.stack([10.0 * t, 20.0 + 5.0 * t], axis=1)
    tracker = ViolationTracker(NO_DENSITY)
    steps = run(tracker, two_vehicles(x, np.zeros_like(x), (10.0, 5.0)))

    (event,) = tracker.events
    assert (event.owner_id, event.intruder_id) == (1, 2)
    assert event.kind == "headway_intrusion" and event.responsible_id == 1
    assert event.start_s == pytest.approx(1.1)
    assert steps[11].area_m2 == pytest.approx([1.0])  # 0.5 m x 2 m
    assert tracker.counts(1) == {"committed": 0, "suffered": 0, "headway_intrusions": 1}
    assert tracker.counts(2) == {"committed": 0, "suffered": 0, "headway_intrusions": 0}
    assert list(steps[15].responsible_id) == [1]


def test_one_long_overlap_is_one_event_and_a_new_entry_is_another() -> None:
    # In (t 1.1 .. 2.5), out again (from 3.0), in a second time.
    y = np.concatenate([np.maximum(4.0 - 0.2 * np.arange(26), 0.0), np.full(10, 4.0)])
    y = np.concatenate([y, np.maximum(4.0 - 0.2 * np.arange(20), 0.0)])
    tracker = ViolationTracker(NO_DENSITY)
    steps = run(tracker, cut_in_scene(y))
    first, second = tracker.events
    assert first.start_s == pytest.approx(1.1)
    assert first.end_s == pytest.approx(2.6)  # the first step without overlap
    assert first.duration_s == pytest.approx(1.5)
    assert second.start_s == pytest.approx((36 + 11) * DT)
    assert second.end_s is None
    assert [e.start_s for e in steps[26].ended] == [pytest.approx(1.1)]
    assert tracker.counts(2)["committed"] == 2
    assert tracker.counts(1)["suffered"] == 2
    assert sum(len(s.started) for s in steps) == 2


def test_vehicle_that_disappears_ends_its_events() -> None:
    tracker = ViolationTracker(NO_DENSITY)
    run(tracker, cut_in_scene(np.full(3, 1.0)))
    step = tracker.update(0.3, [1], [3.0], [0.0], [0.0], [10.0], 5.0, 2.0, 0.0)
    (ended,) = step.ended
    assert ended.end_s == pytest.approx(0.3)
    assert tracker.active == ()
    assert len(step) == 0


def test_first_frame_uses_centre_rule() -> None:
    # Frame 0 already overlapping. Vehicle 2 centred in the follower's lane -> headway
    # intrusion; vehicle 3 centred at y = 1.5, outside the 1 m half band -> violation.
    tracker = ViolationTracker(NO_DENSITY)
    tracker.update(0.0, [1, 2], [0.0, 12.0], [0.0, 0.0], [0.0, 0.0], [10.0, 0.0], 5.0, 2.0, 0.0)
    assert tracker.events[0].kind == "headway_intrusion"
    tracker = ViolationTracker(NO_DENSITY)
    tracker.update(0.0, [1, 3], [0.0, 8.0], [0.0, 1.5], [0.0, 0.0], [10.0, 0.0], 5.0, 2.0, 0.0)
    assert tracker.events[0].kind == "violation" and tracker.events[0].responsible_id == 3


@pytest.mark.parametrize(
    ("prev", "now", "kind"),
    [
        # lon gap 0.1 -> -0.4, lat gap 0.5 -> -0.1: lon closes at 0.2 of the step, lat at 0.83.
        ((15.1, 2.5), (14.6, 1.9), "violation"),
        # lon gap 0.5 -> -0.1, lat gap 0.1 -> -0.4: lat closes first, lon last.
        ((15.5, 2.1), (14.9, 1.6), "headway_intrusion"),
    ],
)
def test_diagonal_entry_is_decided_by_the_axis_that_closes_last(
    prev: tuple[float, float], now: tuple[float, float], kind: str
) -> None:
    # Owner 1 parked in place with speed 10 m/s: box x in [2.5, 12.5], |y| <= 1.
    tracker = ViolationTracker(NO_DENSITY)
    for t, (xi, yi) in ((0.0, prev), (0.1, now)):
        tracker.update(t, [1, 2], [0.0, xi], [0.0, yi], [0.0, 0.0], [10.0, 0.0], 5.0, 2.0, 0.0)
    (event,) = tracker.events
    assert event.kind == kind
    assert event.start_s == pytest.approx(0.1)


def test_standstill_box_never_overlaps() -> None:
    tracker = ViolationTracker(NO_DENSITY)
    step = tracker.update(0.0, [1, 2], [0.0, 4.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 5.0, 2.0, 0)
    assert len(step) == 0 and tracker.events == ()


def test_update_validates_input() -> None:
    tracker = ViolationTracker()
    with pytest.raises(ValueError, match="unique"):
        tracker.update(0.0, [1, 1], [0, 1], [0, 0], [0, 0], [1, 1], 5.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        tracker.update(0.0, [1, 2], [0, np.nan], [0, 0], [0, 0], [1, 1], 5.0, 2.0, 0.0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        tracker.update(0.0, [1, 2], [0, 1, 2], [0, 0], [0, 0], [1, 1], 5.0, 2.0, 0.0)
    tracker.update(1.0, [1], [0], [0], [0], [1], 5.0, 2.0, 0.0)
    with pytest.raises(ValueError, match="increase"):
        tracker.update(1.0, [1], [0], [0], [0], [1], 5.0, 2.0, 0.0)


def test_count_arrays_match_counts() -> None:
    tracker = ViolationTracker(NO_DENSITY)
    assert [c.tolist() for c in tracker.count_arrays([1, 2])] == [[0, 0]] * 3  # nothing seen
    assert tracker.counts(5) == {"committed": 0, "suffered": 0, "headway_intrusions": 0}
    run(tracker, cut_in_scene(np.maximum(4.0 - 0.2 * np.arange(20), 0.0)))
    committed, suffered, headway = tracker.count_arrays([2, 1, 99])
    assert committed.tolist() == [1, 0, 0]
    assert suffered.tolist() == [0, 1, 0]
    assert headway.tolist() == [0, 0, 0]


def test_axis_aligned_form_is_not_rotation_invariant() -> None:
    # The tailgating scene rotated by 90 degrees: the paper-exact box has zero length.
    t = np.arange(21) * DT
    x = np.stack([10.0 * t, 20.0 + 5.0 * t], axis=1)
    scene = two_vehicles(np.zeros_like(x), x, (10.0, 5.0))
    scene.heading[:] = np.pi / 2
    aligned = ViolationTracker(ArowConfig(k_rho_km=0.0, form="axis_aligned"))
    oriented = ViolationTracker(NO_DENSITY)
    run(aligned, scene)
    run(oriented, scene)
    assert len(aligned.events) == 0 and len(oriented.events) == 1


# ---------------------------------------------------------------- properties


def random_scene(draw: st.DrawFn) -> Scene:
    n = draw(st.integers(2, 5))
    steps = draw(st.integers(2, 6))
    coord = st.floats(-20, 20, allow_nan=False)
    x0 = np.array(draw(st.lists(coord, min_size=n, max_size=n)))
    y0 = np.array(draw(st.lists(coord, min_size=n, max_size=n)))
    heading = np.array(draw(st.lists(st.floats(-np.pi, np.pi), min_size=n, max_size=n)))
    speed = np.array(draw(st.lists(st.floats(0, 15), min_size=n, max_size=n)))
    drift = np.array(draw(st.lists(st.floats(-2, 2), min_size=n, max_size=n)))
    length = np.array(draw(st.lists(st.floats(3, 6), min_size=n, max_size=n)))
    width = np.array(draw(st.lists(st.floats(1.5, 2.5), min_size=n, max_size=n)))
    t = np.arange(steps)[:, None] * DT
    c, s = np.cos(heading), np.sin(heading)
    x = x0 + t * (speed * c - drift * s)
    y = y0 + t * (speed * s + drift * c)
    return Scene(
        ids=np.arange(n) + 10,
        x=x,
        y=y,
        heading=np.tile(heading, (steps, 1)),
        speed=np.tile(speed, (steps, 1)),
        length=length,
        width=width,
    )


scenes = st.composite(random_scene)()


def transformed(
    scene: Scene, angle: float, dx: float, dy: float, perm: np.ndarray, new_ids: np.ndarray
) -> Scene:
    c, s = np.cos(angle), np.sin(angle)
    x = c * scene.x - s * scene.y + dx
    y = s * scene.x + c * scene.y + dy
    return Scene(
        ids=new_ids[perm],
        x=x[:, perm],
        y=y[:, perm],
        heading=(scene.heading + angle)[:, perm],
        speed=scene.speed[:, perm],
        length=scene.length[perm],
        width=scene.width[perm],
    )


def event_signature(tracker: ViolationTracker, relabel: dict[int, int]) -> Counter:
    return Counter(
        (relabel[e.owner_id], relabel[e.intruder_id], e.kind, round(e.start_s, 6))
        for e in tracker.events
    )


@given(
    scene=scenes,
    angle=st.floats(-np.pi, np.pi),
    shift=st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)),
    density=st.floats(0, 150),
    seed=st.integers(0, 2**32 - 1),
)
def test_counts_invariant_under_rigid_motion_and_relabelling(
    scene: Scene, angle: float, shift: tuple[float, float], density: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    n = scene.ids.shape[0]
    perm = rng.permutation(n)
    new_ids = rng.choice(10_000, size=n, replace=False)  # new id of scene.ids[k] is new_ids[k]
    base, moved = ViolationTracker(), ViolationTracker()
    run(base, scene, density)
    run(moved, transformed(scene, angle, *shift, perm, new_ids), density)
    to_new = dict(zip(scene.ids.tolist(), new_ids.tolist(), strict=True))
    identity = {int(v): int(v) for v in new_ids}
    assert event_signature(base, to_new) == event_signature(moved, identity)
    for old, new in to_new.items():
        assert base.counts(old) == moved.counts(new)
    peaks_base = sorted(round(e.peak_area_m2, 6) for e in base.events)
    peaks_moved = sorted(round(e.peak_area_m2, 6) for e in moved.events)
    np.testing.assert_allclose(peaks_base, peaks_moved, atol=1e-5)


@given(scene=scenes, density=st.floats(0, 150))
def test_committed_equals_suffered_and_counts_are_non_negative_ints(
    scene: Scene, density: float
) -> None:
    tracker = ViolationTracker()
    run(tracker, scene, density)
    committed, suffered, headway = tracker.count_arrays(scene.ids)
    assert committed.sum() == suffered.sum()
    for arr in (committed, suffered, headway):
        assert arr.dtype.kind == "i" and (arr >= 0).all()
    n_violations = sum(e.kind == "violation" for e in tracker.events)
    assert committed.sum() == n_violations
    assert headway.sum() == len(tracker.events) - n_violations
    for e in tracker.events:
        expected = e.intruder_id if e.kind == "violation" else e.owner_id
        assert e.responsible_id == expected
        assert e.peak_area_m2 > 0 and e.peak_depth_m >= 0


@given(
    per_lane=st.lists(st.integers(1, 3), min_size=2, max_size=4),
    speed=st.floats(0, 30),
    angle=st.floats(-np.pi, np.pi),
    width=st.floats(1.5, 2.5),
    offsets=st.lists(st.floats(-50, 50), min_size=4, max_size=4),
)
def test_parallel_same_speed_lanes_give_no_events(
    per_lane: list[int], speed: float, angle: float, width: float, offsets: list[float]
) -> None:
    # Lanes 4 m apart; within a lane vehicles are spaced beyond box length + car length.
    length = 5.0
    box = speed**2 / (2 * 5.0)
    s_list, n_list = [], []
    for lane, count in enumerate(per_lane):
        for k in range(count):
            s_list.append(offsets[lane] + k * (box + length + 1.0))
            n_list.append(4.0 * lane)
    s0, n0 = np.array(s_list), np.array(n_list)
    c, s = np.cos(angle), np.sin(angle)
    ids = np.arange(s0.size)
    tracker = ViolationTracker(ArowConfig(k_rho_km=0.0))
    for k in range(5):
        along = s0 + speed * k * DT
        tracker.update(
            k * DT, ids, c * along - s * n0, s * along + c * n0, np.full(ids.size, angle),
            np.full(ids.size, speed), length, width, 0.0,
        )  # fmt: skip
    assert tracker.events == ()


def test_empty_step_ends_everything_and_snapshot_path_agrees() -> None:
    tracker = ViolationTracker(NO_DENSITY)
    snap = Snapshot(0.0, [1, 2], [0.0, 8.0], [0.0, 1.5], [0.0, 0.0], [10.0, 0.0], 5.0, 2.0,
                    [0, 0], [0.0, 8.0])  # fmt: skip
    via_snapshot = tracker.update_snapshot(snap, 0.0)
    direct = ViolationTracker(NO_DENSITY).update(
        0.0, [1, 2], [0.0, 8.0], [0.0, 1.5], [0.0, 0.0], [10.0, 0.0], 5.0, 2.0, 0.0
    )
    assert via_snapshot.started == direct.started
    np.testing.assert_allclose(via_snapshot.area_m2, direct.area_m2)
    step = tracker.update(0.1, [], [], [], [], [], [], [], 0.0)
    assert len(step) == 0 and len(step.ended) == 1 and tracker.active == ()
