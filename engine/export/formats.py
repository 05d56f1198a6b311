"""Which format a file name asks for, the writer for it, and the check that reads it back.

A name ending in ``.glb`` or ``.gltf`` is glTF 2.0, ``.fbx`` is FBX (through Blender), and
any other name is BVH, as before. Shared by `avatar synth`, `avatar convert` and the TUI's
save dialog, which write through avatar/outputs.py (a temporary name, this check, then the
rename), so the file's real name decides its format and the temporary one keeps its suffix.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from engine.motion import Motion

SUFFIXES = {".glb": "gltf", ".gltf": "gltf", ".fbx": "fbx"}
WRITABLE = ".bvh, .glb, .gltf or .fbx"


def kind_of(path: str | os.PathLike) -> str:
    """ "bvh", "gltf" or "fbx", from the name's suffix (any case)."""
    return SUFFIXES.get(Path(path).suffix.lower(), "bvh")


def check_can_write(path: str | os.PathLike) -> None:
    """Before any work: FbxError when `path` asks for FBX and there is no Blender to write it."""
    if kind_of(path) == "fbx":
        from .fbx import require_blender

        require_blender(path)


def save_motion(
    motion: Motion,
    path: str | os.PathLike,
    *,
    name: str | None = None,
    keep_channels: bool = False,
    metres_per_unit: float = 1.0,
    axes: np.ndarray | tuple | None = None,
) -> None:
    """Write `motion` in the format `path` names. keep_channels: BVH keeps the motion's channel
    layout (a rig's own); metres_per_unit and axes: how its units and axes become glTF's
    metres and +Y up (a rig's MappingReport.scale and .axes; the maximal skeleton's are 1
    and the identity). name: what the glTF/FBX calls the motion (default: the file's stem)."""
    kind = kind_of(path)
    if kind == "bvh":
        from engine.bvh.writer import save_bvh

        save_bvh(motion, path, keep_channels=keep_channels)
        return
    A = None if axes is None else np.asarray(axes, float)
    if kind == "gltf":
        from .gltf import save_gltf

        save_gltf(motion, path, metres_per_unit, A, name=name)
    else:
        from .fbx import save_fbx

        save_fbx(motion, path, metres_per_unit, A, name=name)


def check_written(path: str | os.PathLike, frames: int, joints: int | None = None) -> Callable[[Path], None]:
    """A check for avatar.outputs.written: the file (of the format `path` names) reads back
    with `frames` frames (and `joints` joints when given); ValueError if not."""
    kind = kind_of(path)

    def check(tmp: Path) -> None:
        if kind == "bvh":
            from engine.bvh.reader import load_bvh

            back = load_bvh(tmp)
            got_frames, got_joints = back.num_frames, back.num_joints
        elif kind == "gltf":
            from .gltf import read_gltf_summary

            summary = read_gltf_summary(tmp)
            got_frames, got_joints = summary.frames, len(summary.names)
        else:
            from .fbx import check_fbx

            check_fbx(tmp)
            return
        if got_frames != frames or (joints is not None and got_joints != joints):
            raise ValueError(f"read back {got_frames} frames, {got_joints} joints")

    return check
