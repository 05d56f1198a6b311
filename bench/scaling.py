"""Big archives: ANN against exact candidates, and an exact build on Dask against the local one.

Data: bench/large_archive.py (the sample clips time-warped, mirrored and perturbed), 31-joint
CMU skeleton at 30 fps. Build = candidates (distances, threshold, local maxima, nearby,
contacts) + per-frame cap + SCC, on the same feature matrix, in the same process, after one
warm-up build of each kind on the first 5,000 frames (imports, first touches of memory):
  1. exact (blocked GEMMs, every pair) and ANN (engine.graph.candidates), at --frames (100,000),
     --repeat (2) runs of each, alternated, the fastest of each compared (on this VM the first
     touch of fresh memory costs ~10 s a GB and freed memory is soon handed back, so one run
     alone says as much about the machine as about the build); the recall is the share of the
     exact build's final transitions that the ANN build has, a match within one frame (source
     and target) counting;
  2. exact on a Dask LocalCluster of 2 worker processes x 1 thread (the same 2 cores) against
     the local threaded exact build, at --dask-frames (20,000); the results must be identical.
Peak memory: ru_maxrss of this process.

    .venv/bin/python bench/scaling.py [--frames 100000] [--dask-frames 20000] [--cap 8] [--repeat 2]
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

from large_archive import archive_arrays  # noqa: E402

from engine.graph import candidates, pruning  # noqa: E402


def build(X, starts, cc, sigma, cap, **kw):
    t0 = time.perf_counter()
    c = candidates.build_candidates(X, starts, cc, sigma, 0.3, 6, **kw)
    g = pruning.finalize_graph(len(X), starts, c, sigma, cap, "scc")
    return time.perf_counter() - t0, c, g


def recall(ref, got, F) -> float:
    key = np.unique(got.src.astype(np.int64) * F + got.dst)
    hit = np.zeros(len(ref.src), bool)
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            q = (ref.src.astype(np.int64) + a) * F + ref.dst + b
            p = np.clip(np.searchsorted(key, q), 0, max(len(key) - 1, 0))
            hit |= key[p] == q if len(key) else False
    return float(hit.mean()) if len(hit) else 1.0


def load() -> str:
    with open("/proc/loadavg") as fh:
        return fh.read().split()[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--dask-frames", type=int, default=20_000)
    ap.add_argument("--cap", type=int, default=candidates.LARGE_CAP)
    ap.add_argument("--nprobe", type=int, default=candidates.NPROBE)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each kind; the fastest of each is compared")
    ap.add_argument("--skip-ann", action="store_true")
    ap.add_argument("--skip-dask", action="store_true")
    args = ap.parse_args()
    if not args.skip_ann:
        X, starts, cc, sigma, n = archive_arrays(args.frames)
        F = len(X)
        print(f"{F} frames, {n} clips, d = {X.shape[1]}; load average {load()}", flush=True)
        w = int(starts[np.searchsorted(starts, 5000)])  # warm both code paths (imports, first touches) on whole clips
        for method in ("ann", "exact"):
            build(X[:w], starts[starts <= w], cc[:w], sigma, args.cap, method=method)
        runs: dict[str, list] = {"ann": [], "exact": []}
        for _ in range(args.repeat):  # alternated, so neither kind has the machine's fresh memory to itself
            runs["ann"].append(build(X, starts, cc, sigma, args.cap, method="ann", nprobe=args.nprobe))
            runs["exact"].append(build(X, starts, cc, sigma, args.cap, method="exact"))
        for kind, rs in runs.items():
            print(f"{kind:5s} " + ", ".join(f"{r[0]:.2f} s" for r in rs), flush=True)
        ta, ca, ga = min(runs["ann"], key=lambda r: r[0])
        te, ce, ge = min(runs["exact"], key=lambda r: r[0])
        del runs
        print(
            f"ann   {ta:7.2f} s  final {len(ga.src)} transitions, {int(ga.alive.sum())} frames in the SCC", flush=True
        )
        print(
            f"exact {te:7.2f} s  final {len(ge.src)} transitions, {int(ge.alive.sum())} frames in the SCC", flush=True
        )
        cap_e = pruning.cap_per_frame(ce.src, ce.dst, ce.dist, args.cap)
        cap_a = pruning.cap_per_frame(ca.src, ca.dst, ca.dist, args.cap)
        cand_recall = recall(pruning.Candidates(*cap_e, {}), pruning.Candidates(*cap_a, {}), F)
        print(
            f"cap {args.cap}, nprobe {args.nprobe}: ANN / exact wall time {ta / te:.3f} (target <= 0.35); "
            f"final transitions kept {recall(ge, ga, F):.4f} (target >= 0.95); "
            f"capped candidates kept {cand_recall:.4f}; "
            f"load average {load()}; peak memory {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB",
            flush=True,
        )
        del X, ca, ga, ce, ge
    if not args.skip_dask:
        from distributed import LocalCluster

        X, starts, cc, sigma, n = archive_arrays(args.dask_frames)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
            tl, cl, _ = build(X, starts, cc, sigma, 0, method="exact")
            td, cd, _ = build(X, starts, cc, sigma, 0, method="exact", scheduler=lc.scheduler_address)
        same = all(np.array_equal(a, b) for a, b in ((cl.src, cd.src), (cl.dst, cd.dst), (cl.dist, cd.dist)))
        print(
            f"dask: {len(X)} frames exact, local {tl:.2f} s, 2 workers x 1 thread {td:.2f} s: overhead {td / tl:.2f}x; "
            f"identical: {same}; load average {load()}",
            flush=True,
        )
        assert same


if __name__ == "__main__":
    main()
