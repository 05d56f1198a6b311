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
from typing import Protocol

import numpy as np

from engine.motion import Motion

SUFFIXES = {".glb": "gltf", ".gltf": "gltf", ".fbx": "fbx"}
WRITABLE = ".bvh, .glb, .gltf or .fbx"
SAVE_SUFFIXES = (".bvh", ".glb", ".gltf", ".fbx")  # what a save dialog takes


def kind_of(path: str | os.PathLike) -> str:
    """ "bvh", "gltf" or "fbx", from the name's suffix (any case)."""
    return SUFFIXES.get(Path(path).suffix.lower(), "bvh")


def check_can_write(path: str | os.PathLike) -> None:
    """Before any work: FbxError when `path` asks for FBX and there is no Blender to write it."""
    if kind_of(path) == "fbx":
        from .fbx import require_blender

        require_blender(path)


class RigUnits(Protocol):
    """What the writers need of a rig: engine.retarget.maximal.MappingReport has both."""

    @property
    def scale(self) -> float: ...  # metres per unit of the rig

    @property
    def axes(self) -> tuple: ...  # 3x3 rows: the rig's world -> +Y up, +Z forward


def save_motion(
    motion: Motion, path: str | os.PathLike, *, name: str | None = None, rig: RigUnits | None = None
) -> None:
    """Write `motion` in the format `path` names. rig: the motion is on a user's rig (the
    OntoReport's .rig): BVH keeps the rig's channel layout, and glTF/FBX turn its units and
    axes into metres and +Y up. name: what a glTF/FBX calls the motion (default: the file's stem)."""
    kind = kind_of(path)
    if kind == "bvh":
        from engine.bvh.writer import save_bvh

        save_bvh(motion, path, keep_channels=rig is not None)
        return
    scale, axes = (1.0, None) if rig is None else (float(rig.scale), np.asarray(rig.axes, float))
    if kind == "gltf":
        from .gltf import save_gltf

        save_gltf(motion, path, scale, axes, name=name)
    else:
        from .fbx import save_fbx

        save_fbx(motion, path, scale, axes, name=name)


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
