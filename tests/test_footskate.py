"""Footskate cleanup (engine.footskate) on real walks and runs: planted toes stay put, bones
keep their lengths, the body above the hips is untouched, knees stay in the source's range,
accelerations stay natural; the IK on its own; the command line's --no-cleanup; the TUI's saves."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SAMPLE_ARCHIVE, corpus_file

import engine
from engine import quat
from engine.control.runs import clean_run, scripted_run
from engine.footskate import FootskateSettings, clean, clean_path, database_knee_range
from engine.footskate import legs as legs_mod
from engine.graph import database
from engine.graph.avdb import save_database
from engine.graph.contacts import foot_joints, planted_toe_speeds
from engine.synthesis import walk as synthesis

SEEDS = range(10)
FRAMES = 1000


@pytest.fixture(scope="module")
def db():
    """The sample's walks and runs, as `avatar db create` makes them (defaults)."""
    files = sorted((SAMPLE_ARCHIVE / "walk").glob("*.bvh")) + sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))
    return database.create_database([(f.name, engine.load_bvh(f)) for f in files])


@pytest.fixture(scope="module")
def walks(db):
    """(path, synthesized, cleaned) for 10 seeds of 1,000-frame random walks."""
    out = []
    for seed in SEEDS:
        path = synthesis.random_walk(db, FRAMES, seed)
        raw = synthesis.render_path(db, path)
        out.append((path, raw, clean_path(db, path, raw)[0]))
    return out


def _toes(names) -> list[int]:
    return [t for _, t in foot_joints(names)]


def _source_clips(db):
    return [
        db.skeleton_motion(db.rotations[a:b], db.root[a:b]) for a, b in zip(db.starts[:-1], db.starts[1:], strict=True)
    ]


def _accelerations(motions) -> np.ndarray:
    return np.concatenate(
        [(np.linalg.norm(np.diff(m.positions(), 2, axis=0), axis=-1) / m.frame_time**2).ravel() for m in motions]
    )


def _leg_joints(m) -> set[int]:
    return {j for leg in legs_mod.legs_of(m.names, m.parents) for j in (leg.hip, leg.knee, leg.ankle)}


def test_planted_toes_move_at_most_half_as_fast_as_in_the_source_clips(db, walks):
    toes = _toes(db.names)
    src = np.concatenate([planted_toe_speeds(m.positions(), toes, db.frame_time) for m in _source_clips(db)]).mean()
    raw = np.concatenate([planted_toe_speeds(r.positions(), toes, db.frame_time) for _, r, _ in walks]).mean()
    out = np.concatenate([planted_toe_speeds(c.positions(), toes, db.frame_time) for _, _, c in walks]).mean()
    assert raw > src  # the cuts make feet skate
    assert out <= 0.5 * src, (out, src, raw)


def test_bones_keep_their_lengths_and_the_body_above_the_hips_is_untouched(db, walks):
    for _, raw, out in walks[:3]:
        assert np.array_equal(out.offsets, raw.offsets) and out.names == raw.names
        pos = out.positions()
        bones = np.linalg.norm(pos[:, 1:] - pos[:, out.parents[1:]], axis=-1)
        assert np.abs(bones - np.linalg.norm(out.offsets[1:], axis=-1)).max() < 1e-9
        legs = _leg_joints(out)
        assert len(legs) == 6
        rest = [j for j in range(out.num_joints) if j not in legs]
        ang = np.degrees(quat.angle_between(raw.rotations[:, rest], out.rotations[:, rest]))
        assert ang.max() <= 1e-9
        # the root only goes down, and never sideways
        assert np.array_equal(out.root[:, [0, 2]], raw.root[:, [0, 2]])
        assert (out.root[:, 1] <= raw.root[:, 1]).all()
        assert (out.root[:, 1] < raw.root[:, 1] - 1e-6).any()  # it did need to, on these walks


def test_knees_stay_within_the_source_clips_range_and_accelerations_stay_natural(db, walks):
    bends = database_knee_range(db)
    tol = 1e-7  # radians: what arccos resolves at a straight knee (the sources' straightest is 7e-8)
    for _, _, out in walks:
        a = legs_mod.knee_angles(legs_mod.legs_of(out.names, out.parents), out.rotations, out.offsets)
        assert (a.min(axis=0) >= bends[:, 0] - tol).all() and (a.max(axis=0) <= bends[:, 1] + tol).all()
    src = np.percentile(_accelerations(_source_clips(db)), 99.9)
    out = np.percentile(_accelerations([c for _, _, c in walks]), 99.9)
    assert out <= 1.0 * src, (out, src)


