"""Convert any BVH Motion to one target skeleton (engine/skeletons/human.toml).

Three steps, each exact where it can be:

1. *Names*: every source joint is normalised and looked up in the synonym
   tables (engine/synonyms.py), then confirmed by structure: limb joints by
   their chain (a thigh above a shin above a foot), the spine and neck by
   chain order, not by name; ambiguous names (``LeftShoulder``, ``LeftHip``,
   ``L_Foot``) from their parents and children. A skeleton without two arms,
   two legs and a pelvis joining them, or whose posture is not the target's
   (a quadruped given to the human skeleton), raises ``ConversionError``.
2. *Axes and units*: the source's up axis and facing are found from a
   reference pose (its rest pose, or a frame of the motion when the rest pose
   is degenerate, as in Bandai Namco files where every bone lies along +X) and
   snapped to a signed axis permutation ``A``; the root trajectory is scaled
   by the target/source leg-length ratio so the feet do not slide.
3. *Rotations*: for each mapped target joint, world rotation
   ``W = fix(f) * A * Q_source(f) * C``. ``C`` is constant: it takes the
   target's rest bone onto the source bone in the reference pose with no twist
   relative to the parent, which keeps twist sensible where the source rest
   pose leaves it undetermined. ``fix(f)`` is the shortest-arc rotation that
   makes the target bone point exactly along the source bone (joint position
   to joint position) on every frame; it would be the identity up to rounding
   when the source bone is rigid (so it is computed only for the others), and
   absorbs source joints the target lacks (twist bones, helpers). Joints the source lacks take the identity.
   Locals are ``inv(W_parent) * W``. The per-frame work is a few array operations on
   (frames x mapped joints); Python loops run over joints only, outside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import kinematics, quat
from .conventions import CENTIMETRE, CMU_UNIT, INCH
from .motion import Motion, rest_positions
from .resample import lerp_frames, resample_times, slerp_frames
from .skeleton import Skeleton, load_skeleton, skeleton_names
from .synonyms import SIDES, ConversionError, map_joints


@dataclass(frozen=True)
class MappingReport:
    """How a source skeleton was mapped onto the target.

    mapping     source joint name -> canonical joint name
    unmapped    source joints that map to nothing (their motion is absorbed by the mapped ones)
    convention  detected naming convention ("cmu", "mixamo", "biovision", "daz", "bandai",
                "smpl", "secondlife", "3dsmax", "makehuman", "cmu-asf", "motionanalysis", "unknown")
    scale       metres per source unit (the detected unit)
    up_axis     the source axis that became +Y ("+Y", "+Z", ...)
    warnings    notes for a person
    skeleton    target skeleton name
    unit        name of the detected unit ("m", "cm", "in", "cmu", ...)
    root_scale  factor applied to the root trajectory (target / source leg length)
    axes        3x3 rotation, source world -> canonical world (rows)
    reference   "rest" or "frame N": the pose the rest-pose correction was taken from
    aims        canonical joint -> the source point its bone is aimed at: a joint name,
                or "NAME/End Site" (the first End Site of joint NAME)
    missing     canonical joints the source lacks (they take the identity)
    """

    mapping: dict[str, str]
    unmapped: tuple[str, ...]
    convention: str
    scale: float
    up_axis: str
    warnings: tuple[str, ...]
    skeleton: str = "human"
    unit: str = "m"
    root_scale: float = 1.0
    axes: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    reference: str = "rest"
    aims: dict[str, str] = field(default_factory=dict)
    missing: tuple[str, ...] = ()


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
    leg = 0.5 * (pos[..., ix["LeftFoot"], :] - pos[..., ix["LeftUpLeg"], :] + pos[..., ix["RightFoot"], :] - pos[..., ix["RightUpLeg"], :])
    across = pos[..., ix["LeftUpLeg"], :] - pos[..., ix["RightUpLeg"], :]
    return spine, leg, across


# ---- component-major quaternion arithmetic for the per-frame work (tuples of (F, M) arrays)


def _cmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _ccross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _crotate(q, v):
    u = q[1:]
    t = tuple(2.0 * c for c in _ccross(u, v))
    c = _ccross(u, t)
    return tuple(v[i] + q[0] * t[i] + c[i] for i in range(3))


def _cbetween(u, v):
    """Shortest-arc rotation taking u onto v; the identity where either is zero."""
    n = np.sqrt((u[0] ** 2 + u[1] ** 2 + u[2] ** 2) * (v[0] ** 2 + v[1] ** 2 + v[2] ** 2))
    dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
    ax = _ccross(u, v)
    zero = n < 1e-300
    safe = np.where(zero, 1.0, n)
    w = np.where(zero, 2.0, 1.0 + dot / safe)
    ax = tuple(np.where(zero, 0.0, a / safe) for a in ax)
    opposite = w < 1e-12
    if np.any(opposite):  # half turn: about any axis perpendicular to u
        uu = np.stack(u, axis=-1)[opposite]
        perp = np.cross(uu, np.array([1.0, 0.0, 0.0]))
        alt = np.cross(uu, np.array([0.0, 1.0, 0.0]))
        perp = np.where(np.linalg.norm(perp, axis=-1, keepdims=True) < 1e-6 * np.linalg.norm(uu, axis=-1, keepdims=True), alt, perp)
        w = np.where(opposite, 0.0, w)
        ax = list(ax)
        for i in range(3):
            ax[i] = ax[i].copy()
            ax[i][opposite] = perp[:, i]
    norm = np.sqrt(w * w + ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
    return (w / norm, ax[0] / norm, ax[1] / norm, ax[2] / norm)


def _continuation(motion: Motion, s: int, mapped: set[int], rest: np.ndarray, rest_end: np.ndarray, eps: float):
    """The point a source joint's bone runs to when the target's aim child is unmapped."""
    j = s
    for _ in range(8):
        kids = [c for c in motion.children[j] if c not in mapped or j != s]
        ends = [k for k, p in enumerate(motion.end_parents.tolist()) if p == j]
        pts = [("joint", c) for c in kids if np.linalg.norm(rest[c] - rest[s]) > eps]
        pts += [("end", k) for k in ends if np.linalg.norm(rest_end[k] - rest[s]) > eps]
        if len(pts) == 1:
            return pts[0]
        if pts or len(kids) != 1:
            return None
        j = kids[0]  # a zero-length joint (CMU's LeftFingerBase): look one further
    return None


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
                    hint += f"; it stands like the {o.kind} skeleton: try skeleton={o.name!r}"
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
            np.linalg.norm(pos[names[S + "Leg"]] - pos[names[S + "UpLeg"]]) + np.linalg.norm(pos[names[S + "Foot"]] - pos[names[S + "Leg"]])
            for S in SIDES
        )

    L_s = float(leg_len(rest, ix))
    L_t = float(leg_len(trest, tix))
    unit, scale = _unit_guess(L_s, L_t)
    root_scale = L_t / max(L_s, 1e-12)
    if abs(math.log(max(L_s * scale, 1e-300) / L_t)) > math.log(1.6):
        notes.append(f"no common unit gives legs like the {sk.name} skeleton's ({L_t:.2f} m); unit taken from the leg-length ratio")
        unit, scale = "?", root_scale
    elif unit != "m":
        notes.append(f"units look like {unit} ({scale:.6g} m per unit)")
    return unit, scale, root_scale


def _find_aims(motion: Motion, sk: Skeleton, tsrc, rest, rest_end, eps):
    """Target joint -> (rest bone vector in its own frame, source tip ("joint"|"end", index)).

    The tip is the source joint of the next mapped target joint along the aim chain (the
    vector then sums the offsets of unmapped joints in between, which take the identity);
    else the source joint's own continuation. Zero-length source bones get no aim."""
    mapped = set(int(s) for s in tsrc if s >= 0)
    aims: dict[int, tuple[np.ndarray, tuple[str, int]]] = {}
    for j in range(sk.num_joints):
        s = int(tsrc[j])
        if s < 0 or sk.parents[j] < 0:
            continue
        k = int(sk.aims[j])
        first = k
        v = np.zeros(3)
        pt = None
        while k >= 0:
            v = v + sk.offsets[k]
            if tsrc[k] >= 0:
                pt = ("joint", int(tsrc[k]))
                break
            k = int(sk.aims[k])
        if pt is None and first >= 0:
            v = sk.offsets[first]
            pt = _continuation(motion, s, mapped, rest, rest_end, eps)
        if pt is None or np.linalg.norm(v) < 1e-9:
            continue
        p_rest = rest[pt[1]] if pt[0] == "joint" else rest_end[pt[1]]
        if np.linalg.norm(p_rest - rest[s]) <= eps:
            continue  # zero-length source bone: its direction is undefined
        aims[j] = (v, pt)
    return aims


