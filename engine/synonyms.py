"""Joint-name normalisation and synonym tables for the naming conventions in the wild.

``normalise("mixamorig7:LeftForeArm")`` -> ``Normal(side="Left", key="forearm")``:
namespaces (``mixamorig:``), rig prefixes (``Bip01``, ``BN_``, ``joint_``), case,
separators and side tokens (Left/Right, L/R, l/r, _L, .L, mCollarLeft) are
stripped. ``role_of`` then looks the key up: a *role* is a canonical joint
name without its side ("ForeArm"), a class for joints matched by chain order
("@spine", "@neck", "@tail"), "@pelvis", "@skip" for helpers that must never
be mapped, or an ambiguous role ("?shoulder", "?hip", "?foot", "?hand") that
engine.retarget resolves from the hierarchy (a Biovision ``LeftShoulder`` is
an upper arm, a Mixamo one a collar; an SMPL ``L_Foot`` is a toe).

Conventions covered: HumanIK/Mixamo, CMU (cgspeed BVH and ASF names),
Biovision, DAZ/Poser, 3ds Max Biped, Motion Analysis, Bandai Namco, SMPL,
Second Life, MakeHuman (and Unreal's mannequin names on the way).

``map_joints(names, parents, skeleton)`` puts it together: roles, then the
hierarchy confirms them (limb chains must nest; the pelvis is the common
ancestor of thighs and collars; spine and neck joints are matched by chain
order, not by name). It raises ``ConversionError`` when no body is found.
"""

from __future__ import annotations

import re
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from .skeleton import Skeleton

SIDES = ("Left", "Right")

FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")
#: the joints every humanoid must have, per side
LIMB_CORE = ("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand")
_UNSIDED_ROLES = {"Head", "HeadEnd"}


class ConversionError(ValueError):
    """A motion that cannot be converted to the requested skeleton (no recognisable humanoid,
    or the posture of another kind of body). Exported as engine.ConversionError."""

# --------------------------------------------------------------------------- tables

#: key -> role, shared by every convention
GENERIC: dict[str, str] = {
    # arms
    "collar": "Shoulder", "clavicle": "Shoulder", "clav": "Shoulder", "collarbone": "Shoulder",
    "shoulder": "?shoulder",
    "arm": "Arm", "upperarm": "Arm", "uparm": "Arm", "humerus": "Arm", "shldr": "Arm", "bicep": "Arm",
    "upperarm01": "Arm",
    "forearm": "ForeArm", "lowerarm": "ForeArm", "lowarm": "ForeArm", "loarm": "ForeArm", "radius": "ForeArm",
    "elbow": "ForeArm", "lowerarm01": "ForeArm",
    "wrist": "Hand", "hand": "?hand",
    "fingers": "HandMiddle1", "thumb": "HandThumb1",
    # legs
    "hipjoint": "HipJoint", "hipsocket": "HipJoint", "hip": "?hip", "pelvis": "HipJoint",
    "upleg": "UpLeg", "upperleg": "UpLeg", "thigh": "UpLeg", "femur": "UpLeg", "upperleg01": "UpLeg",
    "leg": "Leg", "lowleg": "Leg", "loleg": "Leg", "lowerleg": "Leg", "shin": "Leg", "calf": "Leg",
    "tibia": "Leg", "knee": "Leg", "lowerleg01": "Leg",
    "ankle": "Foot", "foot": "?foot",
    "toebase": "ToeBase", "toe": "ToeBase", "toes": "ToeBase", "toe0": "ToeBase", "ball": "ToeBase",
    "toeend": "ToeEnd", "toebaseend": "ToeEnd", "toe0nub": "ToeEnd", "toenub": "ToeEnd", "toesend": "ToeEnd",
    "toetip": "ToeEnd", "toesite": "ToeEnd",
    "eye": "Eye",
    # unsided
    "head": "Head", "headtopend": "HeadEnd", "headend": "HeadEnd", "headtop": "HeadEnd", "headnub": "HeadEnd",
    "skull": "HeadEnd", "headsite": "HeadEnd",
    "hips": "@pelvis", "root": "@pelvis",
    "fingerbase": "@skip",
}

