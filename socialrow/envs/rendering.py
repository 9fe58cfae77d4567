"""Off-screen rendering of a highway-env road with every vehicle's A_ROW box.

Uses highway-env's own drawing (``WorldSurface``, ``RoadGraphics``, ``VehicleGraphics``) and
adds the A_ROW polygons on top: agents' boxes in orange, NPCs' in translucent yellow.
"""

from __future__ import annotations

import os

import gymnasium
import numpy as np
from highway_env.road.road import Road

SCREEN_SIZE_PX = (900, 200)
"""Width and height of a frame [px]."""
SCALING_PX_PER_M = 4.0
"""Zoom of a frame [px/m]."""
AGENT_COLOR = (50, 200, 0)
AGENT_BOX_COLOR = (255, 140, 0, 150)
NPC_BOX_COLOR = (255, 220, 0, 70)


class RoadRenderer:
    """Draws frames of a road into an off-screen pygame surface."""

    def __init__(self, size_px: tuple[int, int] = SCREEN_SIZE_PX) -> None:
        import pygame
        from highway_env.road.graphics import WorldSurface

        pygame.init()
        self._pygame = pygame
        self.surface = WorldSurface(size_px, 0, pygame.Surface(size_px))
        self.surface.scaling = SCALING_PX_PER_M
        self.surface.centering_position = [0.5, 0.5]
        self._overlay = pygame.Surface(size_px, pygame.SRCALPHA)

    def render(
        self, road: Road, centre_m: np.ndarray, box_corners: np.ndarray, agent_rows: set[int]
    ) -> np.ndarray:
        """Draw one frame.

        Args:
            road: the highway-env ``Road``.
            centre_m: (2,) world position at the centre of the frame [m].
            box_corners: (N, 4, 2) A_ROW corners of the vehicles, in ``road.vehicles`` order [m].
            agent_rows: rows of ``box_corners`` that belong to agents.

        Returns:
            (H, W, 3) uint8 RGB image.
        """
        from highway_env.road.graphics import RoadGraphics
        from highway_env.vehicle.graphics import VehicleGraphics

        pygame = self._pygame
        surface = self.surface
        surface.move_display_window_to(np.asarray(centre_m, dtype=float))
        RoadGraphics.display(road, surface)
        self._overlay.fill((0, 0, 0, 0))
        for k, corners in enumerate(box_corners):
            if (
                not np.all(np.isfinite(corners))
                or np.ptp(corners[:, 0]) + np.ptp(corners[:, 1]) == 0
            ):
                continue
            color = AGENT_BOX_COLOR if k in agent_rows else NPC_BOX_COLOR
            points = [surface.vec2pix(p) for p in corners]
            pygame.draw.polygon(self._overlay, color, points)
        surface.blit(self._overlay, (0, 0))
        for k, vehicle in enumerate(road.vehicles):
            if k in agent_rows:
                vehicle.color = AGENT_COLOR
            VehicleGraphics.display(vehicle, surface, offscreen=True)
        data = pygame.surfarray.array3d(surface)
        return np.ascontiguousarray(np.moveaxis(data, 0, 1))

    def close(self) -> None:
        """Release the surfaces."""
        self.surface = None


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
