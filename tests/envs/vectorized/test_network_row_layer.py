"""The batched A_ROW layer of the lane-graph worlds equals the per-world layer, event for event
(``network_row_layer``): ``NetworkVectorEnv`` with :class:`NetworkRowLayer` against
``per_world=True`` (each world's own ``RoadMetrics``), same seeds, same actions."""

from __future__ import annotations

from collections import Counter
from typing import Any

import numpy as np
import pytest

from socialrow.envs import vector_env
from socialrow.envs.vectorized.network_row_layer import BatchedRoadMetrics, NetworkRowLayer
from socialrow.envs.vectorized.network_vector import NetworkVectorEnv
from socialrow.metrics.violations import StepViolations

WORLDS, AGENTS, STEPS = 4, 3, 200


def _pair(scenario: str, seed: int) -> tuple[NetworkVectorEnv, NetworkVectorEnv]:
    kw: dict[str, Any] = {
        "num_worlds": WORLDS,
        "scenario": scenario,
        "density": "high",
        "n_agents": AGENTS,
        "seed": seed,
        "duration_s": 5.0,  # auto-resets every 50 steps at the latest
    }
    batched, per_world = vector_env(**kw), vector_env(**kw)
    per_world.per_world = True  # each world's own RoadMetrics: the reference
    assert isinstance(batched, NetworkVectorEnv) and isinstance(per_world, NetworkVectorEnv)
    return batched, per_world


