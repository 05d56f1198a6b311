"""The steering screen's top-down map (tui/screens/steering.py): the ground seen from
above with a 1 m grid, the trail walked, the path being laid or walked, the cursor, and
two arrows from the avatar, the desired heading (yellow) and the actual one (cyan); with a
scene, its obstacles (brown, the ground the body's radius keeps clear of around them darker)
and its goal (magenta).

`draw_steering_map` makes the image (numpy, testable without a terminal); `SteeringMap`
shows it in half-block cells and turns mouse clicks into ground points.
"""

from __future__ import annotations

import math

import numpy as np
from textual import events
from textual.message import Message
from textual.strip import Strip
from textual.widget import Widget

from .halfblock import strips_from_image

BACK = np.array([26, 30, 40], dtype=np.uint8)
GRID = np.array([40, 46, 60], dtype=np.uint8)
TRAIL_C = np.array([110, 120, 140], dtype=np.uint8)
PATH_C = np.array([120, 220, 140], dtype=np.uint8)
POINT_C = np.array([200, 255, 200], dtype=np.uint8)
CURSOR_C = np.array([255, 255, 255], dtype=np.uint8)
DESIRED_C = np.array([255, 210, 80], dtype=np.uint8)
ACTUAL_C = np.array([90, 210, 255], dtype=np.uint8)
AVATAR_C = np.array([255, 120, 120], dtype=np.uint8)
OBSTACLE_C = np.array([150, 95, 60], dtype=np.uint8)  # a scene's obstacles (engine.control.scene)
HALO_C = np.array([62, 52, 52], dtype=np.uint8)  # the ground within the body's radius of one
GOAL_C = np.array([255, 80, 200], dtype=np.uint8)


def heading_vector(h: float) -> np.ndarray:
    return np.array([math.sin(h), math.cos(h)])


class MapView:
    """World (x, z) <-> map pixels: +Z up, +X (the avatar's left at heading 0) to the
    left, as seen from above looking down with forward up the screen."""

    def __init__(self, centre, span: float, width: int, height: int) -> None:
        self.centre = np.asarray(centre, float)
        self.width, self.height = width, height
        self.scale = min(width, height) / max(span, 1e-6)  # pixels per metre

    def to_pixels(self, p) -> tuple[np.ndarray, np.ndarray]:
        p = np.asarray(p, float).reshape(-1, 2)
        x = self.width / 2 - (p[:, 0] - self.centre[0]) * self.scale
        y = self.height / 2 - (p[:, 1] - self.centre[1]) * self.scale
        return np.round(x).astype(int), np.round(y).astype(int)

    def to_world(self, px: float, py: float) -> np.ndarray:
        return np.array(
            [self.centre[0] - (px - self.width / 2) / self.scale, self.centre[1] - (py - self.height / 2) / self.scale]
        )


def draw_polyline(img, view: MapView, pts, colour, samples_per_m: float = 8.0) -> None:
    pts = np.asarray(pts, float).reshape(-1, 2)
    if len(pts) == 0:
        return
    if len(pts) > 1:
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        n = np.maximum(2, np.ceil(seg * max(samples_per_m, view.scale * 1.5)).astype(int))
        dense = [pts[i] + (pts[i + 1] - pts[i]) * np.linspace(0, 1, n[i])[:, None] for i in range(len(pts) - 1)]
        pts = np.concatenate(dense)
    x, y = view.to_pixels(pts)
    ok = (x >= 0) & (x < view.width) & (y >= 0) & (y < view.height)
    img[y[ok], x[ok]] = colour


def draw_dot(img, view: MapView, p, colour, r: int = 1) -> None:
    x, y = view.to_pixels(p)
    for dx in range(-r, r + 1):
        for dy in range(-r, r + 1):
            xx, yy = x + dx, y + dy
            ok = (xx >= 0) & (xx < view.width) & (yy >= 0) & (yy < view.height)
            img[yy[ok], xx[ok]] = colour