def _corrections(sk: Skeleton, tsrc, aims, ref: _Reference, A, body) -> np.ndarray:
    """(Jt, 4) constant C_j = Q_s(ref)^-1 * T_j, T_j the target's world rotation in the
    reference pose: the parent's, turned by the shortest arc onto the source bone (no twist)."""
    qA = quat.from_matrix(A)
    ref_q = np.broadcast_to(qA, (len(ref.pos), 4)) if ref.rot is None else quat.mul(qA, ref.rot)
    pos_c = ref.pos @ A.T
    end_c = ref.end @ A.T if len(ref.end) else ref.end
    T = np.empty((sk.num_joints, 4))
    C = np.zeros((sk.num_joints, 4))
    for j in range(sk.num_joints):
        p = int(sk.parents[j])
        if p < 0:
            T[j] = quat.from_matrix(body)
        else:
            T[j] = T[p]
            if j in aims:
                v, pt = aims[j]
                d = (pos_c[pt[1]] if pt[0] == "joint" else end_c[pt[1]]) - pos_c[tsrc[j]]
                T[j] = quat.mul(T[p], quat.between(v, quat.rotate(quat.conj(T[p]), d)))
        if tsrc[j] >= 0:
            C[j] = quat.mul(quat.conj(ref_q[tsrc[j]]), T[j])
    return C


