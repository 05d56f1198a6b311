"""`avatar db create` of the whole sample archive at 120 fps, end to end, against a bare float32
GEMM of F x 256 in the same run (issue 24, item 6: at most 2.5x).

The command is run as a user runs it (`avatar db create OUT --base archive/*/*.bvh --fps 120`,
in this process, through avatar.cli.main): reading, preparing the clips, features, the exact
transitions, pruning, coverage, the summary and the save. Baseline: (F x 256) @ (256 x F) of
random float32 rows, in row blocks of 1024 into one reused buffer (no F x F matrix), BLAS on
every core. Both run twice, alternated, and the fastest of each is compared; the stage profile
is one more run's progress marks. The load average is printed (the machine is shared).

    .venv/bin/python bench/db_create.py [--fps 120]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from avatar.cli import main as avatar  # noqa: E402


def gemm(F: int, d: int = 256) -> float:
    rng = np.random.default_rng(0)
    A = rng.standard_normal((F, d), dtype=np.float32)
    out = np.empty((1024, F), np.float32)
    np.matmul(A[:1024], A.T, out=out)  # warm the buffer
    t0 = time.perf_counter()
    for r in range(0, F, 1024):
        n = min(1024, F - r)
        np.matmul(A[r : r + n], A.T, out=out[:n])
    return time.perf_counter() - t0


def create(files, out: Path, fps: float) -> tuple[float, str]:
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = avatar(["db", "create", str(out), "--base", *map(str, files), "--fps", f"{fps:g}", "-q"])
    t = time.perf_counter() - t0
    assert rc == 0, buf.getvalue()
    return t, buf.getvalue()


def load() -> str:
    with open("/proc/loadavg") as fh:
        return fh.read().split()[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fps", type=float, default=120.0)
    ap.add_argument("--runs", type=int, default=2)
    args = ap.parse_args()
    files = sorted(p for p in (ROOT / "archive").rglob("*.bvh") if ".avatar" not in p.parts)
    from engine.graph import avdb

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sample.avdb"
        create(files, out, args.fps)  # warm: imports, page cache
        F = avdb.load_database(out).num_frames
        gemm(F)
        builds, gemms, loads = [], [], []
        for _ in range(args.runs):
            loads.append(load())
            t, summary = create(files, out, args.fps)
            builds.append(t)
            gemms.append(gemm(F))
        db = avdb.load_database(out)
    print(
        f"db create of the sample archive: {len(files)} files, {F} frames at {args.fps:g} fps, features d = "
        f"{db.features.shape[1]}; cores {os.cpu_count()}; load average {', '.join(loads)} -> {load()}"
    )
    print(summary.rstrip())
    b, g = min(builds), min(gemms)
    print(f"db create end to end: {b:.2f} s (runs: {', '.join(f'{x:.2f}' for x in builds)})")
    print(
        f"bare float32 GEMM ({F} x 256) @ (256 x {F}): {g:.2f} s ({2.0 * F * F * 256 / g / 1e9:.1f} GFLOP/s; "
        f"runs: {', '.join(f'{x:.2f}' for x in gemms)})"
    )
    print(f"ratio db create / GEMM = {b / g:.2f} (target <= 2.5)")


if __name__ == "__main__":
    main()
