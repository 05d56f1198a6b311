"""Scene mode of the steering screen (tui/screens/steering.py): obstacles, a goal, a live walk.

o toggles scene mode (Esc leaves it). The arrow keys move the cursor; Enter, or a click on
empty ground, places the shape under the cursor (t: circle or box; [ and ] make it smaller or
larger); x, Delete, or a click on an obstacle removes it; w, or a right click, sets the goal
there and walks to it around the obstacles (engine.control.planner plans, engine.control.navigator
follows, re-plans when the avatar drifts and slows before tight turns). Placing or removing an
obstacle while walking plans again from where the avatar is. ctrl+s saves the scene as JSON,
ctrl+o loads one (engine.control.scene's format, docs/steering.md).

`SceneEditing` is a mixin of SteeringScreen: it uses the screen's `controller`, `cursor`,
`following`, `path_mode`, `note`, `show_map()` and `show_state()`.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import TYPE_CHECKING

import numpy as np

from engine.text import printable

from ..widgets.steering_map import SteeringMap, heading_vector
from .dialogs import AskDialog, ConfirmDialog

if TYPE_CHECKING:
    from engine.control.controller import SteeringController
    from engine.control.navigator import Navigator
    from engine.control.paths import Path
    from engine.control.scene import Scene

SIZES = (0.25, 0.4, 0.6, 0.9, 1.3, 2.0)  # m: a circle's radius, half a box's side


def _import_planner() -> None:
    import networkx  # noqa: F401
    import shapely  # noqa: F401


class SceneEditing:
    """The steering screen's scene-mode actions."""

    if TYPE_CHECKING:  # what the screen provides
        controller: SteeringController | None
        path_mode: bool
        cursor: np.ndarray
        following: Path | None
        note: str

        def show_map(self) -> None: ...

        def show_state(self) -> None: ...

    scene_mode = False
    scene: Scene | None = None
    navigator: Navigator | None = None
    shape = "circle"
    size_index = 2
    scene_file = ""

    def _scene(self) -> Scene:
        if self.scene is None:
            from engine.control.scene import Scene

            self.scene = Scene()
        return self.scene

    def _redraw(self) -> None:
        self.show_map()
        self.show_state()

    def action_scene_mode(self) -> None:
        self.scene_mode = not self.scene_mode
        if self.scene_mode:
            self.path_mode = False
            # the planner's libraries load off the event loop while obstacles are placed (~0.5 s)
            self.run_worker(_import_planner, thread=True, group="scene-imports")  # type: ignore[attr-defined]
            if self.controller is not None:
                self.cursor = self.controller.position + 2.5 * heading_vector(self.controller.heading)
        self._redraw()

    def action_shape(self) -> None:
        self.shape = "box" if self.shape == "circle" else "circle"
        self._redraw()

    def action_size(self, step: int) -> None:
        self.size_index = int(np.clip(self.size_index + step, 0, len(SIZES) - 1))
        self._redraw()

    def shape_at(self, point):
        from engine.control.scene import box, circle

        x, z = float(point[0]), float(point[1])
        s = SIZES[self.size_index]
        return circle(x, z, s) if self.shape == "circle" else box(x - s, z - s, x + s, z + s)

    def place_obstacle(self, point) -> None:
        from engine.control.scene import SceneError

        try:
            self.scene = self._scene().with_obstacle(self.shape_at(point))
        except SceneError as exc:
            self.note = str(exc)
        else:
            self.note = f"placed a {self.shape}: {len(self._scene().obstacles)} obstacles"
        self._scene_changed()

    def obstacle_under(self, point, within: float = 0.15) -> int | None:
        """The obstacle at `point` (or within `within` m of it), the one placed last first."""
        from engine.control.scene import Scene, clearance

        for k in range(len(self._scene().obstacles) - 1, -1, -1):
            if clearance(Scene((self._scene().obstacles[k],)), [point])[0][0] <= within:
                return k
        return None

    def remove_obstacle(self, point) -> None:
        k = self.obstacle_under(point)
        if k is None:
            self.note = "no obstacle under the cursor"
            self._redraw()
            return
        self.scene = self._scene().without_obstacle(k)
        self.note = f"removed obstacle {k + 1}: {len(self._scene().obstacles)} left"
        self._scene_changed()

    def action_place(self) -> None:
        if self.scene_mode:
            self.place_obstacle(self.cursor.copy())

    def action_remove(self) -> None:
        if self.scene_mode:
            self.remove_obstacle(self.cursor.copy())

    def action_walk_to_cursor(self) -> None:
        if self.scene_mode:
            self.walk_to(self.cursor.copy())

    def on_steering_map_alt_clicked(self, message: SteeringMap.AltClicked) -> None:
        if not self.scene_mode:
            self.action_scene_mode()
        self.cursor = message.point
        self.walk_to(message.point)

    def on_steering_map_clicked(self, message: SteeringMap.Clicked) -> None:
        if self.scene_mode:
            message.prevent_default()  # not path mode's handler
            self.scene_click(message.point)

    # ---- the other modes' keys, in scene mode ----------------------------------------------------
    def action_path_mode(self) -> None:
        self.scene_mode = False
        super().action_path_mode()  # type: ignore[misc]

    def action_leave_path_mode(self) -> None:
        if self.scene_mode:
            self.action_scene_mode()
        else:
            super().action_leave_path_mode()  # type: ignore[misc]

    def action_drop_point(self) -> None:
        if self.scene_mode:
            self.action_place()
        else:
            super().action_drop_point()  # type: ignore[misc]

    def action_follow(self) -> None:
        self.stop_walk()
        super().action_follow()  # type: ignore[misc]

    def scene_click(self, point) -> None:
        """A left click in scene mode: remove the obstacle there, or place one."""
        self.cursor = np.asarray(point, float)
        if self.obstacle_under(point, within=0.0) is not None:
            self.remove_obstacle(point)
        else:
            self.place_obstacle(point)

    # ---- walking there ----------------------------------------------------------------------
    def walk_to(self, goal) -> None:
        self.scene = self._scene().with_goal(goal)
        self.note = ""
        self._start_walk()
        self._redraw()

    def stop_walk(self) -> None:
        """The avatar takes other orders (steering, a laid path): the walk ends, the goal stays."""
        if self.navigator is not None and self.controller is not None:
            from engine.control.goal import ControllerSettings

            self.controller.settings = ControllerSettings()
        self.navigator = None

    def _start_walk(self) -> None:
        """Plan from where the avatar is to the scene's goal and walk; a refusal is the note."""
        c, sc = self.controller, self._scene()
        if c is None or sc.goal is None:
            return
        from engine.control.navigator import SCENE_SETTINGS, Navigator
        from engine.control.planner import plan_path
        from engine.control.scene import SceneError

        try:
            planner, route = plan_path(sc, c.position, sc.goal, start_name="the avatar")
        except SceneError as exc:
            self.stop_walk()
            self.following = None
            self.note = str(exc)
            return
        c.settings = SCENE_SETTINGS
        if c.desired_speed < 0.3:
            c.desired_speed = 1.2
        self.navigator = Navigator(c, planner, route, speed=max(c.desired_speed, 0.6))
        self.following = route
        self.note = f"walking {route.length:.1f} m to the goal ({planner.margin:g} m margin)"

    def _scene_changed(self) -> None:
        if self.navigator is not None and not self.navigator.done:
            self._start_walk()  # plan again from here
        self._redraw()

    def walk_done_note(self) -> str:
        c, nav = self.controller, self.navigator
        if c is None or nav is None:
            return "path walked"
        d = float(np.linalg.norm(c.position - nav.goal))
        return f"goal reached ({d:.2f} m from it, {nav.replans} re-plans)"

    # ---- files -------------------------------------------------------------------------------
    def action_save_scene(self) -> None:
        from engine.control.scene import SceneError, save_scene

        def write(path: str) -> None:
            try:
                save_scene(self._scene(), path)
            except SceneError as exc:
                self.note = f"cannot save: {exc}"
            else:
                self.scene_file = path
                self.note = f"saved the scene to {path}"
            self._redraw()

        def confirmed(path: str, yes: bool | None) -> None:
            if yes:
                write(path)

        def done(path: str | None) -> None:
            if not path:
                return
            if FilePath(path).exists():
                self.app.push_screen(  # type: ignore[attr-defined]
                    ConfirmDialog(printable(f"{path} exists. Replace it?"), yes="Replace", no="Keep it"),
                    lambda yes: confirmed(path, yes),
                )
            else:
                write(path)

        default = self.scene_file or str(FilePath.cwd() / "scene.json")
        self.app.push_screen(  # type: ignore[attr-defined]
            AskDialog(
                "Save the scene (obstacles and goal) as JSON:",
                default,
                validate=lambda v: "" if v.endswith(".json") else "the name must end in .json",
            ),
            done,
        )

    def action_load_scene(self) -> None:
        from engine.control.scene import SceneError, load_scene

        def done(path: str | None) -> None:
            if not path:
                return
            try:
                self.scene = load_scene(path)
            except SceneError as exc:
                self.note = f"cannot load: {exc}"
                self._redraw()
                return
            self.scene_file = path
            self.scene_mode = True
            self.stop_walk()
            self.note = ""
            self._start_walk()  # to the file's goal, if it has one
            self.note = f"loaded {path}: {len(self.scene.obstacles)} obstacles" + (
                f"; {self.note}" if self.note else ""
            )
            self._redraw()

        self.app.push_screen(  # type: ignore[attr-defined]
            AskDialog(
                "Load a scene (JSON: obstacles and a goal):",
                self.scene_file or str(FilePath.cwd() / "scene.json"),
                validate=lambda v: "" if FilePath(v).is_file() else "no file there",
            ),
            done,
        )

    def scene_state(self) -> str:
        """The side panel's scene lines."""
        sc = self.scene
        lines = []
        if sc is not None and (sc.obstacles or sc.goal is not None):
            goal = "no goal" if sc.goal is None else f"goal {sc.goal[0]:+.1f}, {sc.goal[1]:+.1f} m"
            lines.append(f"scene: {len(sc.obstacles)} obstacles, {goal}")
        if self.scene_mode:
            lines.append(
                f"placing a {self.shape} of {'radius' if self.shape == 'circle' else 'half side'} "
                f"{SIZES[self.size_index]:g} m at {self.cursor[0]:+.1f}, {self.cursor[1]:+.1f}"
            )
        return "\n".join(lines)
