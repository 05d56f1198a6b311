"""1,000,000 frames with ANN candidates: build time, peak memory, open time, a synthesis.

The archive: bench/large_archive.py (sample clips time-warped, mirrored, perturbed), or with
--generator near bench/near_duplicates.py (copies with constant time warps of 0.85-1.15x and
constant channel offsets up to 2 degrees: the case where IVF lists come out uneven), on the
CMU 31-joint skeleton at 30 fps. Build = contacts + features + sigma + ANN candidates
(engine.graph.candidates, method "ann") + the default per-frame cap + SCC, then the
Database saved as .avdb. Generating the archive (reading the samples, slerping copies) is
timed apart. Then, in a fresh process: open the file (engine.graph.avdb.load_database)
and synthesize a 10,000-frame walk from it. Peak memory: ru_maxrss of each process.
Targets: build <= 15 min, peak <= 8 GB, open <= 3 s.

    .venv/bin/python bench/million.py [--frames 1000000] [--out /tmp/million.avdb] [--generator near]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from large_archive import large_archive  # noqa: E402
from near_duplicates import near_duplicates  # noqa: E402

from engine.graph import avdb, candidates, contacts, database, distances, features  # noqa: E402


def peak_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0**2


def load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def build(frames: int, out: str, generator: str = "large") -> None:
    t0 = time.perf_counter()
    clips = near_duplicates(frames) if generator == "near" else large_archive(frames)
    m0 = clips[0][1]
    rot = np.concatenate([m.rotations for _, m in clips])
    root = np.concatenate([m.root for _, m in clips])
    starts = np.concatenate(([0], np.cumsum([m.num_frames for _, m in clips]))).astype(np.int64)
    names = tuple(n for n, _ in clips)
    lengths = [m.num_frames for _, m in clips]
    t1 = time.perf_counter()
    print(f"archive: {len(rot)} frames, {len(clips)} clips, generated in {t1 - t0:.1f} s; load {load()}", flush=True)
    s = database.Settings(fps=30.0, candidates="ann")
    feet = contacts.foot_joints(m0.names)
    leg = contacts.leg_length(m0.names, m0.parents, m0.offsets)
    cont = np.zeros((len(rot), 2), bool)
    for (_, m), a in zip(clips, starts[:-1], strict=True):
        c = contacts.foot_contacts(m.positions(), feet, m.frame_time, leg, s.contact_height, s.contact_speed)
        cont[a : a + m.num_frames, : c.shape[1]] = c
    del clips
    w = features.joint_weights(m0.names)
    X = features.frame_features(rot, root, starts, 1 / s.fps, w, s.nu, s.root_weight)
    sigma = s.sigma_factor * distances.mean_distance(X, starts)
    t2 = time.perf_counter()
    print(f"contacts + features (d = {X.shape[1]}): {t2 - t1:.1f} s; load {load()}", flush=True)
    F = len(rot)
    cand = candidates.build_candidates(
        X,
        starts,
        contacts.contact_state(cont),
        sigma,
        s.threshold,
        s.min_jump_frames,
        method="ann",
        cap=candidates.default_cap(F),
    )
    t3 = time.perf_counter()
    print(
        f"ANN candidates: {t3 - t2:.1f} s; {cand.counts}; the build's own recall: {cand.ann}; load {load()}", flush=True
    )
    s = database.Settings(fps=30.0, candidates="ann", sigma=float(sigma), max_per_frame=candidates.default_cap(F))
    db = database.Database(
        s, m0.names, m0.parents, m0.offsets, m0.end_parents, m0.end_offsets, m0.rotation_orders, names,
        np.array([[0, n] for n in lengths], np.int64), starts, rot, root, cont, w,
        cand.src, cand.dst, cand.dist, cand.counts,
    )  # fmt: skip
    g = db.graph
    t4 = time.perf_counter()
    print(f"cap {s.max_per_frame} + SCC: {t4 - t3:.1f} s; {len(g.src)} transitions, {int(g.alive.sum())} in the SCC")
    avdb.save_database(db, out)
    t5 = time.perf_counter()
    size = os.path.getsize(out) / 1e9
    print(f"saved {out} ({size:.2f} GB) in {t5 - t4:.1f} s")
    print(
        f"BUILD (contacts, features, candidates, cap, SCC, save): {t5 - t1:.1f} s = {(t5 - t1) / 60:.1f} min "
        f"(target <= 15 min); with generating the archive {t5 - t0:.1f} s; peak memory {peak_gb():.2f} GB "
        f"(target <= 8); load {load()}",
        flush=True,
    )


def open_and_walk(path: str, walk: int) -> None:
    from engine.synthesis import walk as synthesis

    t0 = time.perf_counter()
    db = avdb.load_database(path)
    t1 = time.perf_counter()
    print(f"OPEN {path}: {t1 - t0:.2f} s (target <= 3); {db.num_frames} frames; peak {peak_gb():.2f} GB", flush=True)
    _ = db.graph
    t2 = time.perf_counter()
    motion = synthesis.synthesize(db, walk, seed=0)
    t3 = time.perf_counter()
    assert motion.num_frames == walk and np.isfinite(motion.rotations).all()
    print(
        f"graph (cap + SCC + successor lists) {t2 - t1:.1f} s; SYNTHESIS of {walk} frames {t3 - t2:.2f} s; "
        f"peak memory {peak_gb():.2f} GB; load {load()}"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--out", default="/tmp/million.avdb")
    ap.add_argument("--walk", type=int, default=10_000)
    ap.add_argument("--open-only", action="store_true")
    ap.add_argument("--generator", choices=("large", "near"), default="large")
    args = ap.parse_args()
    if not args.open_only:
        build(args.frames, args.out, args.generator)
        # a fresh process: the open time must not profit from this one's page cache of arrays
        subprocess.run(
            [sys.executable, __file__, "--open-only", "--out", args.out, "--walk", str(args.walk)], check=True
        )
        return
    open_and_walk(args.out, args.walk)


if __name__ == "__main__":
    main()
