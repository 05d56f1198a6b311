"""Steering screen (issue 9): drive the avatar live with the keyboard, or lay a path.

Steer mode: left/right turn the desired heading, up/down walk faster/slower, space
stops. Path mode (m): the arrow keys move a cursor on the top-down map, Enter (or a
mouse click on the map) drops a point, Backspace takes the last one back, f walks
the path, c clears it. The engine's SteeringController plays one database frame per
1/30 s of the injected clock; a goal change makes it decide at once, so the avatar
answers within a few frames. The map shows the desired heading (yellow) and the
actual one (cyan), the trail walked and the path.
"""

from __future__ import annotations

import math

import numpy as np
from rich.text import Text
from textual import events
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.screen import Screen
from textual.strip import Strip
from textual.widget import Widget
from textual.widgets import Footer, Header, Static

from avatar.text import printable

from ..camera import Camera
from ..messages import DatabaseReady
from ..render_thread import RenderRequest
from ..widgets.halfblock import strips_from_image
from ..widgets.viewport import Viewport

TICK = 1 / 30
TURN_STEP = math.radians(30.0)
SPEED_STEP = 0.3
CURSOR_STEP = 0.5  # m
MAX_FRAMES_PER_TICK = 8
TRAIL = 600

BACK = np.array([26, 30, 40], dtype=np.uint8)
GRID = np.array([40, 46, 60], dtype=np.uint8)
TRAIL_C = np.array([110, 120, 140], dtype=np.uint8)
PATH_C = np.array([120, 220, 140], dtype=np.uint8)
POINT_C = np.array([200, 255, 200], dtype=np.uint8)
CURSOR_C = np.array([255, 255, 255], dtype=np.uint8)
DESIRED_C = np.array([255, 210, 80], dtype=np.uint8)
ACTUAL_C = np.array([90, 210, 255], dtype=np.uint8)
AVATAR_C = np.array([255, 120, 120], dtype=np.uint8)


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
        return np.array([self.centre[0] - (px - self.width / 2) / self.scale, self.centre[1] - (py - self.height / 2) / self.scale])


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


def draw_steering_map(width: int, height: int, centre, span: float, *, trail=None, path=None, cursor=None,
                      position=None, heading=None, desired=None, arrow: float = 1.5) -> tuple[np.ndarray, MapView]:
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
    if cursor is not None:
        x, y = view.to_pixels(cursor)
        for d in range(-2, 3):
            for xx, yy in ((x + d, y), (x, y + d)):
                ok = (xx >= 0) & (xx < width) & (yy >= 0) & (yy < height)
                img[yy[ok], xx[ok]] = CURSOR_C
    return img, view


class SteeringMap(Widget):
    """The top-down map. Clicks post `SteeringMap.Clicked` with the ground point."""

    DEFAULT_CSS = """
    SteeringMap { width: 1fr; height: 1fr; min-height: 8; }
    """

    class Clicked(Message):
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
        return self._strips[y] if y < len(self._strips) else Strip.blank(self.size.width)

    def on_click(self, event: events.Click) -> None:
        if self.view is None:
            self._strips = self._draw()
        # one cell is one pixel wide and two pixels tall
        self.post_message(self.Clicked(self.view.to_world(event.x + 0.5, 2 * event.y + 1.0)))


