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
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from . import kinematics, quat
from .conventions import CENTIMETRE, CMU_UNIT, INCH
from .motion import Motion, rest_positions
from .resample import lerp_frames, resample_times, slerp_frames
from .skeleton import Skeleton, load_skeleton
from .synonyms import SIDES, detect_convention, normalise, role_of


class ConversionError(ValueError):
    """A motion that cannot be converted to the requested skeleton (no recognisable humanoid...)."""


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
LIMB_CORE = ("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand")
_UNSIDED_ROLES = {"Head", "HeadEnd"}
POSTURE_TOLERANCE_DEG = 40.0
REST_TOLERANCE_DEG = 30.0


# =========================================================================== names


@dataclass(frozen=True)
class JointMap:
    """Internal: target joint index -> source joint index (-1 none)."""

    source: np.ndarray
    convention: str
    notes: tuple[str, ...]


def _ancestor(parents, a: int, b: int) -> bool:
    """a is a strict ancestor of b."""
    p = int(parents[b])
    while p >= 0:
        if p == a:
            return True
        p = int(parents[p])
    return False


def _lca(parents, joints: list[int]) -> int:
    def chain(j):
        out = [j]
        while parents[out[-1]] >= 0:
            out.append(int(parents[out[-1]]))
        return out

    common = set(chain(joints[0]))
    for j in joints[1:]:
        common &= set(chain(j))
    return max(common, key=lambda k: len(chain(k)))


def _fit_chain(src: list[int], tgt: tuple[str, ...]) -> list[tuple[str, int]]:
    """Match a source chain onto a target chain by order, bottom first."""
    n, m = len(src), len(tgt)
    if n == 0 or m == 0:
        return []
    if n <= m:
        return list(zip(tgt[:n], src))
    idx = np.round(np.linspace(0, n - 1, m)).astype(int)
    return [(tgt[k], src[i]) for k, i in enumerate(idx)]


