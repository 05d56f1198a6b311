"""glTF 2.0 out: a skinned, animated avatar that plays as it is in any viewer (pygltflib).

What a file holds (docs/export.md):

* **A skin.** Every joint is a node named as in the skeleton, in the rest pose (its
  translation the joint's OFFSET, its rotation the identity; the root where the motion
  starts), with inverse bind matrices for that pose.
* **One animation.** The root's translation and every joint's rotation, one key per frame
  at the motion's frame rate, LINEAR (joints with moving position channels get their
  translations too).
* **A mesh.** A capsule per bone and a sphere per joint, as the renderer draws them, each
  skinned rigidly to the joint that carries it.
* **Units and axes.** Metres, +Y up, +Z forward (the maximal skeleton's own; a motion on a
  rig in other units or axes is scaled and turned exactly: every offset and position by
  the scale and the axis change, every local rotation conjugated by it).

``.glb`` is the binary container; ``.gltf`` is JSON with its buffer embedded (one file).
pygltflib is imported here, lazily, so the core never needs it.
"""

from __future__ import annotations

import base64
import os
from dataclasses import dataclass

import numpy as np

from engine import quat
from engine.errors import AvatarError
from engine.motion import Motion, rest_positions

from . import capsules

FLOAT, UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT = 5126, 5121, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
SUFFIXES = (".glb", ".gltf")


class GltfError(AvatarError, ValueError):
    """A motion that cannot be written as glTF, or a glTF file that does not read back."""


def in_gltf_frame(motion: Motion, metres_per_unit: float = 1.0, axes: np.ndarray | None = None) -> Motion:
    """The same motion in metres and glTF's axes: offsets, root and translations scaled by
    `metres_per_unit` and turned by `axes` (3x3, the file's world -> +Y up, +Z forward: new =
    axes @ old), every local rotation conjugated by that turn, so every joint's world
    position is ``metres_per_unit * axes @`` the old one."""
    A = np.eye(3) if axes is None else np.asarray(axes, float).reshape(3, 3)
    if not np.allclose(A @ A.T, np.eye(3), atol=1e-9) or np.linalg.det(A) < 0:
        raise GltfError(f"the axis change is not a rotation: {A.tolist()}")
    s = float(metres_per_unit)
    if not (np.isfinite(s) and s > 0):
        raise GltfError(f"the scale must be a positive number of metres per unit, not {metres_per_unit}")
    if s == 1.0 and np.array_equal(A, np.eye(3)):
        return motion
    qa = quat.from_matrix(A)
    rot = quat.mul(quat.mul(np.broadcast_to(qa, motion.rotations.shape), motion.rotations), quat.conj(qa))
    turn = lambda v: (np.asarray(v, float) @ A.T) * s  # noqa: E731
    return motion.replace(
        offsets=turn(motion.offsets),
        root=turn(motion.root),
        rotations=rot,
        end_offsets=turn(motion.end_offsets),
        translations=None if motion.translations is None else turn(motion.translations),
    )


@dataclass
class _Blob:
    """The one buffer: arrays appended 4-byte aligned, each its own buffer view."""

    parts: list
    size: int = 0

    def view(self, data: np.ndarray) -> tuple[int, int]:
        """(offset, length) of `data` appended."""
        raw = np.ascontiguousarray(data).tobytes()
        offset = self.size
        self.parts.append(raw)
        self.size += len(raw)
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        return offset, len(raw)

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _srgb_to_linear(rgb) -> list[float]:
    return [float((c / 255.0) ** 2.2) for c in rgb] + [1.0]


