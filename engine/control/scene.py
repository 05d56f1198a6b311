"""Scenes: obstacles and a goal on the ground plane, in metres.

A scene file is JSON::

    {"obstacles": [{"circle": [x, z, r]}, {"box": [xmin, zmin, xmax, zmax]}], "goal": [x, z]}

The goal is optional (`avatar synth --goal X,Z` or the TUI sets it). `load_scene` reads and
checks a file (every value against engine.validate's bounds; one SceneError naming the
obstacle and what is wrong), `save_scene` writes one, `clearance` measures exactly how far
ground points are from the nearest obstacle's surface (negative inside). Planning around the
obstacles is engine/control/planner.py; walking there, engine/control/navigator.py.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, replace

import numpy as np

from engine import limits, validate
from engine.errors import AvatarError

MAX_SCENE_BYTES = 4 << 20


class SceneError(AvatarError, ValueError):
    """A scene file or value that is not a scene, or a scene the body cannot walk."""


@dataclass(frozen=True)
class Obstacle:
    kind: str  # "circle" (values x, z, r) or "box" (xmin, zmin, xmax, zmax)
    values: tuple[float, ...]

    def describe(self) -> str:
        v = self.values
        if self.kind == "circle":
            return f"the circle at ({v[0]:g}, {v[1]:g}) of radius {v[2]:g} m"
        return f"the box from ({v[0]:g}, {v[1]:g}) to ({v[2]:g}, {v[3]:g})"


@dataclass(frozen=True)
class Scene:
    obstacles: tuple[Obstacle, ...] = ()
    goal: tuple[float, float] | None = None

    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """(C, 3) x, z, r of the circles, and their indices among the obstacles."""
        idx = [i for i, o in enumerate(self.obstacles) if o.kind == "circle"]
        return np.array([self.obstacles[i].values for i in idx], float).reshape(-1, 3), np.array(idx, int)

    def boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(B, 4) xmin, zmin, xmax, zmax of the boxes, and their indices among the obstacles."""
        idx = [i for i, o in enumerate(self.obstacles) if o.kind == "box"]
        return np.array([self.obstacles[i].values for i in idx], float).reshape(-1, 4), np.array(idx, int)

    def with_goal(self, goal) -> Scene:
        return replace(self, goal=None if goal is None else (float(goal[0]), float(goal[1])))

    def with_obstacle(self, obstacle: Obstacle) -> Scene:
        if len(self.obstacles) >= validate.MAX_OBSTACLES:
            raise SceneError(f"a scene has at most {validate.MAX_OBSTACLES} obstacles")
        return replace(self, obstacles=(*self.obstacles, obstacle))

    def without_obstacle(self, index: int) -> Scene:
        return replace(self, obstacles=tuple(o for i, o in enumerate(self.obstacles) if i != index))


def circle(x: float, z: float, r: float) -> Obstacle:
    return _obstacle({"circle": [x, z, r]}, 0)


def box(xmin: float, zmin: float, xmax: float, zmax: float) -> Obstacle:
    return _obstacle({"box": [xmin, zmin, xmax, zmax]}, 0)


def _obstacle(item, k: int) -> Obstacle:
    where = f"obstacle {k + 1}"
    if not isinstance(item, dict) or len(item) != 1 or next(iter(item)) not in ("circle", "box"):
        raise SceneError(f'{where}: an obstacle is {{"circle": [x, z, r]}} or {{"box": [xmin, zmin, xmax, zmax]}}')
    kind, values = next(iter(item.items()))
    n = 3 if kind == "circle" else 4
    shape = "[x, z, r]" if kind == "circle" else "[xmin, zmin, xmax, zmax]"
    if not isinstance(values, list) or len(values) != n:
        raise SceneError(f"{where}: a {kind} is {shape}, got {json.dumps(values)[:60]}")
    try:
        if kind == "circle":
            out = (
                validate.SCENE_COORDINATE.check(values[0]),
                validate.SCENE_COORDINATE.check(values[1]),
                validate.OBSTACLE_SIZE.check(values[2]),
            )
        else:
            out = tuple(validate.SCENE_COORDINATE.check(v) for v in values)
            if not (out[0] < out[2] and out[1] < out[3]):
                raise SceneError(f"{where}: a box needs xmin < xmax and zmin < zmax, got {json.dumps(values)[:60]}")
            for lo, hi in ((out[0], out[2]), (out[1], out[3])):
                validate.OBSTACLE_SIZE.check(hi - lo, f"a side of {hi - lo:g} m")
    except validate.InvalidValue as exc:
        raise SceneError(f"{where}: {exc}") from None
    return Obstacle(kind, tuple(float(v) for v in out))


