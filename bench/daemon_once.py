"""Archive daemon: `avatar daemon --once` against the live daemon, on 3,000 small files.

3,000 clips of 60 frames each (windows of the sample clips, each with its own content). Two
runs in this process, each on a fresh temporary archive, with thumbnails off (the live daemon
renders them in idle time after the ingests, --once before it exits; the ingests are what is
compared):

- live: a running `avatar daemon`; the files are written into its archive at once, and the
  clock runs from the first write until every entry is final in the index and in index.html;
- once: the files are written first, then the clock runs over `avatar daemon --once`, the
  whole process (interpreter start and all).

Target: once / live <= 1.2 (before: --once took each file in turn, waiting its 0.3 s quiet
period first: 2.7 files a second against the live daemon's 27).

    .venv/bin/python bench/daemon_once.py [--files 3000]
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

import daemon_pool  # noqa: E402
from daemon_latency import indexed  # noqa: E402

import engine  # noqa: E402
from daemon.service import default_workers  # noqa: E402
from engine.bvh.writer import format_bvh  # noqa: E402


def small_files(n: int, frames: int = 60) -> list[tuple[str, bytes]]:
    """n BVH files of `frames` frames: windows of the bundled sample's clips (those its
    SHA256SUMS lists), each moved by its own small root offset so that no two are the same."""
    listed = (ROOT / "archive" / "SHA256SUMS").read_text().split()[1::2]
    clips = [engine.load_bvh(ROOT / "archive" / rel) for rel in listed]
    out = []
    for i in range(n):
        m = clips[i % len(clips)]
        a = (i // len(clips)) * 7 % (m.num_frames - frames)
        w = m.slice(a, a + frames)
        w = w.replace(root=w.root + [1e-3 * i, 0.0, 0.0])
        out.append((f"many/{i:04d}.bvh", format_bvh(w).encode()))
    return out


def write(root: Path, files) -> None:
    for name, data in files:
        with open(root / name, "wb") as fh:
            fh.write(data)


def live(files) -> float:
    return daemon_pool.run(files, None, "--no-thumbnails")


def once(files) -> float:
    tmp = Path(tempfile.mkdtemp(prefix="avatar-once-"))
    root = tmp / "archive"
    (root / "many").mkdir(parents=True)
    write(root, files)
    try:
        t0 = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-m", "avatar", "daemon", str(root), "--once", "--no-thumbnails"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=7200,
        )
        took = time.perf_counter() - t0
        if r.returncode != 0 or not indexed(root, {n for n, _ in files}):
            raise SystemExit(f"--once failed: {r.stderr[-2000:]}")
        return took
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=3000)
    args = ap.parse_args()
    files = small_files(args.files)
    mb = sum(len(d) for _, d in files) / 1e6
    t_live = live(files)
    print(
        f"{args.files} files of 60 frames ({mb:.0f} MB), live daemon ({default_workers()} workers): {t_live:.1f} s, "
        f"{args.files / t_live:.1f} files/s; load average {os.getloadavg()[0]:.1f}",
        flush=True,
    )
    t_once = once(files)
    print(
        f"{args.files} files, --once: {t_once:.1f} s, {args.files / t_once:.1f} files/s; once / live = "
        f"{t_once / t_live:.2f} (target <= 1.2); load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