class SteeringScreen(Screen):
    DEFAULT_CSS = """
    #steer-side { width: 46; padding: 0 1; border-left: solid $panel; }
    #steer-side SteeringMap { height: 1fr; }
    #steer-side #steer-state { height: auto; }
    """
    BINDINGS = [
        Binding("left", "left", "Turn left"),
        Binding("right", "right", "Turn right"),
        Binding("up", "up", "Faster"),
        Binding("down", "down", "Slower"),
        Binding("space", "stop", "Stop"),
        Binding("m", "path_mode", "Path mode"),  # (p stays the Player key)
        Binding("enter", "drop_point", "Drop point", show=False),
        Binding("backspace", "undo_point", "Undo point", show=False),
        Binding("f", "follow", "Walk the path"),
        Binding("c", "clear_path", "Clear path", show=False),
        Binding("r", "reset", "Reset", show=False),
        Binding("plus,equals_sign", "zoom(0.8)", "Map zoom in", show=False),
        Binding("minus", "zoom(1.25)", "Map zoom out", show=False),
        Binding("escape", "leave_path_mode", "Steer mode", show=False),
    ]

    def __init__(self, view_args: dict, **kwargs) -> None:
        super().__init__(**kwargs)
        self.render_thread = view_args["render"]
        self.clock = view_args["clock"]
        self.graphics = view_args.get("graphics", "halfblock")
        self.controller = None
        self.matching = None
        self.source = None  # the session database the controller was made from
        self.note = ""
        self.path_mode = False
        self.path_points: list[np.ndarray] = []
        self.cursor = np.zeros(2)
        self.following = None  # engine.paths.Path being walked
        self.trail: list[np.ndarray] = []
        self.frames_played = 0
        self._t0: float | None = None
        self._serial = 0
        self._height = 1.0
        self._pending_answer: tuple[int, float, float] | None = None  # (frame, heading then, goal)
        self.answer_seconds: float | None = None
        self.camera = Camera()
        self._building = False
        self._failed = None

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            yield Viewport(self.graphics, id="steer-view")
            with Vertical(id="steer-side"):
                yield SteeringMap(id="steer-map")
                yield Static(id="steer-state", markup=False)
        yield Footer()

    def on_mount(self) -> None:
        self.sub_title = "Steering"
        self.set_interval(TICK, self.tick)
        self.show_state()
        self.ensure_controller()

    # ---- the controller --------------------------------------------------------------
    @property
    def database(self):
        session = getattr(self.app, "session", None)
        return None if session is None else session.database

    def ensure_controller(self) -> None:
        db = self.database
        if db is None or self._building or db is self._failed or (self.controller is not None and db is self.source):
            return
        self._building = True
        self.note = "preparing the database for steering…"
        self.show_state()
        self.run_worker(lambda: self._prepare(db), thread=True, exclusive=True, group="steer-prepare")

    def _prepare(self, db) -> None:
        try:
            from engine.matching import matching_database_for

            matching = matching_database_for(db)
        except Exception as exc:
            self.app.call_from_thread(self._prepared, db, None, printable(f"{type(exc).__name__}: {exc}"))
            return
        self.app.call_from_thread(self._prepared, db, matching, "")

    def _prepared(self, db, matching, error: str) -> None:
        self._building = False
        if matching is None:
            self._failed = db  # not again until the session opens another database
            self.note = f"cannot steer with this database: {error}"
            self.show_state()
            return
        self.source, self.matching = db, matching
        self.start_controller()

    def start_controller(self) -> None:
        from engine.controller import SteeringController

        m = self.matching
        self.controller = SteeringController(m, seed=1)
        self.trail = []
        self.frames_played = 0
        self._t0 = self.clock()
        self.following = None
        self.note = f"{m.num_frames} frames ({len(m.range_starts)} clips with mirrors)"
        self._height = 1.8 / max(m.unit, 1e-9)
        self.show_state()

    def on_database_ready(self, message: DatabaseReady) -> None:
        self.ensure_controller()

    # ---- time ---------------------------------------------------------------------------
    def tick(self) -> None:
        db = self.database
        if self.controller is None or (db is not None and db is not self.source and db is not self._failed):
            self.ensure_controller()  # no controller yet, or the session opened another database
            if self.controller is None:
                return
        now = self.clock()
        due = int((now - self._t0) * self.matching.fps) - self.frames_played
        if due <= 0:
            return
        if due > MAX_FRAMES_PER_TICK:  # we fell behind (a slow terminal): drop the backlog
            self.frames_played += due - MAX_FRAMES_PER_TICK
            due = MAX_FRAMES_PER_TICK
        pose = None
        for _ in range(due):
            pose = self.controller.step()
            self.frames_played += 1
            self.trail.append(self.controller.position.copy())
            self._check_answer()
        if len(self.trail) > TRAIL:
            del self.trail[: len(self.trail) - TRAIL]
        if self.following is not None and self.controller.path_done:
            self.following = None
            self.note = "path walked"
        self.show_pose(*pose)
        self.show_map()
        self.show_state()

    def _check_answer(self) -> None:
        """How long after a key the actual heading had turned 5 degrees towards the goal."""
        if self._pending_answer is None:
            return
        f0, h0, goal = self._pending_answer
        moved = abs(_wrap(self.controller.heading - h0))
        towards = abs(_wrap(goal - self.controller.heading)) < abs(_wrap(goal - h0))
        if (moved >= math.radians(5.0) and towards) or abs(_wrap(goal - self.controller.heading)) < math.radians(5.0):
            self.answer_seconds = (self.frames_played - f0) / self.matching.fps
            self._pending_answer = None

    def show_pose(self, rotations, root) -> None:
        from engine import kinematics

        m = self.matching
        t = m.template
        _, pos = kinematics.forward_kinematics(rotations[None], root[None], t.offsets, t.parents)
        pos = pos[0]
        viewport = self.query_one(Viewport)
        w, h = viewport.pixel_size()
        centre = np.array([pos[0, 0], 0.5 * self._height, pos[0, 2]])
        self._serial += 1
        self.render_thread.submit(viewport, RenderRequest(pos, t.parents, centre, self._height, self.camera, w, h, self._serial,
                                                             metres_per_unit=m.unit))

    def show_map(self) -> None:
        c = self.controller
        if c is None:
            return
        path = np.array(self.path_points) if self.path_points else None
        if self.following is not None and not self.path_points:
            path = self.following.points
        centre = self.cursor if self.path_mode else c.position
        self.query_one(SteeringMap).set_scene(
            centre, trail=np.array(self.trail) if self.trail else None, path=path,
            cursor=self.cursor if self.path_mode else None, position=c.position, heading=c.heading,
            desired=c.desired_heading,
        )

    def show_state(self) -> None:
        t = Text()
        c = self.controller
        mode = "path mode: lay points" if self.path_mode else ("walking the path" if self.following is not None else "steer mode")
        t.append(mode + "\n", style="bold")
        if c is None:
            t.append("no database yet (the Databases screen builds or loads one)\n", style="yellow")
        else:
            t.append("desired ", style="dim")
            t.append(f"{math.degrees(c.desired_heading):6.0f}°", style="bold yellow")
            t.append("  actual ", style="dim")
            t.append(f"{math.degrees(c.heading):6.0f}°\n", style="bold cyan")
            speed = 0.0
            if len(self.trail) > 10:
                speed = float(np.linalg.norm(self.trail[-1] - self.trail[-11]) * self.matching.fps / 10)
            t.append(f"speed {c.desired_speed:.1f} m/s asked, {speed:.1f} m/s now\n")
            if self.answer_seconds is not None:
                t.append(f"answered the last key in {self.answer_seconds:.2f} s\n")
            clip = self.matching.clip_names[self.matching.clip_of[c.frame]]
            t.append(printable(f"{clip} frame {c.frame - self.matching.range_starts[self.matching.clip_of[c.frame]]}") + "\n", style="dim")
            if self.following is not None and c.path_progress is not None:
                t.append(f"path {c.path_progress:.1f} / {self.following.length:.1f} m\n")
            if self.path_mode:
                t.append(f"{len(self.path_points)} points, cursor {self.cursor[0]:+.1f}, {self.cursor[1]:+.1f} m\n")
        if self.note:
            t.append(printable(self.note) + "\n", style="dim")
        if self.path_mode:
            t.append("arrows move · Enter/click drop · Backspace undo · f walk · c clear · Esc steer", style="dim")
        else:
            t.append("←/→ turn · ↑/↓ faster/slower · space stop · m path mode", style="dim")
        self.query_one("#steer-state", Static).update(t)

    # ---- steer mode ---------------------------------------------------------------------
    def _steer(self, heading: float | None = None, speed: float | None = None) -> None:
        c = self.controller
        if c is None:
            return
        if heading is not None:
            self._pending_answer = (self.frames_played, c.heading, float(_wrap(heading)))
        self.following = None
        c.steer(heading=heading, speed=speed)
        self.show_state()

    def action_left(self) -> None:
        if self.path_mode:
            self._move_cursor(CURSOR_STEP, 0.0)  # +X is left, as the map shows it
        elif self.controller is not None:
            self._steer(heading=self.controller.desired_heading + TURN_STEP)

    def action_right(self) -> None:
        if self.path_mode:
            self._move_cursor(-CURSOR_STEP, 0.0)
        elif self.controller is not None:
            self._steer(heading=self.controller.desired_heading - TURN_STEP)

    def action_up(self) -> None:
        if self.path_mode:
            self._move_cursor(0.0, CURSOR_STEP)
        elif self.controller is not None:
            self._steer(speed=self.controller.desired_speed + SPEED_STEP)

    def action_down(self) -> None:
        if self.path_mode:
            self._move_cursor(0.0, -CURSOR_STEP)
        elif self.controller is not None:
            self._steer(speed=max(0.0, self.controller.desired_speed - SPEED_STEP))

    def action_stop(self) -> None:
        self._steer(speed=0.0)

    def action_reset(self) -> None:
        if self.matching is not None:
            self.start_controller()

    def action_zoom(self, factor: float) -> None:
        m = self.query_one(SteeringMap)
        m.span = float(np.clip(m.span * factor, 3.0, 60.0))
        self.show_map()

    # ---- path mode ----------------------------------------------------------------------
    def action_path_mode(self) -> None:
        self.path_mode = not self.path_mode
        if self.path_mode and self.controller is not None:
            self.cursor = self.controller.position + 2.0 * heading_vector(self.controller.heading)
            if not self.path_points:
                self.path_points = [self.controller.position.copy()]
        self.show_map()
        self.show_state()

    def action_leave_path_mode(self) -> None:
        if self.path_mode:
            self.action_path_mode()

    def _move_cursor(self, dx: float, dz: float) -> None:
        self.cursor = self.cursor + np.array([dx, dz])
        self.show_map()
        self.show_state()

    def add_point(self, p) -> None:
        p = np.asarray(p, float)
        if self.path_points and np.linalg.norm(self.path_points[-1] - p) < 0.05:
            return
        self.path_points.append(p)
        self.show_map()
        self.show_state()

    def action_drop_point(self) -> None:
        if self.path_mode:
            self.add_point(self.cursor.copy())

    def action_undo_point(self) -> None:
        if self.path_points:
            self.path_points.pop()
            self.show_map()
            self.show_state()

    def action_clear_path(self) -> None:
        self.path_points = []
        self.show_map()
        self.show_state()

    def on_steering_map_clicked(self, message: SteeringMap.Clicked) -> None:
        if not self.path_mode:
            self.action_path_mode()
        self.cursor = message.point
        self.add_point(message.point)

    def action_follow(self) -> None:
        c = self.controller
        if c is None:
            return
        pts = [np.asarray(p, float) for p in self.path_points]
        if pts and np.linalg.norm(pts[0] - c.position) > 0.3:
            pts.insert(0, c.position.copy())
        if len(pts) < 2:
            self.note = "lay at least one point first (m, then Enter or a click)"
            self.show_state()
            return
        from engine.paths import path_from_points

        path = path_from_points(pts)
        if c.desired_speed < 0.3:
            c.steer(speed=1.2)
        c.follow(path)
        self.following = path
        self.path_points = []
        self.path_mode = False
        self.note = f"walking {path.length:.1f} m"
        self.show_map()
        self.show_state()


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
