"""The legs of a skeleton, their forward kinematics, knee angles and the analytic two-bone IK.

A leg is four joints found by name (engine.graph.features.canonical_joint_name): the hip (the
upper leg, `LeftUpLeg`), the knee (`LeftLeg`), the ankle (`LeftFoot`) and the toe
(`LeftToeBase`), each the parent of the next. Every function takes the legs together (a tuple
of `Leg`) and works on (F, legs, ...) arrays. Only the legs' joints and the joints from the root
down to the hips are evaluated, never a whole-skeleton FK.

The knee angle is the bend between the thigh (hip -> knee) and the shin (knee -> ankle): 0 for
a straight leg. It depends on the knee's local rotation alone, so a database's range of knee
angles costs one rotation per frame.

The IK (`two_bone_ik`) puts the ankle on a target with the bone lengths fixed: the knee turns
about the normal of the plane of thigh and shin until hip-to-ankle has the target's distance
(clamped to a range of reach, so the knee never bends beyond a given range), then the hip turns
by the shortest arc that takes hip-to-ankle onto hip-to-target, which carries the knee's swivel
plane about that axis with it (no twist about the leg). The ankle's world orientation, and so
the foot's and the toe's, is kept. Near a straight knee, where thigh and shin span no plane,
the knee bends about the hip-local axis that the clearly bent frames bend about.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from engine import quat
from engine.graph.features import canonical_joint_name
from engine.kinematics import rotate_fast

SIDES = ("Left", "Right")

#: knee bends (radians) below which the plane of thigh and shin gives way to the reference axis
STRAIGHT = (np.radians(5.0), np.radians(20.0))


@dataclass(frozen=True)
class Leg:
    """Joint indices of one leg; `above` the joints from the root down to the hip's parent."""

    side: str
    hip: int
    knee: int
    ankle: int
    toe: int
    above: tuple[int, ...]


@lru_cache(maxsize=64)
def _legs(names: tuple[str, ...], parents: tuple[int, ...]) -> tuple[Leg, ...]:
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


def legs_of(names, parents) -> tuple[Leg, ...]:
    """The skeleton's legs (left, right) that have all four joints in one chain; () when none."""
    return _legs(tuple(names), tuple(int(p) for p in parents))


@dataclass(frozen=True)
class LegPose:
    """World rotations (F, legs, 4) and positions (F, legs, 3) of the legs' joints;
    `parent_rot` is each hip's parent's world rotation."""

    parent_rot: np.ndarray
    hip_rot: np.ndarray
    knee_rot: np.ndarray
    ankle_rot: np.ndarray
    hip: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    toe: np.ndarray

    def lowered(self, drop: np.ndarray) -> LegPose:
        """The same pose with the root `drop` (F,) lower."""
        d = np.zeros(self.hip.shape[:1] + (1, 3))
        d[:, 0, 1] = -np.asarray(drop, float)
        return LegPose(
            self.parent_rot,
            self.hip_rot,
            self.knee_rot,
            self.ankle_rot,
            self.hip + d,
            self.knee + d,
            self.ankle + d,
            self.toe + d,
        )


def _ids(legs: Sequence[Leg], part: str) -> list[int]:
    return [getattr(leg, part) for leg in legs]


def leg_pose(legs: Sequence[Leg], rotations: np.ndarray, root: np.ndarray, offsets: np.ndarray) -> LegPose:
    """Forward kinematics of the legs: rotations (F, J, 4) local, root (F, 3) world."""
    F = len(rotations)
    # one pass over the (F, J, 4) array for every joint needed: the gathers are memory-bound
    need = sorted({j for leg in legs for j in leg.above + (leg.hip, leg.knee, leg.ankle)})
    col = {j: n for n, j in enumerate(need)}
    sub = np.ascontiguousarray(np.asarray(rotations)[:, need])

    def rot(js) -> np.ndarray:
        return sub[:, [col[j] for j in js]]

    depth = {len(leg.above) for leg in legs}
    if len(depth) == 1:  # the usual case: one level of the chain for all legs at a time
        chain = list(zip(*(leg.above for leg in legs), strict=True))
        g = rot(chain[0])
        p = np.broadcast_to(np.asarray(root, float)[:, None], (F, len(legs), 3))
        for level in chain[1:]:
            p = p + rotate_fast(g, np.broadcast_to(offsets[list(level)], p.shape))
            g = quat.mul(g, rot(level))
    else:
        gs, ps = [], []
        for leg in legs:
            gl, pl = sub[:, col[leg.above[0]]], np.asarray(root, float)
            for j in leg.above[1:]:
                pl = pl + rotate_fast(gl, np.broadcast_to(offsets[j], pl.shape))
                gl = quat.mul(gl, sub[:, col[j]])
            gs.append(gl)
            ps.append(pl)
        g, p = np.stack(gs, axis=1), np.stack(ps, axis=1)
    shape = p.shape

    def off(part: str) -> np.ndarray:
        return np.broadcast_to(offsets[_ids(legs, part)], shape)

    hip = p + rotate_fast(g, off("hip"))
    gh = quat.mul(g, rot(_ids(legs, "hip")))
    knee = hip + rotate_fast(gh, off("knee"))
    gk = quat.mul(gh, rot(_ids(legs, "knee")))
    ankle = knee + rotate_fast(gk, off("ankle"))
    ga = quat.mul(gk, rot(_ids(legs, "ankle")))
    toe = ankle + rotate_fast(ga, off("toe"))
    return LegPose(g, gh, gk, ga, hip, knee, ankle, toe)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack(
        (
            u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
            u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
            u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0],
        ),
        axis=-1,
    )


