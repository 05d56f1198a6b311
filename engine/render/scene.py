"""The avatar's scene: instanced capsule bones, joint spheres, a ground grid and a shadow.

Geometry is built once per skeleton; each frame only the instance matrices change
(`bone_matrices`, `joint_matrices`, `shadow_projection` are pure numpy). A bone is an
open 8-sided cylinder from parent to child and every joint a low-poly sphere of the
same radius, so bone + joints read as capsules. All bones are ONE instanced mesh
(one draw call); the joints another; the ground shadow (bones and joints flattened
onto the floor along the light: one flat colour, so only the outline shows, and the
shadow's shapes are coarser, 6-sided bones and 20-face joints, a quarter of the
triangles for the same blob to within a pixel) two more, the grid one, and the contact cue one
(a ring on the floor under every point within a few centimetres of it: planted feet,
and foot skating, show at a glance).

Everything is drawn with pyrender's FLAT shader (a colour per vertex, no lighting
maths: the PBR shader costs ~3x the frame on llvmpipe). The avatar still looks lit:
shading for one key light is baked into the vertex colours, and every instance is
turned so its baked bright side faces that light (cylinders roll about their axis,
spheres turn), which, for these symmetric shapes, is the same picture as lighting.
The key light sits above-left of the camera, so the avatar reads from any orbit.
"""

from __future__ import annotations

import numpy as np

from . import configure_opengl, ensure_platform
from .spec import Skeleton, Style

ensure_platform()
configure_opengl()

import pyrender  # noqa: E402
import trimesh  # noqa: E402

AMBIENT, DIFFUSE = 0.42, 0.62


def _shade(base_rgb, lambert: np.ndarray) -> np.ndarray:
    """(V,) cosines -> (V, 4) sRGB vertex colours for `base_rgb`, lit by one key light."""
    lin = (np.asarray(base_rgb, float) / 255.0) ** 2.2
    k = AMBIENT + DIFFUSE * np.clip(lambert, 0.0, 1.0)
    rgb = np.clip(lin[None] * k[:, None], 0.0, 1.0) ** (1 / 2.2)
    return np.c_[rgb, np.ones(len(rgb))]


def _cylinder(base_rgb, sides: int = 10) -> trimesh.Trimesh:
    """Open cylinder of radius 1 from z=0 to z=1; shading baked for a light along local +x."""
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a)], axis=1)
    v = np.concatenate([np.c_[ring, np.zeros(sides)], np.c_[ring, np.ones(sides)]])
    i = np.arange(sides)
    j = (i + 1) % sides
    faces = np.concatenate([np.stack([i, j, j + sides], 1), np.stack([i, j + sides, i + sides], 1)])
    colours = _shade(base_rgb, np.concatenate([ring[:, 0], ring[:, 0]]))
    return trimesh.Trimesh(vertices=v, faces=faces, vertex_colors=colours, process=False)


def _sphere(base_rgb, subdivisions: int = 1) -> trimesh.Trimesh:
    """Unit icosphere; shading baked for a light along local +z."""
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return trimesh.Trimesh(
        vertices=s.vertices, faces=s.faces, vertex_colors=_shade(base_rgb, s.vertices[:, 2]), process=False
    )


def _unlit_mesh(tm: trimesh.Trimesh, rgb, poses) -> pyrender.Mesh:
    """One colour, whatever the light (shadows)."""
    c = np.asarray(rgb, float) / 255.0
    mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=(*c, 1.0))
    return pyrender.Mesh([pyrender.Primitive(positions=tm.vertices, indices=tm.faces, material=mat, poses=poses)])


def _baked_mesh(tm: trimesh.Trimesh, poses) -> pyrender.Mesh:
    mat = pyrender.MetallicRoughnessMaterial(baseColorFactor=(1.0, 1.0, 1.0, 1.0))
    colours = np.asarray(tm.visual.vertex_colors, float) / 255.0  # type: ignore[union-attr]  # built with vertex colours
    return pyrender.Mesh(
        [pyrender.Primitive(positions=tm.vertices, indices=tm.faces, color_0=colours, material=mat, poses=poses)]
    )


def key_light(camera_pose: np.ndarray) -> np.ndarray:
    """Unit vector towards the key light: above and to the left of the viewer."""
    d = camera_pose[:3, :3] @ np.array([-0.45, 0.75, 0.55])
    return d / np.linalg.norm(d)