def draw_steering_map(
    width: int,
    height: int,
    centre,
    span: float,
    *,
    trail=None,
    path=None,
    cursor=None,
    position=None,
    heading=None,
    desired=None,
    arrow: float = 1.5,
    scene=None,
    radius: float = 0.3,
) -> tuple[np.ndarray, MapView]:
    """(height, width, 3) image of the ground seen from above, and its MapView."""
    view = MapView(centre, span, width, height)
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = BACK
    # a grid of 1 m, or coarser when the map is zoomed out
    lo = view.to_world(width, height)
    hi = view.to_world(0, 0)
    g = 1.0 if view.scale >= 4.0 else 2.0 if view.scale >= 2.0 else 5.0
    for gx in np.arange(math.floor(min(lo[0], hi[0]) / g) * g, max(lo[0], hi[0]) + g, g):
        x, _ = view.to_pixels([[gx, 0.0]])
        if 0 <= x[0] < width:
            img[:, x[0]] = GRID
    for gz in np.arange(math.floor(min(lo[1], hi[1]) / g) * g, max(lo[1], hi[1]) + g, g):
        _, y = view.to_pixels([[0.0, gz]])
        if 0 <= y[0] < height:
            img[y[0], :] = GRID
    if scene is not None:
        draw_scene(img, view, scene, radius)
    if trail is not None and len(trail) > 1:
        draw_polyline(img, view, trail, TRAIL_C)
    if path is not None and len(path):
        draw_polyline(img, view, path, PATH_C)
        for p in path:
            draw_dot(img, view, p, POINT_C, 0)
    if position is not None:
        if desired is not None:
            draw_polyline(img, view, [position, np.asarray(position) + arrow * heading_vector(desired)], DESIRED_C)
        if heading is not None:
            draw_polyline(img, view, [position, np.asarray(position) + arrow * 0.8 * heading_vector(heading)], ACTUAL_C)
        draw_dot(img, view, position, AVATAR_C, 1)
    if scene is not None and scene.goal is not None:
        draw_dot(img, view, scene.goal, GOAL_C, 2)
    if cursor is not None:
        x, y = view.to_pixels(cursor)
        for d in range(-2, 3):
            for xx, yy in ((x + d, y), (x, y + d)):
                ok = (xx >= 0) & (xx < width) & (yy >= 0) & (yy < height)
                img[yy[ok], xx[ok]] = CURSOR_C
    return img, view


def draw_scene(img, view: MapView, scene, radius: float) -> None:
    """A scene's obstacles (engine.control.scene.Scene): each pixel whose centre is inside one,
    and the halo within `radius` of one."""
    if not scene.obstacles:
        return
    from engine.control.scene import clearance

    h, w = img.shape[:2]
    py, px = np.mgrid[0:h, 0:w]
    world = view.to_world(px.ravel() + 0.5, py.ravel() + 0.5)
    d = clearance(scene, world.T)[0].reshape(h, w)
    img[(d > 0) & (d < radius)] = HALO_C
    img[d <= 0] = OBSTACLE_C


class SteeringMap(Widget):
    """The top-down map. Clicks post `SteeringMap.Clicked` with the ground point."""

    DEFAULT_CSS = """
    SteeringMap { width: 1fr; height: 1fr; min-height: 8; }
    """

    class Clicked(Message):
        def __init__(self, point: np.ndarray) -> None:
            super().__init__()
            self.point = point

    class AltClicked(Message):
        """A right click (scene mode: the goal there)."""

        def __init__(self, point: np.ndarray) -> None:
            super().__init__()
            self.point = point

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.scene: dict = {}
        self.span = 8.0
        self.centre = np.zeros(2)
        self.view: MapView | None = None
        self._strips: list[Strip] | None = None

    def set_scene(self, centre, **scene) -> None:
        self.centre = np.asarray(centre, float)
        self.scene = scene
        self._strips = None
        self.refresh()

    def _draw(self) -> list[Strip]:
        w, h = max(2, self.size.width), max(1, self.size.height)
        img, self.view = draw_steering_map(w, 2 * h, self.centre, self.span, arrow=0.22 * self.span, **self.scene)
        return strips_from_image(img)

    def render_line(self, y: int) -> Strip:
        if self._strips is None or len(self._strips) != self.size.height:
            self._strips = self._draw()
        return self._strips[y] if y < len(self._strips) else Strip.blank(self.size.width, self.rich_style)

    def on_click(self, event: events.Click) -> None:
        if self.view is None:
            self._strips = self._draw()
        assert self.view is not None  # _draw sets it
        # one cell is one pixel wide and two pixels tall
        point = self.view.to_world(event.x + 0.5, 2 * event.y + 1.0)
        self.post_message(self.AltClicked(point) if event.button == 3 else self.Clicked(point))


__all__ = [
    "BACK",
    "GRID",
    "TRAIL_C",
    "PATH_C",
    "POINT_C",
    "CURSOR_C",
    "DESIRED_C",
    "ACTUAL_C",
    "AVATAR_C",
    "OBSTACLE_C",
    "HALO_C",
    "GOAL_C",
    "heading_vector",
    "MapView",
    "draw_polyline",
    "draw_dot",
    "draw_steering_map",
    "draw_scene",
    "SteeringMap",
]
