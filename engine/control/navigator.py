"""Walking through a scene: a SteeringController follows the planner's collision-free path,
re-plans when it drifts off it, and slows down before tight turns and the goal.

`Navigator` (one per walk: it carries the route from frame to frame) wraps a
SteeringController and an engine.control.planner.Planner. Before each frame `update()`:

- sets the desired speed from the path's speed profile (`speed_profile`): at most the asked
  speed, lower before a turn (the heading change over the next metre: a half turn is walked
  at TURN_SPEED_MIN of it) and braking at BRAKE m/s^2 to ARRIVE_SPEED at the goal, so the
  walker neither swings wide nor cuts a corner into an obstacle;
- every CHECK_FRAMES frames measures how far the character is from the path; beyond
  REPLAN_DISTANCE it re-plans from where it is (to the goal, or back to the drawn path
  REJOIN metres ahead of its progress) and follows the new path.

A route is the planner's path to a goal, or `route_around`: a drawn path made collision-free
(points inside the grown obstacles dropped, each crossing segment replaced by the planner's
detour). `scene_run` is what `avatar synth DB --scene SCENE.json [--goal X,Z | --follow PATH.json]`
plays, with its report lines.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .controller import SteeringController
from .goal import ControllerSettings
from .matching import MatchingDatabase
from .paths import Path, path_from_points, path_heading_at, path_point_at, path_project_near
from .planner import DEFAULT_MARGIN, DEFAULT_RADIUS, NoWayThrough, Planner, check_point, plan_path
from .scene import Scene, SceneError, clearance

if TYPE_CHECKING:
    from engine.graph.database import Database
    from engine.motion import Motion

    from .runs import SteeringRun

TURN_WINDOW = 1.0  # m of path ahead whose heading change sets the speed
TURN_SPEED_MIN = 0.35  # fraction of the asked speed kept through a half turn
BRAKE = 0.8  # m/s^2 of slowing down before a turn or the goal
ARRIVE_SPEED = 0.35  # m/s at the goal
REPLAN_DISTANCE = 0.15  # m off the path before a re-plan
CHECK_FRAMES = 6  # frames between drift checks
REJOIN = 1.5  # m ahead on a drawn path where a re-plan joins it again
PROFILE_STEP = 0.05  # m between the speed profile's samples


#: The controller's settings for walking among obstacles: a shorter lookahead and a tighter
#: bound to the simulation point than open-ground steering (less corner cutting).
SCENE_SETTINGS = ControllerSettings(lookahead=0.5, max_lag=0.08, adjust_position_ratio=0.6)


@dataclass(frozen=True)
class SpeedProfile:
    s: np.ndarray  # (K,) arc length
    speed: np.ndarray  # (K,) m/s

    def at(self, s: float) -> float:
        return float(np.interp(s, self.s, self.speed))


def speed_profile(path: Path, speed: float) -> SpeedProfile:
    """How fast to walk along `path`: the asked speed, lower before turns and the goal."""
    n = max(2, int(np.ceil(path.length / PROFILE_STEP)) + 1)
    s = np.linspace(0.0, path.length, n)
    h = np.unwrap(path_heading_at(path, s))
    ahead = np.interp(np.minimum(s + TURN_WINDOW, path.length), s, h)
    turn = np.abs(ahead - h)
    frac = np.clip(turn / np.pi, 0.0, 1.0)
    v = speed * (1.0 - (1.0 - TURN_SPEED_MIN) * frac)
    v[-1] = min(v[-1], ARRIVE_SPEED)
    # braking: going backwards, v(s) <= sqrt(v(s + ds)^2 + 2 a ds)
    ds = np.diff(s)
    for k in range(n - 2, -1, -1):
        v[k] = min(v[k], float(np.sqrt(v[k + 1] ** 2 + 2.0 * BRAKE * ds[k])))
    return SpeedProfile(s, v)


def route_around(planner: Planner, path: Path) -> Path:
    """A drawn path made collision-free: its points inside the grown obstacles left out, and each
    stretch between kept points that crosses them replaced by the planner's way around."""
    import shapely

    pts = path.points
    inside = shapely.contains_xy(planner.blocked, pts[:, 0], pts[:, 1]) if not planner.blocked.is_empty else None
    keep = pts if inside is None else pts[~inside]
    if len(keep) == 0:
        raise SceneError("every point of the path lies inside an obstacle (with the body's radius)")
    if inside is not None and inside[-1]:
        check_point(planner.scene, pts[-1], planner.radius, "the path's end")
        keep = np.concatenate([keep, pts[-1:]])  # an end in the margin is reached from its edge
    out = [keep[0]]
    clear = planner.segments_clear(keep[:-1], keep[1:])
    for k in range(len(keep) - 1):
        if clear[k]:
            out.append(keep[k + 1])
        else:
            out.extend(planner.plan(keep[k], keep[k + 1]).points[1:])
    return path_from_points(out)


