"""Off-screen rendering of a highway-env road with every vehicle's A_ROW box.

Uses highway-env's own drawing (``WorldSurface``, ``RoadGraphics``, ``VehicleGraphics``) and
adds the A_ROW polygons on top: agents' boxes in orange, NPCs' in translucent yellow; the
vehicles of this step's violation events get an outline (the violator red, the victim blue).

The frame is chosen per scenario by :func:`view_for`:

================  ==================================================================
``highway``       900 × 200 px at 4 px/m, centred on the agents (the frame of old)
``merge``         1000 × 220 px, the whole merge zone (motorway, ramp, acceleration lane)
``intersection``  600 × 600 px, centred on the junction
``roundabout``    600 × 600 px, centred on the junction
``town``          1200 × 400 px, the whole network
================  ==================================================================

Outside ``highway`` the zoom fits the bounding box of the network's lane centre lines (plus
:data:`VIEW_MARGIN_M`) into the frame and the frame is centred on that box, whatever centre
the caller passes.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from highway_env.road.road import Road, RoadNetwork

SCREEN_SIZE_PX = (900, 200)
"""Width and height of a highway frame [px]."""
SCALING_PX_PER_M = 4.0
"""Zoom of a highway frame [px/m]."""
AGENT_COLOR = (50, 200, 0)
AGENT_BOX_COLOR = (255, 140, 0, 150)
NPC_BOX_COLOR = (255, 220, 0, 70)
VIOLATOR_COLOR = (230, 20, 20)
"""Outline of the vehicle charged with an active violation this step."""
VICTIM_COLOR = (30, 90, 255)
"""Outline of the vehicle whose A_ROW it entered."""
OUTLINE_PX = 3
"""Width of the violator / victim outlines [px]."""

VIEW_SIZES_PX: dict[str, tuple[int, int]] = {
    "highway": SCREEN_SIZE_PX,
    "merge": (1000, 220),
    "intersection": (600, 600),
    "roundabout": (600, 600),
    "town": (1200, 400),
}
"""Frame size per scenario [px]; an unknown scenario gets a 700 × 700 px network view."""
VIEW_MARGIN_M = 8.0
"""Road kept around the network's bounding box in a network view [m]."""
_SAMPLES_PER_LANE = 24
_CACHE_SIZE = 16


@dataclass(frozen=True)
class View:
    """What a frame shows."""

    size_px: tuple[int, int]
    """Width and height [px]."""
    px_per_m: float
    """Zoom [px/m]."""
    centre_policy: str
    """``"agents"`` (the caller's centre, the agents' mean position) or ``"network"``."""
    centre_m: tuple[float, float] | None = None
    """The fixed centre of a ``"network"`` view [m]; ``None`` for ``"agents"``."""

    def centre(self, agents_centre_m: Any) -> np.ndarray:
        """The world position at the centre of the frame [m]."""
        if self.centre_policy == "network" and self.centre_m is not None:
            return np.asarray(self.centre_m, dtype=float)
        return np.asarray(agents_centre_m, dtype=float)


HIGHWAY_VIEW = View(SCREEN_SIZE_PX, SCALING_PX_PER_M, "agents")
"""The highway frame: 900 × 200 px at 4 px/m on the agents."""

_BOUNDS: dict[int, tuple[RoadNetwork, np.ndarray]] = {}


def network_bounds(network: RoadNetwork) -> np.ndarray:
    """``[[x_min, y_min], [x_max, y_max]]`` of the network's lane centre lines [m]
    (each lane sampled with ``lane.position(s, 0)``; cached per network object)."""
    cached = _BOUNDS.get(id(network))
    if cached is not None and cached[0] is network:
        return cached[1]
    points = [
        lane.position(s, 0.0)
        for lane in lane_list(network)
        for s in np.linspace(0.0, lane.length, _SAMPLES_PER_LANE)
    ]
    bounds = np.array([np.min(points, axis=0), np.max(points, axis=0)], dtype=float)
    if len(_BOUNDS) >= _CACHE_SIZE:  # roads that build a network per reset
        _BOUNDS.clear()
    _BOUNDS[id(network)] = (network, bounds)
    return bounds


def lane_list(network: RoadNetwork) -> list[Any]:
    """Every lane of the network."""
    return [lane for tos in network.graph.values() for lanes in tos.values() for lane in lanes]


