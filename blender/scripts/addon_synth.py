"""Headless: install the add-on zip, enable it, run its import operator; dump what happened.

    blender -b --factory-startup --python-exit-code 1 --python addon_synth.py -- CONFIG.json OUT.json

CONFIG: {"zip": path, "avatar_command": path or "", "runs": [{"filepath": DB, "frames": N,
"seed": S, "bvh_path": path, ...operator properties, optionally "_avatar_command"}, ...]}. Each run starts from an empty
scene and records: "error" (the operator's report, when it fails) or the armatures in the
scene, their action's keyed frames and range, the scene's frame range and fps, and every
bone's head (matrix_world @ pose_bone.head) at every frame.
Set BLENDER_USER_SCRIPTS / BLENDER_USER_CONFIG to a scratch folder: the add-on is installed there.
"""

import json
import sys

import bpy

MODULE = "avatar_addon"


def install(zip_path: str, avatar_command: str) -> dict:
    import addon_utils

    bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    bpy.ops.preferences.addon_enable(module=MODULE)
    mod = sys.modules[MODULE]
    enabled, loaded = addon_utils.check(MODULE)
    prefs = bpy.context.preferences.addons[MODULE].preferences
    prefs.avatar_command = avatar_command
    menu = [f for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize() if getattr(f, "__module__", "") == MODULE]
    return {
        "file": mod.__file__,
        "bl_info": {k: list(v) if isinstance(v, tuple) else v for k, v in mod.bl_info.items()},
        "enabled": bool(enabled and loaded),
        "operator": hasattr(bpy.types, "IMPORT_ANIM_OT_avatar_synth"),
        "menu_entries": len(menu),
    }


def run_one(props: dict) -> dict:
    """One operator run; the key "_avatar_command" sets the add-on's preference for it alone."""
    prefs = bpy.context.preferences.addons[MODULE].preferences
    saved = prefs.avatar_command
    props = dict(props)
    if "_avatar_command" in props:
        prefs.avatar_command = props.pop("_avatar_command")
    try:
        return _run_one(props)
    finally:
        prefs.avatar_command = saved


def _run_one(props: dict) -> dict:
    from avatar_addon.importer import scene_clear  # the installed add-on's own

    scene_clear()
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 25, 1.0  # not what any motion uses
    scene.frame_start, scene.frame_end = 1, 250
    try:
        result = bpy.ops.import_anim.avatar_synth(**props)
    except RuntimeError as exc:  # how bpy.ops surfaces an operator's ERROR report
        return {"error": str(exc), "armatures": [o.name for o in bpy.data.objects if o.type == "ARMATURE"]}
    out = {"result": sorted(result), "armatures": [], "frame_start": scene.frame_start, "frame_end": scene.frame_end}
    out["fps"], out["fps_base"] = scene.render.fps, scene.render.fps_base
    for arm in (o for o in scene.objects if o.type == "ARMATURE"):
        action = arm.animation_data.action if arm.animation_data else None
        keys = sorted({round(k.co[0], 6) for fc in action.fcurves for k in fc.keyframe_points}) if action else []
        bones = list(arm.pose.bones)
        heads = []
        for frame in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(frame)
            heads.append([list(arm.matrix_world @ pb.head) for pb in bones])
        out["armatures"].append(
            {
                "name": arm.name,
                "action": action.name if action else None,
                "action_range": list(action.frame_range) if action else None,
                "keyed_frames": keys,
                "names": [pb.name for pb in bones],
                "heads": heads,
            }
        )
    if props.get("fbx_path"):
        out["fbx"] = reimport_fbx(props["fbx_path"])
    return out


def reimport_fbx(path: str) -> dict:
    """The FBX the operator wrote, read back with Blender's FBX importer into an empty scene:
    its armature's bone heads at each keyed frame."""
    from avatar_addon.exchange import action_start, import_fbx_armature
    from avatar_addon.importer import action_frame_count, scene_clear

    scene_clear()
    scene = bpy.context.scene
    arm = import_fbx_armature(bpy.context, path)
    start, frames = action_start(arm), action_frame_count(arm)
    bones = list(arm.pose.bones)
    heads = []
    for frame in range(start, start + frames):
        scene.frame_set(frame)
        heads.append([list(arm.matrix_world @ pb.head) for pb in bones])
    return {
        "names": [pb.name for pb in bones],
        "heads": heads,
        "fps": scene.render.fps,
        "fps_base": scene.render.fps_base,
    }


def main(config_path: str, out_path: str) -> int:
    with open(config_path, encoding="utf-8") as fh:
        config = json.load(fh)
    report = {"blender": bpy.app.version_string, "install": install(config["zip"], config.get("avatar_command", ""))}
    report["runs"] = [run_one(props) for props in config["runs"]]
    with open(out_path, "w", encoding="utf-8") as fh:
        json.dump(report, fh)
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(*args))
