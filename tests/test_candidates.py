"""How transitions are found: exact, ANN (faiss) with Lee's exact checks, and exact on Dask.

The Dask tests start a real `dask scheduler` and two `dask worker` processes on 127.0.0.1
(free ports), and stop them at the end."""

from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE_ARCHIVE

from engine.graph import avdb, candidates, features, motion_graph, pruning

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = str(SAMPLE_ARCHIVE)  # the bench's generator, on the session's copy of the sample
sys.path.insert(0, str(ROOT / "bench"))

from large_archive import archive_arrays, large_archive  # noqa: E402


@pytest.fixture(scope="module")
def small():
    return archive_arrays(6000, SAMPLE)[:4]


def _keys(src, dst, F):
    return np.unique(src.astype(np.int64) * F + dst)


def _recall_within_one(ref_src, ref_dst, got_src, got_dst, F) -> float:
    key = _keys(got_src, got_dst, F)
    hit = np.zeros(len(ref_src), bool)
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            q = (ref_src.astype(np.int64) + a) * F + ref_dst + b
            p = np.clip(np.searchsorted(key, q), 0, len(key) - 1)
            hit |= key[p] == q
    return float(hit.mean()) if len(hit) else 1.0


def test_generator_is_seeded_and_sized():
    a = large_archive(3000, seed=3, archive=SAMPLE)
    b = large_archive(3000, seed=3, archive=SAMPLE)
    c = large_archive(3000, seed=4, archive=SAMPLE)
    assert sum(m.num_frames for _, m in a) == 3000
    assert [n for n, _ in a] == [n for n, _ in b]
    assert all(np.array_equal(x.rotations, y.rotations) for (_, x), (_, y) in zip(a, b, strict=True))
    assert a[0][1].num_frames != c[0][1].num_frames or not np.allclose(a[0][1].rotations, c[0][1].rotations)


def test_exact_split_matches_the_blocked_build(small):
    """The seam: candidates.build_candidates(method='exact') is motion_graph.build_candidates."""
    X, starts, cc, sigma = small
    a = motion_graph.build_candidates(X, starts, cc, sigma, 0.3, 6)
    b = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="exact")
    assert a.counts == b.counts
    for x, y in ((a.src, b.src), (a.dst, b.dst), (a.dist, b.dist)):
        assert np.array_equal(x, y)


def test_ann_keeps_only_exact_local_minima_and_most_of_the_best(small):
    X, starts, cc, sigma = small
    F = len(X)
    exact = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="exact")
    ann = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="ann", nprobe=4)
    again = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="ann", nprobe=4)
    assert np.array_equal(ann.src, again.src) and np.array_equal(ann.dst, again.dst)  # deterministic
    assert 0 < len(ann.src) < len(exact.src)  # 4 lists of 150 searched: some are missed
    # every ANN transition is an exact one: the same local-minimum rule on the same distances
    assert np.isin(_keys(ann.src, ann.dst, F), _keys(exact.src, exact.dst, F)).all()
    # its distance is the exact distance D(i, j) = |f[i + 1] - f[j]|^2
    d = ((X[ann.src + 1].astype(float) - X[ann.dst]) ** 2).sum(1)
    assert np.allclose(ann.dist, d, rtol=1e-4, atol=1e-4)
    # with a per-frame cap, ANN finds nearly all of the best jumps
    ea = pruning.cap_per_frame(exact.src, exact.dst, exact.dist, 8)
    aa = pruning.cap_per_frame(ann.src, ann.dst, ann.dist, 8)
    assert _recall_within_one(ea[0], ea[1], aa[0], aa[1], F) > 0.9
    assert ann.counts["threshold"] < exact.counts["threshold"]


def test_ann_that_searches_every_list_is_the_exact_build(small):
    """The block test is the exact build's test: with every list searched, every pair is in
    some block with all of its 8 neighbours, and the result is the exact one (clip starts and
    ends, pairs of two first frames, and the threshold count included)."""
    X, starts, cc, sigma = small
    exact = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="exact")
    every = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="ann", nprobe=10**6, per_frame=0)
    assert every.counts == exact.counts
    assert np.array_equal(every.src, exact.src) and np.array_equal(every.dst, exact.dst)
    assert np.allclose(every.dist, exact.dist, rtol=1e-6, atol=1e-6)  # one GEMM shape or another


def test_ann_keeps_each_frames_nearest_minima(small):
    """per_frame P: every frame keeps (at least) its P nearest local minima, and nothing else
    than local minima; with every list searched these are the exact build's."""
    X, starts, _, sigma = small
    F = len(X)
    dmax = motion_graph.threshold_distance(sigma, 0.3)
    k, j, s, _, _ = motion_graph.exact_pairs(np.asarray(X, np.float32), starts, dmax)
    a, b, _, _, _ = candidates.ann_pairs(X, starts, dmax, nprobe=10**6, per_frame=2)
    got = _keys(a, b, F)
    assert np.isin(got, _keys(k, j, F)).all() and len(got) < len(k)
    rows, cols, d = np.r_[k, j], np.r_[j, k], np.r_[s, s]  # each pair seen from both of its frames
    order = np.lexsort((d, rows))
    rows, cols = rows[order], cols[order]
    start = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    rank = np.arange(len(rows)) - np.repeat(start, np.diff(np.r_[start, len(rows)]))
    best = np.minimum(rows, cols)[rank < 2].astype(np.int64) * F + np.maximum(rows, cols)[rank < 2]
    assert np.isin(best, got).all()


