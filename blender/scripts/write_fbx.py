"""Headless: a glTF file written by avatar, as FBX by Blender's own exporter.

    blender -b --factory-startup --python-exit-code 1 --python write_fbx.py -- IN.glb OUT.fbx FRAME_TIME

Imports IN.glb with Blender's glTF importer at the motion's frame rate (1 / FRAME_TIME), and
exports the armature, its action and the mesh with the FBX exporter
(avatar_addon.exchange.export_fbx). `avatar synth|convert -o OUT.fbx` runs this
(engine/export/fbx.py). On failure: one line "avatar-error: ..." on stderr, exit status 1.
"""

import sys
from pathlib import Path

import bpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # blender/ -> avatar_addon
from avatar_addon import exchange  # noqa: E402
from avatar_addon.importer import scene_clear  # noqa: E402


def main(src: str, out: str, frame_time: float) -> int:
    scene_clear()
    context = bpy.context
    exchange.import_gltf_armature(context, src, frame_time=frame_time)
    exchange.export_fbx(context, out)
    return 0


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    if len(args) != 3:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    try:
        code = main(args[0], args[1], float(args[2]))
    except Exception as exc:  # one line for the command line to show
        print(f"avatar-error: {exc}", file=sys.stderr)
        sys.exit(1)
    sys.exit(code)