def bone_matrices(points: np.ndarray, bones: np.ndarray, radius: float, to_light=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(B, 4, 4) instance matrices mapping the unit cylinder onto each bone.

    Each cylinder is rolled about its axis so that its local +x (where its shading is
    baked bright) faces the light: the bones look lit at no shading cost.
    """
    light = np.asarray(to_light, float)
    a, b = points[bones[:, 0]], points[bones[:, 1]]
    z = b - a
    length = np.linalg.norm(z, axis=1)
    safe = np.where(length > 1e-9, length, 1.0)
    zn = z / safe[:, None]
    zn[length <= 1e-9] = (0.0, 1.0, 0.0)
    x = light[None] - (zn @ light)[:, None] * zn
    n = np.linalg.norm(x, axis=1)
    bad = n < 1e-6
    if bad.any():  # bone along the light: any perpendicular
        helper = np.where(np.abs(zn[bad, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
        x[bad] = np.cross(helper, zn[bad])
        n[bad] = np.linalg.norm(x[bad], axis=1)
    x /= n[:, None]
    y = np.cross(zn, x)
    m = np.zeros((len(bones), 4, 4))
    m[:, :3, 0] = x * radius
    m[:, :3, 1] = y * radius
    m[:, :3, 2] = zn * np.maximum(length, 1e-6)[:, None]
    m[:, :3, 3] = a
    m[:, 3, 3] = 1.0
    return m


def joint_matrices(points: np.ndarray, radius: float, to_light=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(N, 4, 4) instance matrices for the unit sphere at each point, lit pole towards the light."""
    z = np.asarray(to_light, float)
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1) * radius
    m = np.zeros((len(points), 4, 4))
    m[:, :3, :3] = R
    m[:, :3, 3] = points
    m[:, 3, 3] = 1.0
    return m


def _ring(sides: int = 16, inner: float = 0.6) -> trimesh.Trimesh:
    """A flat ring of outer radius 1 in the y = 0 plane (facing up)."""
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.stack([np.cos(a), np.zeros(sides), np.sin(a)], axis=1)
    v = np.concatenate([ring, ring * inner])
    i = np.arange(sides)
    j = (i + 1) % sides
    faces = np.concatenate([np.stack([i, j + sides, j], 1), np.stack([i, i + sides, j + sides], 1)])
    return trimesh.Trimesh(vertices=v, faces=faces, process=False)


def contact_matrices(points: np.ndarray, floor: float, height: float, radius: float) -> tuple[np.ndarray, int]:
    """(N, 4, 4) and K: a ring on the floor under each of the K points within `height` of it
    (in point order, first), then zero matrices (an instance that collapses to a point and
    draws no pixels). Only the first K need drawing: most points are off the floor."""
    p = points[points[:, 1] - floor < height]
    m = np.zeros((len(points), 4, 4))
    k = len(p)
    m[:k, 0, 0] = m[:k, 2, 2] = radius
    m[:k, 1, 1] = 1.0
    m[:k, 0, 3] = p[:, 0]
    m[:k, 1, 3] = floor + 3e-3
    m[:k, 2, 3] = p[:, 2]
    m[:k, 3, 3] = 1.0
    return m, k


def shadow_projection(floor: float, light_direction) -> np.ndarray:
    """4x4 matrix flattening world points onto y = floor along the light (kept invertible)."""
    d = np.asarray(light_direction, float)
    d = d / np.linalg.norm(d)
    if d[1] > -0.05:
        d = np.array([0.0, -1.0, 0.0])
    s = np.eye(4)
    # p' = p - d * (p.y - floor) / d.y, then squash y to a sliver above the floor
    s[0, 1] = -d[0] / d[1]
    s[2, 1] = -d[2] / d[1]
    s[0, 3] = d[0] / d[1] * floor
    s[2, 3] = d[2] / d[1] * floor
    s[1, 1] = 1e-3
    s[1, 3] = floor * (1 - 1e-3) + 2e-3
    return s


def grid_lines(style: Style, floor: float) -> np.ndarray:
    """(2L, 3) endpoints of the ground grid lines, centred on the origin."""
    e, step = style.grid_extent, style.grid_spacing
    ticks = np.arange(-e, e + 1e-9, step)
    a = np.stack(
        [
            np.c_[ticks, np.full_like(ticks, floor), np.full_like(ticks, -e)],
            np.c_[ticks, np.full_like(ticks, floor), np.full_like(ticks, e)],
        ],
        1,
    )
    b = np.stack(
        [
            np.c_[np.full_like(ticks, -e), np.full_like(ticks, floor), ticks],
            np.c_[np.full_like(ticks, e), np.full_like(ticks, floor), ticks],
        ],
        1,
    )
    return np.concatenate([a, b]).reshape(-1, 3)