def test_the_database_contacts_are_the_prior(db, walks):
    path, raw, out = walks[0]
    none, report = clean(raw, np.zeros((len(path), 2), bool), path, database_knee_range(db))
    assert report.contacts == 0 and report.lowered_frames == 0
    assert np.allclose(np.abs((none.rotations * raw.rotations).sum(-1)), 1.0, atol=1e-12)
    assert np.array_equal(none.root, raw.root)
    _, report = clean_path(db, path, raw)
    assert report.contacts > 50 and report.planted_frames > 0.5 * len(path)
    # a settings change the pins depend on changes the result
    longer, _ = clean(raw, db.contacts[path], path, database_knee_range(db), FootskateSettings(blend_time=0.4))
    assert not np.allclose(longer.rotations, out.rotations)


def test_walks_from_other_sources_are_cleaned_as_well(db):
    """Data made differently from the sample's walk and run database: Xia et al.'s neutral and
    angry walks (their own skeleton and floor) with two CMU walks, one on uneven terrain."""
    files = [
        corpus_file("xia_style_dme/neutral_01_000.bvh"),
        corpus_file("xia_style_dme/angry_13_000.bvh"),
        SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh",
        SAMPLE_ARCHIVE / "misc" / "walk_uneven_terrain_03_01.bvh",
    ]
    mixed = database.create_database([(f.name, engine.load_bvh(f)) for f in files])
    toes = _toes(mixed.names)
    src = np.concatenate(
        [planted_toe_speeds(m.positions(), toes, mixed.frame_time) for m in _source_clips(mixed)]
    ).mean()
    out = []
    for seed in range(3):
        path = synthesis.random_walk(mixed, FRAMES, seed)
        cleaned = clean_path(mixed, path, synthesis.render_path(mixed, path))[0]
        out.append(planted_toe_speeds(cleaned.positions(), toes, mixed.frame_time))
    assert np.concatenate(out).mean() <= 0.5 * src


def test_a_steered_walk_is_cleaned_too(db):
    run, _ = scripted_run(db, steer="0:0,3:90", frames=300, seed=2)
    out, report = clean_run(run, db)
    toes = _toes(db.names)
    before = planted_toe_speeds(run.motion.positions(), toes, db.frame_time).mean()
    after = planted_toe_speeds(out.positions(), toes, db.frame_time).mean()
    assert report.contacts > 10 and after < 0.5 * before, (before, after)
    assert np.array_equal(out.offsets, run.motion.offsets)


# ------------------------------------------------------------------------------- the IK alone


@pytest.fixture(scope="module")
def walk_clip():
    """A walk on the maximal skeleton from another source and skeleton than the sample's."""
    return engine.to_maximal(engine.load_bvh(corpus_file("xia_style_dme/neutral_01_000.bvh")))


