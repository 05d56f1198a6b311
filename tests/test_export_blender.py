"""glTF and FBX in a real Blender 3.4: its glTF importer reads `synth -o x.glb`, `convert -o x.glb`
and an `--onto` Mixamo rig, and its FBX importer reads `synth -o x.fbx` (written by Blender's
FBX exporter through engine/export/fbx.py); at 10 frames of each, every bone's head is where
our forward kinematics of the same command's BVH puts the joint, to 1e-4 of the skeleton's
size. Two Blender launches for the module: the FBX write, and one import of every file
(blender/scripts/dump_joints.py).

glTF is Y up and Blender Z up: Blender (x, y, z) = (glTF x, -glTF z, glTF y), the same turn
as Blender's BVH importer's defaults (test_blender_export.to_blender_axes).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from gltf_support import avatar, make_outputs, reference_positions
from test_blender_export import SCRIPTS, TOLERANCE, needs_blender, once_per_session, run_blender, to_blender_axes

pytestmark = needs_blender

FRAMES = 10
GLTF_KEYS = ["synth", "convert", "onto mixamo"]


def sampled(frames: int) -> list[int]:
    return sorted({int(round(x)) for x in np.linspace(0, frames - 1, FRAMES)})


@pytest.fixture(scope="module")
def blender_reads(tmp_path_factory):
    outputs = once_per_session(tmp_path_factory, "gltf_outputs", make_outputs)

    def write_and_read(folder: Path) -> dict:
        synth = outputs["synth"]
        fbx = folder / "synth.fbx"
        r = avatar(*[str(fbx) if c == "{out}" else c for c in synth["command"]])
        assert r.returncode == 0, r.stderr
        files = {"synth fbx": {"path": str(fbx), "entry": synth, "said": r.stdout.strip()}}
        files.update({k: {"path": v["gltf"], "entry": v} for k, v in outputs.items() if "gltf" in v})
        specs = []
        for f in files.values():
            want, _, _, frame_time = reference_positions(f["entry"])
            specs.append({"path": f["path"], "frame_time": frame_time, "frames": sampled(len(want))})
        config = folder / "config.json"
        config.write_text(json.dumps({"files": specs}))
        run_blender(SCRIPTS / "dump_joints.py", str(config), str(folder / "dump.json"))
        dumped = json.loads((folder / "dump.json").read_text())["files"]
        return {k: dict(f, dump=dumped[f["path"]]) for k, f in files.items()}

    return outputs, once_per_session(tmp_path_factory, "export_blender", write_and_read)


def compare(entry: dict, dump: dict) -> float:
    """The largest distance between Blender's bone heads and our FK, as a fraction of the size."""
    assert "error" not in dump, dump.get("traceback", dump.get("error"))
    want, size, names, _ = reference_positions(entry)
    frames = sampled(len(want))
    order = [dump["names"].index(n) for n in names]
    heads = np.array(dump["heads"], float)[:, order]
    ours = to_blender_axes(want[frames])
    err = np.linalg.norm(heads - ours, axis=-1)
    worst = np.unravel_index(err.argmax(), err.shape)
    rel = float(err.max() / size)
    assert rel <= TOLERANCE, (
        f"max error {err.max():.3g} = {rel:.3g} of size at frame {frames[worst[0]]}, {names[worst[1]]}"
    )
    return rel


@pytest.mark.parametrize("key", [*GLTF_KEYS, "synth fbx"])
def test_blender_reads_it_with_our_forward_kinematics(blender_reads, key, record_property):
    outputs, reads = blender_reads
    if key in GLTF_KEYS and "skipped" in outputs[key]:
        pytest.skip(outputs[key]["skipped"])
    f = reads[key]
    record_property("relative_error", compare(f["entry"], f["dump"]))
    want, _, names, frame_time = reference_positions(f["entry"])
    assert sorted(f["dump"]["names"]) == sorted(names)  # the skeleton's joint names, no leaf bones
    assert f["dump"]["fps"] == pytest.approx(1.0 / frame_time, rel=1e-6)
    # the capsule mesh came along, skinned to the armature
    meshes = f["dump"]["meshes"]
    assert meshes and all(m["armature"] == f["dump"]["armature"] and m["groups"] > 0 for m in meshes), meshes


def test_the_comparison_can_fail(blender_reads):
    """One bone head moved by 1e-3 of the size is caught."""
    _, reads = blender_reads
    f = reads["synth"]
    dump = dict(f["dump"])
    heads = np.array(dump["heads"])
    _, size, names, _ = reference_positions(f["entry"])
    heads[3, dump["names"].index("LeftFoot"), 2] += 1e-3 * size
    dump["heads"] = heads.tolist()
    with pytest.raises(AssertionError, match="max error"):
        compare(f["entry"], dump)


def test_fbx_says_what_it_wrote(blender_reads):
    _, reads = blender_reads
    f = reads["synth fbx"]
    assert f["said"].startswith(f"wrote {f['path']}: 240 frames, 71 joints")
    assert Path(f["path"]).read_bytes()[:18] == b"Kaydara FBX Binary"
