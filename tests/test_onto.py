"""Motion onto the user's own rig (engine.retarget.onto): a synthesized walk written on real
rigs reads back with the rig's skeleton, points every mapped limb bone where the maximal
skeleton's does, and imports into a real Blender with our forward kinematics."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE, corpus_file

import engine
from engine import quat
from engine.graph import create_database, save_database
from engine.retarget.rig import onto
from engine.synthesis import synthesize

RIGS = [
    "cmu_dazfriendly_rgbdacq/102_01cc.bvh",  # Daz-style CMU names, lower case
    "bandai_namco/dataset-1_walk_happy_001.bvh",  # all bones along +X at rest, 6 channels on every joint
    "secondlife_opencollar/Bend 1.bvh",  # mSpine helpers
    "makehuman/walk1.bvh",  # Z-up, twist and face helpers
    "bvhpython_tests/test_freebvh.bvh",  # Mixamo names (mixamorig:)
]
LIMBS = [S + b for S in ("Left", "Right") for b in ("Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot")]
TOLERANCE_DEG = 0.5


@pytest.fixture(scope="module")
def walk():
    """A seeded random walk through a database of two sample walks (maximal skeleton, 30 fps)."""
    clips = [
        (p.stem, engine.load_bvh(p).slice(1, None)) for p in sorted((SAMPLE_ARCHIVE / "walk").glob("walk_0[25]_01.bvh"))
    ]
    db = create_database(clips)
    return db, synthesize(db, 150, seed=3)


def _angles(a, b):
    c = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def limb_errors(walk_motion, back, report) -> dict[str, float]:
    """Per mapped limb bone: the largest angle over all frames between the rig's bone (joint to
    its aim) and the maximal skeleton's same bone, in the maximal skeleton's axes."""
    sk = engine.load_skeleton()
    inv = {c: r for r, c in report.mapping.items()}
    A = np.array(report.axes)
    P, E = back.positions() @ A.T, back.end_site_positions() @ A.T
    Pm, Wm = walk_motion.positions(), walk_motion.global_rotations()
    out = {}
    for name in LIMBS:
        if name not in inv or name not in report.aims:
            continue
        j, aim = walk_motion.index(name), report.aims[name]
        if "/End Site" in aim:  # the rig's bone ends in an End Site: the maximal bone is its rest bone turned
            parent = back.index(aim.split("/End Site")[0])
            tip = E[:, [k for k, p in enumerate(back.end_parents) if p == parent][0]]
            want = quat.rotate(Wm[:, j], np.broadcast_to(sk.offsets[sk.aims[j]], (walk_motion.num_frames, 3)))
        else:
            tip = P[:, back.index(aim)]
            want = Pm[:, walk_motion.index(report.mapping[aim])] - Pm[:, j]
        out[name] = float(_angles(tip - P[:, back.index(inv[name])], want).max())
    return out


def with_root_offset_at_the_hips(rig_path, motion, out_dir):
    """The rig as Mixamo, Bandai Namco and MakeHuman exports give it: the root's OFFSET at the
    hips' rest height (`0 99.79 0`), the frames as they were (absolute, as Blender reads them)."""
    rig = engine.load_bvh(rig_path)
    on_rig, report = onto(motion, rig)
    up = np.array(report.rig.axes).T @ [0.0, 1.0, 0.0]  # the rig's up axis
    height = float(np.round(np.median(on_rig.root @ up), 2))
    lines = rig_path.read_text(encoding="utf-8").splitlines()
    at = next(i for i, ln in enumerate(lines) if ln.strip().startswith("OFFSET"))
    lines[at] = "\tOFFSET " + " ".join(f"{v:.2f}" for v in height * up + 0.0)
    p = out_dir / f"rig_{rig_path.stem.replace(' ', '_')}.bvh"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def written(walk, tmp_path_factory):
    """Each rig that is present, and each with a root OFFSET at the hips where its own is zero:
    (rig, the walk on it read back, report, path, the walk on it before writing)."""
    _, motion = walk
    out = tmp_path_factory.mktemp("onto")
    result = {}
    for i, rel in enumerate(RIGS):
        try:
            path = corpus_file(rel)
        except pytest.skip.Exception:
            continue
        rigs = {rel: path}
        if not engine.load_bvh(path).offsets[0].any():
            rigs[rel + " +root"] = with_root_offset_at_the_hips(path, motion, out)
        for key, rig_path in rigs.items():
            rig = engine.load_bvh(rig_path)
            on_rig, report = onto(motion, rig)
            p = out / f"{i}_{rig_path.stem.replace(' ', '_')}{'_root' if key != rel else ''}.bvh"
            engine.save_bvh(on_rig, p, keep_channels=True)
            result[key] = (rig, engine.load_bvh(p), report, p, on_rig)
    return result