#: unsided keys (a side token makes these something else)
UNSIDED_PELVIS = {"hip", "pelvis", "hips"}

_SPINE = re.compile(r"^(spine\d*|chest\d*|abdomen\d*|torso|lowerback|upperback|thorax|upperchest|waist|back|belly)$")
_NECK = re.compile(r"^(neck\d*|lowerneck|upperneck)$")
_TAIL = re.compile(r"^tail\d*$")
_FINGER = re.compile(r"^(?:hand)?(thumb|index|middle|ring|pinky|little)0?(\d)$")
_SKIP = re.compile(
    r"(twist|roll|helper|adjust|nub$|^(upperarm|lowerarm|upperleg|lowerleg)0[2-9]$|^shoulder0\d$|"
    r"^metacarpal\d|^metatarsal\d|^toe\d\d+$|^breast|^jaw|^tongue|^eyelid|^ear|^nose|^mouth)"
)

#: convention-specific keys, looked up before GENERIC
SPECIFIC: dict[str, dict[str, str]] = {
    "secondlife": {f"mspine{i}": "@skip" for i in range(1, 5)},
    "makehuman": {"toe31": "ToeBase", "toe1": "ToeBase"},
    "smpl": {"hand": "HandMiddle1", "foot": "ToeBase"},
}


@dataclass(frozen=True)
class Normal:
    """A joint name reduced to a side and a lower-case key."""

    side: str  # "Left", "Right" or ""
    key: str
    helper: bool = False  # names such as MakeHuman's "__UpLeg_L"
    sl: bool = False  # had Second Life's leading "m" (mHipLeft)


_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+\d*|[A-Z]+\d*|\d+")
_PREFIX = re.compile(r"^(mixamorig\d*|bip\d+|bn|b|joint|jnt|def|bone|rig|cc|base|sk|valvebiped)$")


def _tokens(name: str) -> list[str]:
    out: list[str] = []
    for part in re.split(r"[\s_.\-|]+", name):
        if part:
            out.extend(_CAMEL.findall(part))
    return out


def _known(key: str) -> bool:
    return key in GENERIC or bool(_SPINE.match(key) or _NECK.match(key) or _FINGER.match(key) or _TAIL.match(key))


def normalise(name: str) -> Normal:
    """Side and key of a joint name (see the module docstring)."""
    raw = name.strip()
    helper = raw.startswith("__")
    raw = raw.rsplit(":", 1)[-1].rsplit("|", 1)[-1]
    toks = _tokens(raw)
    # rig prefixes: Bip01, mixamorig (when glued without a colon), BN_, joint_
    while len(toks) > 1 and _PREFIX.match(toks[0].lower()):
        toks = toks[1:]
    if len(toks) > 1 and toks[0].lower() == "bip" and toks[1].isdigit():
        toks = toks[2:]
    sl = False
    if len(toks) > 1 and toks[0] == "m" and toks[1][:1].isupper():  # Second Life: mHipLeft
        toks = toks[1:]
        sl = True
    low = [t.lower() for t in toks]
    side = ""
    for i, t in enumerate(low):
        if t in ("left", "l"):
            side = "Left"
        elif t in ("right", "r"):
            side = "Right"
        else:
            continue
        if len(low) > 1:
            del low[i]
        break
    key = "".join(low)
    if not side:
        for word, s in (("left", "Left"), ("right", "Right")):
            if key.startswith(word) and len(key) > len(word):
                side, key = s, key[len(word):]
                break
            if key.endswith(word) and len(key) > len(word):
                side, key = s, key[: -len(word)]
                break
    if not side and len(key) > 2 and key[0] in "lr" and _known(key[1:]) and not _known(key):
        side, key = ("Left" if key[0] == "l" else "Right"), key[1:]
    return Normal(side=side, key=key, helper=helper, sl=sl)


