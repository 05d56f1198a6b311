"""One database from many clips and sources, grown over time: `add` equals `create`, every clip's
coverage is reported with its reason, the point-cloud metric, and walks that link sources."""

from __future__ import annotations

import json

import numpy as np
import pytest

import engine
from engine import quat
from engine.graph import avdb, coverage, database, features
from engine.synthesis import walk
from tests.conftest import SAMPLE_ARCHIVE, corpus_file

WALKS = sorted((SAMPLE_ARCHIVE / "walk").glob("*.bvh"))
assert len(WALKS) == 7


@pytest.fixture(scope="module")
def walks():
    return [(str(p), engine.load_bvh(p)) for p in WALKS]


def assert_same_database(a: database.Database, b: database.Database):
    assert a.clip_names == b.clip_names
    assert np.array_equal(a.starts, b.starts)
    assert np.array_equal(a.weights, b.weights)
    assert a.sigma == pytest.approx(b.sigma, rel=1e-12)
    assert a.settings == b.settings
    ga, gb = a.graph, b.graph
    assert np.array_equal(ga.src, gb.src) and np.array_equal(ga.dst, gb.dst)  # the same transitions
    assert np.array_equal(ga.alive, gb.alive)  # the same frames in the graph
    assert np.array_equal(ga.indptr, gb.indptr) and np.array_equal(ga.targets, gb.targets)
    np.testing.assert_allclose(ga.weights, gb.weights, rtol=1e-5)  # the same probabilities
    np.testing.assert_allclose(ga.dist, gb.dist, rtol=1e-4, atol=1e-7)
    assert a.stage_counts() == b.stage_counts()
    assert a.warnings == b.warnings


@pytest.mark.parametrize("metric", ["points", "rotations"])
def test_add_gives_the_database_create_gives(walks, metric):
    s = database.Settings(metric=metric)
    full = database.create_database(walks, s)
    notes: list[str] = []
    grown = database.add_clips(database.create_database(walks[:4], s), walks[4:], notes=notes)
    assert_same_database(full, grown)
    assert len(full.graph.src) > 300 and full.graph.alive.sum() > 700
    if metric == "points":  # a fixed sigma: only the new distances
        assert notes and notes[0].startswith("only the distances that involve the new frames")
    else:  # sigma is sigma_factor x the mean distance of all clips: it moves, so all of it again
        assert notes and notes[0].startswith("every distance was computed again: sigma changed")


def test_an_added_clip_with_a_flipping_joint_changes_the_weights_exactly_as_create(walks):
    # the thumbs count here; CMU's never-captured thumbs flip in three of the walks only
    s = database.Settings(weights=(("LeftHandThumb1", 1.0), ("RightHandThumb1", 1.0)))
    by = {stem(n): (n, m) for n, m in walks}
    order = [by[k] for k in ("walk_02_01", "walk_02_02", "walk_05_01", "walk_07_01")]
    order += [by[k] for k in ("walk_06_01", "walk_navigate_turns_09_12", "walk_slow_08_04")]
    first = database.create_database(order[:4], s)
    thumbs = [first.names.index("LeftHandThumb1"), first.names.index("RightHandThumb1")]
    assert first.weights[thumbs].tolist() == [1.0, 1.0] and not first.warnings
    notes: list[str] = []
    grown = database.add_clips(first, order[4:], notes=notes)
    assert grown.weights[thumbs].tolist() == [0.0, 0.0]
    assert notes[0] == (
        "every distance was computed again: an added clip has a joint that jumps between frames, now left out of the "
        "comparison"
    )
    assert_same_database(database.create_database(order, s), grown)
    assert grown.warnings == (database.flip_note("LeftHandThumb1"), database.flip_note("RightHandThumb1"))
    assert grown.warnings[0].startswith(
        "joint LeftHandThumb1 jumps by more than 90 degrees from one frame to the next in these clips"
    ) and grown.warnings[0].endswith(
        "it is left out of the frame comparison, so that it cannot hide good transitions; "
        "the motion still shows it as captured"
    )


def stem(name: str) -> str:
    return name.rsplit("/", 1)[-1].removesuffix(".bvh")


def test_add_with_a_fixed_sigma_stays_incremental_for_rotations(walks):
    s = database.Settings(metric="rotations", sigma=1.0)
    notes: list[str] = []
    grown = database.add_clips(database.create_database(walks[:4], s), walks[4:], notes=notes)
    assert_same_database(database.create_database(walks, s), grown)
    assert notes[0].startswith("only the distances")