class AvatarScene:
    """A pyrender Scene for one skeleton; `update(points, camera_pose)` poses it for a frame.

    Owned by the renderer (GL resources live in its context): build and use it on the
    renderer's thread.
    """

    def __init__(self, skeleton: Skeleton, style: Style = Style(), floor: float = 0.0):
        self.skeleton, self.style, self.floor = skeleton, style, floor
        self.bones = skeleton.bones
        n = len(skeleton.parents)
        self.scene = pyrender.Scene(
            bg_color=(*np.asarray(style.background) / 255.0, 1.0), ambient_light=(0.35, 0.35, 0.38)
        )
        eye = np.eye(4)
        nb = max(len(self.bones), 1)
        self._bone_mesh = _baked_mesh(_cylinder(style.bone), np.repeat(eye[None], nb, 0))
        self._joint_mesh = _baked_mesh(_sphere(style.joint), np.repeat(eye[None], n, 0))
        # draw order: grid, shadows, then the avatar over them
        self.draw_order: list[pyrender.Node] = []  # the mesh nodes, in the order they are drawn
        self._grid_node = None
        self._grid_at: tuple[float, float, float] | None = None
        if style.show_grid:
            c = np.asarray(style.grid, float) / 255.0
            prim = pyrender.Primitive(
                positions=grid_lines(style, 0.0),
                mode=pyrender.constants.GLTF.LINES,
                material=pyrender.MetallicRoughnessMaterial(baseColorFactor=(*c, 1.0)),
            )
            self._grid_node = self.scene.add(pyrender.Mesh([prim]))
            self.draw_order.append(self._grid_node)
        self._shadow_meshes = []
        if style.show_shadow:  # coarser shapes: flattened to one colour, only the outline shows
            self._shadow_meshes = [
                _unlit_mesh(_cylinder(style.shadow, 6), style.shadow, np.repeat(eye[None], nb, 0)),
                _unlit_mesh(_sphere(style.shadow, 0), style.shadow, np.repeat(eye[None], n, 0)),
            ]
            for m in self._shadow_meshes:
                self.draw_order.append(self.scene.add(m))
        self._contact_mesh = None
        if style.show_contacts:
            self._contact_mesh = _unlit_mesh(_ring(), style.contact, np.repeat(eye[None], n, 0))
            self.draw_order.append(self.scene.add(self._contact_mesh))
        self.draw_order.append(self.scene.add(self._bone_mesh))
        self.draw_order.append(self.scene.add(self._joint_mesh))
        self._highlight_mesh = _baked_mesh(_sphere(style.highlight), eye[None])
        self.draw_order.append(self.scene.add(self._highlight_mesh))
        self._to_light = np.array([0.0, 1.0, 0.0])
        self._camera = pyrender.PerspectiveCamera(yfov=np.radians(40.0))
        self._camera_node = self.scene.add(self._camera, pose=np.eye(4))
        self.set_floor(floor)

    def set_floor(self, floor: float) -> None:
        """Put the ground (grid and shadow) at height `floor`, metres."""
        self.floor = float(floor)
        self._shadow = shadow_projection(self.floor, self.style.light_direction)
        self._grid_at = None

    def place_grid(self, centre) -> None:
        """Keep the grid under `centre` (3,), snapped to whole grid cells so lines never swim."""
        if self._grid_node is None:
            return
        step = self.style.grid_spacing
        at = (round(float(centre[0]) / step) * step, self.floor, round(float(centre[2]) / step) * step)
        if at != self._grid_at:
            pose = np.eye(4)
            pose[:3, 3] = at
            self.scene.set_pose(self._grid_node, pose)
            self._grid_at = at

    def instance_poses(
        self, points: np.ndarray, highlight: int | None = None
    ) -> list[tuple[pyrender.Primitive, np.ndarray, int]]:
        """(primitive, new instance matrices, how many of them to draw) for one frame's
        points (N, 3), metres; point `highlight`, if given, gets a larger sphere in the
        highlight colour. The matrices keep their count from frame to frame (the instance
        buffers' size); past the count to draw they are zero (nothing to see)."""
        s = self.style
        bones = (
            bone_matrices(points, self.bones, s.bone_radius, self._to_light) if len(self.bones) else np.zeros((1, 4, 4))
        )
        joints = joint_matrices(points, s.joint_radius, self._to_light)
        out = [
            (self._bone_mesh.primitives[0], bones, len(bones)),
            (self._joint_mesh.primitives[0], joints, len(joints)),
        ]
        if highlight is not None and 0 <= highlight < len(points):
            mark, marks = joint_matrices(points[[highlight]], 2.2 * s.joint_radius, self._to_light), 1
        else:
            mark, marks = np.zeros((1, 4, 4)), 0  # scaled to nothing
            mark[0, 3, 3] = 1.0
        out.append((self._highlight_mesh.primitives[0], mark, marks))
        if self._shadow_meshes:
            out += [
                (self._shadow_meshes[0].primitives[0], self._shadow @ bones, len(bones)),
                (self._shadow_meshes[1].primitives[0], self._shadow @ joints, len(joints)),
            ]
        if self._contact_mesh is not None:
            rings, near = contact_matrices(points, self.floor, s.contact_height, s.contact_radius)
            out.append((self._contact_mesh.primitives[0], rings, near))
        return out

    def set_camera(self, pose: np.ndarray, fov_y_deg: float, znear: float, zfar: float, aspect: float) -> None:
        self._to_light = key_light(pose)
        self._camera.yfov = np.radians(fov_y_deg)
        self._camera.znear, self._camera.zfar = znear, zfar
        self._camera.aspectRatio = aspect
        self.scene.set_pose(self._camera_node, pose)
