"""PettingZoo, torchrl and pickling conformance over every density and agent count."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from socialrow.envs import DENSITY_PRESETS, env, parallel_env

DENSITIES = list(DENSITY_PRESETS)
SHORT = {"duration_s": 3.0}


@pytest.mark.parametrize("density", DENSITIES)
@pytest.mark.parametrize("n_agents", [1, 4])
def test_parallel_api(density: str, n_agents: int) -> None:
    parallel_api_test(
        parallel_env(density=density, n_agents=n_agents, seed=1, **SHORT), num_cycles=40
    )


@pytest.mark.parametrize("density", DENSITIES)
@pytest.mark.parametrize("n_agents", [1, 4])
def test_parallel_seed(density: str, n_agents: int) -> None:
    parallel_seed_test(lambda: parallel_env(density=density, n_agents=n_agents, **SHORT))


def test_aec_form_runs() -> None:
    from pettingzoo.test import api_test

    api_test(env(density="low", n_agents=2, **SHORT), num_cycles=20)


@pytest.mark.parametrize("n_agents", [1, 3])
def test_torchrl_wrapper_check_env_specs(n_agents: int) -> None:
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    wrapped = PettingZooWrapper(
        parallel_env(density="medium", n_agents=n_agents, seed=0, **SHORT),
        done_on_any=False,
        use_mask=True,
        seed=0,
    )
    check_env_specs(wrapped, seed=0)
    rollout = wrapped.rollout(40, break_when_any_done=False)  # past the 3 s duration
    assert rollout.batch_size[0] == 40


def test_pickle_roundtrip_continues_identically() -> None:
    a = parallel_env(density="medium", n_agents=2, seed=3, **SHORT)
    a.reset(seed=3)
    b = pickle.loads(pickle.dumps(a))
    action = {"maneuver": 1, "control": np.zeros(2, np.float32)}
    for _ in range(5):
        oa, ra, *_ = a.step(dict.fromkeys(a.agents, action))
        ob, rb, *_ = b.step(dict.fromkeys(b.agents, action))
    for agent in oa:
        np.testing.assert_array_equal(oa[agent], ob[agent])
        assert ra[agent] == rb[agent]


def test_unknown_option_is_refused_by_name() -> None:
    with pytest.raises(TypeError, match="vehicle_count"):
        parallel_env(vehicle_count=3)
    with pytest.raises(ValueError, match="unknown density"):
        parallel_env(density="rush-hour")