def scene_from_data(data) -> Scene:
    """A Scene from parsed JSON, every value checked (SceneError otherwise)."""
    if not isinstance(data, dict):
        raise SceneError('a scene is a JSON object: {"obstacles": [...], "goal": [x, z]}')
    unknown = sorted(set(data) - {"obstacles", "goal"})
    if unknown:
        raise SceneError(f'unknown key {unknown[0]!r}: a scene has only "obstacles" and "goal"')
    items = data.get("obstacles", [])
    if not isinstance(items, list):
        raise SceneError('"obstacles" is a list of {"circle": [x, z, r]} and {"box": [xmin, zmin, xmax, zmax]}')
    if len(items) > validate.MAX_OBSTACLES:
        raise SceneError(f"{len(items)} obstacles: a scene has at most {validate.MAX_OBSTACLES}")
    obstacles = tuple(_obstacle(item, k) for k, item in enumerate(items))
    goal = data.get("goal")
    if goal is not None:
        if not isinstance(goal, list) or len(goal) != 2:
            raise SceneError(f'"goal" is a point [x, z], got {json.dumps(goal)[:60]}')
        try:
            goal = (validate.SCENE_COORDINATE.check(goal[0]), validate.SCENE_COORDINATE.check(goal[1]))
        except validate.InvalidValue as exc:
            raise SceneError(f"the goal: {exc}") from None
    return Scene(obstacles, goal)


def scene_to_data(scene: Scene) -> dict:
    data: dict = {"obstacles": [{o.kind: list(o.values)} for o in scene.obstacles]}
    if scene.goal is not None:
        data["goal"] = list(scene.goal)
    return data


def load_scene(path: str | os.PathLike) -> Scene:
    """A scene from a JSON file (a regular file of at most MAX_SCENE_BYTES); SceneError names the file."""
    name = os.fsdecode(path)
    try:
        text = limits.read_regular(path, MAX_SCENE_BYTES, "scene file")
        if limits.json_depth(text) > 4:
            raise SceneError("a scene nests at most 4 deep ({obstacles: [{circle: [...]}]})")
        return scene_from_data(json.loads(text.decode("utf-8")))
    except SceneError as exc:
        raise SceneError(f"{name}: {exc}") from None
    except limits.LimitError as exc:
        raise SceneError(str(exc)) from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{name}: not JSON (line {exc.lineno}, column {exc.colno})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{name}: {getattr(exc, 'strerror', None) or exc}") from None


def save_scene(scene: Scene, path: str | os.PathLike) -> None:
    """Write the scene as JSON (through a temporary file beside it, then renamed)."""
    tmp = f"{os.fsdecode(path)}.tmp{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(scene_to_data(scene), fh, indent=1)
            fh.write("\n")
        os.replace(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise SceneError(f"{os.fsdecode(path)}: {exc.strerror or exc}") from None


def clearance(scene: Scene, points) -> tuple[np.ndarray, np.ndarray]:
    """(M,) exact distance of each ground point (M, 2) from the nearest obstacle's surface
    (negative inside one; +inf with no obstacles), and (M,) the index of that obstacle (-1: none)."""
    p = np.asarray(points, float).reshape(-1, 2)
    best = np.full(len(p), np.inf)
    which = np.full(len(p), -1)
    c, ci = scene.circles()
    if len(c):
        d = np.linalg.norm(p[:, None, :] - c[None, :, :2], axis=2) - c[None, :, 2]
        k = d.argmin(axis=1)
        best, which = d[np.arange(len(p)), k], ci[k]
    b, bi = scene.boxes()
    if len(b):
        centre = 0.5 * (b[:, :2] + b[:, 2:])
        half = 0.5 * (b[:, 2:] - b[:, :2])
        q = np.abs(p[:, None, :] - centre[None]) - half[None]  # the box's signed distance
        d = np.linalg.norm(np.maximum(q, 0.0), axis=2) + np.minimum(q.max(axis=2), 0.0)
        k = d.argmin(axis=1)
        dk = d[np.arange(len(p)), k]
        nearer = dk < best
        best, which = np.where(nearer, dk, best), np.where(nearer, bi[k], which)
    return best, which


def random_scene(rng: np.random.Generator, goal_distance=(5.0, 9.0), obstacles=(3, 8), keep_clear: float = 0.8):
    """A seeded scene for tests and benchmarks: a goal `goal_distance` m from the origin in a random
    direction and 3-8 circles and boxes, most of them across the way, none within `keep_clear` m of
    the origin or the goal."""
    d = rng.uniform(*goal_distance)
    a = rng.uniform(-np.pi, np.pi)
    goal = np.array([d * np.sin(a), d * np.cos(a)])
    scene = Scene(goal=(float(goal[0]), float(goal[1])))
    want = int(rng.integers(obstacles[0], obstacles[1] + 1))
    while len(scene.obstacles) < want:
        t = rng.uniform(0.15, 0.85)
        centre = t * goal + rng.normal(0.0, 1.0, 2)
        if rng.random() < 0.5:
            ob = circle(float(centre[0]), float(centre[1]), rng.uniform(0.25, 0.9))
        else:
            w, h = rng.uniform(0.3, 2.0, 2)
            ob = box(centre[0] - w / 2, centre[1] - h / 2, centre[0] + w / 2, centre[1] + h / 2)
        if clearance(Scene((ob,)), [(0.0, 0.0), goal])[0].min() >= keep_clear:
            scene = scene.with_obstacle(ob)
    return scene


__all__ = [
    "SceneError",
    "Obstacle",
    "Scene",
    "circle",
    "box",
    "scene_from_data",
    "scene_to_data",
    "load_scene",
    "save_scene",
    "clearance",
    "random_scene",
]
