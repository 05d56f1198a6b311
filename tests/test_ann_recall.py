"""ANN builds measure their own recall (issue 24, item 4): a sample of rows run as exact blocks,
the lists probed raised until the estimate reaches the target, else an exact build, said so;
each block's memory bounded whatever the lists; the estimate in `db create`, `db info` and the
.avdb (files from before it still open).

The data here is made unlike the benchmarks' generators: many copies of the sample walks'
feature rows, each moved by its own small constant offset (near-duplicate takes)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import engine
from engine.graph import avdb, candidates, contacts, database, motion_graph, pruning
from tests.conftest import SAMPLE_ARCHIVE

ROOT = Path(__file__).resolve().parents[1]
WALKS = ["walk/walk_02_01.bvh", "walk/walk_05_01.bvh", "walk/walk_07_01.bvh"]


@pytest.fixture(scope="module")
def copies():
    """14 copies of three walks' rows (points features), each moved by a constant offset of
    ~0.3 of the typical distance between neighbouring frames."""
    db = database.create_database([(w, engine.load_bvh(SAMPLE_ARCHIVE / w)) for w in WALKS])
    base, starts0 = db.features.astype(np.float64), db.starts
    step = float(np.sqrt(np.median(((base[1:] - base[:-1]) ** 2).sum(1))))
    rng = np.random.default_rng(7)
    n = 14
    X = np.concatenate([base + rng.normal(0, 0.3 * step / np.sqrt(base.shape[1]), base.shape[1]) for _ in range(n)])
    starts = np.concatenate([starts0[:-1] + c * len(base) for c in range(n)] + [[n * len(base)]]).astype(np.int64)
    cc = np.tile(contacts.contact_state(db.contacts), n)
    return X.astype(np.float32), starts, cc, db.settings


def _build(data, cap=8, **kw):
    X, starts, cc, s = data
    c = candidates.build_candidates(X, starts, cc, s.sigma, s.threshold, s.min_jump_frames, cap=cap, **kw)
    return c, pruning.finalize_graph(len(X), starts, c, s.sigma, cap, "scc")


def _recall_pairs(ref_src, ref_dst, src, dst, F: int) -> float:
    """Share of the transitions ref that (src, dst) has, a match within one frame counting."""
    key = np.unique(src.astype(np.int64) * F + dst)
    hit = np.zeros(len(ref_src), bool)
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            q = (ref_src.astype(np.int64) + a) * F + ref_dst + b
            p = np.clip(np.searchsorted(key, q), 0, len(key) - 1)
            hit |= key[p] == q
    return float(hit.mean())


def _recall(ref: pruning.Graph, got: pruning.Graph, F: int) -> float:
    return _recall_pairs(ref.src, ref.dst, got.src, got.dst, F)


def test_ann_raises_the_lists_it_probes_until_its_own_recall_estimate_is_met(copies):
    X, starts, cc, s = copies
    F = len(X)
    ce, exact = _build(copies, method="exact")
    # one list each, no raising: the pairs as found, and what the build measured of itself
    dmax = -s.sigma * np.log(s.threshold)
    k, j, d, counts, info = candidates.ann_pairs(
        X, starts, dmax, 1, cap=8, min_jump=s.min_jump_frames, max_nprobe=1, contact_codes=cc
    )
    low = motion_graph.pair_transitions(k, j, d, counts, starts, cc, s.min_jump_frames)
    g1 = pruning.finalize_graph(F, starts, low, s.sigma, 8, "scc")
    assert info["nprobe"] == 1 and info["recall"] < candidates.RECALL_TARGET
    assert _recall(exact, g1, F) < candidates.RECALL_TARGET  # it was right to say so
    # what it estimates: the share of each frame's capped candidates found (the SCC then loses more)
    e = pruning.cap_per_frame(ce.src, ce.dst, ce.dist, 8)
    a = pruning.cap_per_frame(low.src, low.dst, low.dist, 8)
    assert abs(info["recall"] - _recall_pairs(e[0], e[1], a[0], a[1], F)) < 0.04
    ann, g = _build(copies, method="ann", nprobe=1)
    info = ann.ann
    assert info["nprobe"] > 1 and info["rows"] >= 300 and not info["exact_instead"]
    assert info["recall"] >= candidates.RECALL_TARGET
    measured = _recall(exact, g, F)
    assert measured >= 0.93 and abs(info["recall"] - measured) < 0.04


def test_short_of_the_target_it_builds_exact_and_says_so(copies):
    exact, _ = _build(copies, method="exact")
    fallback, _ = _build(copies, method="ann", nprobe=1, max_nprobe=1)
    assert fallback.ann["recall"] < candidates.RECALL_TARGET and fallback.ann["exact_instead"]
    assert np.array_equal(fallback.src, exact.src) and np.array_equal(fallback.dst, exact.dst)
    assert fallback.counts == exact.counts


def test_a_list_with_many_frames_is_scanned_in_bounded_blocks(copies, monkeypatch):
    rows = np.arange(50_000)
    parts = candidates._row_chunks(rows, 400_000)
    assert np.array_equal(np.concatenate(parts), rows)
    assert max(len(p) for p in parts) * 3 * 400_000 * 20 <= max(candidates.BLOCK_BYTES, 16 * 3 * 400_000 * 20)
    whole, _ = _build(copies, method="ann", nprobe=4, max_nprobe=4)
    monkeypatch.setattr(candidates, "BLOCK_BYTES", 1 << 16)  # every list in parts of 16 rows
    parted, _ = _build(copies, method="ann", nprobe=4, max_nprobe=4)
    assert np.array_equal(whole.src, parted.src) and np.array_equal(whole.dst, parted.dst)
    assert whole.counts == parted.counts


def _avatar(*args):
    return subprocess.run(
        [sys.executable, "-m", "avatar", *map(str, args)], capture_output=True, text=True, timeout=240, cwd=ROOT
    )


def _without_the_estimate(src: Path, out: Path) -> None:
    """The file as avatar wrote it before ANN builds measured their recall."""
    with zipfile.ZipFile(src) as z:
        members = {n[: -len(".npy")]: np.load(io.BytesIO(z.read(n)), allow_pickle=False) for n in z.namelist()}
    meta = json.loads(members.pop("meta").tobytes())
    for k in ("ann_recall", "ann_nprobe"):
        del meta["settings"][k]
    meta["checksum"] = avdb._meta_digest(meta)
    members["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    with open(out, "wb") as fh:
        np.savez(fh, **members)


def test_db_create_and_db_info_report_the_estimate_and_old_files_open(tmp_path):
    files = [SAMPLE_ARCHIVE / w for w in WALKS]
    db = tmp_path / "ann.avdb"
    r = _avatar("db", "create", db, "--base", *files, "--candidates", "ann", "-q")
    assert r.returncode == 0, r.stderr
    assert "candidates: ann, recall estimate" in r.stdout
    s = avdb.load_database(db).settings
    assert s.candidates == "ann" and 0.95 <= s.ann_recall <= 1.0 and s.ann_nprobe >= 1
    r = _avatar("db", "info", db, "--no-quality")
    assert r.returncode == 0 and f"recall estimate {s.ann_recall:.3f}" in r.stdout
    r = _avatar("db", "info", db, "--no-quality", "--json")
    d = json.loads(r.stdout)["candidates"]
    assert d["method"] == "ann" and d["recall_estimate"] == s.ann_recall and not d["exact_instead"]
    old = tmp_path / "old.avdb"
    _without_the_estimate(db, old)
    before = avdb.load_database(old)
    assert before.settings.ann_recall == -1.0 and before.settings.candidates == "ann"
    r = _avatar("db", "info", old, "--no-quality")
    assert r.returncode == 0, r.stderr
    assert "candidates: ann" in r.stdout and "recall estimate" not in r.stdout
    exact = tmp_path / "exact.avdb"
    r = _avatar("db", "create", exact, "--base", *files, "--candidates", "exact", "-q")
    assert r.returncode == 0 and "candidates:" not in r.stdout
    assert "candidates: exact (every pair of frames)" in _avatar("db", "info", exact, "--no-quality").stdout
    assert os.path.getsize(old) > 0
