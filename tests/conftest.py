"""Suite-wide fixtures: no test may touch the global random generators; headless rendering."""

from __future__ import annotations

import os
import random
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rich.console  # noqa: F401 - rich draws from Python's global generator at import time
from hypothesis import settings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

settings.register_profile("socialrow", max_examples=40, deadline=None)
settings.load_profile("socialrow")

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
"""Real recordings beside the checkout (absent in a user's clone: tests skip)."""


@pytest.fixture(autouse=True)
def _no_global_rng_use() -> Iterator[None]:
    """Fail a test that draws from numpy's or Python's global generator."""
    np_state = np.random.get_state()  # noqa: NPY002 - inspecting the legacy global state
    py_state = random.getstate()
    yield
    after = np.random.get_state()  # noqa: NPY002
    assert (
        np_state[0] == after[0]
        and np.array_equal(np_state[1], after[1])
        and (np_state[2:] == after[2:])
    ), "the test used numpy's global random generator"
    assert random.getstate() == py_state, "the test used Python's global random generator"


@pytest.fixture(autouse=True)
def _restore_idm_class_attributes() -> Iterator[None]:
    """highway-env's ``IntersectionEnv._make_vehicles`` rewrites ``IDMVehicle``'s class
    attributes (``DISTANCE_WANTED = 7``, ``COMFORT_ACC_MAX = 6``, ``COMFORT_ACC_MIN = -3``) for
    the whole process: a test that resets ``intersection-v0`` would change every later test's
    traffic. Restore them after each test."""
    from highway_env.vehicle.behavior import IDMVehicle

    names = [n for n in vars(IDMVehicle) if n.isupper()]
    saved = {n: getattr(IDMVehicle, n) for n in names}
    yield
    for name, value in saved.items():
        setattr(IDMVehicle, name, value)
    for name in [n for n in vars(IDMVehicle) if n.isupper() and n not in saved]:
        delattr(IDMVehicle, name)