def build_gltf(motion: Motion, name: str = "motion"):
    """(pygltflib.GLTF2, the buffer's bytes) for `motion`, which is already in metres and
    glTF's axes (see ``in_gltf_frame``)."""
    import pygltflib as g

    F, J = motion.num_frames, motion.num_joints
    if F < 1:
        raise GltfError("the motion has no frames")
    if not (np.all(np.isfinite(motion.rotations)) and np.all(np.isfinite(motion.root))):
        raise GltfError("the motion has numbers that are not finite")
    if not (motion.frame_time > 0 and np.isfinite(motion.frame_time)):
        raise GltfError(f"the frame time must be positive, not {motion.frame_time}")
    parents = np.asarray(motion.parents)
    rest_offsets = np.array(motion.offsets, float)
    rest_offsets[0] = motion.root[0]  # the rest pose stands where the motion starts
    rest = rest_positions(rest_offsets, parents)
    end_points = rest[motion.end_parents] + motion.end_offsets if len(motion.end_parents) else np.zeros((0, 3))

    blob = _Blob([])
    accessors: list = []
    views: list = []

    def accessor(data: np.ndarray, ctype: int, kind: str, target: int | None = None, bounds: bool = False) -> int:
        offset, length = blob.view(data)
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=length, target=target))
        count = len(data)
        a = g.Accessor(bufferView=len(views) - 1, byteOffset=0, componentType=ctype, count=count, type=kind)
        if bounds:
            flat = np.asarray(data).reshape(count, -1)
            a.min, a.max = flat.min(axis=0).tolist(), flat.max(axis=0).tolist()
        accessors.append(a)
        return len(accessors) - 1

    # -- the mesh: capsules in the rest pose, each vertex carried by one joint
    bones, spheres = capsules.bones_and_joints(rest, parents, motion.end_parents, end_points)
    joint_type = UNSIGNED_BYTE if J <= 256 else UNSIGNED_SHORT
    primitives = []
    for material, body in enumerate((bones, spheres)):
        if len(body.positions) == 0:
            continue
        V = len(body.positions)
        joints4 = np.zeros((V, 4), np.uint8 if joint_type == UNSIGNED_BYTE else np.uint16)
        joints4[:, 0] = body.joint
        weights4 = np.zeros((V, 4), np.float32)
        weights4[:, 0] = 1.0
        idx_type, idx_dtype = (UNSIGNED_SHORT, np.uint16) if V < 65535 else (UNSIGNED_INT, np.uint32)
        attributes = g.Attributes(
            POSITION=accessor(body.positions.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, bounds=True),
            NORMAL=accessor(body.normals.astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER),
            JOINTS_0=accessor(joints4, joint_type, "VEC4", ARRAY_BUFFER),
            WEIGHTS_0=accessor(weights4, FLOAT, "VEC4", ARRAY_BUFFER),
        )
        indices = accessor(body.triangles.reshape(-1).astype(idx_dtype), idx_type, "SCALAR", ELEMENT_ARRAY_BUFFER)
        primitives.append(g.Primitive(attributes=attributes, indices=indices, material=material))
    materials = [
        g.Material(
            name=label,
            pbrMetallicRoughness=g.PbrMetallicRoughness(
                baseColorFactor=_srgb_to_linear(rgb), metallicFactor=0.0, roughnessFactor=0.8
            ),
        )
        for label, rgb in (("bone", capsules.BONE_RGB), ("joint", capsules.JOINT_RGB))
    ]

    # -- the skin: joints as nodes in the rest pose; inverse bind matrices of that pose
    nodes = []
    children: list[list[int]] = [[] for _ in range(J)]
    for j in range(1, J):
        children[parents[j]].append(j)
    for j in range(J):
        nodes.append(g.Node(name=motion.names[j], translation=rest_offsets[j].tolist(), children=children[j] or []))
    ibm = np.tile(np.eye(4, dtype=np.float64), (J, 1, 1))
    ibm[:, :3, 3] = -rest
    ibm_accessor = accessor(ibm.transpose(0, 2, 1).astype(np.float32), FLOAT, "MAT4")  # column-major
    mesh_node = len(nodes)
    nodes.append(g.Node(name=f"{name} body", mesh=0, skin=0))
    skin = g.Skin(name=f"{name} skeleton", joints=list(range(J)), inverseBindMatrices=ibm_accessor, skeleton=0)

    # -- the animation: one key per frame, LINEAR; glTF's quaternions are (x, y, z, w)
    times = (np.arange(F, dtype=np.float64) * motion.frame_time).astype(np.float32)
    time_accessor = accessor(times, FLOAT, "SCALAR", bounds=True)
    q = quat.unroll(quat.normalize(motion.rotations), axis=0)
    xyzw = np.ascontiguousarray(q[..., [1, 2, 3, 0]].transpose(1, 0, 2), dtype=np.float32)  # (J, F, 4)
    samplers, channels = [], []

    def animate(node: int, path: str, values: np.ndarray, kind: str) -> None:
        samplers.append(
            g.AnimationSampler(input=time_accessor, output=accessor(values, FLOAT, kind), interpolation="LINEAR")
        )
        channels.append(
            g.AnimationChannel(sampler=len(samplers) - 1, target=g.AnimationChannelTarget(node=node, path=path))
        )

    animate(0, "translation", motion.root.astype(np.float32), "VEC3")
    if motion.translations is not None:
        moving = np.flatnonzero(np.ptp(motion.translations[:, 1:], axis=0).max(axis=1) > 0) + 1
        for j in moving:
            animate(int(j), "translation", motion.translations[:, j].astype(np.float32), "VEC3")
    rotation_view = blob.view(xyzw)
    views.append(g.BufferView(buffer=0, byteOffset=rotation_view[0], byteLength=rotation_view[1]))
    for j in range(J):  # one view, an accessor per joint
        accessors.append(
            g.Accessor(bufferView=len(views) - 1, byteOffset=j * F * 16, componentType=FLOAT, count=F, type="VEC4")
        )
        samplers.append(g.AnimationSampler(input=time_accessor, output=len(accessors) - 1, interpolation="LINEAR"))
        channels.append(
            g.AnimationChannel(sampler=len(samplers) - 1, target=g.AnimationChannelTarget(node=j, path="rotation"))
        )

    data = blob.bytes()
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator=f"avatar {_version()} (pygltflib)"),
        scene=0,
        scenes=[g.Scene(name=name, nodes=[0, mesh_node])],
        nodes=nodes,
        meshes=[g.Mesh(name=f"{name} body", primitives=primitives)],
        materials=materials,
        skins=[skin],
        animations=[g.Animation(name=name, samplers=samplers, channels=channels)],
        accessors=accessors,
        bufferViews=views,
        buffers=[g.Buffer(byteLength=len(data))],
    )
    return gltf, data


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("avatar")
    except PackageNotFoundError:
        return "(source)"


