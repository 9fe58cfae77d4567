"""Rendering of every scenario: a frame with the road and the A_ROW boxes in it."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
pytest.importorskip("pygame")

from socialrow.envs import SCENARIOS, parallel_env
from socialrow.envs.rendering import (
    HIGHWAY_VIEW,
    SCREEN_SIZE_PX,
    VIEW_SIZES_PX,
    RoadRenderer,
    event_pairs,
    network_bounds,
    view_for,
)

ROAD_GREY = (100, 100, 100)


def _frame_inputs(env):
    state = env.episode.last
    row_of = state["row_of"]
    rows = {row_of[env.episode.agent_id[a]] for a in env.agents}
    centre = state["position"][sorted(rows)].mean(axis=0)
    return state, centre, rows


def _stepped_env(scenario: str, steps: int = 5):
    env = parallel_env(
        scenario=scenario, density="low", n_agents=2, seed=0, render_mode="rgb_array"
    )
    env.reset(seed=0)
    idle = {"maneuver": 1, "control": [0.0, 0.0]}
    for _ in range(steps):
        env.step({a: idle for a in env.agents})
    return env


def _orange_pixels(frame: np.ndarray) -> int:
    """Pixels of the agents' orange A_ROW box (255, 140, 0) blended at alpha 150/255."""
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return int(np.count_nonzero((r > 170) & (g > 90) & (g < 160) & (b < 80) & (r - g > 50)))


@pytest.fixture(scope="module")
def renderer() -> RoadRenderer:
    out = RoadRenderer()
    yield out
    out.close()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_renders_road_and_boxes(scenario: str, renderer: RoadRenderer) -> None:
    env = _stepped_env(scenario)
    state, centre, rows = _frame_inputs(env)
    frame = renderer.render(
        env.road,
        centre,
        state["boxes"].corners,
        rows,
        scenario=scenario,
        events=state["violations"],
    )
    width, height = VIEW_SIZES_PX[scenario]
    assert frame.shape == (height, width, 3)
    assert frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 5  # not one colour
    assert np.count_nonzero(np.all(frame == ROAD_GREY, axis=-1)) > 0.05 * width * height
    assert np.count_nonzero(np.all(frame == (255, 255, 255), axis=-1)) > 0  # lane markings
    assert _orange_pixels(frame) > 5, "the agents' A_ROW boxes are not in the frame"


def test_highway_frame_is_unchanged(renderer: RoadRenderer) -> None:
    env = _stepped_env("highway")
    state, centre, rows = _frame_inputs(env)
    corners = state["boxes"].corners
    old = RoadRenderer().render(env.road, centre, corners, rows)  # today's call
    new = renderer.render(env.road, centre, corners, rows, scenario="highway")
    assert old.shape == (SCREEN_SIZE_PX[1], SCREEN_SIZE_PX[0], 3) == (200, 900, 3)
    np.testing.assert_array_equal(old, new)
    assert view_for("highway") == HIGHWAY_VIEW
    assert HIGHWAY_VIEW.px_per_m == 4.0


def test_env_render_still_900_by_200() -> None:
    env = _stepped_env("highway", steps=1)
    frame = env.render()
    assert frame.shape == (200, 900, 3)
    env.close()


@pytest.mark.parametrize("scenario", ["intersection", "roundabout"])
def test_junction_view_is_square_on_the_network_centre(scenario: str) -> None:
    env = _stepped_env(scenario, steps=0)
    view = view_for(scenario, env.road)
    bounds = network_bounds(env.road.network)
    assert view.size_px[0] == view.size_px[1]
    np.testing.assert_allclose(view.centre_m, bounds.mean(axis=0))
    # the whole network fits in the frame
    span_px = (bounds[1] - bounds[0]) * view.px_per_m
    assert np.all(span_px <= np.array(view.size_px))
    # whatever centre the caller passes
    np.testing.assert_allclose(view.centre(np.array([1e3, -1e3])), view.centre_m)


def test_violation_outlines_are_drawn(renderer: RoadRenderer) -> None:
    env = _stepped_env("intersection")
    state, centre, rows = _frame_inputs(env)
    corners = state["boxes"].corners
    plain = renderer.render(env.road, centre, corners, rows, scenario="intersection")
    a, b = (int(v.metrics_id) for v in env.road.vehicles[:2])
    marked = renderer.render(
        env.road, centre, corners, rows, scenario="intersection", events=[(a, b)]
    )
    assert not np.array_equal(plain, marked)
    red = np.all(marked == (230, 20, 20), axis=-1)
    blue = np.all(marked == (30, 90, 255), axis=-1)
    assert red.any() and blue.any()


def test_event_pairs_reads_step_violations() -> None:
    class Step:
        owner_id = np.array([1, 2, 3])
        intruder_id = np.array([4, 5, 6])
        responsible_id = np.array([4, 2, 3])
        kind = np.array(["violation", "violation", "headway_intrusion"])

    assert event_pairs(Step()) == [(4, 1), (2, 5)]
    assert event_pairs(None) == []
    assert event_pairs([(7, 8)]) == [(7, 8)]