def map_joints(names, parents, skeleton: Skeleton) -> JointMap:
    """Map source joints onto the skeleton's canonical joints (names, then structure)."""
    names = list(names)
    parents = np.asarray(parents)
    J = len(names)
    depth = np.zeros(J, dtype=int)
    for j in range(J):
        depth[j] = 0 if parents[j] < 0 else depth[parents[j]] + 1
    convention = detect_convention(names)
    norms = [normalise(n) for n in names]
    roles = [role_of(n, convention) for n in norms]
    sides = [n.side for n in norms]
    for j, r in enumerate(roles):
        if r and not r.startswith("@") and r not in _UNSIDED_ROLES and not sides[j]:
            roles[j] = ""  # a sided role without a side says nothing
    kids: list[list[int]] = [[] for _ in range(J)]
    for j in range(J):
        if parents[j] >= 0:
            kids[parents[j]].append(j)

    def real_parent(j):
        p = int(parents[j])
        while p >= 0 and roles[p] in ("", "@skip"):
            p = int(parents[p])
        return p

    def below(j, wanted) -> bool:
        stack = list(kids[j])
        while stack:
            k = stack.pop()
            if roles[k] in wanted and sides[k] == sides[j]:
                return True
            stack.extend(kids[k])
        return False

    for j in range(J):  # parents first, so a parent's role is settled before its child's
        r = roles[j]
        if not r.startswith("?"):
            continue
        p = real_parent(j)
        prole = roles[p] if p >= 0 and sides[p] == sides[j] else ""
        if r == "?shoulder":
            roles[j] = "Arm" if prole == "Shoulder" else ("Shoulder" if below(j, {"Arm"}) else "Arm")
        elif r == "?hip":
            roles[j] = "HipJoint" if below(j, {"UpLeg"}) else "UpLeg"
        elif r == "?foot":
            roles[j] = "ToeBase" if prole == "Foot" else "Foot"
        elif r == "?hand":
            roles[j] = "HandMiddle1" if prole == "Hand" else "Hand"
    for j in range(J):
        if roles[j] == "ToeBase":
            p = real_parent(j)
            if p >= 0 and roles[p] == "ToeBase" and sides[p] == sides[j]:
                roles[j] = "ToeEnd"

    cand: dict[str, list[int]] = defaultdict(list)
    for j in sorted(range(J), key=lambda k: depth[k]):
        r = roles[j]
        if not r or r.startswith("@"):
            continue
        cand[r if r in _UNSIDED_ROLES else sides[j] + r].append(j)

    def pick(name, under=None, above=None):
        for j in cand.get(name, []):
            if under is not None and not _ancestor(parents, under, j):
                continue
            if above is not None and not _ancestor(parents, j, above):
                continue
            return j
        return None

    found: dict[str, int] = {}

    def put(name, j):
        if j is not None and skeleton.has(name) and j not in found.values():
            found[name] = j

    for S in SIDES:
        up = pick(S + "UpLeg")
        leg = pick(S + "Leg", under=up) if up is not None else None
        foot = pick(S + "Foot", under=leg) if leg is not None else None
        toe = pick(S + "ToeBase", under=foot) if foot is not None else None
        toe_end = pick(S + "ToeEnd", under=toe if toe is not None else foot) if foot is not None else None
        hip = pick(S + "HipJoint", above=up) if up is not None else None
        arm = pick(S + "Arm")
        fore = pick(S + "ForeArm", under=arm) if arm is not None else None
        hand = pick(S + "Hand", under=fore) if fore is not None else None
        collar = pick(S + "Shoulder", above=arm) if arm is not None else None
        for n, j in (("HipJoint", hip), ("UpLeg", up), ("Leg", leg), ("Foot", foot), ("ToeBase", toe), ("ToeEnd", toe_end),
                     ("Shoulder", collar), ("Arm", arm), ("ForeArm", fore), ("Hand", hand)):
            put(S + n, j)
        if hand is not None:
            for name in list(cand):
                if name.startswith(S + "Hand") and name != S + "Hand":
                    put(name, pick(name, under=hand))

    missing = [S + n for S in SIDES for n in LIMB_CORE if S + n not in found and skeleton.has(S + n)]
    if missing:
        raise ConversionError(
            f"no recognisable {skeleton.kind} for skeleton {skeleton.name!r} "
            f"(naming looks like {convention!r}); cannot find {', '.join(missing)}"
        )
    tops = [found.get(S + "Shoulder", found[S + "Arm"]) for S in SIDES]
    branch = _lca(parents, tops)
    hips = _lca(parents, [found["LeftUpLeg"], found["RightUpLeg"], branch])
    while parents[hips] >= 0 and roles[hips] != "@pelvis" and roles[parents[hips]] == "@pelvis":
        hips = int(parents[hips])
    limbs = {found[S + n] for S in SIDES for n in ("Arm", "UpLeg")} | {found.get(S + "Shoulder", -1) for S in SIDES}
    in_limb = np.zeros(J, dtype=bool)
    for j in range(J):
        in_limb[j] = j in limbs or (parents[j] >= 0 and in_limb[parents[j]])

    def body(j):
        return _ancestor(parents, hips, j) and not in_limb[j]

    head = next((j for j in cand.get("Head", []) if body(j)), None)
    if head is None:
        necks = [j for j in range(J) if roles[j] == "@neck" and body(j)]
        top = max(necks, key=lambda k: depth[k]) if necks else branch
    else:
        top = head
    path = []
    k = top
    while k != hips and k >= 0:
        path.append(k)
        k = int(parents[k])
    if k != hips:  # the head is not above the pelvis: give up on the spine
        path = []
    path.reverse()
    path = [j for j in path if j != head and roles[j] in ("", "@spine", "@neck")]
    first_neck = next((i for i, j in enumerate(path) if roles[j] == "@neck"), len(path))
    if hips not in found.values():
        found[skeleton.names[0]] = hips
    for chain, src in (("spine", path[:first_neck]), ("neck", path[first_neck:])):
        for name, j in _fit_chain(src, skeleton.chains.get(chain, ())):
            put(name, j)
    tails = [j for j in sorted(range(J), key=lambda k: depth[k]) if roles[j] == "@tail"]
    tail_chain = [j for i, j in enumerate(tails) if i == 0 or _ancestor(parents, tails[i - 1], j)]
    for name, j in _fit_chain(tail_chain, skeleton.chains.get("tail", ())):
        put(name, j)
    if head is not None:
        put("Head", head)
        put("HeadEnd", pick("HeadEnd", under=head))
        for S in SIDES:
            put(S + "Eye", pick(S + "Eye", under=head))

    source = np.full(skeleton.num_joints, -1, dtype=np.int64)
    for name, j in found.items():
        source[skeleton.index(name)] = j
    return JointMap(source=source, convention=convention, notes=())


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