def view_for(road_or_scenario: Road | str | None, road: Road | None = None) -> View:
    """The view of a scenario: frame size, zoom and centre (module docstring).

    Args:
        road_or_scenario: a scenario name (``highway``, ``merge``, …), or a ``Road``, whose
            network is then framed whole (a network longer than 2 km is a straight
            motorway: the highway view).
        road: the road of a named scenario other than ``highway`` (its network's bounding box
            sets the zoom and centre); without it the scenario's road is built once.
    """
    if isinstance(road_or_scenario, str):
        name = road_or_scenario
        if name == "highway":
            return HIGHWAY_VIEW
        if road is None:
            road = _default_road(name)
    else:
        name, road = "", road_or_scenario if road_or_scenario is not None else road
        if road is None:
            return HIGHWAY_VIEW
    bounds = network_bounds(road.network)
    extent = bounds[1] - bounds[0]
    if not name and extent.max() > 2000.0:
        return HIGHWAY_VIEW
    size = VIEW_SIZES_PX.get(name, (700, 700))
    span = extent + 2 * VIEW_MARGIN_M
    zoom = float(min(size[0] / span[0], size[1] / span[1]))
    centre = (bounds[0] + bounds[1]) / 2
    return View(size, zoom, "network", (float(centre[0]), float(centre[1])))


def _default_road(name: str) -> Road:
    from socialrow.envs.config import EnvConfig
    from socialrow.envs.scenarios import get_scenario

    return get_scenario(name).make_road(EnvConfig.build(scenario=name), np.random.RandomState(0))


def event_pairs(events: Any) -> list[tuple[int, int]]:
    """``(violator, victim)`` metrics ids of the violations in ``events``.

    ``events`` is a :class:`~socialrow.metrics.violations.StepViolations` (this step's active
    pairs: the ``"violation"`` rows, violator = ``responsible_id``, victim = the other vehicle
    of the pair), an iterable of ``ViolationEvent`` s (violator = ``responsible_id``), or an
    iterable of ``(violator, victim)`` pairs; ``None`` gives none.
    """
    if events is None:
        return []
    if hasattr(events, "responsible_id") and hasattr(events, "owner_id"):
        owner = np.atleast_1d(np.asarray(events.owner_id)).tolist()
        intruder = np.atleast_1d(np.asarray(events.intruder_id)).tolist()
        responsible = np.atleast_1d(np.asarray(events.responsible_id)).tolist()
        kind = np.atleast_1d(np.asarray(events.kind)).tolist()
        return [
            (int(r), int(o if r == i else i))
            for o, i, r, k in zip(owner, intruder, responsible, kind, strict=True)
            if k == "violation"
        ]
    pairs = []
    for event in events:
        if hasattr(event, "responsible_id"):
            if getattr(event, "kind", "violation") != "violation":
                continue
            r, o, i = event.responsible_id, event.owner_id, event.intruder_id
            pairs.append((int(r), int(o if r == i else i)))
        else:
            violator, victim = event
            pairs.append((int(violator), int(victim)))
    return pairs


