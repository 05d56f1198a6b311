"""The avatar's body as one mesh: a capsule per bone and a sphere per joint, as the renderer
draws them (engine/render/scene.py: bone cylinders of the bone radius, joint spheres of the
joint radius), in numpy only, for formats that carry a mesh (glTF).

A sphere is a capsule of length zero, so one template serves both: each vertex of the
template is ``a + r (cx x + cy y + cz z) + t L z`` for a capsule from `a` along the unit
axis `z` of length `L` (x, y complete the frame), with `t` 0 on the lower cap and 1 on the
upper one. Its normal is ``cx x + cy y + cz z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BONE_RADIUS = 0.035  # metres, as engine.render.spec.Style
JOINT_RADIUS = 0.045
BONE_RGB = (226, 200, 160)
JOINT_RGB = (236, 120, 72)


@dataclass(frozen=True)
class Template:
    """A unit capsule: per vertex (cx, cy, cz) on the unit sphere and t (0 or 1); triangles."""

    unit: np.ndarray  # (V, 3)
    t: np.ndarray  # (V,)
    triangles: np.ndarray  # (T, 3) counter-clockwise seen from outside


def capsule_template(sides: int = 10, cap_rings: int = 3, sphere: bool = False) -> Template:
    """Poles on the axis, `cap_rings` rings on each hemisphere (the equator rings shared with
    the cylinder), `sides` vertices per ring. A sphere (a capsule of length zero) has one
    equator, not two in the same place."""
    a = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    lower = np.linspace(-np.pi / 2, 0.0, cap_rings + 1)[1:]  # latitudes, south pole excluded
    upper = np.linspace(0.0, np.pi / 2, cap_rings + 1)[1 if sphere else 0 : -1]
    rings = [(lat, 0.0) for lat in lower] + [(lat, 1.0) for lat in upper]
    unit = [(0.0, 0.0, -1.0)]
    t = [0.0]
    for lat, side in rings:
        c, s = np.cos(lat), np.sin(lat)
        unit += [(c * np.cos(x), c * np.sin(x), s) for x in a]
        t += [side] * sides
    unit.append((0.0, 0.0, 1.0))
    t.append(1.0)
    tris = []
    i = np.arange(sides)
    j = (i + 1) % sides
    first = 1
    tris += [np.stack([np.zeros(sides, int), first + j, first + i], 1)]  # the south pole's fan
    for r in range(len(rings) - 1):
        lo, hi = first + r * sides, first + (r + 1) * sides
        tris += [np.stack([lo + i, lo + j, hi + j], 1), np.stack([lo + i, hi + j, hi + i], 1)]
    last = first + (len(rings) - 1) * sides
    north = len(unit) - 1
    tris += [np.stack([last + i, last + j, np.full(sides, north)], 1)]
    return Template(np.array(unit, float), np.array(t, float), np.concatenate(tris).astype(np.int64))


@dataclass(frozen=True)
class Body:
    """Capsules placed in the rest pose: vertices, normals, triangles and, per vertex, the one
    joint that carries it (rigid skinning)."""

    positions: np.ndarray  # (V, 3) float
    normals: np.ndarray  # (V, 3) float, unit
    triangles: np.ndarray  # (T, 3) int
    joint: np.ndarray  # (V,) int


def place(template: Template, starts: np.ndarray, ends: np.ndarray, radius: float, joints: np.ndarray) -> Body:
    """One capsule of `radius` from each start to each end (a sphere where they meet), vertex
    for vertex carried by `joints` (one per capsule)."""
    starts, ends = np.asarray(starts, float).reshape(-1, 3), np.asarray(ends, float).reshape(-1, 3)
    n = len(starts)
    z = ends - starts
    length = np.linalg.norm(z, axis=1)
    z = np.where(length[:, None] > 1e-12, z / np.maximum(length, 1e-300)[:, None], (0.0, 1.0, 0.0))
    helper = np.where(np.abs(z[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1)[:, None]
    y = np.cross(z, x)
    frame = np.stack([x, y, z], axis=1)  # (n, 3 axes, 3)
    normals = np.einsum("vk,nkc->nvc", template.unit, frame)
    pos = starts[:, None] + radius * normals + (template.t[None, :, None] * length[:, None, None]) * z[:, None]
    V = len(template.unit)
    tris = template.triangles[None] + (V * np.arange(n))[:, None, None]
    return Body(
        positions=pos.reshape(-1, 3),
        normals=normals.reshape(-1, 3),
        triangles=tris.reshape(-1, 3),
        joint=np.repeat(np.asarray(joints, np.int64), V),
    )


def bones_and_joints(
    rest: np.ndarray, parents: np.ndarray, end_parents: np.ndarray, end_points: np.ndarray, scale: float = 1.0
) -> tuple[Body, Body]:
    """The bones (parent to child, and joint to each End Site; zero-length ones left out) and
    the joints' spheres, in the rest pose `rest` (J, 3). Sizes are the renderer's, in metres,
    times `scale` (the units of `rest` per metre)."""
    parents = np.asarray(parents)
    child = np.flatnonzero(parents >= 0)
    starts = np.concatenate([rest[parents[child]], rest[end_parents]])
    ends = np.concatenate([rest[child], end_points])
    carriers = np.concatenate([parents[child], end_parents]).astype(np.int64)
    keep = np.linalg.norm(ends - starts, axis=1) > 1e-9 * scale
    template = capsule_template()
    bones = place(template, starts[keep], ends[keep], BONE_RADIUS * scale, carriers[keep])
    spheres = place(capsule_template(8, 3, sphere=True), rest, rest, JOINT_RADIUS * scale, np.arange(len(rest)))
    return bones, spheres
