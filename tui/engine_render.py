"""The real renderer (engine.render: pyrender offscreen, EGL) behind the render thread's
small interface. Made and used only on the render thread (EGL: one renderer per process,
one thread). Everything arrives in file units and is scaled to metres here."""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera

HUMAN_HEIGHT_METRES = 1.7
BASE_DISTANCE = 3.6  # metres at zoom 1
LOW_RES_WIDTH = 200  # pixels: a picture narrower than this (half-block) gets the coarse floor grid


class EngineRenderer:
    name = "opengl"

    def __init__(self, width: int, height: int) -> None:
        from engine.render.renderer import Renderer

        self._renderer = Renderer(size=(width, height))
        self.size = (width, height)
        self._skeletons: dict = {}
        from engine.render.spec import Style

        # few pixels: 1 m cells out to 3 m; the default's 0.5 m out to 6 m alias into a moire pattern far off
        self._coarse = Style(grid_spacing=1.0, grid_extent=3.0)
        self._style = Style()

    def resize(self, width: int, height: int) -> None:
        self.size = (width, height)

    def _skeleton(self, parents: np.ndarray):
        from engine.render.spec import Skeleton

        key = parents.tobytes()
        sk = self._skeletons.get(key)
        if sk is None:
            sk = Skeleton(tuple(int(p) for p in parents), len(parents))
            self._skeletons[key] = sk
        return sk

    def render(
        self, positions, parents, centre, height, camera: Camera, floor=None, metres_per_unit=None, highlight=None
    ) -> np.ndarray:
        from engine.render.camera import Camera as EngineCamera
        from engine.render.camera import camera_pan
        from engine.render.renderer import RenderJob

        scale = float(metres_per_unit) if metres_per_unit else HUMAN_HEIGHT_METRES / max(float(height), 1e-9)
        points = np.asarray(positions, float) * scale
        target = np.asarray(centre, float) * scale
        cam = EngineCamera(
            yaw=math.degrees(camera.yaw),
            pitch=math.degrees(camera.pitch),
            distance=BASE_DISTANCE / camera.zoom,
            target=tuple(target),
            track=False,
        )
        if camera.pan_x or camera.pan_y:
            cam = camera_pan(cam, camera.pan_x, camera.pan_y)
        ground = float(points[:, 1].min()) if floor is None else float(floor) * scale
        style = self._coarse if self.size[0] < LOW_RES_WIDTH else self._style
        job = RenderJob(
            self._skeleton(np.asarray(parents)), points, cam, self.size, style, floor=ground, highlight=highlight
        )
        return self._renderer.render(job)

    def close(self) -> None:
        self._renderer.close()


def make(width: int, height: int) -> EngineRenderer:
    return EngineRenderer(width, height)
