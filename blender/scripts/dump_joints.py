"""Headless: import glTF or FBX files with Blender's importers and dump bone heads at given frames.

    blender -b --factory-startup --python-exit-code 1 --python dump_joints.py -- CONFIG.json OUT.json

CONFIG: {"files": [{"path": P, "frame_time": T, "frames": [i, ...]}, ...]}: the motion's frame
i is the action's first key + i. A .glb/.gltf is read with the glTF importer at 1 / T fps
(avatar_addon.exchange.import_gltf_armature), an .fbx with the FBX importer (its own fps).
Writes {"blender": version, "files": {P: {"names", "heads" [frame][bone] = world xyz,
"start", "fps", "meshes": [{"name", "vertices", "armature"}]}}} or {P: {"error": ...}}.
"""

import json
import sys
import traceback
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # blender/ -> avatar_addon
from avatar_addon import exchange  # noqa: E402
from avatar_addon.importer import scene_clear, scene_fps  # noqa: E402


def dump_one(spec: dict) -> dict:
    scene_clear()
    context = bpy.context
    path = spec["path"]
    if path.lower().endswith(".fbx"):
        arm = exchange.import_fbx_armature(context, path)
    else:
        arm = exchange.import_gltf_armature(context, path, frame_time=spec["frame_time"])
    scene = context.scene
    start = exchange.action_start(arm)
    heads = exchange.bone_heads(scene, arm, [start + i for i in spec["frames"]])
    meshes = []
    for o in bpy.data.objects:
        if o.type == "MESH":
            mods = [m for m in o.modifiers if m.type == "ARMATURE"]
            meshes.append(
                {
                    "name": o.name,
                    "vertices": len(o.data.vertices),
                    "armature": mods[0].object.name if mods and mods[0].object else None,
                    "groups": len(o.vertex_groups),
                }
            )
    return {
        "names": [pb.name for pb in arm.pose.bones],
        "start": start,
        "fps": scene_fps(scene),
        "armature": arm.name,
        "heads": heads,
        "meshes": meshes,
    }


def main(config_path: str, out: str) -> int:
    with open(config_path, encoding="utf-8") as fh:
        config = json.load(fh)
    result = {"blender": bpy.app.version_string, "files": {}}
    for spec in config["files"]:
        try:
            result["files"][spec["path"]] = dump_one(spec)
        except Exception as exc:  # reported per file, in the JSON
            result["files"][spec["path"]] = {
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(),
            }
    Path(out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    if len(args) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(*args))
