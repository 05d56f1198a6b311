"""The legs of a skeleton, their forward kinematics, knee angles and the analytic two-bone IK.

A leg is four joints found by name (engine.graph.features.canonical_joint_name): the hip (the
upper leg, `LeftUpLeg`), the knee (`LeftLeg`), the ankle (`LeftFoot`) and the toe
(`LeftToeBase`), each the parent of the next. Only those four and the joints from the root down
to the hip are ever evaluated, so a pass over a leg costs a few numpy calls on (F,) arrays,
never a whole-skeleton FK.

The knee angle is the bend between the thigh (hip -> knee) and the shin (knee -> ankle): 0 for
a straight leg. It depends on the knee's local rotation alone, so a database's range of knee
angles costs one rotation per frame.

The IK (`two_bone_ik`) puts the ankle on a target with the bone lengths fixed: the knee turns
about the normal of the plane of thigh and shin until hip-to-ankle has the target's distance
(clamped to a range of reach, so the knee never bends beyond a given range), then the hip turns
by the shortest arc that takes hip-to-ankle onto hip-to-target, which carries the knee's swivel
plane about that axis with it (no twist about the leg). The ankle's world orientation, and so
the foot's and the toe's, is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine import quat
from engine.graph.features import canonical_joint_name
from engine.kinematics import rotate_fast

SIDES = ("Left", "Right")


@dataclass(frozen=True)
class Leg:
    """Joint indices of one leg; `above` the joints from the root down to the hip's parent."""

    side: str
    hip: int
    knee: int
    ankle: int
    toe: int
    above: tuple[int, ...]


def legs_of(names, parents) -> tuple[Leg, ...]:
    """The skeleton's legs (left, right) that have all four joints in one chain; () when none."""
    canon = [canonical_joint_name(n) for n in names]
    out = []
    for side in SIDES:
        want = [side + part for part in ("UpLeg", "Leg", "Foot", "ToeBase")]
        if not all(w in canon for w in want):
            continue
        hip, knee, ankle, toe = (canon.index(w) for w in want)
        if not (parents[knee] == hip and parents[ankle] == knee and parents[toe] == ankle):
            continue
        above = []
        j = int(parents[hip])
        while j >= 0:
            above.append(j)
            j = int(parents[j])
        out.append(Leg(side, hip, knee, ankle, toe, tuple(reversed(above))))
    return tuple(out)


@dataclass(frozen=True)
class LegPose:
    """World rotations (F, 4) and positions (F, 3) of a leg's joints; `parent_rot` is the hip's
    parent's world rotation."""

    parent_rot: np.ndarray
    hip_rot: np.ndarray
    knee_rot: np.ndarray
    ankle_rot: np.ndarray
    hip: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    toe: np.ndarray


def leg_pose(leg: Leg, rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray) -> LegPose:
    """Forward kinematics of one leg: rotations (F, J, 4) local, root (F, 3) world."""
    g = rotations[:, leg.above[0]]
    p = np.asarray(root, float)
    for j in leg.above[1:]:
        p = p + rotate_fast(g, np.broadcast_to(offsets[j], p.shape))
        g = quat.mul(g, rotations[:, j])
    hip = p + rotate_fast(g, np.broadcast_to(offsets[leg.hip], p.shape))
    gh = quat.mul(g, rotations[:, leg.hip])
    knee = hip + rotate_fast(gh, np.broadcast_to(offsets[leg.knee], p.shape))
    gk = quat.mul(gh, rotations[:, leg.knee])
    ankle = knee + rotate_fast(gk, np.broadcast_to(offsets[leg.ankle], p.shape))
    ga = quat.mul(gk, rotations[:, leg.ankle])
    toe = ankle + rotate_fast(ga, np.broadcast_to(offsets[leg.toe], p.shape))
    return LegPose(g, gh, gk, ga, hip, knee, ankle, toe)


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between vectors (..., 3), radians, stable near 0 and pi."""
    return np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, axis=-1))


def knee_angles(leg: Leg, rotations: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F,) bend of the knee, radians (0: straight), from the knee's local rotations."""
    q = np.asarray(rotations)[:, leg.knee]
    shin = rotate_fast(q, np.broadcast_to(offsets[leg.ankle], q.shape[:-1] + (3,)))
    return _angle(np.broadcast_to(offsets[leg.knee], shin.shape), shin)


