"""The reference pose, the source's axes and its units (step 2 of engine/retarget/maximal.py).

The reference pose is the rest pose when its posture is the target's, else the most
target-like frame of the motion; a posture unlike the target's raises ``ConversionError``.
From it the source's up axis and facing are snapped to a signed axis permutation, and the
unit is guessed from the leg length against the target skeleton's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from engine import quat
from engine.conventions import CENTIMETRE, CMU_UNIT, INCH
from engine.motion import Motion

from .skeleton import Skeleton, load_skeleton, skeleton_names
from .synonyms import SIDES, ConversionError

UNITS = (("m", 1.0), ("cm", CENTIMETRE), ("mm", 0.001), ("in", INCH), ("cmu", CMU_UNIT), ("dm", 0.1), ("ft", 0.3048))
POSTURE_TOLERANCE_DEG = 40.0
REST_TOLERANCE_DEG = 30.0


# =========================================================================== geometry


def _kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrix R minimising sum w |R src_i - dst_i|^2 (rows are vectors)."""
    w = np.ones(len(src)) if w is None else w
    H = (src * w[:, None]).T @ dst
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    return Vt.T @ np.diag([1.0, 1.0, d]) @ U.T


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    c = np.sum(a * b, axis=-1) / np.maximum(na * nb, 1e-12)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def _snap(R: np.ndarray) -> np.ndarray:
    """The signed axis permutation (a proper rotation) nearest to R."""
    P = np.zeros((3, 3))
    used_r, used_c = set(), set()
    for flat in np.argsort(-np.abs(R), axis=None):
        r, c = divmod(int(flat), 3)
        if r in used_r or c in used_c:
            continue
        P[r, c] = 1.0 if R[r, c] >= 0 else -1.0
        used_r.add(r)
        used_c.add(c)
    if np.linalg.det(P) < 0:  # mirrored: flip the least certain row
        r = min(range(3), key=lambda i: abs(R[i, np.nonzero(P[i])[0][0]]))
        P[r] *= -1.0
    return P