class Navigator:
    """A SteeringController walking a collision-free route through a scene."""

    def __init__(self, controller: SteeringController, planner: Planner, route: Path, *, speed: float = 1.2) -> None:
        self.controller, self.planner = controller, planner
        self.speed = float(speed)
        self.goal = route.points[-1].copy()
        self.replans = 0
        self.replan_seconds: list[float] = []
        self._since_check = 0
        self._set_path(route)

    @property
    def path(self) -> Path:
        return self._path

    @property
    def done(self) -> bool:
        return self.controller.path_done

    def _set_path(self, path: Path) -> None:
        self._path = path
        self._profile = speed_profile(path, self.speed)
        self.controller.follow(path, speed=self._profile.at(0.0))

    def update(self) -> None:
        """Before each controller step: the speed for here, and a re-plan when off the path."""
        c = self.controller
        if c.path_done or c.path is None:
            return
        c.desired_speed = self._profile.at(c.path_progress)
        self._since_check += 1
        if self._since_check < CHECK_FRAMES:
            return
        self._since_check = 0
        _, off = path_project_near(self._path, c.position, c.path_progress, 1.0)
        if off > REPLAN_DISTANCE:
            self.replan()

    def replan(self) -> None:
        """A new path from where the character is: to the goal, or back onto the rest of the
        route REJOIN m ahead."""
        import time

        c = self.controller
        t0 = time.perf_counter()
        join = min(c.path_progress + REJOIN, self._path.length)
        rest = self._path.points[self._path.cumulative > join]
        target = path_point_at(self._path, join)
        try:
            lead = self.planner.plan(c.position, target)
        except NoWayThrough:
            return  # drifted somewhere walled in (inside the margin): keep the old path
        self.replan_seconds.append(time.perf_counter() - t0)
        self.replans += 1
        self._set_path(path_from_points([*lead.points, *rest]))


@dataclass(frozen=True)
class SceneWalk:
    """A scene run's measures (of the motion written: the root's ground track)."""

    run: SteeringRun
    route: Path  # the first collision-free path planned
    root: np.ndarray  # (F, 2) the root's ground positions (m)
    min_clearance: float  # m from the nearest obstacle's surface, the root's closest
    collisions: int  # frames the root was nearer than the radius
    goal_distance: float  # m from the goal at the last frame
    arrived: int | None  # first frame within 0.5 m of the goal
    walked: float  # m of root path from the start to where it came nearest the goal
    replans: int
    replan_ms: float  # mean


def _root_ground(motion: Motion, unit: float) -> np.ndarray:
    return np.asarray(motion.root)[:, [0, 2]] * unit


def scene_run(
    source: Database | MatchingDatabase | Sequence[tuple[str, Motion]],
    scene: Scene,
    *,
    frames: int,
    goal: Sequence[float] | None = None,
    follow: Path | None = None,
    radius: float = DEFAULT_RADIUS,
    margin: float = DEFAULT_MARGIN,
    speed: float = 1.2,
    seed: int = 0,
    settings: ControllerSettings | None = None,
) -> tuple[SceneWalk, list[str]]:
    """Walk from the origin (or the drawn path's start) to the goal around the scene's obstacles,
    or along `follow` made collision-free. SceneError/NoWayThrough for a scene that cannot be walked."""
    from engine.synthesis.walk import check_output_frames

    from .matching import matching_database_for
    from .runs import _record

    db = matching_database_for(source)
    check_output_frames(frames, db.rotations.shape[1])
    if follow is not None:
        start = follow.points[0]
        check_point(scene, start, radius, "the path's start")
        planner = Planner(scene, radius, margin)
        route = route_around(planner, follow)
    else:
        target = goal if goal is not None else scene.goal
        if target is None:
            raise SceneError('no goal: give the scene a "goal": [x, z], or --goal X,Z')
        start = np.zeros(2)
        planner, route = plan_path(scene, start, target, radius, margin)
    heading = float(path_heading_at(route, 0.0))
    ctrl = SteeringController(db, settings or SCENE_SETTINGS, position=start, heading=heading, speed=speed, seed=seed)
    nav = Navigator(ctrl, planner, route, speed=speed)
    run = _record(ctrl, frames, lambda i, c: nav.update())
    walk = measure_walk(run, route, scene, radius, db.unit, nav)
    lines = [f"steering database: {db.num_frames} frames, {len(db.range_starts)} clips (with mirrors), {db.fps:g} fps"]
    lines.append(
        f"scene: {len(scene.obstacles)} obstacles; planned {route.length:.2f} m around them for a body of radius "
        f"{radius:g} m (+ {planner.margin:g} m margin), {nav.replans} re-plans"
        + (f" ({walk.replan_ms:.2f} ms each)" if nav.replans else "")
    )
    when = f"at {walk.arrived / db.fps:.2f} s" if walk.arrived is not None else "not within 0.5 m"
    lines.append(
        f"goal ({route.points[-1][0]:g}, {route.points[-1][1]:g}): reached {when}, {walk.goal_distance:.2f} m from it "
        f"at the end; walked {walk.walked:.2f} m; "
        + (
            f"nearest obstacle {walk.min_clearance:.2f} m ({walk.collisions} frames nearer than the radius)"
            if scene.obstacles
            else "no obstacles"
        )
    )
    lines.append(f"{run.jumps} jumps in {run.searches} searches over {frames} frames")
    return walk, lines


def measure_walk(run: SteeringRun, route: Path, scene: Scene, radius: float, unit: float, nav: Navigator) -> SceneWalk:
    root = _root_ground(run.motion, unit)
    d = clearance(scene, root)[0] if scene.obstacles else np.full(len(root), np.inf)
    goal = route.points[-1]
    to_goal = np.linalg.norm(root - goal, axis=1)
    near = np.flatnonzero(to_goal <= 0.5)
    arrived = int(near[0]) if len(near) else None
    upto = int(np.argmin(to_goal)) + 1  # the walk's end: where it came nearest the goal
    walked = float(np.linalg.norm(np.diff(root[:upto], axis=0), axis=1).sum())
    return SceneWalk(
        run,
        route,
        root,
        float(d.min()),
        int((d < radius).sum()),
        float(to_goal[-1]),
        arrived,
        walked,
        nav.replans,
        1e3 * float(np.mean(nav.replan_seconds)) if nav.replan_seconds else 0.0,
    )


__all__ = [
    "SCENE_SETTINGS",
    "SpeedProfile",
    "speed_profile",
    "route_around",
    "Navigator",
    "SceneWalk",
    "scene_run",
    "measure_walk",
]