def test_cli_create_then_add_equals_create(tmp_path, capsys):
    from avatar.cli import main

    a, b = tmp_path / "grown.avdb", tmp_path / "full.avdb"
    files = [str(p) for p in WALKS]
    assert main(["db", "create", str(a), "--base", *files[:4]]) == 0
    out = capsys.readouterr().out
    assert "created with 4 files: 4 clips" in out and "frames (" in out and "in the graph" in out
    assert main(["db", "add", str(a), *files[4:]]) == 0
    out = capsys.readouterr().out
    assert "added 3 files: 7 clips" in out and "before: 4 clips" in out and "only the distances" in out
    assert main(["db", "create", str(b), "--base", *files]) == 0
    capsys.readouterr()
    assert_same_database(avdb.load_database(a), avdb.load_database(b))


def test_coverage_says_which_clips_are_left_out_and_why(tmp_path, capsys, walks):
    from avatar.cli import main

    dance = SAMPLE_ARCHIVE / "dance/dance_sidesteps_pirouette_05_11.bvh"
    p = tmp_path / "db.avdb"
    assert main(["db", "create", str(p), "--base", *[n for n, _ in walks[:3]], str(dance)]) == 0
    out = capsys.readouterr().out
    assert (
        "warning: clip" in out and "dance_sidesteps_pirouette_05_11.bvh: none of its 148 frames are in the graph" in out
    )
    assert "no transition under the threshold: its closest frame in another clip is" in out
    assert main(["db", "info", str(p), "--json", "--no-quality"]) == 0
    info = json.loads(capsys.readouterr().out)
    rows = {c["name"]: c for c in info["clip_list"]}
    assert rows[str(dance)]["frames_in_graph"] == 0 and "threshold" in rows[str(dance)]["why_few"]
    assert all(
        rows[n]["why_few"] is None and rows[n]["frames_in_graph"] > 0.8 * rows[n]["frames"] for n, _ in walks[:3]
    )
    assert info["sources"]["walk"]["clips"] == 3 and info["sources"]["dance"] == {
        "clips": 1,
        "frames": 148,
        "frames_in_graph": 0,
    }
    assert len(info["coverage_warnings"]) == 1
    assert main(["db", "info", str(p)]) == 0
    text = capsys.readouterr().out
    assert "blended cuts as smooth as the source (share)" in text  # plain words for walk_cuts_within_natural_p99
    assert "at most --max-per-frame per frame" in text  # and for top_k


def test_a_clip_cut_off_from_the_component_is_told_apart(walks):
    runs = [(str(p), engine.load_bvh(p)) for p in sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))]
    db = database.create_database(walks + runs, database.Settings(metric="rotations"))  # the runs drop out here
    rows = {r["name"]: r for r in coverage.clip_coverage(db)}
    r = rows[str(SAMPLE_ARCHIVE / "run/run_09_01.bvh")]
    assert r["frames_in_graph"] == 0
    assert r["reason"].startswith("cut off from the largest strongly connected component: its transitions (")
    assert r["reason"].endswith("link it only to clips that are outside it too")
    r = rows[str(SAMPLE_ARCHIVE / "walk/walk_05_01.bvh")]
    assert r["frames_in_graph"] == 0 and r["reason"].startswith("no transition under the threshold")


def test_files_from_before_the_point_metric_still_read_as_rotations():
    s = database.Settings.from_json({"fps": 30.0, "sigma": 1.2, "threshold": 0.3})
    assert s.metric == "rotations" and s.preset == "lee" and not s.sigma_from_data


def test_point_features_are_the_mean_squared_joint_distance_and_ignore_position_and_facing(walks):
    db = database.create_database(walks[:2])
    assert db.settings.metric == "points" and db.settings.window_frames == 1
    a, b = int(db.starts[0]) + 10, int(db.starts[1]) + 20
    P = db.skeleton_motion(db.rotations, db.root).positions()
    w = db.weights
    k = np.flatnonzero(w > 0)

    def local(f):
        inv = quat.from_yaw(-quat.yaw(db.rotations[f, 0]))
        g = db.root[f] * np.array([1.0, 0.0, 1.0])
        return quat.rotate(inv[None], P[f, k] - g)

    want = sum((w[k] * ((local(a + o) - local(b + o)) ** 2).sum(1)).sum() for o in (-1, 0, 1)) / (3 * w[k].sum())
    X = db.features.astype(float)
    assert ((X[a] - X[b]) ** 2).sum() == pytest.approx(want, rel=1e-4)
    # the same clip turned by 70 degrees and moved elsewhere has the same features
    c0, c1 = int(db.starts[0]), int(db.starts[1])
    turn = quat.from_yaw(np.full(c1 - c0, np.radians(70.0)))
    rot = db.rotations[c0:c1].copy()
    rot[:, 0] = quat.mul(turn, rot[:, 0])
    root = quat.rotate(turn, db.root[c0:c1]) + np.array([3.0, 0.0, -5.0])
    moved = database._features(rot, root, np.array([0, c1 - c0]), db.settings, w, db.offsets, db.parents)
    np.testing.assert_allclose(moved, X[c0:c1], atol=2e-5)