def test_two_bone_ik_reaches_keeps_the_foot_and_the_swivel_plane(walk_clip):
    m = walk_clip
    legs = legs_mod.legs_of(m.names, m.parents)
    leg = legs[0]
    pose = legs_mod.leg_pose(legs, m.rotations, m.root, m.offsets)
    rng = np.random.default_rng(4)
    target = pose.ankle + rng.normal(scale=0.03, size=pose.ankle.shape)
    bends = np.array([[0.0, np.pi]] * 2)

    def solved(target):
        hip, knee, ankle, reached = legs_mod.two_bone_ik(legs, pose, m.offsets, target, bends)
        rot = np.array(m.rotations)
        for k, lg in enumerate(legs):
            rot[:, lg.hip], rot[:, lg.knee], rot[:, lg.ankle] = hip[:, k], knee[:, k], ankle[:, k]
        return m.replace(rotations=rot), reached

    out, reached = solved(target)
    reachable = np.linalg.norm(target - pose.hip, axis=-1) < legs_mod.reach(legs, m.offsets, np.array([0.02, 0.02]))
    ankles = [lg.ankle for lg in legs]
    err = np.linalg.norm(out.positions()[:, ankles] - target, axis=-1)
    assert reachable.mean() > 0.5 and err[reachable].max() < 1e-9
    assert np.allclose(reached[reachable], target[reachable], atol=1e-9)
    # the feet's world orientations are kept (so the toes' too)
    feet = ankles + [lg.toe for lg in legs]
    g0, g1 = m.global_rotations(), out.global_rotations()
    assert np.degrees(quat.angle_between(g0[:, feet], g1[:, feet])).max() < 1e-9
    # moving the target along hip-to-ankle keeps the knee in its plane with hip and ankle
    p = solved(pose.hip + 0.97 * (pose.ankle - pose.hip))[0].positions()
    n0 = np.cross(pose.knee[:, 0] - pose.hip[:, 0], pose.ankle[:, 0] - pose.hip[:, 0])
    n0 /= np.linalg.norm(n0, axis=-1, keepdims=True)
    off_plane = np.abs(np.sum((p[:, leg.knee] - pose.hip[:, 0]) * n0, axis=-1))
    bent = legs_mod.knee_angles(legs, m.rotations, m.offsets)[:, 0] > np.radians(20)
    assert bent.any() and off_plane[bent].max() < 1e-9


def test_a_target_out_of_reach_straightens_the_knee_only_as_far_as_allowed(walk_clip):
    m = walk_clip
    legs = legs_mod.legs_of(m.names, m.parents)
    pose = legs_mod.leg_pose(legs, m.rotations, m.root, m.offsets)
    far = pose.hip + 3.0 * (pose.ankle - pose.hip)
    bends = np.radians([[10.0, 100.0], [12.0, 90.0]])
    _, knee, _, reached = legs_mod.two_bone_ik(legs, pose, m.offsets, far, bends)
    rot = np.array(m.rotations)
    for k, lg in enumerate(legs):
        rot[:, lg.knee] = knee[:, k]
    a = legs_mod.knee_angles(legs, rot, m.offsets)
    assert np.allclose(a, bends[:, 0], atol=1e-7)
    d = np.linalg.norm(reached - pose.hip, axis=-1)
    assert np.allclose(d, legs_mod.reach(legs, m.offsets, bends[:, 0]), atol=1e-9)


# ------------------------------------------------------------------ the command line and the TUI


def _avatar(*args):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], cwd=ROOT, capture_output=True, text=True, timeout=300
    )


def test_synth_cleans_by_default_and_no_cleanup_leaves_the_feet(db, tmp_path):
    save_database(db, tmp_path / "w.avdb")
    r = _avatar("synth", tmp_path / "w.avdb", "--frames", "200", "--seed", "4", "-o", tmp_path / "c.bvh")
    assert r.returncode == 0, r.stderr
    assert "feet pinned in" in r.stdout
    r = _avatar(
        "synth", tmp_path / "w.avdb", "--frames", "200", "--seed", "4", "-o", tmp_path / "r.bvh", "--no-cleanup"
    )
    assert r.returncode == 0, r.stderr
    assert "feet pinned" not in r.stdout
    cleaned, raw = engine.load_bvh(tmp_path / "c.bvh"), engine.load_bvh(tmp_path / "r.bvh")
    want = synthesis.render_path(db, synthesis.random_walk(db, 200, 4))
    assert np.allclose(raw.positions(), want.positions(), atol=1e-4)  # as synthesized
    assert not np.allclose(cleaned.positions(), want.positions(), atol=1e-3)
    toes = _toes(db.names)
    assert planted_toe_speeds(cleaned.positions(), toes, db.frame_time).mean() < 0.6 * (
        planted_toe_speeds(raw.positions(), toes, db.frame_time).mean()
    )


def test_the_tuis_saves_are_cleaned(db):
    from tui import graph

    item = graph.random_walk(db, seed=3, seconds=10.0)
    out = graph.clean_feet(db, item)
    assert np.array_equal(out.rotations, clean_path(db, item.frames, item.motion)[0].rotations)
    live = graph.LiveWalk(db, seed=3)
    whole = live.item(whole=True)
    assert len(whole.frames) == whole.motion.num_frames
    assert not np.allclose(graph.clean_feet(db, whole).rotations, whole.motion.rotations)
