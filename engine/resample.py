"""Frame-rate conversion: slerp for rotations, linear for positions, same duration."""

from __future__ import annotations

import numpy as np

from . import quat
from .motion import Motion


def resample_times(num_frames: int, frame_time: float, fps: float) -> np.ndarray:
    """Source frame coordinates (fractional indices) of the new frames.

    The duration (frames x frame time) is kept: a clip of F frames at rate r
    becomes round(F * fps / r) frames at `fps`, sampled at k / fps seconds.
    """
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if num_frames == 0:
        return np.zeros(0)
    n = max(1, int(round(num_frames * frame_time * fps)))
    u = np.arange(n) / (fps * frame_time)
    return np.clip(u, 0.0, num_frames - 1)


def resample(motion: Motion, fps: float) -> Motion:
    """The motion at `fps` frames per second, keeping its duration."""
    fps = float(fps)
    F = motion.num_frames
    u = resample_times(F, motion.frame_time, fps)
    if F == 0 or abs(1.0 / fps - motion.frame_time) < 1e-12:
        return motion.replace(frame_time=1.0 / fps)
    i0 = np.floor(u).astype(int)
    i1 = np.minimum(i0 + 1, F - 1)
    t = u - i0
    rot = quat.slerp(motion.rotations[i0], motion.rotations[i1], np.broadcast_to(t[:, None], (len(u), motion.num_joints)))

    def lerp(x):
        return x[i0] + (x[i1] - x[i0]) * t.reshape((-1,) + (1,) * (x.ndim - 1))

    return motion.replace(
        rotations=quat.unroll(rot, axis=0),
        root=lerp(motion.root),
        translations=None if motion.translations is None else lerp(motion.translations),
        frame_time=1.0 / fps,
    )


__all__ = ["resample", "resample_times"]
