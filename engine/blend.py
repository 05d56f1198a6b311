"""Blended transitions and root alignment, for whole paths and frame by frame.

Root. Each database frame f has a facing (yaw of the root about +Y), a ground position (x, z)
and a step to f + 1 expressed in its own heading frame (dpos, dyaw). The output keeps its own
ground position P and facing Y and advances them by the step of the frame being entered:
a natural step f -> f + 1 uses f's step (so a clip replays exactly); a jump i -> j uses the
new clip's step into j (j - 1 -> j), or i's own step when j starts its clip. Height and the
root's tilt (its rotation with the heading removed) come from the frame shown.

Pose. At a jump i -> j the output would have shown i + 1; the blend keeps an offset per joint,
O = (what the output would show at i + 1) * q_j^-1, applied on the left of the new frames'
local rotations and faded out with w(s) = 1 - smoothstep(s / n) over n frames (1/3 s by
default): an ease-in/out slerp from the old motion into the new, continuous in pose and
rotational velocity, which needs nothing of the old clip beyond i + 1 (so it works at clip
ends and frame by frame). A new jump inside a blend folds the remaining offset into its own.
Joint 0's offset acts on its tilt; the root height carries an additive offset the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import quat
from .features import heading_free_root


@dataclass(frozen=True)
class RootTrack:
    """Per database frame: yaw (F,), ground (F, 2) x/z, height (F,), tilt (F, 4),
    step_pos (F, 2) local x/z, step_yaw (F,); `first` (F,) bool clip starts."""

    yaw: np.ndarray
    ground: np.ndarray
    height: np.ndarray
    tilt: np.ndarray
    step_pos: np.ndarray
    step_yaw: np.ndarray
    first: np.ndarray


def _rot2(yaw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ground vectors (x, z) by yaw about +Y (the same sense as quat.from_yaw)."""
    c, s = np.cos(yaw), np.sin(yaw)
    x, z = v[..., 0], v[..., 1]
    return np.stack((c * x + s * z, -s * x + c * z), axis=-1)


def root_track(rotations: np.ndarray, root: np.ndarray, starts: np.ndarray) -> RootTrack:
    F = len(root)
    yaw = quat.yaw(rotations[:, 0])
    ground = root[:, [0, 2]].astype(float)
    first = np.zeros(F, dtype=bool)
    last = np.zeros(F, dtype=bool)
    s = np.asarray(starts, dtype=np.int64)
    ne = s[:-1] < s[1:]
    first[s[:-1][ne]] = True
    last[s[1:][ne] - 1] = True
    step_pos = np.zeros((F, 2))
    step_yaw = np.zeros(F)
    if F > 1:
        d = ground[1:] - ground[:-1]
        step_pos[:-1] = _rot2(-yaw[:-1], d)
        step_yaw[:-1] = np.angle(np.exp(1j * (yaw[1:] - yaw[:-1])))
    # a clip's last frame has no step of its own: repeat the one before (0 for a lone frame)
    lf = np.flatnonzero(last)
    prev = np.where(first[lf], lf, lf - 1)
    step_pos[lf] = np.where(first[lf][:, None], 0.0, step_pos[prev])
    step_yaw[lf] = np.where(first[lf], 0.0, step_yaw[prev])
    return RootTrack(yaw, ground, root[:, 1].astype(float), heading_free_root(rotations[:, 0]), step_pos, step_yaw, first)


def step_sources(path: np.ndarray, first: np.ndarray) -> np.ndarray:
    """For each output step t (1..n-1), the database frame whose root step moves the root."""
    path = np.asarray(path, dtype=np.int64)
    prev, cur = path[:-1], path[1:]
    natural = cur == prev + 1
    return np.where(natural, prev, np.where(first[cur], prev, cur - 1))


