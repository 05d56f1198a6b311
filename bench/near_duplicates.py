"""An archive of near-duplicate takes, for benchmarks and tests: N frames of copies of the sample clips.

Made differently from bench/large_archive.py (no mirroring, no smooth noise, no new heading):
real archives hold many takes of the same motion that differ only a little, and those are
the pairs that are hard for approximate neighbours (their frames crowd into a few IVF lists)
and for float32 distances (they come out slightly below zero). Each copy of a source clip is

  - time-warped: played at one constant speed drawn from 0.85-1.15x (resampled by slerp);
  - offset: every rotation channel of every joint (the BVH's own Euler channels, in the
    joint's own order) moved by a constant drawn from +-2 degrees for the whole copy.

Copies are taken round-robin over the sources until N frames; the last copy is cut to fit.
Seeded: the same (frames, fps, seed) gives the same archive.

    from near_duplicates import near_duplicates
    clips = near_duplicates(100_000)          # [(name, Motion)] at 30 fps
    .venv/bin/python bench/near_duplicates.py 100000 OUT_DIR   # also writes them as BVH files
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from large_archive import sources  # noqa: E402

import engine  # noqa: E402
from engine import quat  # noqa: E402

#: the speeds a copy is played at, and the largest constant offset of a channel (degrees)
SPEEDS = (0.85, 1.15)
OFFSET_DEGREES = 2.0


def near_copy(m, rng, fps: float, speed: float | None = None, offset_degrees: float = OFFSET_DEGREES):
    """One copy of clip m at fps: played at `speed` (drawn from SPEEDS if None), every rotation
    channel moved by a constant offset drawn from +-offset_degrees."""
    speed = float(rng.uniform(*SPEEDS)) if speed is None else float(speed)
    duration = (m.num_frames - 1) * m.frame_time
    n = max(2, int(duration * fps / speed) + 1)
    t = np.minimum(np.arange(n) / fps * speed / m.frame_time, m.num_frames - 1)
    i0 = np.minimum(np.floor(t).astype(int), m.num_frames - 2)
    a = t - i0
    rot = quat.slerp(m.rotations[i0], m.rotations[i0 + 1], np.broadcast_to(a[:, None], (n, m.num_joints)))
    root = m.root[i0] * (1 - a[:, None]) + m.root[i0 + 1] * a[:, None]
    offsets = np.deg2rad(rng.uniform(-offset_degrees, offset_degrees, (m.num_joints, 3)))
    for j, order in enumerate(m.rotation_orders):
        order = order or "ZXY"
        rot[:, j] = quat.from_euler(quat.to_euler(rot[:, j], order) + offsets[j], order)
    return m.replace(rotations=rot, root=root, translations=None, frame_time=1.0 / fps)


def near_duplicates(frames: int, fps: float = 30.0, seed: int = 0, archive: str | None = None) -> list:
    """[(name, Motion)], `frames` frames in all at fps (see the module docstring)."""
    src = sources(archive) if archive else sources()
    if not src:
        raise FileNotFoundError("no BVH clips in the archive")
    rng = np.random.default_rng(seed)
    out, n, copy = [], 0, 0
    while n < frames:
        name, m = src[copy % len(src)]
        v = near_copy(m, rng, fps)
        v = v.slice(0, min(v.num_frames, frames - n))
        if v.num_frames >= 2:
            out.append((f"{name}~{copy}", v))
            n += v.num_frames
        elif frames - n < 2:
            break
        copy += 1
    return out


def main() -> None:
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    clips = near_duplicates(frames)
    print(f"{sum(m.num_frames for _, m in clips)} frames in {len(clips)} clips")
    if len(sys.argv) > 2:
        out = Path(sys.argv[2])
        out.mkdir(parents=True, exist_ok=True)
        for name, m in clips:
            engine.save_bvh(m, out / f"{name}.bvh")
        print(f"written to {out}")


if __name__ == "__main__":
    main()