def _axis_name(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    return ("+" if v[i] > 0 else "-") + "XYZ"[i]


def _rotation_onto_y(axis: np.ndarray) -> np.ndarray:
    """A signed permutation taking the unit axis vector `axis` onto +Y, turning no more than needed."""
    y = np.array([0.0, 1.0, 0.0])
    if np.allclose(axis, y):
        return np.eye(3)
    if np.allclose(axis, -y):
        return np.diag([1.0, -1.0, -1.0])
    q = quat.between(axis, y)
    return np.round(quat.to_matrix(q))


def _unit_guess(leg_source: float, leg_target: float) -> tuple[str, float]:
    best = min(UNITS, key=lambda u: abs(math.log(max(leg_source * u[1], 1e-12) / leg_target)))
    return best


def _posture(pos: np.ndarray, ix: dict[str, int], top: str):
    """(spine, leg, across) vectors of poses (..., J, 3)."""
    spine = pos[..., ix[top], :] - pos[..., ix["Hips"], :]
    leg = 0.5 * (
        pos[..., ix["LeftFoot"], :]
        - pos[..., ix["LeftUpLeg"], :]
        + pos[..., ix["RightFoot"], :]
        - pos[..., ix["RightUpLeg"], :]
    )
    across = pos[..., ix["LeftUpLeg"], :] - pos[..., ix["RightUpLeg"], :]
    return spine, leg, across


@dataclass(frozen=True)
class _Reference:
    """The pose the rest-pose correction is taken from: the rest pose or a frame."""

    pos: np.ndarray  # (Js, 3) source joint positions
    end: np.ndarray  # (K, 3) End Site positions
    rot: np.ndarray | None  # (Js, 4) world rotations, None for the rest pose (identity)
    frame: int | None
    error: float  # posture error, degrees


def _choose_reference(motion: Motion, sk: Skeleton, ix: dict, tix: dict, rest, rest_end, top: str) -> _Reference:
    """The rest pose if its posture is the target's, else the most target-like frame."""
    t_sp, t_leg, _ = _posture(sk.rest_positions(), tix, top)
    t_angle = float(_angle_deg(t_sp, t_leg)) if top != "Hips" else 180.0

    def posture_error(pos):
        sp, leg, ac = _posture(pos, ix, top)
        if top == "Hips":
            return np.abs(_angle_deg(ac, leg) - 90.0)
        err = np.abs(_angle_deg(sp, leg) - t_angle)
        flat = np.linalg.norm(ac, axis=-1) < 0.05 * np.linalg.norm(leg, axis=-1)
        return np.where(flat, 180.0, err)

    ref = _Reference(rest, rest_end, None, None, float(posture_error(rest)))
    F = motion.num_frames
    if ref.error > REST_TOLERANCE_DEG and F > 0:
        frames = np.unique(np.linspace(0, F - 1, min(F, 64)).round().astype(int))
        errs = posture_error(motion.positions()[frames])
        k = int(np.argmin(errs))
        if errs[k] < ref.error:
            f = int(frames[k])
            end = motion.end_site_positions()[f] if len(motion.end_parents) else np.zeros((0, 3))
            ref = _Reference(motion.positions()[f], end, motion.global_rotations()[f], f, float(errs[k]))
    if ref.error > POSTURE_TOLERANCE_DEG:
        pos = ref.pos
        sp, leg, _ = _posture(pos, ix, top)
        angle = float(_angle_deg(sp, leg))
        hint = ""
        for other in skeleton_names():
            o = load_skeleton(other)
            if o.name != sk.name and top in o.names:
                o_ix = {n: i for i, n in enumerate(o.names)}
                o_sp, o_leg, _ = _posture(o.rest_positions(), o_ix, top)
                if abs(float(_angle_deg(o_sp, o_leg)) - angle) <= POSTURE_TOLERANCE_DEG:
                    hint += f"; it stands like the {o.kind} skeleton (avatar convert --skeleton {o.name})"
        raise ConversionError(
            f"the joints are named like a {sk.kind}'s but the posture is not: spine and legs are "
            f"{angle:.0f} degrees apart, skeleton {sk.name!r} has {t_angle:.0f}{hint}; not converting"
        )
    return ref


def _axis_change(ref: _Reference, sk: Skeleton, ix: dict, tix: dict, top: str):
    """(A, body): A the source -> canonical axis permutation; body the canonical rest -> source
    reference rotation of the pelvis (after A)."""
    s_sp, s_leg, s_ac = _posture(ref.pos, ix, top)
    t_sp, t_leg, t_ac = _posture(sk.rest_positions(), tix, top)
    src_v = np.stack([_unit(s_ac), _unit(s_sp), _unit(s_leg)])
    dst_v = np.stack([_unit(t_ac), _unit(t_sp), _unit(t_leg)])
    wts = np.array([1.0, 1.0 if top != "Hips" else 0.0, 1.0])
    R = _kabsch(src_v, dst_v, wts)  # source world -> canonical, in the reference pose
    if ref.frame is None:
        A = _snap(R)
    else:  # a frame's heading is the actor's, not the file's: only the up axis is fixed
        A = _rotation_onto_y(_snap(R).T @ np.array([0.0, 1.0, 0.0]))
    body = _kabsch(dst_v, src_v @ A.T, wts)
    return A, body


def _units(rest, trest, ix: dict, tix: dict, sk: Skeleton, notes: list[str]) -> tuple[str, float, float]:
    """(unit name, metres per unit, root scale = target leg / source leg)."""

    def leg_len(pos, names):
        return 0.5 * sum(
            np.linalg.norm(pos[names[S + "Leg"]] - pos[names[S + "UpLeg"]])
            + np.linalg.norm(pos[names[S + "Foot"]] - pos[names[S + "Leg"]])
            for S in SIDES
        )

    L_s = float(leg_len(rest, ix))
    L_t = float(leg_len(trest, tix))
    if not 1e-5 < L_t / max(L_s, 1e-300) < 1e5:  # 9 um .. 90 km legs: no unit makes that a body
        raise ConversionError(
            f"the legs are {L_s:.3g} units long, against {L_t:.2f} m on {sk.name}: no unit fits "
            "(a degenerate skeleton: are its leg OFFSETs zero?)"
        )
    unit, scale = _unit_guess(L_s, L_t)
    root_scale = L_t / max(L_s, 1e-12)
    if abs(math.log(max(L_s * scale, 1e-300) / L_t)) > math.log(1.6):
        notes.append(
            f"no common unit gives legs like the {sk.name} skeleton's ({L_t:.2f} m); unit taken from the leg-length "
            "ratio"
        )
        unit, scale = "?", root_scale
    # a unit that fits is information, not a warning: MappingReport.unit and .scale carry it
    return unit, scale, root_scale
