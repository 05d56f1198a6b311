"""Archive daemon: 300 files dropped at once, ingested by a pool of workers against one worker.

Two runs of a real `avatar daemon` process, each on a fresh temporary archive: `--workers 1`,
then the default pool (one sandboxed worker per core, at most 8). 300 files (the sample
clips, cycled, each with distinct content) are written into the archive at once; the clock
runs from the first write until every entry is final in the index and listed in index.html.
Thumbnails stay on: they wait behind ingest (their renderer only runs while no ingest is
queued), so they do not slow the ingest down. Target: pool / one worker <= 0.6.

    .venv/bin/python bench/daemon_pool.py [--files 300]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from daemon_latency import indexed, wait_until  # noqa: E402

from daemon.service import default_workers  # noqa: E402


def run(files, workers: int | None, *options: str) -> float:
    """Seconds a live daemon (with these options) takes from the first write of `files` into
    its archive until every one is final in the index and in index.html."""
    tmp = Path(tempfile.mkdtemp(prefix="avatar-pool-"))
    root = tmp / "archive"
    (root / "many").mkdir(parents=True)
    cmd = [sys.executable, "-m", "avatar", "daemon", str(root), *options]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    with open(tmp / "daemon.log", "w") as log:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    try:
        wait_until(lambda: "watching" in (tmp / "daemon.log").read_text(), 60)
        t0 = time.perf_counter()
        for name, data in files:
            with open(root / name, "wb") as fh:
                fh.write(data)
        t1 = wait_until(lambda: indexed(root, {n for n, _ in files}), 3600, 0.2)
        return t1 - t0
    finally:
        proc.terminate()
        proc.wait(60)
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=300)
    args = ap.parse_args()
    samples = sorted(p for p in (ROOT / "archive").rglob("*.bvh") if ".avatar" not in p.parts)
    files = [
        (f"many/{i:03d}_{p.name}", p.read_bytes() + b"\n" * (i // len(samples) + 1))
        for i, p in enumerate(samples[i % len(samples)] for i in range(args.files))
    ]
    mb = sum(len(d) for _, d in files) / 1e6
    one = run(files, 1)
    print(f"{args.files} files ({mb:.0f} MB), 1 worker: {one:.1f} s; load average {os.getloadavg()[0]:.1f}", flush=True)
    pool = run(files, None)
    print(
        f"{args.files} files, pool of {default_workers()} workers: {pool:.1f} s; pool / one worker = {pool / one:.2f} "
        f"(target <= 0.6); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
