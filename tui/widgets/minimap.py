"""A small top-down map of a root path (x, z): where a choice would take the avatar."""

from __future__ import annotations

import numpy as np
from textual.strip import Strip
from textual.widget import Widget

from .halfblock import strips_from_image

BACK = np.array([30, 33, 44], dtype=np.uint8)
PAST = np.array([110, 120, 140], dtype=np.uint8)
PATH = np.array([120, 220, 140], dtype=np.uint8)
START = np.array([255, 210, 100], dtype=np.uint8)


def draw_root_path(path: np.ndarray | None, width: int, height: int, past: np.ndarray | None = None) -> np.ndarray:
    """(N, 2) top-down points (right, forward) -> (height, width, 3) image; the path starts
    in the middle, forward is up; `past` (M, 2) is drawn dimmer."""
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = BACK
    if path is None or len(path) == 0:
        return img
    pts = [np.asarray(path, float)]
    if past is not None and len(past):
        pts.append(np.asarray(past, float))
    everything = np.concatenate(pts)
    origin = np.asarray(path[0], float)
    extent = max(float(np.abs(everything - origin).max()), 1e-6)
    scale = (min(width, height) / 2 - 1) / extent

    def plot(p, colour):
        p = np.asarray(p, float)
        # dense samples between points so the path is continuous
        if len(p) > 1:
            t = np.linspace(0, len(p) - 1, 4 * len(p))
            i = np.minimum(t.astype(int), len(p) - 2)
            f = (t - i)[:, None]
            p = p[i] * (1 - f) + p[i + 1] * f
        x = np.round(width / 2 + (p[:, 0] - origin[0]) * scale).astype(int)
        y = np.round(height / 2 - (p[:, 1] - origin[1]) * scale).astype(int)
        ok = (x >= 0) & (x < width) & (y >= 0) & (y < height)
        img[y[ok], x[ok]] = colour

    if past is not None and len(past):
        plot(past, PAST)
    plot(path, PATH)
    plot(path[:1], START)
    return img


class RootMiniMap(Widget):
    DEFAULT_CSS = """
    RootMiniMap { width: 16; height: 6; }
    """

    def __init__(self, path: np.ndarray | None = None, past: np.ndarray | None = None, **kwargs) -> None:
        super().__init__(**kwargs)
        self.path, self.past = path, past
        self._strips: list[Strip] | None = None

    def set_path(self, path: np.ndarray | None, past: np.ndarray | None = None) -> None:
        self.path, self.past = path, past
        self._strips = None
        self.refresh()

    def render_line(self, y: int) -> Strip:
        w, h = self.size.width, self.size.height
        if self._strips is None or len(self._strips) != h:
            self._strips = strips_from_image(draw_root_path(self.path, max(1, w), 2 * max(1, h), self.past))
        return self._strips[y] if y < len(self._strips) else Strip.blank(w, self.rich_style)
