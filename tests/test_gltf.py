"""glTF 2.0 out (engine/export): `synth -o x.glb`, `convert -o x.glb` and an `--onto` Mixamo rig
pass the Khronos glTF-Validator with no errors and no warnings; read back with pygltflib and
posed by their own nodes they are our forward kinematics; the mesh is capsules skinned
rigidly; FBX without Blender is one clear line. (Blender's importers: test_export_blender.py.)
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import corpus_file
from gltf_support import avatar, decode, issues, make_outputs, reference_positions, validate
from scipy.spatial.transform import Rotation
from test_blender_export import once_per_session, synthetic_motion

import engine
from engine import quat
from engine.export import capsules, formats
from engine.export.gltf import GltfError, in_gltf_frame, read_gltf_summary, save_gltf

KEYS = ["synth", "convert", "onto mixamo"]


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    return once_per_session(tmp_path_factory, "gltf_outputs", make_outputs)


def entry_for(outputs, key):
    entry = outputs[key]
    if "skipped" in entry:
        pytest.skip(entry["skipped"])
    return entry


@pytest.fixture(scope="module")
def reports(outputs, tmp_path_factory):
    """The validator on every output, on a .gltf (embedded buffer) of a made-up motion, and on
    a Bandai Namco file as it is (moving position channels on every joint; when the corpus is here)."""
    folder = tmp_path_factory.mktemp("gltf_json")
    embedded = folder / "synthetic.gltf"
    save_gltf(synthetic_motion(), embedded, metres_per_unit=0.01)
    paths = {k: v["gltf"] for k, v in outputs.items() if "gltf" in v}
    paths["synthetic .gltf"] = str(embedded)
    if _bandai() is not None:
        motion, report = _bandai()
        save_gltf(motion, folder / "bandai.glb", report.scale, report.axes)
        paths["position channels"] = str(folder / "bandai.glb")
    got = validate(paths.values())
    return {k: dict(got[p], path=p) for k, p in paths.items()}


BANDAI = "bandai_namco/dataset-1_walk_happy_001.bvh"


def _bandai():
    """(the Bandai Namco walk as it is, its mapping report), or None without the shared corpus."""
    from engine.retarget.maximal import convert

    try:
        motion = engine.load_bvh(corpus_file(BANDAI))
    except pytest.skip.Exception:
        return None
    return motion, convert(motion)[1]


@pytest.mark.parametrize("key", [*KEYS, "synthetic .gltf", "position channels"])
def test_the_validator_finds_no_errors_and_no_warnings(outputs, reports, key, record_property):
    if key in KEYS:
        entry_for(outputs, key)
    if key not in reports:
        corpus_file(BANDAI)  # skips with the reason
    errors, warnings, messages = issues(reports[key])
    record_property("validator", {"errors": errors, "warnings": warnings, "infos": reports[key]["issues"]["numInfos"]})
    assert (errors, warnings) == (0, 0), messages


def test_the_validator_can_fail(tmp_path):
    """The check above is not vacuous: a time accessor whose max lies is an error to the validator."""
    import pygltflib

    path = tmp_path / "good.gltf"
    save_gltf(synthetic_motion(30), path, metres_per_unit=0.01)
    g = pygltflib.GLTF2().load(str(path))
    g.accessors[g.animations[0].samplers[0].input].max = [99.0]
    g.save_json(str(tmp_path / "bad.gltf"))
    report = validate([tmp_path / "bad.gltf"])[str(tmp_path / "bad.gltf")]
    assert issues(report)[0] >= 1
    assert any(m["code"] == "ACCESSOR_MAX_MISMATCH" for m in issues(report)[2])


@pytest.mark.parametrize("key", KEYS)
def test_its_own_nodes_pose_the_skeleton_as_our_forward_kinematics(outputs, key, record_property):
    """Decoded with pygltflib and posed with 4x4 matrices: every joint at every frame where our
    FK of the same command's BVH puts it, in metres and glTF's axes (float32: ~1e-6 of size)."""
    entry = entry_for(outputs, key)
    want, size, names, frame_time = reference_positions(entry)
    got = decode(entry["gltf"])
    assert got.names == names
    assert got.interpolations == {"LINEAR"}
    assert len(got.times) == len(want)
    assert np.allclose(got.times, np.arange(len(want)) * frame_time, atol=1e-5)
    frames = np.unique(np.linspace(0, len(want) - 1, 10).round().astype(int))
    err = max(float(np.abs(got.positions(f) - want[f]).max()) for f in frames)
    record_property("max_error_of_size", err / size)
    assert err <= 1e-5 * size
    assert 1.0 < size < 3.0, "metres: a human is one to three metres across"
    hips = got.positions(0)[0]
    head = got.positions(0)[names.index(next(n for n in names if n.lower().endswith("head")))]
    assert head[1] - hips[1] > 0.3, "Y up"


def test_moving_position_channels_are_keyed_translations(reports):
    """A joint whose BVH moves it by position channels gets a translation channel: posed by
    the file's own nodes, every joint is where our FK (with those translations) puts it."""
    if "position channels" not in reports:
        corpus_file(BANDAI)
    motion, report = _bandai()
    assert motion.translations is not None
    got = decode(reports["position channels"]["path"])
    assert len(got.translations) > 1  # the root and the joints that move
    want = report.scale * motion.positions() @ np.array(report.axes).T
    size = report.scale * motion.size
    for f in np.linspace(0, motion.num_frames - 1, 10).round().astype(int):
        assert np.abs(got.positions(f) - want[f]).max() <= 1e-5 * size


