"""A large motion archive for benchmarks and tests: N frames built from the sample clips.

The sources are the original BVH clips of archive/ (CMU, one 31-joint skeleton). Each copy of
a source is
  - time-warped: played at a speed drawn from 0.8-1.2x, with a slow sinusoidal wobble of
    +-8% on top, so its frames fall at other phases of the motion;
  - mirrored (every other copy, by engine.retarget.mirror: left and right exchanged exactly);
  - perturbed: every joint rotated by a smooth random rotation of a few degrees (low-pass
    noise), the root turned to a random heading and shifted on the ground.
Copies are taken round-robin over the sources until N frames; the last copy is cut to fit.
Everything is seeded: the same (frames, seed) gives the same archive.

    from large_archive import large_archive
    clips = large_archive(100_000)           # [(name, Motion)] at 30 fps
    .venv/bin/python bench/large_archive.py 100000 OUT_DIR   # also writes them as BVH files
"""

from __future__ import annotations

import sys
from functools import cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import engine  # noqa: E402
from engine import quat  # noqa: E402
from engine.graph import cleanup  # noqa: E402
from engine.retarget.mirror import mirror_motion  # noqa: E402


@cache
def sources(archive: str = str(ROOT / "archive")) -> tuple:
    """The archive's original clips (not its converted copies), each cut to its longest clean run."""
    out = []
    for p in sorted(p for p in Path(archive).rglob("*.bvh") if ".avatar" not in p.parts):
        m = engine.load_bvh(p)
        a, b = max(cleanup.clean_clip(m.rotations).segments, key=lambda s: s[1] - s[0])
        out.append((p.stem, m.slice(a, b)))
    return tuple(out)


def _smooth_noise(rng, n: int, dims: tuple, scale: float, period: float) -> np.ndarray:
    """(n, *dims) low-pass noise: random values every `period` samples, linearly interpolated."""
    knots = max(2, int(np.ceil(n / period)) + 2)
    v = rng.normal(0.0, scale, (knots, *dims))
    t = np.arange(n) / period
    i = np.minimum(t.astype(int), knots - 2)
    a = (t - i).reshape((n,) + (1,) * len(dims))
    return v[i] * (1 - a) + v[i + 1] * a


def variant(m, rng, fps: float, mirror: bool):
    """One copy of clip m: time-warped, perhaps mirrored, perturbed; at fps."""
    speed = float(rng.uniform(0.8, 1.2))
    duration = (m.num_frames - 1) * m.frame_time
    n = max(2, int(duration * fps / speed))
    u = np.arange(n) / fps * speed
    u = u + 0.08 * speed / (2 * np.pi * 0.25) * np.sin(2 * np.pi * 0.25 * u + rng.uniform(0, 2 * np.pi)) * 0.25
    t = np.clip(u / m.frame_time, 0, m.num_frames - 1)
    t = np.maximum.accumulate(t)
    i0 = np.minimum(np.floor(t).astype(int), m.num_frames - 2)
    a = t - i0
    rot = quat.slerp(m.rotations[i0], m.rotations[i0 + 1], np.broadcast_to(a[:, None], (len(t), m.num_joints)))
    root = m.root[i0] * (1 - a[:, None]) + m.root[i0 + 1] * a[:, None]
    # smooth joint noise of ~2 degrees
    axis_angle = _smooth_noise(rng, len(t), (m.num_joints, 3), np.deg2rad(2.0), period=fps * 0.5)
    rot = quat.mul(rot, quat.exp(axis_angle))
    # a random heading and ground offset for the whole copy
    yaw = quat.from_yaw(np.full(len(t), rng.uniform(-np.pi, np.pi)))
    rot[:, 0] = quat.mul(yaw, rot[:, 0])
    root = quat.rotate(yaw, root - root[:1] * [1, 0, 1]) + [rng.uniform(-2, 2), 0.0, rng.uniform(-2, 2)]
    out = m.replace(rotations=rot, root=root, translations=None, frame_time=1.0 / fps)
    return mirror_motion(out) if mirror else out


def large_archive(frames: int, fps: float = 30.0, seed: int = 0, archive: str | None = None) -> list:
    """[(name, Motion)], `frames` frames in all at fps (see the module docstring)."""
    src = sources(archive) if archive else sources()
    if not src:
        raise FileNotFoundError("no BVH clips in the archive")
    rng = np.random.default_rng(seed)
    out, n, copy = [], 0, 0
    while n < frames:
        name, m = src[copy % len(src)]
        v = variant(m, rng, fps, mirror=bool((copy // len(src)) % 2))
        v = v.slice(0, min(v.num_frames, frames - n))
        if v.num_frames >= 2:
            out.append((f"{name}~{copy}", v))
            n += v.num_frames
        elif frames - n < 2:
            break
        copy += 1
    return out


def archive_arrays(frames: int, archive: str | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int]:
    """What a build takes, for `frames` frames of large_archive (31-joint CMU skeleton, 30 fps):
    rotation features (F, 168) float32, clip starts, foot-contact codes, sigma (0.1 x the mean
    distance) and the number of clips."""
    from engine.graph import contacts, distances, features

    clips = [m for _, m in large_archive(frames, archive=archive)]
    m0 = clips[0]
    rot = np.concatenate([m.rotations for m in clips])
    root = np.concatenate([m.root for m in clips])
    starts = np.concatenate(([0], np.cumsum([m.num_frames for m in clips]))).astype(np.int64)
    feet = contacts.foot_joints(m0.names)
    leg = contacts.leg_length(m0.names, m0.parents, m0.offsets)
    cont = np.concatenate([contacts.foot_contacts(m.positions(), feet, m.frame_time, leg) for m in clips])
    X = features.frame_features(rot, root, starts, 1 / 30, features.joint_weights(m0.names))
    sigma = 0.1 * distances.mean_distance(X, starts)
    return X, starts, contacts.contact_state(cont), float(sigma), len(clips)


def main() -> None:
    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    clips = large_archive(frames)
    print(f"{sum(m.num_frames for _, m in clips)} frames in {len(clips)} clips")
    if len(sys.argv) > 2:
        out = Path(sys.argv[2])
        out.mkdir(parents=True, exist_ok=True)
        for name, m in clips:
            engine.save_bvh(m, out / f"{name}.bvh")
        print(f"written to {out}")


if __name__ == "__main__":
    main()
