"""Headless: import BVH files with Blender's importer and dump every bone's head, every frame.

    blender -b --factory-startup --python-exit-code 1 --python dump_bone_heads.py -- OUT.json A.bvh [B.bvh ...]

Writes {"blender": version, "files": {path: {...}}} where each file has
  names       bone names in pose-bone order (Blender's importer keeps file order)
  frames      number of keyed frames of the action
  frame_start, frame_end   the scene's frame range after the import
  fps, fps_base            the scene's render settings
  heads       [frame][bone] = [x, y, z]: matrix_world @ pose_bone.head, world space
or {"error": message} when a file fails. One Blender process handles every file:
the scene is emptied between files.
"""

import json
import sys
import traceback
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # blender/ -> avatar_addon
from avatar_addon import importer  # noqa: E402
from avatar_addon.importer import scene_clear  # noqa: E402


def dump_one(path: str) -> dict:
    scene_clear()
    context = bpy.context
    arm = importer.import_bvh_armature(context, path)
    scene = context.scene
    mw = arm.matrix_world
    bones = list(arm.pose.bones)
    heads = []
    for frame in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(frame)
        heads.append([list(mw @ pb.head) for pb in bones])
    return {
        "names": [pb.name for pb in bones],
        "frames": importer.action_frame_count(arm),
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps,
        "fps_base": scene.render.fps_base,
        "matrix_world": [list(row) for row in mw],
        "heads": heads,
    }


def main(argv: list[str]) -> int:
    out, files = argv[0], argv[1:]
    result = {"blender": bpy.app.version_string, "files": {}}
    for path in files:
        try:
            result["files"][path] = dump_one(path)
        except Exception as exc:  # reported per file, in the JSON
            result["files"][path] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
    Path(out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    if not args:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(args))