def _solve_locals(motion: Motion, sk: Skeleton, tsrc, aims, C, A, eps) -> tuple[np.ndarray, np.ndarray]:
    """(M,) mapped target joints and their local rotations (F, M, 4), every frame at once.

    Worked in the source's axes (W = Q_s * C, fixed by the shortest arc onto the source bone
    where the bone is not rigid in its source joint); A cancels in every local but the root's."""
    F = motion.num_frames
    grot = motion.global_rotations()
    gpos = motion.positions()
    M = np.nonzero(tsrc >= 0)[0]
    S = tsrc[M]
    trans = motion.translations
    bent: list[tuple[int, int, tuple[str, int]]] = []  # (slot, target joint, tip)
    for i, j in enumerate(M.tolist()):
        if j not in aims:
            continue
        pt = aims[j][1]
        if pt[0] == "joint":
            c = pt[1]
            rigid = int(motion.parents[c]) == int(tsrc[j]) and (
                trans is None or (np.ptp(trans[:, c], axis=0).max() <= eps and np.abs(trans[0, c] - motion.offsets[c]).max() <= eps)
            )
        else:
            rigid = int(motion.end_parents[pt[1]]) == int(tsrc[j])
        if not rigid:
            bent.append((i, j, pt))
    Q = tuple(np.ascontiguousarray(c) for c in np.moveaxis(grot[:, S], -1, 0))  # component-major: four (F, M) arrays
    w = _cmul(Q, tuple(C[M].T))
    if bent:
        b = np.array([i for i, _, _ in bent])
        tip = np.empty((F, len(bent), 3))
        for k, (i, j, pt) in enumerate(bent):
            if pt[0] == "joint":
                tip[:, k] = gpos[:, pt[1]]
            else:
                ep = int(motion.end_parents[pt[1]])
                tip[:, k] = gpos[:, ep] + kinematics.rotate_fast(grot[:, ep], np.broadcast_to(motion.end_offsets[pt[1]], (F, 3)))
        wb = tuple(c[:, b] for c in w)
        u = _crotate(wb, tuple(np.array([aims[j][0] for _, j, _ in bent]).T))
        d = tuple(np.moveaxis(tip - gpos[:, S[b]], -1, 0))
        wb = _cmul(_cbetween(u, d), wb)
        for c, cb in zip(w, wb):
            c[:, b] = cb
    # each target joint's parent world rotation is its nearest mapped ancestor's
    slot = np.full(sk.num_joints, -1)
    slot[M] = np.arange(len(M))
    eff = np.empty(sk.num_joints, dtype=int)
    for j in range(sk.num_joints):
        eff[j] = slot[j] if slot[j] >= 0 else eff[sk.parents[j]]
    parent_slot = np.array([eff[sk.parents[j]] if sk.parents[j] >= 0 else -1 for j in M.tolist()])
    nonroot = parent_slot >= 0
    wp = tuple(c[:, np.maximum(parent_slot, 0)] for c in w)
    lm = np.stack(_cmul((wp[0], -wp[1], -wp[2], -wp[3]), w), axis=-1)
    lm[:, ~nonroot] = quat.mul(quat.from_matrix(A), np.stack(w, axis=-1)[:, ~nonroot])
    return M, quat.unroll(lm / np.linalg.norm(lm, axis=-1, keepdims=True), axis=0)