def test_the_mesh_is_a_capsule_per_bone_skinned_rigidly(outputs):
    """Skinned with the file's own inverse bind matrices at a frame mid-motion, every bone
    vertex lies one bone radius from its posed bone; weights are one joint's; normals are
    unit and the triangles face outward."""
    entry = entry_for(outputs, "synth")
    got = decode(entry["gltf"])
    bones, spheres = got.primitives
    for prim in (bones, spheres):
        assert np.allclose(prim["WEIGHTS_0"][:, 0], 1.0) and not prim["WEIGHTS_0"][:, 1:].any()
        assert np.allclose(np.linalg.norm(prim["NORMAL"], axis=1), 1.0, atol=1e-6)
        v = prim["POSITION"][prim["indices"]]
        face = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        outward = np.einsum("tc,tc->t", face, prim["NORMAL"][prim["indices"]].mean(axis=1))
        assert (outward > 0).all()
    frame = len(got.times) // 2
    W = got.matrices(frame)
    skin = W @ got.ibm  # (J, 4, 4)
    j = bones["JOINTS_0"][:, 0]
    posed = np.einsum("vab,vb->va", skin[j], np.c_[bones["POSITION"], np.ones(len(j))])[:, :3]
    P = W[:, :3, 3]
    # each vertex lies one radius from one of the posed bones its joint carries (to a child)
    children = [[c for c in range(len(got.parents)) if got.parents[c] == k] for k in range(len(got.parents))]
    checked = 0
    for k in np.unique(j):
        if not children[k]:
            continue  # its bones run to End Sites, which are not nodes of the skin
        d = np.array([_segment_distance(posed[j == k], P[k], P[c]) for c in children[k]])
        on_one = np.abs(d - capsules.BONE_RADIUS).min(axis=0)
        assert (on_one < 1e-5).all(), got.names[k]
        checked += len(on_one)
    assert checked >= 0.6 * len(posed)  # the rest run to End Sites
    spheres_posed = np.einsum(
        "vab,vb->va", skin[spheres["JOINTS_0"][:, 0]], np.c_[spheres["POSITION"], np.ones(len(spheres["POSITION"]))]
    )[:, :3]
    r = np.linalg.norm(spheres_posed - P[spheres["JOINTS_0"][:, 0]], axis=1)
    assert np.allclose(r, capsules.JOINT_RADIUS, atol=1e-5)


def _segment_distance(points, a, b):
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def test_units_and_axes_are_turned_exactly():
    """A Z-up motion in centimetres, turned to Y up and scaled to metres: every joint's world
    position is exactly the turned, scaled one, at every frame."""
    m = synthetic_motion()
    A = Rotation.from_euler("x", -90, degrees=True).as_matrix()  # Z up -> Y up
    out = in_gltf_frame(m, 0.01, A)
    assert np.abs(out.positions() - 0.01 * m.positions() @ A.T).max() < 1e-12
    assert np.abs(quat.normalize(out.rotations) - out.rotations).max() < 1e-12
    with pytest.raises(GltfError, match="not a rotation"):
        in_gltf_frame(m, 1.0, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(GltfError, match="positive"):
        in_gltf_frame(m, 0.0)


def test_a_gltf_file_reads_back_and_names_its_joints(tmp_path):
    m = synthetic_motion(45)
    save_gltf(m, tmp_path / "a.glb", 0.01)
    s = read_gltf_summary(tmp_path / "a.glb")
    assert s.names == m.names and s.frames == 45 and s.vertices > 0
    assert formats.kind_of("X.GLB") == "gltf" and formats.kind_of("x.fbx") == "fbx" and formats.kind_of("x") == "bvh"
    (tmp_path / "no.glb").write_bytes(b"glTF not really")
    with pytest.raises(GltfError, match="no.glb"):
        read_gltf_summary(tmp_path / "no.glb")


def test_gltf_from_the_command_line_says_what_it_wrote(outputs):
    entry = entry_for(outputs, "synth")
    assert entry["said"][0].startswith(f"wrote {entry['gltf']}: 240 frames, 71 joints")
    assert read_gltf_summary(entry["gltf"]).frames == 240
    assert not [p for p in os.listdir(os.path.dirname(entry["gltf"])) if "partial" in p]


def test_fbx_without_blender_is_one_clear_line(outputs, tmp_path):
    """No Blender on PATH: `-o x.fbx` fails before any work with the install command, no
    traceback, and writes nothing; BVH and glTF do not need Blender."""
    entry = entry_for(outputs, "synth")
    db = entry["command"][1]
    env = {"PATH": str(tmp_path / "empty"), "AVATAR_BLENDER": ""}  # empty: no Blender
    for cmd in (
        ["synth", db, "--frames", "30", "-o", tmp_path / "x.fbx"],
        ["convert", entry_for(outputs, "convert")["command"][1], tmp_path / "c.fbx"],
    ):
        r = avatar(*cmd, env=env)
        assert r.returncode == 1, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
        assert "needs Blender" in lines[0] and "apt-get install blender" in lines[0]
        assert str(cmd[-1]) in lines[0]
    assert not list(tmp_path.glob("*.fbx"))
    r = avatar("synth", db, "--frames", "30", "-o", tmp_path / "ok.glb", env=env)
    assert r.returncode == 0 and (tmp_path / "ok.glb").is_file(), r.stderr


def test_a_motion_on_its_own_skeleton_keeps_its_names(tmp_path):
    m = engine.load_bvh(corpus_file("fairmotion/pfnn_hierarchy.bvh"))
    save_gltf(m, tmp_path / "p.glb", 0.01)
    assert read_gltf_summary(tmp_path / "p.glb").names == m.names