def _actions(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random manoeuvres (lane changes, cut-ins) and hard controls (collisions)."""
    shape = (WORLDS, AGENTS)
    return {
        "maneuver": np.where(rng.uniform(size=shape) < 0.3, rng.integers(0, 3, shape), 1),
        "control": rng.uniform(-1, 1, (*shape, 2)) * [0.3, 6.0],
    }


def _assert_same_violations(mine: StepViolations, reference: StepViolations) -> None:
    assert mine.t_s == reference.t_s
    for field in (
        "owner_id", "intruder_id", "kind", "responsible_id", "area_m2", "depth_m",
        "delta_area_m2", "age_s",
    ):  # fmt: skip
        np.testing.assert_array_equal(getattr(mine, field), getattr(reference, field), field)
    assert mine.started == reference.started
    assert mine.ended == reference.ended


def _compare(
    batched: NetworkVectorEnv, per_world: NetworkVectorEnv, seed: int, steps: int
) -> dict[str, Any]:
    """Step both envs with the same random actions, asserting everything equal at every step;
    returns what occurred (for the tests to assert that it did)."""
    finished: dict[str, list[Any]] = {"batched": [], "per_world": []}

    def closing(env: NetworkVectorEnv, name: str) -> None:
        def done(b: int) -> None:
            episode = env.episodes[b].episode
            finished[name].append((episode.tracker.events, list(episode.priority_records)))

        env.on_world_done = done

    closing(batched, "batched")
    closing(per_world, "per_world")
    out_b, out_p = batched.reset(), per_world.reset()
    np.testing.assert_array_equal(out_b[0], out_p[0])
    for key in out_p[1]:
        np.testing.assert_array_equal(out_b[1][key], out_p[1][key], err_msg=f"reset {key}")
    for episode in batched.episodes:
        assert isinstance(episode.episode.metrics, BatchedRoadMetrics)
    seen: dict[str, Any] = {"kinds": Counter(), "rules": Counter(), "collisions": 0, "resets": 0}
    seen.update(ended=0, recharged=0, lane_changes=0, crossing_intrusions=0, pets=0)
    rng = np.random.default_rng(seed)
    for step in range(steps):
        actions = _actions(rng)
        out_b, out_p = batched.step(actions), per_world.step(actions)
        for mine, reference in zip(out_b[:4], out_p[:4], strict=True):
            np.testing.assert_array_equal(mine, reference, err_msg=f"step {step}")
        for key in out_p[4]:
            if key == "episodes":
                assert out_b[4][key] == out_p[4][key], step
                seen["collisions"] += sum(e["metrics"].collisions for e in out_p[4][key])
                seen["lane_changes"] += sum(e["metrics"].lane_changes for e in out_p[4][key])
            else:
                np.testing.assert_array_equal(out_b[4][key], out_p[4][key], err_msg=key)
        seen["resets"] += int(out_p[4]["reset"].sum())
        for b in range(WORLDS):
            mine_ep, ref_ep = batched.episodes[b].episode, per_world.episodes[b].episode
            events = ref_ep.tracker.events
            assert mine_ep.tracker.events == events, (step, b)
            assert mine_ep.tracker.active == ref_ep.tracker.active, (step, b)
            assert mine_ep.priority_records == ref_ep.priority_records, (step, b)
            assert mine_ep.pet.measurements == ref_ep.pet.measurements, (step, b)
            seen["pets"] = max(seen["pets"], len(ref_ep.pet.measurements))
            step_v = ref_ep.last["violations"]
            _assert_same_violations(mine_ep.last["violations"], step_v)
            geometric = np.where(step_v.kind == "violation", step_v.intruder_id, step_v.owner_id)
            seen["recharged"] += int((geometric != step_v.responsible_id).sum())
            for field in ("corners", "length_m", "width_m"):
                np.testing.assert_array_equal(
                    getattr(mine_ep.last["boxes"], field), getattr(ref_ep.last["boxes"], field)
                )
    assert finished["batched"] == finished["per_world"]
    for events, records in finished["per_world"]:
        seen["kinds"].update(e.kind for e in events)
        seen["ended"] += sum(e.end_s is not None for e in events)
        seen["rules"].update(r.rule for r in records)
        seen["crossing_intrusions"] += sum(r.kind == "headway_intrusion" for r in records)
    return seen


@pytest.mark.parametrize(
    ("scenario", "seed", "rule", "also"),
    [
        ("merge", 0, "keep_lane", "lane_changes"),  # the on-ramp merging, cut-ins
        ("intersection", 1, "lane_priority", "pets"),  # crossing the priority road
        ("roundabout", 2, "right_before_left", "crossing_intrusions"),  # entering the ring
    ],
)
def test_batched_layer_equals_the_per_world_layer(
    scenario: str, seed: int, rule: str, also: str
) -> None:
    """Random worlds with merges, crossings and collisions, auto-resetting: at every step the
    same events of every world (pairs, kinds, responsible ids, start and end times, peaks, in
    order), priority records, step violations, boxes, observations, rewards, terminations,
    infos, PET measurements and episode metrics."""
    batched, per_world = _pair(scenario, seed)
    batched.row.compact_events = 8  # drop finished episodes' events often
    seen = _compare(batched, per_world, seed, STEPS)
    assert seen["resets"] >= WORLDS  # every world reset at least once
    assert seen["collisions"] > 0 and seen["ended"] > 0
    assert set(seen["kinds"]) == {"violation", "headway_intrusion"}
    assert seen["rules"][rule] > 0  # every record is one vehicle's yield failure
    assert seen["crossing_intrusions"] > 0  # headway intrusions between crossing paths
    assert seen["recharged"] > 0  # the priority charge moved some rows
    assert seen[also] > 0  # the agents' lane changes (recorder), PETs measured


@pytest.mark.parametrize("perturbation", ["previous_step", "recharge"])
def test_the_comparison_catches_a_wrong_layer(
    perturbation: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Dropping the previous step's attribution, or the priority re-charge, makes the batched
    layer differ from the per-world one within the same steps: the comparison can fail."""
    if perturbation == "previous_step":

        def unseen(self: NetworkRowLayer, b: Any, o: Any, i: Any, seen: Any) -> Any:
            return original(self, b, o, i, np.zeros_like(seen))

        original = NetworkRowLayer._previous
        monkeypatch.setattr(NetworkRowLayer, "_previous", unseen)
        scenario, seed = "roundabout", 2
    else:

        def geometric(self: NetworkRowLayer, *args: Any) -> Any:
            attribution, self.attribution = self.attribution, "geometric"
            try:
                return judge(self, *args)
            finally:
                self.attribution = attribution

        judge = NetworkRowLayer._judge
        monkeypatch.setattr(NetworkRowLayer, "_judge", geometric)
        scenario, seed = "merge", 0
    batched, per_world = _pair(scenario, seed)
    with pytest.raises(AssertionError):
        _compare(batched, per_world, seed, STEPS)


def test_the_layer_serves_only_the_frame_it_was_given() -> None:
    batched, _ = _pair("merge", 0)
    batched.reset()
    episode = batched.episodes[0]
    episode.advance()  # a frame the layer has not seen
    batched.row.fresh[0] = True  # pretend it had
    with pytest.raises(RuntimeError, match="not updated"):
        episode.respond()