@pytest.mark.parametrize("rel", [r + v for r in RIGS for v in ("", " +root")])
def test_a_walk_onto_a_rig_has_the_rigs_skeleton_and_limb_directions(walk, written, rel):
    if rel not in written:
        corpus_file(rel.removesuffix(" +root"))  # skips with the reason
        pytest.skip("the rig's own root OFFSET is not zero: tested as it is")
    _, motion = walk
    rig, back, report, path, on_rig = written[rel]
    assert back.names == rig.names
    assert np.array_equal(back.parents, rig.parents)
    assert np.array_equal(back.offsets, rig.offsets)  # the root's too: Blender's rest position of the hips
    root_offset = next(ln for ln in path.read_text().splitlines() if ln.strip().startswith("OFFSET"))
    assert np.array_equal(np.array(root_offset.split()[1:], float), rig.offsets[0])
    if rel.endswith("+root") or rel.startswith("makehuman"):
        assert rig.offsets[0].any()
    # and the motion is where onto put it: root channels absolute, read back so without doubt
    assert back.warnings == ()
    assert np.abs(back.positions() - on_rig.positions()).max() <= 1e-7 * rig.size
    assert np.array_equal(back.end_parents, rig.end_parents) and np.array_equal(back.end_offsets, rig.end_offsets)
    assert back.channels[1:] == rig.channels[1:] and back.rotation_orders == rig.rotation_orders
    assert back.num_frames == motion.num_frames and back.frame_time == pytest.approx(motion.frame_time)
    errors = limb_errors(motion, back, report.rig)
    assert len(errors) >= 10, errors  # Bandai's hands end in zero-length End Sites
    worst = max(errors, key=errors.get)
    assert errors[worst] <= TOLERANCE_DEG, (worst, errors[worst])
    # joints the maximal skeleton lacks keep their rest pose
    for name in report.kept:
        assert np.abs(np.abs(back.rotations[:, back.index(name), 0]) - 1).max() < 1e-9, name


def test_back_through_the_converter_the_rig_gives_the_walk_again(walk, written):
    """convert(onto(walk, rig)): the limb bones of the walk again (the round trip closes)."""
    _, motion = walk
    rig, back, _, _, _ = written.get("makehuman/walk1.bvh") or next(iter(written.values()))
    again, _ = engine.convert(back)
    for name in ("LeftUpLeg", "LeftLeg", "RightArm", "RightForeArm"):
        j = motion.index(name)
        k = int(engine.load_skeleton().aims[j])
        d1 = motion.positions()[:, k] - motion.positions()[:, j]
        d2 = again.positions()[:, k] - again.positions()[:, j]
        assert float(_angles(d1, d2).max()) <= TOLERANCE_DEG, name


def test_a_rig_that_is_not_a_body_is_refused():
    rig = engine.load_bvh(corpus_file("fairmotion/sinusoidal.bvh"))
    motion = engine.to_maximal(engine.load_bvh(corpus_file("cmu_cgspeed_assimp/01_01.bvh")).slice(1, 5))
    with pytest.raises(engine.ConversionError):
        onto(motion, rig)


# ---------------------------------------------------------------- the command line


def _avatar(*args):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_synth_and_convert_write_onto_a_rig(walk, tmp_path):
    db, _ = walk
    save_database(db, tmp_path / "w.avdb")
    rig_path = corpus_file("makehuman/walk1.bvh")
    rig = engine.load_bvh(rig_path)
    r = _avatar(
        "synth", tmp_path / "w.avdb", "--frames", "60", "--seed", "1", "-o", tmp_path / "s.bvh", "--onto", rig_path
    )
    assert r.returncode == 0, r.stderr
    assert "on the rig" in r.stdout and "makehuman" in r.stdout
    assert f"60 frames, {rig.num_joints} joints," in r.stdout  # the rig's, not the maximal skeleton's 71
    s = engine.load_bvh(tmp_path / "s.bvh")
    assert s.names == rig.names and s.num_frames == 60
    r = _avatar("convert", corpus_file("cmu_asf_amc/01_01.amc"), tmp_path / "c.bvh", "--onto", rig_path, "--report")
    assert r.returncode == 0, r.stderr
    assert "rig joints kept at rest" in r.stdout
    c = engine.load_bvh(tmp_path / "c.bvh")
    assert c.names == rig.names and c.num_frames == 2751
    r = _avatar(
        "convert",
        corpus_file("cmu_asf_amc/01_01.amc"),
        tmp_path / "x.bvh",
        "--onto",
        corpus_file("fairmotion/sinusoidal.bvh"),
    )
    assert r.returncode == 1 and "--onto" in r.stderr and "Traceback" not in r.stderr


# ---------------------------------------------------------------- Blender


@pytest.mark.blender
def test_blender_imports_each_rig_file_with_our_forward_kinematics(written, tmp_path):
    from test_blender_export import BLENDER, NO_BLENDER, SCRIPTS, compare_with_blender, run_blender

    if BLENDER is None:
        pytest.skip(NO_BLENDER)
    assert written
    paths = {rel: str(p) for rel, (_, _, _, p, _) in written.items()}
    assert any(written[rel][0].offsets[0].any() for rel in written)  # a root OFFSET that is not zero
    dump_path = tmp_path / "heads.json"
    run_blender(SCRIPTS / "dump_bone_heads.py", str(dump_path), *paths.values())
    dumped = json.loads(dump_path.read_text())["files"]
    for rel, (_, back, _, _, _) in written.items():
        figures = compare_with_blender(back, dumped[paths[rel]])
        assert figures["relative"] <= 1e-4, (rel, figures)