def convert(motion: Motion, skeleton: str | Skeleton = "human", fps: float | None = None) -> tuple[Motion, MappingReport]:
    """The motion on `skeleton` (canonical names, +Y up, +Z forward, metres) and how it was mapped.

    Raises ConversionError when the source has no recognisable body of the skeleton's kind."""
    sk = skeleton if isinstance(skeleton, Skeleton) else load_skeleton(skeleton)
    jm = map_joints(motion.names, motion.parents, sk)
    tsrc = jm.source
    ix = {n: int(tsrc[i]) for i, n in enumerate(sk.names) if tsrc[i] >= 0}
    tix = {n: i for i, n in enumerate(sk.names)}
    notes: list[str] = []
    F, Jt = motion.num_frames, sk.num_joints
    rest = rest_positions(motion.offsets, motion.parents)
    rest_end = rest[motion.end_parents] + motion.end_offsets if len(motion.end_parents) else np.zeros((0, 3))
    eps = 1e-6 * max(float(motion.size), 1e-9)

    top = next((n for n in ("Head", "Neck1", "Neck", "Spine3", "Spine2", "Spine1", "Spine") if n in ix and n in tix), "Hips")
    try:
        ref = _choose_reference(motion, sk, ix, tix, rest, rest_end, top)
    except ConversionError as exc:
        raise ConversionError(f"{exc} (naming looks like {jm.convention!r})") from None
    if ref.frame is not None:
        notes.append(f"the rest pose is not a usable {sk.kind} pose; rest-pose correction taken from frame {ref.frame}")
    A, body = _axis_change(ref, sk, ix, tix, top)
    up_axis = _axis_name(A.T @ np.array([0.0, 1.0, 0.0]))
    if up_axis != "+Y":
        notes.append(f"source is {up_axis}-up; turned to +Y up")
    toes = [(ix[S + "Foot"], ix[S + "ToeBase"]) for S in SIDES if S + "ToeBase" in ix]
    if ref.frame is None and toes and sk.kind == "biped" and all((A @ (ref.pos[t] - ref.pos[f]))[2] < 0 for f, t in toes):
        notes.append("the toes point backwards after the axis change: the file's left/right labels may be swapped")
    unit, scale, root_scale = _units(rest, sk.rest_positions(), ix, tix, sk, notes)

    aims = _find_aims(motion, sk, tsrc, rest, rest_end, eps)
    C = _corrections(sk, tsrc, aims, ref, A, body)
    M, lm = _solve_locals(motion, sk, tsrc, aims, C, A, eps)
    gpos = motion.positions()
    root = root_scale * (gpos[:, ix[sk.names[0]]] @ A.T)
    frame_time = motion.frame_time
    if fps is not None:
        fps = float(fps)
        u = resample_times(F, frame_time, fps)  # validates fps
        if F > 0 and abs(1.0 / fps - frame_time) >= 1e-12:  # the mapped joints only: the others stay identity
            lm, root = slerp_frames(lm, u), lerp_frames(root, u)
        frame_time = 1.0 / fps
    local = np.zeros((lm.shape[0], Jt, 4))
    local[..., 0] = 1.0
    local[:, M] = lm

    if F > 0:  # where the source's ground is, for a person reading the notes (nothing is moved)
        feet = [ix[n] for n in ("LeftToeBase", "RightToeBase", "LeftFoot", "RightFoot") if n in ix]
        low = np.median(np.min((gpos[:, feet] @ A.T)[..., 1], axis=1)) * root_scale
        if not -0.1 <= low <= 0.3:
            notes.append(f"the feet are about {low:+.2f} m from y = 0 (the source's ground is elsewhere); left as it is")
    mapped = set(ix.values())
    unmapped = tuple(n for i, n in enumerate(motion.names) if i not in mapped)
    if unmapped:
        notes.append(f"{len(unmapped)} source joint(s) not mapped: {', '.join(unmapped[:8])}{' ...' if len(unmapped) > 8 else ''}")

    def pt_name(pt):
        if pt[0] == "joint":
            return motion.names[pt[1]]
        p = int(motion.end_parents[pt[1]])
        nth = int(np.sum(motion.end_parents[: pt[1]] == p))
        return f"{motion.names[p]}/End Site" + (f" {nth}" if nth else "")

    report = MappingReport(
        mapping={motion.names[s]: n for n, s in ix.items()},
        unmapped=unmapped,
        convention=jm.convention,
        scale=float(scale),
        up_axis=up_axis,
        warnings=tuple(notes),
        skeleton=sk.name,
        unit=unit,
        root_scale=float(root_scale),
        axes=tuple(tuple(float(x) for x in row) for row in A),
        reference="rest" if ref.frame is None else f"frame {ref.frame}",
        aims={sk.names[j]: pt_name(pt) for j, (_, pt) in aims.items()},
        missing=tuple(n for n in sk.names if n not in ix),
    )
    out = Motion(
        names=sk.names,
        parents=sk.parents,
        offsets=sk.offsets,
        channels=sk.channels(),
        rotations=local,
        root=root,
        frame_time=frame_time,
        warnings=motion.warnings + tuple(f"convert: {n}" for n in notes),
    )
    return out, report


def to_maximal(motion: Motion, skeleton: str | Skeleton = "human", fps: float | None = None) -> Motion:
    """The motion on the maximal skeleton; the mapping notes are in ``.warnings``."""
    return convert(motion, skeleton=skeleton, fps=fps)[0]


__all__ = ["ConversionError", "MappingReport", "convert", "to_maximal", "map_joints"]
