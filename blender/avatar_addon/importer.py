"""Import a BVH file into Blender as an armature with its action (Blender's own importer).

Only `bpy` and the standard library: this module runs inside Blender, from the
add-on and from the headless scripts in blender/scripts/.
"""

from __future__ import annotations

import builtins
import math
from dataclasses import dataclass

import bpy

_PATCHED = "_avatar_open_without_U"


def scene_clear() -> None:
    """Remove every object, armature, action, mesh and material (a clean scene for the next import)."""
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for coll in (bpy.data.armatures, bpy.data.actions, bpy.data.meshes, bpy.data.materials):
        for item in list(coll):
            coll.remove(item)


def patch_bvh_importer_open() -> None:
    """Make Blender 3.4's BVH importer work on Python 3.11.

    io_anim_bvh.import_bvh calls ``open(path, 'rU')``; the 'U' mode was removed in
    Python 3.11. We give that module an ``open`` that drops the 'U' (idempotent).
    """
    from io_anim_bvh import import_bvh

    current = getattr(import_bvh, "open", builtins.open)
    if getattr(current, _PATCHED, False):
        return

    def open_without_u(file, mode="r", *args, **kwargs):
        if isinstance(mode, str) and "U" in mode:
            mode = mode.replace("U", "") or "r"
        return builtins.open(file, mode, *args, **kwargs)

    setattr(open_without_u, _PATCHED, True)
    import_bvh.open = open_without_u


@dataclass(frozen=True)
class BvhFrameInfo:
    frames: int
    frame_time: float | None


def read_bvh_frame_info(path: str) -> BvhFrameInfo:
    """`Frames:` and `Frame Time:` of a BVH file, read as text the way Blender's importer reads them."""
    frames = 0
    frame_time = None
    with builtins.open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            words = line.split()
            if len(words) == 2 and words[0].lower() == "frames:":
                frames = int(words[1])
            elif len(words) == 3 and words[0].lower() == "frame" and words[1].lower() == "time:":
                frame_time = float(words[2])
                break
    return BvhFrameInfo(frames, frame_time)


def scene_set_fps(scene, frame_time: float) -> None:
    """Scene fps = 1 / frame_time exactly: integer fps, fractional part in fps_base."""
    fps = 1.0 / frame_time
    whole = max(1, int(round(fps)))
    scene.render.fps = whole
    scene.render.fps_base = whole / fps


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def import_bvh_armature(context, path: str, frame_start: int = 1):
    """Import `path` as an armature (Blender's default axes: -Z forward, Y up), set the
    scene's fps from its Frame Time and its frame range to the motion's frames.

    Returns the armature object. Raises RuntimeError with a readable message on failure.
    """
    patch_bvh_importer_open()
    info = read_bvh_frame_info(path)
    if info.frame_time is None or not (info.frame_time > 0 and math.isfinite(info.frame_time)):
        raise RuntimeError(f"{path}: no positive 'Frame Time:' in its MOTION section")
    from bpy_extras.io_utils import axis_conversion
    from io_anim_bvh import import_bvh

    errors: list[str] = []

    def report(kind, message):
        if "ERROR" in kind:
            errors.append(str(message))

    before = set(bpy.data.objects)
    try:
        # what File > Import > Motion Capture (.bvh) runs, with its default axes and options
        result = import_bvh.load(
            context,
            path,
            target="ARMATURE",
            rotate_mode="NATIVE",
            global_scale=1.0,
            use_cyclic=False,
            frame_start=frame_start,
            global_matrix=axis_conversion(from_forward="-Z", from_up="Y").to_4x4(),
            use_fps_scale=False,
            update_scene_fps=False,
            update_scene_duration=False,
            report=report,
        )
    except Exception as exc:  # its parser raises bare Exception, IndexError, ValueError...
        raise RuntimeError(f"Blender's BVH importer cannot read {path}: {type(exc).__name__}: {exc}") from None
    if errors or "FINISHED" not in result:
        raise RuntimeError(f"Blender's BVH importer failed on {path}: {'; '.join(errors) or result}")
    new = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
    if not new:
        raise RuntimeError(f"Blender's BVH importer made no armature from {path}")
    arm = new[0]
    scene = context.scene
    scene_set_fps(scene, info.frame_time)
    frames = action_frame_count(arm) or info.frames
    scene.frame_start = frame_start
    scene.frame_end = frame_start + max(frames, 1) - 1
    scene.frame_set(frame_start)
    return arm


def action_frame_count(arm) -> int:
    """Number of keyed frames of the armature's action (0 without one).

    Blender's importer keys every frame on every curve, so the longest curve counts.
    (Action.frame_range cannot say 1: a single-key action reports a range of length 1.)
    """
    ad = arm.animation_data
    if ad is None or ad.action is None:
        return 0
    return max((len(fc.keyframe_points) for fc in ad.action.fcurves), default=0)