def save_gltf(
    motion: Motion,
    path: str | os.PathLike,
    metres_per_unit: float = 1.0,
    axes: np.ndarray | None = None,
    name: str | None = None,
) -> None:
    """Write `motion` as glTF 2.0: binary for a .glb path, JSON with its buffer embedded for
    .gltf. `metres_per_unit` and `axes` say how the motion's units and axes become glTF's
    (``in_gltf_frame``); the maximal skeleton's are already (1, identity)."""
    path = os.fspath(path)
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in SUFFIXES:
        raise GltfError(f"{path}: a glTF file's name ends in .glb or .gltf")
    label = name or os.path.splitext(os.path.basename(path))[0] or "motion"
    gltf, data = build_gltf(in_gltf_frame(motion, metres_per_unit, axes), label)
    if suffix == ".glb":
        gltf.set_binary_blob(data)
        gltf.save_binary(path)
    else:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode("ascii")
        gltf.save_json(path)


@dataclass(frozen=True)
class GltfSummary:
    """What a glTF file written by ``save_gltf`` holds, read back."""

    names: tuple[str, ...]
    frames: int
    duration: float
    vertices: int


def read_gltf_summary(path: str | os.PathLike) -> GltfSummary:
    """The joints, keys and mesh size of a glTF file (GltfError when it holds no skin and animation)."""
    import warnings

    import pygltflib as g

    try:
        with warnings.catch_warnings():  # pygltflib warns, then fails, on what is not glTF
            warnings.simplefilter("ignore")
            gltf = g.GLTF2().load(os.fspath(path))
    except Exception as exc:  # noqa: BLE001 - pygltflib raises whatever its parser met
        raise GltfError(f"{path}: not a glTF file pygltflib can read ({type(exc).__name__}: {exc})") from None
    if gltf is None or not gltf.skins or not gltf.animations:
        raise GltfError(f"{path}: no skin or no animation in it")
    names = tuple(gltf.nodes[j].name or "" for j in gltf.skins[0].joints)
    times = gltf.accessors[gltf.animations[0].samplers[0].input]
    vertices = sum(gltf.accessors[p.attributes.POSITION].count for m in gltf.meshes for p in m.primitives)
    return GltfSummary(names, int(times.count), float(times.max[0]) if times.max else 0.0, int(vertices))