def test_auto_and_default_cap():
    assert candidates.resolve_method("auto", candidates.ANN_FRAMES - 1) == "exact"
    assert candidates.resolve_method("auto", candidates.ANN_FRAMES) == "ann"
    assert candidates.default_cap(10) == 0
    assert candidates.default_cap(candidates.LARGE_FRAMES) == candidates.LARGE_CAP
    with pytest.raises(ValueError, match="candidates"):
        candidates.resolve_method("fast", 10)


def _avatar(*args, env=None, timeout=240):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
    )


def _rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


def test_cli_ann_and_transitions_csv(tmp_path):
    files = sorted((SAMPLE_ARCHIVE / "walk").glob("*.bvh"))[:3]
    db = tmp_path / "ann.avdb"
    r = _avatar("db", "create", db, "--base", *files, "--candidates", "ann", "--max-per-frame", "8")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "t.csv"
    r = _avatar("db", "info", db, "--no-quality", "--transitions", out)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert rows[0] == ["source_frame", "target_frame", "distance", "source_clip", "target_clip"]
    loaded = avdb.load_database(db)
    assert loaded.settings.candidates == "ann" and loaded.settings.max_per_frame == 8
    g = loaded.graph
    assert len(rows) - 1 == len(g.src) > 0
    names = set(loaded.clip_names)
    for row in rows[1:50]:
        i, j = int(row[0]), int(row[1])
        assert row[3] in names and row[4] in names
        assert loaded.clip_names[loaded.clip_of_frame[i]] == row[3]
        assert abs(float(row[2]) - float(g.dist[(g.src == i) & (g.dst == j)][0])) < 1e-6
    r = _avatar("db", "create", tmp_path / "x.avdb", "--base", *files, "--candidates", "fast")
    assert r.returncode != 0 and "Traceback" not in r.stderr
    r = _avatar("db", "info", db, "--no-quality", "--transitions", tmp_path / "no" / "dir" / "t.csv")
    assert r.returncode == 1 and "Traceback" not in r.stderr and "t.csv" in r.stderr


# ---- a real Dask cluster -----------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    pytest.importorskip("distributed")
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path_factory.mktemp("dask")
    commands = [[str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"]]
    for n in range(2):
        commands.append(
            [str(dask), "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"]
            + ["--memory-limit", "2GB", "--name", f"w{n}", "--local-directory", str(logs / f"w{n}")]
        )
    procs = []
    for n, cmd in enumerate(commands):
        with open(logs / f"process{n}.log", "w") as log:
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))
    try:
        from distributed import Client

        deadline = time.monotonic() + 90
        client = None
        while client is None:
            try:
                client = Client(address, timeout=5, set_as_default=False)
            except OSError:
                if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                    raise
                time.sleep(0.2)
        client.wait_for_workers(2, timeout=90)
        assert len(client.scheduler_info()["workers"]) == 2
        client.close()
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_dask_exact_build_is_identical_to_local(cluster):
    X, starts, cc, sigma = archive_arrays(20_000, SAMPLE)[:4]
    local = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="exact")
    remote = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, method="exact", scheduler=cluster)
    assert local.counts == remote.counts
    assert len(local.src) > 10_000
    for a, b in ((local.src, remote.src), (local.dst, remote.dst), (local.dist, remote.dist)):
        assert np.array_equal(a, b)


def test_dask_cli_and_environment_variable(cluster, tmp_path):
    files = sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))[:2]
    a, b = tmp_path / "local.avdb", tmp_path / "dask.avdb"
    r = _avatar("db", "create", a, "--base", *files, "--candidates", "exact")
    assert r.returncode == 0, r.stderr
    r = _avatar("db", "create", b, "--base", *files, env={"DASK_SCHEDULER_ADDRESS": cluster})
    assert r.returncode == 0, r.stderr
    ca, cb = tmp_path / "a.csv", tmp_path / "b.csv"
    assert _avatar("db", "info", a, "--no-quality", "--transitions", ca).returncode == 0
    assert _avatar("db", "info", b, "--no-quality", "--transitions", cb).returncode == 0
    assert _rows(ca) == _rows(cb) and len(_rows(ca)) > 1


def test_dask_unreachable_scheduler_is_one_clear_line(tmp_path):
    pytest.importorskip("distributed")
    files = sorted((SAMPLE_ARCHIVE / "run").glob("*.bvh"))[:1]
    r = _avatar("db", "create", tmp_path / "x.avdb", "--base", *files, "--scheduler", f"tcp://127.0.0.1:{_free_port()}")
    assert r.returncode == 1
    assert "Traceback" not in r.stderr and "scheduler" in r.stderr


def test_features_in_runs_of_clips_are_identical(monkeypatch):
    clips = [m for _, m in large_archive(4000, archive=SAMPLE)]
    rot = np.concatenate([m.rotations for m in clips])
    root = np.concatenate([m.root for m in clips])
    starts = np.concatenate(([0], np.cumsum([m.num_frames for m in clips]))).astype(np.int64)
    w = features.joint_weights(clips[0].names)
    whole = features.frame_features(rot, root, starts, 1 / 30, w, 0.1, 0.5)
    monkeypatch.setattr(features, "CHUNK_FRAMES", 700)
    runs = features.frame_features(rot, root, starts, 1 / 30, w, 0.1, 0.5)
    assert np.array_equal(whole, runs)
