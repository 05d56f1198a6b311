"""The Blender add-on: built by `avatar blender-addon`, installed from its zip in a real,
headless Blender, its File > Import operator run on a database built from the sample archive.

One Blender process does the install and every operator run (blender/scripts/addon_synth.py).
"""

from __future__ import annotations

import ast
import importlib.util
import json
import shutil
import stat
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import FIXTURES, ROOT, SAMPLE_ARCHIVE
from test_blender_export import BLENDER, NO_BLENDER, SCRIPTS, compare_with_blender, once_per_session, run_blender

import engine
from avatar.commands.blender_addon import build_addon_zip

AVATAR = Path(sys.executable).parent / "avatar"
SAMPLE_CLIPS = ["walk/walk_02_01.bvh", "run/run_09_01.bvh"]
RIG = FIXTURES / "makehuman" / "walk1.bvh"  # the rig of the "onto" run: MakeHuman's, Z-up
FRAMES = 240


def blender_test(f):
    return pytest.mark.blender(pytest.mark.skipif(BLENDER is None, reason=NO_BLENDER)(f))


def avatar(*args: str, cwd: Path | None = None, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(AVATAR), *args], capture_output=True, text=True, cwd=cwd, timeout=300)
    if check and proc.returncode != 0:
        pytest.fail(f"avatar {' '.join(args)} exited {proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return proc


def load_synth_module():
    """blender/avatar_addon/synth.py has no bpy: load it on its own, outside Blender."""
    spec = importlib.util.spec_from_file_location("avatar_addon_synth", ROOT / "blender" / "avatar_addon" / "synth.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


# ----------------------------------------------------------------------------- without Blender


def test_blender_addon_command_builds_an_installable_zip(tmp_path):
    out = tmp_path / "avatar_addon.zip"
    proc = avatar("blender-addon", "-o", str(out))
    assert "Install" in proc.stdout
    with zipfile.ZipFile(out) as zf:
        names = zf.namelist()
        assert (
            "avatar_addon/__init__.py" in names
            and "avatar_addon/synth.py" in names
            and "avatar_addon/importer.py" in names
        )
        assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
        info = json.loads(zf.read("avatar_addon/build_info.json"))
        tree = ast.parse(zf.read("avatar_addon/__init__.py"))
    assert info["avatar_command"] == str(AVATAR)
    bl_info = next(
        ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "bl_info"
    )
    assert bl_info["blender"] <= (3, 4, 0) and bl_info["category"] == "Import-Export"
    # the same source makes the same zip
    again = tmp_path / "again.zip"
    build_addon_zip(again, avatar_command=str(AVATAR))
    assert again.read_bytes() == out.read_bytes()


def test_avatar_command_lookup(tmp_path, monkeypatch):
    synth = load_synth_module()
    exe = tmp_path / "bin" / "avatar"
    exe.parent.mkdir()
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    assert synth.find_avatar_command(str(exe)) == [str(exe)]
    assert synth.find_avatar_command(f"{sys.executable} -m avatar") == [shutil.which(sys.executable), "-m", "avatar"]
    monkeypatch.setenv("PATH", str(exe.parent))
    assert synth.find_avatar_command("") == [str(exe)]
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    assert synth.find_avatar_command("", fallback=str(exe)) == [str(exe)]
    with pytest.raises(synth.SynthError, match="preferences"):
        synth.find_avatar_command("")
    with pytest.raises(synth.SynthError, match="not found"):
        synth.find_avatar_command(str(tmp_path / "no-such-avatar"))
    opts = synth.SynthOptions(
        database="db.avdb", frames=12, seed=3, output="o b.bvh", start=5, min_dwell=8, extra="--x 'a b'"
    )
    assert synth.synth_command(["avatar"], opts) == [
        "avatar", "synth", "db.avdb", "--frames", "12", "--seed", "3", "--start", "5", "--min-dwell", "8",
        "-o", "o b.bvh", "--x", "a b",
    ]  # fmt: skip
    with pytest.raises(synth.SynthError, match="at least 1"):
        synth.synth_command(["avatar"], synth.SynthOptions("db.avdb", 0, 0, "o.bvh"))
    rig = synth.synth_command(["avatar"], synth.SynthOptions("db.avdb", 5, 0, "o.bvh", onto="my rig.bvh"))
    assert rig[-4:] == ["--onto", "my rig.bvh", "-o", "o.bvh"]
    raw = synth.synth_command(["avatar"], synth.SynthOptions("db.avdb", 5, 0, "o.bvh", cleanup=False))
    assert raw[-3:] == ["--no-cleanup", "-o", "o.bvh"] and "--no-cleanup" not in rig


# ----------------------------------------------------------------------------- with Blender


def _has_command(name: str) -> bool:
    from avatar.cli import build_parser

    return name in build_parser()._subparsers._group_actions[0].choices


@pytest.fixture(scope="module")
def addon_report(tmp_path_factory):
    """Build a database from two sample clips, the zip; install it in Blender and run the operator."""
    if not (_has_command("db") and _has_command("synth")):
        pytest.skip("needs `avatar db` and `avatar synth` (the motion-graph issue)")

    def build_install_run(work: Path) -> dict:
        db = work / "sample.avdb"
        clips = [SAMPLE_ARCHIVE / c for c in SAMPLE_CLIPS]
        avatar("db", "create", str(db), "--base", *map(str, clips))
        zip_path = work / "avatar_addon.zip"
        build_addon_zip(
            zip_path, avatar_command=""
        )  # what `avatar blender-addon` runs; the preference must find avatar
        bad = work / "not_a_database.avdb"
        bad.write_text("this is not a motion database\n")
        runs = {
            "synth": {"filepath": str(db), "frames": FRAMES, "seed": 7, "bvh_path": str(work / "synth_seed7.bvh")},
            "later": {"filepath": str(db), "frames": 30, "seed": 2, "start": 3, "min_dwell": 10, "frame_start": 5},
            "onto": {
                "filepath": str(db),
                "frames": 30,
                "seed": 4,
                "onto": str(RIG),
                "bvh_path": str(work / "onto.bvh"),
            },
            "fbx": {
                "filepath": str(db),
                "frames": 30,
                "seed": 5,
                "bvh_path": str(work / "fbx.bvh"),
                "fbx_path": str(work / "from_addon.fbx"),
            },
            "missing": {"filepath": str(work / "missing.avdb"), "frames": 10, "seed": 1},
            "garbage": {"filepath": str(bad), "frames": 10, "seed": 1},
            "no_command": {
                "filepath": str(db),
                "frames": 10,
                "seed": 1,
                "_avatar_command": str(work / "no-such-avatar"),
            },
        }
        config = {"zip": str(zip_path), "avatar_command": str(AVATAR), "runs": list(runs.values())}
        (work / "config.json").write_text(json.dumps(config))
        env_user = work / "blender_user"  # addon_install writes here, not in ~/.config
        out = work / "report.json"
        run_blender(
            SCRIPTS / "addon_synth.py",
            str(work / "config.json"),
            str(out),
            env={"BLENDER_USER_SCRIPTS": str(env_user / "scripts"), "BLENDER_USER_CONFIG": str(env_user / "config")},
        )
        report = json.loads(out.read_text())
        report["runs"] = dict(zip(runs, report["runs"], strict=True))
        report["work"] = str(work)
        return report

    report = once_per_session(tmp_path_factory, "blender_addon", build_install_run)
    report["work"] = Path(report["work"])
    return report


@blender_test
def test_addon_installs_from_the_zip_and_enables(addon_report):
    inst = addon_report["install"]
    assert inst["enabled"] and inst["operator"]
    assert inst["menu_entries"] == 1  # File > Import > avatar synthesized motion
    assert Path(inst["file"]).is_relative_to(addon_report["work"] / "blender_user" / "scripts" / "addons")


@blender_test
def test_operator_imports_the_synthesized_motion_as_an_armature(addon_report):
    run = addon_report["runs"]["synth"]
    assert "error" not in run, run["error"]
    assert run["result"] == ["FINISHED"]
    [arm] = run["armatures"]
    assert arm["name"] == "sample seed 7" and arm["action"]
    assert arm["keyed_frames"] == [float(f) for f in range(1, FRAMES + 1)]
    assert arm["action_range"] == [1.0, float(FRAMES)]
    assert (run["frame_start"], run["frame_end"]) == (1, FRAMES)
    bvh = addon_report["work"] / "synth_seed7.bvh"  # the run's bvh_path: the add-on kept it there
    motion = engine.load_bvh(bvh)
    assert motion.num_frames == FRAMES
    assert run["fps"] / run["fps_base"] == pytest.approx(1.0 / motion.frame_time, rel=2e-7)
    # faithful export of a synthesized motion: Blender's bone heads are our FK
    dump = {"frames": len(arm["keyed_frames"]), "frame_start": run["frame_start"], "frame_end": run["frame_end"]}
    dump.update(names=arm["names"], heads=arm["heads"], fps=run["fps"], fps_base=run["fps_base"])
    compare_with_blender(motion, dump)


@blender_test
def test_operator_writes_the_motion_onto_a_rig(addon_report):
    """ "Onto rig": the armature Blender imports has the rig's bones, and its heads are our FK."""
    run = addon_report["runs"]["onto"]
    assert "error" not in run, run["error"]
    [arm] = run["armatures"]
    motion = engine.load_bvh(addon_report["work"] / "onto.bvh")
    assert motion.names == engine.load_bvh(RIG).names
    dump = {"frames": len(arm["keyed_frames"]), "frame_start": run["frame_start"], "frame_end": run["frame_end"]}
    dump.update(names=arm["names"], heads=arm["heads"], fps=run["fps"], fps_base=run["fps_base"])
    compare_with_blender(motion, dump)


@blender_test
def test_operator_also_saves_fbx_that_blender_reads_back_as_our_fk(addon_report):
    """ "Also save FBX at": Blender's FBX exporter writes the imported armature; its FBX
    importer reads it back with the bones' heads where our FK puts the joints, every frame."""
    run = addon_report["runs"]["fbx"]
    assert "error" not in run, run["error"]
    motion = engine.load_bvh(addon_report["work"] / "fbx.bvh")
    fbx = run["fbx"]
    assert (addon_report["work"] / "from_addon.fbx").read_bytes()[:18] == b"Kaydara FBX Binary"
    F = motion.num_frames
    dump = {"frames": len(fbx["heads"]), "frame_start": 1, "frame_end": len(fbx["heads"])}
    dump.update(names=fbx["names"], heads=fbx["heads"], fps=fbx["fps"], fps_base=fbx["fps_base"])
    assert dump["frames"] == F
    compare_with_blender(motion, dump)


@blender_test
def test_operator_options_reach_synthesis_and_the_scene(addon_report):
    """--start, --min-dwell and a start frame: the action and the scene begin at frame 5."""
    run = addon_report["runs"]["later"]
    assert "error" not in run, run["error"]
    [arm] = run["armatures"]
    assert arm["keyed_frames"] == [float(f) for f in range(5, 35)]
    assert (run["frame_start"], run["frame_end"]) == (5, 34)


@blender_test
@pytest.mark.parametrize(
    "case, words",
    [("missing", "no motion database"), ("garbage", "`avatar synth` failed"), ("no_command", "preferences")],
)
def test_operator_reports_failures_in_the_interface(addon_report, case, words):
    run = addon_report["runs"][case]
    assert words in run["error"] and "Traceback" not in run["error"]
    assert run["armatures"] == []
