"""Near-duplicate frames, as real archives have them (issue 24, item 1): no build path gives a
negative distance, a clip whose frames are already in the database goes in once with a note,
and a refused save names the user's file.

Each CLI case builds a database with the real `avatar` command and a walk (`avatar synth`)
then uses it. The property test runs every build path (exact, ANN, Dask on a real
LocalCluster) on float32 features of identical, shifted and time-warped frames."""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import engine
from engine.graph import avdb, candidates, database, motion_graph
from tests.conftest import SAMPLE_ARCHIVE
from tests.near_duplicate_support import mixamo_circle_walk

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

from near_duplicates import near_copy  # noqa: E402

WALK = SAMPLE_ARCHIVE / "walk" / "walk_02_01.bvh"
RUN = SAMPLE_ARCHIVE / "run" / "run_09_01.bvh"


def _avatar(*args, timeout=240):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env={**os.environ, "PYOPENGL_PLATFORM": "egl"},
    )


def _walk_uses(db_path: Path, tmp_path: Path) -> None:
    """The database saved, reads back with distances >= 0, and a walk is made from it."""
    db = avdb.load_database(db_path)
    assert len(db.cand_dist) and db.cand_dist.min() >= 0 and np.isfinite(db.cand_dist).all()
    out = tmp_path / f"{db_path.stem}-walk.bvh"
    r = _avatar("synth", db_path, "--frames", "120", "--seed", "3", "-o", out)
    assert r.returncode == 0, r.stderr
    assert engine.load_bvh(out).num_frames == 120


# ---- the cases of the issue, through the command line ---------------------------------------------
def test_a_clip_given_twice_goes_in_once(tmp_path):
    db = tmp_path / "twice.avdb"
    r = _avatar("db", "create", db, "--base", WALK, WALK, "-q")
    assert r.returncode == 0, r.stderr
    assert f"clip {WALK} is given twice: it went in once" in r.stdout
    assert avdb.load_database(db).clip_names == (str(WALK),)
    _walk_uses(db, tmp_path)


def test_a_copy_under_another_name_goes_in_once(tmp_path):
    copy = tmp_path / "copy_of_walk.bvh"
    shutil.copyfile(WALK, copy)
    db = tmp_path / "copy.avdb"
    r = _avatar("db", "create", db, "--base", WALK, RUN, copy, "-q")
    assert r.returncode == 0, r.stderr
    assert f"clip {copy} has the same frames as {WALK}: it went in once" in r.stdout
    assert f"{copy}: no usable frames" not in r.stdout  # the note says why it is not in
    assert avdb.load_database(db).clip_names == (str(WALK), str(RUN))
    _walk_uses(db, tmp_path)


def test_db_add_of_a_clip_already_in_the_database(tmp_path):
    db = tmp_path / "add.avdb"
    assert _avatar("db", "create", db, "--base", WALK, RUN, "-q").returncode == 0
    before = avdb.load_database(db)
    copy = tmp_path / "walk_again.bvh"
    shutil.copyfile(WALK, copy)
    r = _avatar("db", "add", db, WALK, copy, "-q")
    assert r.returncode == 0, r.stderr
    assert f"clip {WALK} has the same frames as {WALK}, already in the database: it went in once" in r.stdout
    assert f"clip {copy} has the same frames as {WALK}, already in the database" in r.stdout
    assert "added 0 files: 2 clips" in r.stdout
    after = avdb.load_database(db)
    assert after.clip_names == before.clip_names and np.array_equal(after.cand_dist, before.cand_dist)
    # a new clip beside a copy: the new one goes in, the copy does not
    r = _avatar("db", "add", db, SAMPLE_ARCHIVE / "walk" / "walk_05_01.bvh", copy, "-q")
    assert r.returncode == 0, r.stderr
    assert "added 1 file: 3 clips" in r.stdout
    _walk_uses(db, tmp_path)