def reach(leg: Leg, offsets: np.ndarray, bend: np.ndarray) -> np.ndarray:
    """Hip-to-ankle distance at knee bends `bend` (radians)."""
    a = float(np.linalg.norm(offsets[leg.knee]))
    b = float(np.linalg.norm(offsets[leg.ankle]))
    return np.sqrt(np.maximum(a * a + b * b + 2.0 * a * b * np.cos(bend), 0.0))


#: knee bends (radians) below which the plane of thigh and shin gives way to the reference axis
STRAIGHT = (np.radians(5.0), np.radians(20.0))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _axis_angle(axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    h = 0.5 * ang
    return np.concatenate((np.cos(h)[..., None], axis * np.sin(h)[..., None]), axis=-1)


def two_bone_ik(
    leg: Leg,
    pose: LegPose,
    offsets: np.ndarray,
    target: np.ndarray,
    bend_range: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """New local rotations (F, 4) of hip, knee and ankle that put the ankle on `target` (F, 3)
    as nearly as a knee bend within `bend_range` (radians) allows, and the ankle reached (F, 3).

    The pose's hip position is used as is (lower the root first: `pose` then describes the
    lowered leg). Frames whose leg is straight (no plane of thigh and shin) bend about the
    hip-local axis the other frames bend about."""
    H, K, A = pose.hip, pose.knee, pose.ankle
    u, v = K - H, A - K
    a, b = np.linalg.norm(u, axis=-1), np.linalg.norm(v, axis=-1)
    theta = _angle(u, v)
    n = np.cross(u, v)
    n /= np.maximum(np.linalg.norm(n, axis=-1), 1e-300)[:, None]
    # the plane of thigh and shin is ill-defined near a straight knee: there the knee bends
    # about the hip-local axis that the clearly bent frames bend about
    beta = _smoothstep((theta - STRAIGHT[0]) / (STRAIGHT[1] - STRAIGHT[0]))[:, None]
    local = rotate_fast(quat.conj(pose.hip_rot), n)
    bent = theta > STRAIGHT[1]
    ref = local[bent].sum(axis=0) if bent.any() else np.array([1.0, 0.0, 0.0])
    ref = ref / max(float(np.linalg.norm(ref)), 1e-300)
    n = beta * n + (1.0 - beta) * rotate_fast(pose.hip_rot, np.broadcast_to(ref, n.shape))
    uh = u / a[:, None]
    n -= np.sum(n * uh, axis=-1, keepdims=True) * uh
    n /= np.maximum(np.linalg.norm(n, axis=-1), 1e-300)[:, None]
    lo = float(reach(leg, offsets, np.array(bend_range[1])))  # the most bent knee reaches least
    hi = float(reach(leg, offsets, np.array(bend_range[0])))
    w = np.asarray(target, float) - H
    d = np.clip(np.linalg.norm(w, axis=-1), lo, hi)
    # turn the shin about n by phi so that u . v' = (d^2 - a^2 - b^2) / 2; with n normal to u,
    # u . v'(phi) = A cos(phi) + B sin(phi)
    want = 0.5 * (d * d - a * a - b * b)
    A_ = np.sum(u * v, axis=-1)
    B_ = np.sum(u * np.cross(n, v), axis=-1)
    R = np.maximum(np.hypot(A_, B_), 1e-300)
    phi0 = np.arctan2(B_, A_)
    acos = np.arccos(np.clip(want / R, -1.0, 1.0))
    p1 = np.angle(np.exp(1j * (phi0 - acos)))
    p2 = np.angle(np.exp(1j * (phi0 + acos)))
    phi = np.where(np.abs(p1) <= np.abs(p2), p1, p2)
    q1 = _axis_angle(n, phi)  # world: turns the shin about the knee
    v1 = rotate_fast(q1, v)
    q2 = quat.between(u + v1, w)  # world: the shortest arc onto the target's direction
    gp_inv = quat.conj(pose.parent_rot)
    gh_inv = quat.conj(pose.hip_rot)
    hip_world = quat.mul(q2, pose.hip_rot)
    knee_world = quat.mul(q2, quat.mul(q1, pose.knee_rot))
    hip_local = quat.mul(gp_inv, hip_world)
    knee_local = quat.mul(gh_inv, quat.mul(q1, pose.knee_rot))
    ankle_local = quat.mul(quat.conj(knee_world), pose.ankle_rot)
    reached = H + rotate_fast(q2, u + v1)
    return hip_local, knee_local, ankle_local, reached
