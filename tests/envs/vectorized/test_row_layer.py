"""The batched A_ROW layer equals the per-world layer, event for event (``row_layer``)."""

from __future__ import annotations

import numpy as np
import pytest

from socialrow.envs import vector_env
from socialrow.envs.vectorized.row_layer import BatchedRowLayer


def _pair(**kw: object) -> tuple:
    batched, per_world = vector_env(**kw), vector_env(**kw)
    per_world.per_world = True  # WorldEpisode.after_step in every world: the reference
    return batched, per_world


@pytest.mark.parametrize("seed", [3, 8])
def test_events_rewards_counts_and_metrics_equal_the_per_world_layer(seed: int) -> None:
    """Random worlds with lane changes, cut-ins, headway intrusions and collisions: at every
    step the same events of every world (pairs, kinds, responsible ids, start and end times,
    peak areas and depths, in order), rewards and infos, and the same episode metrics."""
    kw = {"num_worlds": 5, "n_agents": 3, "density": "high", "seed": seed, "duration_s": 4.0}
    batched, per_world = _pair(**kw)
    batched.row.compact_events = 4  # drop finished episodes' events often
    finished_events: dict[str, list] = {"batched": [], "per_world": []}
    batched.on_world_done = lambda b: finished_events["batched"].append(batched.row.events(b))
    per_world.on_world_done = lambda b: finished_events["per_world"].append(
        per_world.episodes[b].layer.tracker.events
    )
    out_b, out_p = batched.reset(), per_world.reset()
    for key in out_p[1]:
        np.testing.assert_array_equal(out_b[1][key], out_p[1][key], err_msg=f"reset {key}")
    np.testing.assert_array_equal(out_b[0], out_p[0])
    rng = np.random.default_rng(seed)
    kinds: set[str] = set()
    collisions = ended = 0
    for step in range(160):
        actions = {
            "maneuver": np.where(rng.uniform(size=(5, 3)) < 0.3, rng.integers(0, 3, (5, 3)), 1),
            "control": rng.uniform(-1, 1, (5, 3, 2)) * [0.2, 5.0],
        }
        out_b, out_p = batched.step(actions), per_world.step(actions)
        for a, b in zip(out_b[:4], out_p[:4], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {step}")
        for key in out_p[4]:
            if key == "episodes":
                assert out_b[4][key] == out_p[4][key], step
                collisions += sum(e["metrics"].collisions for e in out_p[4][key])
            else:
                np.testing.assert_array_equal(out_b[4][key], out_p[4][key], err_msg=key)
        for b in range(5):
            mine, reference = batched.row.events(b), per_world.episodes[b].layer.tracker.events
            assert mine == reference, (step, b)
            kinds.update(e.kind for e in reference)
            ended += sum(e.end_s is not None for e in reference)
    assert finished_events["batched"] == finished_events["per_world"]
    assert len(finished_events["batched"]) >= 10  # every world reset a few times
    assert kinds == {"violation", "headway_intrusion"}
    assert collisions > 0 and ended > 0


def test_events_of_one_world_do_not_pair_with_another_world() -> None:
    """Two worlds spawned from the same seed hold vehicles at the very same places (a pair
    across them would overlap completely): each world's events are those of that world alone."""
    kw = {"n_agents": 2, "density": "high", "duration_s": 2.0}
    twins, alone = vector_env(num_worlds=2, **kw), vector_env(num_worlds=1, **kw)
    twins.reset(seeds=[5, 5])
    alone.reset(seeds=[5])
    rng = np.random.default_rng(0)
    for _ in range(15):
        maneuver, control = rng.integers(0, 3, (1, 2)), rng.uniform(-1, 1, (1, 2, 2)) * [0.2, 5]
        twins.step({"maneuver": np.repeat(maneuver, 2, 0), "control": np.repeat(control, 2, 0)})
        alone.step({"maneuver": maneuver, "control": control})
    assert alone.row.events(0)
    assert twins.row.events(0) == twins.row.events(1) == alone.row.events(0)


def test_ids_beyond_the_key_range_are_refused() -> None:
    venv = vector_env(num_worlds=1, n_agents=1, density="low", seed=0)
    venv.reset()
    venv.world.state.ids[0, 0] = 1 << 21
    with pytest.raises(OverflowError, match="metrics ids"):
        venv.step({"maneuver": np.ones((1, 1), int), "control": np.zeros((1, 1, 2))})


def test_layer_is_built_for_every_vector_env() -> None:
    assert isinstance(vector_env(num_worlds=1, n_agents=1).row, BatchedRowLayer)
