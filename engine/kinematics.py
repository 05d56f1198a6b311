"""Forward kinematics and quantities derived from world poses.

All functions work on whole clips at once: a Python loop runs over joints
(parents before children), never over frames.
"""

from __future__ import annotations

import numpy as np

from . import quat


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack(
        (
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ),
        axis=-1,
    )


def rotate_fast(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """quat.rotate without np.cross's per-call overhead."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def forward_kinematics(
    rotations: np.ndarray,
    root: np.ndarray,
    offsets: np.ndarray,
    parents: np.ndarray,
    translations: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, J, 4) and positions (F, J, 3).

    rotations: local (F, J, 4); root: world position of joint 0 (F, 3);
    offsets: (J, 3) local translation of each joint from its parent;
    translations: optional (F, J, 3) per-frame local translations that
    replace `offsets` (column 0 is ignored: the root is `root`).
    Parents must precede children (BVH file order guarantees it).
    """
    rotations = np.asarray(rotations, dtype=float)
    F, J = rotations.shape[:2]
    grot = np.empty((F, J, 4))
    gpos = np.empty((F, J, 3))
    for j in range(J):
        p = int(parents[j])
        if p < 0:
            grot[:, j] = rotations[:, j]
            gpos[:, j] = root
            continue
        off = offsets[j] if translations is None else translations[:, j]
        grot[:, j] = quat.mul(grot[:, p], rotations[:, j])
        gpos[:, j] = gpos[:, p] + rotate_fast(grot[:, p], np.broadcast_to(off, (F, 3)))
    return grot, gpos


def end_site_positions(
    global_rotations: np.ndarray, global_positions: np.ndarray, end_parents: np.ndarray, end_offsets: np.ndarray
) -> np.ndarray:
    """World positions (F, K, 3) of end sites, given world joint transforms."""
    if len(end_parents) == 0:
        return np.zeros(global_positions.shape[:1] + (0, 3))
    gr = global_rotations[:, end_parents]
    gp = global_positions[:, end_parents]
    return gp + rotate_fast(gr, np.broadcast_to(end_offsets, gr.shape[:-1] + (3,)))


def velocities(x: np.ndarray, frame_time: float) -> np.ndarray:
    """Per-frame finite-difference velocity along axis 0 (backward difference; frame 0 copies frame 1)."""
    v = np.empty_like(x, dtype=float)
    if len(x) < 2:
        v[...] = 0.0
        return v
    v[1:] = (x[1:] - x[:-1]) / frame_time
    v[0] = v[1]
    return v


def skeleton_size(offsets: np.ndarray, parents: np.ndarray) -> float:
    """A length scale: the largest distance between joints in the rest pose (at least 1e-9)."""
    J = len(parents)
    rest = np.zeros((J, 3))
    for j in range(J):
        p = int(parents[j])
        rest[j] = offsets[j] if p < 0 else rest[p] + offsets[j]
    rest = rest - rest[0]
    if J < 2:
        return max(float(np.linalg.norm(offsets[0])), 1.0)
    ext = rest.max(axis=0) - rest.min(axis=0)
    return max(float(np.linalg.norm(ext)), 1e-9)
