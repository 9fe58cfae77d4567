"""``vector_env(..., scenario=<network>, metrics=False)``: the episode layer without the A_ROW
layer (:class:`~socialrow.envs.episode.LeanRoadMetrics`) drives the very same worlds as
``metrics=True`` and gives the same observations, terminations, headways and SCE terms — only
r_d, the violation counts, the A_ROW boxes, PET and the episode metrics are gone."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from socialrow.envs import vector_env
from socialrow.envs.episode import LeanRoadMetrics
from socialrow.envs.vectorized.network_vector import NetworkVectorEnv

WORLDS, AGENTS, STEPS = 3, 3, 120

SAME = (
    "r_v", "r_c", "r_s", "r_t", "thw_s", "ttc_s", "leader_distance_m", "leader_speed_mps",
    "must_yield", "lane_index", "target_lane_index", "lanes_count", "lane_width_m",
    "lane_straight", "scenario_index", "speed_mps", "progress_m", "crashed", "offroad", "arrived",
)  # fmt: skip
"""The info keys that do not depend on the A_ROW layer."""
GONE = ("r_d", "row_violations", "row_violations_suffered", "headway_intrusions", "yield_failures")
"""The info keys that are zero without it."""


def _envs(scenario: str) -> tuple[NetworkVectorEnv, NetworkVectorEnv]:
    kw: dict[str, Any] = {
        "num_worlds": WORLDS,
        "scenario": scenario,
        "density": "high",
        "n_agents": AGENTS,
        "seed": 3,
        "duration_s": 4.0,  # auto-resets within the run
    }
    full, lean = vector_env(**kw), vector_env(**kw, metrics=False)
    assert isinstance(full, NetworkVectorEnv) and isinstance(lean, NetworkVectorEnv)
    return full, lean


@pytest.mark.parametrize("scenario", ["merge", "intersection"])
def test_lean_worlds_equal_the_full_ones_without_the_row_layer(scenario: str) -> None:
    full, lean = _envs(scenario)
    obs_f, _ = full.reset()
    obs_l, _ = lean.reset()
    np.testing.assert_array_equal(obs_l, obs_f)
    assert all(isinstance(e.episode.metrics, LeanRoadMetrics) for e in lean.episodes)
    rng = np.random.default_rng(0)
    seen = {"r_d": 0, "violations": 0, "episodes": 0, "pets": 0, "resets": 0}
    for _ in range(STEPS):
        shape = (WORLDS, AGENTS)
        actions = {
            "maneuver": np.where(rng.uniform(size=shape) < 0.3, rng.integers(0, 3, shape), 1),
            "control": rng.uniform(-1, 1, (*shape, 2)) * [0.3, 6.0],
        }
        obs_f, rew_f, te_f, tr_f, info_f = full.step(actions)
        obs_l, rew_l, te_l, tr_l, info_l = lean.step(actions)
        np.testing.assert_array_equal(obs_l, obs_f)  # the same worlds, step by step
        np.testing.assert_array_equal(te_l, te_f)
        np.testing.assert_array_equal(tr_l, tr_f)
        np.testing.assert_array_equal(info_l["reset"], info_f["reset"])
        for key in SAME:
            np.testing.assert_array_equal(info_l[key], info_f[key], err_msg=key)
        for key in GONE:
            assert not info_l[key].any(), key
        assert not info_l["arow_box"].any() and not info_l["arow_length_m"].any()
        active = info_l["active"]  # the agents the step's info is about
        assert np.isinf(info_l["pet_s"][active]).all()
        assert np.isinf(info_l["min_pet_s"][active]).all()
        # the reward is the SCE sum without r_d
        np.testing.assert_allclose(rew_l, rew_f - info_f["r_d"], rtol=0, atol=1e-12)
        assert [(e["world"], e["agent"]) for e in info_l["episodes"]] == [
            (e["world"], e["agent"]) for e in info_f["episodes"]
        ]
        assert all(e["metrics"] is None for e in info_l["episodes"])
        assert all(e["metrics"] is not None for e in info_f["episodes"])
        seen["r_d"] += int(np.count_nonzero(info_f["r_d"]))
        seen["violations"] += int(sum(info_f[key].sum() for key in GONE[1:]))
        seen["episodes"] += len(info_f["episodes"])
        seen["pets"] += int(np.isfinite(info_f["pet_s"]).sum())
        seen["resets"] += int(info_f["reset"].sum())
    # what the lean path drops was there to drop, and episodes ended and restarted
    assert seen["r_d"] > 0 and seen["violations"] > 0, seen
    assert seen["episodes"] > 0 and seen["resets"] > 0, seen
    if scenario == "intersection":
        assert seen["pets"] > 0, seen


def test_lean_network_worlds_refuse_an_intention_model() -> None:
    _, lean = _envs("merge")
    with pytest.raises(ValueError, match="metrics=True"):
        lean.set_intention_model(object())
