"""Collision-free paths on the ground: a visibility graph over the scene's obstacles inflated by
the body's radius plus a clearance margin (shapely for the geometry, networkx for the search).

- Each obstacle grows by radius + margin: a circle to a polygon *around* the grown circle (its
  vertices at d / cos(pi / n), so its edges never cut inside), a box with rounded corners the same
  way; shapely's `unary_union` merges what overlaps, and its holes are places walled in.
- Nodes are the union's corners; an edge joins two corners that see each other (the segment
  misses the union's interior, shapely's vectorised `intersects` against the union shrunk by
  1e-6 m) and is tangent at both ends (no shortest path turns at a corner the other way), so
  the graph is the reduced visibility graph, built once per scene and radius.
- Per goal, one networkx Dijkstra from the goal gives every corner its distance to it; a plan
  from a start is then the corners the start sees, min(|start - v| + to_goal[v]), and the chain of
  next corners: a re-plan costs one vectorised visibility test of the start against the corners.
- Visibility is one vectorised STRtree query of the segments against the grown obstacles (each
  shrunk by 1e-6 m, so touching a corner or running along an edge is clear), in chunks.
- A start or goal inside the grown obstacles (but clear of the body's own radius) leaves or
  reaches them by the nearest point of their boundary.

`Planner(scene, radius, margin).plan(start, goal)` -> engine.control.paths.Path, or NoWayThrough.
`plan_path` tries the margin, then smaller ones before refusing; `shortest_length` is the
reference a walk is measured against (inscribed polygons of 256 sides, margin 0: a lower bound).
shapely and networkx are imported here only (lazily): the core needs numpy and scipy alone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .paths import Path, path_from_points
from .scene import Scene, SceneError, clearance

DEFAULT_RADIUS = 0.3  # m, the body's radius
DEFAULT_MARGIN = 0.15  # m, kept beyond the radius: path following cuts corners (docs/steering.md)
TIGHT_MARGIN = 0.03  # m, tried when the margin closes every way through
EPS = 1e-6
CHUNK = 1 << 18  # segments tested at once


class NoWayThrough(SceneError):
    """No collision-free path from the start to the goal for this body radius."""


def _describe_point(p) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f})"


def check_point(scene: Scene, point, radius: float, what: str) -> None:
    """SceneError when the body at `point` would overlap an obstacle."""
    d, k = clearance(scene, [point])
    if len(scene.obstacles) and d[0] < radius:
        ob = scene.obstacles[int(k[0])]
        if d[0] <= 0:
            raise SceneError(f"{what} {_describe_point(point)} is inside obstacle {int(k[0]) + 1}, {ob.describe()}")
        raise SceneError(
            f"{what} {_describe_point(point)} is {d[0]:.2f} m from obstacle {int(k[0]) + 1}, {ob.describe()}: "
            f"a body of radius {radius:g} m (--radius) does not fit there"
        )


class Planner:
    """The reduced visibility graph of one scene for one body radius and margin (built once;
    `plan` is called at every re-plan)."""

    def __init__(
        self,
        scene: Scene,
        radius: float = DEFAULT_RADIUS,
        margin: float = DEFAULT_MARGIN,
        *,
        sides: int = 16,
        outside: bool = True,
    ) -> None:
        import shapely

        self.scene, self.radius, self.margin = scene, float(radius), float(margin)
        grow = self.radius + self.margin
        stretch = 1.0 / math.cos(math.pi / sides) if outside else 1.0
        quad = max(1, sides // 4)
        shapes = []
        for ob in scene.obstacles:
            v = ob.values
            if ob.kind == "circle":
                shapes.append(shapely.Point(v[0], v[1]).buffer((v[2] + grow) * stretch, quad_segs=quad))
            else:
                shapes.append(shapely.box(*v).buffer(grow * stretch, quad_segs=quad, join_style="round"))
        self.union = shapely.unary_union(shapes) if shapes else shapely.Polygon()
        self.blocked = self.union.buffer(-EPS) if shapes else self.union
        shapely.prepare(self.blocked)
        # visibility is tested against each grown obstacle near a segment (an STRtree), not the union
        self._shrunk = shapely.buffer(np.array(shapes, dtype=object), -EPS) if shapes else np.zeros(0, dtype=object)
        self._tree = shapely.STRtree(self._shrunk)
        self.boundary = self.union.boundary
        # the corners, with each one's neighbours along its ring (for the tangency test)
        pts, prev, nxt = [], [], []
        polys = list(getattr(self.union, "geoms", [self.union])) if shapes else []
        for poly in polys:
            for ring in (poly.exterior, *poly.interiors):
                c = np.asarray(ring.coords)[:-1]
                if len(c) < 3:
                    continue
                pts.append(c)
                prev.append(np.roll(c, 1, axis=0))
                nxt.append(np.roll(c, -1, axis=0))
        self.corners = np.concatenate(pts) if pts else np.zeros((0, 2))
        self._prev = np.concatenate(prev) if prev else np.zeros((0, 2))
        self._next = np.concatenate(nxt) if nxt else np.zeros((0, 2))
        self._graph = self._corner_graph()
        self._to_goal: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}

    # ---- the graph --------------------------------------------------------------------------
    def _tangent(self, i: np.ndarray, towards: np.ndarray) -> np.ndarray:
        """Whether the line from corner i to `towards` leaves both of i's neighbours on one side."""
        d = towards - self.corners[i]
        a = self._prev[i] - self.corners[i]
        b = self._next[i] - self.corners[i]
        ca = d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]
        cb = d[..., 0] * b[..., 1] - d[..., 1] * b[..., 0]
        return ca * cb >= -1e-12

    def segments_clear(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(K,) whether segments a -> b (K, 2) miss the grown obstacles' interior."""
        import shapely

        out = np.ones(len(a), dtype=bool)
        if len(a) == 0 or len(self._shrunk) == 0:
            return out
        for lo in range(0, len(a), CHUNK):
            lines = shapely.linestrings(np.stack((a[lo : lo + CHUNK], b[lo : lo + CHUNK]), axis=1))
            hit = self._tree.query(lines, predicate="intersects")[0]
            out[lo + hit] = False
        return out

    def _corner_graph(self) -> Any:
        import networkx as nx

        g = nx.Graph()
        n = len(self.corners)
        g.add_nodes_from(range(n))
        if n < 2:
            return g
        for first in range(0, n - 1, max(1, CHUNK // n)):  # rows of the pair matrix, CHUNK pairs at a time
            rows = np.arange(first, min(first + max(1, CHUNK // n), n - 1))
            i = np.repeat(rows, n - 1 - rows)
            j = np.concatenate([np.arange(r + 1, n) for r in rows])
            keep = self._tangent(i, self.corners[j]) & self._tangent(j, self.corners[i])
            i, j = i[keep], j[keep]
            ok = self.segments_clear(self.corners[i], self.corners[j])
            i, j = i[ok], j[ok]
            w = np.linalg.norm(self.corners[i] - self.corners[j], axis=1)
            g.add_weighted_edges_from(zip(i.tolist(), j.tolist(), w.tolist(), strict=True))
        return g

    def _seen_from(self, p: np.ndarray) -> np.ndarray:
        """Indices of the corners a free point sees, tangentially."""
        n = len(self.corners)
        if n == 0:
            return np.zeros(0, dtype=int)
        idx = np.arange(n)
        idx = idx[self._tangent(idx, p)]
        return idx[self.segments_clear(np.broadcast_to(p, (len(idx), 2)), self.corners[idx])]

    def _goal_tree(self, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N,) each corner's distance to the goal (inf: walled off) and its next corner (-1: the goal)."""
        key = (float(goal[0]), float(goal[1]))
        if key not in self._to_goal:
            import networkx as nx

            n = len(self.corners)
            g = self._graph.copy()
            seen = self._seen_from(goal)
            g.add_weighted_edges_from((n, int(v), float(np.linalg.norm(self.corners[v] - goal))) for v in seen)
            dist, paths = nx.single_source_dijkstra(g, n) if n in g else ({}, {})
            to_goal = np.full(n, np.inf)
            nxt = np.full(n, -1)
            for v, d in dist.items():
                if v != n:
                    to_goal[v] = d
                    nxt[v] = paths[v][-2] if len(paths[v]) > 2 else -1
            if len(self._to_goal) > 64:
                self._to_goal.clear()
            self._to_goal[key] = (to_goal, nxt)
        return self._to_goal[key]

    # ---- plans ------------------------------------------------------------------------------
    def _free_point(self, p: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """`p` itself when it is outside the grown obstacles, else the nearest boundary point (a
        hair outside) and the leg from p to it."""
        import shapely

        if self.blocked.is_empty or not self.blocked.contains(shapely.Point(p)):
            return p, []
        q = np.asarray(shapely.ops.nearest_points(self.boundary, shapely.Point(p))[0].coords[0])
        away = q - p
        q = q + away / max(float(np.linalg.norm(away)), 1e-12) * 1e-4
        return q, [q]

    def plan(self, start, goal) -> Path:
        """The shortest path around the grown obstacles from `start` to `goal`; NoWayThrough when
        the obstacles wall either in."""
        import shapely.ops  # noqa: F401  (for _free_point)

        start = np.asarray(start, float)
        goal = np.asarray(goal, float)
        s, lead = self._free_point(start)
        g, tail = self._free_point(goal)
        if self.segments_clear(s[None], g[None])[0]:
            return path_from_points([start, *lead, *tail[::-1], goal])
        to_goal, nxt = self._goal_tree(g)
        seen = self._seen_from(s)
        if len(seen):
            cost = np.linalg.norm(self.corners[seen] - s, axis=1) + to_goal[seen]
            k = int(np.argmin(cost))
            if np.isfinite(cost[k]):
                chain = [int(seen[k])]
                while nxt[chain[-1]] >= 0:
                    chain.append(int(nxt[chain[-1]]))
                return path_from_points([start, *lead, *self.corners[chain], *tail[::-1], goal])
        raise NoWayThrough(self._walled_in(start, goal))

    def _walled_in(self, start: np.ndarray, goal: np.ndarray) -> str:
        """Which obstacles close the way, around which of the two ends, in words."""
        import shapely

        which: set[int] = set()
        ends: set[str] = set()
        for poly in getattr(self.union, "geoms", [self.union]):
            for ring in poly.interiors:
                hole = shapely.Polygon(ring)
                inside = [
                    name for name, p in (("the start", start), ("the goal", goal)) if hole.contains(shapely.Point(p))
                ]
                if inside:
                    ends.update(inside)
                    which.update(int(k) + 1 for k in np.flatnonzero(shapely.intersects(self._shrunk, poly)))
        names = ", ".join(str(k) for k in sorted(which)) or "the obstacles"
        around = " and ".join(sorted(ends, reverse=True)) or "one end"
        return (
            f"no way through from {_describe_point(start)} to the goal {_describe_point(goal)}: obstacles {names} "
            f"wall in {around} for a body of radius {self.radius:g} m (--radius); open a gap of at least "
            f"{2 * self.radius:g} m or make the body smaller"
        )


def plan_path(
    scene: Scene,
    start,
    goal,
    radius: float = DEFAULT_RADIUS,
    margin: float = DEFAULT_MARGIN,
    start_name: str = "the start",
) -> tuple[Planner, Path]:
    """Check start and goal, then plan with `margin`, or half of it, or TIGHT_MARGIN when a larger
    margin closes every way: (the planner used, the path). SceneError / NoWayThrough otherwise."""
    check_point(scene, start, radius, start_name)
    check_point(scene, goal, radius, "the goal")
    margins = [m for m in (margin, 0.5 * margin) if m > TIGHT_MARGIN] + [min(margin, TIGHT_MARGIN)]
    for k, m in enumerate(margins):
        planner = Planner(scene, radius, m)
        try:
            return planner, planner.plan(start, goal)
        except NoWayThrough:
            if k + 1 == len(margins):
                raise
    raise AssertionError("unreachable")  # the last margin raised or returned


def shortest_length(scene: Scene, start, goal, radius: float = DEFAULT_RADIUS) -> float:
    """The length of the shortest path keeping `radius` from every obstacle, from below (the grown
    obstacles as inscribed 256-gons, no margin): what a walk's length is measured against."""
    return Planner(scene, radius, 0.0, sides=256, outside=False).plan(start, goal).length


__all__ = [
    "DEFAULT_RADIUS",
    "DEFAULT_MARGIN",
    "TIGHT_MARGIN",
    "NoWayThrough",
    "Planner",
    "check_point",
    "plan_path",
    "shortest_length",
]