def test_presets_weigh_the_joints_they_name():
    names = ("Hips", "Spine", "Head", "LeftArm", "LeftHand", "LeftHandIndex1", "LeftUpLeg", "LeftFoot")
    assert features.joint_weights(names, {}, "body").tolist() == [1, 1, 1, 1, 1, 0, 1, 1]
    assert features.joint_weights(names, {}, "legs").tolist() == [1, 0, 0, 0, 0, 0, 1, 1]
    assert features.joint_weights(names, {}, "locomotion").tolist() == [1, 0.3, 0.3, 0.1, 0.1, 0, 1, 1]
    assert features.joint_weights(names, {"Head": 0.5}, "lee").tolist() == [1, 1, 0.5, 1, 0, 0, 1, 0]
    with pytest.raises(ValueError, match="preset"):
        features.joint_weights(names, {}, "arms")
    with pytest.raises(ValueError, match="metric"):
        database.Settings(metric="euler")


def test_a_clip_that_walks_in_place_gets_root_motion_and_links():
    mh = corpus_file("makehuman/walk1.bvh")  # CC0 fixture: an in-place walk cycle
    db = database.create_database([(str(mh), engine.load_bvh(mh))] + [(str(p), engine.load_bvh(p)) for p in WALKS[:3]])
    assert any("walks in place" in w for w in db.warnings)
    c = db.clip_names.index(str(mh))
    a, b = int(db.starts[c]), int(db.starts[c + 1])
    assert np.linalg.norm(db.root[b - 1, [0, 2]] - db.root[a, [0, 2]]) > 0.5  # it walks now
    assert db.contacts[a:b].any()  # and its planted feet are found


# ---- the mixed walk archive: 7 CMU walks and walks from five other sources ------------------
MIXED = [
    "bandai_namco/dataset-1_walk_happy_001.bvh",
    "pymo_demo/AV_8Walk_Meredith_HVHA_Rep1.bvh",
    "xia_style_dme/neutral_01_000.bvh",
    "bvhpython_tests/test_freebvh.bvh",  # Mixamo names
    "makehuman/walk1.bvh",
]


@pytest.fixture(scope="module")
def mixed():
    files = [str(p) for p in WALKS] + [str(corpus_file(m)) for m in MIXED]  # skips without ../shared/corpus
    return [(f, engine.load_bvh(f)) for f in files]


def test_the_default_links_every_source_of_the_mixed_walk_archive(mixed):
    db = database.create_database(mixed)
    src = np.array([coverage.source_of(n) for n in db.clip_names])
    fsrc = src[db.clip_of_frame]
    g = db.graph
    assert len(set(src)) == 6
    for s in sorted(set(src)):
        mine = fsrc == s
        assert g.alive[mine].mean() >= 0.8, (s, g.alive[mine].mean())
        cross = (fsrc[g.src] != fsrc[g.dst]) & ((fsrc[g.src] == s) | (fsrc[g.dst] == s))
        assert cross.sum() > 0, s
    path = walk.random_walk(db, 5000, seed=0)
    assert set(fsrc[path]) == set(src)
    q = walk.measure_quality(db)
    assert q["walk_cut_jump_p99"] <= q["natural_velocity_jump_p99"]
    assert q["walk_skating_mean_speed"] <= 1.2 * q["source_skating_mean_speed"]


def test_the_sample_walks_and_runs_stay_as_good_as_with_joint_angles():
    files = sorted((SAMPLE_ARCHIVE / "walk").glob("*.bvh")) + sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))
    clips = [(str(p), engine.load_bvh(p)) for p in files]
    new = database.create_database(clips)
    old = database.create_database(clips, database.Settings(metric="rotations"))  # Lee et al.'s, the former default
    qn, qo = walk.measure_quality(new), walk.measure_quality(old)
    assert len(new.graph.src) >= len(old.graph.src) and new.graph.alive.sum() >= old.graph.alive.sum()
    assert qn["walk_cut_jump_p99"] <= max(qo["walk_cut_jump_p99"], qn["natural_velocity_jump_p99"])
    assert qn["walk_skating_mean_speed"] <= 1.1 * max(qo["walk_skating_mean_speed"], qn["source_skating_mean_speed"])
