"""A plain orthographic stick figure drawn into an RGB array: the fallback renderer
when engine.render (pyrender, EGL) is unavailable. numpy only, ~1 ms a frame."""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera

BACKGROUND_TOP = np.array([24, 26, 36], dtype=np.float32)
BACKGROUND_BOTTOM = np.array([52, 56, 70], dtype=np.float32)
FLOOR = np.array([78, 84, 100], dtype=np.uint8)
BONE_NEAR = np.array([250, 200, 120], dtype=np.float32)
BONE_FAR = np.array([170, 110, 70], dtype=np.float32)


def view_matrix(camera: Camera) -> np.ndarray:
    """(3,3): rows are the screen right, screen up and depth axes in world space."""
    cy, sy = math.cos(camera.yaw), math.sin(camera.yaw)
    cp, sp = math.cos(camera.pitch), math.sin(camera.pitch)
    forward = np.array([-sy * cp, -sp, -cy * cp])  # from the eye into the scene
    right = np.array([cy, 0.0, -sy])
    up = np.cross(right, forward)
    return np.stack([right, up, forward])


class SketchRenderer:
    """Same interface as the render thread expects: render(positions, parents, centre, height, camera)."""

    name = "sketch"

    def __init__(self, width: int, height: int) -> None:
        self.resize(width, height)

    def resize(self, width: int, height: int) -> None:
        self.width, self.height = max(2, int(width)), max(2, int(height))
        t = np.linspace(0.0, 1.0, self.height, dtype=np.float32)[:, None]
        row = BACKGROUND_TOP * (1 - t) + BACKGROUND_BOTTOM * t
        self._background = np.broadcast_to(row[:, None, :], (self.height, self.width, 3)).astype(np.uint8)

    def _project(self, points: np.ndarray, camera: Camera, centre: np.ndarray, scale_len: float):
        view = view_matrix(camera)
        rel = (points - centre) @ view.T
        s = self.height / (1.4 * scale_len) * camera.zoom
        x = self.width / 2 + (rel[:, 0] + camera.pan_x * scale_len) * s
        y = self.height / 2 - (rel[:, 1] + camera.pan_y * scale_len) * s
        return x, y, rel[:, 2]

    def render(self, positions: np.ndarray, parents: np.ndarray, centre: np.ndarray, height: float, camera: Camera,
               floor: float | None = None, metres_per_unit: float | None = None) -> np.ndarray:
        img = self._background.copy()
        scale_len = max(height, 1e-6)
        # floor grid on y = floor level, around the centre
        floor_y = float(positions[:, 1].min()) if floor is None else float(floor)
        step = scale_len / 2
        gx = math.floor(centre[0] / step) * step
        gz = math.floor(centre[2] / step) * step
        lines = []
        ts = np.linspace(-4 * step, 4 * step, 64)
        for k in range(-4, 5):
            lines.append(np.stack([gx + k * step + 0 * ts, floor_y + 0 * ts, gz + ts], 1))
            lines.append(np.stack([gx + ts, floor_y + 0 * ts, gz + k * step + 0 * ts], 1))
        grid = np.concatenate(lines)
        x, y, _ = self._project(grid, camera, centre, scale_len)
        self._plot(img, x, y, FLOOR)
        # bones, far ones first
        px, py, pz = self._project(positions, camera, centre, scale_len)
        bones = [(j, int(p)) for j, p in enumerate(parents) if p >= 0]
        if bones:
            depth = np.array([(pz[a] + pz[b]) / 2 for a, b in bones])
            dmin, dmax = float(depth.min()), float(depth.max())
            for (a, b), d in sorted(zip(bones, depth), key=lambda t: -t[1]):
                n = int(max(abs(px[a] - px[b]), abs(py[a] - py[b])) * 2) + 2
                t = np.linspace(0.0, 1.0, n)
                lx = px[b] + (px[a] - px[b]) * t
                ly = py[b] + (py[a] - py[b]) * t
                f = 0.0 if dmax == dmin else (d - dmin) / (dmax - dmin)
                colour = (BONE_NEAR * (1 - f) + BONE_FAR * f).astype(np.uint8)
                self._plot(img, lx, ly, colour)
                self._plot(img, lx + 0.6, ly, colour)
            self._plot(img, px, py, np.array([255, 240, 210], dtype=np.uint8))
        return img

    def _plot(self, img: np.ndarray, x: np.ndarray, y: np.ndarray, colour: np.ndarray) -> None:
        xi = np.round(x).astype(np.int64)
        yi = np.round(y).astype(np.int64)
        ok = (xi >= 0) & (xi < self.width) & (yi >= 0) & (yi < self.height)
        img[yi[ok], xi[ok]] = colour