def test_a_mixamo_walk_in_a_circle_whose_laps_repeat(tmp_path):
    """A 60 fps clip whose laps' frames are the same numbers, on its own (it refused to save,
    at its own rate and at the default 30 fps)."""
    clip = mixamo_circle_walk(tmp_path / "circle.bvh", fps=60.0)
    assert engine.load_bvh(clip).names[0] == "mixamorig:Hips"
    db = tmp_path / "circle.avdb"
    r = _avatar("db", "create", db, "--base", clip, "--fps", "60", "-q")
    assert r.returncode == 0, r.stderr
    loaded = avdb.load_database(db)
    assert loaded.num_frames == 1200 and (loaded.cand_dist == 0).any()  # the repeats, at distance 0
    _walk_uses(db, tmp_path)


def test_an_exact_build_of_time_warped_copies_with_offsets(tmp_path):
    """Copies of the sample clips at 0.85-1.15x with constant channel offsets up to 2 degrees."""
    rng = np.random.default_rng(5)
    files = []
    for src in ("basketball/dribble_forward_06_02.bvh", "walk/walk_02_01.bvh", "walk/walk_07_01.bvh"):
        m = engine.load_bvh(SAMPLE_ARCHIVE / src)
        for k, speed in enumerate((0.85, 1.0, 1.15)):
            p = tmp_path / f"{Path(src).stem}~{k}.bvh"
            engine.save_bvh(near_copy(m, rng, 30.0, speed=speed), p)
            files.append(p)
    db = tmp_path / "warped.avdb"
    r = _avatar("db", "create", db, "--base", *files, "--candidates", "exact", "-q")
    assert r.returncode == 0, r.stderr
    assert len(avdb.load_database(db).clip_names) == len(files)
    _walk_uses(db, tmp_path)


def test_a_refused_save_names_the_users_file_not_the_temporary_one(tmp_path):
    from avatar.errors import OutputError
    from avatar.outputs import written

    db = database.create_database([(str(WALK), engine.load_bvh(WALK))])
    bad = dataclasses.replace(db, cand_dist=np.full_like(db.cand_dist, np.nan))
    out = tmp_path / "my3.avdb"
    with pytest.raises(OutputError) as caught, written(out) as tmp:
        avdb.save_database(bad, tmp)
    msg = str(caught.value)
    assert msg.startswith(f"cannot write {out}: refusing to write an inconsistent database")
    assert "partial" not in msg and str(tmp) not in msg
    assert not out.exists() and os.listdir(tmp_path) == []


# ---- every build path on near-duplicate float32 frames ---------------------------------------------
@pytest.fixture(scope="module")
def local_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        yield cluster.scheduler_address


def _near_duplicate_frames(seed: int, frames: int, dims: int, scale: float):
    """A smooth random clip, then the same clip again, shifted by 1e-6, and time-warped."""
    rng = np.random.default_rng(seed)
    base = np.cumsum(rng.normal(0, 0.1, (frames, dims)), axis=0) * scale + rng.normal(0, scale, dims)
    t = np.clip(np.arange(frames) * rng.uniform(0.85, 1.15), 0, frames - 1)
    i = np.minimum(t.astype(int), frames - 2)
    a = (t - i)[:, None]
    warped = base[i] * (1 - a) + base[i + 1] * a
    clips = [base, base.copy(), base + 1e-6, warped]
    X = np.concatenate(clips).astype(np.float32)
    starts = np.concatenate(([0], np.cumsum([len(c) for c in clips]))).astype(np.int64)
    return X, starts


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seed=st.integers(0, 2**31),
    frames=st.integers(40, 160),
    dims=st.sampled_from([3, 16, 61, 200]),
    scale=st.sampled_from([1e-3, 1.0, 30.0]),
)
def test_no_build_path_gives_a_negative_distance(local_cluster, seed, frames, dims, scale):
    X, starts = _near_duplicate_frames(seed, frames, dims, scale)
    cc = np.zeros(len(X), np.int64)
    sigma = float(np.mean((X[1:] - X[:-1]).astype(np.float64) ** 2) * dims) + 1e-12
    found = {
        "exact": motion_graph.build_candidates(X, starts, cc, sigma, 0.3, 2),
        "ann": candidates.build_candidates(X, starts, cc, sigma, 0.3, 2, method="ann", per_frame=0),
        "dask": candidates.build_candidates(X, starts, cc, sigma, 0.3, 2, method="exact", scheduler=local_cluster),
    }
    for path, cand in found.items():
        assert len(cand.dist), path
        assert np.isfinite(cand.dist).all() and cand.dist.min() >= 0, (path, float(cand.dist.min()))
