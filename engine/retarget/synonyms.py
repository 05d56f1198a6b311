"""The structural mapper: a rig's joint names onto a skeleton's roles, for the naming
conventions in the wild. Names are normalised and looked up in engine/retarget/joint_names.py
(``normalise``, ``role_of``: what a role is, and the ambiguous roles resolved here from the
hierarchy: a Biovision ``LeftShoulder`` is an upper arm, a Mixamo one a collar; an SMPL
``L_Foot`` is a toe).

Conventions covered: HumanIK/Mixamo, CMU (cgspeed BVH and ASF names),
Biovision, DAZ/Poser, 3ds Max Biped, Motion Analysis, Bandai Namco, SMPL,
Second Life, MakeHuman (and Unreal's mannequin names on the way).

``map_joints(names, parents, skeleton)`` puts it together: roles, then the
hierarchy confirms them (limb chains must nest; the pelvis is the common
ancestor of thighs and collars; spine and neck joints are matched by chain
order, not by name). It raises ``ConversionError`` when no body is found.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from engine.errors import AvatarError

from .joint_names import (
    FINGERS,
    GENERIC,
    SIDES,
    SPECIFIC,
    Normal,
    detect_convention,
    normalise,
    role_of,
)
from .skeleton import Skeleton

#: the joints every humanoid must have, per side
LIMB_CORE = ("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand")
_UNSIDED_ROLES = {"Head", "HeadEnd"}


class ConversionError(AvatarError, ValueError):
    """A motion that cannot be converted to the requested skeleton (no recognisable humanoid,
    or the posture of another kind of body). Exported as engine.ConversionError."""


# --------------------------------------------------------------------------- structure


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
        return list(zip(tgt[:n], src, strict=True))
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
        for n, limb in (
            ("HipJoint", hip),
            ("UpLeg", up),
            ("Leg", leg),
            ("Foot", foot),
            ("ToeBase", toe),
            ("ToeEnd", toe_end),
            ("Shoulder", collar),
            ("Arm", arm),
            ("ForeArm", fore),
            ("Hand", hand),
        ):
            put(S + n, limb)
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


__all__ = [
    "Normal",
    "normalise",
    "role_of",
    "detect_convention",
    "map_joints",
    "JointMap",
    "ConversionError",
    "GENERIC",
    "SPECIFIC",
    "FINGERS",
    "SIDES",
    "LIMB_CORE",
]
