"""Steering screen (issue 9): drive the avatar live with the keyboard, or lay a path.

Steer mode: left/right turn the desired heading, up/down walk faster/slower, space
stops. Path mode (m): the arrow keys move a cursor on the top-down map, Enter (or a
mouse click on the map) drops a point, Backspace takes the last one back, f walks
the path, c clears it. The engine's SteeringController plays one database frame per
1/30 s of the injected clock; a goal change makes it decide at once, so the avatar
answers within a few frames. The map shows the desired heading (yellow) and the
actual one (cyan), the trail walked and the path. Scene mode (o): obstacles and a goal the
avatar walks to around them (tui/screens/steering_scene.py).

The map is tui/widgets/steering_map.py (its names stay importable from here); path
mode's actions are the `PathLaying` mixin in tui/screens/steering_path.py.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import Header, Static

from engine.text import printable

from ..camera import Camera
from ..messages import DatabaseReady
from ..render_thread import RenderRequest
from ..widgets import action_keys
from ..widgets.action_keys import action_keys_text
from ..widgets.footer import KeysFooter
from ..widgets.steering_map import (  # noqa: F401  (the map's names stay importable from here)
    ACTUAL_C,
    AVATAR_C,
    BACK,
    CURSOR_C,
    DESIRED_C,
    GRID,
    PATH_C,
    POINT_C,
    TRAIL_C,
    MapView,
    SteeringMap,
    draw_dot,
    draw_polyline,
    draw_steering_map,
    heading_vector,
)
from ..widgets.viewport import Viewport
from .steering_path import PathLaying
from .steering_scene import SceneEditing

if TYPE_CHECKING:
    from engine.control.controller import SteeringController
    from engine.control.matching import MatchingDatabase
    from engine.control.paths import Path

TICK = 1 / 30
TURN_STEP = math.radians(30.0)
SPEED_STEP = 0.3
CURSOR_STEP = 0.5  # m
MAX_FRAMES_PER_TICK = 8
TRAIL = 600


ACTION_SECONDS = 1.5  # how long an action asked for plays before steering takes any frames again


class SteeringScreen(SceneEditing, PathLaying, Screen):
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
        # path mode: the same arrows move the map cursor (check_action shows one set or the other)
        Binding("up", "move_cursor(0, 1)", "Move cursor", key_display="↑↓←→"),
        Binding("down", "move_cursor(0, -1)", "Move cursor", show=False),
        Binding("left", "move_cursor(1, 0)", "Move cursor", show=False),  # +X is left, as the map shows it
        Binding("right", "move_cursor(-1, 0)", "Move cursor", show=False),
        Binding("m", "path_mode", "Path mode"),  # (p stays the Player key)
        Binding("enter", "drop_point", "Drop point"),
        Binding("backspace", "undo_point", "Undo point"),
        Binding("f", "follow", "Walk the path"),
        Binding("c", "clear_path", "Clear path", show=False),
        Binding("r", "reset", "Reset", show=False),
        Binding("plus,equals_sign", "zoom(0.8)", "Map zoom in", show=False),
        Binding("minus", "zoom(1.25)", "Map zoom out", show=False),
        Binding("escape", "leave_path_mode", "Steer mode"),
        Binding("m", "leave_path_mode", "Steer mode", show=False),
        # scene mode (tui/screens/steering_scene.py)
        Binding("o", "scene_mode", "Obstacles", show=False),
        Binding("t", "shape", "Circle/box", show=False),
        Binding("left_square_bracket", "size(-1)", "Smaller", show=False),
        Binding("right_square_bracket", "size(1)", "Larger", show=False),
        Binding("x,delete", "remove", "Remove obstacle", show=False),
        Binding("w", "walk_to_cursor", "Walk to the cursor", show=False),
        Binding("ctrl+s", "save_scene", "Save scene", show=False),
        Binding("ctrl+o", "load_scene", "Load scene", show=False),
        *action_keys.BINDINGS,
    ]
    STEER_ACTIONS = frozenset({"left", "right", "up", "down", "path_mode"})  # shown in steer mode only
    PATH_ACTIONS = frozenset({"move_cursor", "drop_point", "undo_point", "leave_path_mode"})  # in path mode only

    def __init__(self, view_args: dict, **kwargs) -> None:
        super().__init__(**kwargs)
        self.render_thread = view_args["render"]
        self.clock = view_args["clock"]
        self.graphics = view_args.get("graphics", "halfblock")
        self.controller: SteeringController | None = None
        self.matching: MatchingDatabase | None = None
        self.source = None  # the session database the controller was made from
        self.note = ""
        self.path_mode = False
        self._bindings_mode = (False, False)  # the mode the footer shows: (path mode, scene mode)
        self.path_points: list[np.ndarray] = []
        self.cursor = np.zeros(2)
        self.following: Path | None = None  # engine.control.paths.Path being walked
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
        self.asked: tuple[str, np.ndarray, int] | None = None  # (label, frames, frames played of it): a request

    def compose(self) -> ComposeResult:
        yield Header()
        with Horizontal():
            yield Viewport(self.graphics, id="steer-view")
            with Vertical(id="steer-side"):
                yield SteeringMap(id="steer-map")
                yield Static(id="steer-state", markup=False)
        yield KeysFooter()

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """The footer offers what the keys do in the mode the screen is in (False: not shown, and
        the key goes to the other mode's binding)."""
        cursor = self.path_mode or self.scene_mode  # the arrows move the map's cursor
        if action in self.STEER_ACTIONS:
            return not cursor
        if action in self.PATH_ACTIONS:
            return cursor
        return True

    def action_move_cursor(self, dx: float, dz: float) -> None:
        self._move_cursor(dx * CURSOR_STEP, dz * CURSOR_STEP)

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
            from engine.control.matching import matching_database_for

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
        from engine.control.controller import SteeringController

        m = self.matching
        assert m is not None  # ensure_controller found it
        self.controller = SteeringController(m, seed=1)
        self.trail = []
        self.frames_played = 0
        self._t0 = self.clock()
        self.following = None
        self.navigator = None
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
        assert self.matching is not None and self._t0 is not None  # set with the controller
        now = self.clock()
        due = int((now - self._t0) * self.matching.fps) - self.frames_played
        if due <= 0:
            return
        if due > MAX_FRAMES_PER_TICK:  # we fell behind (a slow terminal): drop the backlog
            self.frames_played += due - MAX_FRAMES_PER_TICK
            due = MAX_FRAMES_PER_TICK
        pose = None
        for _ in range(due):
            if self.navigator is not None:
                self.navigator.update()
            pose = self.controller.step()
            self.frames_played += 1
            self.trail.append(self.controller.position.copy())
            self._check_answer()
            self._check_action()
        if len(self.trail) > TRAIL:
            del self.trail[: len(self.trail) - TRAIL]
        if self.following is not None and self.controller.path_done:
            self.following = None
            self.note = self.walk_done_note()
            self.stop_walk()
        assert pose is not None  # due > 0 frames were played
        self.show_pose(*pose)
        self.show_map()
        self.show_state()

    # ---- action requests (the database's labels, F2-F9) --------------------------------
    def action_labels(self) -> tuple[str, ...]:
        from .. import graph

        return graph.label_names(self.source)[:8] if self.source is not None else ()

    def action_request(self, index: int) -> None:
        """Ask for a label: the controller searches only its frames (still steered) until it
        plays them, then steers as before when the labelled run ends."""
        from engine.control.runs import matching_db_frames

        names = self.action_labels()
        c, db = self.controller, self.source
        if c is None or db is None or self.matching is None or index >= len(names):
            return
        mask = db.label_mask(names[index])[matching_db_frames(db, self.matching)]
        if not (mask & self.matching.searchable).any():
            self.note = f"{names[index]}: no frame of it can be steered to (its clips are too short)"
        else:
            c.want(mask)
            self.asked = (names[index], mask, 0)
            self.note = f"{names[index]}: on its way"
        self.show_state()

    def _check_action(self) -> None:
        """An action plays for ACTION_SECONDS of its frames (or until its clip leaves them),
        then the controller steers with any frames again."""
        if self.asked is None or self.controller is None:
            return
        label, mask, played = self.asked
        here = bool(mask[self.controller.frame])
        if here:
            self.asked = (label, mask, played + 1)
            if not played:
                self.note = f"{label} now"
        if (played and not here) or played + 1 >= ACTION_SECONDS * self.matching.fps:  # type: ignore[union-attr]
            self.controller.want(None)
            self.asked = None
            self.note = f"{label} done: steering"

    def _check_answer(self) -> None:
        """How long after a key the actual heading had turned 5 degrees towards the goal."""
        if self._pending_answer is None:
            return
        f0, h0, goal = self._pending_answer
        assert self.controller is not None and self.matching is not None  # answers come from tick
        moved = abs(_wrap(self.controller.heading - h0))
        towards = abs(_wrap(goal - self.controller.heading)) < abs(_wrap(goal - h0))
        if (moved >= math.radians(5.0) and towards) or abs(_wrap(goal - self.controller.heading)) < math.radians(5.0):
            self.answer_seconds = (self.frames_played - f0) / self.matching.fps
            self._pending_answer = None

    def show_pose(self, rotations, root) -> None:
        from engine import kinematics

        m = self.matching
        assert m is not None  # poses come from tick
        t = m.template
        _, pos = kinematics.forward_kinematics(rotations[None], root[None], t.offsets, t.parents)
        pos = pos[0]
        viewport = self.query_one(Viewport)
        w, h = viewport.pixel_size()
        centre = np.array([pos[0, 0], 0.5 * self._height, pos[0, 2]])
        self._serial += 1
        self.render_thread.submit(
            viewport,
            RenderRequest(
                pos, t.parents, centre, self._height, self.camera, w, h, self._serial, metres_per_unit=m.unit
            ),
        )

    def show_map(self) -> None:
        c = self.controller
        if c is None:
            return
        path = np.array(self.path_points) if self.path_points else None
        if self.following is not None and not self.path_points:
            path = self.following.points if self.navigator is None else self.navigator.path.points
        centre = self.cursor if self.path_mode or self.scene_mode else c.position
        self.query_one(SteeringMap).set_scene(
            centre,
            trail=np.array(self.trail) if self.trail else None,
            path=path,
            cursor=self.cursor if self.path_mode or self.scene_mode else None,
            position=c.position,
            heading=c.heading,
            desired=c.desired_heading,
            scene=self.scene,
        )

    def show_state(self) -> None:
        t = Text()
        c = self.controller
        mode = (
            "path mode: lay points"
            if self.path_mode
            else "scene mode: obstacles and a goal"
            if self.scene_mode
            else ("walking the path" if self.following is not None else "steer mode")
        )
        t.append(mode + "\n", style="bold")
        if c is None:
            t.append("no database yet (the Databases screen builds or loads one)\n", style="yellow")
        else:
            t.append("desired ", style="dim")
            t.append(f"{math.degrees(c.desired_heading):6.0f}°", style="bold yellow")
            t.append("  actual ", style="dim")
            t.append(f"{math.degrees(c.heading):6.0f}°\n", style="bold cyan")
            assert self.matching is not None  # set with the controller
            speed = 0.0
            if len(self.trail) > 10:
                speed = float(np.linalg.norm(self.trail[-1] - self.trail[-11]) * self.matching.fps / 10)
            t.append(f"speed {c.desired_speed:.1f} m/s asked, {speed:.1f} m/s now\n")
            if self.answer_seconds is not None:
                t.append(f"answered the last key in {self.answer_seconds:.2f} s\n")
            clip = self.matching.clip_names[self.matching.clip_of[c.frame]]
            t.append(
                printable(f"{clip} frame {c.frame - self.matching.range_starts[self.matching.clip_of[c.frame]]}")
                + "\n",
                style="dim",
            )
            if self.following is not None and c.path_progress is not None:
                t.append(f"path {c.path_progress:.1f} / {self.following.length:.1f} m\n")
            if self.path_mode:
                t.append(f"{len(self.path_points)} points, cursor {self.cursor[0]:+.1f}, {self.cursor[1]:+.1f} m\n")
        if self.scene_state():
            t.append(self.scene_state() + "\n")
        if self.note:
            t.append(printable(self.note) + "\n", style="dim")
        if self.scene_mode:
            t.append(
                "arrows move · Enter/click place · t circle/box · [ ] size · x/click remove · w/right-click go"
                " · ctrl+s save · ctrl+o load · Esc steer",
                style="dim",
            )
        elif self.path_mode:
            t.append("arrows move · Enter/click drop · Backspace undo · f walk · c clear · Esc steer", style="dim")
        else:
            t.append("←/→ turn · ↑/↓ faster/slower · space stop · m path mode · o obstacles", style="dim")
        if self.action_labels():
            t.append("\n")
            t.append(action_keys_text(self.action_labels()))
        self.query_one("#steer-state", Static).update(t)
        if (self.path_mode, self.scene_mode) != self._bindings_mode:  # the footer follows the mode
            self._bindings_mode = (self.path_mode, self.scene_mode)
            self.refresh_bindings()

    # ---- steer mode ---------------------------------------------------------------------
    def _steer(self, heading: float | None = None, speed: float | None = None) -> None:
        c = self.controller
        if c is None:
            return
        if heading is not None:
            self._pending_answer = (self.frames_played, c.heading, float(_wrap(heading)))
        self.following = None
        self.stop_walk()
        c.steer(heading=heading, speed=speed)
        self.show_state()

    def action_left(self) -> None:
        if self.path_mode or self.scene_mode:
            self._move_cursor(CURSOR_STEP, 0.0)  # +X is left, as the map shows it
        elif self.controller is not None:
            self._steer(heading=self.controller.desired_heading + TURN_STEP)

    def action_right(self) -> None:
        if self.path_mode or self.scene_mode:
            self._move_cursor(-CURSOR_STEP, 0.0)
        elif self.controller is not None:
            self._steer(heading=self.controller.desired_heading - TURN_STEP)

    def action_up(self) -> None:
        if self.path_mode or self.scene_mode:
            self._move_cursor(0.0, CURSOR_STEP)
        elif self.controller is not None:
            self._steer(speed=self.controller.desired_speed + SPEED_STEP)

    def action_down(self) -> None:
        if self.path_mode or self.scene_mode:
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


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