def convert(motion: Motion, skeleton: str | Skeleton = "human", fps: float | None = None) -> tuple[Motion, MappingReport]:
    """The motion on `skeleton` (canonical names, +Y up, +Z forward, metres) and how it was mapped."""
    sk = skeleton if isinstance(skeleton, Skeleton) else load_skeleton(skeleton)
    jm = map_joints(motion.names, motion.parents, sk)
    tsrc = jm.source
    ix = {n: int(tsrc[i]) for i, n in enumerate(sk.names) if tsrc[i] >= 0}
    tix = {n: i for i, n in enumerate(sk.names)}
    notes: list[str] = []
    F, Js, Jt = motion.num_frames, motion.num_joints, sk.num_joints

    rest = rest_positions(motion.offsets, motion.parents)
    rest_end = rest[motion.end_parents] + motion.end_offsets if len(motion.end_parents) else np.zeros((0, 3))
    size = max(float(motion.size), 1e-9)
    eps = 1e-6 * size
    trest = sk.rest_positions()

    # ---- posture, reference pose, axes --------------------------------------------------
    top = next((n for n in ("Head", "Neck1", "Neck", "Spine3", "Spine2", "Spine1", "Spine") if n in ix and n in tix), None)
    if top is None:
        top = "Hips"
    t_sp, t_leg, t_ac = _posture(trest, tix, top)
    t_angle = float(_angle_deg(t_sp, t_leg)) if top != "Hips" else 180.0

    def posture_error(pos):
        sp, leg, ac = _posture(pos, ix, top)
        if top == "Hips":
            return np.abs(_angle_deg(ac, leg) - 90.0)
        err = np.abs(_angle_deg(sp, leg) - t_angle)
        flat = np.linalg.norm(ac, axis=-1) < 0.05 * np.linalg.norm(leg, axis=-1)
        return np.where(flat, 180.0, err)

    rest_err = float(posture_error(rest))
    ref_frame = None
    if rest_err > REST_TOLERANCE_DEG and F > 0:
        gpos_all = motion.positions()
        frames = np.unique(np.linspace(0, F - 1, min(F, 64)).round().astype(int))
        errs = posture_error(gpos_all[frames])
        k = int(np.argmin(errs))
        if errs[k] < rest_err:
            ref_frame, ref_err = int(frames[k]), float(errs[k])
    best_err = rest_err if ref_frame is None else ref_err
    if best_err > POSTURE_TOLERANCE_DEG:
        raise ConversionError(
            f"the skeleton's joints are named like a {sk.kind} ({jm.convention!r}) but its posture is not "
            f"(spine-to-leg angle off by {best_err:.0f} degrees from skeleton {sk.name!r}): not converting"
        )
    if ref_frame is None:
        ref_pos = rest
        ref_end = rest_end
        ref_rot = None
        reference = "rest"
    else:
        ref_pos = motion.positions()[ref_frame]
        ref_end = motion.end_site_positions()[ref_frame] if len(motion.end_parents) else np.zeros((0, 3))
        ref_rot = motion.global_rotations()[ref_frame]
        reference = f"frame {ref_frame}"
        notes.append(f"the rest pose is not a usable {sk.kind} pose; rest-pose correction taken from frame {ref_frame}")
    s_sp, s_leg, s_ac = _posture(ref_pos, ix, top)
    src_v = np.stack([_unit(s_ac), _unit(s_sp), _unit(s_leg)])
    dst_v = np.stack([_unit(t_ac), _unit(t_sp), _unit(t_leg)])
    wts = np.array([1.0, 1.0 if top != "Hips" else 0.0, 1.0])
    R = _kabsch(src_v, dst_v, wts)  # source world -> canonical, in the reference pose
    if ref_frame is None:
        A = _snap(R)
    else:
        A = _rotation_onto_y(_snap(R).T @ np.array([0.0, 1.0, 0.0]))
    up_axis = _axis_name(A.T @ np.array([0.0, 1.0, 0.0]))
    if up_axis != "+Y":
        notes.append(f"source is {up_axis}-up; turned to +Y up")
    qA = quat.from_matrix(A)
    toes = [(ix[S + "Foot"], ix[S + "ToeBase"]) for S in SIDES if S + "ToeBase" in ix]
    if ref_frame is None and toes and all((A @ (ref_pos[t] - ref_pos[f]))[2] < 0 for f, t in toes) and sk.kind == "biped":
        notes.append("the toes point backwards after the axis change: the file's left/right labels may be swapped")

    # ---- units, root scale ------------------------------------------------------------------
    def leg_len(pos, names):
        return 0.5 * sum(
            np.linalg.norm(pos[names[S + "Leg"]] - pos[names[S + "UpLeg"]]) + np.linalg.norm(pos[names[S + "Foot"]] - pos[names[S + "Leg"]])
            for S in SIDES
        )

    L_s = float(leg_len(rest, ix))
    L_t = float(leg_len(trest, tix))
    unit, scale = _unit_guess(L_s, L_t)
    root_scale = L_t / max(L_s, 1e-12)
    if abs(math.log(L_s * scale / L_t)) > math.log(1.6):
        notes.append(f"no common unit gives legs like the {sk.name} skeleton's ({L_t:.2f} m); unit taken from the leg-length ratio")
        unit, scale = "?", root_scale
    elif unit != "m":
        notes.append(f"units look like {unit} ({scale:.6g} m per unit)")

    # ---- aims ----------------------------------------------------------------------------------
    mapped = set(int(s) for s in tsrc if s >= 0)
    aims: dict[int, tuple[np.ndarray, tuple[str, int]]] = {}
    for j in range(Jt):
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

    def ref_point(pt):
        return ref_pos[pt[1]] if pt[0] == "joint" else ref_end[pt[1]]

    # ---- constant corrections from the reference pose ------------------------------------------
    ref_q = np.broadcast_to(qA, (Js, 4)) if ref_rot is None else quat.mul(qA, ref_rot)
    ref_pos_c = ref_pos @ A.T
    ref_end_c = ref_end @ A.T if len(ref_end) else ref_end
    body = _kabsch(dst_v, np.stack([A @ v for v in src_v]), wts)  # canonical rest -> source reference body
    T = np.empty((Jt, 4))
    for j in range(Jt):
        p = int(sk.parents[j])
        if p < 0:
            T[j] = quat.from_matrix(body)
            continue
        T[j] = T[p]
        if j in aims:
            v, pt = aims[j]
            d = (ref_point(pt) @ A.T) - ref_pos_c[tsrc[j]]
            T[j] = quat.mul(T[p], quat.between(v, quat.rotate(quat.conj(T[p]), d)))
    del ref_end_c
    C = np.zeros((Jt, 4))
    for j in range(Jt):
        if tsrc[j] >= 0:
            C[j] = quat.mul(quat.conj(ref_q[tsrc[j]]), T[j])

    # ---- every frame: all mapped joints at once ------------------------------------------------
    # Worked in the source's axes (W_src = Q * C, fixed by the shortest arc onto the source
    # bone); the axis change qA cancels in every local but the root's.
    grot = motion.global_rotations()
    gpos = motion.positions()
    M = np.nonzero(tsrc >= 0)[0]
    S = tsrc[M]
    # A bone that is rigid in its source joint's frame (its tip a direct child with a fixed
    # offset, or an End Site of the joint) points along the source bone through C alone; the
    # others (through twist joints, helpers, moving translations) get the per-frame fix.
    trans = motion.translations
    bent: list[tuple[int, int, tuple[str, int]]] = []  # (slot, target joint, tip)
    for i, j in enumerate(M.tolist()):
        if j not in aims:
            continue
        pt = aims[j][1]
        s_j = int(tsrc[j])
        if pt[0] == "joint":
            rigid = int(motion.parents[pt[1]]) == s_j and (trans is None or np.ptp(trans[:, pt[1]], axis=0).max() <= eps)
        else:
            rigid = int(motion.end_parents[pt[1]]) == s_j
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
    # each target joint's parent world rotation: its nearest mapped ancestor's
    slot = np.full(Jt, -1)
    slot[M] = np.arange(len(M))
    eff = np.empty(Jt, dtype=int)
    for j in range(Jt):
        eff[j] = slot[j] if slot[j] >= 0 else eff[sk.parents[j]]
    parent_slot = np.array([eff[sk.parents[j]] if sk.parents[j] >= 0 else -1 for j in M.tolist()])
    nonroot = parent_slot >= 0
    wp = tuple(c[:, np.maximum(parent_slot, 0)] for c in w)
    wp = (wp[0], -wp[1], -wp[2], -wp[3])
    lm = np.stack(_cmul(wp, w), axis=-1)
    lm[:, ~nonroot] = quat.mul(qA, np.stack(w, axis=-1)[:, ~nonroot])
    lm = quat.unroll(lm / np.linalg.norm(lm, axis=-1, keepdims=True), axis=0)
    root = root_scale * (gpos[:, ix[sk.names[0]]] @ A.T)
    frame_time = motion.frame_time
    if fps is not None and F > 0 and abs(1.0 / float(fps) - frame_time) >= 1e-12:
        # resample the mapped joints only: the others stay the identity
        u = resample_times(F, frame_time, float(fps))
        lm, root, frame_time = slerp_frames(lm, u), lerp_frames(root, u), 1.0 / float(fps)
    elif fps is not None:
        resample_times(F, frame_time, float(fps))  # validates fps
        frame_time = 1.0 / float(fps)
    local = np.zeros((lm.shape[0], Jt, 4))
    local[..., 0] = 1.0
    local[:, M] = lm

    if F > 0:  # where the source's ground is, for a person reading the notes (nothing is moved)
        feet = [ix[n] for n in ("LeftToeBase", "RightToeBase", "LeftFoot", "RightFoot") if n in ix]
        low = np.median(np.min((gpos[:, feet] @ A.T)[..., 1], axis=1)) * root_scale
        if not -0.1 <= low <= 0.3:
            notes.append(f"the feet are about {low:+.2f} m from y = 0 (the source's ground is elsewhere); left as it is")

    # ---- report -------------------------------------------------------------------------------
    mapping = {motion.names[int(tsrc[j])]: sk.names[j] for j in range(Jt) if tsrc[j] >= 0}
    unmapped = tuple(n for i, n in enumerate(motion.names) if i not in mapped)
    missing = tuple(sk.names[j] for j in range(Jt) if tsrc[j] < 0)
    if unmapped:
        notes.append(f"{len(unmapped)} source joint(s) not mapped: {', '.join(unmapped[:8])}{' ...' if len(unmapped) > 8 else ''}")

    def pt_name(pt):
        if pt[0] == "joint":
            return motion.names[pt[1]]
        return f"{motion.names[int(motion.end_parents[pt[1]])]}/End Site"

    report = MappingReport(
        mapping=mapping,
        unmapped=unmapped,
        convention=jm.convention,
        scale=float(scale),
        up_axis=up_axis,
        warnings=tuple(notes),
        skeleton=sk.name,
        unit=unit,
        root_scale=float(root_scale),
        axes=tuple(tuple(float(x) for x in row) for row in A),
        reference=reference,
        aims={sk.names[j]: pt_name(pt) for j, (v, pt) in aims.items()},
        missing=missing,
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
