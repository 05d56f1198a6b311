"""The planner's decision (engine.control.actions.plan: from a frame to the nearest run of a
label) at 100,000 frames, against the same decisions on the 5,000-frame sample database and
against a Dijkstra over the whole graph (scipy.sparse.csgraph) in the same process.

The sample database: every clip of the archive at the default settings, with bridges. The
100,000-frame database tiles it (19 copies) and sends a tenth of each copy's transitions into
the next copy, so the graph is one component and a search could wander the whole of it;
its labels are the copies' labels.

    .venv/bin/python bench/actions.py [--decisions 200]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine.control import actions  # noqa: E402
from engine.graph import database  # noqa: E402
from engine.synthesis import bridges  # noqa: E402


def sample_db():
    files = sorted((ROOT / "archive").glob("*/*.bvh"))
    clips = [(str(p.relative_to(ROOT / "archive")), engine.load_bvh(p)) for p in files]
    return bridges.connect(database.create_database(clips))


def tiled(db, frames: int, seed: int = 0):
    n = -(-frames // db.num_frames)
    F = db.num_frames
    rng = np.random.default_rng(seed)
    src, dst, dist = [], [], []
    for k in range(n):
        d = db.cand_dst.astype(np.int64) + k * F
        move = rng.random(len(d)) < 0.1
        d[move] = (d[move] + F) % (n * F)
        src.append(db.cand_src.astype(np.int64) + k * F)
        dst.append(d)
        dist.append(db.cand_dist)
    s, d, w = np.concatenate(src), np.concatenate(dst), np.concatenate(dist)
    order = np.lexsort((w, s))
    starts = np.concatenate([db.starts[:-1] + k * F for k in range(n)] + [[n * F]])
    big = dataclasses.replace(
        db,
        clip_names=tuple(f"{c}@{k}" for k in range(n) for c in db.clip_names),
        clip_ranges=np.tile(db.clip_ranges, (n, 1)),
        clip_frame_times=np.tile(db.clip_frame_times, n),
        starts=starts.astype(np.int64),
        rotations=np.tile(db.rotations, (n, 1, 1)),
        root=np.tile(db.root, (n, 1)),
        contacts=np.tile(db.contacts, (n, 1)),
        labels=np.tile(db.labels, (n, 1)),
        cand_src=s[order].astype(np.int32),
        cand_dst=d[order].astype(np.int32),
        cand_dist=w[order].astype(np.float32),
        bridge_src=np.concatenate([db.bridge_src + k * F for k in range(n)]).astype(np.int32),
        bridge_dst=np.concatenate([db.bridge_dst + k * F for k in range(n)]).astype(np.int32),
        bridge_dist=np.tile(db.bridge_dist, n),
    )
    return big


def decisions(db, count: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    walk = np.flatnonzero(db.label_mask("walk") & db.graph.alive)
    others = [n for n in db.label_names if n != "walk"]
    return [(int(rng.choice(walk)), others[i % len(others)]) for i in range(count)]


def time_plans(db, asks) -> tuple[np.ndarray, int, np.ndarray, float]:
    t = time.perf_counter()
    for label in {label for _, label in asks}:  # the per-database index and each label's field, built once
        try:
            actions.plan(db, asks[0][0], label)
        except actions.Unreachable:
            pass
    index_s = time.perf_counter() - t
    ms, missed, secs = [], 0, []
    for f, label in asks:
        t = time.perf_counter()
        try:
            secs.append(actions.plan(db, f, label).seconds)
        except actions.Unreachable:
            missed += 1
        ms.append(1000 * (time.perf_counter() - t))
    return np.asarray(ms), missed, np.asarray(secs), index_s


def full_dijkstra_ms(db, asks, count: int = 5) -> float:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    g = db.graph
    rows = np.repeat(np.arange(db.num_frames), np.diff(g.indptr))
    G = csr_matrix((np.full(len(rows), db.frame_time), (rows, g.targets)), shape=(db.num_frames,) * 2)
    t = time.perf_counter()
    for f, _ in asks[:count]:
        dijkstra(G, indices=f)
    return 1000 * (time.perf_counter() - t) / count


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--decisions", type=int, default=200)
    ap.add_argument("--frames", type=int, default=100_000)
    a = ap.parse_args()
    small = sample_db()
    big = tiled(small, a.frames)
    _ = big.graph
    print(
        f"sample: {small.num_frames} frames, {len(small.graph.src)} transitions; tiled: {big.num_frames} frames, "
        f"{len(big.graph.src)} transitions, {int(big.graph.alive.sum())} in the graph"
    )
    for name, db in (("sample", small), ("tiled", big)):
        ms, missed, secs, index_s = time_plans(db, decisions(db, a.decisions))
        print(
            f"{name:>7}: decision median {np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f}, max {ms.max():.2f}; "
            f"unreachable {missed}/{len(ms)}; time to the label median {np.median(secs):.2f} s; "
            f"the index and {len({x for _, x in decisions(db, a.decisions)})} labels' fields once: {index_s:.2f} s"
        )
        if name == "sample":
            base = np.median(ms)
        else:
            print(
                f"  tiled / sample median: {np.median(ms) / base:.2f}x (horizon {actions.HORIZON:g} s, "
                f"at most {actions.MAX_EXPANSIONS} expansions)"
            )
            print(f"  a Dijkstra over the whole tiled graph (scipy): {full_dijkstra_ms(db, decisions(db, 5)):.1f} ms")


if __name__ == "__main__":
    main()
