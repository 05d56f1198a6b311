"""Blended transitions and root alignment, for whole paths and frame by frame.

Root. Each database frame f has a facing (yaw of the root about +Y), a ground position (x, z)
and a step to f + 1 expressed in its own heading frame (step_pos, step_yaw). The output keeps
its own ground position P and facing Y and, going from a shown frame f to the next, advances
them by f's step: along a clip that replays the clip exactly; at a jump i -> j the step is
i's (the pose shown at the jump is still i + 1's, see below) and from then on the new clip's
steps move the root, relative to where the output is and where it faces. Height and the
root's tilt (its rotation with the heading removed) come from the frame shown.

Pose: inertialization (Bollo 2016). At a jump i -> j the output would have shown i + 1 and
moved with the old clip's velocity. An offset per joint (a rotation vector, applied on the
left of the new frames' local rotations) starts at x0 = log(old_next * q_j^-1) with rate
v0 = old velocity - new velocity, and decays to zero over n frames (1/3 s by default) along
the quintic with x(0) = x0, x'(0) = v0, x''(0) = 0, x = x' = x'' = 0 at n. Pose and joint
velocity stay continuous; the velocity difference is spread over the window. Only frames
i, i + 1, j, j + 1 are needed, so it works at clip ends and frame by frame. A jump inside a
blend starts from what the output shows (the old offset included). Joint 0 is blended as its
tilt; the root height carries an additive offset the same way.

Feet (optional, `Feet`). While an offset fades, a foot planted in both the previous and the
current database frame would slide (the legs' offset changes under a root that follows the
new clip). The root's ground position absorbs it: it moves by minus the planted feet's mean
horizontal displacement, so they stay put. Outside blends nothing is changed. `render` does it
for a whole path; `foot_hold_step` one frame at a time (synthesis's Walker, the steering
controller, which also holds the feet through its heading and position corrections).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine import quat
from engine.graph.features import heading_free_root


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
    return RootTrack(
        yaw, ground, root[:, 1].astype(float), heading_free_root(rotations[:, 0]), step_pos, step_yaw, first
    )


def step_sources(path: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """For each output step t-1 -> t (t = 1..n-1), the database frame whose root step moves
    the root: always the frame shown at t-1 (see the module docstring)."""
    return np.asarray(path, dtype=np.int64)[:-1]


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


def quintic(x0: np.ndarray, v0: np.ndarray, s, n) -> np.ndarray:
    """x(s) of the decay with x(0) = x0, x'(0) = v0, x''(0) = 0, reaching 0 (with x', x'')
    at s = n; 0 from n on. x0, v0 (..., D); s and n (a number, or an array shaped like s)
    broadcast against (...).
    x = x0 (1 - 10u^3 + 15u^4 - 6u^5) + v0 n (u - 6u^3 + 8u^4 - 3u^5), u = s / n."""
    T = np.maximum(np.asarray(n, dtype=float), 1.0)
    u = np.clip(np.asarray(s, dtype=float) / T, 0.0, 1.0)[..., None]
    u2 = u * u
    u3 = u2 * u
    b0 = 1.0 + u3 * (-10.0 + u * (15.0 - 6.0 * u))
    b1 = T[..., None] * (u + u3 * (-6.0 + u * (8.0 - 3.0 * u)))
    return x0 * b0 + v0 * b1


@dataclass(frozen=True)
class Offset:
    """An inertialization in progress: rotation vectors x0, v0 (J, 3), height h0, hv0."""

    x0: np.ndarray
    v0: np.ndarray
    h0: float
    hv0: float

    @staticmethod
    def none(J: int) -> Offset:
        return Offset(np.zeros((J, 3)), np.zeros((J, 3)), 0.0, 0.0)


def apply_offset(off: Offset, s, n: int, poses: np.ndarray, heights):
    """Poses (..., J, 4) and heights (...) with the offset at s frames after its jump."""
    x = quintic(off.x0, off.v0, np.asarray(s, float)[..., None], n)
    h = quintic(np.array([off.h0]), np.array([off.hv0]), s, n)[..., 0]
    return quat.mul(quat.exp(x), poses), np.asarray(heights) + h


def local_pose(rotations: np.ndarray, track: RootTrack, frame: int) -> np.ndarray:
    """(J, 4) blendable local pose of a database frame: joint 0 as its tilt."""
    q = np.array(rotations[frame], dtype=float)
    q[0] = track.tilt[frame]
    return q


def jump_offset(rotations, track: RootTrack, prev: Offset, s: int, n: int, i: int, j: int) -> Offset:
    """The offset started by a jump i -> j shown at output time t, where the previous offset
    began s frames before t (s >= n: it has ended)."""
    p = lambda f: local_pose(rotations, track, f)  # noqa: E731
    (old_next, old_prev), (h_next, h_prev) = apply_offset(
        prev, np.array([s, s - 1]), n, np.stack((p(i + 1), p(i))), track.height[[i + 1, i]]
    )
    qj, qj1 = p(j), p(j + 1)
    x0 = quat.log(quat.mul(old_next, quat.conj(qj)))
    v0 = quat.log(quat.mul(old_next, quat.conj(old_prev))) - quat.log(quat.mul(qj1, quat.conj(qj)))
    hj, hj1 = track.height[j], track.height[j + 1]
    return Offset(x0, v0, float(h_next - hj), float((h_next - h_prev) - (hj1 - hj)))


def jump_offsets_from_rest(rotations, track: RootTrack, i: np.ndarray, j: np.ndarray):
    """jump_offset for many jumps at once, each with no earlier offset still running:
    arrays x0 (n, J, 3), v0 (n, J, 3), h0 (n,), hv0 (n,)."""

    def p(f):
        q = rotations[f].astype(float)
        q[:, 0] = track.tilt[f]
        return q

    qi, qi1, qj, qj1 = p(i), p(i + 1), p(j), p(j + 1)
    cj = quat.conj(qj)
    x0 = quat.log(quat.mul(qi1, cj))
    v0 = quat.log(quat.mul(qi1, quat.conj(qi))) - quat.log(quat.mul(qj1, cj))
    h = track.height
    return x0, v0, h[i + 1] - h[j], (h[i + 1] - h[i]) - (h[j + 1] - h[j])


@dataclass(frozen=True)
class Feet:
    """What foot locking needs: per foot the (ankle, toe) joints, the joint chains from the
    root to them, rest offsets, and per database frame the contacts (F, feet) bool."""

    joints: tuple[tuple[int, int], ...]
    chain: tuple[int, ...]  # every joint on the way to any foot joint, parents first
    parents: np.ndarray
    offsets: np.ndarray
    contacts: np.ndarray


def feet_for(names, parents, offsets, contacts, foot_joints) -> Feet | None:
    """Feet of a skeleton (foot_joints: [(ankle, toe)] as engine.graph.contacts.foot_joints gives)."""
    if not foot_joints:
        return None
    need = set()
    for a, t in foot_joints:
        for j in (a, t):
            while j >= 0 and j not in need:
                need.add(j)
                j = int(parents[j])
    return Feet(
        tuple(foot_joints),
        tuple(sorted(need)),
        np.asarray(parents),
        np.asarray(offsets, float),
        np.asarray(contacts)[:, : len(foot_joints)],
    )


def foot_points(feet: Feet, q: np.ndarray, root: np.ndarray) -> np.ndarray:
    """(..., feet, 2) ground (x, z) of each foot's ankle-toe midpoint, from output local
    rotations q (..., J, 4) (joint 0 world) and root positions (..., 3)."""
    chain = list(feet.chain)
    M = quat.to_matrix(q[..., chain, :])  # (..., k, 3, 3), one call for the whole chain
    grot, gpos = {}, {}
    for n, j in enumerate(chain):
        p = int(feet.parents[j])
        if p < 0:
            grot[j], gpos[j] = M[..., n, :, :], np.asarray(root, float)
        else:
            grot[j] = grot[p] @ M[..., n, :, :]
            gpos[j] = gpos[p] + grot[p] @ feet.offsets[j]
    pts = [0.5 * (gpos[a] + gpos[t]) for a, t in feet.joints]
    return np.stack(pts, axis=-2)[..., [0, 2]]


def foot_lock_steps(feet: Feet, points: np.ndarray, frames: np.ndarray, prev_frames: np.ndarray) -> np.ndarray:
    """(..., 2) root correction for one step per row: minus the mean displacement of the feet
    planted at both frames (points (..., 2 [prev, now], feet, 2)); 0 when none is."""
    c = feet.contacts
    both = c[frames] & c[prev_frames]  # (..., feet)
    d = points[..., 1, :, :] - points[..., 0, :, :]
    k = both.sum(axis=-1, keepdims=True)
    return -np.where(k > 0, (d * both[..., None]).sum(axis=-2) / np.maximum(k, 1), 0.0)


def foot_hold_step(
    feet: Feet, prev_points: np.ndarray, q: np.ndarray, root: np.ndarray, frame: int, prev_frame: int
) -> tuple[np.ndarray, np.ndarray]:
    """One output frame of foot locking, for players that go frame by frame (synthesis's
    Walker, the steering controller): the root's ground correction (2,) that keeps the feet
    planted at both `prev_frame` and `frame` (database frames) where they were in the previous
    output frame (`prev_points` (feet, 2), foot_points of what was shown), and this frame's
    foot points with the correction applied (the next call's `prev_points`). q (J, 4) local
    rotations with joint 0 world, root (3,): the uncorrected output frame."""
    now = foot_points(feet, q, root)
    corr = foot_lock_steps(feet, np.stack((prev_points, now))[None], np.array([frame]), np.array([prev_frame]))[0]
    return corr, now + corr


def render(
    rotations: np.ndarray,
    track: RootTrack,
    path: np.ndarray,
    blend_frames: int,
    position=None,
    facing=None,
    feet: Feet | None = None,
    bridges: frozenset[tuple[int, int]] = frozenset(),
    bridge_frames: int = 0,
):
    """Output local rotations (n, J, 4) and root positions (n, 3) along a frame path, blended
    (and, with `feet`, feet held while blends fade). Jumps listed in `bridges` (source, target)
    blend over bridge_frames instead of blend_frames."""
    path = np.asarray(path, dtype=np.int64)
    n = len(path)
    J = rotations.shape[1]
    P, Y = root_path(track, path, position, facing)
    q = np.array(rotations[path], dtype=float)
    q[:, 0] = track.tilt[path]
    height = track.height[path].copy()
    jumps = np.flatnonzero(path[1:] != path[:-1] + 1) + 1  # output index of each jump's target
    nb = np.full(len(jumps), int(blend_frames), dtype=np.int64)  # each jump's blend window
    if bridges:
        nb[[(int(path[t - 1]), int(path[t])) in bridges for t in jumps]] = int(bridge_frames)
    if len(jumps) and nb.max() > 0:
        gap = np.diff(np.concatenate(([-(10**6)], jumps)))
        prev_n = np.concatenate(([0], nb[:-1]))
        alone = gap > prev_n  # the previous offset has ended, at t and at t - 1
        X0 = np.zeros((len(jumps), J, 3))
        V0 = np.zeros((len(jumps), J, 3))
        H0 = np.zeros((len(jumps), 1))
        HV0 = np.zeros((len(jumps), 1))
        idx = np.flatnonzero(alone)
        X0[idx], V0[idx], H0[idx, 0], HV0[idx, 0] = jump_offsets_from_rest(
            rotations, track, path[jumps[idx] - 1], path[jumps[idx]]
        )
        for k in np.flatnonzero(~alone):  # inside the previous blend: in order
            t = int(jumps[k])
            prev = Offset(X0[k - 1], V0[k - 1], float(H0[k - 1, 0]), float(HV0[k - 1, 0]))
            o = jump_offset(rotations, track, prev, int(gap[k]), int(prev_n[k]), int(path[t - 1]), int(path[t]))
            X0[k], V0[k], H0[k, 0], HV0[k, 0] = o.x0, o.v0, o.h0, o.hv0
        t_all = np.arange(n)
        k_of = np.searchsorted(jumps, t_all, side="right") - 1
        act = np.flatnonzero(k_of >= 0)
        s = t_all[act] - jumps[k_of[act]]
        live = s < nb[k_of[act]]
        act, s = act[live], s[live]
        k = k_of[act]
        x = quintic(X0[k], V0[k], s[:, None], nb[k][:, None])
        q[act] = quat.mul(quat.exp(x), q[act])
        height[act] += quintic(H0[k], HV0[k], s, nb[k])[:, 0]
    q[:, 0] = quat.mul(quat.from_yaw(Y), q[:, 0])
    root = np.stack((P[:, 0], height, P[:, 1]), axis=1)
    if feet is not None and len(jumps) and nb.max() > 1:
        t = act[(s >= 1)]  # frames inside a fading blend, after its jump frame
        t = t[t >= 1]
        if len(t):
            both = np.stack((t - 1, t), axis=1)
            pts = foot_points(feet, q[both], root[both])  # (m, 2, feet, 2)
            corr = np.zeros((n, 2))
            corr[t] = foot_lock_steps(feet, pts, path[t], path[t - 1])
            root[:, [0, 2]] += np.cumsum(corr, axis=0)
    return q, root