def root_path(track: RootTrack, path: np.ndarray, position=None, facing=None) -> tuple[np.ndarray, np.ndarray]:
    """World ground positions (n, 2) and facings (n,) of the output along a frame path.

    position/facing: the output's ground position and facing at path[0] (default: the
    database's own)."""
    path = np.asarray(path, dtype=np.int64)
    n = len(path)
    P0 = track.ground[path[0]] if position is None else np.asarray(position, float)
    Y0 = track.yaw[path[0]] if facing is None else float(facing)
    src = step_sources(path, track.first)
    Y = np.empty(n)
    Y[0] = Y0
    Y[1:] = Y0 + np.cumsum(track.step_yaw[src])
    P = np.empty((n, 2))
    P[0] = P0
    if n > 1:
        P[1:] = P0 + np.cumsum(_rot2(Y[:-1], track.step_pos[src]), axis=0)
    return P, Y


def smooth_weight(s: np.ndarray, n: int) -> np.ndarray:
    """1 - smoothstep(s / n): 1 at the jump, 0 from n frames on."""
    x = np.clip(np.asarray(s, dtype=float) / max(n, 1), 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def scale_offset(offset: np.ndarray, w) -> np.ndarray:
    """slerp(identity, offset, w) for offsets (..., 4) and weights broadcasting to (...)."""
    r = quat.log(offset) * np.asarray(w, dtype=float)[..., None]
    return quat.exp(r)


def local_pose(rotations: np.ndarray, track: RootTrack, frame: int) -> np.ndarray:
    """(J, 4) blendable local pose of a database frame: joint 0 as its tilt."""
    q = np.array(rotations[frame], dtype=float)
    q[0] = track.tilt[frame]
    return q


def jump_offset(rotations, track, prev_offset, prev_weight, i: int, j: int, height_offset: float):
    """New (offset (J, 4), height offset) at a jump i -> j (see the module docstring)."""
    shown_next = quat.mul(scale_offset(prev_offset, prev_weight), local_pose(rotations, track, i + 1))
    off = quat.canonical(quat.mul(shown_next, quat.conj(local_pose(rotations, track, j))))
    h = height_offset * prev_weight + track.height[i + 1] - track.height[j]
    return off, h


def render(rotations: np.ndarray, track: RootTrack, path: np.ndarray, blend_frames: int, position=None, facing=None):
    """Output local rotations (n, J, 4) and root positions (n, 3) along a frame path, blended."""
    path = np.asarray(path, dtype=np.int64)
    n = len(path)
    J = rotations.shape[1]
    P, Y = root_path(track, path, position, facing)
    q = np.array(rotations[path], dtype=float)
    q[:, 0] = track.tilt[path]
    height = track.height[path].copy()
    jumps = np.flatnonzero(path[1:] != path[:-1] + 1) + 1  # output index of each jump's target
    if len(jumps) and blend_frames > 0:
        offs = np.empty((len(jumps), J, 4))
        hs = np.empty(len(jumps))
        off, h, t_prev = quat.identity(J), 0.0, -(10**9)
        for k, t in enumerate(jumps):
            w_prev = float(smooth_weight(t - t_prev, blend_frames))
            off, h = jump_offset(rotations, track, off, w_prev, int(path[t - 1]), int(path[t]), h)
            offs[k], hs[k], t_prev = off, h, t
        t_all = np.arange(n)
        k_of = np.searchsorted(jumps, t_all, side="right") - 1
        act = np.flatnonzero(k_of >= 0)
        s = t_all[act] - jumps[k_of[act]]
        live = s < blend_frames
        act, s = act[live], s[live]
        w = smooth_weight(s, blend_frames)
        q[act] = quat.mul(scale_offset(offs[k_of[act]], w[:, None]), q[act])
        height[act] += hs[k_of[act]] * w
    q[:, 0] = quat.mul(quat.from_yaw(Y), q[:, 0])
    root = np.stack((P[:, 0], height, P[:, 1]), axis=1)
    return q, root
