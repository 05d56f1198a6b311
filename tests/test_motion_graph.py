"""Frame distances, pruning rules and the graph, on real walks (converted, 30 fps)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import SAMPLE_ARCHIVE, sample_files

import engine
from engine.graph import contacts, database, distances, features, motion_graph, pruning

WALKS = ["walk/walk_02_01.bvh", "walk/walk_05_01.bvh", "walk/walk_07_01.bvh", "run/run_jog_02_03.bvh"]


@pytest.fixture(scope="module")
def db():
    return database.create_database([(w, engine.load_bvh(SAMPLE_ARCHIVE / w)) for w in WALKS])


def reference_candidates(X, starts, codes, sigma, threshold, min_jump):
    """Every rule written out directly on a dense float64 S (small databases only)."""
    F = len(X)
    S = features.squared_distances(X, X)
    cid, first, last = distances.clip_layout(starts, F)
    dmax = -sigma * np.log(threshold)
    counts = dict.fromkeys(("pairs", "threshold", "local_maxima", "nearby", "contacts"), 0)
    kept = set()
    for i in np.flatnonzero(~last):
        k = i + 1
        js = np.flatnonzero(np.arange(F) != k)
        counts["pairs"] += len(js)
        js = js[S[k, js] < dmax]
        counts["threshold"] += len(js)
        for j in js:
            s = S[k, j]
            ok = True
            for dk in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    kk, jj = k + dk, j + dj
                    if (
                        (dk or dj)
                        and 0 <= kk < F
                        and 0 <= jj < F
                        and cid[kk] == cid[k]
                        and cid[jj] == cid[j]
                        and S[kk, jj] < s
                    ):
                        ok = False
            if not ok:
                continue
            counts["local_maxima"] += 1
            if cid[i] == cid[j] and abs(j - i - 1) <= min_jump:
                continue
            counts["nearby"] += 1
            if codes[k] != codes[j]:
                continue
            counts["contacts"] += 1
            kept.add((int(i), int(j)))
    return kept, counts


def test_natural_continuation_scores_best(db):
    X = db.features
    S = features.squared_distances(X, X)
    _, first, last = distances.clip_layout(db.starts, db.num_frames)
    rows = np.flatnonzero(~last)
    D = S[rows + 1]  # D(i, j) = S(i + 1, j)
    best = np.argmin(D, axis=1)
    assert np.mean(best == rows + 1) > 0.99
    assert np.all(D[np.arange(len(rows)), rows + 1] <= D.min(axis=1) + 1e-9)
    # off by one would fail: S(i, j) itself is not minimised at i + 1
    assert np.mean(np.argmin(S[rows], axis=1) == rows + 1) < 0.05


def test_blocked_build_equals_every_rule_written_out(db):
    s = db.settings
    codes = contacts.contact_state(db.contacts)
    want, want_counts = reference_candidates(db.features, db.starts, codes, s.sigma, s.threshold, s.min_jump_frames)
    assert len(want) > 50
    old = motion_graph._DENSE
    try:
        for block, dense in ((1024, 0.02), (37, 0.0), (5, 0.02), (64, 1.0)):
            motion_graph._DENSE = dense
            c = motion_graph.build_candidates(
                db.features, db.starts, codes, s.sigma, s.threshold, s.min_jump_frames, block_rows=block, workers=2
            )
            assert set(zip(c.src.tolist(), c.dst.tolist(), strict=True)) == want, (block, dense)
            assert c.counts == want_counts
    finally:
        motion_graph._DENSE = old
    assert np.all(np.diff(db.cand_src) >= 0)


def test_counts_shrink_rule_by_rule_and_transitions_cross_clips(db):
    st = db.stage_counts()
    order = [st[k] for k in motion_graph.STAGES]
    assert order == sorted(order, reverse=True) and order[-1] > 0
    g = db.graph
    cid = db.clip_of_frame
    assert np.count_nonzero(cid[g.src] != cid[g.dst]) > 10
    pairs = set(zip(cid[g.src].tolist(), cid[g.dst].tolist(), strict=True)) - {(c, c) for c in range(db.num_clips)}
    assert len(pairs) >= 2  # both ways between two clips at least
    assert len(np.unique(cid[g.alive])) >= 2


def test_incremental_add_equals_full_build(db):
    clips = [(w, engine.load_bvh(SAMPLE_ARCHIVE / w)) for w in WALKS]
    small = database.create_database(clips[:2], database.Settings(sigma=db.sigma))
    grown = database.add_clips(small, clips[2:])
    assert np.array_equal(grown.cand_src, db.cand_src) and np.array_equal(grown.cand_dst, db.cand_dst)
    assert np.allclose(grown.cand_dist, db.cand_dist, rtol=1e-5, atol=1e-4)  # float32 GEMM, other blocks
    assert grown.stage_counts() == db.stage_counts()


def test_each_clips_nearest_other_clip_frame_comes_from_the_builds_own_blocks(db):
    """The coverage report's closest pairs: found inside the build's blocks (any block size, an
    add's new pairs combined with what the smaller database found), the dense minimum."""
    from engine.graph.coverage import CLIP_NEAREST

    S = features.squared_distances(db.features, db.features)
    cid = db.clip_of_frame
    want = np.array([S[cid == c][:, cid != c].min() for c in range(db.num_clips)])
    np.testing.assert_allclose(db.__dict__[CLIP_NEAREST], want, rtol=1e-4, atol=1e-6)
    codes = contacts.contact_state(db.contacts)
    s = db.settings
    for block in (5, 37, 300):
        c = motion_graph.build_candidates(db.features, db.starts, codes, s.sigma, s.threshold, 6, block_rows=block)
        np.testing.assert_allclose(c.clip_nearest, want, rtol=1e-4, atol=1e-6)
    clips = [(w, engine.load_bvh(SAMPLE_ARCHIVE / w)) for w in WALKS]
    grown = database.add_clips(database.create_database(clips[:2], database.Settings(sigma=db.sigma)), clips[2:])
    np.testing.assert_allclose(grown.__dict__[CLIP_NEAREST], want, rtol=1e-4, atol=1e-6)
    read_back = dataclasses.replace(db)  # as from a file: measured again where a reason needs it
    assert CLIP_NEAREST not in read_back.__dict__


def test_windowed_blocks_give_the_full_rows_distances():
    """Points features at 120 fps (4 frames either side): the diagonal sums of per-frame products
    give S of the full rows, clip ends included, and the same transitions up to float32 ties."""
    clips = [(w, engine.load_bvh(SAMPLE_ARCHIVE / w)) for w in WALKS[:3]]
    db = database.create_database(clips, database.Settings(fps=120.0))
    X, starts, s = db.features, db.starts, db.settings
    assert s.window_frames == 4 and distances.window_rows(X, starts, 0) is None
    win = distances.window_rows(X, starts, s.window_frames)
    L, R = distances.augment(X)
    F = len(X)
    for rs, re, lo in ((0, 300, 0), (100, 613, 99), (F - 260, F, F - 261)):
        plain = distances.block_distances(L, R, rs, re, lo, F, np.empty((re - rs, F - lo), np.float32))
        fast = distances.block_distances(L, R, rs, re, lo, F, np.empty((re - rs, F - lo), np.float32), win)
        ref = features.squared_distances(X[rs:re], X[lo:])
        np.testing.assert_allclose(plain, ref, atol=2e-6)
        np.testing.assert_allclose(fast, ref, atol=2e-6)
        assert fast.min() >= 0
    codes = contacts.contact_state(db.contacts)
    a = motion_graph.build_candidates(X, starts, codes, s.sigma, s.threshold, s.min_jump_frames, block_rows=300)
    b = motion_graph.build_candidates(
        X, starts, codes, s.sigma, s.threshold, s.min_jump_frames, block_rows=300, window=s.window_frames
    )
    ka, kb = (
        set(zip(a.src.tolist(), a.dst.tolist(), strict=True)),
        set(zip(b.src.tolist(), b.dst.tolist(), strict=True)),
    )
    assert len(ka) > 200 and len(ka ^ kb) <= 0.02 * len(ka)  # ties between near-identical 120 fps frames
    np.testing.assert_allclose(a.clip_nearest, b.clip_nearest, atol=1e-6)


def test_scc_leaves_no_dead_end(db):
    g = db.graph
    _, first, last = distances.clip_layout(db.starts, db.num_frames)
    assert not g.alive[last].any()  # the last frame of a clip has no way out
    for f in np.flatnonzero(g.alive):
        succ = g.targets[g.indptr[f] : g.indptr[f + 1]]
        assert len(succ) and g.alive[succ].all()
        assert f not in succ
    assert not np.any(g.indptr[1:][~g.alive] - g.indptr[:-1][~g.alive])
    assert db.stage_counts()["scc"] == len(g.src)


def test_future_cost_keeps_more_frames_and_never_dead_ends(db):
    fc = database.retune(db, prune="future_cost")
    with pytest.raises(ValueError):
        database.retune(db, sigma=1.0)
    g = fc.graph
    assert g.alive.sum() >= db.graph.alive.sum()
    assert "future_cost" in fc.stage_counts()
    for f in np.flatnonzero(g.alive):
        succ = g.targets[g.indptr[f] : g.indptr[f + 1]]
        assert len(succ) and g.alive[succ].all()
    V = pruning.future_costs(fc.num_frames, fc.starts, g.src, g.dst, g.dist)
    _, first, last = distances.clip_layout(fc.starts, fc.num_frames)
    assert V[last].min() > V[g.alive].max()  # dead ends cost more than any frame that avoids them


def test_joint_weights_by_canonical_name():
    cmu = engine.load_bvh(SAMPLE_ARCHIVE / WALKS[0])
    w = dict(zip(cmu.names, features.joint_weights(cmu.names), strict=True))
    assert w["Hips"] == w["LowerBack"] == w["LeftArm"] == w["LeftForeArm"] == w["RightUpLeg"] == w["RightLeg"] == 1
    assert (
        w["Neck"] == w["Neck1"] == w["Head"] == w["LeftHand"] == w["LeftFoot"] == w["RightToeBase"] == w["LThumb"] == 0
    )
    w2 = features.joint_weights(cmu.names, {"LeftHand": 0.5, "LowerBack": 2.0, "RightForeArm": 0})
    assert w2[cmu.index("LeftHand")] == 0.5 and w2[cmu.index("LowerBack")] == 2.0 and w2[cmu.index("Spine")] == 1.0
    assert w2[cmu.index("RightForeArm")] == 0
    m = engine.to_maximal(cmu)  # canonical names: the same weights, looked up directly
    wm = dict(zip(m.names, features.joint_weights(m.names), strict=True))
    assert wm["Spine"] == wm["LeftShoulder"] == wm["RightArm"] == 1 and wm["LeftHandThumb1"] == wm["LeftToeBase"] == 0
    with pytest.raises(ValueError):
        features.joint_weights(cmu.names, {"Hips": -1})


def test_features_give_the_chordal_distance():
    rng = np.random.default_rng(0)
    q = engine.quat.normalize(rng.normal(size=(6, 3, 4)))
    X = features.frame_features(q, np.zeros((6, 3)), np.array([0, 6]), 1 / 30, np.array([0.0, 2.0, 0.5]), nu=0.0)
    ang = engine.quat.angle_between(q[:, None], q[None, :])  # (6, 6, 3)
    want = (np.array([0.0, 2.0, 0.5]) * 4 * (1 - np.cos(ang))).sum(-1)
    assert np.allclose(features.squared_distances(X, X), want, atol=1e-5)


def test_cleanup_finds_the_t_pose_and_flipping_thumbs():
    from engine.graph import cleanup

    for p in sample_files()[:8]:
        m = engine.load_bvh(p)
        c = cleanup.clean_clip(m.rotations)
        assert c.outlier_frames[:1] == (0,), p.name  # CMU's synthetic T-pose
        assert c.segments[0][0] == 1
    m = engine.load_bvh(SAMPLE_ARCHIVE / "basketball/dribble_shoot_06_15.bvh")
    flips = {m.names[j] for j in cleanup.clean_clip(m.rotations).flipping_joints}
    assert "LThumb" in flips and not flips & {"LeftArm", "LeftUpLeg", "Hips", "Spine"}
    # generally, not by name: a glitch frame in the middle of a clean clip splits it
    q = np.array(m.rotations[1:])
    q[200] = engine.quat.identity((q.shape[1],))
    c = cleanup.clean_clip(q)
    assert 200 in c.outlier_frames and (0, 200) in c.segments


def test_contacts_alternate_on_a_walk(db):
    a, b = int(db.starts[0]), int(db.starts[1])
    c = db.contacts[a:b]
    assert 0.3 < c[:, 0].mean() < 0.85 and 0.3 < c[:, 1].mean() < 0.85
    assert np.count_nonzero(np.diff(c[:, 0].astype(int))) >= 2
    pos = db.skeleton_motion(db.rotations[a:b], db.root[a:b]).positions()
    feet = contacts.foot_joints(db.names)
    s = contacts.foot_skating(pos, c, feet, db.frame_time)
    speed = np.linalg.norm(np.diff(pos[:, feet[0][0]][:, [0, 2]], axis=0), axis=1) / db.frame_time
    assert s["mean_speed"] < 0.3 * speed.mean()  # metres: feet barely move while planted


def test_distances_ignore_where_a_clip_walks_and_which_way_it_faces(db):
    """Root position is left out, the root's heading removed; the optional root term
    (root_weight > 0) is facing-invariant too, and so are the steering arrays."""
    a, b = int(db.starts[0]), int(db.starts[1])
    rot, root = db.rotations[a:b].copy(), db.root[a:b].copy()
    turn = engine.quat.from_yaw(np.array(1.1))
    rot2 = rot.copy()
    rot2[:, 0] = engine.quat.mul(turn, rot[:, 0])
    root2 = engine.quat.rotate(turn, root) + np.array([5.0, 0.0, -3.0])
    st = np.array([0, b - a])
    for rw in (0.0, 1.0):
        f1 = features.frame_features(rot, root, st, db.frame_time, db.weights, 0.1, rw)
        f2 = features.frame_features(rot2, root2, st, db.frame_time, db.weights, 0.1, rw)
        assert np.allclose(f1, f2, atol=1e-5)
    with_root = features.frame_features(rot, root + np.array([0.0, 0.3, 0.0]), st, db.frame_time, db.weights, 0.1, 1.0)
    assert not np.allclose(with_root, features.frame_features(rot, root, st, db.frame_time, db.weights, 0.1, 1.0))
    moved = database.dataclasses.replace(
        db, rotations=np.concatenate((rot2, db.rotations[b:])), root=np.concatenate((root2, db.root[b:]))
    )
    assert np.allclose(moved.root_velocity[a:b], db.root_velocity[a:b], atol=1e-9)
    assert np.allclose(np.angle(np.exp(1j * (moved.facing[a:b] - db.facing[a:b]))), 1.1)