def _finger_role(key: str, convention: str) -> str | None:
    m = _FINGER.match(key)
    if m:
        f = "Pinky" if m.group(1) == "little" else m.group(1).capitalize()
        return f"Hand{f}{int(m.group(2))}" if 1 <= int(m.group(2)) <= 4 else "@skip"
    m = re.match(r"^finger(\d)(\d?)$", key)
    if m:
        a, b = m.group(1), m.group(2)
        if convention == "makehuman":  # finger1-1 = thumb, segment 1
            if b and 1 <= int(a) <= 5 and 1 <= int(b) <= 4:
                return f"Hand{FINGERS[int(a) - 1]}{int(b)}"
            return "@skip"
        # 3ds Max Biped: Finger0 = thumb, Finger01 its second segment
        if int(a) <= 4:
            return f"Hand{FINGERS[int(a)]}{(int(b) + 1) if b else 1}" if (not b or int(b) <= 3) else "@skip"
    return None


def role_of(normal: Normal, convention: str = "unknown") -> str:
    """The role of a normalised name: a canonical name without side, a class, or ""."""
    key = normal.key
    if normal.helper:
        return "@skip"
    spec = SPECIFIC.get(convention, {})
    if normal.sl and ("m" + key) in SPECIFIC["secondlife"]:
        return SPECIFIC["secondlife"]["m" + key]
    if key in spec:
        return spec[key]
    if not normal.side and key in UNSIDED_PELVIS:
        return "@pelvis"
    f = _finger_role(key, convention)
    if f is not None:
        return f if normal.side else "@skip"
    if key in GENERIC:
        return GENERIC[key]
    if _SPINE.match(key):
        return "@spine"
    if _NECK.match(key):
        return "@neck"
    if _TAIL.match(key):
        return "@tail"
    if _SKIP.search(key):
        return "@skip"
    return ""


def detect_convention(names: list[str] | tuple[str, ...]) -> str:
    """A short name for the naming convention of a skeleton (see MappingReport.convention)."""
    text = "\n".join(names)
    low = {n.lower() for n in names}
    keys = {normalise(n).key for n in names}

    def has(pattern: str, flags=0) -> bool:
        return re.search(pattern, text, flags | re.MULTILINE) is not None

    if has(r"^mixamorig\d*[:_]"):
        return "mixamo"
    if has(r"^bip0*1", re.IGNORECASE):
        return "3dsmax"
    if has(r"^[LR]_(Hip|Knee|Ankle|Shoulder|Elbow|Wrist|Collar)$"):
        return "smpl"
    if has(r"^m(Pelvis|Torso|Chest|Spine\d|Hip(Left|Right)|Collar(Left|Right))$") or has(r"^m[A-Z][a-z]+(Left|Right)$"):
        return "secondlife"
    if has(r"^(Upper|Lower)(Arm|Leg)_[LR]$"):
        return "bandai"
    if has(r"^(upperleg01|lowerarm01|spine05)\.[LR]?", re.IGNORECASE) or has(r"^(Up|Lo)(Arm|Leg)_[LR]$"):
        return "makehuman"
    if {"lhumerus", "lfemur", "ltibia", "lradius"} & low:
        return "cmu-asf"
    if {"lhipjoint", "lowerback"} & low or "fingerbase" in keys and "neck1" in keys:
        return "cmu"
    if {"lshldr", "lthigh", "lshin", "abdomen"} & low:
        return "daz"
    if {"leftcollar", "leftuparm", "leftlowarm", "leftlowleg"} & low:
        return "biovision"
    if {"knee", "ankle", "elbow"} & keys:
        return "motionanalysis"
    if {"upleg", "forearm", "spine"} <= keys:
        return "mixamo"
    return "unknown"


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


__all__ = ["Normal", "normalise", "role_of", "detect_convention", "map_joints", "JointMap", "ConversionError",
           "GENERIC", "SPECIFIC", "FINGERS", "SIDES", "LIMB_CORE"]