class RoadRenderer:
    """Draws frames of a road into an off-screen pygame surface."""

    def __init__(self, size_px: tuple[int, int] = SCREEN_SIZE_PX) -> None:
        import pygame

        pygame.init()
        self._pygame = pygame
        self._surfaces: dict[tuple[int, int], tuple[Any, Any]] = {}
        self._size_px = (int(size_px[0]), int(size_px[1]))
        self.surface = self._surface(self._size_px, SCALING_PX_PER_M)[0]
        self._views: dict[tuple[str, int], View] = {}

    def _surface(self, size_px: tuple[int, int], px_per_m: float) -> tuple[Any, Any]:
        """The (world surface, overlay) of a frame size, made on first use."""
        from highway_env.road.graphics import WorldSurface

        pygame = self._pygame
        pair = self._surfaces.get(size_px)
        if pair is None:
            surface = WorldSurface(size_px, 0, pygame.Surface(size_px))
            surface.centering_position = [0.5, 0.5]
            pair = (surface, pygame.Surface(size_px, pygame.SRCALPHA))
            self._surfaces[size_px] = pair
        pair[0].scaling = px_per_m
        return pair

    def view(self, road: Road, scenario: str | None) -> View:
        """The view of ``scenario`` on this road (cached per network)."""
        if scenario is None:
            return View(self._size_px, SCALING_PX_PER_M, "agents")
        key = (scenario, id(road.network))
        view = self._views.get(key)
        if view is None:
            view = view_for(scenario, road)
            if len(self._views) >= _CACHE_SIZE:
                self._views.clear()
            self._views[key] = view
        return view

    def render(
        self,
        road: Road,
        centre_m: np.ndarray,
        box_corners: np.ndarray,
        agent_rows: set[int],
        *,
        scenario: str | None = None,
        events: Any = None,
        view: View | None = None,
    ) -> np.ndarray:
        """Draw one frame.

        Args:
            road: the highway-env ``Road``.
            centre_m: (2,) world position at the centre of the frame [m] (the agents' mean
                position; ignored by the network views).
            box_corners: (N, 4, 2) A_ROW corners of the vehicles, in ``road.vehicles`` order [m].
            agent_rows: rows of ``box_corners`` that belong to agents.
            scenario: the scenario's name: sets the view (:func:`view_for`); ``None`` keeps the
                renderer's own frame size at 4 px/m on ``centre_m``.
            events: this step's violations, outlined (violator red, victim blue): anything
                :func:`event_pairs` reads, with metrics ids (``vehicle.metrics_id``).
            view: an explicit :class:`View` (overrides ``scenario``).

        Returns:
            (H, W, 3) uint8 RGB image.
        """
        from highway_env.road.graphics import RoadGraphics
        from highway_env.vehicle.graphics import VehicleGraphics

        pygame = self._pygame
        if view is None:
            view = self.view(road, scenario)
        surface, overlay = self._surface(
            (int(view.size_px[0]), int(view.size_px[1])), view.px_per_m
        )
        self.surface = surface
        surface.move_display_window_to(view.centre(centre_m))
        RoadGraphics.display(road, surface)
        overlay.fill((0, 0, 0, 0))
        for k, corners in enumerate(box_corners):
            if (
                not np.all(np.isfinite(corners))
                or np.ptp(corners[:, 0]) + np.ptp(corners[:, 1]) == 0
            ):
                continue
            color = AGENT_BOX_COLOR if k in agent_rows else NPC_BOX_COLOR
            points = [surface.vec2pix(p) for p in corners]
            pygame.draw.polygon(overlay, color, points)
        surface.blit(overlay, (0, 0))
        for k, vehicle in enumerate(road.vehicles):
            if k in agent_rows:
                vehicle.color = AGENT_COLOR
            VehicleGraphics.display(vehicle, surface, offscreen=True)
        self._outline(road, surface, event_pairs(events))
        data = pygame.surfarray.array3d(surface)
        return np.ascontiguousarray(np.moveaxis(data, 0, 1))

    def _outline(self, road: Road, surface: Any, pairs: Iterable[tuple[int, int]]) -> None:
        """Outline the violators red and the victims blue (red wins for a vehicle that is
        both)."""
        pairs = list(pairs)
        if not pairs:
            return
        by_id = {getattr(v, "metrics_id", None): v for v in road.vehicles}
        violators = {a for a, _ in pairs}
        victims = {b for _, b in pairs} - violators
        for ids, color in ((victims, VICTIM_COLOR), (violators, VIOLATOR_COLOR)):
            for vid in ids:
                vehicle = by_id.get(vid)
                if vehicle is None:
                    continue
                corners = _footprint(vehicle, grow_m=0.6)
                points = [surface.vec2pix(p) for p in corners]
                self._pygame.draw.polygon(surface, color, points, OUTLINE_PX)

    def close(self) -> None:
        """Release the surfaces."""
        self._surfaces.clear()
        self.surface = None


def _footprint(vehicle: Any, grow_m: float = 0.0) -> np.ndarray:
    """(4, 2) corners of a vehicle's rectangle, grown by ``grow_m`` on every side [m]."""
    half_l = vehicle.LENGTH / 2 + grow_m
    half_w = vehicle.WIDTH / 2 + grow_m
    c, s = np.cos(vehicle.heading), np.sin(vehicle.heading)
    local = np.array([[-half_l, -half_w], [-half_l, half_w], [half_l, half_w], [half_l, -half_w]])
    rotation = np.array([[c, -s], [s, c]])
    return local @ rotation.T + np.asarray(vehicle.position, dtype=float)


def renderer_for(render_mode: str | None, viewer: RoadRenderer | None) -> RoadRenderer | None:
    """The renderer an env's ``render()`` draws with: ``viewer``, or a new off-screen one;
    ``None`` (with gymnasium's warning) when the env was made without ``render_mode``."""
    if render_mode is None:
        gymnasium.logger.warn("render() called without render_mode='rgb_array'")
        return None
    if viewer is None:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        viewer = RoadRenderer()
    return viewer
