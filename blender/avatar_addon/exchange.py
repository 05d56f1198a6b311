"""glTF in and FBX out with Blender's own add-ons (io_scene_gltf2, io_scene_fbx).

Only `bpy` and the standard library: this module runs inside Blender, from the add-on
and from the headless scripts in blender/scripts/ (`avatar synth -o OUT.fbx` runs
write_fbx.py, which uses it).
"""

from __future__ import annotations

import bpy

from .importer import scene_set_fps


def patch_numpy_bool() -> None:
    """Make Blender 3.4's glTF importer work with numpy 1.24 (Debian 12's python3-numpy).

    io_scene_gltf2 still writes ``np.bool``, an alias numpy 1.24 removed; we give numpy the
    alias back (it was ``bool``). Without numpy at all, the importer cannot run: say how to
    install it."""
    try:
        import numpy as np
    except ImportError:
        raise RuntimeError(
            "Blender's glTF importer needs numpy, which Blender's Python lacks: apt-get install python3-numpy"
        ) from None
    if "bool" not in np.__dict__:
        np.bool = bool


def new_objects(before: set, kind: str) -> list:
    return [o for o in bpy.data.objects if o not in before and o.type == kind]


def import_gltf_armature(context, path: str, frame_time: float | None = None):
    """Import a .glb/.gltf with Blender's importer; returns its armature. With `frame_time`,
    the scene's fps is set to 1 / frame_time first (the importer turns key times into
    frames at the scene's fps) and the scene's range to the action's. RuntimeError on failure."""
    patch_numpy_bool()
    if frame_time is not None:
        scene_set_fps(context.scene, frame_time)
    before = set(bpy.data.objects)
    try:
        result = bpy.ops.import_scene.gltf(filepath=path)
    except Exception as exc:  # the operator raises RuntimeError with the importer's message
        raise RuntimeError(f"Blender's glTF importer cannot read {path}: {type(exc).__name__}: {exc}") from None
    arms = new_objects(before, "ARMATURE")
    if "FINISHED" not in result or not arms:
        raise RuntimeError(f"Blender's glTF importer made no armature from {path} ({result})")
    arm = arms[0]
    set_range_to_action(context.scene, arm)
    return arm


def import_fbx_armature(context, path: str):
    """Import an .fbx with Blender's importer (its defaults); returns its armature."""
    before = set(bpy.data.objects)
    try:
        result = bpy.ops.import_scene.fbx(filepath=path)
    except Exception as exc:
        raise RuntimeError(f"Blender's FBX importer cannot read {path}: {type(exc).__name__}: {exc}") from None
    arms = new_objects(before, "ARMATURE")
    if "FINISHED" not in result or not arms:
        raise RuntimeError(f"Blender's FBX importer made no armature from {path} ({result})")
    set_range_to_action(context.scene, arms[0])
    return arms[0]


def action_start(arm) -> int:
    """The frame of the armature's first key (the motion's frame 0)."""
    action = arm.animation_data.action if arm.animation_data else None
    return int(round(action.frame_range[0])) if action else bpy.context.scene.frame_start


def bone_heads(scene, arm, frames) -> list:
    """[frame][bone] = world (x, y, z) of each pose bone's head at each of `frames`."""
    bones = list(arm.pose.bones)
    heads = []
    for frame in frames:
        scene.frame_set(frame)
        heads.append([list(arm.matrix_world @ pb.head) for pb in bones])
    return heads


def set_range_to_action(scene, arm) -> None:
    action = arm.animation_data.action if arm.animation_data else None
    if action is not None:
        start, end = (int(round(f)) for f in action.frame_range)
        scene.frame_start, scene.frame_end = start, end


def export_fbx(context, path: str, objects=None) -> None:
    """Write the scene's armatures and meshes (or `objects`) as FBX with Blender's exporter:
    its defaults (the exchange users trust), but no leaf bones (the skeleton keeps its
    joints and names) and every frame baked as it is (no curve simplification)."""
    if objects is not None:
        for o in context.view_layer.objects:
            o.select_set(o in objects)
    try:
        result = bpy.ops.export_scene.fbx(
            filepath=path,
            use_selection=objects is not None,
            object_types={"ARMATURE", "MESH"},
            add_leaf_bones=False,
            bake_anim=True,
            bake_anim_use_all_actions=False,
            bake_anim_use_nla_strips=False,
            bake_anim_force_startend_keying=True,
            bake_anim_simplify_factor=0.0,
        )
    except Exception as exc:
        raise RuntimeError(f"Blender's FBX exporter cannot write {path}: {type(exc).__name__}: {exc}") from None
    if "FINISHED" not in result:
        raise RuntimeError(f"Blender's FBX exporter did not write {path} ({result})")
