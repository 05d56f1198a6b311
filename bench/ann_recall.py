"""ANN against exact on near-duplicate takes (issue 24, item 4), and the ANN build's own recall
estimate against the recall measured.

Data: bench/near_duplicates.py (the sample clips copied with constant time warps of 0.85-1.15x
and constant per-channel offsets of up to 2 degrees: made differently from
bench/large_archive.py), converted as `avatar db create` converts them (the 71-joint maximal
skeleton, the default points metric, 30 fps). The database is created once (its features,
clip starts and foot contacts are then fixed); then the candidates + the per-frame cap (8) +
SCC are built from those arrays exact and ANN, alternated, --repeat runs of each, the fastest
of each compared, in the same process after a warm-up of each kind on the first 5,000 frames.

- recall measured: the share of the exact build's final transitions the ANN build has, a
  match within one frame (source and target) counting;
- recall estimated: what the ANN build measured of itself (engine.graph.candidates.ann_pairs:
  a seeded sample of rows computed as exact blocks), and the lists it ended up probing.

    .venv/bin/python bench/ann_recall.py [--frames 100000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from near_duplicates import near_duplicates  # noqa: E402
from scaling import load, recall  # noqa: E402

from engine.graph import candidates, contacts, database, pruning  # noqa: E402


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def build(X, starts, cc, s, cap, **kw):
    t0 = time.perf_counter()
    c = candidates.build_candidates(
        X, starts, cc, s.sigma, s.threshold, s.min_jump_frames, cap=cap, window=kw.pop("window", 0), **kw
    )
    g = pruning.finalize_graph(len(X), starts, c, s.sigma, cap, "scc")
    return time.perf_counter() - t0, c, g


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--cap", type=int, default=candidates.LARGE_CAP)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    t0 = time.perf_counter()
    clips = near_duplicates(args.frames)
    t1 = time.perf_counter()
    db = database.create_database(clips, database.Settings(max_per_frame=args.cap), method="ann")
    t2 = time.perf_counter()
    X, starts, s = db.features, db.starts, db.settings
    cc = contacts.contact_state(db.contacts)
    F = len(X)
    win = s.window_frames
    print(
        f"{F} frames, {len(clips)} clips (near-duplicate copies), d = {X.shape[1]}; generated in {t1 - t0:.1f} s, "
        f"db create --candidates ann in {t2 - t1:.1f} s ({database.describe_candidates(s)['words']}); "
        f"load average {load()}",
        flush=True,
    )
    w = int(starts[np.searchsorted(starts, 5000)])
    for method in ("ann", "exact"):
        build(X[:w], starts[starts <= w], cc[:w], s, args.cap, method=method, window=win)
    runs: dict[str, list] = {"ann": [], "exact": []}
    for _ in range(args.repeat):
        runs["ann"].append(build(X, starts, cc, s, args.cap, method="ann", window=win))
        runs["exact"].append(build(X, starts, cc, s, args.cap, method="exact", window=win))
    for kind, rs in runs.items():
        print(f"{kind:5s} " + ", ".join(f"{r[0]:.2f} s" for r in rs), flush=True)
    ta, ca, ga = min(runs["ann"], key=lambda r: r[0])
    te, ce, ge = min(runs["exact"], key=lambda r: r[0])
    info = ca.ann
    measured = recall(ge, ga, F)
    print(f"ann   {ta:7.2f} s  final {len(ga.src)} transitions, {int(ga.alive.sum())} frames in the SCC", flush=True)
    print(f"exact {te:7.2f} s  final {len(ge.src)} transitions, {int(ge.alive.sum())} frames in the SCC", flush=True)
    print(
        f"cap {args.cap}: ANN / exact wall time {ta / te:.3f} (target <= 0.35); final transitions kept {measured:.4f} "
        f"(target >= 0.95); the build's own estimate {info['recall']:.4f} on {info['rows']} rows "
        f"({'built exact instead' if info['exact_instead'] else 'ann'}; {info['nprobe']} of {info['lists']} lists "
        f"probed); load average {load()}; peak memory {peak_mb():.0f} MB",
        flush=True,
    )


if __name__ == "__main__":
    main()
