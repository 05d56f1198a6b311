"""avatar for Blender: File > Import > avatar synthesized motion.

Runs `avatar synth` on a motion database (.avdb) in a subprocess and imports the
result with Blender's BVH importer as an armature with its action; sets the scene's
frame range and fps (exactly 1 / Frame Time). Build the zip with
`avatar blender-addon -o avatar_addon.zip`; see docs/blender.md.
"""

bl_info = {
    "name": "avatar synthesized motion",
    "author": "the avatar project",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > avatar synthesized motion",
    "description": "Synthesize new motion from an avatar motion database (.avdb) and import it as an armature",
    "category": "Import-Export",
}

if "bpy" in locals():  # reloading the add-on (F3 > Reload Scripts)
    import importlib

    importlib.reload(synth)  # noqa: F821
    importlib.reload(importer)  # noqa: F821
    importlib.reload(exchange)  # noqa: F821

import json
import os
import re
import traceback

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import exchange, importer, synth


def build_info() -> dict:
    """What `avatar blender-addon` recorded when it built the zip (the avatar command it ran from)."""
    try:
        with open(os.path.join(os.path.dirname(__file__), "build_info.json"), encoding="utf-8") as fh:
            info = json.load(fh)
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


class AvatarAddonPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    avatar_command: StringProperty(
        name="avatar command",
        description="The avatar executable (or a command line such as '/path/python -m avatar'). "
        "Empty: `avatar` on PATH, else the one that built this add-on",
        subtype="FILE_PATH",
        default="",
    )
    timeout: FloatProperty(
        name="Time limit (s)", description="Stop a synthesis that runs longer", default=600.0, min=1.0
    )

    def draw(self, context):
        self.layout.prop(self, "avatar_command")
        self.layout.prop(self, "timeout")
        recorded = build_info().get("avatar_command")
        if recorded:
            self.layout.label(text=f"Built by: {recorded}")


def addon_preferences(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "motion"


class IMPORT_ANIM_OT_avatar_synth(bpy.types.Operator, ImportHelper):
    """Synthesize motion from an avatar motion database and import it as an armature"""

    bl_idname = "import_anim.avatar_synth"
    bl_label = "Import avatar synthesized motion"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".avdb"
    filter_glob: StringProperty(default="*.avdb", options={"HIDDEN"})

    frames: IntProperty(
        name="Frames",
        description="Length of the new motion, in frames of the database",
        default=300,
        min=1,
        soft_max=100000,
    )
    seed: IntProperty(name="Seed", description="Random seed: the same seed makes the same motion", default=0, min=0)
    start: IntProperty(
        name="Start at",
        description="Database frame the motion starts from; -1: chosen by the seed",
        default=-1,
        min=-1,
    )
    min_dwell: IntProperty(
        name="Min dwell",
        description="Frames to follow a clip after each jump; 0: synthesis's default (the blend window)",
        default=0,
        min=0,
    )
    extra_options: StringProperty(
        name="More options",
        description="Further `avatar synth` options, as on the command line",
        default="",
    )
    onto: StringProperty(
        name="Onto rig",
        description="A BVH of your character (Mixamo, Daz, Second Life, ...): the motion comes out on its "
        "skeleton, names, rest pose and units; empty: avatar's maximal skeleton",
        subtype="FILE_PATH",
        default="",
    )
    cleanup: BoolProperty(
        name="Clean up foot skating",
        description="Pin planted feet and solve the legs (footskate cleanup); off: the feet as synthesized",
        default=True,
    )
    bvh_path: StringProperty(
        name="Keep BVH at",
        description="Where to keep the synthesized BVH; empty: Blender's temporary folder",
        subtype="FILE_PATH",
        default="",
    )
    frame_start: IntProperty(name="Start frame", default=1, min=1)
    fbx_path: StringProperty(
        name="Also save FBX at",
        description="Write the imported armature and its action as FBX with Blender's FBX exporter "
        "(no leaf bones, every frame baked); empty: no FBX",
        subtype="FILE_PATH",
        default="",
    )

    def draw(self, context):
        col = self.layout.column()
        for name in (
            "frames",
            "seed",
            "start",
            "min_dwell",
            "onto",
            "cleanup",
            "extra_options",
            "frame_start",
            "bvh_path",
            "fbx_path",
        ):
            col.prop(self, name)

    def execute(self, context):
        prefs = addon_preferences(context)
        database = bpy.path.abspath(self.filepath)
        stem = os.path.splitext(os.path.basename(database))[0] or "motion"
        out = (
            bpy.path.abspath(self.bvh_path)
            if self.bvh_path
            else os.path.join(bpy.app.tempdir or os.path.dirname(database), f"{safe_name(stem)}_seed{self.seed}.bvh")
        )
        opts = synth.SynthOptions(
            database=database,
            frames=self.frames,
            seed=self.seed,
            output=out,
            start=self.start if self.start >= 0 else None,
            min_dwell=self.min_dwell or None,
            extra=self.extra_options,
            onto=bpy.path.abspath(self.onto) if self.onto else "",
            cleanup=self.cleanup,
        )
        try:
            avatar = synth.find_avatar_command(
                prefs.avatar_command if prefs else "", build_info().get("avatar_command", "")
            )
            said = synth.run_synth(avatar, opts, timeout=prefs.timeout if prefs else 600.0)
            arm = importer.import_bvh_armature(context, out, frame_start=self.frame_start)
            arm.name = f"{stem} seed {self.seed}"
            fbx = bpy.path.abspath(self.fbx_path) if self.fbx_path else ""
            if fbx:
                exchange.export_fbx(context, fbx, objects=[arm])
        except (synth.SynthError, RuntimeError) as exc:
            self.report({"ERROR"}, f"avatar: {exc}")
            return {"CANCELLED"}
        except Exception as exc:  # a bug of ours: say so in the interface, details on the console
            traceback.print_exc()
            self.report({"ERROR"}, f"avatar: unexpected {type(exc).__name__}: {exc} (details on the console)")
            return {"CANCELLED"}
        frames = importer.action_frame_count(arm)
        self.report(
            {"INFO"},
            f"avatar: {frames} frames at {importer.scene_fps(context.scene):.6g} fps from {os.path.basename(database)}"
            + (f" ({said.rpartition(': ')[2]})" if said else "")
            + (f"; wrote {os.path.basename(fbx)}" if fbx else ""),
        )
        return {"FINISHED"}


def menu_func_import(self, context):
    self.layout.operator(IMPORT_ANIM_OT_avatar_synth.bl_idname, text="avatar synthesized motion")


CLASSES = (AvatarAddonPreferences, IMPORT_ANIM_OT_avatar_synth)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_func_import)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