def _norm(u: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(u, u))


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between vectors (..., 3), radians, stable near 0 and pi."""
    return np.arctan2(_norm(_cross(u, v)), _dot(u, v))


def knee_angles(legs: Sequence[Leg], rotations: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(F, legs) bend of each knee, radians (0: straight), from the knees' local rotations."""
    q = np.asarray(rotations)[:, _ids(legs, "knee")]
    shin = rotate_fast(q, np.broadcast_to(offsets[_ids(legs, "ankle")], q.shape[:-1] + (3,)))
    return _angle(np.broadcast_to(offsets[_ids(legs, "knee")], shin.shape), shin)


def reach(legs: Sequence[Leg], offsets: np.ndarray, bend) -> np.ndarray:
    """Hip-to-ankle distance (..., legs) of each leg at knee bends `bend` (radians, (..., legs))."""
    a = np.linalg.norm(offsets[_ids(legs, "knee")], axis=-1)
    b = np.linalg.norm(offsets[_ids(legs, "ankle")], axis=-1)
    return np.sqrt(np.maximum(a * a + b * b + 2.0 * a * b * np.cos(bend), 0.0))


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def two_bone_ik(
    legs: Sequence[Leg],
    pose: LegPose,
    offsets: np.ndarray,
    target: np.ndarray,
    bend_range: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """New local rotations (F, legs, 4) of hips, knees and ankles that put each ankle on its
    `target` (F, legs, 3) as nearly as a knee bend within `bend_range` (legs, 2: least, most;
    radians) allows, and the ankles reached (F, legs, 3).

    The pose's hip positions are used as they are (to lower the root, pass the lowered pose).
    Near a straight knee, where thigh and shin span no plane, the knee bends about the
    hip-local axis that the clearly bent frames bend about."""
    bend_range = np.asarray(bend_range, float).reshape(len(legs), 2)
    H, K, A = pose.hip, pose.knee, pose.ankle
    u, v = K - H, A - K
    a, b = _norm(u), _norm(v)
    theta = _angle(u, v)
    n = _cross(u, v)
    n /= np.maximum(_norm(n), 1e-300)[..., None]
    beta = _smoothstep((theta - STRAIGHT[0]) / (STRAIGHT[1] - STRAIGHT[0]))
    straight = beta < 1.0
    if straight.any():  # the bend axis in the hip's frame, averaged over clearly bent frames
        every = slice(None, None, max(1, len(theta) // 256))
        bent = (theta[every] > STRAIGHT[1])[..., None]
        ref = np.where(bent, rotate_fast(quat.conj(pose.hip_rot[every]), n[every]), 0.0).sum(axis=0)  # (legs, 3)
        ref[np.all(ref == 0.0, axis=-1)] = (1.0, 0.0, 0.0)
        ref /= _norm(ref)[:, None]
        leg_of = np.nonzero(straight)[1]
        b_ = beta[straight][:, None]
        hinge = rotate_fast(pose.hip_rot[straight], ref[leg_of])
        own = n[straight]
        own = np.where((_dot(own, hinge) < 0.0)[:, None], -own, own)  # a knee bends one way
        n[straight] = b_ * own + (1.0 - b_) * hinge
    uh = u / a[..., None]
    n -= _dot(n, uh)[..., None] * uh
    n /= np.maximum(_norm(n), 1e-300)[..., None]
    lo = reach(legs, offsets, bend_range[:, 1])  # the most bent knee reaches least
    hi = reach(legs, offsets, bend_range[:, 0])
    w = np.asarray(target, float) - H
    d = np.clip(_norm(w), lo, hi)
    # turn the shin about n by phi so that u . v' = (d^2 - a^2 - b^2) / 2; with n normal to u,
    # u . v'(phi) = A cos(phi) + B sin(phi)
    want = 0.5 * (d * d - a * a - b * b)
    A_ = _dot(u, v)
    B_ = _dot(u, _cross(n, v))
    R = np.maximum(np.hypot(A_, B_), 1e-300)
    phi0 = np.arctan2(B_, A_)
    acos = np.arccos(np.clip(want / R, -1.0, 1.0))
    p1 = (phi0 - acos + np.pi) % (2.0 * np.pi) - np.pi
    p2 = (phi0 + acos + np.pi) % (2.0 * np.pi) - np.pi
    # of the two, the nearer; but where the knee must bend more than it does, the one that bends
    # it the hinge's way ((u x v') . n >= 0): a nearly straight knee's plane is noise
    m = _cross(n, u)
    vm, nvm = _dot(v, m), _dot(_cross(n, v), m)
    ok1 = vm * np.cos(p1) + nvm * np.sin(p1) >= 0.0
    ok2 = vm * np.cos(p2) + nvm * np.sin(p2) >= 0.0
    nearer = np.where(np.abs(p1) <= np.abs(p2), p1, p2)
    grows = want < A_ - 1e-6 * a * b  # u . v' below u . v: more bend
    phi = np.where(grows & ok1 & ~ok2, p1, np.where(grows & ok2 & ~ok1, p2, nearer))
    h = 0.5 * phi
    q1 = np.concatenate((np.cos(h)[..., None], n * np.sin(h)[..., None]), axis=-1)  # turns the shin
    v1 = rotate_fast(q1, v)
    q2 = quat.between(u + v1, w)  # world: the shortest arc onto the target's direction
    hip_world = quat.mul(q2, pose.hip_rot)
    knee_rel = quat.mul(q1, pose.knee_rot)
    knee_world = quat.mul(q2, knee_rel)
    hip_local = quat.mul(quat.conj(pose.parent_rot), hip_world)
    knee_local = quat.mul(quat.conj(pose.hip_rot), knee_rel)
    ankle_local = quat.mul(quat.conj(knee_world), pose.ankle_rot)
    reached = H + rotate_fast(q2, u + v1)
    return hip_local, knee_local, ankle_local, reached
